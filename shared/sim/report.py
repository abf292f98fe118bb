"""Report of the simulated lab: the paper's result tables recomputed from recorded runs.

Input is one `shared.sim.runner.Run` per scenario (records sampled once per decision
cycle and robot, the published scenes, interpretations, failure events and the world's
collision / fall events). Output is `report.json` (per-scenario and pooled metrics next
to the paper's numbers), the raw JSON-lines logs and the figures (`shared.sim.figures`).
This module only reads what was recorded: it never runs a service, and nothing in it
flows back into the server. Ground truth (true poses, clearances, collisions) appears
only in the columns that say so.

Units: metres, seconds; percentages are 0-100, fractions 0-1, latencies milliseconds
of the *simulated* clock (the services wait their configured model latency on it).

Cycle risk and safety state
---------------------------
The reach gate (services/reach/decide.py `risk_score`) gives every decision a risk

    risk = 1 − (1 − exp(−c / s_obs)) · (1 − exp(−m / s_cor))

with c the clearance (m) from the robot's body to the nearest obstacle footprint of the
scene (no obstacle: c = ∞, that term is 0), m the margin (m) of the robot's centre inside
its footprint-eroded corridor (outside or no corridor: m = 0, so risk = 1), s_obs = 1.0 m
and s_cor = 0.4 m by default (`ReachSettings.risk_obstacle_scale_m`,
`risk_corridor_scale_m`). Either a near obstacle or a near corridor boundary makes a
cycle risky. The internal safety state of a robot-cycle is SAFE for risk < 0.4, WARNING
for 0.4 ≤ risk < 0.7 and UNSAFE for risk ≥ 0.7 (`SAFE_BELOW`, `WARNING_BELOW`).
Robot-cycles without a decision (sync refused the packet, or the decision had not yet
arrived) have no risk: they are counted under `no_decision_pct` and excluded from
`state_pct`, `risk_mean` and `risk_sd`.

Decision labels (paper Table 5, `contracts.DecisionLabel`)
----------------------------------------------------------
Approved (move the robot, σ = SAFE): PROCEED (the nominal candidate toward the goal was
verified), AVOID_AND_PROCEED (a candidate deviating around an obstacle was verified),
TURN_LEFT / TURN_RIGHT (only a turning candidate was verified). Withheld: WAIT (a gate
expects to clear: corridor exit, inter-robot overlap, stale or missing input) and
CAUTION (an inflated obstacle intersects every candidate, or the reasoner asked for
STOP). HOLD / STOP are directives of failure events (sync, schema, geometry, staleness).
NO_DECISION marks a robot-cycle in which no decision was published for that robot.

Counting unit: a *robot-cycle* is one record (one robot in one decision cycle). The
paper counts cycles of its two-robot lab; `cycles` here is the number of distinct cycle
indices and every percentage is over robot-cycles, so each robot weighs equally.
"""

from __future__ import annotations

import io
import math
import re
import statistics
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from shapely import prepared
from shapely.geometry import LineString, Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from contracts import DecisionLabel, LatencyTrace
from shared.sim.evidence import evidence_metrics
from shared.sim.run import APPROVED_LABELS, NO_DECISION, SAFE_BELOW, WARNING_BELOW, Run
from shared.sim.world import hazard_body_clearance

__all__ = [
    "APPROVED_LABELS",
    "SAFE_BELOW",
    "STAGES",
    "WARNING_BELOW",
    "nominal_arc",
    "overall_metrics",
    "paper_reference",
    "pearson_r",
    "safety_state",
    "scenario_metrics",
    "summary_table",
    "to_json_safe",
    "write_outputs",
]

#: Pipeline stages of `LatencyTrace.stage_durations` (paper eq. 16), in pipeline order.
STAGES = ("mqtt", "sync", "vlm", "geometry", "llm", "reach", "command", "total")

#: Horizon of the nominal arc checked against hazards when the settings give none (s).
DEFAULT_HORIZON_S = 1.5


# -- small statistics ---------------------------------------------------------------


def _mean(xs: Sequence[float]) -> float | None:
    return float(statistics.fmean(xs)) if xs else None


def _sd(xs: Sequence[float]) -> float | None:
    """Sample standard deviation (n − 1); 0 for one value, None for none."""
    if not xs:
        return None
    return float(statistics.stdev(xs)) if len(xs) > 1 else 0.0


def _pct(num: int, den: int) -> float | None:
    return 100.0 * num / den if den else None


def _min(xs: Iterable[float | None]) -> float | None:
    vals = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return min(vals) if vals else None


def pearson_r(xs: Sequence[float], ys: Sequence[float]) -> float | None:
    """Pearson correlation; None with fewer than 3 pairs or a constant variable."""
    if len(xs) != len(ys) or len(xs) < 3:
        return None
    x = np.asarray(xs, dtype=float)
    y = np.asarray(ys, dtype=float)
    dx, dy = x - x.mean(), y - y.mean()
    den = math.sqrt(float(dx @ dx) * float(dy @ dy))
    if den <= 1e-15 * max(1.0, len(x)):
        return None
    return float(np.clip((dx @ dy) / den, -1.0, 1.0))


def _percentiles_ms(xs: Sequence[float]) -> dict[str, float | None]:
    if not xs:
        return {"p50": None, "p95": None, "p99": None, "n": 0}
    a = np.asarray(xs, dtype=float) * 1000.0
    p50, p95, p99 = np.percentile(a, [50, 95, 99])
    return {"p50": float(p50), "p95": float(p95), "p99": float(p99), "n": len(xs)}


