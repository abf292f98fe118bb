"""Reach gate facade: verify one robot's candidates once per cycle.

Pure function, no I/O: the reach service calls :func:`verify_robot` with the
robot's own state, spec and the scene's compiled constraints, and publishes
what it returns.  It never returns ``decision == "SAFE"`` without a chosen
candidate whose three predicates (η_obs, η_cor, η_int, paper eq. 12) all held
on a sound tube (paper eq. 13).  Missing information fails closed: a corridor
of ``None`` means "unknown", giving REPLAN with reason ``no_corridor``.

Frames and units: world frame, metres, radians, seconds (absolute times).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array, nonnegative, positive_float, positive_int
from ._errors import ReachInputError
from .candidates import MODES, generate_candidates, select_best
from .decision import REPLAN, SAFE, STOP, Certificate, certify
from .footprint import Disc, Rectangle
from .predicates import CompiledCorridor, CompiledObstacles, _eta_int, _slice_result, eta_cor, eta_obs
from .tube import DEFAULT_DISTURBANCE, Tube, _reach_tube

__all__ = ["GateResult", "ReachConfig", "RobotReachSpec", "other_robot_tube", "other_robot_tubes", "verify_robot", "verify_robots"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class RobotReachSpec:
    """Per-robot model data: footprint, input limits and uncertainty.

    ``dv``/``domega`` are the half-widths of the input intervals around the
    commanded (v, ω) [m/s, rad/s]; ``disturbance`` are the rate bounds W
    (m/s, m/s, rad/s); ``x_radius`` the localisation half-widths (m, m, rad).
    """

    robot_id: str
    footprint: Disc | Rectangle
    v_max: float
    omega_max: float
    v_cruise: float
    dv: float
    domega: float
    disturbance: tuple[float, float, float] = DEFAULT_DISTURBANCE
    x_radius: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not isinstance(self.robot_id, str) or not self.robot_id:
            raise ReachInputError("robot_id", "a non-empty string", repr(self.robot_id))
        if not isinstance(self.footprint, (Disc, Rectangle)):
            raise ReachInputError("footprint", "a Disc or a Rectangle", type(self.footprint).__name__)
        positive_float(self.v_max, "v_max")
        positive_float(self.omega_max, "omega_max")
        positive_float(self.v_cruise, "v_cruise")
        for name in ("dv", "domega"):
            nonnegative(as_float_array(getattr(self, name), name), name)
        nonnegative(as_float_array(self.disturbance, "disturbance", shape=(3,)), "disturbance")
        nonnegative(as_float_array(self.x_radius, "x_radius", shape=(3,)), "x_radius")


@dataclass(frozen=True)
class ReachConfig:
    """Gate parameters (paper defaults: N = 15 steps of Δt = 0.1 s, 9 arcs).

    ``max_order`` reduces the stored 3-D sets (None: keep all 2N + 5
    generators; the gate only tests the 2-D sets, so reducing them costs time
    and buys nothing here).  ``pos_generators`` is the Girard order of the 2-D
    position sets before the footprint is added.
    """

    dt: float = 0.1
    steps: int = 15
    n_candidates: int = 9
    max_order: int | None = None
    pos_generators: int = 6
    time_agnostic_int: bool = False

    def __post_init__(self) -> None:
        positive_float(self.dt, "dt")
        positive_int(self.steps, "steps")
        positive_int(self.n_candidates, "n_candidates")
        if self.max_order is not None and positive_int(self.max_order, "max_order") < 3:
            raise ReachInputError("max_order", "an integer >= 3 or None", self.max_order)
        if positive_int(self.pos_generators, "pos_generators") < 2:
            raise ReachInputError("pos_generators", "an integer >= 2", self.pos_generators)

    @property
    def horizon(self) -> float:
        """T = N Δt [s]."""
        return self.dt * self.steps


@dataclass(frozen=True, eq=False)
class GateResult:
    """Outcome of one gate evaluation for one robot.

    Attributes:
        robot_id: the verified robot.
        decision: "SAFE", "REPLAN" or "STOP" (paper eq. 13 over the candidate set:
            SAFE if any candidate is SAFE; else REPLAN if any is REPLAN; else STOP).
        reason: machine-readable reason of the deciding certificate.
        chosen_index / chosen_input: the selected SAFE candidate, None otherwise.
        tube: the chosen candidate's tube, or the most informative one (B = 1).
        inputs: (B, 2) all candidate inputs.
        certificates: one per candidate.
        verdicts: one verdict string per candidate.
        candidate_tubes: tubes of all candidates (B).
    """

    robot_id: str
    decision: str
    reason: str
    chosen_index: int | None
    chosen_input: tuple[float, float] | None
    tube: Tube
    inputs: FloatArray
    certificates: tuple[Certificate, ...]
    verdicts: tuple[str, ...] = field(default=())
    candidate_tubes: Tube | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (no set arrays)."""
        return {
            "robot_id": self.robot_id,
            "decision": self.decision,
            "reason": self.reason,
            "chosen_index": self.chosen_index,
            "chosen_input": None if self.chosen_input is None else list(self.chosen_input),
            "inputs": [[float(v), float(w)] for v, w in self.inputs],
            "verdicts": list(self.verdicts),
            "certificates": [c.to_dict() for c in self.certificates],
        }


