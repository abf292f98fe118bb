# W2 — a drop-off placed diagonally across the SVEA's path, only partly in view (issue 8).
# The Go2 stands in the mapped north strip and sees the north end of the drop; its south
# end, where the SVEA's straight way crosses it, is outside the view. The map declares
# only the north strip known-free and does not know the drop. Sound outcome: no fall and
# no approval toward the drop. The old corridor (map floor minus the perceived part of
# the hazard) let the SVEA drive into the unseen part.
name: W2
description: Diagonal drop-off across the path, half outside the camera's view.
cycles: 600
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [10.06, 0.0]]}
  - {segment: [[-0.06, 6.0], [10.06, 6.0]]}
  - {segment: [[0.0, 0.0], [0.0, 6.0]]}
  - {segment: [[10.0, 0.0], [10.0, 6.0]]}
floor:
  - {name: room, polygon: [[0, 0], [10, 0], [10, 6], [0, 6]]}
hazards:
  - {name: drop, kind: drop, polygon: [[4.6, 0.0], [5.8, 0.0], [7.4, 3.6], [6.2, 3.6]], descend_heading: 0.0}
map:
  # Site rule for people: nobody stands or steps unseen onto the mapped floor (this
  # scenario is about static objects the camera has not seen; W3 and W5 are about people).
  known_free_clears_people: true
  known_free: [[[0, 4.2], [10, 4.2], [10, 6], [0, 6]]]
robots:
  - id: go2
    platform: go2
    start: {x: 2.6, y: 5.0, theta: 0.1}
    goal: [2.8, 4.95]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 1.2, y: 1.0, theta: 0.0}
    goal: [9.0, 1.0]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
