# Short variant of paper.yaml (same tasks and stacks, timeline compressed) for tests.
# The robot experiment of Notomista et al., Section VI-G: the stack timeline of eq. (56).
name: paper_short
description: paper.yaml with the timeline compressed to 33 s.
model: iiwa7

tasks:
  - {name: p1, type: position, frame: ee, target: [0.3, 0.2, 0.8], k: 1.0}
  - {name: p2, type: position, frame: ee, target: [0.3, -0.2, 0.7], k: 1.0}
  - {name: z3, type: coordinate, frame: link3, axis: z, target: 0.45, k: 100}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1], k: 10}

safety:
  - name: joint_limits
    type: joint_limits
    lower_deg: [-165, -115, -165, -115, -165, -115, -165]
    upper_deg: [165, 115, 165, 115, 165, 115, 165]
    k: 4

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: "p1 < v"}
  - {time: 9, stack: "p1 < z3 < v"}
  - {time: 17, stack: "p1 < p2 < v"}
  - {time: 25, stack: "p2 < p1 < v"}

until: 33
