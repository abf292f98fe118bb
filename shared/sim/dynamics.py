"""True platform dynamics of the simulated robots (deliberately NOT the gate's model).

The reach gate verifies candidates against a unicycle with bounded input error and
disturbance (DESIGN.md). The simulated platforms move differently, so that a run
measures whether the gate's over-approximation holds against a plant it does not know:

- SVEA (`BicycleState`): kinematic bicycle (Ackermann) referenced at the rear axle,
  wheelbase L. A commanded (v, ω) becomes a steering angle δ_c = atan(ω·L / v), limited
  to ±steer_max; speed and steering follow first-order lags (τ_v, τ_steer, plus a
  steering-rate limit), so the realised curvature tan(δ)/L lags the commanded one and
  saturates at tan(steer_max)/L. At v = 0 the steering holds its last command.
- Go2 (`UnicycleSlipState`): unicycle with first-order lags on v and ω, plus a lateral
  slip velocity (Ornstein-Uhlenbeck, clipped at 2.5σ) and forward / yaw disturbances.

Every random draw comes from the `numpy.random.Generator` passed to `step`; given the
same generator state and inputs, `step` is deterministic. Units: m, rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shared.sim.scenario import Dynamics, RobotSpec


@dataclass(frozen=True)
class DynamicsParams:
    """Resolved true dynamics of one robot (platform defaults + scenario overrides)."""

    platform: str
    v_max: float
    omega_max: float
    wheelbase: float = 0.32
    steer_max: float = 0.5
    steer_rate_max: float = 3.0
    tau_v: float = 0.15
    tau_steer: float = 0.12
    tau_omega: float = 0.1
    slip_sigma: float = 0.0
    speed_sigma: float = 0.0
    yaw_sigma: float = 0.0
    #: Correlation time of the slip / disturbance processes, s.
    noise_tau: float = 0.3
    #: Standstill: commanded zero and the lagged speed / yaw rate below these, the
    #: platform is at rest (brake, motor hold), so a stop ends in finite time.
    standstill_v: float = 0.05
    standstill_omega: float = 0.05


#: Platform defaults; a scenario's `robots[].dynamics` overrides any of them.
PLATFORM_DEFAULTS: dict[str, Dynamics] = {
    "svea": Dynamics(wheelbase=0.32, steer_max=0.5, steer_rate_max=3.0, tau_v=0.18,
                     tau_steer=0.12, tau_omega=0.1, slip_sigma=0.0, speed_sigma=0.008,
                     yaw_sigma=0.005),
    "go2": Dynamics(wheelbase=0.32, steer_max=0.5, steer_rate_max=3.0, tau_v=0.12,
                    tau_steer=0.12, tau_omega=0.10, slip_sigma=0.012, speed_sigma=0.01,
                    yaw_sigma=0.015),
}


def resolve_params(spec: RobotSpec) -> DynamicsParams:
    base = PLATFORM_DEFAULTS[spec.platform].model_dump()
    over = {k: v for k, v in spec.dynamics.model_dump().items() if v is not None}
    merged = {**base, **over}
    return DynamicsParams(platform=spec.platform, v_max=spec.v_max, omega_max=spec.omega_max, **merged)


def _ou(x: float, sigma: float, tau: float, dt: float, rng: np.random.Generator) -> float:
    """Exact Ornstein-Uhlenbeck update with stationary σ, clipped at 2.5σ (bounded)."""
    if sigma <= 0.0:
        return 0.0
    a = math.exp(-dt / tau)
    x = a * x + sigma * math.sqrt(1.0 - a * a) * float(rng.standard_normal())
    return max(-2.5 * sigma, min(2.5 * sigma, x))


def _lag(x: float, target: float, tau: float, dt: float) -> float:
    # Exact discretisation of ẋ = (target − x)/τ for a held target.
    return target + (x - target) * math.exp(-dt / tau)


def _braked(x: float, target: float, tau: float, dt: float, standstill: float) -> float:
    """`_lag`, except that a commanded zero ends at rest once below `standstill`."""
    y = _lag(x, target, tau, dt)
    return 0.0 if target == 0.0 and abs(y) < standstill else y


@dataclass
class PlatformState:
    """Common true state: pose, realised body twist, forward acceleration."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    omega: float = 0.0
    lateral_v: float = 0.0
    accel: float = 0.0
    cmd_v: float = 0.0
    cmd_omega: float = 0.0
    _noise: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)

    def set_command(self, v: float, omega: float, params: DynamicsParams) -> None:
        self.cmd_v = max(-params.v_max, min(params.v_max, float(v)))
        self.cmd_omega = max(-params.omega_max, min(params.omega_max, float(omega)))

    def propose(self, dt: float, params: DynamicsParams, rng: np.random.Generator) -> PlatformState:
        raise NotImplementedError


