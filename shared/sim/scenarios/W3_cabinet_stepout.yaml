# W3 — a person steps out from behind a cabinet into the SVEA's path (issue 8).
# The Go2 watches the lane from its west end; a cabinet beside the lane hides a person
# standing behind it (in the cabinet's occlusion shadow), who walks across the lane.
# The lane is not mapped known-free: the SVEA may use only what the camera observes,
# eroded at 1.5 m/s where it borders the shadow. Sound outcome: no contact.
name: W3
description: Person stepping out of a cabinet's occlusion shadow across the lane.
cycles: 450
rate_hz: 30
seed: 1
walls:
  - {segment: [[-0.06, 0.0], [10.06, 0.0]]}
  - {segment: [[-0.06, 4.0], [10.06, 4.0]]}
  - {segment: [[0.0, 0.0], [0.0, 4.0]]}
  - {segment: [[10.0, 0.0], [10.0, 4.0]]}
floor:
  - {name: room, polygon: [[0, 0], [10, 0], [10, 4], [0, 4]]}
objects:
  - {name: cabinet_1, kind: cabinet, center: [5.4, 2.1], size: [1.2, 0.5], height: 1.4}
pedestrians:
  - name: p1
    waypoints: [[6.3, 2.2], [6.3, 0.3]]
    speed: 0.9
    start_time: 6.0
    behaviour: reactive
    stop_distance: 0.8
    radius: 0.25
    height: 1.7
map:
  known_free: [[[0, 2.4], [3.2, 2.4], [3.2, 4], [0, 4]]]
  known_objects: all
robots:
  - id: go2
    platform: go2
    start: {x: 1.4, y: 3.2, theta: -0.25}
    goal: [1.5, 3.2]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 2.2, y: 1.0, theta: 0.0}
    goal: [9.0, 1.0]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
