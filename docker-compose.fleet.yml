# A fleet in containers: two robots of different arms on three hosts, the system of docker/fleet.yaml
# (docs/fleet.md, "Docker"):
#
#   .venv/bin/python docker/gen_credentials.py --system docker/fleet.yaml --dir docker/secrets-fleet
#   mkdir -p logs && docker-compose -f docker-compose.fleet.yml up    # or: docker compose -f ... up
#
# Each host is a network namespace: a `host-<name>` container that only sleeps, on a network of its own
# (ops, cell, brain), whose namespace its router and its services share (network_mode: service:host-<name>, as
# the containers of a pod): every service reaches its own host's router at 127.0.0.1:7447 (the system file's
# network.router), and a router's restart keeps the namespace. The routers are a star around cell, where three of
# the four 3 ms loops run (esb_config's System.hub): host-cell is on every host's network, router-cell listens
# on ws/0.0.0.0:7448 for the other routers (the routers' link, esb_supervisor.secure.ROUTER_LINK_PROTOCOL), which
# connect to ws/host-cell:7448. `docker network disconnect <project>_brain <host-brain container>` cuts brain.
# Every router and service authenticates with its own credentials (a user per (service, robot), and per router)
# and each router enforces the fleet's access rules (esb_supervisor.secure): no service of one robot can read
# the other's commands or write anything for it.
#
# No cameras (the tag's true pose): one robot with its camera takes 1.3 of this machine's 2 cores. Normal
# scheduling: docker-compose.rt.yml's real-time budgets are one robot's (router 20 + simulator 25 + controller
# 50 ms per 100 ms), and on a cgroup v1 host the budgets of all containers together must stay within 95 %; the
# services say that they run without SCHED_FIFO. Compose's variables: ESB_FLEET_SYSTEM (default
# ./docker/fleet.yaml), ESB_FLEET_SECRETS (./docker/secrets-fleet), ESB_LOGS, ESB_UID/ESB_GID, ESB_IMAGE.

x-esb-env: &esb-env
  ESB_CONFIG: /etc/esb/system.yaml
  ESB_ZENOH_CONFIG: /etc/esb/zenoh/zenoh.json5
  ESB_UID: ${ESB_UID:-1000}
  ESB_GID: ${ESB_GID:-1000}

x-esb-service: &esb-service
  image: ${ESB_IMAGE:-esb-stack:latest}
  init: true
  user: "0:0"                        # docker/entrypoint.py changes to ESB_UID:ESB_GID at once
  entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--"]
  cap_drop: [ALL]
  cap_add: [KILL, SETUID, SETGID, SETPCAP]
  environment: *esb-env

x-loop: &loop                        # the simulator and the controller: SCHED_FIFO where permitted
  entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--"]
  cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]

x-host: &host                        # a host: a network namespace that stays while its services restart
  image: ${ESB_IMAGE:-esb-stack:latest}
  init: true
  entrypoint: ["sleep", "infinity"]
  cap_drop: [ALL]
  restart: unless-stopped

x-health: &health
  interval: 5s
  timeout: 20s
  retries: 3
  start_period: 60s

