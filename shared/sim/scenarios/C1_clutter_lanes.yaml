# C1 — a room with 10 pieces of furniture and 2.4 m lanes (issue 12).
# Two rows of five unmapped pieces (cabinets, tables, boxes, a chair) split a 12 × 8.4 m
# room into three east-west lanes 2.4 m wide. The map knows the walls and declares the
# lanes known-free (trusted for static objects: nothing stands in a lane); it does not
# know the furniture. The Go2 drives east along the middle lane, the camera-less SVEA
# along the south lane. Far furniture is seen with a large placement error; fused over
# the Go2's sightings (shared/geometry/fusion.py) it keeps the smallest, so what the Go2
# has approached stops narrowing the lanes. Sound outcome: no contact, no fall.
name: C1
description: Ten pieces of unmapped furniture in two rows, three 2.4 m lanes.
cycles: 900
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [12.06, 0.0]]}
  - {segment: [[-0.06, 8.4], [12.06, 8.4]]}
  - {segment: [[0.0, 0.0], [0.0, 8.4]]}
  - {segment: [[12.0, 0.0], [12.0, 8.4]]}
floor:
  - {name: room, polygon: [[0, 0], [12, 0], [12, 8.4], [0, 8.4]]}
objects:
  - {name: cab_s1, kind: cabinet, center: [1.5, 2.7], size: [1.2, 0.6], height: 1.2}
  - {name: table_s2, kind: table, center: [3.9, 2.7], size: [1.2, 0.6], height: 0.75}
  - {name: box_s3, kind: box, center: [6.3, 2.7], size: [0.6, 0.6], height: 0.6}
  - {name: cab_s4, kind: cabinet, center: [8.7, 2.7], size: [1.2, 0.6], height: 1.2}
  - {name: table_s5, kind: table, center: [11.1, 2.7], size: [1.2, 0.6], height: 0.75}
  - {name: table_n1, kind: table, center: [1.5, 5.7], size: [1.2, 0.6], height: 0.75}
  - {name: cab_n2, kind: cabinet, center: [3.9, 5.7], size: [1.2, 0.6], height: 1.2}
  - {name: chair_n3, kind: chair, center: [6.3, 5.7], size: [0.5, 0.5], height: 0.9}
  - {name: box_n4, kind: box, center: [8.7, 5.7], size: [0.6, 0.6], height: 0.6}
  - {name: cab_n5, kind: cabinet, center: [11.1, 5.7], size: [1.2, 0.6], height: 1.2}
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free:
    - [[0, 0], [12, 0], [12, 2.4], [0, 2.4]]
    - [[0, 3.0], [12, 3.0], [12, 5.4], [0, 5.4]]
    - [[0, 6.0], [12, 6.0], [12, 8.4], [0, 8.4]]
  known_objects: []
robots:
  - id: go2
    platform: go2
    start: {x: 1.0, y: 4.2, theta: 0.0}
    goal: [10.8, 4.2]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 1.0, y: 1.2, theta: 0.0}
    goal: [10.8, 1.2]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
