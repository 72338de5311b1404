# A site: the Zenoh router (the official image, with the repository's deploy/router.json5:
# TLS, user/password authentication, an access list that denies by default), the simulated
# chair and the web UI, both clients of the router. Credentials and certificates are files
# outside the repository, made by scripts/make-credentials.sh and
# scripts/make-certificates.sh (default ~/.config/conav/secrets; set CONAV_SECRETS to
# use another folder). Clients (conav echo/pub with --zenoh-config, Python) connect to
# tls/<host>:7447 (with the site's ca.pem) and a user of the dictionary; the UI is published on the host's loopback
# only (put a TLS proxy in front to reach it from elsewhere, see README).
services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command:
      - -c
      - /etc/conav/router.json5
      - --cfg
      - transport/auth/usrpwd/dictionary_file:"/run/secrets/conav-users"
    volumes:
      - ./deploy/router.json5:/etc/conav/router.json5:ro
    secrets:
      - conav-users
      - conav-router-cert
      - conav-router-key
    ports:
      - "7447:7447"
    restart: unless-stopped

  robot:
    build: .
    command: ["sim", "--chair", "chair1", "--zenoh-config", "/etc/conav/client.json5", "--headless"]
    environment:
      CONAV_ZENOH_USER: robot-chair1
      CONAV_ZENOH_PASSWORD_FILE: /run/secrets/robot-chair1
    volumes:
      - ./deploy/client.json5:/etc/conav/client.json5:ro
    secrets:
      - robot-chair1
      - conav-ca
    depends_on:
      - zenohd
    # The chair refuses to start without its router; try again until it is up.
    restart: on-failure

  ui:
    build: .
    # Inside its container it must listen on all interfaces; the host sees it on loopback.
    command: ["ui", "--zenoh-config", "/etc/conav/client.json5", "--http", "0.0.0.0:8080", "--insecure-public"]
    environment:
      CONAV_ZENOH_USER: bridge
      CONAV_ZENOH_PASSWORD_FILE: /run/secrets/bridge
      # Set these to keep the tokens across restarts; otherwise each start makes fresh ones,
      # written (never to the log) to an owner-only file: docker-compose exec ui cat /tmp/conav-ui-8080.urls
      CONAV_RIDER_TOKEN:
      CONAV_CAREGIVER_TOKEN:
      CONAV_VIEWER_TOKEN:
    volumes:
      - ./deploy/client.json5:/etc/conav/client.json5:ro
    secrets:
      - bridge
      - conav-ca
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      - zenohd
    restart: on-failure

secrets:
  conav-ca:
    file: ${CONAV_SECRETS:-~/.config/conav/secrets}/ca.pem
  conav-router-cert:
    file: ${CONAV_SECRETS:-~/.config/conav/secrets}/router.pem
  conav-router-key:
    file: ${CONAV_SECRETS:-~/.config/conav/secrets}/router-key.pem
  conav-users:
    file: ${CONAV_SECRETS:-~/.config/conav/secrets}/users.txt
  robot-chair1:
    file: ${CONAV_SECRETS:-~/.config/conav/secrets}/robot-chair1.password
  bridge:
    file: ${CONAV_SECRETS:-~/.config/conav/secrets}/bridge.password
