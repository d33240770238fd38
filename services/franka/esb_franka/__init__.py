"""The Franka FR3 behind esb-stack's joint interface: a driver service over libfranka (esb_franka.service), and
franka-sim, a simulation server that speaks the robot's network protocol, for tests and users without a robot
(esb_franka.sim_server, run in franka-sim's own environment by `esb franka-sim`: esb_supervisor.franka_cli)."""
