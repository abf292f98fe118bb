"""Soundness of the execution + stop tubes (DESIGN rule 8), by sampling.

A robot executes its inputs (anything in the execution hull: the candidate, the input it
applies now, the command still in flight, stopping) until a stop begins: at the command's
expiry, or earlier (a HOLD). Then its actuator follows the stop manoeuvre: either the
extreme of the configured envelope (hold for the lag, then decelerate at exactly a, α)
or a first-order lag toward zero that snaps to rest below a threshold (the simulated
platforms). Every sampled state must lie in the time-interval set of its step, and the
state at rest after the tube's end must lie in the last set.
"""

from __future__ import annotations

import numpy as np
import pytest
from _sim import boundary_initial, simulate

from shared.reach import (
    Disc,
    ReachConfig,
    RobotReachSpec,
    StopManoeuvre,
    Zonotope,
    candidate_tube,
    committed_tube,
    contains_points,
)

DT = 0.1
SUB = 20
CFG = ReachConfig(dt=DT, steps=15)
W = np.array([0.06, 0.05, 0.08])
XR = np.array([0.03, 0.03, 0.02])
STOP = StopManoeuvre(decel=0.8, omega_decel=1.0, lag=0.12)


def _spec(**kw) -> RobotReachSpec:
    base = dict(robot_id="r", footprint=Disc(0.3), v_max=1.0, omega_max=1.0, v_cruise=0.4, dv=0.05,
                domega=0.05, disturbance=tuple(W), x_radius=tuple(XR), current_input=(0.2, 0.1),
                executing=((0.3, -0.2),), stop=STOP)
    base.update(kw)
    return RobotReachSpec(**base)


