# The paper's experiment (Notomista et al., Section VI-G) on the Universal Robots UR5, timeline as paper_short.yaml.
# Targets are offsets from where the arm's start (esb_robots.catalog) puts the end effector: p1 and p2 0.3 m
# apart, so that p1 < p2 < v and its swap conflict; z3 lowers the elbow (forearm_link) by about 5 cm.
name: paper_ur5
model: ur5
description: The paper's stacks (p1 < v, p1 < z3 < v, p1 < p2 < v, p2 < p1 < v) on the Universal Robots UR5, 33 s.

tasks:
  - {name: p1, type: position, frame: ee, target: [0.32, 0.17, 0.61], k: 1.0}
  - {name: p2, type: position, frame: ee, target: [0.32, -0.13, 0.51], k: 1.0}
  - {name: z3, type: coordinate, frame: forearm_link, axis: z, target: 0.46, k: 100}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1], k: 10}

safety:
  - name: joint_limits   # 5 deg inside the arm's own limits
    type: joint_limits
    lower_deg: [-355, -355, -175, -355, -355, -355]
    upper_deg: [355, 355, 175, 355, 355, 355]
    k: 4

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: "p1 < v"}
  - {time: 9, stack: "p1 < z3 < v"}
  - {time: 17, stack: "p1 < p2 < v"}
  - {time: 25, stack: "p2 < p1 < v"}

until: 33