def _state(state: ArrayLike) -> FloatArray:
    q = as_float_array(state, "state", shape=(3,), min_ndim=1)
    if q.ndim != 1:
        raise ReachInputError("state", "shape (3,) = (p_x, p_y, θ)", f"shape {q.shape}")
    return q


def _tube_for(
    q: FloatArray, u: FloatArray, du: FloatArray, spec: RobotReachSpec, config: ReachConfig, t_start: float
) -> Tube:
    return _reach_tube(
        q,
        u,
        np.asarray(spec.x_radius, np.float64),
        du,
        np.asarray(spec.disturbance, np.float64),
        float(config.dt),
        int(config.steps),
        spec.footprint,
        config.max_order,
        int(config.pos_generators),
        float(t_start),
    )


def _check_scene(obstacles: Any, corridor: Any, config: Any) -> None:
    if not isinstance(obstacles, CompiledObstacles):
        raise ReachInputError("obstacles", "CompiledObstacles (from compile_obstacles)", type(obstacles).__name__)
    if corridor is not None and not isinstance(corridor, CompiledCorridor):
        raise ReachInputError("corridor", "CompiledCorridor or None", type(corridor).__name__)
    if not isinstance(config, ReachConfig):
        raise ReachInputError("config", "a ReachConfig", type(config).__name__)


def _check_others(others: Any) -> list[tuple[str, Tube]]:
    out = []
    for j, item in enumerate(others):
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], Tube)):
            raise ReachInputError(f"others[{j}]", "a (robot_id, Tube) pair", type(item).__name__)
        out.append((str(item[0]), item[1]))
    return out


def _check_request(state: Any, spec: Any, mode: Any, goal: Any) -> tuple[FloatArray, FloatArray | None]:
    q = _state(state)
    if not isinstance(spec, RobotReachSpec):
        raise ReachInputError("spec", "a RobotReachSpec", type(spec).__name__)
    if mode not in MODES:
        raise ReachInputError("mode", f"one of {', '.join(MODES)}", repr(mode))
    g = None if goal is None else as_float_array(goal, "goal", shape=(2,), min_ndim=1).reshape(2)
    return q, g


def verify_robot(
    state: ArrayLike,
    spec: RobotReachSpec,
    mode: str,
    goal: ArrayLike | None,
    obstacles: CompiledObstacles,
    corridor: CompiledCorridor | None,
    others: Sequence[tuple[str, Tube]],
    config: ReachConfig,
    *,
    t_now: float = 0.0,
) -> GateResult:
    """Verify the candidates of one robot for one cycle (paper Alg. 1, eqs. 11-13).

    Args:
        state: (p_x, p_y, θ) of this robot at ``t_now``, world frame.
        spec: this robot's footprint, limits and uncertainty.
        mode: the reasoner's proposal (one of :data:`~shared.reach.candidates.MODES`).
        goal: goal point (x, y) or None.
        obstacles: inflated obstacles O⁺, compiled once per scene.
        corridor: safe corridor, compiled once per scene; None = unknown → fail closed.
        others: (robot_id, tube) for every command another robot may still be
            executing (see :func:`other_robot_tube`), absolute times.
        config: gate parameters.
        t_now: absolute time of ``state`` [s].
    """
    q, g = _check_request(state, spec, mode, goal)
    _check_scene(obstacles, corridor, config)
    oth = _check_others(others)
    t0 = _finite_time(t_now, "t_now")
    return _verify_batch([(q, spec, mode, g)], obstacles, corridor, oth, config, t0, exclude_self=False)[0]


