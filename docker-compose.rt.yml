# Real-time override for hosts with RT group scheduling (cgroup v1 and CONFIG_RT_GROUP_SCHED, where
# Docker's own cgroup has cpu.rt_runtime_us = 0 and no container may use SCHED_FIFO):
#
#   docker compose -f docker-compose.yml -f docker-compose.rt.yml up
#
# The router's, the simulator's and the controller's containers get a cpu cgroup directly below the root
# one (cgroup_parent "/", outside Docker's /docker, whose budget is 0) with a real-time budget of their own:
# cpu_rt_runtime microseconds of SCHED_FIFO time per cpu_rt_period on each CPU. What exceeds it waits for
# the next period (the kernel's RT throttling), so a runaway loop cannot take the machine. The budgets
# together must fit in the root's (/proc/sys/kernel/sched_rt_runtime_us, 950000 of 1000000 by default,
# i.e. 95 ms per 100 ms: the defaults below take all of it, for one project), minus what other cgroups
# already hold: a container whose budget does not fit is refused at start ("invalid argument" writing
# cpu.rt_runtime_us); lower ESB_RT_RUNTIME_* to run two projects at once. A budget that is exceeded stalls
# its service until the next period: the shares follow what each uses (docs/docker.md, "Real time in containers"; a
# shorter period with the same shares throttled far more often). No daemon change is needed. On cgroup v2
# hosts (RT group scheduling is then off) the plain docker-compose.yml suffices: do not add this file.

services:
  router:
    cgroup_parent: /
    cpu_rt_period: 100ms
    cpu_rt_runtime: ${ESB_RT_RUNTIME_ROUTER:-20ms}      # forwarding, camera frames included; its threads share both CPUs
  simulator:
    cgroup_parent: /
    cpu_rt_period: 100ms
    cpu_rt_runtime: ${ESB_RT_RUNTIME_SIMULATOR:-25ms}   # per period: 25 % of each CPU
  controller:
    cgroup_parent: /
    cpu_rt_period: 100ms
    cpu_rt_runtime: ${ESB_RT_RUNTIME_CONTROLLER:-50ms}  # the solver, and its spin before each state: one thread
