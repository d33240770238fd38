# The paper's stacks (Notomista et al., Section VI-G) on the Franka Research 3, without the look-at task: no camera
# is mounted on this arm here (docs/franka.md). Timeline as paper_short.yaml. Targets are offsets from where the
# arm's start (esb_robots.fr3.DEFAULT_Q0, franka-sim's start) puts the flange: p1 and p2 0.3 m apart, so that
# p1 < p2 and its swap conflict; z3 lowers the elbow (link4) by about 5 cm.
name: fr3
model: fr3
description: The paper's stacks without the look-at task (p1, p1 < z3, p1 < p2, p2 < p1) on the Franka FR3, 33 s.

tasks:
  - {name: p1, type: position, frame: ee, target: [0.50, 0.15, 0.58], k: 1.0}
  - {name: p2, type: position, frame: ee, target: [0.50, -0.15, 0.53], k: 1.0}
  - {name: z3, type: coordinate, frame: link4, axis: z, target: 0.60, k: 100}

safety:
  - name: joint_limits   # 5 deg inside the arm's data-sheet limits (esb_robots.fr3)
    type: joint_limits
    lower_deg: [-152, -97, -161, -169, -155, 37, -167]
    upper_deg: [152, 97, 161, -14, 155, 253, 167]
    k: 4

timeline:   # seconds of the robot's clock
  - {time: 0, stack: empty}
  - {time: 1, stack: "p1"}
  - {time: 9, stack: "p1 < z3"}
  - {time: 17, stack: "p1 < p2"}
  - {time: 25, stack: "p2 < p1"}

until: 33
