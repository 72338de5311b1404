# The conav binary in a small image (used by docker-compose.yml).
FROM rust:1.85-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --bin conav

FROM debian:bookworm-slim
COPY --from=build /src/target/release/conav /usr/local/bin/conav
ENTRYPOINT ["conav"]
