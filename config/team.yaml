# The team: every robot of the lab in one file (format: shared/team.py). Point the
# settings at it with `team_file: config/team.yaml` (or REACHGATE_TEAM_FILE); the gates,
# the agents and `reachgate replay` all read their robots from here.
# Units: metres, radians, seconds. Relative paths are relative to this file.
# Topic names below are examples: take yours from `ros2 topic list` on each robot.
robots:
  go2:                                  # Unitree Go2: the camera robot
    platform: go2
    camera: true
    footprint_radius: 0.35              # circumscribed radius, r_robot of eq. 4
    v_max: 1.0                          # platform limits the gate verifies against
    omega_max: 1.0
    v_cruise: 0.4
    dv: 0.05                            # input tracking uncertainty
    domega: 0.05
    disturbance: [0.06, 0.05, 0.08]     # W rates (m/s, m/s, rad/s), paper values
    localisation: {sigma_xy: 0.03, sigma_theta: 0.02}   # floor under the reported covariance
    camera_calibration: cameras/go2_front.yaml
    rates: {odom: 100, imu: 100, state: 10, camera: 20} # agent polling: >= the ROS stream rates
    credentials: {username: go2, password_env: REACHGATE_GO2_PASSWORD}
    adapter:
      kind: ros2
      domain_id: 0
      odom: {topic: /go2/odom, frame_id: odom, child_frame_id: base_link, rate_hz: 50}
      imu: {topic: /go2/imu, frame_id: imu_link, rate_hz: 100}
      camera: {topic: /go2/camera/image_raw/compressed, frame_id: camera_front, rate_hz: 10}
      cmd_vel: {topic: /go2/cmd_vel, type: Twist}
      odom_to_world: [0.0, 0.0, 0.0]    # where the Go2's odom frame sits in the site map
      stream_timeout_s: 2.0
      clock_offset_s: 0.0               # chrony-synchronised with the server
  svea:                                 # SVEA car: camera-less, Ackermann
    platform: svea
    camera: false
    footprint_radius: 0.32
    v_max: 1.0
    omega_max: 0.8
    v_cruise: 0.4
    max_curvature: 1.6                  # tan(steer_max) / wheelbase
    localisation: {sigma_xy: 0.03, sigma_theta: 0.02}
    rates: {odom: 100, imu: 100, state: 10, camera: 10}
    credentials: {username: svea, password_env: REACHGATE_SVEA_PASSWORD}
    adapter:
      kind: ros2
      domain_id: 0
      odom: {topic: /svea/odom, frame_id: odom, child_frame_id: base_link, rate_hz: 50}
      imu: {topic: /svea/imu, frame_id: imu_link, rate_hz: 100}
      cmd_vel: {topic: /svea/cmd_vel, type: TwistStamped}
      odom_to_world: [0.0, -1.2, 0.0]
      stream_timeout_s: 2.0