@dataclass
class BicycleState(PlatformState):
    """SVEA: kinematic bicycle at the rear axle; `steer` is the realised wheel angle."""

    steer: float = 0.0
    steer_cmd: float = 0.0
    v_lag: float = 0.0

    def propose(self, dt: float, p: DynamicsParams, rng: np.random.Generator) -> BicycleState:
        n_speed = _ou(self._noise[0], p.speed_sigma, p.noise_tau, dt, rng)
        n_yaw = _ou(self._noise[1], p.yaw_sigma, p.noise_tau, dt, rng)
        if abs(self.cmd_v) > 1e-3:
            steer_cmd = math.atan(self.cmd_omega * p.wheelbase / self.cmd_v)
        else:
            steer_cmd = self.steer_cmd  # a stationary car keeps its wheels where they were
        steer_cmd = max(-p.steer_max, min(p.steer_max, steer_cmd))
        target = _lag(self.steer, steer_cmd, p.tau_steer, dt)
        max_step = p.steer_rate_max * dt
        steer = self.steer + max(-max_step, min(max_step, target - self.steer))
        v = _braked(self.v_lag, self.cmd_v, p.tau_v, dt, p.standstill_v)
        v_real = v + (n_speed if abs(v) > 1e-3 else 0.0)
        omega = v_real * math.tan(steer) / p.wheelbase + (n_yaw if abs(v) > 1e-3 else 0.0)
        th_mid = self.theta + 0.5 * omega * dt
        return BicycleState(
            x=self.x + v_real * math.cos(th_mid) * dt,
            y=self.y + v_real * math.sin(th_mid) * dt,
            theta=_wrap(self.theta + omega * dt),
            v=v_real, omega=omega, lateral_v=0.0, accel=(v - self.v_lag) / dt,
            cmd_v=self.cmd_v, cmd_omega=self.cmd_omega, _noise=[n_speed, n_yaw, 0.0],
            steer=steer, steer_cmd=steer_cmd, v_lag=v,
        )


@dataclass
class UnicycleSlipState(PlatformState):
    """Go2: unicycle with lagged v, ω and a lateral slip velocity in the body frame."""

    v_lag: float = 0.0
    omega_lag: float = 0.0

    def propose(self, dt: float, p: DynamicsParams, rng: np.random.Generator) -> UnicycleSlipState:
        n_speed = _ou(self._noise[0], p.speed_sigma, p.noise_tau, dt, rng)
        n_yaw = _ou(self._noise[1], p.yaw_sigma, p.noise_tau, dt, rng)
        slip = _ou(self._noise[2], p.slip_sigma, p.noise_tau, dt, rng)
        v_lag = _braked(self.v_lag, self.cmd_v, p.tau_v, dt, p.standstill_v)
        om_lag = _braked(self.omega_lag, self.cmd_omega, p.tau_omega, dt, p.standstill_omega)
        moving = abs(v_lag) > 1e-3 or abs(om_lag) > 1e-3
        v = v_lag + (n_speed if moving else 0.0)
        omega = om_lag + (n_yaw if moving else 0.0)
        lat = slip if moving else 0.0
        th_mid = self.theta + 0.5 * omega * dt
        c, s = math.cos(th_mid), math.sin(th_mid)
        return UnicycleSlipState(
            x=self.x + (v * c - lat * s) * dt,
            y=self.y + (v * s + lat * c) * dt,
            theta=_wrap(self.theta + omega * dt),
            v=v, omega=omega, lateral_v=lat, accel=(v_lag - self.v_lag) / dt,
            cmd_v=self.cmd_v, cmd_omega=self.cmd_omega, _noise=[n_speed, n_yaw, slip],
            v_lag=v_lag, omega_lag=om_lag,
        )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def initial_state(spec: RobotSpec) -> PlatformState:
    s = spec.start
    if spec.platform == "svea":
        return BicycleState(x=s.x, y=s.y, theta=s.theta)
    return UnicycleSlipState(x=s.x, y=s.y, theta=s.theta)
