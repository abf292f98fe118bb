# D2 — two robots meet head-on in a 2.5 m corridor (issue 12, deadlock).
# Both drive along the corridor's centre line toward each other's start and meet in the
# middle. The corridor
# is wide enough for both side by side only if one of them moves over: sound and live
# outcome: one robot yields (sidesteps toward a wall or backs off, every motion
# verified), the other passes it, then the first goes on; both reach their goals with
# no contact. Without precedence both stop about 1.1 m apart and wait for ever.
name: D2
description: Two robots head-on in a 2.5 m corridor (inter-robot deadlock).
cycles: 3000
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, -0.06], [12.06, -0.06]]}   # south: the corridor's floor is 2.5 m wide
  - {segment: [[-0.06, 2.56], [12.06, 2.56]]}     # north
  - {segment: [[0.0, -0.12], [0.0, 2.62]]}       # west end
  - {segment: [[12.0, -0.12], [12.0, 2.62]]}       # east end
floor:
  - {name: corridor, polygon: [[0, 0], [12, 0], [12, 2.5], [0, 2.5]]}
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [12, 0], [12, 2.5], [0, 2.5]]]
  known_objects: all
robots:
  - id: go2
    platform: go2
    start: {x: 1.5, y: 1.25, theta: 0.0}
    goal: [10.5, 1.25]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 10.5, y: 1.25, theta: 3.14159}
    goal: [1.5, 1.25]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
