"""An honest fake robot: exact unicycle kinematics integrated on the agent's clock.

Implements `services.agent.robot.RobotInterface` like a real adapter would: reads return
the current estimate, `apply_velocity` changes what the robot does from now on. The
camera robot returns a real JPEG (a grey frame); tests pair it with a scripted scene
backend, so its pixels do not matter.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from shared.clock import Clock


def grey_jpeg(width: int = 640, height: int = 480, *, variant: int = 0) -> bytes:
    """A grey frame; `variant` adds sensor-like noise so consecutive frames differ (the
    scene gate refuses a frame identical to the previous one as frozen)."""
    img = np.full((height, width, 3), 127, np.uint8)
    if variant:
        noise = np.random.default_rng(variant).integers(-6, 7, size=img.shape)
        img = np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


class KinematicRobot:
    def __init__(self, clock: Clock, pose: tuple[float, float, float], *, platform: str = "generic",
                 camera: bool = False, sigma_xy: float = 0.01, sigma_theta: float = 0.005) -> None:
        self.clock = clock
        self.platform = platform
        self.x, self.y, self.theta = pose
        self.v = 0.0
        self.omega = 0.0
        self._t = clock.now()
        self._jpegs = [grey_jpeg(variant=k) for k in range(1, 5)] if camera else []
        self._frames = 0
        self.sigma_xy = sigma_xy
        self.sigma_theta = sigma_theta
        self.history: list[tuple[float, float, float]] = []  # (t, v, omega) applied

    def _advance(self) -> None:
        now = self.clock.now()
        dt = max(0.0, now - self._t)
        self._t = now
        if self.omega != 0.0:
            th1 = self.theta + self.omega * dt
            r = self.v / self.omega
            self.x += r * (math.sin(th1) - math.sin(self.theta))
            self.y -= r * (math.cos(th1) - math.cos(self.theta))
            self.theta = th1
        else:
            self.x += self.v * math.cos(self.theta) * dt
            self.y += self.v * math.sin(self.theta) * dt

    def read_odometry(self) -> OdometryReading:
        self._advance()
        return OdometryReading(self.x, self.y, self.theta, self.v, self.omega, self.sigma_xy, self.sigma_theta)

    def read_imu(self) -> ImuReading:
        self._advance()
        return ImuReading(self.omega, 0.0, 0.0)

    def capture_frame(self) -> CameraImage | None:
        if not self._jpegs:
            return None
        self._frames += 1
        return CameraImage(self._jpegs[self._frames % len(self._jpegs)], 640, 480)

    def apply_velocity(self, v: float, omega: float) -> None:
        self._advance()
        if (v, omega) != (self.v, self.omega):
            self.history.append((self.clock.now(), v, omega))
        self.v, self.omega = v, omega
