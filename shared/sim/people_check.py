"""Soundness of the people predictions in the simulated lab (issue 12), from ground truth.

The gate claims that a person seen at t_n lies, τ later, within e + v_ped·τ of the
detection's centre c (untracked, DESIGN rule 2), and, tracked, also within
e + δ·τ + a·τ²/2 of c + v̂·τ (shared/geometry/tracking.py), for as long as the scene may
be used (until its `expires_at`). Here every published scene's dynamic detections are
matched to the true person nearest their centre at the frame time, and every recorded
true position of that person over the scene's validity is tested against both claims.
A margin is the distance by which the true centre stays inside (< 0: a violation).
τ = 0 tests the perception claim itself (|p − c| ≤ e). Nothing here flows back into the
services. Fault injection: a person whose acceleration exceeds the gate's bound
(scenario `accel`) makes the tracked check fail (tests/sim/test_people_tracking.py).
Each position is tested at its own age, so this cannot see how the gate USES the
predictions (one set per band of tube steps): shared.sim.people_bands checks that.
"""

from __future__ import annotations

import bisect
import math
from typing import Any

from shared.sim.run import Run

__all__ = ["people_prediction"]


def _centre(footprint: dict[str, Any]) -> tuple[float, float] | None:
    from shapely.geometry import Polygon

    pts = footprint.get("exterior") or []
    if len(pts) < 3:
        return None
    c = Polygon(pts).centroid
    return (float(c.x), float(c.y))


def people_prediction(run: Run) -> dict[str, Any]:
    """Checks, violations and worst margin of the untracked and tracked claims."""
    conv = run.settings.geometry.conversion
    v_ped = conv.inflation.pedestrian_speed_mps
    accel = conv.tracking.accel_mps2
    times = [t for t, _ in run.people]
    out: dict[str, dict[str, Any]] = {k: {"checks": 0, "violations": 0, "worst_margin_m": None, "detections": 0}
                                      for k in ("untracked", "tracked")}
    if not times:
        return out
    seen: set[tuple[int, str]] = set()
    for scene in run.scenes:
        robots: dict[str, Any] = scene.get("robots") or {}
        first: dict[str, Any] = next(iter(robots.values()), {})
        terms: dict[str, Any] = first.get("terms", {})
        for o in scene.get("obstacles") or []:
            if not o.get("dynamic") or o.get("source") != "perception" or o["obstacle_id"] not in terms:
                continue
            key = (int(scene["cycle_id"]), o["obstacle_id"])
            if key in seen:
                continue
            seen.add(key)
            c = _centre(o["footprint"])
            if c is None:
                continue
            t_obs = float(o["observed_at"])
            e = float(terms[o["obstacle_id"]]["r_loc"]) + float(terms[o["obstacle_id"]]["r_perc"])
            i0 = min(bisect.bisect_left(times, t_obs), len(times) - 1)
            present = [(name, x, y) for name, x, y, here in run.people[i0][1] if here]
            if not present:
                continue
            name = min(present, key=lambda p: math.hypot(p[1] - c[0], p[2] - c[1]))[0]
            until = float(scene.get("expires_at", t_obs))
            vel = o.get("velocity")
            err = o.get("velocity_error_mps")
            kinds = ["untracked"] + (["tracked"] if vel is not None and err is not None else [])
            for k in kinds:
                out[k]["detections"] += 1
            for t, people in run.people[i0:]:
                if t > until:
                    break
                tau = max(0.0, t - t_obs)
                pos = next(((x, y) for n, x, y, here in people if n == name and here), None)
                if pos is None:
                    continue
                margins = {"untracked": e + v_ped * tau - math.hypot(pos[0] - c[0], pos[1] - c[1])}
                if "tracked" in kinds:
                    assert vel is not None and err is not None
                    px, py = c[0] + vel[0] * tau, c[1] + vel[1] * tau
                    own = e + err * tau + 0.5 * accel * tau * tau - math.hypot(pos[0] - px, pos[1] - py)
                    margins["tracked"] = min(own, margins["untracked"])  # the intersection
                for k, m in margins.items():
                    row = out[k]
                    row["checks"] += 1
                    row["violations"] += int(m < -1e-9)
                    row["worst_margin_m"] = m if row["worst_margin_m"] is None else min(row["worst_margin_m"], m)
    return out
