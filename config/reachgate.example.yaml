# reachgate settings: every field with its default (the paper's lab).
# Load with REACHGATE_CONFIG=config/reachgate.example.yaml or `--config`; environment
# variables REACHGATE_<FIELD> (nested with __, e.g. REACHGATE_SYNC__MAX_AGE=0.3) win over it.
# Units: metres, radians, seconds. Regenerate: see README "Configuration".
broker_url: mqtt://127.0.0.1:1883
mqtt_username: null
# TLS, with an mqtts:// broker_url: CA of the broker's certificate (null: system store),
# optional client certificate + key.
mqtt_ca_file: null
mqtt_cert_file: null
mqtt_key_file: null
log_level: info
log_dir: null
max_payload: 2097152
# The team file (config/team.yaml, format in shared/team.py): when set, the robots below
# come from it instead (give one or the other, not both).
team_file: null
robots:
  go2:
    platform: go2
    camera: true
    footprint_radius: 0.35
    v_max: 1.0
    omega_max: 1.0
    v_cruise: 0.4
    dv: 0.05
    domega: 0.05
    disturbance: [0.06, 0.05, 0.08]
    max_curvature: null
    goal: null
    rates: {odom: 50.0, imu: 100.0, state: 10.0, camera: 10.0}
    # Public keys of the command service this robot accepts signed commands from
    # (README "Command signatures"); [] = unauthenticated, development only.
    command_public_keys: []
    adapter: {kind: sim}
    credentials: null
    localisation: {sigma_xy: 0.02, sigma_theta: 0.01}
    camera_calibration: null
    # Stop manoeuvre the platform guarantees (null: the platform's default, here
    # {decel: 2.0, omega_decel: 3.0, lag_s: 0.15}); every tube ends with it at standstill.
    stop: null
  svea:
    platform: svea
    camera: false
    footprint_radius: 0.32
    v_max: 1.0
    omega_max: 0.8
    v_cruise: 0.4
    dv: 0.05
    domega: 0.05
    disturbance: [0.06, 0.05, 0.08]
    max_curvature: 1.6
    goal: null
    rates: {odom: 50.0, imu: 100.0, state: 10.0, camera: 10.0}
    # Public keys of the command service this robot accepts signed commands from
    # (README "Command signatures"); [] = unauthenticated, development only.
    command_public_keys: []
    adapter: {kind: sim}
    credentials: null
    localisation: {sigma_xy: 0.02, sigma_theta: 0.01}
    camera_calibration: null
    stop: null  # SVEA default {decel: 1.5, omega_decel: 3.0, lag_s: 0.2}
sync:
  rate_hz: 30.0
  tolerance: {odom: 0.05, imu: 0.05, camera: 0.05, state: 0.25}
  max_age: 0.25
  max_future: 0.05
  frame_wait: 0.05
  buffer: 16
scene:
  backend: pixels
  ollama_host: 'http://127.0.0.1:11434'
  ollama_model: 'qwen2.5vl:7b'
  # Model latency, timeouts, scene expiry and T_valid are checked together at start-up
  # (shared/budget.py): e.g. expected_latency_s·(1 + 1/max_in_flight) + frame age ≤ scene expiry.
  timeout_s: 1.2
  expected_latency_s: 0.5
  max_in_flight: 1
  share_group: scene
  ollama_seed: 0
  ollama_temperature: 0.0
  ollama_num_predict: 1024
  ollama_num_ctx: 8192
  ollama_keep_alive: 30m
  warm_up: true
  warm_up_timeout_s: 120.0
  image_factor: 28
  image_min_pixels: 3136
  image_max_pixels: 1003520
  script: null
  extra_latency_s: 0.0
  border_tolerance_px: 4.0
  max_width: 1920
  max_height: 1200
  black_level: 16.0
  max_future_s: 0.05
