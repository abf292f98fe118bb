# P1 — a person pacing 4.5-5 m away, beside the robots' way (issue 12).
# Both robots cross a 12 m x 9 m lab from west to east. A person walks back and forth
# 4.5-5 m ahead-left of the Go2, which starts looking at them (3.5-4.35 m from its lane,
# 5-5.85 m from the SVEA's). Before issue 12 the person's inflation (1.5 m/s over a 1.5 s
# tube plus the scene's age, and the perception terms at 5 m) reached both lanes.
name: P1
description: >-
  Person pacing 4.5-5 m from the robots' path while both robots cross the room (dynamic
  obstacle in view for much of the run, never on the way).
cycles: 1200
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [12.06, 0.0]]}
  - {segment: [[-0.06, 9.0], [12.06, 9.0]]}
  - {segment: [[0.0, 0.0], [0.0, 9.0]]}
  - {segment: [[12.0, 0.0], [12.0, 9.0]]}
doors: []
floor:
  - {name: lab, polygon: [[0, 0], [12, 0], [12, 9], [0, 9]]}
hazards: []
objects:
  - {name: table_1, kind: table, center: [3.0, 7.5], size: [1.4, 0.6], height: 0.75}
pedestrians:
  - name: pacer
    waypoints: [[4.45, 6.0], [3.8, 6.85]]
    speed: 0.8
    start_time: 0.0
    behaviour: scripted
    loop: true
    radius: 0.25
    height: 1.7
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [12, 0], [12, 9], [0, 9]]]
  known_objects: all
robots:
  - id: go2
    platform: go2
    start: {x: 1.5, y: 2.5, theta: 0.55}
    goal: [9.5, 2.5]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
    v_max: 0.6
    omega_max: 1.0
  - id: svea
    platform: svea
    start: {x: 1.5, y: 1.0, theta: 0.0}
    goal: [9.5, 1.0]
    footprint_radius: 0.30
    v_max: 0.6
    omega_max: 1.0