def verify_robots(
    requests: Sequence[tuple[ArrayLike, RobotReachSpec, str, ArrayLike | None]],
    obstacles: CompiledObstacles,
    corridor: CompiledCorridor | None,
    committed: Sequence[tuple[str, Tube]],
    config: ReachConfig,
    *,
    t_now: float = 0.0,
) -> tuple[GateResult, ...]:
    """Verify several robots in one vectorised batch; same results as one :func:`verify_robot` each.

    ``requests`` are (state, spec, mode, goal) per robot; ``committed`` are the
    tubes of the commands robots may still be executing, keyed by robot id: a
    robot is checked against every entry whose id differs from its own.
    """
    reqs = []
    for i, item in enumerate(requests):
        if not (isinstance(item, tuple) and len(item) == 4):
            raise ReachInputError(f"requests[{i}]", "a (state, spec, mode, goal) tuple", type(item).__name__)
        q, g = _check_request(*item[:4])
        reqs.append((q, item[1], item[2], g))
    _check_scene(obstacles, corridor, config)
    oth = _check_others(committed)
    t0 = _finite_time(t_now, "t_now")
    if not reqs:
        return ()
    return _verify_batch(reqs, obstacles, corridor, oth, config, t0, exclude_self=True)


def _finite_time(t: Any, argument: str) -> float:
    try:
        x = float(t)
    except (TypeError, ValueError) as exc:
        raise ReachInputError(argument, "a finite time in seconds", repr(t)) from exc
    if not np.isfinite(x):
        raise ReachInputError(argument, "a finite time in seconds", repr(t))
    return x


def _verify_batch(
    reqs: Sequence[tuple[FloatArray, RobotReachSpec, str, FloatArray | None]],
    obstacles: CompiledObstacles,
    corridor: CompiledCorridor | None,
    others: Sequence[tuple[str, Tube]],
    config: ReachConfig,
    t_now: float,
    *,
    exclude_self: bool,
) -> tuple[GateResult, ...]:
    """Candidates of all robots → one tube batch → predicates → per-robot results."""
    inputs_l, x0_l, xr_l, du_l, W_l, groups, self_ids = [], [], [], [], [], [], []
    for q, spec, mode, g in reqs:
        u = generate_candidates(
            q, mode, v_max=spec.v_max, omega_max=spec.omega_max, v_cruise=spec.v_cruise, goal=g,
            n_candidates=config.n_candidates,
        )
        b = u.shape[0]
        inputs_l.append(u)
        x0_l.append(np.broadcast_to(q, (b, 3)))
        xr_l.append(np.broadcast_to(np.asarray(spec.x_radius, np.float64), (b, 3)))
        du_l.append(np.broadcast_to(np.array([spec.dv, spec.domega], np.float64), (b, 2)))
        W_l.append(np.broadcast_to(np.asarray(spec.disturbance, np.float64), (b, 3)))
        groups.append((b, spec.footprint))
        self_ids.extend([spec.robot_id] * b)
    u_all = np.concatenate(inputs_l)
    tubes = _reach_tube(
        np.concatenate(x0_l), u_all, np.concatenate(xr_l), np.concatenate(du_l), np.concatenate(W_l),
        float(config.dt), int(config.steps), groups, config.max_order, int(config.pos_generators), t_now,
    )
    r_obs = eta_obs(tubes, obstacles)
    r_cor = None if corridor is None else eta_cor(tubes, corridor)
    r_int = _eta_int(
        tubes, others, time_agnostic=config.time_agnostic_int, self_ids=self_ids if exclude_self else None
    )
    results = []
    start = 0
    for (q, spec, _, g), u in zip(reqs, inputs_l, strict=True):
        sl = slice(start, start + u.shape[0])
        start += u.shape[0]
        certs = certify(
            _slice_result(r_obs, sl), None if r_cor is None else _slice_result(r_cor, sl), _slice_result(r_int, sl)
        )
        results.append(_result_for(spec.robot_id, q, g, u, certs, _slice_tube(tubes, sl), config))
    return tuple(results)


def _slice_tube(t: Tube, sl: slice) -> Tube:
    return Tube(
        t0=t.t0, t1=t.t1, centers=t.centers[sl], generators=t.generators[sl], pos_centers=t.pos_centers[sl],
        pos_generators=t.pos_generators[sl], inputs=t.inputs[sl],
    )


