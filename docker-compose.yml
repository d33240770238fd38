# The whole esb stack in containers: `docker compose up` (or docker-compose 1.29+; no version key, no
# features newer than both). Before the first run: python3 docker/gen_credentials.py && mkdir -p logs
# (docs/docker.md). Every service is a command of one image and a Zenoh *client* of the router,
# which authenticates each one (user/password) and enforces the access control of docker/gen_credentials.py.
#
# Each container starts as root with every capability dropped but the few it needs, and
# docker/entrypoint.py runs the service as ESB_UID:ESB_GID with none of them, except CAP_SYS_NICE and
# CAP_IPC_LOCK for the simulator and the controller, which enter SCHED_FIFO (the system file's run.rt_priority)
# when their loop starts. On a host with RT group scheduling (cgroup v1, e.g. `cat /sys/fs/cgroup/cpu/docker/
# cpu.rt_runtime_us` prints 0) they also need a real-time budget: add docker-compose.rt.yml
# (`docker compose -f docker-compose.yml -f docker-compose.rt.yml up`). Without it they say so and run with
# normal scheduling; `esb status` shows what each service got.
# No health-gated start order: services wait for the router's port (entrypoint) and for the services they
# need (healthcheck.py --wait), so that `docker compose up` shows every container's output, including the
# reason a service could not start.
#
# The system: one file (esb_config; `esb config show`), docker/system.yaml unless ESB_SYSTEM names another,
# mounted at /etc/esb/system.yaml and named by ESB_CONFIG in every container; each service reads its section
# (robot, model, scenario, lockstep, mode, controller, watchdog, camera, recording, priorities) from it, as
# under `esb up -f`. Compose's own variables: ESB_SYSTEM, ESB_UID/ESB_GID (the services' user, owner of the
# files in ./logs), ESB_RT_PRIORITY_ROUTER (the router's SCHED_FIFO priority, default 52), ESB_LOGS,
# ESB_SECRETS, ESB_FOXGLOVE_PUBLISH (host address:port of the live view, default 127.0.0.1:8765), ESB_IMAGE;
# for `build`: ESB_BASE_IMAGE, ESB_PIP_OFFLINE.

x-esb-env: &esb-env
  ESB_CONFIG: /etc/esb/system.yaml   # the system file (ESB_SYSTEM on the host)
  ESB_ZENOH_CONFIG: /etc/esb/zenoh/zenoh.json5  # this service's credentials (client mode, docker/gen_credentials.py)
  ESB_UID: ${ESB_UID:-1000}          # the user docker/entrypoint.py runs the service as
  ESB_GID: ${ESB_GID:-1000}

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
  volumes: &system ["${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"]
  networks: [esb]
  depends_on: [router]               # start order only: the entrypoint waits for the router's port

x-health: &health
  interval: 5s
  timeout: 20s  # the check reads the system file (pydantic): seconds on a loaded 2-core host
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
    # It listens (its zenoh.json5) and waits for nobody (--no-wait).
    entrypoint:
      ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--no-wait", "--fifo", "${ESB_RT_PRIORITY_ROUTER:-52}",
       "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    command: ["esb", "router"]
    volumes:
      - "${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_SECRETS:-./docker/secrets}/router:/etc/esb/zenoh:ro"
    depends_on: []
    restart: unless-stopped
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "router"]

  simulator:
    <<: *esb-service
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    # The controller first: its first answers are not late. At the first start, also the scenario installed (the
    # supervisor's alive/scenario): the first state meets the scenario's tasks and timeline, as under esb up, so a
    # lockstep run is the same every time. A restart (same container) waits for the controller only.
    command: ["python", "/opt/esb-docker/healthcheck.py", "--wait", "controller", "--first-start", "scenario", "--",
              "python", "-m", "esb_simulator"]
    depends_on: [router, controller]
    volumes:
      - "${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_SECRETS:-./docker/secrets}/simulator:/etc/esb/zenoh:ro"
    restart: on-failure              # a restart re-initialises the robot: do not loop on a bug
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "simulator"]

  vision:
    <<: *esb-service
    command: ["python", "-m", "esb_vision"]
    volumes:
      - "${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_SECRETS:-./docker/secrets}/vision:/etc/esb/zenoh:ro"
    restart: unless-stopped          # stateless; the controller suspends the vision task meanwhile
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/opt/esb-docker/healthcheck.py", "vision"]

  controller:
    <<: *esb-service
    entrypoint: ["python", "/opt/esb-docker/entrypoint.py", "--realtime", "--"]
    cap_add: [KILL, SETUID, SETGID, SETPCAP, SYS_NICE, IPC_LOCK]
    # The system file's scenario's safety section (joint limits) is loaded at start and fixed: no request can
    # remove it.
    command: ["python", "-m", "esb_controller"]
    volumes:
      - "${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_SECRETS:-./docker/secrets}/controller:/etc/esb/zenoh:ro"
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
    # The live view (recorder.foxglove, on port recorder.foxglove_port 8765) and the images' format
    # (recorder.images) are the system file's.
    command: ["esb", "record", "--dir", "/logs"]
    volumes:
      - "${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"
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
    # Plays the scenario and exits; `docker compose run --rm supervisor esb ...` for other commands. The
    # scenario: the system file's robots[0].scenario. Once vision, the controller and the recorder are alive it
    # installs the tasks and sends the whole timeline ahead (--ahead, as esb up does), then declares
    # alive/scenario, which the simulator's first start waits for: the recording starts with the first state.
    command: ["python", "/opt/esb-docker/healthcheck.py", "--wait", "vision,controller,recorder", "--",
              "esb", "scenario", "run", "--ahead"]
    volumes:
      - "${ESB_SYSTEM:-./docker/system.yaml}:/etc/esb/system.yaml:ro"
      - "${ESB_SECRETS:-./docker/secrets}/supervisor:/etc/esb/zenoh:ro"
    restart: "no"
    depends_on: [router, simulator, vision, controller, recorder]

networks:
  esb: {}
