# A position target behind a box on the ur5: p moves the hand 0.3 m to its left, from where the arm's start
# (esb_robots.catalog) puts it; the box stands in the straight path, a little below it, so the arm goes over
# it with d >= d_min = 3 cm (the box is an obstacle kept away from by a `distance` safety task: hard rows, docs/collision.md).
name: obstacle_ur5
model: ur5
description: The ur5's hand goes over a box to a target 0.3 m to its left, 11 s.

obstacles:   # the world's (esb_core.obstacles): the simulator shows them, distance tasks name them
  - {name: box, shape: box, size: [0.04, 0.02, 0.04], position: [0.434, 0.17, 0.462]}

tasks:
  - {name: p, type: position, frame: ee, target: [0.434, 0.32, 0.562], k: 20.0, gain: 2.0}

safety:
  - {name: joint_limits, type: joint_limits, lower_deg: [-355, -355, -175, -355, -355, -355], upper_deg: [355, 355, 175, 355, 355, 355], k: 4}
  - {name: box, type: distance, obstacle: box, d_min: 0.03, gain: 5.0}

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: p}

until: 11
