"""Full-horizon tube soundness in the simulated lab: roll the TRUE dynamics forward.

The gate approves a command because its tube (paper eq. 11) contains every state the
robot can reach while executing it. Checking the robot's pose against the command it
happens to be executing at sample time sees only the first ~33 ms of each tube
(commands are replaced at 30 Hz). This module checks every step instead:

for every SAFE command the robot accepted, a copy of the robot's true platform state
(`shared.sim.dynamics`, the world's own model: lag, slip, OU disturbances) taken at the
command's issue time is rolled forward at the world's physics rate, executing

1. the robot's previous actuator command until the command was received (the real
   receipt time on the simulated clock, as the agent's guard saw it),
2. the command until its expiry (the agent's watchdog wakes at t_state + T_valid on the
   robot's own clock),
3. then what the simulated agent does after expiry (`expiry_reaction`: today zero
   velocity; a stop manoeuvre once the agent has one),

and the true body is tested against the recorded step set whose time interval contains
each sample (the gate records centre-point sets, paper eq. 4, so the body is inside
set ⊕ footprint exactly when the true centre is inside the set). Samples after
the last tube step while the robot still moves are *unverified*: no set was checked for
them. That is reported, not hidden. A sample on the boundary of two steps' time
intervals belongs to both (closed intervals) and counts once, for the one with the
larger margin.

The rollout draws its disturbances from its own generator, seeded from the scenario
seed, the robot and the command, so the check is deterministic and never perturbs the
run. Contacts are not simulated in the rollout: it tests the tube (a kinematic claim),
not the world. Fault injection (`shrink`) scales every recorded set about its centre
before the test, to show that the check can fail; it never touches the gate.

Units: metres, seconds. A margin is the signed distance by which the body stays inside
a set (≥ 0 inside; < 0: a violation of that much).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shared.sim.dynamics import DynamicsParams, PlatformState

#: Below these realised speeds (m/s, rad/s) a platform counts as standing still: the
#: thresholds `shared.sim.dynamics` itself uses to switch its disturbances off.
STILL_V = 1e-3
STILL_OMEGA = 1e-3
#: A rollout stops this long after the tube's end even if the robot still creeps (s).
MAX_TAIL_S = 5.0
#: Numerical tolerance of the containment test (m).
TOLERANCE_M = 1e-9


def expiry_reaction(u: tuple[float, float], since_expiry: float) -> tuple[float, float]:
    """What the simulated agent commands `since_expiry` seconds after its watchdog found
    the command `u` expired: zero velocity (services/agent/decide.py `on_tick`). When the
    agent gains a stop manoeuvre (DESIGN rule 8), this is the one place to mirror it."""
    return (0.0, 0.0)


@dataclass(frozen=True)
class PendingRollout:
    """A SAFE command seen at issue time; the rollout runs once the run has ended."""

    robot_id: str
    cycle_id: int
    seq: int
    t_k: float
    t_valid: float
    u: tuple[float, float]
    state: PlatformState
    state_time: float
    #: Disc radius tested against the sets: the body's radius for body sets, 0 for the
    #: centre-point sets a centre-space gate records.
    radius: float
    #: Recorded step sets: (t0, t1, centre (2,), generators (m, 2)).
    steps: tuple[tuple[float, float, tuple[float, float], tuple[tuple[float, float], ...]], ...]
    #: The robot's own stamp of the state the command was computed from (robot clock).
    t_state: float | None = None


@dataclass
class RolloutResult:
    robot_id: str
    cycle_id: int
    seq: int
    delivered: bool
    #: Per tube step: samples checked, samples outside, worst margin (None: unchecked).
    checks: list[int] = field(default_factory=list)
    violations: list[int] = field(default_factory=list)
    worst_margin_m: list[float | None] = field(default_factory=list)
    #: Time (s) and path length (m) travelled after the last step while still moving.
    unverified_s: float = 0.0
    unverified_m: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _step_normals(gens: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals and support values h(n) of a 2-D zonotope ⟨0, G⟩ (G: (m, 2)): every
    facet normal, plus each generator's own direction, which closes a set whose generators
    are all parallel (a segment has no facet across its ends). |n·d| ≤ h(n) is necessary
    for containment for any n and sufficient over the facet normals, so extra normals keep
    the test exact."""
    if len(gens) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    normals = np.concatenate([np.stack([-gens[:, 1], gens[:, 0]], axis=1), gens], axis=0)
    norms = np.linalg.norm(normals, axis=1)
    keep = norms > 1e-12
    n = normals[keep] / norms[keep, None]
    return n, np.abs(n @ gens.T).sum(axis=1)


def body_margins(points: np.ndarray, radius: float, center: Sequence[float], gens: np.ndarray) -> np.ndarray:
    """Signed margin (m) of discs of `radius` at `points` (P, 2) inside the 2-D zonotope
    ⟨center, gens⟩: min over facets of h(n) − |n·(p − c)| − r. A disc lies inside a
    convex polygon iff its centre is at least r from every facet line, so this is exact
    (≥ 0 ⇔ the disc is contained). A point set (no generators) contains no disc."""
    d = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)[None, :]
    n, h = _step_normals(np.asarray(gens, dtype=float).reshape(-1, 2))
    if len(n) == 0:
        return -(np.hypot(d[:, 0], d[:, 1]) + radius)
    return np.min(h[None, :] - np.abs(d @ n.T), axis=1) - radius


