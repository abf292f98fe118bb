"""What a person must notice after a simulated run, in words, below the table.

The table is numbers; these sentences are the few outcomes that change what a reader
should believe about a run: a robot that did not reach its goal, a true pose outside its
verified tube (a soundness violation), a collision or a fall. Read from the report's
metrics and the run's ground truth only; never from a log.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from shared.sim.run import Run


def run_notices(runs: Sequence[Run], metrics: dict[str, dict[str, Any]]) -> list[str]:
    """One sentence per thing that went wrong, scenario by scenario (empty: nothing did)."""
    out: list[str] = []
    for run in runs:
        name = run.scenario.name
        m = metrics.get(name, {})
        seconds = len({r["cycle"] for r in run.records}) / run.scenario.rate_hz
        for rid, t in run.goal_reached.items():
            if t is not None:
                continue
            dists = [r["truth"]["goal_distance"] for r in run.records if r["robot_id"] == rid]
            closest = f"; closest {min(dists):.1f} m" if dists else ""
            start = f", {dists[0]:.1f} m away at the start" if dists else ""
            out.append(f"{name}: {rid} did not reach its goal in {seconds:.1f} s simulated{start}{closest}.")
        violations = int(m.get("soundness_violations") or 0)
        if violations:
            worst = m.get("soundness_max_excess_m")
            by = f", worst {worst:.3f} m outside" if isinstance(worst, float) else ""
            out.append(f"{name}: SOUNDNESS VIOLATION - a robot's true position left the verified tube of the "
                       f"command it was executing {violations} time(s) of {m.get('soundness_checked', 0)} "
                       f"checks{by}. The gate's model does not contain the simulated robot.")
        cs = m.get("committed_soundness") or {}
        if cs.get("violations"):
            out.append(f"{name}: TEAM-MATE TUBE VIOLATION - a robot's true position left the committed tube "
                       f"another robot was verified against {_times(cs)} (shrink_mates {cs.get('shrink_mates', 0.0)}).")
        if cs.get("mates_not_given"):
            out.append(f"{name}: η_int was not given {cs['mates_not_given']} committed tube(s) of other robots "
                       f"that the gate had ({cs.get('verifications', 0)} verifications).")
        pb = m.get("people_bands") or {}
        if pb.get("violations"):
            out.append(f"{name}: PEOPLE BAND-SET VIOLATION - a person's true body (grown by the robot's footprint) "
                       f"left the band set the reach gate verified a robot against {_times(pb)}.")
        for ev in m.get("collision_events") or []:
            what = {"fell": "fell into", "hazard_contact": "had its body over"}.get(str(ev.get("kind")),
                                                                                  "collided with")
            out.append(f"{name}: {ev.get('robot_id')} {what} {ev.get('other')} at t = {float(ev.get('t', 0.0)):.1f} s "
                       f"({float(ev.get('x', 0.0)):.1f}, {float(ev.get('y', 0.0)):.1f}).")
    return out


def print_notices(notices: Sequence[str]) -> None:
    if not notices:
        return
    print()
    print("Warnings:")
    for n in notices:
        print(f"  - {n}")


__all__ = ["print_notices", "run_notices"]


def _times(metric: dict[str, Any]) -> str:
    """"N time(s) of M checks, worst X m outside" of a soundness metric (margin < 0: out)."""
    worst = metric.get("worst_margin_m")
    by = f", worst {-worst:.3f} m outside" if isinstance(worst, float) else ""
    return f"{metric['violations']} time(s) of {metric.get('checks', 0)} checks{by}"