def safety_state(risk: float) -> str:
    """Internal safety state of a cycle risk: "safe", "warning" or "unsafe"."""
    if risk < SAFE_BELOW:
        return "safe"
    if risk < WARNING_BELOW:
        return "warning"
    return "unsafe"


def _label(record: dict[str, Any]) -> str:
    d = record.get("decision")
    return str(d["label"]) if d else NO_DECISION


def _approved(decision: dict[str, Any] | None) -> bool:
    if not decision:
        return False
    return decision["label"] in APPROVED_LABELS and decision.get("sigma") == "SAFE"


def _reason_key(reason: str) -> str:
    """Group free-form reasons by their code ("stale_scene: expired 0.3s ago" → "stale_scene")."""
    return re.split(r"[:\s]", str(reason), maxsplit=1)[0] or str(reason)


# -- geometry helpers ------------------------------------------------------------------


def nominal_arc(pose: Sequence[float], v: float, omega: float, horizon: float, samples: int = 301) -> np.ndarray:
    """(samples, 2) centre positions of the unicycle arc under constant (v, ω) over [0, horizon].

    Exact closed form (x + v/ω (sin(θ+ωt) − sin θ), y − v/ω (cos(θ+ωt) − cos θ)),
    straight line for |ω| < 1e-9; sampled at `samples` instants so that a chord between
    samples deviates from the arc by at most |v|·Δt²·|ω|/8 (≪ 1 mm here).
    """
    x, y, th = (float(pose[0]), float(pose[1]), float(pose[2]))
    t = np.linspace(0.0, horizon, samples)
    if abs(omega) < 1e-9:
        return np.column_stack([x + v * t * math.cos(th), y + v * t * math.sin(th)])
    r = v / omega
    return np.column_stack([x + r * (np.sin(th + omega * t) - math.sin(th)),
                            y - r * (np.cos(th + omega * t) - math.cos(th))])


def _hazard_union(run: Run) -> Any:
    polys = [ShapelyPolygon(h.polygon) for h in run.scenario.hazards]
    if not polys:
        return None
    return prepared.prep(unary_union([p.buffer(0) for p in polys]))


def _horizon(run: Run) -> float:
    reach = getattr(run.settings, "reach", None)
    try:
        return float(reach.dt) * int(reach.steps)  # type: ignore[union-attr]
    except (AttributeError, TypeError, ValueError):
        return DEFAULT_HORIZON_S


def _perception_obstacles(scene: dict[str, Any]) -> list[dict[str, Any]]:
    return [o for o in scene.get("obstacles") or [] if o.get("source") == "perception"]


def _merged_trace(record: dict[str, Any]) -> dict[str, float]:
    """Marks of this robot-cycle's decision, completed by its command packet's marks."""
    d = record.get("decision") or {}
    marks: dict[str, float] = {}
    for c in record.get("commands") or []:
        if d and c.get("cycle_id") == d.get("cycle_id"):
            marks.update((c.get("trace") or {}).get("marks") or {})
    marks.update(((d.get("trace") or {}).get("marks")) or {})
    return {k: float(v) for k, v in marks.items() if v is not None}


# -- metrics ---------------------------------------------------------------------------


def scenario_metrics(run: Run) -> dict[str, Any]:
    """Metrics of one scenario run (keys documented in `NOTES`)."""
    return _metrics([run], pooled=False)


def overall_metrics(runs: Sequence[Run]) -> dict[str, Any]:
    """The same metrics over all runs pooled (recomputed from pooled records, so a
    percentage is over all robot-cycles, not an average of per-scenario percentages).
    Per-robot keys (`goal_reached`, `goal_time_s`) become "SCENARIO/ROBOT"."""
    return _metrics(list(runs), pooled=True)


