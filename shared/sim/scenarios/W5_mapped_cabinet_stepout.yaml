# W5 — a person steps from behind MAPPED furniture into map known-free floor (issue 8).
# The whole room is mapped known-free and the cabinet beside the SVEA's lane is mapped:
# the map rules out unknown static objects, not people. A person waiting behind the
# cabinet walks out into the lane and along it toward the SVEA, stopping 1 m short of
# the SVEA's start (a scripted person does not avoid a robot standing still). The Go2
# stands at its goal looking at the north wall, away from the lane; it sees almost no
# floor, so its own corridor is empty and it cannot turn to look either.
# It runs under the default, the sound rule for people: map known-free floor is free of
# people only where a camera observed it. Sound outcome: the lane is never observed, the
# SVEA WAITs (`unobserved_space`), no contact. Under the site rule the paper's scenarios
# declare (`map: {known_free_clears_people: true}`: nobody steps unseen onto the mapped
# floor), which this person breaks, the SVEA drives the unobserved lane into the person
# (a contact while moving at about 7.7 s). tests/sim/test_world_model_scenarios.py runs
# both.
name: W5
description: Person stepping from behind a mapped cabinet into map known-free floor.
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
    waypoints: [[6.3, 2.6], [6.3, 1.0], [3.2, 1.0]]
    speed: 0.8
    start_time: 4.0
    behaviour: scripted
    radius: 0.25
    height: 1.7
map:
  known_free: [[[0, 0], [10, 0], [10, 4], [0, 4]]]
  known_objects: all
robots:
  - id: go2
    platform: go2
    start: {x: 1.4, y: 3.0, theta: 1.57}
    goal: [1.4, 3.0]
    camera: true
    calibration: {fx: 380.0, fy: 380.0, mount_xyz: [0.28, 0.0, 0.36], mount_ypr: [0.0, 0.10, 0.0]}
    footprint_radius: 0.38
  - id: svea
    platform: svea
    start: {x: 2.2, y: 1.0, theta: 0.0}
    goal: [9.0, 1.0]
    footprint_radius: 0.30
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}
