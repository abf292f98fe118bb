"""Gate 4 decisions, pure: one robot, one cycle → a Decision with its certificate.

The only place in reachgate that may produce σ = SAFE. It does so only when the
reachability engine (`shared.reach`) found a candidate whose tube satisfies η_obs, η_cor
and η_int (paper eqs. 12-13), computed with this robot's own state, input set, footprint
and disturbance, against every command another robot may still be executing. Missing,
stale or invalidated inputs produce HOLD with the reason, before the engine is asked.

Sets are in centre-point space (paper eq. 4): O⁺ already contains this robot's r_robot and
the corridor is eroded by it, so η_obs/η_cor test the tube of the robot's centre; the
inter-robot predicate tests bodies (tube ⊕ footprint of each robot).

Liveness without trading soundness (issue 12). A YIELD proposal verifies waiting,
reverse and sidestep candidates and `choose_yield` keeps the robot clear of the ways of
the robots it gives way to; PROCEED / AVOID_AND_PROCEED fall back to slow CREEP
candidates when nothing translates, `progress_rule` accepts a turn on the spot only when
it leads to a verified translating candidate (else WAIT `no_progress`), and the steering
target lines up with doorways, keeps to the corridor's middle and moves beside a robot
to pass. Each of these only chooses among candidates the predicates found SAFE, or
withholds: none can approve what η_obs, η_cor and η_int refused.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol

import numpy as np
import shapely
from pydantic import TypeAdapter
from shapely.geometry import LineString, Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points, unary_union

from contracts import (
    ZERO_VELOCITY,
    Action,
    Decision,
    DecisionLabel,
    FailureEvent,
    GeometricScene,
    LatencyTrace,
    Proposal,
    RobotState,
    Sigma,
    StepSet,
    SyncedPacket,
    SyncedRobotState,
    VelocityCommand,
    Verdict,
)
from services.reach.settings import ReachSettings
from services.reach.stepwise import StepwiseInflation
from shared.clock_offset import ClockOffsetEstimator, OffsetBounds
from shared.geometry.polygons import to_shapely_many
from shared.geometry.ways import way_ahead
from shared.limits import at_least, at_most
from shared.reach import (
    CompiledCorridor,
    CompiledObstacles,
    Disc,
    GateResult,
    PlannedCandidates,
    ReachConfig,
    RobotReachSpec,
    StepwiseObstacles,
    StopManoeuvre,
    Tube,
    committed_tubes,
    compile_corridor,
    compile_obstacles,
    evaluate_candidates,
    nominal_endpoints,
    other_robot_tube,
    plan_candidates,
    select_yield,
    verify_inputs,
    verify_robot,
    whole_steps,
)
from shared.reach.candidates import select_best_unchecked
from shared.team import RobotConfig


@dataclass(frozen=True)
class RobotModel:
    """A configured robot as the gate sees it: its id and its one record (`RobotConfig`,
    shared/team.py). Nothing is copied from the record; the stop manoeuvre is the
    record's, in the engine's terms."""

    robot_id: str
    config: RobotConfig

    @cached_property
    def stop(self) -> StopManoeuvre:
        """The platform's stop manoeuvre: every tube runs to standstill (DESIGN rule 8)."""
        st = self.config.stop_manoeuvre
        return StopManoeuvre(decel=st.decel, omega_decel=st.omega_decel, lag=st.lag_s)

    def max_tube_steps(self, state: SyncedRobotState, cfg: ReachSettings) -> int:
        """Most steps a tube of this robot can have this cycle (execution + the longest
        stop any hull of its inputs needs): dynamic obstacle bands are built this far."""
        c = self.config
        v = max(c.v_max, abs(state.v))
        w = max(c.omega_max, abs(state.omega))
        # `stop_steps` of the one hull [−(v, ω), (v, ω)], in scalars: the same operations.
        stop = whole_steps(self.stop.duration(v, w, car_like=c.max_curvature is not None), cfg.dt)
        commit = commit_steps(cfg)
        if commit is not None:
            return commit + stop
        return max(cfg.steps, 1 + stop)


@dataclass(frozen=True)
class LedgerEntry:
    """One approved command: its input and the latest time it may still be executed
    (server clock: the end of its verified execution phase)."""

    u: tuple[float, float]
    until: float
    cycle_id: int = -1
    #: Not an approval of this gate: an input the robot may be executing under a command
    #: an earlier instance of the gate approved before this one started
    #: (`CommandLedger.inherit`). Only its expiry retires it.
    inherited: bool = False


@dataclass
class CommandLedger:
    """Every command the gate approved, per robot, until it can no longer move the robot.

    Independent of the bus: it learns commands from the gate's own approvals, not from
    their echo, so a lost or reordered HOLD (QoS 0) cannot make a robot look stopped
    while it may still be executing an earlier command (DESIGN rule 4). A robot executes
    at most one command at a time, but with packets lost it may be any unexpired one.
    Entries are kept in approval order, which is the order of their command packets (the
    command service numbers them as the decisions arrive, and the agent never goes back).
    """

    entries: dict[str, list[LedgerEntry]]

    def approve(self, robot_id: str, u: tuple[float, float], until: float, cycle_id: int = -1) -> None:
        # Entries that ended LEDGER_MEMORY_S before this one's end can move no robot whose
        # state the gate verifies against them (`TeamGate.prepare_cycle` treats an older
        # state as held): forgotten.
        kept = [e for e in self.entries.get(robot_id, []) if e.until > until - LEDGER_MEMORY_S]
        self.entries[robot_id] = [*kept, LedgerEntry(u, until, cycle_id)]

    def inherit(self, robot_id: str, inputs: Sequence[tuple[float, float]], until: float) -> None:
        """The robot may execute, until `until` (server clock), a command this ledger
        never saw: one an earlier instance of the gate approved before this one started
        (a restart; a new ledger starts empty). Its input is unknown, so `inputs` are
        every input the platform may be commanded (their hull)."""
        self.entries[robot_id] = [*(LedgerEntry(u, until, inherited=True) for u in inputs),
                                  *self.entries.get(robot_id, [])]

    def applied(self, robot_id: str, cycle_id: int) -> bool:
        """The robot reports it applied the command of `cycle_id`: it will never apply a
        command approved before that one again, so those entries go (only the robot's own
        report of what it applied shrinks the ledger; no HOLD, lost or not, does).

        By approval order, not by comparing cycle ids: ids start again when the sync gate
        restarts, and a robot still reporting the last cycle of the old run (5000) must not
        retire the new run's approval of cycle 3 that it is about to execute. A cycle the
        ledger does not hold (expired, or never approved here) retires nothing (False).

        Inherited entries (`inherit`) stay: the report orders this gate's approvals, and
        an earlier instance's last decisions reached the command service over another
        connection, so nothing orders them before this gate's first."""
        entries = self.entries.get(robot_id, [])
        at = next((i for i in range(len(entries) - 1, -1, -1)
                   if entries[i].cycle_id == cycle_id and not entries[i].inherited), None)
        if at is None:
            return False
        self.entries[robot_id] = [e for e in entries[:at] if e.inherited] + entries[at:]
        return True

    def executing(self, robot_id: str, since: float) -> list[LedgerEntry]:
        """Entries that may move the robot after `since` (server clock): those whose
        execution ends later. `since` is the earliest time the robot's state may have been
        measured at (less the gate's allowance): a command that ended after it is not in
        that state's measured input, and the robot may still be executing it or, after its
        expiry, stopping from it (issue: a state 0.2 s old showed v = 0 while the robot was
        at speed; dropping the entry at its expiry left the stop outside every tube). An
        entry that ended before the state was measured is in it: the measured input and
        the stop manoeuvre from it cover the rest."""
        return [e for e in self.entries.get(robot_id, []) if since < e.until]


#: Seconds an expired ledger entry is remembered (`CommandLedger.approve`); a robot state
#: older than this (its earliest measurement time, server clock) is treated as one the
#: sync gate holds (`TeamGate.prepare_cycle`): bounded by its platform alone, since the
#: ledger may no longer list every command it executed since.
LEDGER_MEMORY_S = 10.0


@dataclass(frozen=True)
class ClockView:
    """Where one robot's times meet the server's (DESIGN rule 9).

    `t_state` is the robot's stamp (its clock) of the state in the packet; `bounds` its
    clock offset θ = t_robot − t_server; `scene_shift` the upper bound of θ of the clock
    the scene was stamped on (0 for a map-only scene stamped by the server; None unknown).
    """

    t_state: float
    bounds: OffsetBounds | None
    scene_shift: float | None
    #: The lower bound of that offset (a band of a tracked person's prediction spans both).
    scene_shift_low: float | None = None

    def state_earliest(self) -> float:
        """Earliest server time the state may have been measured at."""
        assert self.bounds is not None
        return self.bounds.to_server(self.t_state)[0]


def clock_reason(view: ClockView, now: float, cfg: ReachSettings) -> str | None:
    """Why this robot's times cannot be placed on the server clock, or None."""
    b = view.bounds
    if b is None:
        return "clock_offset: no bound on the robot's clock offset (no telemetry or no command echo yet)"
    if not at_most(b.error, cfg.max_clock_offset_error_s):
        return f"clock_offset: offset known only within {b.error:.3f}s > {cfg.max_clock_offset_error_s}s"
    if not at_most(b.largest, cfg.max_clock_offset_s):
        return f"clock_offset: offset up to {b.largest:.3f}s > {cfg.max_clock_offset_s}s"
    if not at_most(view.state_earliest(), now):
        return "clock_offset: the state would have been measured after now"
    if view.scene_shift is None:
        return "clock_offset: no bound on the camera robot's clock offset"
    return None


def state_age_bound(view: ClockView, now: float) -> float:
    """Largest possible age (s, server clock) of the robot's state; ≥ 0 once
    `clock_reason` passed (never clipped: a negative age is refused there)."""
    return now - view.state_earliest()


def valid_until_robot(verified_until: float, now: float, bounds: OffsetBounds, cfg: ReachSettings) -> float:
    """The latest expiry on the robot's clock such that the robot stops by
    `verified_until` on the server's, whatever its offset within the bounds and its drift
    until then: server time of robot time X is X − θ, θ ≥ low − ρ·(X − now)."""
    return verified_until + bounds.low - cfg.clock_drift_bound * max(0.0, verified_until - now)


@dataclass(frozen=True)
class RobotSets:
    """One robot's compiled constraints for one scene (and, if dynamic, one cycle)."""

    obstacles: CompiledObstacles | StepwiseObstacles
    obstacle_ids: tuple[str, ...]
    corridor: CompiledCorridor | None
    raw_footprints: tuple[ShapelyPolygon, ...]
    corridor_shape: ShapelyPolygon | None

    @cached_property
    def corridor_boundary(self) -> BaseGeometry | None:
        """Every ring of the corridor (holes included), built once: shapely builds a new
        boundary geometry on every `.boundary` access."""
        return self.corridor_shape.boundary if self.corridor_shape is not None else None


def commit_steps(cfg: ReachSettings) -> int | None:
    """Steps of the execution phase (`commit_s` rounded up to whole steps), or None."""
    if cfg.commit_s is None:
        return None
    return max(1, whole_steps(cfg.commit_s, cfg.dt))


