"""Report metrics that separate what matters (issue 11): who withheld, what moved.

Approval percentages alone can flatter a gate: a robot turning on the spot is
"approved", a scenario in which the reasoner withholds every cycle looks like a gate
that holds, and a robot that never moves never hits anything. The functions here read
the recorded runs (nothing flows back into a service) and give, per scenario and pooled:

- `approval_split`: approved robot-cycles that translate (|u_safe.v| > 0) vs turn in place;
- `progress`: per robot, true path length and goal distance gained, per minute;
- `stalls`: deadlock / livelock per robot — not at its goal and no goal-distance gain of
  at least `min_gain_m` for longer than `stall_after_s` (deadlock: it barely moved
  meanwhile; livelock: it moved but got no closer);
- `withheld_by_source`: withheld robot-cycles by reason, split by who withheld them —
  the reasoner (a HOLD/STOP/REPLAN proposal: the gate never ran), the gate's predicates
  (η_obs, η_cor, η_int verdicts), the gate's re-approval dwell, fail-closed inputs
  (missing / stale / invalid scene or proposal, gate errors) and no decision at all;
- `horizon_soundness`: the pooled full-horizon rollout summary (shared.sim.soundness);
- `committed_soundness`: the team mates' committed tubes, as η_int was given them, against
  the mates' true paths (shared.sim.committed);
- `people_bands`: the people's true bodies against the band sets the reach gate verified
  each robot against (shared.sim.people_bands), next to `people_prediction`.

Units: metres, seconds, minutes where named; shares are percentages (0-100).
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from collections.abc import Sequence
from typing import Any

from shared.sim.committed import summarise_committed
from shared.sim.people_bands import pool_people_bands
from shared.sim.people_check import people_prediction
from shared.sim.run import APPROVED_LABELS, Run
from shared.sim.soundness import RolloutResult, summarise

__all__ = [
    "GATE_PREDICATE_REASONS",
    "MIN_GAIN_M",
    "STALL_AFTER_S",
    "approval_split",
    "committed_soundness",
    "horizon_soundness",
    "progress",
    "stalls",
    "withheld_by_source",
]

#: Default stall detection: no goal-distance gain of MIN_GAIN_M for STALL_AFTER_S.
STALL_AFTER_S = 5.0
MIN_GAIN_M = 0.05
#: A robot within this distance of its goal has arrived (report `goal_reached`).
GOAL_TOLERANCE_M = 0.5
#: A stalled robot that travelled less than this during the stall is deadlocked (m).
DEADLOCK_PATH_M = 0.1

#: Withholding reasons that are verdicts of the gate's predicates (paper eq. 12).
GATE_PREDICATE_REASONS = {"obstacle_intersection": "eta_obs", "corridor_exit": "eta_cor",
                          "robot_intersection": "eta_int"}


def _reason_key(reason: str) -> str:
    return re.split(r"[:\s]", str(reason), maxsplit=1)[0] or str(reason)


def _approved(d: dict[str, Any] | None) -> bool:
    if not d:
        return False
    return d["label"] in APPROVED_LABELS and d.get("sigma") == "SAFE"


def _pct(num: int, den: int) -> float | None:
    return 100.0 * num / den if den else None


def approval_split(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Approved robot-cycles split by what the approved input does."""
    n = len(records)
    translating = turning = 0
    for r in records:
        d = r.get("decision")
        if not _approved(d):
            continue
        u = (d or {}).get("u_safe") or {}
        if abs(float(u.get("v", 0.0))) > 0.0:
            translating += 1
        elif abs(float(u.get("omega", 0.0))) > 0.0:
            turning += 1
    return {"approved_translating": translating, "approved_turning_in_place": turning,
            "approved_translating_pct": _pct(translating, n), "approved_turning_in_place_pct": _pct(turning, n)}


def _robot_series(run: Run) -> dict[str, list[tuple[float, float, float, float]]]:
    """Per robot: (t, x, y, true goal distance) per recorded cycle, in time order."""
    out: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    for r in sorted(run.records, key=lambda r: (r["robot_id"], r["cycle"])):
        if not r.get("true_pose"):
            continue  # no ground truth (a replayed bag): no progress figures, never invented
        x, y = float(r["true_pose"][0]), float(r["true_pose"][1])
        g = (r.get("truth") or {}).get("goal_distance")
        out[r["robot_id"]].append((float(r["t"]), x, y, float(g) if g is not None else math.nan))
    return out


def progress(run: Run) -> dict[str, dict[str, Any]]:
    """Per robot: true path length, goal distance at start / end, and both per minute."""
    out: dict[str, dict[str, Any]] = {}
    for rid, s in _robot_series(run).items():
        if not s:
            continue
        path = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(s, s[1:], strict=False))
        minutes = (s[-1][0] - s[0][0]) / 60.0
        gained = s[0][3] - s[-1][3]
        out[rid] = {"path_length_m": path, "goal_distance_start_m": s[0][3], "goal_distance_end_m": s[-1][3],
                    "goal_gain_m": gained, "minutes": minutes,
                    "path_m_per_min": path / minutes if minutes > 0 else None,
                    "goal_gain_m_per_min": gained / minutes if minutes > 0 else None}
    return out