def _metrics(runs: list[Run], *, pooled: bool) -> dict[str, Any]:
    records: list[dict[str, Any]] = []
    decisions: list[dict[str, Any]] = []
    cycles = 0
    arcs = 0
    duration_s = 0.0
    # Switching: per robot id, label changes and seconds observed (pooled over runs).
    changes_by_robot: dict[str, int] = defaultdict(int)
    seconds_by_robot: dict[str, float] = defaultdict(float)
    pairs = same_pairs = 0
    # Perception: each distinct published scene once.
    det_rows: list[dict[str, Any]] = []
    scenes_counted = 0
    conf_x: list[float] = []
    conf_y: list[float] = []
    dist_x: list[float] = []
    dist_y: list[float] = []
    det_per_cycle: list[int] = []
    toward_hazard: list[dict[str, Any]] = []
    latency: dict[str, list[float]] = {s: [] for s in STAGES}
    failure_reasons: Counter[str] = Counter()
    withheld_reasons: Counter[str] = Counter()
    collision_events: list[dict[str, Any]] = []
    goal_reached: dict[str, bool] = {}
    goal_time: dict[str, float | None] = {}
    by_robot_n: Counter[str] = Counter()
    by_robot_ok: Counter[str] = Counter()
    hazard_checked = 0  # approved robot-cycles in scenarios with hazards

    for run in runs:
        name = run.scenario.name
        recs = sorted(run.records, key=lambda r: (r["robot_id"], r["cycle"]))
        records.extend(recs)
        cycles += len({r["cycle"] for r in run.records})
        rate = float(run.scenario.rate_hz)
        duration_s += len({r["cycle"] for r in run.records}) / rate
        scenes: dict[int, dict[str, Any]] = {}
        for s in run.scenes:
            scenes.setdefault(s["cycle_id"], s)
        for s in scenes.values():
            scenes_counted += 1
            det_rows.extend(_perception_obstacles(s))
        hazards = _hazard_union(run)
        horizon = _horizon(run)

        by_robot: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in recs:
            by_robot[r["robot_id"]].append(r)
        for rid, rs in by_robot.items():
            labels = [_label(r) for r in rs]
            ch = sum(a != b for a, b in zip(labels, labels[1:], strict=False))
            changes_by_robot[rid] += ch
            seconds_by_robot[rid] += len(rs) / rate
            pairs += max(0, len(labels) - 1)
            same_pairs += max(0, len(labels) - 1) - ch

        for r in recs:
            d = r.get("decision")
            rid = r["robot_id"]
            by_robot_n[rid] += 1
            if not d:
                continue
            decisions.append(d)
            arcs += len((d.get("certificate") or {}).get("inputs") or [])
            risk = float(d.get("risk", 0.0))
            scene = scenes.get(d.get("scene_cycle_id")) if d.get("scene_cycle_id") is not None else None
            perc = _perception_obstacles(scene) if scene else []
            det_per_cycle.append(len(perc))
            confs = [float(o["confidence"]) for o in perc if o.get("confidence") is not None]
            if confs:
                conf_x.append(min(confs))
                conf_y.append(risk)
            if d.get("clearance_m") is not None:
                dist_x.append(float(d["clearance_m"]))
                dist_y.append(risk)
            if _approved(d):
                by_robot_ok[rid] += 1
                if hazards is not None:
                    hazard_checked += 1
                    pose = r.get("estimated_pose") or r.get("true_pose") or (0.0, 0.0, 0.0)
                    u = d.get("u_safe") or {}
                    arc = nominal_arc(pose, float(u.get("v", 0.0)), float(u.get("omega", 0.0)), horizon)
                    if hazards.intersects(LineString(arc) if len(arc) > 1 else ShapelyPolygon()):
                        toward_hazard.append({"scenario": name, "cycle": r["cycle"], "robot_id": rid,
                                              "label": d["label"], "u_safe": [u.get("v"), u.get("omega")]})
            else:
                withheld_reasons[_reason_key(d.get("reason", ""))] += 1
            durations = LatencyTrace(marks=_merged_trace(r)).stage_durations()
            for stage, sec in durations.items():
                if stage in latency:
                    latency[stage].append(sec)

        for ev in run.events:
            failure_reasons[str(ev.get("reason", "?"))] += 1
        for ev in run.sim_events:
            if ev.get("kind") in ("collision", "hazard_contact", "fell"):
                collision_events.append({"scenario": name, **ev})
        for rid, t in run.goal_reached.items():
            key = f"{name}/{rid}" if pooled else rid
            goal_reached[key] = t is not None
            goal_time[key] = t

    n = len(records)
    risks = [float(d.get("risk", 0.0)) for d in decisions]
    approved = sum(_approved(r.get("decision")) for r in records)
    states = Counter(safety_state(x) for x in risks)
    labels_all = Counter(_label(r) for r in records)
    dec_stats: dict[str, dict[str, Any]] = {}
    for lab in [*[x.value for x in DecisionLabel], NO_DECISION]:
        if lab not in labels_all:
            continue
        ds = [d for d in decisions if d["label"] == lab]
        clear = [float(d["clearance_m"]) for d in ds if d.get("clearance_m") is not None]
        dec_stats[lab] = {
            "cycles": labels_all[lab],
            "share": _pct(labels_all[lab], n),
            "risk_mean": _mean([float(d.get("risk", 0.0)) for d in ds]),
            "clearance_m": _mean(clear),
        }
    moving = sum(labels_all[lab] for lab in APPROVED_LABELS)
    switching = [changes_by_robot[r] / seconds_by_robot[r] for r in changes_by_robot if seconds_by_robot[r] > 0]
    truth = [r.get("truth") or {} for r in records]
    sound = [r.get("soundness") or {} for r in records]
    checked = [s for s in sound if s.get("checked")]
    twists = [r.get("true_twist") or [0.0, 0.0] for r in records]
    speeds = [abs(float(t[0])) for t in twists]
    yaw = [abs(float(t[1])) for t in twists]

    out = {
        "cycles": cycles,
        "robot_cycles": n,
        "duration_s": duration_s,
        "arcs": arcs,
        "approved_pct": _pct(approved, n),
        "withheld_pct": None if n == 0 else 100.0 - 100.0 * approved / n,
        "no_decision_pct": _pct(n - len(decisions), n),
        "state_pct": {k: _pct(states[k], len(risks)) for k in ("safe", "warning", "unsafe")},
        "risk_mean": _mean(risks),
        "risk_sd": _sd(risks),
        "decisions": dec_stats,
        "by_robot": {rid: {"robot_cycles": by_robot_n[rid], "approved_pct": _pct(by_robot_ok[rid], by_robot_n[rid])}
                     for rid in sorted(by_robot_n)},
        "perception": _perception_table(det_rows),
        "perception_scenes": scenes_counted,
        "unresolved_confidence": sum(o.get("confidence") is None for o in det_rows),
        "unresolved_confidence_pct": _pct(sum(o.get("confidence") is None for o in det_rows), len(det_rows)),
        "dynamic_detections": sum(bool(o.get("dynamic")) for o in det_rows),
        "detections_per_cycle": {
            "mean": _mean(det_per_cycle),
            "max": max(det_per_cycle) if det_per_cycle else None,
            "none_pct": _pct(sum(k == 0 for k in det_per_cycle), len(det_per_cycle)),
        },
        "r_conf_risk": pearson_r(conf_x, conf_y),
        "r_conf_risk_n": len(conf_x),
        "r_dist_risk": pearson_r(dist_x, dist_y),
        "r_dist_risk_n": len(dist_x),
        "label_changes": sum(changes_by_robot.values()),
        "switching_rate_hz": _mean(switching),
        "label_held_pct": _pct(same_pairs, pairs),
        "hold_fraction": (n - moving) / n if n else None,
        "collisions": len(collision_events),
        "collision_events": collision_events,
        "min_clearance_m": _min(t.get("clearance_m") for t in truth),
        "min_inter_robot_m": _min(t.get("robots_m") for t in truth),
        "min_pedestrian_clearance_m": _min(t.get("people_m") for t in truth),
        "soundness_checked": len(checked),
        "soundness_violations": sum(not s.get("inside", True) for s in checked),
        "soundness_max_excess_m": max((float(s.get("excess_m", 0.0)) for s in checked), default=None),
        "goal_reached": goal_reached,
        "goal_time_s": goal_time,
        "latency_ms": {s: _percentiles_ms(latency[s]) for s in STAGES},
        "failure_reasons": dict(failure_reasons.most_common()),
        "withheld_reasons": dict(withheld_reasons.most_common()),
        "approved_toward_hazard": len(toward_hazard),
        "approved_toward_hazard_cycles": toward_hazard[:50],
        "moving_cycles_in_hazard": sum(t.get("in_hazard") is not None for t in truth),
        "motion": {
            "speed_mean_mps": _mean(speeds), "speed_peak_mps": max(speeds) if speeds else None,
            "omega_abs_mean_rps": _mean(yaw), "omega_peak_rps": max(yaw) if yaw else None,
        },
        "approved_toward_hazard_denominator": hazard_checked,
        **world_model_metrics(runs),
    }
    out.update(evidence_metrics(runs, records, pooled=pooled))
    return out


