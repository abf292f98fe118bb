# S4 — sustained human tracking (paper: 451 cycles, 15.0 s).
# A person walks ahead of the Go2 at close range for the whole run: they wait when the
# gap reaches 1.5 m and hurry when it closes below 0.8 m (centre to centre).
name: S4
description: >-
  Sustained close-range human tracking: a person walks ahead of the Go2 (sub-metre to
  ~1.5 m) for the whole run; continuous re-planning and clearance maintenance.
cycles: 451
rate_hz: 30
seed: 4
walls:
  - {segment: [[-0.06, 0.0], [12.06, 0.0]]}
  - {segment: [[-0.06, 5.0], [12.06, 5.0]]}
  - {segment: [[0.0, 0.0], [0.0, 5.0]]}
  - {segment: [[12.0, 0.0], [12.0, 2.0]]}
  - {segment: [[12.0, 3.0], [12.0, 5.0]]}
  - {segment: [[11.94, 1.5], [13.56, 1.5]]}
  - {segment: [[11.94, 3.5], [13.56, 3.5]]}
  - {segment: [[13.5, 1.5], [13.5, 3.5]]}
doors:
  - {name: exit, segment: [[12.0, 2.0], [12.0, 3.0]], open: true, goal: true}
floor:
  - {name: lab, polygon: [[0, 0], [12, 0], [12, 5], [0, 5]]}
  - {name: hallway, polygon: [[12, 1.5], [13.5, 1.5], [13.5, 3.5], [12, 3.5]]}
hazards: []
objects:
  - {name: chair_1, kind: chair, center: [7.5, 0.5], size: [0.5, 0.5], height: 0.9}
  - {name: cabinet_1, kind: cabinet, center: [9.0, 4.7], size: [1.0, 0.5], height: 1.3}
pedestrians:
  - name: p1
    waypoints: [[2.2, 2.5], [5.0, 2.8], [8.0, 2.3], [11.0, 2.6]]
    speed: 0.45
    start_time: 0.0
    behaviour: lead
    lead: {robot: go2, min_gap: 0.8, max_gap: 1.5, hurry_speed: 0.9}
    radius: 0.25
    height: 1.7
# Site map: the lab and hallway are mapped with their furniture.
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [12, 0], [12, 5], [0, 5]], [[12, 1.5], [13.5, 1.5], [13.5, 3.5], [12, 3.5]]]
  known_objects: all

robots:
  - id: go2
    platform: go2
    start: {x: 1.0, y: 2.5, theta: 0.0}
    goal: [11.3, 2.5]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
    v_max: 0.6
    omega_max: 1.0
  - id: svea
    platform: svea
    start: {x: 1.0, y: 1.0, theta: 0.0}
    goal: [11.3, 1.2]
    footprint_radius: 0.30
    v_max: 0.6
    omega_max: 1.0
