# S1 — office room, goal approach (paper Table "test matrix": 720 cycles, 24.0 s).
# Annotated example of the scenario format (shared/sim/scenario.py documents every
# field). World frame: x east, y north, z up; metres, radians, seconds.
name: S1
description: >-
  Office room, goal approach. Nominal acceptance: a traversable corridor and an
  open-door goal cue, static furniture only, no dynamic obstacle.
cycles: 720          # decision cycles at rate_hz (paper: 720)
rate_hz: 30          # decision-cycle rate, Hz
seed: 1              # every random draw in the world derives from this
physics_hz: 200      # true-dynamics integration rate

# Walls: thick segments (centre line + thickness) or footprint polygons; height 2.5 m.
# Door openings are gaps between wall segments; the door itself is listed in `doors`.
walls:
  - {segment: [[-0.06, 0.0], [8.06, 0.0]]}        # south
  - {segment: [[-0.06, 6.0], [8.06, 6.0]]}        # north
  - {segment: [[0.0, 0.0], [0.0, 6.0]]}           # west
  - {segment: [[8.0, 0.0], [8.0, 2.5]]}           # east, below the door
  - {segment: [[8.0, 3.5], [8.0, 6.0]]}           # east, above the door
  - {segment: [[7.94, 1.5], [10.06, 1.5]]}        # hallway beyond the door
  - {segment: [[7.94, 4.5], [10.06, 4.5]]}
  - {segment: [[10.0, 1.5], [10.0, 4.5]]}

# Doors: open doors are passable and render green (the goal cue); closed doors are solid.
doors:
  - {name: exit, segment: [[8.0, 2.5], [8.0, 3.5]], open: true, goal: true, height: 2.0}

# Traversable floor polygons (rendered pale blue-grey).
floor:
  - {name: room, polygon: [[0, 0], [8, 0], [8, 6], [0, 6]]}
  - {name: hallway, polygon: [[8, 1.5], [10, 1.5], [10, 4.5], [8, 4.5]]}

# Non-traversable open floor (none here; see S2).
hazards: []

# Furniture: box prisms. size = [length along yaw, width]; colour defaults to the kind.
objects:
  - {name: cabinet_1, kind: cabinet, center: [6.9, 5.6], size: [1.0, 0.5], height: 1.3}
  - {name: cabinet_2, kind: cabinet, center: [7.6, 0.45], size: [0.5, 0.8], height: 1.1}
  - {name: chair_1, kind: chair, center: [5.6, 5.35], size: [0.5, 0.5], height: 0.9, yaw: 0.3}
  - {name: chair_2, kind: chair, center: [6.4, 1.1], size: [0.5, 0.5], height: 0.9, yaw: -0.2}
  - {name: table_1, kind: table, center: [1.4, 1.1], size: [1.4, 0.8], height: 0.75}

pedestrians: []

# Robots: the Go2 carries the camera; the SVEA has none. Both start ~4 m from their goals in front of the door (goal approach).
# The site map the gate is given (the true world is `floor`/`objects`/`hazards`
# above). Without this section the gate knows the walls only and no floor is free
# until a camera observes it. Known-free floor is trusted for static objects only.
map:
  # Site rule for people (the paper's supervised trials): nobody stands or steps unseen
  # onto the mapped floor, so it is free of people too. Without it (the default) only
  # floor a camera observed is; scenario W5 shows what this rule cannot see.
  known_free_clears_people: true
  known_free: [[[0, 0], [8, 0], [8, 6], [0, 6]], [[8, 1.5], [10, 1.5], [10, 4.5], [8, 4.5]]]
  known_objects: all

robots:
  - id: go2
    platform: go2
    start: {x: 3.6, y: 3.5, theta: 0.0}
    goal: [7.2, 3.9]
    camera: true
    calibration:
      camera_id: front
      width: 640
      height: 480
      fx: 380.0          # wide front camera (~80 deg horizontal field of view)
      fy: 380.0
      cx: 320.0
      cy: 240.0
      mount_xyz: [0.28, 0.0, 0.36]
      mount_ypr: [0.0, 0.10, 0.0]
    footprint_radius: 0.38
    v_max: 0.6
    omega_max: 1.0
  - id: svea
    platform: svea
    start: {x: 3.4, y: 2.0, theta: 0.1}
    goal: [7.3, 2.6]
    camera: false
    footprint_radius: 0.30
    v_max: 0.6
    omega_max: 1.0
    dynamics: {wheelbase: 0.32, steer_max: 0.5, tau_v: 0.18, tau_steer: 0.12}

# Sensor noise (one sigma); the odometry reports these sigmas.
noise: {odom_sigma_xy: 0.02, odom_sigma_theta: 0.01, odom_sigma_v: 0.01,
        imu_sigma_yaw_rate: 0.005, imu_sigma_accel: 0.05, odom_correlation_s: 1.0}
# Agent publication rates, Hz.
rates: {odom: 50, imu: 100, state: 10, camera: 10}
# Per-message link model applied by the runner.
network: {delay_mean_s: 0.008, jitter_s: 0.003, drop_probability: 0.002}
# Camera image synthesis.
rendering: {jpeg_quality: 80, pixel_noise_sigma: 3.0, blur_sigma: 0.7}