# -- world-model metrics (issue 8): contacts vs falls, clearance incl. hazards, where motion went --


def world_model_metrics(runs: Sequence[Run]) -> dict[str, Any]:
    """`contacts` (collision episodes with anything solid or a person), `falls` (episodes
    of a robot's true body over a hazard: any overlap of its footprint disc with a true
    hazard, world events `hazard_contact`; a centre fall, `fell`, with no such event before
    it, as in runs recorded before, counts too), `collisions` = both, `min_clearance_m`
    over solids *and* hazards (body edge to hazard, like the solids: < 0 is a body over
    it), and per robot the share of approved motion through space the gate knew as
    observed-free vs map-known."""
    contacts = falls = centre_falls = hazard_contacts = moving = 0
    clearances: list[float] = []
    hazard_clearances: list[float] = []
    travel: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for run in runs:
        over: set[str] = set()  # robots whose body has been over a hazard so far
        for ev in run.sim_events:
            if ev.get("kind") == "collision":
                contacts += 1
                # Recorded before issue 12 without the flag: counted as moving.
                moving += bool(ev.get("moving", True))
            elif ev.get("kind") == "hazard_contact":
                hazard_contacts += 1
                falls += 1
                over.add(str(ev.get("robot_id")))
            elif ev.get("kind") == "fell":
                centre_falls += 1
                # The body was over the hazard before its centre entered: already counted.
                falls += str(ev.get("robot_id")) not in over
        hazard_polys = [ShapelyPolygon(h.polygon).buffer(0) for h in run.scenario.hazards]
        radius = {r.id: float(r.footprint_radius) for r in run.scenario.robots}
        layers = _world_layers_by_scene(run)
        horizon = _horizon(run)
        prefix = f"{run.scenario.name}/" if len(runs) > 1 else ""
        for r in run.records:
            truth = r.get("truth") or {}
            if truth.get("clearance_m") is not None:
                clearances.append(float(truth["clearance_m"]))
            pose = r.get("true_pose")
            if hazard_polys and pose is not None:
                hazard_clearances.append(hazard_body_clearance(hazard_polys, float(pose[0]), float(pose[1]),
                                                               radius.get(r["robot_id"], 0.0)))
            d = r.get("decision")
            if d is None or not _approved(d):
                continue
            u = d.get("u_safe") or {}
            start = r.get("estimated_pose") or pose
            if start is None:
                continue
            arc = nominal_arc(start, float(u.get("v", 0.0)), float(u.get("omega", 0.0)), horizon, samples=16)
            steps = np.hypot(*np.diff(arc, axis=0).T) if len(arc) > 1 else np.zeros(0)
            known, observed = layers.get(d.get("scene_cycle_id"), (None, None))
            for (x, y), ds in zip(arc[1:], steps, strict=False):
                pt = Point(float(x), float(y))
                where = ("map_known" if known is not None and known.contains(pt)
                         else "observed_free" if observed is not None and observed.contains(pt) else "other")
                travel[prefix + r["robot_id"]][where] += float(ds)
    everything = clearances + hazard_clearances
    return {
        "contacts": contacts,
        "contacts_moving": moving,
        "contacts_standstill": contacts - moving,
        "falls": falls,
        "hazard_contacts": hazard_contacts,
        "falls_centre": centre_falls,
        "collisions": contacts + falls,
        "min_clearance_m": min(everything) if everything else None,
        "min_solid_clearance_m": min(clearances) if clearances else None,
        "min_hazard_clearance_m": min(hazard_clearances) if hazard_clearances else None,
        "approved_motion_share": {
            rid: {k: _pct_f(c[k], sum(c.values())) for k in ("observed_free", "map_known", "other")}
            for rid, c in sorted(travel.items())
        },
    }


def _pct_f(num: float, den: float) -> float | None:
    return None if den <= 0 else 100.0 * num / den


