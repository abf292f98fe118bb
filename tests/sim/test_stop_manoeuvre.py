"""The simulated platforms keep the stop manoeuvre their configuration promises.

The gate verifies every command to standstill with the platform's configured stop
envelope (services/settings.py PLATFORM_STOP, shared/reach/stop.py). Here the true
dynamics of the simulated Go2 and SVEA (first-order lags, steering, standstill brake) are
stopped from many speeds, yaw rates and steering angles, one physics step late (a command
takes effect at the next physics tick), and must stay inside the envelope plus the
tracking slack (dv, dω) at every physics step, and be at rest by its end.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.settings import PLATFORM_STOP, RobotConfig
from shared.sim.dynamics import PLATFORM_DEFAULTS, BicycleState, DynamicsParams, UnicycleSlipState
from shared.sim.scenario import Dynamics

DT = 1.0 / 200.0
SLACK = RobotConfig()  # dv = dω = 0.05, the gate's defaults


def _params(platform: str) -> DynamicsParams:
    d: Dynamics = PLATFORM_DEFAULTS[platform]
    return DynamicsParams(platform=platform, v_max=1.0, omega_max=1.0, **d.model_dump())


def _envelope(bound: float, rate: float, lag: float, s: float) -> float:
    return max(0.0, bound - rate * max(0.0, s - lag))


def _run(state, params, v0, w0, stop, kappa=None):
    rng = np.random.default_rng(7)
    # Reach the initial speeds, then stop one physics step late.
    state.set_command(v0, w0, params)
    for _ in range(400):
        state = state.propose(DT, params, rng)
    V = abs(state.v_lag)
    W = abs(state.omega_lag) if isinstance(state, UnicycleSlipState) else 0.0
    state = state.propose(DT, params, rng)
    state.set_command(0.0, 0.0, params)
    worst = -np.inf
    s = DT
    duration = stop.lag_s + max(V / stop.decel, W / stop.omega_decel if kappa is None else 0.0)
    while s < duration + 0.5:
        state = state.propose(DT, params, rng)
        s += DT
        # The tube's stop-phase intervals: envelope of the actuator state at the stop plus
        # the tracking slack (s counts from the expiry; the stop began one step later).
        ev = _envelope(V, stop.decel, stop.lag_s, s) + SLACK.dv
        if kappa is None:
            ew = _envelope(W, stop.omega_decel, stop.lag_s, s) + SLACK.domega
        else:
            ew = kappa * ev + SLACK.domega
        if s <= duration:
            worst = max(worst, abs(state.v) - ev, abs(state.omega) - ew)
        else:
            assert state.v == 0.0 and state.omega == 0.0, f"not at rest {s - duration:.3f}s after the envelope"
    return worst


@pytest.mark.parametrize("v0", [0.05, 0.2, 0.4, 0.6, 1.0])
@pytest.mark.parametrize("w0", [-1.0, -0.3, 0.0, 0.5, 1.0])
def test_go2_stops_inside_its_configured_envelope(v0: float, w0: float) -> None:
    p = _params("go2")
    worst = _run(UnicycleSlipState(x=0.0, y=0.0, theta=0.0), p, v0, w0, PLATFORM_STOP["go2"])
    assert worst <= 1e-9


@pytest.mark.parametrize("v0", [0.05, 0.2, 0.4, 0.6, 1.0])
@pytest.mark.parametrize("w0", [-0.8, 0.0, 0.3, 0.8])
def test_svea_stops_inside_its_configured_envelope(v0: float, w0: float) -> None:
    p = _params("svea")
    kappa = 1.6  # the configured curvature limit the gate uses for the SVEA
    worst = _run(BicycleState(x=0.0, y=0.0, theta=0.0), p, v0, w0, PLATFORM_STOP["svea"], kappa=kappa)
    assert worst <= 1e-9


def test_without_the_standstill_brake_the_platform_never_comes_to_rest() -> None:
    """The check can fail: a pure first-order lag only approaches zero."""
    p = _params("go2")
    p = DynamicsParams(**{**p.__dict__, "standstill_v": 0.0, "standstill_omega": 0.0})
    with pytest.raises(AssertionError, match="not at rest"):
        _run(UnicycleSlipState(x=0.0, y=0.0, theta=0.0), p, 0.6, 0.5, PLATFORM_STOP["go2"])