def reach_config(cfg: ReachSettings) -> ReachConfig:
    return ReachConfig(dt=cfg.dt, steps=cfg.steps, n_candidates=cfg.n_candidates, max_order=cfg.max_order,
                       sets_in_centre_space=True, commit_steps=commit_steps(cfg))


def initial_radius(state: SyncedRobotState, robot: RobotModel, latency: float, cfg: ReachSettings,
                   executing: Sequence[tuple[float, float]] = ()) -> tuple[float, float, float]:
    """Initial-set half-widths: localisation (k·σ) plus the motion possible until now.

    The noise budget (issue 12; shared/geometry/inflation.py): the robot's own state
    uncertainty enters here and only here (O⁺ carries the obstacles' placement only).
    `latency` bounds the age of the state (its clock-offset bound included) plus the
    allowance for the gate's own work; over it the robot applies inputs between the one
    it measured and every command it may be executing (`executing`, the ledger: with
    actuator lag its input moves monotonically between those), each ± (δv, δω), and the
    disturbance W acts. The tube propagates this set from now on.

    A robot the sync gate holds (`state.held`) has a state of any age: over that time it
    may have executed any command approved for it (expired ones included, which the
    ledger no longer lists) or its stop manoeuvre, so its measured input says nothing of
    its speed since. Its motion is then bounded by the platform alone: inputs within
    (v_max, ω_max) (the gate approves nothing beyond them), tracking within (δv, δω), and
    the disturbance W, for the whole age (see `held_inputs` for the tube after `now`).
    """
    wx, wy, wt = robot.config.disturbance
    if state.held is not None:
        v_abs, w_abs = robot.config.v_max, robot.config.omega_max
    else:
        v_abs = max([min(robot.config.v_max, abs(state.v))] + [abs(u[0]) for u in executing])
        w_abs = max([min(robot.config.omega_max, abs(state.omega))] + [abs(u[1]) for u in executing])
    v = v_abs + robot.config.dv
    w = w_abs + robot.config.domega
    rxy = cfg.k_sigma * state.pose.sigma_xy
    return (rxy + (v + wx) * latency, rxy + (v + wy) * latency,
            cfg.k_sigma * state.pose.sigma_theta + (w + wt) * latency)


def reach_spec(robot: RobotModel, state: SyncedRobotState, x_radius: tuple[float, float, float],
               executing: Sequence[tuple[float, float]] = ()) -> RobotReachSpec:
    """The robot's own envelope for this cycle. Its measured (v, ω) is the input it applies
    now: with actuator lag the true input moves from there to the new command; every
    command it may still execute or is about to receive (`executing`) is in the hull too."""
    c = robot.config
    return RobotReachSpec(robot_id=robot.robot_id, footprint=Disc(c.footprint_radius), v_max=c.v_max,
                          omega_max=c.omega_max, v_cruise=c.v_cruise, dv=c.dv, domega=c.domega,
                          disturbance=c.disturbance, x_radius=x_radius, max_curvature=c.max_curvature,
                          current_input=(state.v, state.omega), stop=robot.stop, executing=tuple(executing))


def held_inputs(robot: RobotModel) -> list[tuple[float, float]]:
    """Inputs a held robot may be applying at `now`: the corners of ±(v_max, ω_max), whose
    hull is every input it can have been commanded (its measured one is too old to say)."""
    return [(sv * robot.config.v_max, sw * robot.config.omega_max) for sv in (1.0, -1.0) for sw in (1.0, -1.0)]


def committed_tubes_for(
    robots: Mapping[str, RobotModel],
    states: Mapping[str, SyncedRobotState],
    executing: Mapping[str, Sequence[LedgerEntry]],
    *,
    now: float,
    latency: Mapping[str, float],
    cfg: ReachSettings,
    specs: Mapping[str, RobotReachSpec] | None = None,
) -> dict[str, list[Tube]]:
    """Every robot's committed tubes for this cycle, computed once and shared by all the
    robots verified against it (issue 16: not once per pair): the robot executes any
    command of the ledger it may still execute (or the input it applies now, or stops)
    until the latest expiry of those, then its stop manoeuvre to standstill, where it
    stays (DESIGN rules 4 and 8). Robots without a stop manoeuvre get one held tube per
    command instead.

    A robot the sync gate holds (`held`, an old state) is a set that grows with its age:
    the initial set covers every motion the platform can make over `latency` (its state's
    age bound, `initial_radius`), and from `now` it may apply any input of `held_inputs`
    until the latest expiry of its unexpired commands (none: `now`), then stop. This is
    sound whatever the age, because after that expiry a robot without a fresh SAFE
    command performs its stop manoeuvre (DESIGN rule 6) and the gate approves nothing
    for a held robot. A robot whose state is not in `states` gets no tube: it cannot be
    placed, and the caller holds every robot then (`robot_unplaced`).

    `specs`: robots' envelopes this cycle already built (`RobotRequest.spec`, by
    `reach_spec` from the same state, latency and ledger entries), used instead of a new
    one. The same tube: such a spec also holds the entries' commands in `executing`, and
    those are among the commands whose hull the committed tube covers anyway."""
    rc = reach_config(cfg)
    out: dict[str, list[Tube]] = {}
    batch: list[tuple[str, tuple[tuple[float, float, float], RobotReachSpec, list[tuple[float, float]], float]]] = []
    for rid, model in robots.items():
        state = states.get(rid)
        if state is None:
            continue
        entries = list(executing.get(rid) or [])
        spec = specs.get(rid) if specs is not None else None
        if spec is None:
            spec = reach_spec(model, state, initial_radius(state, model, latency[rid], cfg, [e.u for e in entries]))
        q = (state.pose.x, state.pose.y, state.pose.theta)
        inputs = [e.u for e in entries] + (held_inputs(model) if state.held is not None else [])
        if model.stop is None:
            out[rid] = [other_robot_tube(q, spec, u, rc, t_start=now) for u in inputs or [(0.0, 0.0)]]
            continue
        # Its last set holds for ever (standstill), so the tube needs no more steps than
        # its execution and stop take.
        batch.append((rid, (q, spec, inputs, max((e.until for e in entries), default=now))))
    for (rid, _), tube in zip(batch, committed_tubes([item for _, item in batch], rc, t_start=now), strict=True):
        out[rid] = [tube]
    return out


def others_of(robot_id: str, committed: Mapping[str, Sequence[Tube]]) -> list[tuple[str, Tube]]:
    """The committed tubes of every robot but `robot_id`, as the engine takes them."""
    return [(rid, t) for rid, tubes in committed.items() if rid != robot_id for t in tubes]


def committed_after_approval(
    result: GateResult,
    entries: Sequence[LedgerEntry],
    robot: RobotModel,
    state: SyncedRobotState,
    *,
    now: float,
    latency: float,
    cfg: ReachSettings,
) -> list[Tube]:
    """The robot's committed tubes once its new command is in the ledger (`entries`).

    The verified tube of the chosen candidate already is one: its execution hull holds
    the current input, every ledger command, the new one and 0, for the execution phase
    (to the new command's expiry), then the stop manoeuvre from that hull; a robot that
    stops earlier or executes an older command stays inside it (its input moves inside a
    box that contains 0). That holds only if no older command outlives the new one; then
    (a clock step, a longer earlier phase) the committed tube is recomputed."""
    # The chosen candidate's body tube from the result's own fan, not the planned fan's
    # row (a refined result, CREEP or YIELD, may come from another fan) and not
    # `result.tube` (with sets in centre space that is the reference-point view, without
    # the footprint: the others' η_int would miss this body).
    tube = result.chosen_body_tube()
    n_exec = tube.exec_steps if tube.exec_steps is not None else tube.n_steps
    if robot.stop is not None and all(e.until <= float(tube.t1[n_exec - 1]) for e in entries):
        return [tube.held_at_end()]
    return committed_tubes_for({robot.robot_id: robot}, {robot.robot_id: state}, {robot.robot_id: entries},
                               now=now, latency={robot.robot_id: latency}, cfg=cfg)[robot.robot_id]


def risk_score(clearance_m: float | None, corridor_margin_m: float | None, cfg: ReachSettings) -> float:
    """Cycle risk in [0, 1], decreasing with clearance:

        risk = 1 − (1 − exp(−c / s_obs)) · (1 − exp(−m / s_cor))

    c = body clearance to the nearest obstacle footprint (no obstacle: ∞), m = margin of
    the robot's centre inside its eroded corridor (outside or no corridor: 0). Each term is
    1 at contact and decays with its scale, so either a near obstacle or a near corridor
    boundary makes the cycle risky.
    """
    c = math.inf if clearance_m is None else max(0.0, clearance_m)
    m = 0.0 if corridor_margin_m is None else max(0.0, corridor_margin_m)
    r_obs = math.exp(-c / cfg.risk_obstacle_scale_m) if math.isfinite(c) else 0.0
    r_cor = math.exp(-m / cfg.risk_corridor_scale_m)
    return float(min(1.0, max(0.0, 1.0 - (1.0 - r_obs) * (1.0 - r_cor))))


def clearance_of(state: SyncedRobotState, robot: RobotModel, sets: RobotSets | None) -> tuple[float | None, float | None]:
    if sets is None:
        return None, None
    here = Point(state.pose.x, state.pose.y)
    clearance = None
    if sets.raw_footprints:
        # (One vectorised call: the same distances as footprint by footprint.)
        clearance = float(shapely.distance(np.asarray(sets.raw_footprints, dtype=object), here).min())
        clearance -= robot.config.footprint_radius
    margin = None
    edge = sets.corridor_boundary
    if sets.corridor_shape is not None and edge is not None:
        # Polygon or MultiPolygon, holes included: the boundary is every ring.
        margin = edge.distance(here) if sets.corridor_shape.contains(here) else 0.0
    return clearance, margin


@dataclass(frozen=True)
class CycleInputs:
    cycle_id: int
    now: float
    sensor_stamp: float
    state: SyncedRobotState
    scene: GeometricScene | None
    scene_invalid: str | None
    proposal: Proposal | None
    trace: LatencyTrace
    #: This robot's clock against the server's; None only for callers that work on one
    #: clock (tests of the engine wiring): then t_state = the packet's state stamp.
    clock: ClockView | None = None
    #: Commands this robot may still be executing or is about to receive (the ledger).
    executing: tuple[tuple[float, float], ...] = ()
    #: Why the reasoner's last proposal was withdrawn (`TeamGate.event_arrived`).
    proposal_invalid: str | None = None