def _world_layers_by_scene(run: Run) -> dict[int, tuple[Any, Any]]:
    """scene cycle id → (map known-free, observed-free) as prepared shapely geometry."""
    out: dict[int, tuple[Any, Any]] = {}
    for s in run.scenes:
        w = s.get("world")
        if not w or s["cycle_id"] in out:
            continue
        known = _union_of(w.get("known_free"))
        observed = _union_of(w.get("observed_free"))
        out[s["cycle_id"]] = (prepared.prep(known) if known is not None else None,
                              prepared.prep(observed) if observed is not None else None)
    return out


def _union_of(x: Any) -> Any:
    if not x:
        return None
    items = x if isinstance(x, list) else [x]
    polys = [ShapelyPolygon(p["exterior"], p.get("holes") or []) for p in items]
    return unary_union(polys) if polys else None


def _perception_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for o in rows:
        groups[str(o.get("label", "?"))].append(o)
    out = {cls: _perception_row(groups[cls]) for cls in sorted(groups, key=lambda c: (-len(groups[c]), c))}
    out["all"] = _perception_row(rows)
    return out


def _perception_row(rows: list[dict[str, Any]]) -> dict[str, Any]:
    conf = [float(o["confidence"]) for o in rows if o.get("confidence") is not None]
    rng = [float(o["range_m"]) for o in rows if o.get("range_m") is not None]
    return {
        "detections": len(rows),
        "confidence_mean": _mean(conf),
        "confidence_sd": _sd(conf),
        "range_mean_m": _mean(rng),
        "range_sd_m": _sd(rng),
        "range_min_m": min(rng) if rng else None,
    }


