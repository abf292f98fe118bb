"""ROS 2 robots: a `RobotInterface` over Cyclone DDS, and rosbag2 replay.

- `settings`: the per-robot topic map (topics, types, frames, rates, odom→world
  transform, stream timeout, clock offset), plain pydantic; part of the team file.
- `convert`: ROS 2 messages ↔ the agent's readings (stamps, frames, covariance → σ,
  cmd_vel), pure functions over any object with the ROS 2 field layout (cyclonedds IDL
  instances here, `rosbags` messages in replay).
- `messages`: the ROS 2 wire types as cyclonedds IDL structs (imports cyclonedds).
- `dds`: `Ros2Robot`, the adapter (imports cyclonedds).
- `bag`: recorded odometry/IMU/images of a rosbag2 as `RobotInterface`s (imports rosbags).

Only `messages` and `dds` import cyclonedds, only `bag` imports rosbags; both are
optional extras (`reachgate[ros2]`). Nothing here decides whether a command is fresh or
safe: the agent's guard and watchdog do, unchanged. The adapter only refuses to move a
robot whose own measurements have gone silent.
"""
