"""The Franka FR3 behind esb-stack's joint interface: a driver service over libfranka (esb_franka.service), and
franka-sim, a simulation server that speaks the robot's network protocol, for tests and users without a robot
(esb_franka.sim_command, esb_franka.sim_server)."""