services:
  host-ops:
    <<: *host
    networks: [ops]
  host-cell:
    <<: *host
    networks: [cell, ops, brain]     # the hub: on every other host's link
  host-brain:
    <<: *host
    networks: [brain]

  router-cell:
    <<: *esb-service
    network_mode: "service:host-cell"
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--no-wait", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    command: ["esb", "router", "--robot", "left", "--name", "router-cell", "--listen", "tcp/127.0.0.1:7447",
              "--listen", "ws/0.0.0.0:7448"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/router-cell:/etc/esb/zenoh:ro"
    depends_on: [host-cell]
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "router"]
  router-ops:
    <<: *esb-service
    network_mode: "service:host-ops"
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--no-wait", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    command: ["esb", "router", "--robot", "left", "--name", "router-ops", "--listen", "tcp/127.0.0.1:7447",
              "--connect", "ws/host-cell:7448"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/router-ops:/etc/esb/zenoh:ro"
    depends_on: [host-ops, router-cell]
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "router"]
  router-brain:
    <<: *esb-service
    network_mode: "service:host-brain"
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--no-wait", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    command: ["esb", "router", "--robot", "left", "--name", "router-brain", "--listen", "tcp/127.0.0.1:7447",
              "--connect", "ws/host-cell:7448"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/router-brain:/etc/esb/zenoh:ro"
    depends_on: [host-brain, router-cell]
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "router"]

  # The left robot: iiwa 7, on cell, its controller on brain.
  left-controller:
    <<: [*loop, *esb-service]  # the first wins
    network_mode: "service:host-brain"
    command: ["python", "-m", "esb_controller", "--robot", "left"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/controller.left:/etc/esb/zenoh:ro"
    depends_on: [router-brain]
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "--robot", "left", "controller"]
  left-simulator:
    <<: [*loop, *esb-service]  # the first wins
    network_mode: "service:host-cell"
    command: ["python", "/opt/esb-docker/healthcheck.py", "--robot", "left", "--wait", "controller", "--first-start",
              "scenario", "--", "python", "-m", "esb_simulator", "--robot", "left"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/simulator.left:/etc/esb/zenoh:ro"
    depends_on: [router-cell, left-controller]
    restart: on-failure
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "--robot", "left", "simulator"]
  left-recorder:
    <<: *esb-service
    network_mode: "service:host-cell"
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--own-dir", "/logs", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, CHOWN]
    command: ["esb", "record", "--robot", "left", "--keys", "esb/left/**", "--dir", "/logs"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/recorder.left:/etc/esb/zenoh:ro"
      - "${ESB_LOGS:-./logs}:/logs"
    depends_on: [router-cell]
    restart: on-failure
    stop_grace_period: 20s
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "--robot", "left", "recorder"]
  left-supervisor:
    <<: *esb-service
    network_mode: "service:host-ops"
    command: ["python", "/opt/esb-docker/healthcheck.py", "--robot", "left", "--wait", "controller,recorder", "--",
              "esb", "scenario", "run", "--ahead", "--robot", "left"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/supervisor:/etc/esb/zenoh:ro"
    restart: "no"
    depends_on: [router-ops, left-simulator, left-controller, left-recorder]

  # The right robot: Panda, wholly on cell.
  right-controller:
    <<: [*loop, *esb-service]  # the first wins
    network_mode: "service:host-cell"
    command: ["python", "-m", "esb_controller", "--robot", "right"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/controller.right:/etc/esb/zenoh:ro"
    depends_on: [router-cell]
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "--robot", "right", "controller"]
  right-simulator:
    <<: [*loop, *esb-service]  # the first wins
    network_mode: "service:host-cell"
    command: ["python", "/opt/esb-docker/healthcheck.py", "--robot", "right", "--wait", "controller", "--first-start",
              "scenario", "--", "python", "-m", "esb_simulator", "--robot", "right"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/simulator.right:/etc/esb/zenoh:ro"
    depends_on: [router-cell, right-controller]
    restart: on-failure
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "--robot", "right", "simulator"]
  right-recorder:
    <<: *esb-service
    network_mode: "service:host-cell"
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--own-dir", "/logs", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, CHOWN]
    command: ["esb", "record", "--robot", "right", "--keys", "esb/right/**", "--dir", "/logs"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/recorder.right:/etc/esb/zenoh:ro"
      - "${ESB_LOGS:-./logs}:/logs"
    depends_on: [router-cell]
    restart: on-failure
    stop_grace_period: 20s
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "--robot", "right", "recorder"]
  right-supervisor:
    <<: *esb-service
    network_mode: "service:host-ops"
    command: ["python", "/opt/esb-docker/healthcheck.py", "--robot", "right", "--wait", "controller,recorder", "--",
              "esb", "scenario", "run", "--ahead", "--robot", "right"]
    volumes:
      - "${ESB_FLEET_SYSTEM:-./docker/fleet.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_FLEET_SECRETS:-./docker/secrets-fleet}/supervisor:/etc/esb/zenoh:ro"
    restart: "no"
    depends_on: [router-ops, right-simulator, right-controller, right-recorder]

networks:
  ops: {}
  cell: {}
  brain: {}
