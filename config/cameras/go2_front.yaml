# Unitree Go2 front (head) camera: intrinsics, optional lens distortion, and the mount in
# the body frame (origin on the floor under the robot centre, x forward, y left, z up).
# Loaded by shared.geometry.camera.load_calibration. Replace these nominal values with a
# checkerboard calibration of the actual unit: a calibration bias shifts every projected
# footprint and is not covered by the inflation model (paper, Sec. "Semantic-to-Geometric
# Conversion").
camera_id: front
image: {width: 1280, height: 720}
# Pixels: u right, v down, origin at the top-left pixel corner.
K:
  - [920.0, 0.0, 640.0]
  - [0.0, 920.0, 360.0]
  - [0.0, 0.0, 1.0]
# OpenCV coefficients (k1, k2, p1, p2[, k3]); empty or omitted for a rectified stream.
distortion: []
# Camera position (metres) and yaw / pitch / roll (radians, pitch positive = looking
# down) in the body frame. Alternatively `matrix:` a 4x4 body<-camera-optical transform.
T_cam:
  xyz: [0.28, 0.0, 0.30]
  ypr: [0.0, 0.25, 0.0]
# Farthest floor point the projection may return, metres (shallow rays beyond carry no
# usable range).
max_range_m: 8.0
