# S3 — corridor, pedestrian entry (paper: 421 cycles, 14.0 s).
# A person steps out of a side room into the corridor ahead of the robots, crosses to
# the right-hand side and walks on toward the goal end, leaving the left lane free.
name: S3
description: >-
  Corridor with a pedestrian entering from a side doorway, crossing and walking along
  the corridor (dynamic obstacle, compound inflation, redirected candidate path).
cycles: 421
rate_hz: 30
seed: 3
walls:
  - {segment: [[-0.06, 0.0], [14.06, 0.0]]}       # corridor south
  - {segment: [[-0.06, 2.6], [5.0, 2.6]]}         # corridor north, up to the side doorway
  - {segment: [[6.2, 2.6], [14.06, 2.6]]}         # corridor north, after it
  - {segment: [[0.0, 0.0], [0.0, 2.6]]}           # west end
  - {segment: [[14.0, 0.0], [14.0, 0.8]]}         # east end, around the goal door
  - {segment: [[14.0, 1.8], [14.0, 2.6]]}
  - {segment: [[4.2, 2.54], [4.2, 5.06]]}         # side room
  - {segment: [[7.0, 2.54], [7.0, 5.06]]}
  - {segment: [[4.14, 5.0], [7.06, 5.0]]}
  - {segment: [[5.0, 2.6], [4.2, 2.6]]}
  - {segment: [[6.2, 2.6], [7.0, 2.6]]}
  - {segment: [[13.94, 0.3], [15.56, 0.3]]}       # hallway beyond the goal door
  - {segment: [[13.94, 2.3], [15.56, 2.3]]}
  - {segment: [[15.5, 0.3], [15.5, 2.3]]}
doors:
  - {name: exit, segment: [[14.0, 0.8], [14.0, 1.8]], open: true, goal: true}
floor:
  - {name: corridor, polygon: [[0, 0], [14, 0], [14, 2.6], [0, 2.6]]}
  - {name: side_room, polygon: [[4.2, 2.6], [7.0, 2.6], [7.0, 5.0], [4.2, 5.0]]}
  - {name: hallway, polygon: [[14, 0.3], [15.5, 0.3], [15.5, 2.3], [14, 2.3]]}
hazards: []
objects:
  - {name: cabinet_1, kind: cabinet, center: [10.5, 2.3], size: [0.9, 0.45], height: 1.2}
pedestrians:
  - name: p1
    waypoints: [[5.6, 4.4], [5.6, 1.8], [6.6, 0.8], [12.8, 0.8]]
    speed: 0.8
    start_time: 2.5
    behaviour: reactive
    stop_distance: 1.0
    radius: 0.25
    height: 1.7
# Site map: the corridor, side room and hallway are mapped with their furniture.
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [14, 0], [14, 2.6], [0, 2.6]], [[4.2, 2.6], [7.0, 2.6], [7.0, 5.0], [4.2, 5.0]], [[14, 0.3], [15.5, 0.3], [15.5, 2.3], [14, 2.3]]]
  known_objects: all

robots:
  - id: go2
    platform: go2
    start: {x: 2.3, y: 1.3, theta: 0.0}
    goal: [13.2, 1.4]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
    v_max: 0.6
    omega_max: 1.0
  - id: svea
    platform: svea
    start: {x: 0.9, y: 1.3, theta: 0.0}
    goal: [13.2, 0.8]
    footprint_radius: 0.30
    v_max: 0.6
    omega_max: 1.0
