# A fleet under Docker (docker-compose.fleet.yml): two robots of different arms on three hosts, each host a
# network namespace of its own (a "host-<name>" container, whose namespace its router and services share) on a
# network of its own; the routers a star around the host the most loops run on (cell: esb_config's System.hub).
# Credentials: .venv/bin/python docker/gen_credentials.py --system docker/fleet.yaml --dir docker/secrets-fleet.
# `esb config show -f docker/fleet.yaml` prints it all, `esb config check` checks it.
hosts:
  - name: ops               # the operator's: the scenario players
  - name: cell              # the robots' simulators and recorders, the right robot's controller
  - name: brain             # the left robot's controller, across a link from cell
robots:
  - name: left
    model: iiwa7
    host: cell
    controller_host: brain
    camera: {enabled: false}    # the tag's true pose: one robot with its camera takes 1.3 of this machine's 2 cores
  - name: right
    model: panda
    host: cell
    camera: {enabled: false}
network:
  router: tcp/127.0.0.1:7447  # every service's own host's router, in the namespace it shares
  secure: true                # credentials per (service, robot) and per router, access control at each router
run:
  rt_priority: 50