def fail_closed_reason(inp: CycleInputs, cfg: ReachSettings, horizon_s: float = 0.0) -> str | None:
    """Why the engine must not even be asked, or None.

    `horizon_s` is the longest tube this cycle may verify (execution + stop): the scene
    must still be valid when that tube ends (issue 12: validity follows from what its
    sets cover, `expires_at`, not from a fixed age at decision time)."""
    if inp.clock is not None:
        why = clock_reason(inp.clock, inp.now, cfg)
        if why is not None:
            return why
    if inp.scene is None:
        return "no_scene"
    # Scene age on the server clock, from the earliest time the frame may have been taken.
    shift = inp.clock.scene_shift if inp.clock is not None and inp.clock.scene_shift is not None else 0.0
    age = inp.now - (inp.scene.observed_at - shift)
    if not at_most(0.0, age):
        return "clock_offset: the scene would have been observed after now"
    valid_for = inp.scene.expires_at - inp.scene.observed_at
    if not at_most(age + horizon_s, valid_for):
        return (f"stale_scene: {age:.3f}s old + a {horizon_s:.2f}s tube > the scene's {valid_for:.3f}s "
                f"of validity")
    if inp.scene_invalid is not None:
        return f"scene_invalid:{inp.scene_invalid}"
    if inp.state.robot_id not in inp.scene.robots:
        return "robot_not_in_scene"
    if inp.proposal is None:
        return f"proposal_invalid:{inp.proposal_invalid}" if inp.proposal_invalid else "no_proposal"
    if not at_most(inp.now - inp.proposal.stamp, cfg.proposal_max_age_s):
        return f"stale_proposal: {inp.now - inp.proposal.stamp:.3f}s old"
    if not at_most(inp.proposal.stamp - inp.now, cfg.max_future_s):
        # (`proposal_arrived` refuses these; a proposal from the future never grows old.)
        return f"stale_proposal: stamped {inp.proposal.stamp - inp.now:.3f}s ahead"
    return None


def label_for(mode: Action, result: GateResult, cfg: ReachSettings) -> DecisionLabel:
    if result.decision != "SAFE" or result.chosen_input is None:
        inter = any(c.reason == "robot_intersection" for c in result.certificates)
        if result.decision == "REPLAN" or (inter and result.reason == "robot_intersection"):
            return DecisionLabel.WAIT
        return DecisionLabel.CAUTION
    v, w = result.chosen_input
    if v == 0.0 and w == 0.0:
        return DecisionLabel.WAIT
    if mode in (Action.AVOID_AND_PROCEED, Action.YIELD):
        # A yielding robot's back-off or sidestep deviates from its path to make room.
        return DecisionLabel.AVOID_AND_PROCEED
    if abs(w) > cfg.turn_label_omega or v == 0.0:
        return DecisionLabel.TURN_LEFT if w > 0 else DecisionLabel.TURN_RIGHT
    return DecisionLabel.PROCEED


def path_target(path: Sequence[tuple[float, float]], here: tuple[float, float], lookahead: float) -> tuple[float, float] | None:
    """The point `lookahead` metres further along the candidate path than the robot.

    Candidates steer there rather than straight at the goal, so AVOID_AND_PROCEED follows
    the corridor around an obstacle (paper §IV-C: the redirected candidate path). A vertex
    before that point where the path turns by more than CORNER_RAD, and that the robot is
    more than CORNER_REACHED_M from, is the target instead: steering past it would cut the
    corner, which in a doorway means the jamb (issue 12). While the robot is still off
    the next leg's line and short of APPROACH_M before the vertex, the target is that
    point on the line: it enters a doorway lined up, not at an angle."""
    if len(path) < 2:
        return None
    line, corner_s = _path_line(np.asarray(path, np.float64).tobytes())
    s0 = line.project(Point(here))
    s = s0 + lookahead
    for a, b, c, sb in zip(path, path[1:], path[2:], corner_s, strict=False):
        if not s0 < sb < s or math.dist(here, b) <= CORNER_REACHED_M:
            continue
        h1 = math.atan2(b[1] - a[1], b[0] - a[0])
        h2 = math.atan2(c[1] - b[1], c[0] - b[0])
        if abs((h2 - h1 + math.pi) % (2.0 * math.pi) - math.pi) > CORNER_RAD:
            # Line up with the next leg first: aim at the point APPROACH_M before the
            # corner on that leg's line while the robot is off it and not yet past it.
            ux, uy = math.cos(h2), math.sin(h2)
            along = (here[0] - b[0]) * ux + (here[1] - b[1]) * uy
            off = abs(-(here[0] - b[0]) * uy + (here[1] - b[1]) * ux)
            if off > CORNER_REACHED_M and along < -APPROACH_M + CORNER_REACHED_M:
                return (float(b[0] - APPROACH_M * ux), float(b[1] - APPROACH_M * uy))
            return (float(b[0]), float(b[1]))
    p = line.interpolate(min(s, line.length))
    return (float(p.x), float(p.y))


@functools.lru_cache(maxsize=64)
def _path_line(vertices: bytes) -> tuple[LineString, tuple[float, ...]]:
    """A candidate path, its (K, 2) float64 vertices as bytes, as a line, and where along
    it each inner vertex projects (for `path_target`): the same path for every cycle of a
    scene, so built once per path. Keyed by the vertices' exact bits (not float equality,
    which would merge −0.0 and 0.0); the line is immutable."""
    path = np.frombuffer(vertices, np.float64).reshape(-1, 2)
    line = LineString(path)
    return line, tuple(line.project(Point(b)) for b in path[1:-1])


#: The CREEP fallback is tried only by a robot measured no faster than this (m/s).
CREEP_FROM_MPS = 0.15

#: `path_target`: a path vertex turning by more than this (rad) is steered to, not past,
#: until the robot is within CORNER_REACHED_M (m) of it.
CORNER_RAD = math.radians(30.0)
CORNER_REACHED_M = 0.1
#: `path_target`: how far before such a corner (m) a robot lines up with the next leg.
APPROACH_M = 0.5


def tube_steps(tube: Tube) -> list[StepSet]:
    """The first candidate's step sets as the Decision carries them: every StepSet
    validated as its constructor does, in one call for the whole tube."""
    return _STEP_SETS.validate_python(tube.to_dict(0)["steps"])


#: Validates a tube's steps (`tube_steps`): the StepSet model's own validation, in one call.
_STEP_SETS = TypeAdapter(list[StepSet])


@dataclass(frozen=True)
class RobotRequest:
    """What the engine is asked about one robot this cycle (from :func:`prepare_robot`)."""

    state: tuple[float, float, float]
    spec: RobotReachSpec
    mode: Action
    target: tuple[float, float] | None
    #: A camera robot turning toward a view request (issue 8), not toward its goal.
    view: tuple[float, float] | None
    #: Decision fields that do not depend on the engine (risk, clearance, ...).
    base: Mapping[str, object]
    #: How far inside the corridor the target is kept (`steer_request`), m.
    centring: float = 0.0
    #: Try the CREEP fan first (`ReachSettings.creep_after_cut_s`): the robot's last
    #: approval was cut short.
    creep_first: bool = False

    def engine_request(self) -> tuple[tuple[float, float, float], RobotReachSpec, str, tuple[float, float] | None]:
        return (self.state, self.spec, self.mode.value, self.target)


@dataclass(frozen=True)
class EarlyHold:
    """Why a robot is held before any tube is computed, and the counters that say so."""

    reason: str
    counters: tuple[str, ...]


def early_hold(rid: str, state: SyncedRobotState | None, *, missing: Sequence[str],
               unplaced: Sequence[str], inherited_until: float | None = None) -> EarlyHold | None:
    """The team-level holds of one cycle (fail closed), in this order; None: verify it.

    - the packet does not hold the robot: it could be anywhere (`robot_unplaced:<id>`);
    - the sync gate holds it, its own streams stale or out of step (`sync:<why>`); it
      stays in the others' view as a set growing with its age;
    - the packet lacks another robot (`missing`): nobody moves;
    - another robot's clock cannot be placed (`unplaced`): its position in time is
      unknown, so nobody moves near it. (A robot whose own clock cannot be placed is
      held by `fail_closed_reason`, with its own reason.)
    - the robot may still be executing a command an earlier instance of the gate
      approved (`inherited_until`: until when, server clock; `CommandLedger.inherit`):
      `startup_hold`. Its input is unknown until then; the others see it as a set that
      any input of its platform may move until that time, then its stop."""
    if state is None:
        return EarlyHold(f"robot_unplaced:{rid}", ("rejected.robot_missing_from_packet", "held.robot_unplaced"))
    if state.held is not None:
        return EarlyHold(f"sync:{state.held}", ("held.sync",))
    if missing:
        return EarlyHold(f"robot_unplaced:{','.join(missing)}", ("held.robot_unplaced",))
    if unplaced and rid not in unplaced:
        return EarlyHold(f"clock_offset: clock of {', '.join(unplaced)} cannot be placed", ("rejected.clock_offset",))
    if inherited_until is not None and rid not in unplaced:
        return EarlyHold(f"startup_hold: a command approved before this gate started may move the robot until "
                         f"{inherited_until:.3f} (server clock); the gate's ledger does not hold it",
                         ("held.startup_hold",))
    return None


def prepare_robot(inp: CycleInputs, robot: RobotModel, sets: RobotSets | None, cfg: ReachSettings, *,
                  latency: float, max_steps: int | None = None) -> Decision | RobotRequest:
    """The Decision this robot gets without asking the engine (missing, stale or invalid
    inputs; a proposal to hold, stop or replan), or the request to verify. `max_steps`:
    `robot.max_tube_steps(inp.state, cfg)`, where the caller has it already."""
    rid = robot.robot_id
    clearance, margin = clearance_of(inp.state, robot, sets)
    risk = risk_score(clearance, margin, cfg)
    dynamic = bool(inp.scene and any(o.dynamic for o in inp.scene.obstacles))
    base = dict(cycle_id=inp.cycle_id, robot_id=rid, stamp=inp.now, sensor_stamp=inp.sensor_stamp,
                scene_cycle_id=inp.scene.cycle_id if inp.scene else None, risk=risk, clearance_m=clearance,
                dynamic_scene=dynamic, proposal=inp.proposal.action_for(rid) if inp.proposal else None)
    horizon = (robot.max_tube_steps(inp.state, cfg) if max_steps is None else max_steps) * cfg.dt
    reason = fail_closed_reason(inp, cfg, horizon)
    if reason is not None or sets is None:
        return Decision(**base, label=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, verdict=None,
                        reason=reason or "robot_not_in_scene", trace=inp.trace)
    assert inp.proposal is not None and inp.scene is not None
    mode = inp.proposal.action_for(rid)
    # A view request (issue 8): the reasoner asks this camera robot to look at a team
    # mate's unobserved way; REPLAN's turn-on-the-spot candidates, steered toward it,
    # are verified like any other motion.
    view = inp.proposal.view_targets.get(rid)
    looking = mode is Action.REPLAN and view is not None
    if mode in (Action.HOLD, Action.STOP, Action.REPLAN) and not looking:
        # The reasoner asked to hold, stop, or replan (hold position while a
        # corridor-consistent alternative is computed, paper §III-G): no motion to verify.
        label = DecisionLabel.CAUTION if mode is Action.STOP else DecisionLabel.WAIT
        return Decision(**base, label=label, sigma=Sigma.UNSAFE, verdict=None,
                        reason=f"proposal_{mode.value.lower()}", trace=inp.trace)
    spec = reach_spec(robot, inp.state, initial_radius(inp.state, robot, latency, cfg, inp.executing), inp.executing)
    q = (inp.state.pose.x, inp.state.pose.y, inp.state.pose.theta)
    goal = robot.config.goal if robot.config.goal is not None else (inp.scene.goal.point if inp.scene.goal else None)
    target = view if looking else (path_target(inp.scene.robots[rid].candidate_path, (q[0], q[1]), cfg.path_lookahead_m) or goal)
    return RobotRequest(state=q, spec=spec, mode=mode, target=target, view=view if looking else None, base=base)


