"""Gate 4 decisions, pure: one robot, one cycle → a Decision with its certificate.

The only place in reachgate that may produce σ = SAFE. It does so only when the
reachability engine (`shared.reach`) found a candidate whose tube satisfies η_obs, η_cor
and η_int (paper eqs. 12-13), computed with this robot's own state, input set, footprint
and disturbance, against every command another robot may still be executing. Missing,
stale or invalidated inputs produce HOLD with the reason, before the engine is asked.

Sets are in centre-point space (paper eq. 4): O⁺ already contains this robot's r_robot and
the corridor is eroded by it, so η_obs/η_cor test the tube of the robot's centre; the
inter-robot predicate tests bodies (tube ⊕ footprint of each robot).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

from shapely.geometry import LineString, Point
from shapely.geometry import Polygon as ShapelyPolygon

from contracts import (
    ZERO_VELOCITY,
    Action,
    Decision,
    DecisionLabel,
    GeometricScene,
    LatencyTrace,
    Proposal,
    Sigma,
    StepSet,
    SyncedRobotState,
    VelocityCommand,
    Verdict,
)
from services.reach.settings import ReachSettings
from shared.limits import at_most
from shared.reach import (
    CompiledCorridor,
    CompiledObstacles,
    Disc,
    GateResult,
    ReachConfig,
    RobotReachSpec,
    StepwiseObstacles,
    Tube,
    other_robot_tubes,
    verify_robot,
)


@dataclass(frozen=True)
class RobotModel:
    """What the gate knows of a robot from configuration."""

    robot_id: str
    footprint_radius: float
    v_max: float
    omega_max: float
    v_cruise: float
    dv: float
    domega: float
    disturbance: tuple[float, float, float]
    goal: tuple[float, float] | None
    max_curvature: float | None = None


@dataclass(frozen=True)
class RobotSets:
    """One robot's compiled constraints for one scene (and, if dynamic, one cycle)."""

    obstacles: CompiledObstacles | StepwiseObstacles
    obstacle_ids: tuple[str, ...]
    corridor: CompiledCorridor | None
    raw_footprints: tuple[ShapelyPolygon, ...]
    corridor_shape: ShapelyPolygon | None


def reach_config(cfg: ReachSettings) -> ReachConfig:
    return ReachConfig(dt=cfg.dt, steps=cfg.steps, n_candidates=cfg.n_candidates, max_order=cfg.max_order,
                       sets_in_centre_space=True)


def initial_radius(state: SyncedRobotState, robot: RobotModel, latency: float, cfg: ReachSettings) -> tuple[float, float, float]:
    """Initial-set half-widths: localisation (k·σ) plus the motion possible under the
    robot's current input until the new command takes over (`latency` seconds)."""
    wx, wy, wt = robot.disturbance
    v = min(robot.v_max, abs(state.v)) + robot.dv
    w = min(robot.omega_max, abs(state.omega)) + robot.domega
    rxy = cfg.k_sigma * state.pose.sigma_xy
    return (rxy + (v + wx) * latency, rxy + (v + wy) * latency,
            cfg.k_sigma * state.pose.sigma_theta + (w + wt) * latency)


def reach_spec(robot: RobotModel, state: SyncedRobotState, x_radius: tuple[float, float, float]) -> RobotReachSpec:
    """The robot's own envelope for this cycle. Its measured (v, ω) is the input it applies
    now: with actuator lag the true input moves from there to the new command."""
    return _spec(robot, tuple(x_radius), (state.v, state.omega))


@lru_cache(maxsize=1024)
def _spec(robot: RobotModel, x_radius: tuple[float, float, float], current: tuple[float, float]) -> RobotReachSpec:
    # Pure and frozen: every robot's cycle builds the same spec for each other robot of
    # the packet (its committed tubes), and validating a spec is not free (R² per packet).
    return RobotReachSpec(robot_id=robot.robot_id, footprint=Disc(robot.footprint_radius), v_max=robot.v_max,
                          omega_max=robot.omega_max, v_cruise=robot.v_cruise, dv=robot.dv, domega=robot.domega,
                          disturbance=robot.disturbance, x_radius=x_radius, max_curvature=robot.max_curvature,
                          current_input=current)