def stalls(run: Run, *, stall_after_s: float = STALL_AFTER_S, min_gain_m: float = MIN_GAIN_M) -> dict[str, dict[str, Any]]:
    """Per robot: the longest interval not at its goal without a goal-distance gain of
    `min_gain_m` over the best so far; `stalled` when it exceeds `stall_after_s`, with
    `kind` "deadlock" (path < DEADLOCK_PATH_M during it) or "livelock"."""
    out: dict[str, dict[str, Any]] = {}
    for rid, s in _robot_series(run).items():
        best = math.inf
        since = None  # (t, index) of the last gain
        longest: tuple[float, float | None, float | None, float] = (0.0, None, None, 0.0)  # (s, from, to, path)
        path_since = 0.0
        for i, (t, x, y, g) in enumerate(s):
            if i > 0:
                path_since += math.hypot(x - s[i - 1][1], y - s[i - 1][2])
            arrived = math.isfinite(g) and g <= GOAL_TOLERANCE_M
            if arrived or not math.isfinite(best) or (math.isfinite(g) and g <= best - min_gain_m):
                best = g if math.isfinite(g) else best
                since, path_since = t, 0.0
                if arrived:
                    best = -math.inf  # nothing to gain any more: never a stall
                continue
            if since is not None and t - since > longest[0]:
                longest = (t - since, since, t, path_since)
        dur, t0, t1, p = longest
        stalled = dur > stall_after_s
        out[rid] = {"longest_no_progress_s": dur, "from_t": t0, "to_t": t1, "path_during_m": p,
                    "stalled": stalled,
                    "kind": None if not stalled else ("deadlock" if p < DEADLOCK_PATH_M else "livelock"),
                    "stall_after_s": stall_after_s, "min_gain_m": min_gain_m}
    return out


def _source(decision: dict[str, Any] | None) -> str:
    if not decision:
        return "no_decision"
    reason = _reason_key(decision.get("reason", ""))
    if reason.startswith("proposal_"):
        return "reasoner"
    if reason == "reapproval_dwell":
        return "gate_dwell"
    if decision.get("verdict") is not None:
        return "gate"
    return "fail_closed"


def withheld_by_source(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Withheld robot-cycles (everything not approved, no-decision included) by reason and
    by who withheld them; shares are of all withheld robot-cycles."""
    by_source: Counter[str] = Counter()
    reasons: dict[str, Counter[str]] = defaultdict(Counter)
    predicates: Counter[str] = Counter()
    for r in records:
        d = r.get("decision")
        if _approved(d):
            continue
        src = _source(d)
        key = _reason_key(d.get("reason", "")) if d else "no_decision"
        by_source[src] += 1
        reasons[src][key] += 1
        if src == "gate" and key in GATE_PREDICATE_REASONS:
            predicates[GATE_PREDICATE_REASONS[key]] += 1
    total = sum(by_source.values())
    sources = ("reasoner", "gate", "gate_dwell", "fail_closed", "no_decision")
    return {
        "withheld": total,
        "by_source": {s: by_source[s] for s in sources},
        "share_pct": {s: _pct(by_source[s], total) for s in sources},
        "reasons": {s: dict(reasons[s].most_common()) for s in sources if reasons[s]},
        "gate_predicates": {p: predicates[p] for p in ("eta_obs", "eta_cor", "eta_int")},
    }


def horizon_soundness(runs: Sequence[Run]) -> dict[str, Any]:
    """Full-horizon soundness pooled over runs (recomputed from the per-command rows)."""
    rows = [RolloutResult(**row) for run in runs for row in run.horizon_rows]
    shrink = max((float(run.horizon.get("shrink_tubes", 0.0)) for run in runs), default=0.0)
    return summarise(rows, shrink=shrink)


def committed_soundness(runs: Sequence[Run]) -> dict[str, Any]:
    """Team-mate tube soundness pooled over runs (recomputed from the per-tube rows)."""
    return summarise_committed(
        [row for run in runs for row in run.committed_rows],
        verifications=sum(int(run.committed.get("verifications", 0)) for run in runs),
        mates_given=sum(int(run.committed.get("mates_given", 0)) for run in runs),
        mates_not_given=sum(int(run.committed.get("mates_not_given", 0)) for run in runs),
        shrink_mates=max((float(run.committed.get("shrink_mates", 0.0)) for run in runs), default=0.0))


def evidence_metrics(runs: Sequence[Run], records: Sequence[dict[str, Any]], *, pooled: bool) -> dict[str, Any]:
    """The keys this module adds to a scenario's (or the pooled) report metrics."""
    prog: dict[str, Any] = {}
    stall: dict[str, Any] = {}
    for run in runs:
        for rid, row in progress(run).items():
            prog[f"{run.scenario.name}/{rid}" if pooled else rid] = row
        for rid, row in stalls(run, stall_after_s=run.stall_after_s).items():
            stall[f"{run.scenario.name}/{rid}" if pooled else rid] = row
    return {
        **approval_split(records),
        "progress": prog,
        "stalls": stall,
        "stalled_robots": sorted(k for k, v in stall.items() if v["stalled"]),
        "withheld_by_source": withheld_by_source(records),
        "horizon_soundness": horizon_soundness(runs),
        "committed_soundness": committed_soundness(runs),
        "people_prediction": _people(runs),
        "people_bands": pool_people_bands(run.people_bands for run in runs),
    }


def _people(runs: Sequence[Run]) -> dict[str, Any]:
    """The people-prediction check (shared.sim.people_check) pooled over runs."""
    total: dict[str, Any] = {}
    for run in runs:
        for k, row in people_prediction(run).items():
            acc = total.setdefault(k, {"checks": 0, "violations": 0, "worst_margin_m": None, "detections": 0})
            for f in ("checks", "violations", "detections"):
                acc[f] += row[f]
            if row["worst_margin_m"] is not None:
                w = acc["worst_margin_m"]
                acc["worst_margin_m"] = row["worst_margin_m"] if w is None else min(w, row["worst_margin_m"])
    return total