def steer_request(request: RobotRequest, robot: RobotModel, sets: RobotSets, others: Sequence[tuple[str, Tube]],
                  cfg: ReachSettings) -> RobotRequest:
    """Where the candidates steer (issue 12), before they are planned: YIELD has no
    target (its candidates wait, reverse or sidestep); PROCEED and AVOID_AND_PROCEED
    steer beside robots standing in the way (`detour_target`) or keep to the corridor's
    middle (`centred_target`). Selection only: what is approved is verified as always.
    `others`: the other robots' committed tubes at the start of the cycle."""
    if request.mode is Action.YIELD:
        return dataclasses.replace(request, target=None)
    target = request.target
    if request.view is not None or target is None or request.mode not in (Action.PROCEED, Action.AVOID_AND_PROCEED):
        return request
    here = (request.state[0], request.state[1])
    passing = detour_target(target, here, robot_bodies(robot.robot_id, others, standing=True),
                            robot.config.footprint_radius, cfg.pass_margin_m, sets.corridor_shape,
                            edge=sets.corridor_boundary)
    # Passing a robot, the room beside it matters more than the corridor's middle (the
    # detour target is already kept PASS_CENTRE_M inside the corridor).
    if passing != target:
        return dataclasses.replace(request, target=passing, centring=PASS_CENTRE_M)
    centred = centred_target(target, sets.corridor_shape, cfg.centre_margin_m, edge=sets.corridor_boundary)
    return dataclasses.replace(request, target=centred, centring=cfg.centre_margin_m)


def refine_result(inp: CycleInputs, request: RobotRequest, robot: RobotModel, sets: RobotSets, result: GateResult,
                  others: Sequence[tuple[str, Tube]], cfg: ReachSettings) -> tuple[GateResult, str | None]:
    """The engine's `result` for this robot's fan, refined (issue 12) into the candidate
    it gets, with a note for the Decision's reason (None: "verified").

    YIELD picks among its verified candidates the one that keeps clear of the way of the
    robot it gives way to (`choose_yield`). PROCEED and AVOID_AND_PROCEED may fall back
    to the slow CREEP fan, prefer a SAFE candidate nearer the corridor's middle
    (`centred_choice`) and refuse a turn on the spot without a verified exit
    (`progress_rule`). Every candidate that can be chosen here was verified against the
    same sets and the same `others` (the committed tubes, with the robots approved
    earlier this cycle); refining only ever picks among SAFE candidates or withholds."""
    q, spec, target, rc = request.state, request.spec, request.target, reach_config(cfg)
    if request.mode is Action.YIELD:
        return choose_yield(result, q, robot, inp, list(others), cfg)
    if request.mode not in (Action.PROCEED, Action.AVOID_AND_PROCEED):
        return result, None
    dynamic = bool(request.base.get("dynamic_scene"))
    following = request.mode is Action.PROCEED and result.reason == "robot_intersection"
    if ((not _translates(result) or request.creep_first) and not dynamic and not following
            and abs(inp.state.v) <= CREEP_FROM_MPS):
        # Lower speed, shorter arcs, smaller tubes: a narrow gap the fan at cruise speed
        # cannot prove may still have a provable option (and, for a robot that can, a
        # turn on the spot where PROCEED's fan has none). Not near people: there a creep
        # proven one cycle fails the next as the person's set grows, and the robot only
        # stutters (switching doubled in S3); and only from (nearly) standing: a moving
        # robot's hull holds its speed anyway. Nor when PROCEED is refused by another
        # robot ahead (following it): creeping into its tube only makes both stutter;
        # passing it is AVOID_AND_PROCEED's. `creep_first`: the cruise fan's last approval
        # was cut short at once, so a translating creep is preferred even to it.
        creep = verify_robot(q, spec, "CREEP", target, sets.obstacles, sets.corridor, list(others), rc,
                             t_now=inp.now)
        if _translates(creep) or (result.decision != "SAFE" and creep.decision == "SAFE"):
            result = creep
    result = centred_choice(result, q, target, sets, cfg, margin=request.centring)
    return progress_rule(result, q, spec, inp, sets, list(others), cfg)


def decision_for(inp: CycleInputs, request: RobotRequest, sets: RobotSets, result: GateResult,
                 cfg: ReachSettings, note: str | None = None) -> Decision:
    """The Decision and certificate of a verified robot (the engine's `result`, refined
    by :func:`refine_result`, whose `note` becomes the reason of an approval)."""
    assert inp.scene is not None
    label = label_for(request.mode, result, cfg)
    safe = result.decision == "SAFE" and result.chosen_input is not None
    u = VelocityCommand(v=result.chosen_input[0], omega=result.chosen_input[1]) if safe and result.chosen_input else ZERO_VELOCITY
    cert = result.to_dict()
    deciding = result.certificates[result.chosen_index if result.chosen_index is not None else 0]
    cert["obstacle_ids"] = list(sets.obstacle_ids)
    # Server time past which no tube may use this scene (its earliest mapping): the
    # re-approval dwell never outlasts it (apply_reapproval_dwell).
    shift = inp.clock.scene_shift if inp.clock is not None and inp.clock.scene_shift is not None else 0.0
    cert["scene_valid_until"] = inp.scene.expires_at - shift
    if request.view is not None:
        cert["view_target"] = list(request.view)
    if deciding.obstacle_index is not None and deciding.obstacle_index < len(sets.obstacle_ids):
        cert["obstacle_id"] = sets.obstacle_ids[deciding.obstacle_index]
    # The execution phase ends after the tube's exec_steps; the rest of it is the stop.
    n_exec = result.tube.exec_steps if result.tube.exec_steps is not None else result.tube.n_steps
    exec_end = float(result.tube.t1[n_exec - 1])
    timing: dict[str, float | None] = {"standstill_at": float(result.tube.t1[-1]), "t_state": None,
                                       "valid_until_robot": None}
    if safe:
        if inp.clock is not None and inp.clock.bounds is not None:
            timing["t_state"] = inp.clock.t_state
            timing["valid_until_robot"] = valid_until_robot(exec_end, inp.now, inp.clock.bounds, cfg)
        else:  # one clock: the state stamp and the server agree
            timing["t_state"] = inp.sensor_stamp
            timing["valid_until_robot"] = exec_end
    decision = Decision(
        **request.base, label=label, sigma=Sigma.SAFE if safe else Sigma.UNSAFE,
        verdict=Verdict(result.decision),
        reason=result.reason if not safe else ("view_request" if request.view is not None else note or "verified"),
        u_safe=u, certificate=cert, tube=tube_steps(result.tube),
        verified_until=exec_end if safe else None, trace=inp.trace, **timing,
    )
    return unobserved_space(decision, inp.scene.robots[request.spec.robot_id].unobserved_ahead)


def decide_robot(
    inp: CycleInputs,
    robot: RobotModel,
    sets: RobotSets | None,
    others: list[tuple[str, Tube]],
    cfg: ReachSettings,
    *,
    latency: float,
) -> tuple[Decision, GateResult | None]:
    """One robot, one cycle, on its own (the service batches the same steps for a team:
    :func:`prepare_robot`, :func:`steer_request`, ``plan_candidates``,
    ``evaluate_candidates``, :func:`refine_result`, :func:`decision_for`)."""
    request = prepare_robot(inp, robot, sets, cfg, latency=latency)
    if isinstance(request, Decision):
        return request, None
    assert sets is not None
    request = steer_request(request, robot, sets, others, cfg)
    result = verify_robot(*request.engine_request(), sets.obstacles, sets.corridor, others, reach_config(cfg),
                          t_now=inp.now)
    result, note = refine_result(inp, request, robot, sets, result, others, cfg)
    return decision_for(inp, request, sets, result, cfg, note), result


def _translates(result: GateResult) -> bool:
    return result.decision == "SAFE" and result.chosen_input is not None and result.chosen_input[0] != 0.0


def _choose(result: GateResult, index: int | None, reason: str | None = None) -> GateResult:
    """`result` with candidate `index` chosen (it must be SAFE), or with nothing chosen
    (verdict REPLAN: the robot waits) and `reason`."""
    if index is None:
        return dataclasses.replace(result, decision="REPLAN", reason=reason or result.reason, chosen_index=None,
                                   chosen_input=None)
    tubes = result.candidate_tubes
    assert tubes is not None and result.certificates[index].verdict == "SAFE"
    u = result.inputs[index]
    return dataclasses.replace(result, decision="SAFE", reason=result.certificates[index].reason,
                               chosen_index=index, chosen_input=(float(u[0]), float(u[1])),
                               tube=tubes.candidate(index))


def robot_bodies(robot_id: str, others: Sequence[tuple[str, Tube]], *,
                 standing: bool = False) -> dict[str, tuple[tuple[float, float], float]]:
    """Every other robot's position now (its tube's first centre) and the half-extent of
    its first body set (footprint plus position uncertainty, m); with `standing`, only
    robots whose tube's centre moves less than STANDING_M (one that drives is followed
    or met, not passed)."""
    out: dict[str, tuple[tuple[float, float], float]] = {}
    for rid, tube in others:
        if rid == robot_id:
            continue
        # (from the tube's sets alone, so derived once per tube: every robot of the cycle
        # steers past the same committed tubes)
        travel, pos, r = tube.memo("first_body", functools.partial(_first_body, tube))
        if standing and travel >= STANDING_M:
            continue
        old = out.get(rid)
        out[rid] = (old[0] if old else pos, max(r, old[1] if old else 0.0))
    return out


def _first_body(tube: Tube) -> tuple[float, tuple[float, float], float]:
    """How far the tube's first candidate's centre moves, its first centre and the
    half-extent of its first body set (`robot_bodies`)."""
    travel = float(np.hypot(*(tube.pos_centers[0, -1] - tube.pos_centers[0, 0])))
    pos = (float(tube.pos_centers[0, 0, 0]), float(tube.pos_centers[0, 0, 1]))
    return travel, pos, float(np.abs(tube.pos_generators[0, 0]).sum(axis=-1).max())


def detour_target(target: tuple[float, float], here: tuple[float, float],
                  bodies: Mapping[str, tuple[tuple[float, float], float]], r_self: float,
                  margin: float, corridor: ShapelyPolygon | None = None,
                  edge: BaseGeometry | None = None) -> tuple[float, float]:
    """The steering target moved beside robots standing in the way (issue 12).

    The candidate path is planned without the other robots, so its look-ahead point can
    lie on a robot that yields or is parked there; the candidates would then steer into
    it and stop. With u the direction from here to the target: a robot ahead (along u,
    not beyond the target by more than DETOUR_LEAD·D, D = r_self + r_other + `margin`:
    early enough to move over gently, which a car-like robot needs) and less than D
    to the side of the line makes the target a point D across from it on the side away
    from it (a robot dead ahead is passed on the right), D before it along u (or 0.3 m
    ahead of this robot once it is that close): the robot has moved over before it comes
    level and passes with the room the two tubes need. Selection only: it changes which
    SAFE candidate is best, never what is verified."""
    tx, ty = target
    dx, dy = tx - here[0], ty - here[1]
    n = math.hypot(dx, dy)
    if n < 1e-9:
        return target
    ux, uy = dx / n, dy / n
    nx, ny = -uy, ux  # left of the way
    for rid in sorted(bodies, key=lambda k: math.dist(here, bodies[k][0])):
        (px, py), r = bodies[rid]
        D = r_self + r + margin
        along = (px - here[0]) * ux + (py - here[1]) * uy
        side = (px - here[0]) * nx + (py - here[1]) * ny
        if not (0.0 < along < n + DETOUR_LEAD * D) or abs(side) >= D:
            continue
        if corridor is not None and not corridor.covers(LineString([here, (px, py)])):
            continue  # not in the same stretch of free space (e.g. beyond a doorway)
        away = -1.0 if side >= 0.0 else 1.0  # other on the left (or dead ahead): go right
        ahead = along - min(D, max(0.0, along - 0.3))
        lateral = side + away * D
        point = (here[0] + ahead * ux + lateral * nx, here[1] + ahead * uy + lateral * ny)
        if corridor is None:
            return point
        point = centred_target(point, corridor, PASS_CENTRE_M, edge=edge)
        if corridor.covers(LineString([here, point])):
            return point  # reachable in a straight line through free space: the detour
    return target