def rollout(pending: PendingRollout, params: DynamicsParams, *, dt: float, received_at: float | None,
            watchdog_hz: float, seed: Sequence[int], shrink: float = 0.0,
            stop_at: float | None = None) -> RolloutResult:
    """Roll the true dynamics from `pending.state` and test every sample (see module doc).

    `stop_at`: simulated time of the agent's stop (its expiry on the robot clock, mapped
    back); None: t_k + T_valid on the simulated clock. `watchdog_hz` is kept for callers
    whose agent only checks expiry on its ticks."""
    steps = pending.steps
    n_steps = len(steps)
    res = RolloutResult(pending.robot_id, pending.cycle_id, pending.seq, delivered=received_at is not None,
                        checks=[0] * n_steps, violations=[0] * n_steps, worst_margin_m=[None] * n_steps)
    if n_steps == 0:
        return res
    rng = np.random.default_rng(np.random.SeedSequence(list(seed)))
    # A command set at time d takes effect from the physics step that starts at the last
    # tick at or before d (World.step_to then the agent's handler), so compare tick indices.
    def tick(t: float) -> int:
        return int(math.floor(t / dt + 1e-9))

    received = received_at if received_at is not None else pending.t_k
    t_stop = stop_at if stop_at is not None else pending.t_k + pending.t_valid
    j_recv, j_stop = tick(received), tick(t_stop)
    j = tick(pending.state_time)
    state = dataclasses.replace(pending.state, _noise=list(pending.state._noise))
    previous = (state.cmd_v, state.cmd_omega)
    t_end = float(steps[-1][1])
    times: list[float] = []
    xy: list[tuple[float, float]] = []
    tail_s = tail_m = 0.0
    while True:
        if j >= j_stop:
            cmd = expiry_reaction(pending.u, j * dt - t_stop)
        elif j >= j_recv:
            cmd = pending.u
        else:
            cmd = previous
        state.set_command(cmd[0], cmd[1], params)
        new = state.propose(dt, params, rng)
        j += 1
        t = j * dt
        moving = abs(new.v) > STILL_V or abs(new.omega) > STILL_OMEGA or abs(new.lateral_v) > STILL_V
        if t <= t_end + TOLERANCE_M:
            times.append(t)
            xy.append((new.x, new.y))
        elif moving or abs(state.v) > STILL_V:
            tail_s += dt
            tail_m += math.hypot(new.x - state.x, new.y - state.y)
        state = new
        if t > t_end and (j >= j_stop and not moving) or t > t_end + MAX_TAIL_S:
            break
    res.unverified_s, res.unverified_m = tail_s, tail_m
    if not times:
        return res
    ts = np.asarray(times)
    pts = np.asarray(xy)
    best = np.full(len(ts), -np.inf)
    owner = np.full(len(ts), -1)
    scale = 1.0 - shrink
    for k, (t0, t1, c, g) in enumerate(steps):
        mask = (ts >= t0 - TOLERANCE_M) & (ts <= t1 + TOLERANCE_M)
        if not mask.any():
            continue
        m = body_margins(pts[mask], pending.radius, c, scale * np.asarray(g, dtype=float).reshape(-1, 2))
        idx = np.flatnonzero(mask)
        better = m > best[idx]
        best[idx[better]] = m[better]
        owner[idx[better]] = k
    for k in range(n_steps):
        sel = owner == k
        if sel.any():
            res.checks[k] = int(sel.sum())
            res.violations[k] = int((best[sel] < -TOLERANCE_M).sum())
            res.worst_margin_m[k] = float(best[sel].min())
    return res


def summarise(results: Sequence[RolloutResult], *, shrink: float = 0.0) -> dict[str, Any]:
    """Aggregate rollouts: per tube step checks / violations / worst margin, totals, the
    unverified motion after the tube, and the worst commands (see report NOTES)."""
    n = max((len(r.checks) for r in results), default=0)
    checks = [sum(r.checks[k] for r in results if k < len(r.checks)) for k in range(n)]
    viol = [sum(r.violations[k] for r in results if k < len(r.violations)) for k in range(n)]
    worst: list[float | None] = []
    for k in range(n):
        vals = [r.worst_margin_m[k] for r in results if k < len(r.worst_margin_m) and r.worst_margin_m[k] is not None]
        worst.append(min(vals) if vals else None)  # type: ignore[type-var]
    overall = [w for w in worst if w is not None]
    tails = [r.unverified_s for r in results]
    moving_after = [r for r in results if r.unverified_s > 0.0]
    bad = sorted((r for r in results if any(r.violations)),
                 key=lambda r: min(m for m in r.worst_margin_m if m is not None))
    return {
        "commands": len(results),
        "commands_not_delivered": sum(not r.delivered for r in results),
        "commands_violating": sum(1 for r in results if any(r.violations)),
        "checks": sum(checks),
        "violations": sum(viol),
        "worst_margin_m": min(overall) if overall else None,
        "per_step": {"checks": checks, "violations": viol, "worst_margin_m": worst},
        "unverified": {
            "commands_moving_after_tube": len(moving_after),
            "seconds_total": float(sum(tails)),
            "seconds_max": float(max(tails)) if tails else None,
            "distance_total_m": float(sum(r.unverified_m for r in results)),
            "distance_max_m": float(max((r.unverified_m for r in results), default=0.0)) if results else None,
        },
        "worst_commands": [{"robot_id": r.robot_id, "cycle_id": r.cycle_id, "seq": r.seq,
                            "worst_margin_m": min(m for m in r.worst_margin_m if m is not None),
                            "violations": sum(r.violations)} for r in bad[:10]],
        "shrink_tubes": shrink,
    }
