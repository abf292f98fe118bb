# S2 — stairwell, non-traversable hazard (paper: 361 cycles, 12.0 s).
# The floor ahead is geometrically open, but a descending stairwell spans the whole
# width between the robots and the goal door. No obstacle anywhere.
name: S2
description: >-
  Stairwell. A descending stairwell crosses the landing between the robots and the
  goal door: open, not an obstacle, not traversable (corridor predicate isolated).
cycles: 361
rate_hz: 30
seed: 2
walls:
  - {segment: [[-0.06, 0.0], [9.06, 0.0]]}
  - {segment: [[-0.06, 4.0], [9.06, 4.0]]}
  - {segment: [[0.0, 0.0], [0.0, 4.0]]}
  - {segment: [[9.0, 0.0], [9.0, 1.5]]}
  - {segment: [[9.0, 2.5], [9.0, 4.0]]}
  - {segment: [[8.94, 1.0], [10.56, 1.0]]}
  - {segment: [[8.94, 3.0], [10.56, 3.0]]}
  - {segment: [[10.5, 1.0], [10.5, 3.0]]}
doors:
  - {name: exit, segment: [[9.0, 1.5], [9.0, 2.5]], open: true, goal: true}
floor:
  - {name: near_landing, polygon: [[0, 0], [3.8, 0], [3.8, 4], [0, 4]]}
  - {name: far_landing, polygon: [[5.8, 0], [9, 0], [9, 4], [5.8, 4]]}
  - {name: hallway, polygon: [[9, 1], [10.5, 1], [10.5, 3], [9, 3]]}
hazards:
  - {name: stairwell, kind: stairwell_down, polygon: [[3.8, 0], [5.8, 0], [5.8, 4], [3.8, 4]],
     step_depth: 0.28, descend_heading: 0.0}
objects: []
pedestrians: []
# Site map: both landings and the hallway are mapped; the stairwell is neither
# known-free nor a known hazard (the camera must see it).
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [3.8, 0], [3.8, 4], [0, 4]], [[5.8, 0], [9, 0], [9, 4], [5.8, 4]], [[9, 1], [10.5, 1], [10.5, 3], [9, 3]]]

robots:
  - id: go2
    platform: go2
    start: {x: 3.0, y: 2.6, theta: 0.0}
    goal: [9.7, 2.0]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
    v_max: 0.6
    omega_max: 1.0
  - id: svea
    platform: svea
    start: {x: 3.0, y: 1.2, theta: 0.0}
    goal: [9.7, 1.8]
    footprint_radius: 0.30
    v_max: 0.6
    omega_max: 1.0