#: A robot whose committed tube's centre moves less than this (m) stands: it is passed.
STANDING_M = 0.1
#: `detour_target` starts moving over this many D before the robot to pass, and the
#: corridor margin (m) kept while passing (instead of `centre_margin_m`).
DETOUR_LEAD = 1.5
PASS_CENTRE_M = 0.25


def yield_ways(robot_id: str, inp: CycleInputs, others: Sequence[tuple[str, Tube]],
               cfg: ReachSettings) -> tuple[list[tuple[tuple[float, float], ...]], float]:
    """Ways of the robots this one gives way to (every other robot not itself proposed
    YIELD), each from that robot's position to the end of the next `yield_way_m` of its
    candidate path, and the largest half-extent of their first body sets (m)."""
    ways: list[tuple[tuple[float, float], ...]] = []
    radius = 0.0
    for rid, (pos, r) in robot_bodies(robot_id, others).items():
        if inp.proposal is not None and inp.proposal.action_for(rid) is Action.YIELD:
            continue
        radius = max(radius, r)
        rc = inp.scene.robots.get(rid) if inp.scene is not None else None
        way = way_ahead(rc.candidate_path if rc is not None else [], pos, None, cfg.yield_way_m)
        ways.append(way or (pos,))
    return ways, radius


def choose_yield(result: GateResult, q: tuple[float, float, float], robot: RobotModel, inp: CycleInputs,
                 others: Sequence[tuple[str, Tube]], cfg: ReachSettings) -> tuple[GateResult, str | None]:
    """The YIELD choice among the verified candidates (`select_yield`): wait where the
    robot is clear of the others' ways, else back off or sidestep away from them. Only
    ever picks a candidate whose certificate is SAFE."""
    if result.decision != "SAFE":
        return result, None
    ways, r_other = yield_ways(robot.robot_id, inp, others, cfg)
    clear = robot.config.footprint_radius + r_other + cfg.yield_margin_m
    best = select_yield(result.inputs, result.certificates, q, ways, clear, horizon=cfg.dt * cfg.steps)
    if best is None:
        return _choose(result, None, "yield: nothing verified"), None
    moving = bool(result.inputs[best].any())
    return _choose(result, best), ("yield: backing off" if moving else "yield: waiting clear")


def centred_target(target: tuple[float, float], corridor: ShapelyPolygon | None,
                   margin: float, *, edge: BaseGeometry | None = None) -> tuple[float, float]:
    """A steering target less than `margin` inside the corridor (or outside it) moves
    away from the nearest boundary point until it is `margin` inside (at most; a passage
    narrower than 2·margin gets its middle). Selection only."""
    if corridor is None or margin <= 0.0:
        return target
    p = Point(target)
    inside = corridor.contains(p)
    if edge is None:  # (the corridor's boundary: `RobotSets.corridor_boundary` when given)
        edge = corridor.boundary
    d = edge.distance(p)
    if inside and d >= margin:
        return target
    b = nearest_points(edge, p)[0]
    dx, dy = p.x - b.x, p.y - b.y
    n = math.hypot(dx, dy)
    if n < 1e-9:
        return target
    sign = 1.0 if inside else -1.0  # outside: the inward direction is toward the boundary
    ux, uy = sign * dx / n, sign * dy / n
    # Step inward to `margin`, but not across the passage: stop where the far side is as near.
    step = margin
    for _ in range(8):
        c = Point(b.x + ux * step, b.y + uy * step)
        if corridor.contains(c) and edge.distance(c) >= 0.999 * min(step, margin):
            return (float(c.x), float(c.y))
        step *= 0.5
    return target


def centred_choice(result: GateResult, q: tuple[float, float, float], target: tuple[float, float] | None,
                   sets: RobotSets, cfg: ReachSettings, *, margin: float) -> GateResult:
    """Re-rank the SAFE candidates with the corridor margin of their arc ends: `select_best`'s
    cost plus max(0, `margin` − their margin) (0 outside the corridor). Selection only:
    the choice stays among candidates the predicates found SAFE."""
    if result.decision != "SAFE" or sets.corridor_shape is None or margin <= 0.0:
        return result
    horizon = cfg.dt * cfg.steps
    state = np.asarray(q, np.float64)
    ends = nominal_endpoints(state, result.inputs, horizon)
    shape = sets.corridor_shape
    pts = shapely.points(ends)
    margins = np.where(shapely.contains(shape, pts), shapely.distance(sets.corridor_boundary, pts), 0.0)
    penalty = np.maximum(0.0, margin - margins)
    # `select_best` without its argument checks: the inputs and certificates are the
    # engine's own result, the state and target those the engine was asked about (checked
    # there, `plan_candidates`), the penalty computed here from them.
    goal = None if target is None else np.asarray(target, np.float64).reshape(2)
    best = select_best_unchecked(result.inputs, result.certificates, state, goal, horizon, penalty)
    return result if best is None or best == result.chosen_index else _choose(result, best)


def _turn_sign(inp: CycleInputs) -> float:
    """Direction of a turn on the spot in progress: of the latest such command the robot
    may still execute, else of its measured yaw rate while it stands (0: none)."""
    for v, w in reversed(inp.executing):
        if v == 0.0 and w != 0.0:
            return math.copysign(1.0, w)
    if abs(inp.state.v) < 0.05 and abs(inp.state.omega) > 0.1:
        return math.copysign(1.0, inp.state.omega)
    return 0.0


def turn_exit(q: tuple[float, float, float], spec: RobotReachSpec, omega: float, sets: RobotSets,
              others: Sequence[tuple[str, Tube]], cfg: ReachSettings, *, t_now: float) -> float | None:
    """Smallest turn (rad) in the direction of `omega` after which a translating
    candidate (straight, at creep speed) is verified from the same place, within
    `turn_exit_s` of turning at |omega|; None when there is none. Probes the headings
    every `turn_probe_rad` with the robot's own sets, spec and the others' tubes."""
    k = max(1, int(math.floor(abs(omega) * cfg.turn_exit_s / cfg.turn_probe_rad + 1e-9)))
    angles = cfg.turn_probe_rad * np.arange(1, k + 1)
    states = np.stack([np.full(k, q[0]), np.full(k, q[1]), q[2] + math.copysign(1.0, omega) * angles], axis=-1)
    inputs = np.tile([[0.25 * min(spec.v_cruise, spec.v_max), 0.0]], (k, 1))
    # The probes start where the turn ends, at rest: what a translating candidate from
    # there would be verified as once the turn has stopped.
    probe = dataclasses.replace(spec, current_input=None, executing=())
    certs = verify_inputs(states, probe, inputs, sets.obstacles, sets.corridor, others, reach_config(cfg),
                          t_now=t_now)
    ok = [float(a) for a, c in zip(angles, certs, strict=True) if c.verdict == "SAFE"]
    return ok[0] if ok else None


def progress_rule(result: GateResult, q: tuple[float, float, float], spec: RobotReachSpec, inp: CycleInputs,
                  sets: RobotSets, others: Sequence[tuple[str, Tube]], cfg: ReachSettings) -> tuple[GateResult, str | None]:
    """Turning on the spot is chosen only when it leads somewhere (issue 12).

    A chosen SAFE turn on the spot (v = 0) stands only if (1) it keeps the direction of a
    turn in progress (`_turn_sign`; otherwise the SAFE turn the other way is taken, and
    without one the robot waits: no ±ω oscillation) and (2) `turn_exit` finds, within
    `turn_exit_s` of turning on, a heading from which a translating candidate is
    verified. Otherwise the robot waits: verdict REPLAN, reason `no_progress`. The rule
    only ever withholds or swaps one SAFE candidate for another, so it cannot approve
    anything the predicates did not."""
    if result.decision != "SAFE" or result.chosen_input is None or result.chosen_input[0] != 0.0:
        return result, None
    w = result.chosen_input[1]
    if w == 0.0:
        return result, None
    sign = _turn_sign(inp)
    index = result.chosen_index
    if sign != 0.0 and math.copysign(1.0, w) != sign:
        same = [i for i, (u, c) in enumerate(zip(result.inputs, result.certificates, strict=True))
                if c.verdict == "SAFE" and u[0] == 0.0 and u[1] != 0.0 and math.copysign(1.0, u[1]) == sign]
        if not same:
            return _choose(result, None, "no_progress: the turn in progress cannot go on, and turning back "
                                         "would oscillate"), None
        index = same[0]
        w = float(result.inputs[index][1])
    exit_rad = turn_exit(q, spec, w, sets, others, cfg, t_now=inp.now)
    if exit_rad is None:
        return _choose(result, None, f"no_progress: no translating candidate within {cfg.turn_exit_s:g}s of "
                                     "turning on the spot"), None
    return _choose(result, index), f"turn_to_exit: {exit_rad:.2f} rad"


def unobserved_space(decision: Decision, unobserved_ahead: tuple[float, float] | None) -> Decision:
    """A robot whose way ahead no camera has observed free (DESIGN rule 7) and whose
    candidates all leave the corridor waits for a camera to look: WAIT `unobserved_space`
    (the reasoner turns the camera robot toward that point)."""
    if decision.sigma is Sigma.SAFE or unobserved_ahead is None or not decision.reason.startswith("corridor_exit"):
        return decision
    return decision.model_copy(update={"label": DecisionLabel.WAIT, "reason": "unobserved_space"})