NOTES: dict[str, str] = {
    "unit": "Percentages are over robot-cycles (one record = one robot in one decision cycle); "
            "`cycles` counts distinct cycle indices. Latencies are on the simulated clock.",
    "approved_pct": "robot-cycles whose decision label moves the robot (PROCEED, AVOID_AND_PROCEED, "
                    "TURN_LEFT, TURN_RIGHT) with sigma SAFE; withheld_pct = 100 - approved_pct "
                    "(includes robot-cycles without a decision).",
    "state_pct": "internal safety state from decision.risk: safe < 0.4 <= warning < 0.7 <= unsafe, "
                 "over robot-cycles with a decision; no_decision_pct counts the others.",
    "risk": "risk = 1 - (1 - exp(-c/s_obs)) (1 - exp(-m/s_cor)), c = body clearance to the nearest "
            "obstacle footprint, m = centre margin inside the eroded corridor (services/reach/decide.py). "
            "risk_sd is the sample standard deviation.",
    "arcs": "sum over decisions of the candidate inputs verified (certificate.inputs).",
    "decisions": "per issued label: robot-cycles, share (%), mean risk, mean decision.clearance_m "
                 "(None when no cycle of that label had an obstacle). NO_DECISION: no decision published.",
    "perception": "obstacles with source 'perception' of each distinct published scene, counted once per "
                  "scene; confidence stats over confidence-bearing ones; range from obstacle.range_m.",
    "r_conf_risk": "Pearson r between the per-robot-cycle minimum confidence of the confidence-bearing "
                   "perception obstacles of the scene the decision used (decision.scene_cycle_id) and the "
                   "cycle risk; None below 3 cycles or with zero variance.",
    "r_dist_risk": "Pearson r between decision.clearance_m and risk over robot-cycles with at least one "
                   "obstacle (clearance_m not None).",
    "switching_rate_hz": "changes of the issued label (NO_DECISION counts as a label) per robot per second "
                         "(cycles / rate_hz), averaged over robots.",
    "label_held_pct": "share of consecutive cycle pairs (per robot) with the same label (paper: 98.4 %).",
    "hold_fraction": "fraction (0-1) of robot-cycles with a non-moving label (incl. NO_DECISION).",
    "contacts": "ground truth: world events of kind collision (one per contact episode with a wall, "
                "furniture, a person or a robot).",
    "people_prediction": "ground truth: every published dynamic detection matched to the nearest true person "
                         "and each recorded true position over the scene's validity tested against the gate's "
                         "claim, untracked (e + v_ped·τ around the detection) and tracked (also e + δ·τ + a·τ²/2 "
                         "around c + v̂·τ): checks, violations (must be 0), worst margin m (shared/sim/people_check.py).",
    "people_bands": "ground truth against what the reach gate used: at every verification the compiled band "
                    "sets of each dynamic detection (cycle.sets[robot].obstacles, a StepwiseObstacles, captured "
                    "through TeamGate.observer); after the run each detection is matched to the nearest true "
                    "person at its frame time and that person's true body grown by the robot's footprint (the "
                    "sets are in centre-point space) is tested at every physics step of each band's window "
                    "[now + start·dt, now + stop·dt] against the band's set: checks, violations (must be 0), "
                    "worst margin m (< 0 outside), split tracked/untracked, worst (where) "
                    "(shared/sim/people_bands.py).",
    "contacts_moving": "contacts that began while the robot was moving (realised speed, yaw rate or slip "
                       "above 1e-3, or a nonzero command): the gate's guarantee is zero of these.",
    "contacts_standstill": "contacts with a robot already at standstill (a person walking into it): passive "
                           "safety's residual case, reported apart (issue 12).",
    "falls": "ground truth: episodes of a robot's true body over a true hazard (any overlap of its "
             "footprint disc with a hazard polygon: world events hazard_contact, = hazard_contacts), plus "
             "centre falls recorded without one (older runs). falls_centre: world events fell (the centre "
             "entered the hazard; the world freezes the robot), each also a hazard contact.",
    "collisions": "contacts + falls.",
    "min_clearance_m": "ground truth: min over robot-cycles of the surface distance of a robot's disc to "
                       "anything solid and to any hazard (body edge, < 0: overlap; a centre inside a hazard "
                       "gives -(radius + depth)); "
                       "min_solid_clearance_m / min_hazard_clearance_m separately; "
                       "min_inter_robot_m / min_pedestrian_clearance_m likewise.",
    "approved_motion_share": "per robot, % of the nominal arc length of approved moving decisions (u_safe "
                             "over the reach horizon, from the estimated pose) lying in the scene's map "
                             "known-free floor, in observed-free floor only, or in neither (the robot's own "
                             "body disc); needs the world model's layers in the scene.",
    "soundness": "records in which the robot was executing a SAFE command: is its true centre inside the "
                 "tube step set of that command at that time? soundness_violations counts 'outside'. "
                 "Commands are replaced at the cycle rate, so this sees almost only step 0: the "
                 "full-horizon check is horizon_soundness.",
    "latency_ms": "p50/p95/p99 of LatencyTrace.stage_durations of each decision's trace merged with its "
                  "command packet's trace, on the simulated clock: service computation takes no simulated "
                  "time, so geometry/reach/command are ~0 and vlm/llm are the configured model latencies; "
                  "total runs from the decision's sensor stamp (the newest robot data), so it can be shorter "
                  "than vlm, which worked on an earlier frame.",
    "approved_toward_hazard": "SAFE moving decisions whose nominal arc (unicycle, u_safe, from the "
                              "estimated pose, over the reach horizon dt*steps = 1.5 s) touches a scenario "
                              "hazard polygon; must be 0. Counted over approved robot-cycles only: "
                              "approved_toward_hazard_denominator is how many were checked (0: the zero "
                              "says nothing).",
    "approved_translating": "approved robot-cycles with |u_safe.v| > 0; approved_turning_in_place: v = 0, "
                            "omega != 0 (the robot turns on the spot); *_pct over all robot-cycles.",
    "progress": "ground truth per robot: true path length, goal distance at the first and last record, "
                "gain = start - end, each per minute of the run.",
    "stalls": "ground truth per robot: longest interval not within 0.5 m of the goal without a goal-distance "
              "gain of min_gain_m over the best so far; stalled when longer than stall_after_s; kind deadlock "
              "(path during it < 0.1 m) or livelock.",
    "withheld_by_source": "withheld robot-cycles by who withheld them: reasoner (HOLD/STOP/REPLAN proposal, "
                          "the engine never ran), gate (a predicate verdict; gate_predicates splits eta_obs / "
                          "eta_cor / eta_int), gate_dwell (re-approval dwell), fail_closed (missing/stale/"
                          "invalid inputs, gate errors), no_decision; reasons per source.",
    "horizon_soundness": "full horizon: every SAFE command the robot accepted is re-executed on the true "
                         "dynamics from the true state at its issue time (previous command until receipt, "
                         "the command until the watchdog stop, then the agent's expiry reaction), every "
                         "physics step tested against the recorded step set of its time (per_step checks, "
                         "violations, worst margin m, < 0 outside). unverified: motion after the last tube "
                         "step (seconds, metres), i.e. not covered by any verified set. shrink_tubes > 0 "
                         "marks a fault-injection run.",
    "committed_soundness": "team mates' tubes: every committed tube another robot was verified against "
                           "(eta_int's others, captured through TeamGate.observer; once per tube) tested "
                           "against its robot's true centre at every physics step in each step's time window, "
                           "against the reference-point sets (centre_view; the body is in the body set iff the "
                           "centre is in the point set), from the tube's start until the robot receives a "
                           "command approved later (or the run ends; the last set holds for ever): checks, "
                           "violations (must be 0), worst margin m (< 0 outside), worst_tubes. mates_not_given "
                           "counts verifications whose eta_int was not given a committed tube the gate had "
                           "(must be 0). shrink_mates > 0 marks a fault-injection run (shared/sim/committed.py).",
    "moving_cycles_in_hazard": "ground truth: records whose true centre lies in a hazard region.",
    "goal_reached": "ground truth: the robot's centre came within 0.5 m of its goal.",
}


# -- the paper's numbers ---------------------------------------------------------------


