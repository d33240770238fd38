# The whole esb stack in containers: `docker compose up` (or docker-compose 1.29+; no version key, no
# features newer than both). Before the first run: python3 docker/gen_credentials.py && mkdir -p logs
# (README.md, "Run with Docker"). Every service is a command of one image and a Zenoh *client* of the router,
# which authenticates each one (user/password) and enforces the access control of docker/gen_credentials.py.
#
# Each container starts as root with every capability dropped but the few it needs, and
# docker/entrypoint.py runs the service as ESB_UID:ESB_GID with none of them, except CAP_SYS_NICE and
# CAP_IPC_LOCK for the simulator and the controller, which enter SCHED_FIFO (ESB_RT_PRIORITY) when their
# loop starts. On a host with RT group scheduling (cgroup v1, e.g. `cat /sys/fs/cgroup/cpu/docker/
# cpu.rt_runtime_us` prints 0) they also need a real-time budget: add docker-compose.rt.yml
# (`docker compose -f docker-compose.yml -f docker-compose.rt.yml up`). Without it they say so and run with
# normal scheduling; `esb status` shows what each service got.
# No health-gated start order: services wait for the router's port (entrypoint) and for the services they
# need (healthcheck.py --wait), so that `docker compose up` shows every container's output, including the
# reason a service could not start.
#
# Variables: ESB_MODEL (the arm: iiwa7, panda, ur5, xarm7; `esb models`), ESB_SCENARIO (shipped name or path in
# the image; default: the model's own, for the iiwa7 paper = eq. 56; paper_short for tests), ESB_SIM_LOCKSTEP, ESB_SIM_WATCHDOG_CYCLES, ESB_CONTROLLER (esb or hqp), ESB_MODE (velocity or torque, for the
# simulator and the controller together), ESB_ROBOT, ESB_UID/ESB_GID (the services' user, owner
# of the files in ./logs), ESB_RT_PRIORITY_CONTROLLER / _SIMULATOR / _ROUTER (SCHED_FIFO priorities,
# default 50 / 51 / 52; 0: normal scheduling), ESB_IMAGES (how the recorder stores camera images: jpeg,
# png or raw; esb record --images),
# ESB_LOGS, ESB_SECRETS, ESB_FOXGLOVE_PUBLISH (host address:port of the live view, default 127.0.0.1:8765),
# ESB_IMAGE; for `build`: ESB_BASE_IMAGE, ESB_PIP_OFFLINE.

x-esb-env: &esb-env
  ESB_MODEL: ${ESB_MODEL:-iiwa7}     # the arm (esb models): iiwa7, panda, ur5 or xarm7
  ESB_ROBOT: ${ESB_ROBOT:-}          # key namespace esb/<robot>/...; empty: the model's (iiwa, panda, ...)
  ESB_ZENOH_CONNECT: tcp/router:7447
  ESB_ZENOH_MODE: client             # all traffic through the router, which enforces the ACL
  ESB_ZENOH_CONFIG: /etc/esb/zenoh/zenoh.json5
  ESB_UID: ${ESB_UID:-1000}          # the user docker/entrypoint.py runs the service as
  ESB_GID: ${ESB_GID:-1000}
  ESB_LOGS: ${ESB_LOGS:-./logs}      # host paths, for the messages only
  ESB_SECRETS: ${ESB_SECRETS:-./docker/secrets}

x-esb-service: &esb-service
  image: ${ESB_IMAGE:-esb-stack:latest}
  init: true                         # signals reach the service; zombies are reaped
  user: "0:0"                        # the entrypoint changes to ESB_UID:ESB_GID at once
  entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--"]
  cap_drop: [ALL]
  # KILL: init (tini, root) forwards signals to the service (another uid); SETUID, SETGID, SETPCAP: to
  # become ESB_UID:ESB_GID; the service itself keeps none of them (bounding set emptied)
  cap_add: [KILL, SETUID, SETGID, SETPCAP]
  environment: *esb-env
  networks: [esb]
  depends_on: [router]               # start order only: the entrypoint waits for the router's port

x-health: &health
  interval: 5s
  timeout: 5s
  retries: 3
  start_period: 60s