def apply_reapproval_dwell(decision: Decision, withheld: tuple[float, DecisionLabel] | None,
                           cfg: ReachSettings) -> Decision:
    """Motion is re-approved only after `reapproval_dwell_s` without a withheld decision.

    `withheld` is (time, label) of the robot's last withheld decision; while dwelling the
    robot keeps that label. Only ever turns an approval into a withheld decision (never
    the reverse), so it cannot make the gate less safe; it stops approve/withhold chatter
    when a detection flickers between frames. In a scene without dynamic obstacles a
    creeping approval (0 < |v| ≤ `dwell_exempt_speed_mps`) of a robot passing another or
    giving way (AVOID_AND_PROCEED, YIELD) is exempt (issue 12): squeezing past another
    robot the margins are a few centimetres, every second cycle may be withheld, and
    holding the slowest motion until 0.3 s pass without one froze both robots for good;
    stopping from a creep is a jolt of at most that speed. Near people (dynamic
    obstacles) and in plain PROCEED the dwell stays as it was.

    The dwell never exceeds what remains of the scene (issue 12): a scene that arrives
    old (a slow model) may carry tubes for less than the dwell; waiting out the full dwell
    would let it expire unused, every time. So the dwell is cut to the time the scene can
    still carry a tube like this one (`scene_valid_until` − the tube's standstill time).
    Shortening it is safe: the decision it lets through was verified like any other.
    """
    if decision.sigma is not Sigma.SAFE or withheld is None or not decision.label.moves:
        return decision
    if (not decision.dynamic_scene and decision.proposal in (Action.AVOID_AND_PROCEED, Action.YIELD)
            and 0.0 < abs(decision.u_safe.v) <= cfg.dwell_exempt_speed_mps):
        return decision
    waited = decision.stamp - withheld[0]
    dwell = cfg.reapproval_dwell_s
    valid_until = (decision.certificate or {}).get("scene_valid_until")
    if isinstance(valid_until, (int, float)) and decision.standstill_at is not None:
        dwell = min(dwell, max(0.0, float(valid_until) - decision.standstill_at))
    if at_least(waited, dwell):
        return decision
    return decision.model_copy(update={
        "label": withheld[1], "sigma": Sigma.UNSAFE, "u_safe": ZERO_VELOCITY, "verified_until": None,
        "t_state": None, "valid_until_robot": None,
        "reason": f"reapproval_dwell: withheld {waited:.2f}s ago < {dwell:.2f}s",
    })


# -- the team cycle ---------------------------------------------------------------------

#: Failure stages whose events are about the scene: they invalidate older scenes.
SCENE_STAGES = ("sync", "scene", "geometry")

#: Reasons of the decisions that hold a robot because the reasoner asked for it
#: (`prepare_robot`): the gate was not asked (`TeamGate._released_to_last`).
PROPOSAL_HOLDS = frozenset({"proposal_hold", "proposal_stop", "proposal_replan"})


@dataclass
class TeamCycle:
    """One cycle's inputs before the engine runs (:meth:`TeamGate.prepare_cycle`), and
    what the cycle wants counted and logged (the service drains both, :meth:`drain`)."""

    now: float
    states: dict[str, SyncedRobotState]
    latency: dict[str, float]
    #: Per robot, the earliest server time its state may have been measured at, less the
    #: gate's allowance: ledger entries ending after it are `executing`.
    since: dict[str, float]
    executing: dict[str, list[LedgerEntry]]
    inputs: dict[str, CycleInputs] = field(default_factory=dict)
    #: Decisions that need no engine (held, or a proposal that asks for no motion).
    early: dict[str, Decision] = field(default_factory=dict)
    requests: dict[str, RobotRequest] = field(default_factory=dict)
    sets: dict[str, RobotSets] = field(default_factory=dict)
    #: The verified robots' planned candidates (:meth:`TeamGate.plan_tubes`).
    planned: dict[str, PlannedCandidates] = field(default_factory=dict)
    #: Counter names, and (robot, exception) of every gate error, not yet reported.
    counters: list[str] = field(default_factory=list)
    errors: list[tuple[str, int, Exception]] = field(default_factory=list)

    def drain(self) -> tuple[list[str], list[tuple[str, int, Exception]]]:
        counters, errors = self.counters, self.errors
        self.counters, self.errors = [], []
        return counters, errors


class GateObserver(Protocol):
    """What a test harness (the simulated lab) may watch of the gate, never change: the
    tubes and sets each robot is verified against as the gate uses them, and each
    approval as it enters the ledger. Unset (`TeamGate.observer` None) it costs nothing;
    an observer must not mutate what it is given."""

    def verifying(self, cycle: TeamCycle, robot_id: str, others: Sequence[tuple[str, Tube]],
                  committed: Mapping[str, Sequence[Tube]]) -> None:
        """`robot_id` is about to be verified against `others` (the other robots' committed
        tubes, as η_int takes them) and `cycle.sets[robot_id]`; `committed` is every
        robot's committed tube at that moment."""

    def approved(self, robot_id: str, decision: Decision) -> None:
        """`decision` (SAFE) has entered the ledger."""


