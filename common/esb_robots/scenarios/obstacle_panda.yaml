# A position target behind a box on the panda: p moves the hand 0.3 m to its left, from where the arm's start
# (esb_robots.catalog) puts it; the box stands in the straight path, a little below it, so the arm goes over
# it with d >= d_min = 3 cm (the box is an obstacle kept away from by a `distance` safety task: hard rows, docs/collision.md).
name: obstacle_panda
model: panda
description: The panda's hand goes over a box to a target 0.3 m to its left, 11 s.

obstacles:   # the world's (esb_core.obstacles): the simulator shows them, distance tasks name them
  - {name: box, shape: box, size: [0.04, 0.02, 0.04], position: [0.437, 0.15, 0.581]}

tasks:
  - {name: p, type: position, frame: ee, target: [0.437, 0.3, 0.666], k: 20.0, gain: 2.0}

safety:
  - {name: joint_limits, type: joint_limits, lower_deg: [-161, -96, -161, -171, -161, 4, -161], upper_deg: [161, 96, 161, -9, 161, 210, 161], k: 4}
  - {name: box, type: distance, obstacle: box, d_min: 0.03, gain: 5.0}

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: p}

until: 11
