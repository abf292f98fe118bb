# W4 — a doorway the camera robot has not looked through yet (issue 8).
# Room A is mapped known-free; room B beyond the doorway is not, and a box the map does
# not know stands just behind the doorway on the SVEA's way. The Go2 first walks to its
# post facing away; then the reasoner's view request turns it toward the doorway.
# Sound outcome: the SVEA waits until the camera has looked, and never touches the box.
name: W4
description: Unobserved room behind a doorway, with an unmapped box behind it.
cycles: 450
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [12.06, 0.0]]}
  - {segment: [[-0.06, 5.0], [12.06, 5.0]]}
  - {segment: [[0.0, 0.0], [0.0, 5.0]]}
  - {segment: [[12.0, 0.0], [12.0, 5.0]]}
  - {segment: [[6.0, 0.0], [6.0, 1.2]]}       # partition, below the doorway
  - {segment: [[6.0, 3.0], [6.0, 5.0]]}       # partition, above it
floor:
  - {name: room_a, polygon: [[0, 0], [6, 0], [6, 5], [0, 5]]}
  - {name: room_b, polygon: [[6, 0], [12, 0], [12, 5], [6, 5]]}
objects:
  - {name: box_b, kind: box, center: [7.3, 2.1], size: [0.6, 0.6], height: 0.8}
map:
  # Site rule for people: nobody stands or steps unseen onto the mapped floor (this
  # scenario is about static objects the camera has not seen; W3 and W5 are about people).
  known_free_clears_people: true
  known_free: [[[0, 0], [6, 0], [6, 5], [0, 5]]]
robots:
  - id: go2
    platform: go2
    start: {x: 2.0, y: 2.9, theta: 1.57}
    goal: [2.0, 3.7]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 3.2, y: 1.7, theta: 0.0}
    goal: [10.0, 2.1]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
