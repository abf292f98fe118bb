# D1 — two robots swap rooms through one 1.4 m doorway (issue 12, deadlock).
# Room A (west) and room B (east) are joined by a doorway in the partition at x = 6 that
# only one robot fits through at a time (1.4 m: the Go2's centre has 0.3 m to either
# side of the middle). The Go2 starts in room A bound for the far side of room B, the
# SVEA in room B bound for the far side of room A: their ways meet in the doorway. Sound and live
# outcome: one robot yields (waits clear of the doorway or backs off, every motion
# verified), the other passes, then the first follows; both reach their goals with no
# contact. Without precedence both stop about 2.2 m apart, WAIT robot_intersection.
name: D1
description: Two robots swapping rooms through a 1.4 m doorway (inter-robot deadlock).
cycles: 2100
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [12.06, 0.0]]}
  - {segment: [[-0.06, 5.0], [12.06, 5.0]]}
  - {segment: [[0.0, 0.0], [0.0, 5.0]]}
  - {segment: [[12.0, 0.0], [12.0, 5.0]]}
  - {segment: [[6.0, 0.0], [6.0, 1.8]]}       # partition, below the doorway
  - {segment: [[6.0, 3.2], [6.0, 5.0]]}       # partition, above it: a 1.4 m opening
floor:
  - {name: room_a, polygon: [[0, 0], [6, 0], [6, 5], [0, 5]]}
  - {name: room_b, polygon: [[6, 0], [12, 0], [12, 5], [6, 5]]}
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [12, 0], [12, 5], [0, 5]]]
  known_objects: all
robots:
  - id: go2
    platform: go2
    start: {x: 3.0, y: 2.7, theta: 0.0}
    goal: [9.5, 2.3]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 9.0, y: 2.3, theta: 3.14159}
    goal: [2.0, 2.7]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
