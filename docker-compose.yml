# A Zenoh router and the simulated chair connected to it. Clients (conav echo/pub, Python,
# later the web UI) connect to the router: tcp/<host>:7447.
services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"
    restart: unless-stopped

  robot:
    build: .
    command:
      - sim
      - --chair
      - chair1
      - --listen
      - tcp/0.0.0.0:7448
      - --connect
      - tcp/zenohd:7447
      - --headless
    depends_on:
      - zenohd
    # The chair refuses to start without its router; try again until it is up.
    restart: on-failure