services:
  router:
    <<: *esb-service
    build:
      context: .
      args:
        BASE_IMAGE: ${ESB_BASE_IMAGE:-python:3.11-slim-bookworm}
        PIP_OFFLINE: ${ESB_PIP_OFFLINE:-0}
    # Its forwarding is in every cycle's round trip (state to the controller, command back): SCHED_FIFO
    # above the loops, where permitted. Listen endpoint, dictionary and ACL from its zenoh.json5.
    entrypoint:
      ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--fifo", "${ESB_RT_PRIORITY_ROUTER:-52}", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    command: ["esb", "router"]
    environment:                     # no ESB_ZENOH_CONNECT: it listens (its zenoh.json5), waits for nobody
      ESB_MODEL: ${ESB_MODEL:-iiwa7}
      ESB_ROBOT: ${ESB_ROBOT:-}
      ESB_ZENOH_CONFIG: /etc/esb/zenoh/zenoh.json5
      ESB_UID: ${ESB_UID:-1000}
      ESB_GID: ${ESB_GID:-1000}
      ESB_SECRETS: ${ESB_SECRETS:-./docker/secrets}
    volumes: ["${ESB_SECRETS:-./docker/secrets}/router:/etc/esb/zenoh:ro"]
    depends_on: []
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "router"]

  simulator:
    <<: *esb-service
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    # The controller first: its first answers are not late.
    command: ["python", "/opt/esb-docker/healthcheck.py", "--wait", "controller", "--", "python", "-m", "esb_simulator"]
    environment:
      <<: *esb-env
      ESB_SIM_LOCKSTEP: ${ESB_SIM_LOCKSTEP:-0}                # 1: steps only when the controller answered
      ESB_SIM_WATCHDOG_CYCLES: ${ESB_SIM_WATCHDOG_CYCLES:-5}  # hold after this many cycles without a command
      ESB_MODE: ${ESB_MODE:-velocity}                         # the joint interface: velocity or torque
      ESB_RT_PRIORITY: ${ESB_RT_PRIORITY_SIMULATOR:-51}       # as `esb up`: one above the controller
    depends_on: [router, controller]
    volumes: ["${ESB_SECRETS:-./docker/secrets}/simulator:/etc/esb/zenoh:ro"]
    restart: on-failure              # a restart re-initialises the robot: do not loop on a bug
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "simulator"]

  vision:
    <<: *esb-service
    command: ["python", "-m", "esb_vision"]
    volumes: ["${ESB_SECRETS:-./docker/secrets}/vision:/etc/esb/zenoh:ro"]
    restart: unless-stopped          # stateless; the controller suspends the vision task meanwhile
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "vision"]

  controller:
    <<: *esb-service
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    command: ["python", "-m", "esb_controller"]
    environment:
      <<: *esb-env
      ESB_RT_PRIORITY: ${ESB_RT_PRIORITY_CONTROLLER:-50}
      # the scenario's safety section (joint limits) is loaded at start and fixed: no request can remove it
      ESB_CONTROLLER_SAFETY: ${ESB_SCENARIO:-default}
      ESB_CONTROLLER: ${ESB_CONTROLLER:-esb}  # esb, or hqp: the strict-hierarchy baseline
      ESB_MODE: ${ESB_MODE:-velocity}         # as the simulator's: a command of the other mode only holds the robot
    volumes: ["${ESB_SECRETS:-./docker/secrets}/controller:/etc/esb/zenoh:ro"]
    restart: unless-stopped          # the simulator holds meanwhile (watchdog) and resumes on its commands
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "controller"]

  recorder:
    <<: *esb-service
    # Writes logs/esb-<robot>-<time>.mcap on the host; stops cleanly (complete file) on SIGTERM. The
    # entrypoint makes /logs writable by ESB_UID first (a root-owned `mkdir -p logs` gets a new owner).
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--own-dir", "/logs", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, CHOWN]
    command: ["esb", "record", "--dir", "/logs", "--foxglove", "8765"]
    environment:
      <<: *esb-env
      ESB_FOXGLOVE_HOST: 0.0.0.0     # inside the container; the host side is ESB_FOXGLOVE_PUBLISH
      ESB_IMAGES: ${ESB_IMAGES:-jpeg}  # camera images in the log: jpeg, png (lossless) or raw
    volumes:
      - "${ESB_SECRETS:-./docker/secrets}/recorder:/etc/esb/zenoh:ro"
      - "${ESB_LOGS:-./logs}:/logs"
    ports: ["${ESB_FOXGLOVE_PUBLISH:-127.0.0.1:8765}:8765"]
    restart: on-failure
    stop_grace_period: 20s           # time to write the MCAP summary
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "recorder"]

  supervisor:
    <<: *esb-service
    # Plays the scenario once everyone is alive and exits; `docker compose run --rm supervisor esb ...` for
    # other commands.
    command: ["python", "/opt/esb-docker/healthcheck.py", "--wait", "simulator,vision,controller,recorder", "--",
              "sh", "-c", "exec esb scenario run \"$${ESB_SCENARIO:-default}\""]
    environment:
      <<: *esb-env
      ESB_SCENARIO: ${ESB_SCENARIO:-default}
    volumes: ["${ESB_SECRETS:-./docker/secrets}/supervisor:/etc/esb/zenoh:ro"]
    restart: "no"
    depends_on: [router, simulator, vision, controller, recorder]

networks:
  esb: {}
