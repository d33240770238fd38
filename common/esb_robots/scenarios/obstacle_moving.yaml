# A sphere (r = 5 cm) sweeping through the iiwa7's workspace, 0.4 m either side, 20 cm below the hand, every
# 10 s, starting at one end, while the arm holds its hand where the start puts it and looks at the tag: the
# sphere is an obstacle on a sine trajectory, kept away from by a `distance` safety task (its dh/dt term): the
# arm gives way, d >= 3 cm.
name: obstacle_moving
model: iiwa7
description: The iiwa7 holds its hand and looks at the tag while a sphere sweeps past, 11 s.

obstacles:   # the world's (esb_core.obstacles): the simulator shows them, distance tasks name them
  - {name: ball, shape: sphere, size: [0.05], position: {type: sine, center: [0.574, 0.0, 0.537], amplitude: [0.0, 0.4, 0.0], frequency_hz: 0.1, phase: 1.5708}}

tasks:
  - {name: hold, type: position, frame: ee, target: [0.574, 0.0, 0.737], k: 20.0, gain: 2.0}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1], k: 10}

safety:
  - {name: joint_limits, type: joint_limits, lower_deg: [-165, -115, -165, -115, -165, -115, -165], upper_deg: [165, 115, 165, 115, 165, 115, 165], k: 4}
  - {name: ball, type: distance, obstacle: ball, d_min: 0.03, gain: 5.0}

timeline:   # simulation seconds
  - {time: 0, stack: empty}
  - {time: 1, stack: hold < v}

until: 11
