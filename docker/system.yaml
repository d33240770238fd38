# The system the Docker deployment runs (docker-compose.yml mounts it at /etc/esb/system.yaml; set ESB_SYSTEM
# to a file of your own, e.g. one `esb config show` printed and you edited). What is not written here is the
# built-in default's: `esb config show -f docker/system.yaml` prints it all, `esb config check` checks it.
network:
  router: tcp/router:7447   # the router container; every service is a client of it (secure)
  secure: true              # credentials per service (docker/gen_credentials.py), access control at the router
recorder:
  foxglove: true            # the live view; the host side is ESB_FOXGLOVE_PUBLISH
  foxglove_host: 0.0.0.0    # inside the container
run:
  rt_priority: 50           # the controller's SCHED_FIFO priority, the simulator's one above (0: normal scheduling)