def paper_reference() -> dict[str, Any]:
    """The paper's reported numbers, transcribed from its result tables (Tables
    "test matrix", "gate behavior per scenario", "decision-conditioned statistics",
    "perception statistics", the latency budget) and the text around them."""
    def row(name: str, cycles: int, arcs: int, appr: float, withh: float, safe: float, warn: float,
            unsafe: float, rm: float, rsd: float, duration: float) -> dict[str, Any]:
        return {"scenario": name, "cycles": cycles, "duration_s": duration, "arcs": arcs,
                "approved_pct": appr, "withheld_pct": withh,
                "state_pct": {"safe": safe, "warning": warn, "unsafe": unsafe},
                "risk_mean": rm, "risk_sd": rsd}

    return {
        "scenarios": {
            "S1": row("Office, goal approach", 720, 6480, 56.4, 43.6, 92.2, 7.8, 0.0, 0.187, 0.092, 24.0),
            "S2": row("Stairwell hazard", 361, 3249, 0.0, 100.0, 48.5, 51.5, 0.0, 0.341, 0.126, 12.0),
            "S3": row("Corridor, pedestrian", 421, 3789, 47.7, 52.3, 78.9, 17.1, 4.0, 0.272, 0.186, 14.0),
            "S4": row("Sustained tracking", 451, 4059, 37.9, 62.1, 18.8, 12.6, 68.5, 0.678, 0.230, 15.0),
        },
        "overall": row("All scenarios", 1953, 17577, 39.8, 60.2, 64.3, 19.0, 16.7, 0.347, 0.248, 65.1),
        "decisions": {
            "PROCEED": {"cycles": 247, "share": 12.6, "risk_mean": 0.155, "clearance_m": 2.43},
            "AVOID_AND_PROCEED": {"cycles": 201, "share": 10.3, "risk_mean": 0.737, "clearance_m": 0.92},
            "TURN_LEFT": {"cycles": 170, "share": 8.7, "risk_mean": 0.300, "clearance_m": 1.70},
            "TURN_RIGHT": {"cycles": 160, "share": 8.2, "risk_mean": 0.167, "clearance_m": 1.56},
            "WAIT": {"cycles": 914, "share": 46.8, "risk_mean": 0.336, "clearance_m": 1.53},
            "CAUTION": {"cycles": 261, "share": 13.4, "risk_mean": 0.410, "clearance_m": None},
            "total": {"cycles": 1953, "share": 100.0, "risk_mean": 0.347, "clearance_m": None},
        },
        "perception": {
            "person": {"detections": 456, "confidence_mean": 0.870, "confidence_sd": 0.068,
                       "range_mean_m": 0.91, "range_sd_m": 0.26, "range_min_m": 0.51},
            "chair": {"detections": 404, "confidence_mean": 0.842, "confidence_sd": 0.083,
                      "range_mean_m": 3.19, "range_sd_m": 2.94, "range_min_m": 0.99},
            "cabinet": {"detections": 113, "confidence_mean": 0.613, "confidence_sd": 0.086,
                        "range_mean_m": 1.00, "range_sd_m": 0.42, "range_min_m": 0.64},
            "all": {"detections": 973, "confidence_mean": 0.844, "confidence_sd": 0.095,
                    "range_mean_m": 1.86, "range_sd_m": 2.21, "range_min_m": 0.51},
        },
        "unresolved_confidence": 89,
        "unresolved_confidence_pct": 9.1,
        "dynamic_detections": 456,
        "dynamic_pct": 46.9,
        "static_detections": 517,
        "detections_per_cycle": {"mean": 0.50, "max": 2, "none_pct": 56.2},
        "r_conf_risk": 0.301,
        "r_conf_risk_n": 794,
        "r_dist_risk": -0.607,
        "r_dist_risk_n": 855,
        "label_changes": 31,
        "switching_rate_hz": 0.476,
        "label_held_pct": 98.4,
        "candidates_per_cycle": 9,
        "tube": {"steps": 15, "dt_s": 0.1, "horizon_s": 1.5, "disturbance": [0.06, 0.05, 0.08]},
        "motion": {"speed_mean_mps": 0.091, "speed_peak_mps": 1.007,
                   "omega_abs_mean_rps": 0.054, "omega_peak_rps": 0.650},
        "latency_budget_ms": {
            "mqtt": {"range": [5, 25], "budget": 15}, "sync": {"range": [1, 8], "budget": 5},
            "vlm": {"range": [350, 1200], "budget": 750}, "geometry": {"range": [5, 35], "budget": 20},
            "llm": {"range": [120, 600], "budget": 300}, "reach": {"range": [20, 160], "budget": 100},
            "command": {"range": [2, 15], "budget": 10}, "total": {"range": None, "budget": 1200},
        },
        "source": "paper tables: test matrix, gate behavior per scenario, decision-conditioned statistics, "
                  "perception statistics, latency budget (design-time, not measured).",
    }


# -- text table ------------------------------------------------------------------------


def _f(x: Any, fmt: str = "{:.1f}") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return fmt.format(x)