def others_tubes(
    robot_id: str,
    robots: dict[str, RobotModel],
    states: dict[str, SyncedRobotState],
    executing: Mapping[str, Sequence[tuple[float, float]]],
    *,
    now: float,
    latency: float,
    cfg: ReachSettings,
) -> list[tuple[str, Tube]]:
    """Tubes of every other robot: one per command it may still be executing (its last
    unexpired command and anything approved earlier this cycle), or standing still."""
    rc = reach_config(cfg)
    ids: list[str] = []
    items = []
    for rid, model in robots.items():
        if rid == robot_id or rid not in states:
            continue
        state = states[rid]
        spec = reach_spec(model, state, initial_radius(state, model, latency, cfg))
        q = (state.pose.x, state.pose.y, state.pose.theta)
        for u in executing.get(rid) or [(0.0, 0.0)]:
            ids.append(rid)
            items.append((q, spec, u))
    # One batch for all of them (same sets as one `other_robot_tube` call each).
    return list(zip(ids, other_robot_tubes(items, rc, t_start=now), strict=True))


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
    clearance = min((p.distance(here) for p in sets.raw_footprints), default=None)
    if clearance is not None:
        clearance -= robot.footprint_radius
    margin = None
    if sets.corridor_shape is not None:
        # Polygon or MultiPolygon, holes included: the boundary is every ring.
        shape = sets.corridor_shape
        margin = shape.boundary.distance(here) if shape.contains(here) else 0.0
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


def fail_closed_reason(inp: CycleInputs, cfg: ReachSettings) -> str | None:
    """Why the engine must not even be asked, or None."""
    # Written as admissibility tests (shared.limits): a NaN time refuses (rule 10).
    if inp.scene is None:
        return "no_scene"
    if not at_most(inp.now, inp.scene.expires_at):
        return f"stale_scene: expired {inp.now - inp.scene.expires_at:.3f}s ago"
    if inp.scene_invalid is not None:
        return f"scene_invalid:{inp.scene_invalid}"
    if inp.state.robot_id not in inp.scene.robots:
        return "robot_not_in_scene"
    if inp.proposal is None:
        return "no_proposal"
    if not at_most(inp.now - inp.proposal.stamp, cfg.proposal_max_age_s):
        return f"stale_proposal: {inp.now - inp.proposal.stamp:.3f}s old"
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
    if mode is Action.AVOID_AND_PROCEED:
        return DecisionLabel.AVOID_AND_PROCEED
    if abs(w) > cfg.turn_label_omega or v == 0.0:
        return DecisionLabel.TURN_LEFT if w > 0 else DecisionLabel.TURN_RIGHT
    return DecisionLabel.PROCEED


def path_target(path: Sequence[tuple[float, float]], here: tuple[float, float], lookahead: float) -> tuple[float, float] | None:
    """The point `lookahead` metres further along the candidate path than the robot.

    Candidates steer there rather than straight at the goal, so AVOID_AND_PROCEED follows
    the corridor around an obstacle (paper §IV-C: the redirected candidate path)."""
    if len(path) < 2:
        return None
    line = LineString(path)
    s = line.project(Point(here)) + lookahead
    p = line.interpolate(min(s, line.length))
    return (float(p.x), float(p.y))


def tube_steps(tube: Tube) -> list[StepSet]:
    """The first candidate's 2-D step sets as contracts (what `Tube.to_dict(0)` lists),
    converted with whole-array `tolist` calls: per-element float() was a measurable part
    of the service's cycle."""
    one = tube.candidate(0)
    t0, t1 = tube.t0.tolist(), tube.t1.tolist()
    centers = one.pos_centers[0].tolist()
    gens = one.pos_generators[0].transpose(0, 2, 1).tolist()
    return [StepSet(t0=t0[k], t1=t1[k], center=tuple(centers[k]), generators=[tuple(g) for g in gens[k]])
            for k in range(len(t0))]


