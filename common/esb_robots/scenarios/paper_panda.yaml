# The paper's experiment (Notomista et al., Section VI-G) on the Franka Emika Panda, timeline as paper_short.yaml.
# Targets are offsets from where the arm's start (esb_robots.catalog) puts the end effector: p1 and p2 0.3 m
# apart, so that p1 < p2 < v and its swap conflict; z3 lowers the elbow (panda_link4) by about 5 cm.
name: paper_panda
model: panda
description: The paper's stacks (p1 < v, p1 < z3 < v, p1 < p2 < v, p2 < p1 < v) on the Franka Emika Panda, 33 s.

tasks:
  - {name: p1, type: position, frame: ee, target: [0.32, 0.15, 0.72], k: 1.0}
  - {name: p2, type: position, frame: ee, target: [0.32, -0.15, 0.62], k: 1.0}
  - {name: z3, type: coordinate, frame: panda_link4, axis: z, target: 0.55, k: 100}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1], k: 10}

safety:
  - name: joint_limits   # 5 deg inside the arm's own limits
    type: joint_limits
    lower_deg: [-161, -96, -161, -171, -161, 4, -161]
    upper_deg: [161, 96, 161, -9, 161, 210, 161]
    k: 4

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: "p1 < v"}
  - {time: 9, stack: "p1 < z3 < v"}
  - {time: 17, stack: "p1 < p2 < v"}
  - {time: 25, stack: "p2 < p1 < v"}

until: 33
