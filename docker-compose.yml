# A Zenoh router, the simulated chair and the web UI, all connected through the router.
# Clients (conav echo/pub, Python) connect to tcp/<host>:7447; the UI is published on the
# host's loopback only (put a TLS proxy in front to reach it from elsewhere, see README).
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

  ui:
    build: .
    # Inside its container it must listen on all interfaces; the host sees it on loopback.
    command: ["ui", "--connect", "tcp/zenohd:7447", "--http", "0.0.0.0:8080", "--insecure-public"]
    environment:
      # Set these to keep the tokens across restarts; otherwise the log prints fresh ones.
      - CONAV_RIDER_TOKEN
      - CONAV_CAREGIVER_TOKEN
      - CONAV_VIEWER_TOKEN
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      - zenohd
    restart: on-failure
