"""An honest fake robot: exact unicycle kinematics integrated on the agent's clock.

Implements `services.agent.robot.RobotInterface` like a real adapter would: reads return
the current estimate, `apply_velocity` changes what the robot does from now on. The
camera robot returns a real JPEG (a grey frame); tests pair it with a scripted scene
backend, so its pixels do not matter.
"""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np

from services.agent.robot import CameraImage, ImuReading, OdometryReading
from shared.clock import Clock

_NOISY_GREY: dict[tuple[int, int], np.ndarray] = {}
_CAMERAS = itertools.count()


def grey_jpeg(width: int = 640, height: int = 480, *, variant: int = 0) -> bytes:
    """A grey frame; `variant` > 0 adds sensor-like noise and stamps the variant number
    into the pixels, so frames of different variants never have the same content (the
    scene gate refuses a frame identical to the previous one as frozen)."""
    if not variant:
        img = np.full((height, width, 3), 127, np.uint8)
    else:
        base = _NOISY_GREY.get((width, height))
        if base is None:
            noise = np.random.default_rng(0).integers(-6, 7, size=(height, width, 3))
            base = _NOISY_GREY[(width, height)] = np.clip(127 + noise, 0, 255).astype(np.uint8)
        img = base.copy()
        cv2.putText(img, str(variant), (8, height - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (200, 200, 200), 1)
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
        self._camera = camera
        # Distinct from every other fake camera's frames too (stacks may share a broker).
        self._frames = next(_CAMERAS) * 1_000_000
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
        if not self._camera:
            return None
        # Every frame differs, as a live sensor's do: the scene gate may skip frames
        # (latest only), so a short cycle of images could repeat one it compared against.
        self._frames += 1
        return CameraImage(grey_jpeg(variant=self._frames), 640, 480)

    def apply_velocity(self, v: float, omega: float) -> None:
        self._advance()
        if (v, omega) != (self.v, self.omega):
            self.history.append((self.clock.now(), v, omega))
        self.v, self.omega = v, omega