def _result_for(
    robot_id: str,
    q: FloatArray,
    g: FloatArray | None,
    inputs: FloatArray,
    certs: tuple[Certificate, ...],
    tubes: Tube,
    config: ReachConfig,
) -> GateResult:
    verdicts = tuple(c.verdict for c in certs)
    best = select_best(inputs, certs, q, g, horizon=config.horizon)
    if best is not None:
        decision, show = SAFE, best
    else:
        replans = [i for i, v in enumerate(verdicts) if v == REPLAN]
        if replans:
            decision, show = REPLAN, replans[len(replans) // 2]
        else:
            decision = STOP
            # most informative: the candidate whose first violation comes latest
            steps = [c.step if c.step is not None else -1 for c in certs]
            show = int(np.argmax(steps))
    chosen_input = None if best is None else (float(inputs[best, 0]), float(inputs[best, 1]))
    return GateResult(
        robot_id=robot_id,
        decision=decision,
        reason=certs[show].reason,
        chosen_index=best,
        chosen_input=chosen_input,
        tube=tubes.candidate(show),
        inputs=inputs,
        certificates=certs,
        verdicts=verdicts,
        candidate_tubes=tubes,
    )


def other_robot_tube(
    state: ArrayLike,
    spec: RobotReachSpec,
    command_input: ArrayLike,
    config: ReachConfig,
    *,
    t_start: float = 0.0,
) -> Tube:
    """Tube another robot may occupy while executing its last unexpired command.

    The input intervals cover [min(0, v), max(0, v)] ± δv and
    [min(0, ω), max(0, ω)] ± δω, so a robot that slows down or stops early
    (or turns less) is still contained.
    """
    q = _state(state)
    if not isinstance(spec, RobotReachSpec):
        raise ReachInputError("spec", "a RobotReachSpec", type(spec).__name__)
    if not isinstance(config, ReachConfig):
        raise ReachInputError("config", "a ReachConfig", type(config).__name__)
    u = as_float_array(command_input, "command_input", shape=(2,), min_ndim=1).reshape(2)
    lo = np.minimum(u, 0.0) - np.array([spec.dv, spec.domega])
    hi = np.maximum(u, 0.0) + np.array([spec.dv, spec.domega])
    ts = float(t_start)
    if not np.isfinite(ts):
        raise ReachInputError("t_start", "a finite time in seconds", t_start)
    return _tube_for(q, (0.5 * (lo + hi))[None, :], (0.5 * (hi - lo))[None, :], spec, config, ts)


def other_robot_tubes(
    items: Sequence[tuple[ArrayLike, RobotReachSpec, ArrayLike]],
    config: ReachConfig,
    *,
    t_start: float = 0.0,
) -> tuple[Tube, ...]:
    """:func:`other_robot_tube` for several (state, spec, command_input) in one batch."""
    if not isinstance(config, ReachConfig):
        raise ReachInputError("config", "a ReachConfig", type(config).__name__)
    ts = _finite_time(t_start, "t_start")
    x0_l, u_l, du_l, xr_l, W_l, groups = [], [], [], [], [], []
    for i, item in enumerate(items):
        if not (isinstance(item, tuple) and len(item) == 3 and isinstance(item[1], RobotReachSpec)):
            raise ReachInputError(f"items[{i}]", "a (state, RobotReachSpec, command_input) tuple", type(item).__name__)
        q = _state(item[0])
        spec = item[1]
        cmd = as_float_array(item[2], "command_input", shape=(2,), min_ndim=1).reshape(2)
        d = np.array([spec.dv, spec.domega])
        lo = np.minimum(cmd, 0.0) - d
        hi = np.maximum(cmd, 0.0) + d
        x0_l.append(q)
        u_l.append(0.5 * (lo + hi))
        du_l.append(0.5 * (hi - lo))
        xr_l.append(np.asarray(spec.x_radius, np.float64))
        W_l.append(np.asarray(spec.disturbance, np.float64))
        groups.append((1, spec.footprint))
    if not x0_l:
        return ()
    t = _reach_tube(
        np.array(x0_l), np.array(u_l), np.array(xr_l), np.array(du_l), np.array(W_l), float(config.dt),
        int(config.steps), groups, config.max_order, int(config.pos_generators), ts,
    )
    return tuple(_slice_tube(t, slice(i, i + 1)) for i in range(len(x0_l)))