def decide_robot(
    inp: CycleInputs,
    robot: RobotModel,
    sets: RobotSets | None,
    others: list[tuple[str, Tube]],
    cfg: ReachSettings,
    *,
    latency: float,
) -> tuple[Decision, GateResult | None]:
    rid = robot.robot_id
    clearance, margin = clearance_of(inp.state, robot, sets)
    risk = risk_score(clearance, margin, cfg)
    dynamic = bool(inp.scene and any(o.dynamic for o in inp.scene.obstacles))
    base = dict(cycle_id=inp.cycle_id, robot_id=rid, stamp=inp.now, sensor_stamp=inp.sensor_stamp,
                scene_cycle_id=inp.scene.cycle_id if inp.scene else None, risk=risk, clearance_m=clearance,
                dynamic_scene=dynamic, proposal=inp.proposal.action_for(rid) if inp.proposal else None)
    reason = fail_closed_reason(inp, cfg)
    if reason is not None or sets is None:
        return Decision(**base, label=DecisionLabel.HOLD, sigma=Sigma.UNSAFE, verdict=None,
                        reason=reason or "robot_not_in_scene", trace=inp.trace), None
    assert inp.proposal is not None
    mode = inp.proposal.action_for(rid)
    if mode in (Action.HOLD, Action.STOP, Action.REPLAN):
        # The reasoner asked to hold, stop, or replan (hold position while a
        # corridor-consistent alternative is computed, paper §III-G): no motion to verify.
        label = DecisionLabel.CAUTION if mode is Action.STOP else DecisionLabel.WAIT
        return Decision(**base, label=label, sigma=Sigma.UNSAFE, verdict=None,
                        reason=f"proposal_{mode.value.lower()}", trace=inp.trace), None
    spec = reach_spec(robot, inp.state, initial_radius(inp.state, robot, latency, cfg))
    q = (inp.state.pose.x, inp.state.pose.y, inp.state.pose.theta)
    goal = robot.goal if robot.goal is not None else (inp.scene.goal.point if inp.scene and inp.scene.goal else None)
    assert inp.scene is not None
    target = path_target(inp.scene.robots[rid].candidate_path, (q[0], q[1]), cfg.path_lookahead_m) or goal
    result = verify_robot(q, spec, mode.value, target, sets.obstacles, sets.corridor, others, reach_config(cfg),
                          t_now=inp.now)
    label = label_for(mode, result, cfg)
    safe = result.decision == "SAFE" and result.chosen_input is not None
    u = VelocityCommand(v=result.chosen_input[0], omega=result.chosen_input[1]) if safe and result.chosen_input else ZERO_VELOCITY
    cert = result.to_dict()
    deciding = result.certificates[result.chosen_index if result.chosen_index is not None else 0]
    cert["obstacle_ids"] = list(sets.obstacle_ids)
    if deciding.obstacle_index is not None and deciding.obstacle_index < len(sets.obstacle_ids):
        cert["obstacle_id"] = sets.obstacle_ids[deciding.obstacle_index]
    decision = Decision(
        **base, label=label, sigma=Sigma.SAFE if safe else Sigma.UNSAFE,
        verdict=Verdict(result.decision), reason=result.reason if not safe else "verified",
        u_safe=u, certificate=cert, tube=tube_steps(result.tube),
        verified_until=float(result.tube.t1[-1]) if safe else None, trace=inp.trace,
    )
    return decision, result


def apply_reapproval_dwell(decision: Decision, withheld: tuple[float, DecisionLabel] | None,
                           cfg: ReachSettings) -> Decision:
    """Motion is re-approved only after `reapproval_dwell_s` without a withheld decision.

    `withheld` is (time, label) of the robot's last withheld decision; while dwelling the
    robot keeps that label. Only ever turns an approval into a withheld decision (never
    the reverse), so it cannot make the gate less safe; it stops approve/withhold chatter
    when a detection flickers between frames.
    """
    if decision.sigma is not Sigma.SAFE or withheld is None or not decision.label.moves:
        return decision
    waited = decision.stamp - withheld[0]
    if waited >= cfg.reapproval_dwell_s:
        return decision
    return decision.model_copy(update={
        "label": withheld[1], "sigma": Sigma.UNSAFE, "u_safe": ZERO_VELOCITY, "verified_until": None,
        "reason": f"reapproval_dwell: withheld {waited:.2f}s ago < {cfg.reapproval_dwell_s}s",
    })
