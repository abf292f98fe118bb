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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_float_array, check_finite, positive_float, positive_int
from ._errors import ReachInputError
from .candidates import MODES, generate_candidates_unchecked, select_best_unchecked
from .decision import REPLAN, SAFE, STOP, Certificate, certify
from .footprint import Disc, Rectangle
from .predicates import (
    CompiledCorridor,
    CompiledObstacles,
    StepwiseObstacles,
    eta_cor,
    eta_int_unchecked,
    eta_obs,
    slice_result,
)
from .stop import StopManoeuvre, input_schedule, stop_steps, whole_steps
from .tube import DEFAULT_DISTURBANCE, Tube, TubeBatch, reach_tube_unchecked, reach_tubes_unchecked
from .unicycle import per_step_inputs

__all__ = [
    "GateResult",
    "ReachConfig",
    "RobotReachSpec",
    "candidate_tube",
    "PlannedCandidates",
    "committed_tube",
    "committed_tubes",
    "evaluate_candidates",
    "plan_candidates",
    "other_robot_tube",
    "verify_inputs",
    "verify_robot",
]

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
    #: Largest path curvature the platform can follow (1/m), e.g. an Ackermann
    #: steering limit; candidates are clipped to |ω| ≤ κ_max·|v|. None: no limit.
    max_curvature: float | None = None
    #: The input the robot is executing now, (v, ω). A platform with actuator lag moves
    #: monotonically from it toward the new command, so each candidate's input interval
    #: covers hull(current, candidate) ± (δv, δω). None: the command takes effect at once.
    current_input: tuple[float, float] | None = None
    #: The platform's stop manoeuvre (DESIGN rule 8). Set: every candidate's tube covers
    #: executing it (with 0, the current input and `executing` in its input hull) until
    #: the command's expiry and then this manoeuvre down to standstill (:mod:`.stop`).
    #: None: the candidate's input interval is held over the horizon (no stop phase).
    stop: StopManoeuvre | None = None
    #: Commands the robot may still be executing or about to receive (approved earlier,
    #: in flight), (v, ω) each; part of every candidate's execution hull.
    executing: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.robot_id, str) or not self.robot_id:
            raise ReachInputError("robot_id", "a non-empty string", repr(self.robot_id))
        if not isinstance(self.footprint, (Disc, Rectangle)):
            raise ReachInputError(
                "footprint", "a Disc or a Rectangle", type(self.footprint).__name__
            )
        positive_float(self.v_max, "v_max")
        positive_float(self.omega_max, "omega_max")
        positive_float(self.v_cruise, "v_cruise")
        for name in ("dv", "domega"):
            check_finite(getattr(self, name), name, nonneg=True)
        check_finite(self.disturbance, "disturbance", shape=(3,), nonneg=True)
        check_finite(self.x_radius, "x_radius", shape=(3,), nonneg=True)
        if self.max_curvature is not None:
            positive_float(self.max_curvature, "max_curvature")
        if self.current_input is not None:
            check_finite(self.current_input, "current_input", shape=(2,))
        if self.stop is not None and not isinstance(self.stop, StopManoeuvre):
            raise ReachInputError("stop", "a StopManoeuvre or None", type(self.stop).__name__)
        if self.executing:
            check_finite(self.executing, "executing", shape=(None, 2), min_ndim=2)

    def execution_hull(self, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Bounds (B, 2) of the inputs the robot may apply while candidate rows `u` are
        executed: the candidate, the current input (actuator lag), every command it may
        still be executing and, with a stop manoeuvre, 0 (it may stop at any time)."""
        extra = list(self.executing)
        if self.current_input is not None:
            extra.append(self.current_input)
        if self.stop is not None:
            extra.append((0.0, 0.0))
        if extra:
            x = np.asarray(extra, np.float64)
            lo, hi = np.minimum(u, x.min(axis=0)), np.maximum(u, x.max(axis=0))
        else:
            lo, hi = u.copy(), u.copy()
        if self.max_curvature is not None:
            # A car changing gear (forward and reverse both in the hull) may briefly roll
            # one way with its wheels still steered for the other: ω = v·κ(t) then leaves
            # the hull of its endpoint inputs. Its yaw rate is still bounded by the
            # platform's curvature limit, |ω| ≤ κ·|v| (the bound the stop phase uses), so
            # such rows get ω ∈ ±κ·(V + δv), V = max |v| of the hull. Rows with one
            # direction of travel (beyond the tracking slack δv) are left as they were.
            both = (lo[:, 0] < -self.dv) & (hi[:, 0] > self.dv)
            if both.any():
                yaw = self.max_curvature * (np.maximum(-lo[:, 0], hi[:, 0]) + self.dv)
                lo[:, 1] = np.where(both, np.minimum(lo[:, 1], -yaw), lo[:, 1])
                hi[:, 1] = np.where(both, np.maximum(hi[:, 1], yaw), hi[:, 1])
        return lo, hi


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
    #: Steps of the execution phase of a candidate with a stop manoeuvre (passive safety,
    #: issue 12): the command is verified for exactly this many steps (what the agent may
    #: execute before its watchdog stops it) and then for the stop manoeuvre to
    #: standstill, so the tube has ``commit_steps`` + the stop's steps. None: the horizon
    #: ``steps`` holds both (execution = ``steps`` − the longest stop, at least one step).
    commit_steps: int | None = None
    #: Obstacles and corridor are given in centre-point space (O⁺ already inflated by the
    #: robot radius, corridor eroded by it, paper eq. 4): η_obs and η_cor then test the
    #: reference-point sets, while η_int still tests bodies (sets ⊕ footprint).
    sets_in_centre_space: bool = False

    def __post_init__(self) -> None:
        positive_float(self.dt, "dt")
        positive_int(self.steps, "steps")
        positive_int(self.n_candidates, "n_candidates")
        if self.max_order is not None and positive_int(self.max_order, "max_order") < 3:
            raise ReachInputError("max_order", "an integer >= 3 or None", self.max_order)
        if positive_int(self.pos_generators, "pos_generators") < 2:
            raise ReachInputError("pos_generators", "an integer >= 2", self.pos_generators)
        if self.commit_steps is not None:
            positive_int(self.commit_steps, "commit_steps")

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
        candidate_tubes: tubes of all candidates (B), as η_obs and η_cor tested them (with
            ``sets_in_centre_space`` the reference-point sets, without the footprint).
        body_tubes: tubes of all candidates (B) with the robot's footprint: what the
            other robots' η_int must be tested against once one is committed
            (:meth:`chosen_body_tube`). None only where the result was built without it.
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
    body_tubes: Tube | None = None

    def chosen_body_tube(self) -> Tube:
        """The chosen candidate's tube with the robot's body (B = 1): its committed tube.
        Never the reference-point view: committed tubes are tested against the other
        robots' bodies in η_int, and a point set there would leave this body out."""
        if self.chosen_index is None or self.body_tubes is None:
            raise ReachInputError("result", "a SAFE result with body tubes", f"chosen_index={self.chosen_index}")
        return self.body_tubes.candidate(self.chosen_index)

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
    q: FloatArray,
    u: FloatArray,
    du: FloatArray,
    spec: RobotReachSpec,
    config: ReachConfig,
    t_start: float,
) -> Tube:
    return reach_tube_unchecked(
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
    if not isinstance(obstacles, CompiledObstacles | StepwiseObstacles):
        raise ReachInputError(
            "obstacles", "CompiledObstacles (from compile_obstacles) or StepwiseObstacles",
            type(obstacles).__name__
        )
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


def _check_request(
    state: Any, spec: Any, mode: Any, goal: Any
) -> tuple[FloatArray, FloatArray | None]:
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
    obstacles: CompiledObstacles | StepwiseObstacles,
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
    _check_scene(obstacles, corridor, config)
    planned = plan_candidates([(state, spec, mode, goal)], config, t_now=t_now)[0]
    return evaluate_candidates(planned, obstacles, corridor, others, config)


def _finite_time(t: Any, argument: str) -> float:
    try:
        x = float(t)
    except (TypeError, ValueError) as exc:
        raise ReachInputError(argument, "a finite time in seconds", repr(t)) from exc
    if not math.isfinite(x):
        raise ReachInputError(argument, "a finite time in seconds", repr(t))
    return x


def _candidate_batch(
    reqs: Sequence[tuple[FloatArray, RobotReachSpec, str, FloatArray | None]], config: ReachConfig
) -> tuple[list[FloatArray], dict[str, Any]]:
    """Candidate inputs per robot and the stacked per-candidate tube arguments.

    `reqs` are checked requests (`_check_request`: state (3,), mode, goal), of specs and a
    config that validated their limits and `n_candidates` when they were built, so the
    candidates are generated without checking them again."""
    rows = []
    for q, spec, mode, g in reqs:
        u = generate_candidates_unchecked(q, mode, float(spec.v_max), float(spec.omega_max), float(spec.v_cruise),
                                          g, int(config.n_candidates), spec.max_curvature is None)
        rows.append((np.broadcast_to(q, (u.shape[0], 3)), spec, u))
    return _input_batch(rows, config)


def _input_batch(
    rows: Sequence[tuple[FloatArray, RobotReachSpec, FloatArray]], config: ReachConfig
) -> tuple[list[FloatArray], dict[str, Any]]:
    """Tube arguments of given inputs (B, 2) from given states (B, 3), per robot."""
    inputs_l, centres_l, x0_l, xr_l, du_l, W_l, groups = [], [], [], [], [], [], []
    specs: list[RobotReachSpec] = []
    for q, spec, u in rows:
        if spec.max_curvature is not None:
            lim = spec.max_curvature * np.abs(u[:, 0])
            u = np.stack([u[:, 0], np.clip(u[:, 1], -lim, lim)], axis=-1)
        b = u.shape[0]
        inputs_l.append(u)
        d = np.array([spec.dv, spec.domega], np.float64)
        if spec.current_input is None and spec.stop is None and not spec.executing:
            centre, du = u, np.broadcast_to(d, (b, 2))
        else:
            lo, hi = spec.execution_hull(u)
            centre, du = 0.5 * (lo + hi), 0.5 * (hi - lo) + d
        centres_l.append(centre)
        x0_l.append(np.broadcast_to(q, (b, 3)))
        xr_l.append(np.broadcast_to(np.asarray(spec.x_radius, np.float64), (b, 3)))
        du_l.append(du)
        W_l.append(np.broadcast_to(np.asarray(spec.disturbance, np.float64), (b, 3)))
        groups.append((b, spec.footprint))
        specs.append(spec)
    args = {"u": centres_l, "x0": x0_l, "xr": xr_l, "du": du_l, "W": W_l, "groups": groups,
            "nominal": inputs_l}
    if any(sp.stop is not None for sp in specs):
        _with_stop_phase(args, specs, config)
    return inputs_l, args


def _with_stop_phase(args: dict[str, Any], specs: Sequence[RobotReachSpec], config: ReachConfig) -> None:
    """Replace the held input intervals of `args` by execution + stop schedules (in place).

    With ``config.commit_steps`` set, the execution phase is exactly that many steps (the
    command's validity) and the stop phase follows, as long as the longest stop any row
    needs. Otherwise the horizon N = ``config.steps`` holds the execution phase *and* the
    stop: the command is valid for N − (longest stop phase any row needs) steps, at least
    one. Either way the tube ends at standstill (a row at standstill earlier keeps its tiny
    slack intervals, which only enlarges its sets). ``args["exec_steps"]`` records the
    execution phase."""
    extra = 0
    for spec, c, h in zip(specs, args["u"], args["du"], strict=True):
        if spec.stop is not None:
            d = np.array([spec.dv, spec.domega])
            extra = max(extra, stop_steps(c - h + d, c + h - d, spec.stop, config.dt,
                                          car_like=spec.max_curvature is not None))
    if config.commit_steps is not None:
        n_exec = int(config.commit_steps)
        n_total = n_exec + extra
    else:
        n_total = max(int(config.steps), extra + 1)
        n_exec = n_total - extra
    args["exec_steps"] = n_exec
    us, dus = [], []
    for spec, c, h in zip(specs, args["u"], args["du"], strict=True):
        b = c.shape[0]
        if spec.stop is None:
            us.append(np.broadcast_to(c[:, None, :], (b, n_total, 2)))
            dus.append(np.broadcast_to(h[:, None, :], (b, n_total, 2)))
            continue
        d = np.array([spec.dv, spec.domega])
        uc, ud = input_schedule(c - h + d, c + h - d, (spec.dv, spec.domega), n_exec, n_total,
                                config.dt, spec.stop, max_curvature=spec.max_curvature)
        us.append(uc)
        dus.append(ud)
    args["u"], args["du"] = us, dus


def verify_inputs(
    states: ArrayLike,
    spec: RobotReachSpec,
    inputs: ArrayLike,
    obstacles: CompiledObstacles | StepwiseObstacles,
    corridor: CompiledCorridor | None,
    others: Sequence[tuple[str, Tube]],
    config: ReachConfig,
    *,
    t_now: float = 0.0,
) -> tuple[Certificate, ...]:
    """Certificates of given inputs (B, 2), each from its own state (B, 3), for one robot:
    the same tubes and predicates as :func:`verify_robot`, for hypothetical states (e.g.
    the headings a turn on the spot would reach). Approves nothing by itself."""
    q = as_float_array(states, "states", shape=(None, 3), min_ndim=2)
    u = as_float_array(inputs, "inputs", shape=(None, 2), min_ndim=2)
    if q.shape[0] != u.shape[0]:
        raise ReachInputError("states", f"{u.shape[0]} states (one per input)", q.shape[0])
    if not isinstance(spec, RobotReachSpec):
        raise ReachInputError("spec", "a RobotReachSpec", type(spec).__name__)
    _check_scene(obstacles, corridor, config)
    oth = _check_others(others)
    t0 = _finite_time(t_now, "t_now")
    inputs_l, args = _input_batch([(q, spec, u)], config)
    tubes = _batch_tube([args], config, t0)
    constrained = tubes.centre_view() if config.sets_in_centre_space else tubes
    r_obs = eta_obs(constrained, obstacles)
    r_cor = None if corridor is None else eta_cor(constrained, corridor)
    r_int = eta_int_unchecked(tubes.held_at_end() if spec.stop is not None else tubes, oth,
                     time_agnostic=config.time_agnostic_int)
    return certify(r_obs, r_cor, r_int)


def _committed_interval(spec: RobotReachSpec, cmd: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Inputs a robot may apply while executing `cmd`: anything between stopping, the
    command and (with actuator lag) the input it applies now, widened by (δv, δω)."""
    d = np.array([spec.dv, spec.domega])
    lo, hi = np.minimum(cmd, 0.0), np.maximum(cmd, 0.0)
    if spec.current_input is not None:
        cur = np.asarray(spec.current_input, np.float64)
        lo, hi = np.minimum(lo, cur), np.maximum(hi, cur)
    return lo - d, hi + d


def _batch_tube(parts: Sequence[dict[str, Any]], config: ReachConfig, t_start: float) -> Tube:
    """One tube batch for the concatenation of several argument sets."""
    return _batch_tubes([parts], config, t_start)[0]


def _batch_tubes(groups: Sequence[Sequence[dict[str, Any]]], config: ReachConfig, t_start: float) -> list[Tube]:
    """One tube batch per group of argument sets (:func:`_batch_tube` of each group), with
    one propagation for all groups (:func:`~.tube.reach_tubes_unchecked`)."""
    batches, n_execs = [], []
    for parts in groups:
        batches.append(_tube_batch(parts, config))
        n_execs.append([p["exec_steps"] for p in parts if "exec_steps" in p])
    tubes = reach_tubes_unchecked(batches, float(config.dt), config.max_order, int(config.pos_generators), t_start)
    return [tube.with_exec_steps(min(n_exec)) if n_exec else tube for tube, n_exec in zip(tubes, n_execs, strict=True)]


def _tube_batch(parts: Sequence[dict[str, Any]], config: ReachConfig) -> TubeBatch:
    """The tube arguments of the concatenation of several argument sets, as per-step
    schedules (held inputs are repeated for every step)."""

    def cat(key: str) -> FloatArray:
        return np.concatenate([a for p in parts for a in p[key]])

    groups = [g for p in parts for g in p["groups"]]
    u_parts = [a for p in parts for a in p["u"]]
    du_parts = [a for p in parts for a in p["du"]]
    nominal = None
    if any(a.ndim == 3 for a in u_parts):
        # Per-step schedules: held inputs of the other parts are repeated for every step.
        n = max(a.shape[1] for a in u_parts if a.ndim == 3)
        u_parts = [a if a.ndim == 3 else np.broadcast_to(a[:, None, :], (a.shape[0], n, 2)) for a in u_parts]
        du_parts = [a if a.ndim == 3 else np.broadcast_to(a[:, None, :], (a.shape[0], n, 2)) for a in du_parts]
        nominal = np.concatenate([a for p in parts for a in p.get("nominal", p["u"])])
    u = np.concatenate(u_parts)
    du = np.concatenate(du_parts)
    if u.ndim == 2:
        # Held over the horizon: the same per-step schedule `unicycle_sets` makes of it.
        u, du = per_step_inputs(u, du, int(config.steps))
    return TubeBatch(x0=cat("x0"), u=u, x_radius=cat("xr"), du=du, W=cat("W"), footprint=groups, nominal=nominal)


def _evaluate(
    reqs: Sequence[tuple[FloatArray, RobotReachSpec, str, FloatArray | None]],
    inputs_l: Sequence[FloatArray],
    tubes: Tube,
    obstacles: CompiledObstacles | StepwiseObstacles,
    corridor: CompiledCorridor | None,
    others: Sequence[tuple[str, Tube]],
    config: ReachConfig,
) -> tuple[GateResult, ...]:
    # Centre-point constraints are tested on reference-point sets; bodies meet bodies.
    constrained = tubes.centre_view() if config.sets_in_centre_space else tubes
    r_obs = eta_obs(constrained, obstacles)
    r_cor = None if corridor is None else eta_cor(constrained, corridor)
    # A tube that ends at standstill keeps its last set for ever: test it so against the
    # others (whose stop tubes may last longer), the same way their tubes hold.
    stopping = any(spec.stop is not None for _, spec, _, _ in reqs)
    r_int = eta_int_unchecked(
        tubes.held_at_end() if stopping else tubes,
        others,
        time_agnostic=config.time_agnostic_int,
    )
    results = []
    start = 0
    for (q, spec, _, g), u in zip(reqs, inputs_l, strict=True):
        sl = slice(start, start + u.shape[0])
        start += u.shape[0]
        certs = certify(
            slice_result(r_obs, sl),
            None if r_cor is None else slice_result(r_cor, sl),
            slice_result(r_int, sl),
        )
        results.append(_result_for(spec.robot_id, q, g, u, certs, constrained.candidates(sl), config,
                                   bodies=tubes.candidates(sl)))
    return tuple(results)


def _result_for(
    robot_id: str,
    q: FloatArray,
    g: FloatArray | None,
    inputs: FloatArray,
    certs: tuple[Certificate, ...],
    tubes: Tube,
    config: ReachConfig,
    *,
    bodies: Tube | None = None,
) -> GateResult:
    verdicts = tuple(c.verdict for c in certs)
    best = select_best_unchecked(inputs, certs, q, g, config.horizon)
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
        body_tubes=bodies,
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
    lo, hi = _committed_interval(spec, u)
    ts = float(t_start)
    if not np.isfinite(ts):
        raise ReachInputError("t_start", "a finite time in seconds", t_start)
    return _tube_for(q, (0.5 * (lo + hi))[None, :], (0.5 * (hi - lo))[None, :], spec, config, ts)


def committed_tube(
    state: ArrayLike,
    spec: RobotReachSpec,
    commands: Sequence[tuple[float, float]],
    exec_until: float,
    config: ReachConfig,
    *,
    t_start: float,
    min_steps: int = 0,
) -> Tube:
    """Tube another robot may occupy from ``t_start`` on (DESIGN rules 4 and 8).

    The robot may execute any of ``commands`` (every unexpired command approved for it),
    the input it applies now, or be stopping, until ``exec_until`` (the latest expiry of
    those commands), and then performs its stop manoeuvre down to standstill. Its last set
    holds for every later time (it is at rest there), so that step's end time is +∞.
    Without a stop manoeuvre in ``spec`` the hull is held for ``config.steps``.
    """
    return committed_tubes([(state, spec, commands, exec_until)], config, t_start=t_start,
                           min_steps=min_steps)[0]


def committed_tubes(
    items: Sequence[tuple[ArrayLike, RobotReachSpec, Sequence[tuple[float, float]], float]],
    config: ReachConfig,
    *,
    t_start: float,
    min_steps: int = 0,
) -> tuple[Tube, ...]:
    """:func:`committed_tube` of several robots, (state, spec, commands, exec_until) each.

    Robots whose schedules have the same length and execution phase share one tube
    computation (each row of a tube batch is computed independently, so every tube is
    the one :func:`committed_tube` gives for that robot alone); a team of similar robots
    costs one batch instead of one tube per robot."""
    if not isinstance(config, ReachConfig):
        raise ReachInputError("config", "a ReachConfig", type(config).__name__)
    ts = _finite_time(t_start, "t_start")
    rows = []
    for i, item in enumerate(items):
        if not (isinstance(item, tuple) and len(item) == 4 and isinstance(item[1], RobotReachSpec)):
            raise ReachInputError(f"items[{i}]", "a (state, RobotReachSpec, commands, exec_until) tuple",
                                  type(item).__name__)
        rows.append(_committed_schedule(_state(item[0]), item[1], item[2],
                                        _finite_time(item[3], "exec_until"), config, ts, int(min_steps)))
    out: list[Tube | None] = [None] * len(rows)
    by_shape: dict[tuple[int, int | None], list[int]] = {}
    for i, row in enumerate(rows):
        by_shape.setdefault((row["u"].shape[0], row["n_exec"]), []).append(i)
    batches = [TubeBatch(x0=np.stack([rows[i]["q"] for i in idx]), u=np.stack([rows[i]["u"] for i in idx]),
                         x_radius=np.stack([rows[i]["xr"] for i in idx]), du=np.stack([rows[i]["du"] for i in idx]),
                         W=np.stack([rows[i]["W"] for i in idx]), footprint=[(1, rows[i]["footprint"]) for i in idx],
                         nominal=np.stack([rows[i]["nominal"] for i in idx]))
               for idx in by_shape.values()]
    tubes = reach_tubes_unchecked(batches, float(config.dt), config.max_order, int(config.pos_generators), ts)
    for ((_, n_exec), idx), t in zip(by_shape.items(), tubes, strict=True):
        for k, i in enumerate(idx):
            one = t.candidates(slice(k, k + 1))
            out[i] = one if n_exec is None else one.with_exec_steps(n_exec).held_at_end()
    return tuple(t for t in out if t is not None)


def _committed_schedule(q: FloatArray, spec: RobotReachSpec, commands: Sequence[tuple[float, float]],
                        until: float, config: ReachConfig, ts: float, min_steps: int) -> dict[str, Any]:
    """Per-step input intervals of one robot's committed tube (see :func:`committed_tube`)."""
    cmds = as_float_array(list(commands) or [(0.0, 0.0)], "commands", shape=(None, 2), min_ndim=2)
    lo, hi = cmds.min(axis=0), cmds.max(axis=0)
    lo, hi = spec.execution_hull(lo[None])[0], spec.execution_hull(hi[None])[1]
    lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
    d = np.array([spec.dv, spec.domega], np.float64)
    dt = float(config.dt)
    n_exec: int | None
    if spec.stop is None:
        n = max(int(config.steps), min_steps)
        u = np.broadcast_to((0.5 * (lo + hi))[None], (n, 2))
        du = np.broadcast_to((0.5 * (hi - lo) + d)[None], (n, 2))
        n_exec = None
    else:
        n_exec = max(0, whole_steps(float(until - ts), dt))
        n = max(n_exec + stop_steps(lo, hi, spec.stop, dt, car_like=spec.max_curvature is not None),
                min_steps, 1)
        uk, duk = input_schedule(lo, hi, (spec.dv, spec.domega), n_exec, n, dt, spec.stop,
                                 max_curvature=spec.max_curvature)
        u, du = uk[0], duk[0]
    return {"q": q, "u": u, "du": du, "xr": np.asarray(spec.x_radius, np.float64),
            "W": np.asarray(spec.disturbance, np.float64), "footprint": spec.footprint,
            "nominal": 0.5 * (lo + hi), "n_exec": n_exec}


@dataclass(frozen=True, eq=False)
class PlannedCandidates:
    """One robot's candidate inputs and their (body) tubes for one cycle, computed by
    :func:`plan_candidates` before the robot is evaluated by :func:`evaluate_candidates`."""

    robot_id: str
    state: FloatArray
    spec: RobotReachSpec
    mode: str
    goal: FloatArray | None
    inputs: FloatArray
    tubes: Tube


def plan_candidates(
    requests: Sequence[tuple[ArrayLike, RobotReachSpec, str, ArrayLike | None]],
    config: ReachConfig,
    *,
    t_now: float,
) -> tuple[PlannedCandidates, ...]:
    """Candidate tubes of several robots, (state, spec, mode, goal) each, in as few tube
    batches as their schedules allow.

    A robot's candidates and schedule are exactly those :func:`verify_robot` builds for it
    alone (its own execution phase and stop: robots are grouped only when both agree);
    rows of a batch are computed independently, so batching changes no set. The tubes do
    not depend on the other robots, which is what lets a team's cycle compute them all at
    once and then evaluate robots one after another against committed tubes that change
    as robots are approved."""
    if not isinstance(config, ReachConfig):
        raise ReachInputError("config", "a ReachConfig", type(config).__name__)
    reqs = []
    for i, item in enumerate(requests):
        if not (isinstance(item, tuple) and len(item) == 4):
            raise ReachInputError(f"requests[{i}]", "a (state, spec, mode, goal) tuple", type(item).__name__)
        q, g = _check_request(*item)
        reqs.append((q, item[1], item[2], g))
    t0 = _finite_time(t_now, "t_now")
    parts = [_candidate_batch([r], config) for r in reqs]
    out: list[PlannedCandidates | None] = [None] * len(reqs)
    by_shape: dict[tuple[int, int | None], list[int]] = {}
    for i, (_, args) in enumerate(parts):
        u0 = args["u"][0]
        by_shape.setdefault((u0.shape[1] if u0.ndim == 3 else 0, args.get("exec_steps")), []).append(i)
    batched = _batch_tubes([[parts[i][1] for i in idx] for idx in by_shape.values()], config, t0)
    for idx, tubes in zip(by_shape.values(), batched, strict=True):
        start = 0
        for i in idx:
            (q, spec, mode, g), u = reqs[i], parts[i][0][0]
            out[i] = PlannedCandidates(robot_id=spec.robot_id, state=q, spec=spec, mode=mode, goal=g, inputs=u,
                                       tubes=tubes.candidates(slice(start, start + u.shape[0])))
            start += u.shape[0]
    return tuple(p for p in out if p is not None)


def evaluate_candidates(
    planned: PlannedCandidates,
    obstacles: CompiledObstacles | StepwiseObstacles,
    corridor: CompiledCorridor | None,
    others: Sequence[tuple[str, Tube]],
    config: ReachConfig,
) -> GateResult:
    """The predicates and decision rule of :func:`verify_robot` on planned candidates: the
    same result as ``verify_robot`` with the same arguments."""
    if not isinstance(planned, PlannedCandidates):
        raise ReachInputError("planned", "PlannedCandidates (from plan_candidates)", type(planned).__name__)
    _check_scene(obstacles, corridor, config)
    oth = _check_others(others)
    req = (planned.state, planned.spec, planned.mode, planned.goal)
    return _evaluate([req], [planned.inputs], planned.tubes, obstacles, corridor, oth, config)[0]


def candidate_tube(
    state: ArrayLike,
    spec: RobotReachSpec,
    candidate: ArrayLike,
    config: ReachConfig,
    *,
    t_start: float = 0.0,
) -> Tube:
    """The tube the gate verifies for one candidate (v, ω) of this robot: its execution
    hull for ``config.steps`` and, when ``spec.stop`` is set, the stop phase after it
    (the same construction as :func:`verify_robot`, for inspection and soundness tests)."""
    q = _state(state)
    if not isinstance(spec, RobotReachSpec):
        raise ReachInputError("spec", "a RobotReachSpec", type(spec).__name__)
    if not isinstance(config, ReachConfig):
        raise ReachInputError("config", "a ReachConfig", type(config).__name__)
    u = as_float_array(candidate, "candidate", shape=(2,), min_ndim=1).reshape(1, 2)
    ts = _finite_time(t_start, "t_start")
    d = np.array([spec.dv, spec.domega], np.float64)
    lo, hi = spec.execution_hull(u)
    args: dict[str, Any] = {"u": [0.5 * (lo + hi)], "du": [0.5 * (hi - lo) + d], "x0": [q[None]],
                            "xr": [np.asarray(spec.x_radius, np.float64)[None]],
                            "W": [np.asarray(spec.disturbance, np.float64)[None]],
                            "groups": [(1, spec.footprint)], "nominal": [u]}
    if spec.stop is not None:
        _with_stop_phase(args, [spec], config)
    return _batch_tube([args], config, ts)
