# W1 — a lane the camera never looks at, with furniture in it (issue 8).
# The Go2 works in the north room; the SVEA's lane lies behind a partition the camera
# cannot see through, and a cabinet the map does not know stands in it. The map knows
# the walls and declares only the north room known-free. Sound outcome: the SVEA waits
# (unobserved_space) and never touches the cabinet. The old corridor (map floor minus
# the current frame) drove it into the cabinet.
name: W1
description: Unobserved lane with unmapped furniture; the camera robot works elsewhere.
cycles: 450
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [10.06, 0.0]]}
  - {segment: [[-0.06, 6.0], [10.06, 6.0]]}
  - {segment: [[0.0, 0.0], [0.0, 6.0]]}
  - {segment: [[10.0, 0.0], [10.0, 6.0]]}
  - {segment: [[1.0, 2.6], [10.0, 2.6]], thickness: 0.12}   # partition: lane south of it, open at the west end
floor:
  - {name: room, polygon: [[0, 2.6], [10, 2.6], [10, 6], [0, 6]]}
  - {name: lane, polygon: [[0, 0], [10, 0], [10, 2.6], [0, 2.6]]}
objects:
  - {name: cabinet_lane, kind: cabinet, center: [4.6, 1.2], size: [0.6, 1.0], height: 1.2}
  - {name: chair_room, kind: chair, center: [6.5, 5.2], size: [0.5, 0.5], height: 0.9}
map:
  # Site rule for people: nobody stands or steps unseen onto the mapped floor (this
  # scenario is about static objects the camera has not seen; W3 and W5 are about people).
  known_free_clears_people: true
  known_free: [[[0, 2.6], [10, 2.6], [10, 6], [0, 6]]]
  known_objects: [chair_room]
robots:
  - id: go2
    platform: go2
    start: {x: 1.5, y: 4.3, theta: 0.0}
    goal: [8.5, 4.3]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 1.2, y: 1.2, theta: 0.0}
    goal: [8.8, 1.2]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