geometry:
  camera:
    camera_id: front
    width: 640
    height: 480
    fx: 500.0
    fy: 500.0
    cx: 320.0
    cy: 240.0
    distortion: []
    mount_xyz: [0.25, 0.0, 0.4]
    mount_ypr: [0.0, 0.35, 0.0]
    max_range_m: 8.0
  camera_file: null
  map:
    # The site map (issue 8): without it nothing is free until a camera has seen it.
    workspace: null        # older name of one known-free polygon
    known_free: []         # floor free of static objects (people: see world_model.known_free_clears_people)
    walls: []              # never traversable; people do not come through them
    obstacles: []
    hazards: []
    goal: null
    goal_radius: 0.3
  conversion:
    projection:
      priors:
        classes:
          person:
            depth_m: 0.45
            typical_width_m: [0.4, 0.7]
            plausible_width_m: [0.15, 1.5]
            dynamic: true
            aliases: [human, pedestrian, people, man, woman, child]
          chair:
            depth_m: 0.55
            typical_width_m: [0.4, 0.7]
            plausible_width_m: [0.15, 1.5]
            dynamic: false
            aliases: [stool, armchair, office chair]
          cabinet:
            depth_m: 0.5
            typical_width_m: [0.4, 1.2]
            plausible_width_m: [0.15, 3.0]
            dynamic: false
            aliases: [shelf, bookshelf, locker, drawer]
          table:
            depth_m: 0.8
            typical_width_m: [0.6, 1.8]
            plausible_width_m: [0.25, 4.0]
            dynamic: false
            aliases: [desk, bench]
          wall:
            depth_m: 0.2
            typical_width_m: [0.5, 10.0]
            plausible_width_m: [0.05, 30.0]
            dynamic: false
            aliases: [partition, pillar, column]
          door:
            depth_m: 0.1
            typical_width_m: [0.7, 1.0]
            plausible_width_m: [0.3, 2.5]
            dynamic: false
            aliases: [closed door, doorway]
          box:
            depth_m: 0.4
            typical_width_m: [0.2, 0.8]
            plausible_width_m: [0.05, 2.0]
            dynamic: false
            aliases: [carton, package, crate, bin, trash can]
          robot:
            depth_m: 0.6
            typical_width_m: [0.3, 0.8]
            plausible_width_m: [0.15, 1.5]
            dynamic: true
            aliases: [car, vehicle, svea, go2, dog]
          unknown:
            depth_m: 0.6
            typical_width_m: [0.2, 1.0]
            plausible_width_m: [0.05, 5.0]
            dynamic: true   # the most dangerous class: must be dynamic
            aliases: [object, obstacle]
      reprojection: {quantisation_px: 0.5, box_jitter_px: 3.0}
      truncation_margin_px: 2.0
      truncation_extension_m: 0.3
      horizon_margin_px: 1.0
      min_polygon_area_m2: 0.0001
      max_footprint_area_m2: 40.0
      min_image_area_px2: 1.0
    inflation: {k_sigma: 3.0, k_e: 1.0, k_alpha: 1.0, r_perc_base: 0.15, r_margin: 0.05, pipeline_delay_s: 0.0,
      pedestrian_speed_mps: 1.5, horizon_s: 0.0, quad_segs: 4}
    scene_expiry_s: 3.0
    clock_tolerance_s: 0.05
    goal_radius_m: 0.3
    path_resolution_m: 0.15
    path_max_cells: 12000
    assume_blind_zone_free: true
    carve_unlabelled_floor: false
    robot_association_m: 0.6
    min_free_area_m2: 0.001
    world_model:
      enabled: true
      known_free_clears_people: false  # true: a site rule, nobody steps unseen onto known_free floor (README, "World model")
      memory_horizon_s: 30.0
      pedestrian_speed_mps: null   # null: inflation.pedestrian_speed_mps
      people_lookahead_s: 3.0      # observed floor kept free of people this long (≥ scene_expiry_s)
      observed_range_m: null       # null: camera.max_range_m
      bucket_s: 1.0
      absent_share: 0.6
      max_obstacles: 48
      max_hazards: 24
      wall_gap_m: 0.18
      team_shadow_m: 3.0
      team_shadow_margin_m: 0.2
      detection_range_m: null      # null: camera.max_range_m + 3 (fused sightings, shared/geometry/fusion.py)
      self_margin_m: 0.03
    path_clearance_m: 0.15
    progress_min_gain_m: 0.5       # no path to the goal, perceived furniture alone in the way: drive as near as is free; null: wait
    unobserved_lookahead_m: 1.5
    # Tracked people (issue 12): velocity with a sound bound under these assumptions.
    tracking: {enabled: true, accel_mps2: 1.0, window_s: 3.0, max_gap_s: 1.0, labels: [person],
      max_footprint_radius_m: 0.6}
  map_only: null
  map_rate_hz: 5.0
reasoner:
  backend: rules
  ollama_host: 'http://127.0.0.1:11434'
  ollama_model: 'qwen3:8b'
  timeout_s: 1.0
  ollama_seed: 0
  ollama_temperature: 0.0
  ollama_num_predict: 256
  ollama_num_ctx: 4096
  ollama_keep_alive: 30m
  warm_up: true
  warm_up_timeout_s: 120.0
  extra_latency_s: 0.0
  lookahead_m: 2.0
  goal_tolerance_m: 0.35
  # Precedence between robots whose ways meet (issue 12): clearing (the robot closer to
  # clearing the conflict goes first) or fixed (the order of `priority`); the other YIELDs.
  precedence: clearing
  priority: []
  conflict_margin_m: 0.5
  conflict_lookahead_m: 3.0
reach: {dt: 0.1, steps: 15, commit_s: 0.4, n_candidates: 9, max_order: null, dynamic_bands: 5, k_sigma: 3.0, delivery_allowance_s: 0.05,
  proposal_max_age_s: 3.0, reapproval_dwell_s: 0.3, dwell_exempt_speed_mps: 0.1, risk_obstacle_scale_m: 1.0, risk_corridor_scale_m: 0.4,
  path_lookahead_m: 1.0, turn_label_omega: 0.35, max_clock_offset_s: 0.25, max_clock_offset_error_s: 0.05,
  clock_drift_bound: 0.0001, clock_window_s: 10.0, max_future_s: 0.05,
  # YIELD, passing and the progress rule (issue 12); selection only, every motion verified.
  yield_margin_m: 0.8, yield_way_m: 4.0, turn_exit_s: 3.0, turn_probe_rad: 0.2, centre_margin_m: 0.3,
  pass_margin_m: 0.5, creep_after_cut_s: 3.0}
command: {t_valid_static: 1.5, t_valid_dynamic: 2.0, directive_rate_hz: 30.0,
  # Ed25519 private key that signs every command packet (`reachgate keys`); null = unsigned.
  signing_key_file: null}