class TeamGate:
    """Gate 4 for the whole team, pure: what it holds between packets (the latest scene
    and proposal, scene invalidations, clock-offset bounds, the ledger of approved
    commands, each robot's last withheld decision) and one cycle's decisions. Every time
    is an argument, so a test drives it without a bus or a clock.

    Robots are verified one after another in configuration order against the ledger of
    every command this gate approved that may still be executing (not the bus echo of the
    commands: a lost HOLD cannot shrink it); a robot approved earlier in the cycle is in
    the ledger for the next ones. One cycle (the service's `on_packet`):
    :meth:`prepare_cycle`, :meth:`plan_tubes`, then per robot :meth:`verify` and
    :meth:`settle`."""

    def __init__(self, robots: Mapping[str, RobotConfig], cfg: ReachSettings, *, pedestrian_speed: float,
                 pedestrian_accel: float | None, camera_robot: str | None, earlier_commands_s: float) -> None:
        """`earlier_commands_s`: how long after this gate's first cycle a command approved
        before it may still move a robot (robot-clock seconds): an earlier instance of the
        gate (a restart) approved commands this ledger never saw. The longest validity a
        robot accepts (the agents' `t_valid_max`) wherever an earlier instance may have run;
        0 only where none can have (the robots' agents start with this gate)."""
        if not at_least(earlier_commands_s, 0.0):
            raise ValueError(f"earlier_commands_s: expected a finite value ≥ 0, got {earlier_commands_s!r}")
        self.earlier_commands_s = earlier_commands_s
        #: Server time of the first cycle (None: none yet); `prepare_cycle` sets it.
        self.first_cycle_at: float | None = None
        self.cfg = cfg
        self.pedestrian_speed = pedestrian_speed
        self.pedestrian_accel = pedestrian_accel
        self.camera_robot = camera_robot
        self.robots = {rid: RobotModel(robot_id=rid, config=c) for rid, c in robots.items()}
        #: Per robot, the clock epochs seen (RobotState.clock_epoch), the current one last.
        self._clock_epochs: dict[str, list[int]] = {}
        self.offsets = {rid: ClockOffsetEstimator(window_s=cfg.clock_window_s, drift_bound=cfg.clock_drift_bound)
                        for rid in robots}
        self.ledger = CommandLedger({})
        self.scene: GeometricScene | None = None
        self.proposal: Proposal | None = None
        self.invalid: tuple[str, float] | None = None  # (reason, frame stamp)
        #: The reasoner's failure that withdrew the last proposal (None: none withdrawn).
        self.proposal_invalid: str | None = None
        #: (scene cycle id, robot) → its sets of the scene that do not depend on time and,
        #: with dynamic obstacles, their stepwise inflation (kept together: the kept sets of
        #: a dynamic scene hold no obstacles and are never used without it).
        self._scene_sets: dict[tuple[int, str], tuple[RobotSets, StepwiseInflation | None]] = {}
        #: (scene cycle id, its obstacles' footprints) (`_scene_footprints`).
        self._footprints: tuple[int, tuple[ShapelyPolygon, ...]] | None = None
        self.withheld: dict[str, tuple[float, DecisionLabel]] = {}
        #: Per robot, when it was last withheld by anything but a reasoner's hold
        #: (`PROPOSAL_HOLDS`): the gate's own verdicts and fail-closed inputs.
        self.withheld_not_proposed: dict[str, float] = {}
        # Per robot: when its last engine approval was made, and when one was last cut
        # short (withheld by the gate within `commit_s` of it): `creep_after_cut_s`.
        self.approved_at: dict[str, float] = {}
        self.cut_short_at: dict[str, float] = {}
        #: Evidence seam (the simulated lab's checks): None in a deployment.
        self.observer: GateObserver | None = None

    # -- inputs between packets ------------------------------------------------------

    def scene_arrived(self, scene: GeometricScene, now: float) -> str | None:
        """Take the scene, or say why not (`future_scene`, `older_scene`)."""
        # A scene from the future would make every later real scene "older" for good.
        cam = scene.frame.robot_id if scene.frame is not None else None
        if not at_most(scene.observed_at, now + self.future_allowance(cam, now)):
            return "future_scene"
        if self.scene is not None and scene.observed_at < self.scene.observed_at:
            return "older_scene"
        self.scene = scene
        self.forget_scene_sets()
        if self.invalid is not None and scene.observed_at >= self.invalid[1]:
            self.invalid = None
        return None

    def forget_scene_sets(self) -> None:
        """Drop the sets compiled for the scenes so far (a new scene replaces them)."""
        self._scene_sets.clear()
        self._footprints = None

    def _scene_footprints(self, scene: GeometricScene) -> tuple[ShapelyPolygon, ...]:
        """Every obstacle's footprint in `scene`, the same for every robot: built once."""
        if self._footprints is None or self._footprints[0] != scene.cycle_id:
            self._footprints = (scene.cycle_id, tuple(to_shapely_many([o.footprint for o in scene.obstacles])))
        return self._footprints[1]

    def proposal_arrived(self, proposal: Proposal, now: float) -> str | None:
        """Take the proposal, or say why not (`future_proposal`: stamped further ahead of
        the gate's clock than `max_future_s`, the reasoner's clock being the server's; it
        would never grow stale)."""
        if not at_most(proposal.stamp, now + self.cfg.max_future_s):
            return "future_proposal"
        self.proposal, self.proposal_invalid = proposal, None
        return None

    def event_arrived(self, event: FailureEvent, topic_stage: str | None, now: float) -> str | None:
        """Note a failure event that invalidates the scene, or say why it is refused
        (`event_stage_mismatch`, `future_event`); None also for events about no scene."""
        if event.stage != topic_stage:
            # The broker ACL lets each service write only its own events topic; a payload
            # claiming another stage is refused, so no account can speak for another gate.
            return "event_stage_mismatch"
        if event.stage == "reasoner":
            # The reasoner governs proposals: one that failed after the proposal in force
            # was made (its loop crashed, its reply was refused) leaves no proposal until a
            # newer one arrives (a HOLD proposal usually follows at once).
            if not at_most(event.stamp, now + self.cfg.max_future_s):
                return "future_event"
            if self.proposal is not None and self.proposal.stamp <= event.stamp:
                self.proposal, self.proposal_invalid = None, event.reason
            return None
        if event.stage not in SCENE_STAGES:
            return None
        # The frame the failure is about; a failure its service could not tie to a frame
        # (an exception, an unparseable or unpublishable payload, a frame stamped in the
        # future) is about whatever that service saw up to the event: every scene observed
        # before the event's own stamp is suspect until a newer one arrives.
        about = event.frame_stamp if event.frame_stamp is not None else event.stamp
        if not at_most(about, now + self.future_allowance(self.camera_robot, now)):
            # It could never be cleared by a real scene: refuse it rather than hold forever.
            return "future_event"
        if event.stage == "sync" and event.robots and event.frame_stamp is None:
            # Robots the sync gate held on their own streams (`admit_robots`): what that
            # stage governs here is their states, and the state packet already carries each
            # as held (a set that grows with its age; the command service holds them too).
            # The scene is not theirs: a frame is aligned on its own and fails with its
            # frame_stamp. Invalidating it held the whole team for one robot's late sample
            # (issue 16: at 8 robots most withheld decisions were `scene_invalid:sync_violation`).
            return None
        if self.scene is None or about > self.scene.observed_at:
            self.invalid = (event.reason, about)
        return None

    def future_allowance(self, robot_id: str | None, now: float) -> float:
        """How far a stamp on `robot_id`'s clock may lead the gate's: the configured bound
        plus the upper bound of that robot's clock offset (when estimated, never more
        than the largest offset the gate accepts at all)."""
        est = self.offsets.get(robot_id) if robot_id is not None else None
        bounds = est.bounds(now) if est is not None else None
        lead = bounds.high if bounds is not None and at_most(bounds.high, self.cfg.max_clock_offset_s) else 0.0
        return self.cfg.max_future_s + max(0.0, lead)

    def robot_state_arrived(self, state: RobotState, topic_robot: str | None, now: float) -> bool:
        """A robot's state: its stamp and command echo bound its clock offset, and its
        last applied cycle lets the ledger forget what it replaced; False: refused
        (unknown robot, or a payload on another robot's topic)."""
        est = self.offsets.get(state.robot_id)
        if est is None or topic_robot != state.robot_id:
            return False
        epoch = self._clock_epochs.setdefault(state.robot_id, [state.clock_epoch])
        if state.clock_epoch != epoch[-1]:
            if state.clock_epoch in epoch:
                return True  # a state from before the step, delivered late: not about this clock
            # The robot's wall clock was stepped (or its agent restarted): what was observed
            # of its offset no longer holds, even a step smaller than the bounds' width.
            est = self.offsets[state.robot_id] = ClockOffsetEstimator(
                window_s=self.cfg.clock_window_s, drift_bound=self.cfg.clock_drift_bound)
            epoch.append(state.clock_epoch)
            del epoch[:-16]
        est.telemetry(state.stamp, now)
        if state.last_cmd_t_k is not None and state.last_cmd_received is not None:
            est.echo(state.last_cmd_t_k, state.last_cmd_received, now)
        if state.last_applied_cycle is not None:
            self.ledger.applied(state.robot_id, state.last_applied_cycle)
        return True

    # -- one cycle ---------------------------------------------------------------------

    def clock_view(self, robot_id: str, state: SyncedRobotState, now: float) -> ClockView:
        """The robot's state stamp (its odometry, where the pose comes from) and offset
        bounds, and the bound of the clock the current scene was stamped on."""
        t_state = next((s.stamp for s in state.streams if s.stream == "odom"), None)
        if t_state is None:
            t_state = min(s.stamp for s in state.streams) if state.streams else float("nan")
        shift: float | None = 0.0
        shift_low: float | None = 0.0
        if self.scene is not None and self.scene.frame is not None:
            cam = self.offsets.get(self.scene.frame.robot_id)
            cam_bounds = cam.bounds(now) if cam is not None else None
            shift = cam_bounds.high if cam_bounds is not None else None
            shift_low = cam_bounds.low if cam_bounds is not None else None
        return ClockView(t_state=t_state, bounds=self.offsets[robot_id].bounds(now), scene_shift=shift,
                         scene_shift_low=shift_low)

    def robot_sets(self, robot_id: str, now: float, *, steps: int | None = None,
                   scene_shift: float = 0.0, scene_shift_low: float | None = None) -> RobotSets | None:
        """The robot's compiled sets of the current scene at `now` (None: not in it).
        Static sets are compiled once per scene; dynamic obstacles grow with `now`."""
        scene = self.scene
        if scene is None or robot_id not in scene.robots:
            return None
        key = (scene.cycle_id, robot_id)
        sets, inflation = self._scene_sets.get(key) or self._compile_sets(scene, robot_id)
        if inflation is None:
            return sets
        # Only the dynamic obstacles' growth depends on `now` (rule 2).
        return dataclasses.replace(sets, obstacles=inflation.at(now, steps or self.cfg.steps, scene_shift,
                                                                scene_shift_low))

    def compile_scene_sets(self) -> None:
        """Every robot's sets of the scene just taken, compiled now rather than inside the
        next cycle: the same sets `robot_sets` compiles there (no decision changes), only
        the work moves to the scene's arrival, between packets, so the first cycle after
        a new scene is no longer the one that overruns the cycle period (`bench load`).
        A robot whose sets fail to compile is left to that cycle, which compiles them
        again and holds it with the error (counted and logged as `gate_error`)."""
        scene = self.scene
        if scene is None:
            return
        for rid in self.robots:
            key = (scene.cycle_id, rid)
            if rid in scene.robots and key not in self._scene_sets:
                with contextlib.suppress(Exception):  # reported by that cycle (above)
                    self._compile_sets(scene, rid)

    def _compile_sets(self, scene: GeometricScene, robot_id: str) -> tuple[RobotSets, StepwiseInflation | None]:
        """The robot's sets of `scene` that do not depend on time and, with dynamic
        obstacles, their stepwise inflation, which `robot_sets` takes at each cycle's time
        (the sets' own obstacles are then none: always replaced); kept for the scene only
        once both are built."""
        rc = scene.robots[robot_id]
        members = [o for o in scene.obstacles if o.obstacle_id in rc.inflated]
        ids = tuple(o.obstacle_id for o in members)
        inflation = None
        if any(o.dynamic for o in scene.obstacles):
            inflation = StepwiseInflation(
                members, rc, pedestrian_speed=self.pedestrian_speed, dt=self.cfg.dt,
                band_steps=-(-self.cfg.steps // self.cfg.dynamic_bands), accel=self.pedestrian_accel)
            obstacles = compile_obstacles([])
        else:
            obstacles = compile_obstacles(to_shapely_many([rc.inflated[o.obstacle_id] for o in members]))
        corridor_shape = None
        corridor = None
        if rc.corridor is not None:
            parts = rc.corridor if isinstance(rc.corridor, list) else [rc.corridor]
            corridor_shape = unary_union(to_shapely_many(parts))
            if not corridor_shape.is_empty:
                corridor = compile_corridor(corridor_shape)
                # Asked every cycle whether points lie inside it, and how far from its
                # edge (steering, centring, clearance): prepared once per scene.
                shapely.prepare(corridor_shape)
        sets = RobotSets(obstacles=obstacles, obstacle_ids=ids, corridor=corridor,
                         raw_footprints=self._scene_footprints(scene),
                         corridor_shape=corridor_shape if corridor is not None else None)
        self._scene_sets[(scene.cycle_id, robot_id)] = (sets, inflation)
        return sets, inflation

    def prepare_cycle(self, packet: SyncedPacket, now: float) -> TeamCycle:
        """Everything of one cycle that comes before the tubes, at one instant `now`: every
        robot's tubes, scene age and ledger are taken at it, so they agree (a decision
        published later only finds its robot further along a tube that already covers the
        inputs it may apply meanwhile). Robots that cannot be verified get their Decision
        here (`early`); the others a request to the engine."""
        if self.first_cycle_at is None:
            self.first_cycle_at = now
            self._inherit_earlier_commands(now)
        states = {rid: st for rid, st in packet.robots.items() if rid in self.robots}
        views = {rid: self.clock_view(rid, st, now) for rid, st in states.items()}
        # Largest age of each robot's state on the server clock (for the initial-set growth
        # and the others' tubes); a robot whose clock cannot be placed is held below.
        unplaced = [rid for rid, v in views.items() if clock_reason(v, now, self.cfg) is not None]
        latency = {rid: (state_age_bound(v, now) if rid not in unplaced else 0.0)
                   + self.cfg.delivery_allowance_s for rid, v in views.items()}
        for rid, age in latency.items():
            if states[rid].held is None and not at_most(age, LEDGER_MEMORY_S):
                states[rid] = states[rid].model_copy(update={"held": "state_older_than_ledger"})
        missing = [rid for rid in self.robots if rid not in states]
        # What each robot may execute after its state was measured (an unplaced or missing
        # robot: everything remembered; nobody moves near it anyway).
        since = {rid: now - latency[rid] if rid in latency and rid not in unplaced else -math.inf
                 for rid in self.robots}
        cycle = TeamCycle(now=now, states=states, latency=latency, since=since,
                          executing={rid: self.ledger.executing(rid, since[rid]) for rid in self.robots})
        trace = packet.trace.merge(self.scene_trace()).mark("reach_in", now)
        for rid, model in self.robots.items():
            state = states.get(rid)
            inherited = max((e.until for e in cycle.executing[rid] if e.inherited), default=None)
            hold = early_hold(rid, state, missing=missing, unplaced=unplaced, inherited_until=inherited)
            if state is None:
                assert hold is not None  # (a robot the packet lacks is always held)
                cycle.counters.extend(hold.counters)
                cycle.early[rid] = held_decision(packet.cycle_id, rid, now, packet.trace.marks.get("sensor", packet.stamp),
                                                 trace, hold.reason)
                continue
            view = views[rid]
            inp = CycleInputs(cycle_id=packet.cycle_id, now=now, sensor_stamp=sensor_stamp(view, packet),
                              state=state, scene=self.scene,
                              scene_invalid=self.invalid[0] if self.invalid else None, proposal=self.proposal,
                              proposal_invalid=self.proposal_invalid,
                              trace=trace, clock=view, executing=tuple(e.u for e in cycle.executing[rid]))
            cycle.inputs[rid] = inp
            if hold is not None:
                cycle.counters.extend(hold.counters)
                cycle.early[rid] = held_decision(packet.cycle_id, rid, now, inp.sensor_stamp, trace, hold.reason)
                continue
            try:
                steps = model.max_tube_steps(state, self.cfg)
                sets = self.robot_sets(rid, now, steps=steps, scene_shift=view.scene_shift or 0.0,
                                       scene_shift_low=view.scene_shift_low)
                prepared = prepare_robot(inp, model, sets, self.cfg, latency=latency[rid], max_steps=steps)
            except Exception as exc:
                cycle.early[rid] = gate_error(cycle, rid, inp, exc)
                continue
            if isinstance(prepared, Decision):
                if prepared.label is DecisionLabel.HOLD and not prepared.reason.startswith("clock_offset"):
                    # A fail-closed input (no, stale or invalid scene or proposal): counted
                    # and logged by reason (the clock's holds are counted in `settle`).
                    cycle.counters.append(f"rejected.{prepared.reason.split(':', 1)[0]}")
                cycle.early[rid] = prepared
            else:
                assert sets is not None
                cycle.requests[rid], cycle.sets[rid] = prepared, sets
        return cycle

    def _inherit_earlier_commands(self, now: float) -> None:
        """At the first cycle (`now`): every robot may still execute a command an earlier
        instance approved, any input of its platform, until the longest validity a robot
        accepts has passed since this gate started. That command was computed from a
        state the robot measured before now, and the robot runs it at most
        `earlier_commands_s` of its own clock past that state's stamp: on the server's
        clock, drifting by at most ρ, until now + earlier_commands_s / (1 − ρ), whatever
        the offset."""
        if self.earlier_commands_s <= 0.0:
            return
        until = now + self.earlier_commands_s / (1.0 - self.cfg.clock_drift_bound)
        for rid, model in self.robots.items():
            self.ledger.inherit(rid, held_inputs(model), until)

    def plan_tubes(self, cycle: TeamCycle) -> tuple[dict[str, list[Tube]], dict[str, PlannedCandidates]]:
        """The cycle's tubes, computed once (issue 16): every robot's committed tube and
        every verified robot's candidate tubes, in as few batches as their shapes allow.
        A failure holds every robot that was to be verified (gate error)."""
        if not cycle.requests:
            return {}, {}
        try:
            committed = committed_tubes_for(self.robots, cycle.states, cycle.executing, now=cycle.now,
                                            latency=cycle.latency, cfg=self.cfg,
                                            specs={rid: r.spec for rid, r in cycle.requests.items()})
            for rid, request in cycle.requests.items():
                request = steer_request(request, self.robots[rid], cycle.sets[rid], others_of(rid, committed),
                                        self.cfg)
                if at_most(cycle.now - self.cut_short_at.get(rid, -math.inf), self.cfg.creep_after_cut_s):
                    request = dataclasses.replace(request, creep_first=True)
                cycle.requests[rid] = request
            planned = plan_candidates([r.engine_request() for r in cycle.requests.values()], reach_config(self.cfg),
                                      t_now=cycle.now)
        except Exception as exc:
            for rid in cycle.requests:
                cycle.early[rid] = gate_error(cycle, rid, cycle.inputs[rid], exc)
            return {}, {}
        cycle.planned = dict(zip(cycle.requests, planned, strict=True))
        return committed, cycle.planned

    def verify(self, cycle: TeamCycle, rid: str, committed: Mapping[str, Sequence[Tube]],
               planned: Mapping[str, PlannedCandidates]) -> tuple[Decision, GateResult | None]:
        """The engine's verdict for one robot against the others' tubes as they stand now
        (an approval earlier in this cycle is among them), and its Decision."""
        decision = cycle.early.get(rid)
        if decision is not None:
            return decision, None
        others = others_of(rid, committed)
        if self.observer is not None:
            self.observer.verifying(cycle, rid, others, committed)
        try:
            sets = cycle.sets[rid]
            result = evaluate_candidates(planned[rid], sets.obstacles, sets.corridor, others, reach_config(self.cfg))
            result, note = refine_result(cycle.inputs[rid], cycle.requests[rid], self.robots[rid], sets, result,
                                         others, self.cfg)
            return decision_for(cycle.inputs[rid], cycle.requests[rid], sets, result, self.cfg, note), result
        except Exception as exc:
            return gate_error(cycle, rid, cycle.inputs[rid], exc), None

    def settle(self, cycle: TeamCycle, rid: str, decision: Decision, result: GateResult | None,
               committed: dict[str, list[Tube]]) -> Decision:
        """What the gate keeps of one robot's verdict, and the Decision it publishes: the
        re-approval dwell applied (unless the robot is released from a reasoner's hold to
        an approval that lasts, `_released_to_last`); an approval in the ledger (and its verified tube in
        place of the committed one) before the next robot is evaluated."""
        if decision.reason.startswith("clock_offset") and not decision.label.moves:
            cycle.counters.append("held.clock_offset")
        if not decision.label.moves:
            self.withheld[rid] = (decision.stamp, decision.label)  # the gate's verdict, before the dwell
            if decision.reason not in PROPOSAL_HOLDS:
                self.withheld_not_proposed[rid] = decision.stamp
        self._note_cut_short(rid, decision, result)
        try:
            released = self._released_to_last(cycle, rid, decision, result, committed)
        except Exception as exc:  # counted and logged as a gate error; the dwell stays
            cycle.errors.append((rid, decision.cycle_id, exc))
            released = False
        if not released:
            decision = apply_reapproval_dwell(decision, self.withheld.get(rid), self.cfg)
        if decision.sigma is Sigma.SAFE and decision.verified_until is not None and result is not None:
            # In the ledger before it is published: the next robot's η_int sees it,
            # and so does every later cycle until it expires, echo or no echo.
            self.ledger.approve(rid, (decision.u_safe.v, decision.u_safe.omega), decision.verified_until,
                                decision.cycle_id)
            if self.observer is not None:
                self.observer.approved(rid, decision)
            committed[rid] = committed_after_approval(
                result, self.ledger.executing(rid, cycle.since[rid]), self.robots[rid], cycle.states[rid], now=cycle.now,
                latency=cycle.latency[rid], cfg=self.cfg)
        return decision

    def _released_to_last(self, cycle: TeamCycle, rid: str, decision: Decision, result: GateResult | None,
                          committed: Mapping[str, Sequence[Tube]]) -> bool:
        """An approval that needs no re-approval dwell: the robot was withheld only by the
        reasoner's hold (REPLAN, HOLD, STOP proposals) for at least the dwell, and the
        approval will last it out, as far as the gate can tell (below): the dynamic
        obstacles' sets aged by the dwell (every person `reapproval_dwell_s` older), the
        robot under way.

        The dwell stops approve/withhold chatter of the gate's own verdicts (a detection
        flickering between frames, a person's set outgrowing a creep as the scene ages).
        Once the reasoner releases a robot it held, the gate has not been asked for a while;
        the dwell then only delayed a start the gate can prove for the whole dwell (issue
        12: the SVEA waiting behind the Go2 lost 0.3 s at every release), while near a
        person the aged check fails and the dwell stays (the Go2 released beside the
        person it waited for would be approved for four cycles, then withdrawn). "Will
        last": the robot's fan at the dwell's end (where the new command takes it then, at
        its speed, the command in its hull) still has a SAFE translating candidate against
        the aged sets and the others' tubes as they stand. Skipping the dwell approves only
        what the gate verified this cycle (η_obs, η_cor, η_int as always); the check itself
        only withholds."""
        if (result is None or decision.sigma is not Sigma.SAFE or not decision.label.moves
                or result.chosen_index is None or self.cfg.reapproval_dwell_s <= 0.0):
            return False
        withheld = self.withheld.get(rid)
        dwell = self.cfg.reapproval_dwell_s
        if withheld is None or withheld[1].moves or at_least(decision.stamp - withheld[0], dwell):
            return False  # (no dwell to skip)
        last = self.withheld_not_proposed.get(rid)
        if last is not None and not at_least(decision.stamp - last, dwell):
            return False  # the gate itself (or an input) withheld it within the dwell
        planned = cycle.planned.get(rid)
        if planned is None or not np.array_equal(planned.inputs, result.inputs):
            return False  # a refined fan (CREEP, YIELD): left to the dwell
        # The robot at the dwell's end: where the new command takes it in that time, at its
        # speed, the command still executing (a cruise fan provable from standing may not
        # be once moving: each commitment reaches further, C1's clutter); every person
        # aged by the dwell.
        inp, request, robot = cycle.inputs[rid], cycle.requests[rid], self.robots[rid]
        assert result.chosen_input is not None
        u = (float(result.chosen_input[0]), float(result.chosen_input[1]))
        executing = (*inp.executing, u)
        there = _arc_end(request.state, u, dwell)
        moving = inp.state.model_copy(update={"v": u[0], "omega": u[1], "pose": inp.state.pose.model_copy(
            update={"x": there[0], "y": there[1], "theta": there[2]})})
        spec = reach_spec(robot, moving, initial_radius(moving, robot, cycle.latency[rid], self.cfg, executing),
                          executing)
        view = inp.clock
        sets = self.robot_sets(rid, cycle.now + dwell, steps=robot.max_tube_steps(moving, self.cfg),
                               scene_shift=(view.scene_shift or 0.0) if view is not None else 0.0,
                               scene_shift_low=view.scene_shift_low if view is not None else None)
        if sets is None:
            return False
        rc = reach_config(self.cfg)
        (under_way,) = plan_candidates([(there, spec, request.mode.value, request.target)], rc, t_now=cycle.now)
        later = evaluate_candidates(under_way, sets.obstacles, sets.corridor, others_of(rid, committed), rc)
        return any(v == "SAFE" and abs(float(w[0])) > 0.0 for v, w in zip(later.verdicts, later.inputs, strict=True))

    def _note_cut_short(self, rid: str, decision: Decision, result: GateResult | None) -> None:
        """Track approvals the gate itself withdraws at once (`creep_after_cut_s`): an
        engine verdict that withholds within `commit_s` of the robot's last approval, for
        the static scene (corridor or static obstacles; not another robot or a person,
        whose sets move: creeping there only stutters, as S3 showed)."""
        if result is None:
            return
        if decision.label.moves and decision.sigma is Sigma.SAFE:
            self.approved_at[rid] = decision.stamp
        elif (not decision.label.moves and result.decision != "SAFE" and not decision.dynamic_scene
              and result.reason.startswith(("corridor_exit", "obstacle_intersection"))
              and at_most(decision.stamp - self.approved_at.get(rid, -math.inf), self.cfg.commit_s or 0.0)):
            self.cut_short_at[rid] = decision.stamp

    def scene_trace(self) -> LatencyTrace:
        """The model and geometry marks of the scene and proposal in use."""
        marks = {}
        model = {}
        if self.scene is not None:
            marks.update({k: v for k, v in self.scene.trace.marks.items() if k.startswith(("vlm", "geometry"))})
            model.update({k: v for k, v in self.scene.trace.model.items() if k.startswith("vlm")})
        if self.proposal is not None:
            marks.update({k: v for k, v in self.proposal.trace.marks.items() if k.startswith("llm")})
            model.update({k: v for k, v in self.proposal.trace.model.items() if k.startswith("llm")})
        return LatencyTrace(marks=marks, model=model)


def _arc_end(q: tuple[float, float, float], u: tuple[float, float], t: float) -> tuple[float, float, float]:
    """Where input u = (v, ω), held for t seconds, takes a unicycle from q (nominal)."""
    x, y, th = q
    v, w = u
    th1 = th + w * t
    if abs(w) < 1e-9:
        return (x + v * t * math.cos(th), y + v * t * math.sin(th), th1)
    return (x + v / w * (math.sin(th1) - math.sin(th)), y - v / w * (math.cos(th1) - math.cos(th)), th1)


def held_decision(cycle_id: int, rid: str, now: float, sensor: float, trace: LatencyTrace,
                  reason: str) -> Decision:
    """HOLD before the engine is asked (the reason names what is missing)."""
    return Decision(cycle_id=cycle_id, robot_id=rid, stamp=now, sensor_stamp=sensor,
                    label=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, verdict=None, reason=reason, trace=trace)


def gate_error(cycle: TeamCycle, rid: str, inp: CycleInputs, exc: Exception) -> Decision:
    """A bug or a malformed scene must still end in an explicit HOLD for this robot (the
    service counts and logs the error)."""
    cycle.errors.append((rid, inp.cycle_id, exc))
    return held_decision(inp.cycle_id, rid, inp.now, inp.sensor_stamp, inp.trace, f"gate_error:{type(exc).__name__}")


def sensor_stamp(view: ClockView, packet: SyncedPacket) -> float:
    """Earliest server time of the robot's state the decision uses (T_total starts
    here). The scene's age is not in T_total since issue 12: it is bounded by the
    scene's validity instead (no tube step may end after `expires_at`, and every set
    is inflated for its age: DESIGN rule 2). Unplaceable clocks fall back to the
    packet's sensor mark."""
    fallback = packet.trace.marks.get("sensor", packet.stamp)
    if view.bounds is None:
        return fallback
    return view.state_earliest()