def _signals(rng, T, K, n_exec, spec, cand, plant, kappa=None):
    """(v, ω, w) of T sampled runs over K substeps; the stop starts at a random substep."""
    h = DT / SUB
    pts = np.array([cand, spec.current_input, *spec.executing, (0.0, 0.0)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    d = np.array([spec.dv, spec.domega])
    k_exec = n_exec * SUB
    # Half the runs stop exactly at the expiry, the rest at a random earlier time (HOLD).
    k_stop = np.where(rng.random(T) < 0.5, k_exec, rng.integers(0, k_exec + 1, size=T))
    block = rng.choice([1, 5, 25], size=T)
    act = np.zeros((T, K, 2))
    cur = np.tile(np.asarray(spec.current_input, float), (T, 1))
    target = rng.uniform(lo, hi, size=(T, 2))
    tau = np.array([0.12, 0.10])
    snap = 0.02
    start = np.zeros((T, 2))
    for j in range(K):
        stopping = j >= k_stop
        switch = (j % block == 0) & ~stopping
        if switch.any():
            vert = rng.random((T, 2)) < 0.7
            pick = np.where(vert, np.where(rng.random((T, 2)) < 0.5, lo, hi), rng.uniform(lo, hi, size=(T, 2)))
            target = np.where(switch[:, None], pick, target)
        # Execution: a first-order lag between points of the hull stays in the hull.
        ex = target + (cur - target) * np.exp(-h / tau)
        first = j == k_stop
        start = np.where(first[:, None], cur, start)
        s = (j - k_stop) * h
        if plant == "envelope":
            rate = np.array([STOP.decel, STOP.omega_decel])
            mag = np.maximum(0.0, np.abs(start) - rate * np.maximum(0.0, s - STOP.lag)[:, None])
            st = np.sign(start) * mag
        else:
            st = cur * np.exp(-h / tau)
            st = np.where(np.abs(st) < snap, 0.0, st)
        cur = np.where(stopping[:, None], st, ex)
        act[:, j] = cur
    moving = np.abs(act).sum(axis=-1) > 0
    noise = d * rng.choice([-1.0, 1.0], size=(T, K, 2)) * rng.random((T, 1, 1))
    v = act[..., 0] + noise[..., 0] * moving
    om = act[..., 1] + noise[..., 1] * moving
    if kappa is not None:
        # A stopping car keeps its wheels where they were: it turns only while it rolls,
        # along the curvature it had when the stop began (up to its steering limit).
        with np.errstate(divide="ignore", invalid="ignore"):
            curv = np.where(np.abs(start[:, 0]) > 1e-9, start[:, 1] / start[:, 0], 0.0)
        curv = np.clip(curv, -kappa, kappa)[:, None]
        stopping = np.arange(K)[None, :] >= k_stop[:, None]
        om = np.where(stopping, curv * v + noise[..., 1] * moving, om)
    w = W * rng.choice([-1.0, 1.0], size=(T, K, 3)) * moving[..., None]
    return v, om, w


@pytest.mark.parametrize("plant", ["envelope", "lag"])
@pytest.mark.parametrize("cand", [(0.4, 0.3), (0.0, 0.9), (0.35, -0.6)])
def test_executing_then_stopping_never_leaves_the_tube(plant, cand, rng: np.random.Generator) -> None:
    spec = _spec()
    x0 = np.array([1.0, -0.5, 0.4])
    tube = candidate_tube(x0, spec, cand, CFG, t_start=0.0)
    n, n_exec = tube.n_steps, tube.exec_steps
    assert n_exec is not None and 1 <= n_exec < n, "the horizon holds the execution and the stop"
    T, K = 300, n * SUB
    v, om, w = _signals(rng, T, K + 2 * SUB, n_exec, spec, cand, plant)
    # At standstill (after the tube's end) nothing moves the robot any more.
    assert np.all(v[:, K:] == 0.0) and np.all(om[:, K:] == 0.0)
    traj = simulate(boundary_initial(rng, T, x0, XR), v, om, w, DT / SUB)
    for k in range(n):
        pts = traj[:, k * SUB : (k + 1) * SUB + 1].reshape(-1, 3)
        inside = contains_points(Zonotope(tube.centers[0, k], tube.generators[0, k]), pts, tol=1e-12)
        assert inside.all(), f"{(~inside).sum()} states escape step {k} of {n} (stop from {n_exec})"
    rest = traj[:, K:].reshape(-1, 3)
    assert contains_points(Zonotope(tube.centers[0, -1], tube.generators[0, -1]), rest, tol=1e-12).all()


COMMIT = ReachConfig(dt=DT, steps=15, commit_steps=4)


@pytest.mark.parametrize("plant", ["envelope", "lag"])
@pytest.mark.parametrize("cand", [(0.4, 0.3), (0.0, 0.9), (0.6, -0.2)])
def test_a_short_commitment_then_the_stop_never_leaves_the_tube(plant, cand, rng: np.random.Generator) -> None:
    """Passive safety (issue 12): the tube verifies `commit_steps` of execution and then the
    stop manoeuvre to standstill; a robot that stops at the commitment's end (or earlier)
    stays inside every step, and at rest inside the last set."""
    spec = _spec()
    x0 = np.array([0.5, 0.2, -0.3])
    tube = candidate_tube(x0, spec, cand, COMMIT, t_start=0.0)
    n, n_exec = tube.n_steps, tube.exec_steps
    assert n_exec == 4 and n > n_exec, "execution is the commitment; the stop follows it"
    T, K = 300, n * SUB
    v, om, w = _signals(rng, T, K + 2 * SUB, n_exec, spec, cand, plant)
    assert np.all(v[:, K:] == 0.0) and np.all(om[:, K:] == 0.0)
    traj = simulate(boundary_initial(rng, T, x0, XR), v, om, w, DT / SUB)
    for k in range(n):
        pts = traj[:, k * SUB : (k + 1) * SUB + 1].reshape(-1, 3)
        inside = contains_points(Zonotope(tube.centers[0, k], tube.generators[0, k]), pts, tol=1e-12)
        assert inside.all(), f"{(~inside).sum()} states escape step {k} of {n} (stop from {n_exec})"
    rest = traj[:, K:].reshape(-1, 3)
    assert contains_points(Zonotope(tube.centers[0, -1], tube.generators[0, -1]), rest, tol=1e-12).all()


def test_executing_past_the_commitment_escapes_the_short_tube(rng: np.random.Generator) -> None:
    """The check can fail: a robot whose watchdog does not stop it at the commitment's end
    (it keeps the command 0.6 s longer, then stops) leaves the verified sets. This is why
    the packet's validity must end where the execution phase ends."""
    spec = _spec(current_input=(0.4, 0.0), executing=())
    x0 = np.array([0.0, 0.0, 0.0])
    cand = (0.4, 0.0)
    tube = candidate_tube(x0, spec, cand, COMMIT, t_start=0.0)
    n = tube.n_steps
    late = tube.exec_steps + 6
    K = (late + 10) * SUB
    v, om, w = _signals(rng, 200, K, late, _spec(current_input=(0.4, 0.0), executing=()), cand, "envelope")
    v[:, : late * SUB] = 0.4  # executes the command at full speed until the late stop
    om[:, : late * SUB] = 0.0
    traj = simulate(np.tile(x0, (200, 1)), v, om, np.zeros_like(w), DT / SUB)
    escaped = 0
    for k in range(n):
        pts = traj[:, k * SUB : (k + 1) * SUB + 1].reshape(-1, 3)
        escaped += int((~contains_points(Zonotope(tube.centers[0, k], tube.generators[0, k]), pts, tol=1e-12)).sum())
    rest = traj[:, n * SUB :].reshape(-1, 3)
    escaped += int((~contains_points(Zonotope(tube.centers[0, -1], tube.generators[0, -1]), rest, tol=1e-12)).sum())
    assert escaped > 0


def test_a_car_stopping_with_any_steering_stays_in_its_tube(rng: np.random.Generator) -> None:
    spec = _spec(max_curvature=1.6, current_input=(0.3, 0.0), executing=())
    x0 = np.array([0.0, 0.0, 0.0])
    cand = (0.4, 0.2)
    tube = candidate_tube(x0, spec, cand, CFG)
    n = tube.n_steps
    assert tube.exec_steps is not None
    v, om, w = _signals(rng, 300, n * SUB, tube.exec_steps, spec, cand, "envelope", kappa=1.6)
    traj = simulate(boundary_initial(rng, 300, x0, XR), v, om, w, DT / SUB)
    for k in range(n):
        pts = traj[:, k * SUB : (k + 1) * SUB + 1].reshape(-1, 3)
        inside = contains_points(Zonotope(tube.centers[0, k], tube.generators[0, k]), pts, tol=1e-12)
        assert inside.all(), f"{(~inside).sum()} states escape step {k} of {n}"


def test_a_tube_without_the_stop_phase_is_escaped_by_the_coast_down(rng: np.random.Generator) -> None:
    """The check can fail: the old held-input tube ends at the expiry, the coast-down after
    it lies outside every verified set (the injected fault the stop phase removes)."""
    spec = _spec(stop=None)
    x0 = np.array([0.0, 0.0, 0.0])
    cand = (0.4, 0.0)
    tube = candidate_tube(x0, spec, cand, CFG)
    assert tube.n_steps == CFG.steps
    K = CFG.steps * SUB
    v, om, w = _signals(rng, 200, K + 8 * SUB, CFG.steps, _spec(), cand, "lag")
    traj = simulate(np.tile(x0, (200, 1)), v, om, w, DT / SUB)
    after = traj[:, K + SUB :].reshape(-1, 3)
    last = Zonotope(tube.centers[0, -1], tube.generators[0, -1])
    assert not contains_points(last, after, tol=1e-12).all()


def test_committed_tube_covers_every_unexpired_command_and_its_stop(rng: np.random.Generator) -> None:
    spec = _spec(current_input=(0.25, 0.0), executing=())
    x0 = np.array([0.0, 0.0, 0.0])
    cmds = [(0.4, 0.3), (0.3, -0.2)]
    tube = committed_tube(x0, spec, cmds, exec_until=0.8, config=CFG, t_start=0.0, min_steps=10)
    assert np.isinf(tube.t1[-1]), "at standstill the last set holds for ever"
    n = tube.n_steps
    v, om, w = _signals(rng, 300, n * SUB, 8, _spec(current_input=(0.25, 0.0), executing=((0.3, -0.2),)),
                        (0.4, 0.3), "envelope")
    traj = simulate(boundary_initial(rng, 300, x0, XR), v, om, w, DT / SUB)
    for k in range(n):
        pts = traj[:, k * SUB : (k + 1) * SUB + 1].reshape(-1, 3)
        assert contains_points(Zonotope(tube.centers[0, k], tube.generators[0, k]), pts, tol=1e-12).all()
