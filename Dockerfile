# The conav binary in a small image (used by docker-compose.yml). The build image's Rust must
# not be older than the workspace's rust-version (scripts/check_versions.py checks it).
FROM rust:1.89-bookworm AS build
# The gamepad driver (gilrs) links libudev.
RUN apt-get update && apt-get install -y --no-install-recommends libudev-dev pkg-config \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin conav --features conav-drivers/gamepad

FROM debian:12.12-slim
# Vulkan for the simulated camera's depth rendering (Mesa's CPU device where there is no GPU).
# libudev for the gamepad driver.
RUN apt-get update && apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1 libudev1 \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/conav /usr/local/bin/conav
ENTRYPOINT ["conav"]
