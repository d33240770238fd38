# The paper's experiment (Notomista et al., Section VI-G) on the UFACTORY xArm 7, timeline as paper_short.yaml.
# Targets are offsets from where the arm's start (esb_robots.catalog) puts the end effector: p1 and p2 0.3 m
# apart, so that p1 < p2 < v and its swap conflict; z3 lowers the elbow (link3) by about 5 cm.
name: paper_xarm7
model: xarm7
description: The paper's stacks (p1 < v, p1 < z3 < v, p1 < p2 < v, p2 < p1 < v) on the UFACTORY xArm 7, 33 s.

tasks:
  - {name: p1, type: position, frame: ee, target: [0.3, 0.15, 0.5], k: 1.0}
  - {name: p2, type: position, frame: ee, target: [0.3, -0.15, 0.42], k: 1.0}
  - {name: z3, type: coordinate, frame: link3, axis: z, target: 0.5, k: 100}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1], k: 10}

safety:
  - name: joint_limits   # 5 deg inside the arm's own limits
    type: joint_limits
    lower_deg: [-355, -113, -355, -6, -355, -92, -355]
    upper_deg: [355, 115, 355, 220, 355, 175, 355]
    k: 4

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: "p1 < v"}
  - {time: 9, stack: "p1 < z3 < v"}
  - {time: 17, stack: "p1 < p2 < v"}
  - {time: 25, stack: "p2 < p1 < v"}

until: 33
