"""`SimulatedRobot`: the RobotInterface seam (services/agent/robot.py) over a `World`.

The agent drives a simulated robot exactly as it drives a real one: it reads odometry,
IMU and camera frames and applies velocities. Measurements are the world's truth seen
through noisy sensors:

- odometry pose = true pose + a correlated localisation error (Ornstein-Uhlenbeck per
  axis, stationary σ = `odom_sigma_xy` / `odom_sigma_theta`, correlation time
  `odom_correlation_s`); the same σ is reported in `sigma_xy` / `sigma_theta`, so the
  gate's r_loc is honest. Twist = realised (v, ω) + white noise (`odom_sigma_v`).
- IMU: yaw rate and body accelerations (forward: dv/dt; lateral: v·ω) + white noise.
- camera (camera robots only): a frame rendered at the robot's TRUE pose at capture
  time, at most one per camera period (scenario `rates.camera`); JPEG bytes.

Sensor noise comes from a generator of its own, so reading sensors never perturbs the
dynamics; the same sequence of calls at the same simulated times gives the same data.
This module never reads the system clock.
"""

from __future__ import annotations

import math

import numpy as np

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from shared.sim.render import FrameRenderer
from shared.sim.world import World


class SimulatedRobot:
    """One scenario robot. `platform` is "go2" or "svea"."""

    def __init__(self, world: World, robot_id: str, *, renderer: FrameRenderer | None = None) -> None:
        self.world = world
        self.robot_id = robot_id
        self.spec = world.scenario.robot(robot_id)
        self.platform: str = self.spec.platform
        self.noise = world.scenario.noise_for(robot_id)
        index = world.robot_ids.index(robot_id)
        seq = np.random.SeedSequence(entropy=world.sensor_seed.entropy, spawn_key=(*world.sensor_seed.spawn_key, 1000 + index))
        self._rng = np.random.default_rng(seq)
        self._err = np.zeros(3)
        self._err_t: float | None = None
        self._frame_k = -1
        self._renderer = renderer
        if self.spec.camera and renderer is None:
            self._renderer = FrameRenderer(world.scenario, robot_id)
        #: Simulated time and true pose of the last captured frame (ground truth, for the
        #: runner's report and for tests; an agent must not use these).
        self.last_frame_stamp: float | None = None
        self.last_frame_true_pose: tuple[float, float, float] | None = None
        self.frames_captured = 0

    # -- RobotInterface -------------------------------------------------------------

    def read_odometry(self) -> OdometryReading:
        err = self._pose_error()
        x, y, th = self.world.true_pose(self.robot_id)
        v, om = self.world.true_twist(self.robot_id)
        nv = self.noise.odom_sigma_v
        return OdometryReading(
            x=x + float(err[0]), y=y + float(err[1]),
            theta=_wrap(th + float(err[2])),
            v=v + nv * float(self._rng.standard_normal()),
            omega=om + nv * float(self._rng.standard_normal()),
            sigma_xy=self.noise.odom_sigma_xy, sigma_theta=self.noise.odom_sigma_theta,
        )

    def read_imu(self) -> ImuReading:
        st = self.world.true_state(self.robot_id)
        n = self.noise
        g = self._rng.standard_normal(3)
        return ImuReading(
            yaw_rate=st.omega + n.imu_sigma_yaw_rate * float(g[0]),
            accel_x=st.accel + n.imu_sigma_accel * float(g[1]),
            accel_y=st.v * st.omega + n.imu_sigma_accel * float(g[2]),
        )

    def capture_frame(self) -> CameraImage | None:
        """A new JPEG frame if a camera period has begun since the last one, else None."""
        if self._renderer is None:
            return None
        now = self.world.now
        k = int(math.floor(now * self.world.scenario.rates.camera + 1e-9))
        if k <= self._frame_k:
            return None
        self._frame_k = k
        pose = self.world.true_pose(self.robot_id)
        jpeg = self._renderer.render_jpeg(self.world, pose=pose, frame_index=k)
        self.last_frame_stamp = now
        self.last_frame_true_pose = pose
        self.frames_captured += 1
        cal = self._renderer.calibration
        return CameraImage(jpeg=jpeg, width=cal.width, height=cal.height, camera_id=cal.camera_id)

    def apply_velocity(self, v: float, omega: float) -> None:
        self.world.set_command(self.robot_id, v, omega)

    # -- internals ------------------------------------------------------------------

    def _pose_error(self) -> np.ndarray:
        n = self.noise
        sig = np.array([n.odom_sigma_xy, n.odom_sigma_xy, n.odom_sigma_theta])
        now = self.world.now
        if self._err_t is None:
            self._err = sig * self._rng.standard_normal(3)
        elif now > self._err_t:
            a = math.exp(-(now - self._err_t) / n.odom_correlation_s)
            self._err = a * self._err + sig * math.sqrt(1.0 - a * a) * self._rng.standard_normal(3)
        self._err_t = now
        return self._err


def make_robots(world: World) -> dict[str, SimulatedRobot]:
    """One SimulatedRobot per scenario robot, keyed by id."""
    return {rid: SimulatedRobot(world, rid) for rid in world.robot_ids}


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