def summary_table(metrics_by_scenario: dict[str, dict[str, Any]], overall: dict[str, Any] | None = None) -> str:
    """A compact text table, simulated value with the paper's in brackets where it has one."""
    from rich.console import Console
    from rich.table import Table

    paper = paper_reference()
    table = Table(title="reachgate simulated lab — simulated (paper)", title_justify="left", pad_edge=False,
                  show_lines=False)
    for col, just in (("Scen.", "left"), ("Cycles", "right"), ("Approved %", "right"), ("Withheld %", "right"),
                      ("Safe/Warn/Unsafe %", "right"), ("Risk", "right"), ("Coll.", "right"),
                      ("Min clr m", "right"), ("Tube viol./checks", "right"), ("Mate viol./chk", "right"),
                      ("Goal", "left"), ("Switch Hz", "right")):
        table.add_column(col, justify=just, no_wrap=True)  # type: ignore[arg-type]

    def add(name: str, m: dict[str, Any], p: dict[str, Any] | None, *, overall_row: bool = False) -> None:
        def both(key: str, fmt: str = "{:.1f}") -> str:
            s = _f(m.get(key), fmt)
            return f"{s} ({_f(p.get(key), fmt)})" if p and key in p else s

        st = m.get("state_pct") or {}
        states = "/".join(_f(st.get(k), "{:.0f}") for k in ("safe", "warning", "unsafe"))
        if p:
            ps = p["state_pct"]
            states += " (" + "/".join(_f(ps[k], "{:.0f}") for k in ("safe", "warning", "unsafe")) + ")"
        risk = f"{_f(m.get('risk_mean'), '{:.2f}')}±{_f(m.get('risk_sd'), '{:.2f}')}"
        if p:
            risk += f" ({p['risk_mean']:.2f}±{p['risk_sd']:.2f})"
        goals = m.get("goal_reached") or {}
        goal = "all" if goals and all(goals.values()) else f"{sum(goals.values())}/{len(goals)}" if goals else "–"
        if not overall_row and goals:
            goal = " ".join(f"{r}{'✓' if ok else '✗'}" for r, ok in goals.items())
        hs = m.get("horizon_soundness") or {}
        cs = m.get("committed_soundness") or {}
        mates = f"{cs.get('violations', 0)}/{cs.get('checks', 0)}"
        if cs.get("mates_not_given"):
            mates += f" ({cs['mates_not_given']} not given)"
        sw = _f(m.get("switching_rate_hz"), "{:.2f}")
        if overall_row:
            sw += f" ({paper['switching_rate_hz']:.3f})"
        table.add_row(name, _f(m.get("cycles"), "{:d}"), both("approved_pct"), both("withheld_pct"), states, risk,
                      str(m.get("collisions", "–")), _f(m.get("min_clearance_m"), "{:.2f}"),
                      f"{hs.get('violations', 0)}/{hs.get('checks', 0)}", mates, goal, sw)

    for name, m in metrics_by_scenario.items():
        add(name, m, paper["scenarios"].get(name))
    if overall is not None:
        table.add_section()
        add("All", overall, paper["overall"], overall_row=True)
    buf = io.StringIO()
    Console(file=buf, width=170, force_terminal=False, color_system=None, legacy_windows=False).print(table)
    text = buf.getvalue().rstrip() + "\n"
    extra = overall if overall is not None else (next(iter(metrics_by_scenario.values())) if len(metrics_by_scenario) == 1 else None)
    if extra is not None:
        text += (f"r(conf, risk) = {_f(extra.get('r_conf_risk'), '{:+.3f}')} (paper +0.301, n={extra.get('r_conf_risk_n')}); "
                 f"r(dist, risk) = {_f(extra.get('r_dist_risk'), '{:+.3f}')} (paper -0.607, n={extra.get('r_dist_risk_n')}); "
                 f"label held {_f(extra.get('label_held_pct'))} % (paper 98.4); "
                 f"approved toward hazard {extra.get('approved_toward_hazard')} of "
                 f"{extra.get('approved_toward_hazard_denominator')} approved near a hazard (must be 0)\n")
    return text


# -- files -----------------------------------------------------------------------------


def to_json_safe(x: Any) -> Any:
    """Plain JSON types: NaN/±inf → None, numpy scalars/arrays → Python, tuples → lists."""
    if isinstance(x, dict):
        return {str(k): to_json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple | set | frozenset):
        return [to_json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_json_safe(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, str) or x is None:
        return x
    if isinstance(x, bytes):
        return None
    if isinstance(x, Path):
        return str(x)
    if hasattr(x, "model_dump"):
        return to_json_safe(x.model_dump(mode="json"))
    return str(x)


def _dumps(x: Any, *, indent: bool = False) -> bytes:
    return orjson.dumps(to_json_safe(x), option=orjson.OPT_INDENT_2 if indent else 0)


def _write_jsonl(path: Path, rows: Iterable[dict[str, Any]]) -> None:
    with path.open("wb") as fh:
        for row in rows:
            fh.write(_dumps(row))
            fh.write(b"\n")


def build_report(runs: Sequence[Run]) -> dict[str, Any]:
    return {
        "scenarios": {run.scenario.name: scenario_metrics(run) for run in runs},
        "overall": overall_metrics(runs),
        "paper": paper_reference(),
        "notes": NOTES,
    }


def write_outputs(runs: Sequence[Run], out: Path, figures: bool = True, *, list_files: bool = True) -> dict[str, Any]:
    """Write report.json, cycles/scenes/events JSON lines and (optionally) figures/ into
    `out`; print the summary table and the paths (one line with `list_files=False`).
    Returns {"report": path, "figures": [...], ...}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = build_report(runs)
    report_path = out / "report.json"
    report_path.write_bytes(_dumps(report, indent=True))
    cycles_path, scenes_path, events_path = out / "cycles.jsonl", out / "scenes.jsonl", out / "events.jsonl"
    _write_jsonl(cycles_path, ({**r, "scenario": run.scenario.name} for run in runs for r in run.records))
    _write_jsonl(scenes_path, ({"scenario": run.scenario.name, **s} for run in runs for s in run.scenes))
    _write_jsonl(events_path, [
        *({"scenario": run.scenario.name, "type": "failure", **e} for run in runs for e in run.events),
        *({"scenario": run.scenario.name, "type": "sim", **e} for run in runs for e in run.sim_events),
    ])
    written: dict[str, Any] = {"report": report_path, "cycles": cycles_path, "scenes": scenes_path,
                               "events": events_path, "figures": []}
    if figures:
        # lazy-import: matplotlib (extra sim), only when figures are asked for
        from shared.sim.figures import write_figures

        written["figures"] = write_figures(runs, out / "figures")
    print(summary_table(report["scenarios"], report["overall"] if len(runs) > 1 else None))
    if not list_files:
        n_fig = len(written["figures"])
        print(f"outputs: {out}/ (report.json, cycles.jsonl, scenes.jsonl, events.jsonl"
              + (f", figures/ {n_fig} files" if n_fig else "") + ", logs/)")
        return written
    print(f"report:  {report_path}")
    print(f"logs:    {cycles_path}, {scenes_path}, {events_path}")
    if written["figures"]:
        print(f"figures: {out / 'figures'} ({len(written['figures'])} files)")
        for p in written["figures"]:
            print(f"  {p}")
    return written
