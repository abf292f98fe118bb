"""People against the band sets the reach gate USED (issue 12), from ground truth.

`shared.sim.people_check.people_prediction` tests each true person position against the
prediction at that position's own age: sound by construction of the check, and blind to
how the gate uses predictions. The reach gate tests a tube against one set per band of
tube steps (`services.reach.stepwise.StepwiseInflation.at`, `predicted_over`): a band set
that holds the person at its last age only (the band-end set of a tracked person, fixed
after a red-team finding, tests/reach/test_people_bands.py) passed the per-age check and
left the person outside the set the gate verified against at the band's first steps.
This module checks what the gate verified against:

- `PeopleBandLog` is an observer of `TeamGate` (`GateObserver`): at every verification
  it copies, for every dynamic perception obstacle of the robot's scene, that obstacle's
  compiled boundary (the segments η_obs tests) in each band of `cycle.sets[rid].obstacles`
  (a `StepwiseObstacles`), with the band's time window [now + start·Δt, now + stop·Δt]
  on the server clock (the simulated clock).
- `people_band_soundness` (after the run) matches each such detection to the true person
  nearest its centre at the frame time (as people_check does) and tests that person's
  true body at every physics step of each band's window against the band's set. The
  sets are in centre-point space (O⁺ = O ⊕ B(r_safe), r_safe ∋ r_robot, paper eq. 4;
  `reach_config(...).sets_in_centre_space`): the robot's centre outside the set means
  its body misses the person only if the set holds the person's body grown by the
  robot's footprint. So the claim tested is B(p, r_person + r_robot) ⊆ set, and the
  margin is the signed distance of the true centre p into the set (≥ 0 inside) less
  r_person + r_robot (< 0: a violation; r_robot = 0 for body sets).

Fault injection (test-only monkeypatches of `services.reach.stepwise.predicted_over`):
the band-end set for tracked people (the code before the fix, `predicted(footprint,
base, age_at_band_end, ...)`) makes this check report violations in a scripted gate
cycle (tests/sim/test_people_bands_truth.py: 63 of 724 checks, worst −0.091 m, at a
band's first step); on S4's people it is too small to show in a 6 s run (they stay a
metre inside), while band sets that forget people move (each the set at the frame's
time) are caught there (tests/sim/test_people_bands_run.py). The clean code reports
none. Nothing here flows back into the services; with the observer unset the gate
decides exactly as before.

Units: metres, seconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contracts import Decision
from services.reach.decide import GateObserver, TeamCycle
from shared.reach import StepwiseObstacles, Tube
from shared.sim.soundness import TOLERANCE_M

__all__ = ["BandRecord", "GateObservers", "PeopleBandLog", "people_band_soundness", "pool_people_bands",
           "signed_distance"]


@dataclass(frozen=True)
class BandRecord:
    """One dynamic obstacle's band sets as one verification of one robot used them."""

    robot_id: str
    cycle_id: int
    now: float
    #: The body radius the sets are grown by: the robot's footprint (centre-point sets), else 0.
    grow_m: float
    scene_cycle: int
    obstacle_id: str
    tracked: bool
    #: Detection centre and the frame's earliest server time (observed_at − the upper
    #: bound of the camera clock's offset), for matching the true person.
    centre: tuple[float, float]
    seen_at: float
    #: Per band: (t_start, t_stop, step_start, step_stop, a, b) with a, b the (S, 2) start
    #: and end points of the set's boundary segments.
    bands: tuple[tuple[float, float, int, int, np.ndarray, np.ndarray], ...]


@dataclass
class PeopleBandLog:
    """The observer (`services.reach.decide.GateObserver`) that records band sets."""

    #: The gate's Δt (s): band [start, stop) covers [now + start·Δt, now + stop·Δt].
    dt: float
    #: Each robot's true body radius, added when the sets are in centre-point space.
    radius: Mapping[str, float]
    centre_space: bool = True
    records: list[BandRecord] = field(default_factory=list)
    verifications: int = 0
    #: Verifications whose sets held dynamic obstacles as bands (StepwiseObstacles).
    with_bands: int = 0
    _seen: set[int] = field(default_factory=set)
    _keep: list[StepwiseObstacles] = field(default_factory=list)

    def verifying(self, cycle: TeamCycle, robot_id: str, others: Sequence[tuple[str, Tube]],
                  committed: Mapping[str, Sequence[Tube]]) -> None:
        self.verifications += 1
        sets = cycle.sets.get(robot_id)
        inp = cycle.inputs.get(robot_id)
        if sets is None or inp is None or inp.scene is None or not isinstance(sets.obstacles, StepwiseObstacles):
            return
        bands = sets.obstacles
        if id(bands) in self._seen:
            return
        self._seen.add(id(bands))
        self._keep.append(bands)  # ids stay unique while the run lasts
        self.with_bands += 1
        scene = inp.scene
        shift = inp.clock.scene_shift if inp.clock is not None and inp.clock.scene_shift is not None else 0.0
        by_id = {o.obstacle_id: o for o in scene.obstacles}
        grow = float(self.radius.get(robot_id, 0.0)) if self.centre_space else 0.0
        for i, oid in enumerate(sets.obstacle_ids):
            obs = by_id.get(oid)
            if obs is None or not obs.dynamic or obs.source != "perception":
                continue
            pts = np.asarray(obs.footprint.exterior, dtype=float)
            if pts.ndim != 2 or len(pts) < 3:
                continue
            rows = []
            for start, stop, comp in bands.bands:
                if comp.count != len(sets.obstacle_ids):
                    raise AssertionError(f"people_bands: band holds {comp.count} sets for "
                                         f"{len(sets.obstacle_ids)} obstacle ids")
                s0, s1 = int(comp.seg_start[i]), int(comp.seg_start[i + 1])
                rows.append((cycle.now + start * self.dt, cycle.now + stop * self.dt, int(start), int(stop),
                             np.array(comp.seg.a[s0:s1], dtype=float), np.array(comp.seg.b[s0:s1], dtype=float)))
            self.records.append(BandRecord(
                robot_id=robot_id, cycle_id=inp.cycle_id, now=cycle.now, grow_m=grow, scene_cycle=scene.cycle_id,
                obstacle_id=oid, tracked=obs.velocity is not None and obs.velocity_error_mps is not None,
                centre=_centroid(pts), seen_at=float(obs.observed_at) - shift, bands=tuple(rows)))

    def approved(self, robot_id: str, decision: Decision) -> None:
        return None


@dataclass
class GateObservers:
    """Several observers behind `TeamGate`'s one observer seam, called in order."""

    members: tuple[GateObserver, ...]

    def verifying(self, cycle: TeamCycle, robot_id: str, others: Sequence[tuple[str, Tube]],
                  committed: Mapping[str, Sequence[Tube]]) -> None:
        for m in self.members:
            m.verifying(cycle, robot_id, others, committed)

    def approved(self, robot_id: str, decision: Decision) -> None:
        for m in self.members:
            m.approved(robot_id, decision)


def _centroid(pts: np.ndarray) -> tuple[float, float]:
    from shapely.geometry import Polygon

    c = Polygon(pts).centroid
    return (float(c.x), float(c.y))


def signed_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed distance (≥ 0 inside) of each point (M, 2) to the region bounded by the
    closed rings of segments a → b (S, 2), inside by the even-odd rule (holes excluded),
    as η_obs's point-in-polygon test reads the compiled set."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    if len(a) == 0:
        return np.full(len(pts), -np.inf)
    d = b - a
    length2 = (d * d).sum(axis=1)
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip((ap * d[None]).sum(axis=2) / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    near = a[None] + t[..., None] * d[None]
    dist = np.sqrt(((pts[:, None, :] - near) ** 2).sum(axis=2)).min(axis=1)
    px, py = pts[:, 0:1], pts[:, 1:2]
    ay, by = a[None, :, 1], b[None, :, 1]
    cross = (ay > py) != (by > py)
    dy = np.where(cross, by - ay, 1.0)
    x_at = a[None, :, 0] + (py - ay) * (b[None, :, 0] - a[None, :, 0]) / dy
    inside = ((cross & (px < x_at)).sum(axis=1) % 2) == 1
    return np.where(inside, dist, -dist)


def _empty_row() -> dict[str, Any]:
    return {"checks": 0, "violations": 0, "worst_margin_m": None}


def _add(row: dict[str, Any], m: np.ndarray) -> None:
    row["checks"] += int(m.size)
    row["violations"] += int((m < -TOLERANCE_M).sum())
    w = float(m.min())
    row["worst_margin_m"] = w if row["worst_margin_m"] is None else min(row["worst_margin_m"], w)


def people_band_soundness(log: PeopleBandLog, path_t: Sequence[float],
                          people: Mapping[str, Sequence[tuple[float, float, bool]]],
                          person_radius: Mapping[str, float]) -> dict[str, Any]:
    """Test every recorded band set against the true body of the person its detection
    is of (module doc). `path_t`: physics times; `people`: per person, (x, y, present) at
    each of them."""
    ts = np.asarray(path_t, dtype=float)
    xy = {n: np.asarray([(x, y) for x, y, _ in rows], dtype=float).reshape(-1, 2) for n, rows in people.items()}
    here = {n: np.asarray([h for _, _, h in rows], dtype=bool) for n, rows in people.items()}
    out: dict[str, Any] = {**_empty_row(), "tracked": _empty_row(), "untracked": _empty_row(),
                           "verifications": log.verifications, "verifications_with_bands": log.with_bands,
                           "detections": 0, "unmatched": 0, "band_sets": 0, "worst": None}
    if len(ts) == 0 or not xy:
        return out
    names = list(xy)
    match: dict[tuple[int, str, float], str | None] = {}
    for rec in log.records:
        key = (rec.scene_cycle, rec.obstacle_id, rec.seen_at)
        if key not in match:
            i0 = min(int(np.searchsorted(ts, rec.seen_at - TOLERANCE_M)), len(ts) - 1)
            best, name = math.inf, None
            for n in names:
                if here[n][i0]:
                    dist = math.hypot(xy[n][i0, 0] - rec.centre[0], xy[n][i0, 1] - rec.centre[1])
                    if dist < best:
                        best, name = dist, n
            match[key] = name
        name = match[key]
        out["detections"] += 1
        if name is None:
            out["unmatched"] += 1
            continue
        need = float(person_radius.get(name, 0.0)) + rec.grow_m
        kind = out["tracked" if rec.tracked else "untracked"]
        for t_a, t_b, k0, k1, a, b in rec.bands:
            lo = int(np.searchsorted(ts, t_a - TOLERANCE_M, side="left"))
            hi = int(np.searchsorted(ts, t_b + TOLERANCE_M, side="right"))
            if hi <= lo:
                continue
            sel = here[name][lo:hi]
            if not sel.any():
                continue
            m = signed_distance(xy[name][lo:hi][sel], a, b) - need
            out["band_sets"] += 1
            _add(out, m)
            _add(kind, m)
            j = int(np.argmin(m))
            if out["worst"] is None or float(m[j]) < out["worst"]["margin_m"]:
                out["worst"] = {"margin_m": float(m[j]), "robot_id": rec.robot_id, "cycle_id": rec.cycle_id,
                                "obstacle_id": rec.obstacle_id, "person": name, "tracked": rec.tracked,
                                "band_steps": [k0, k1], "t": float(ts[lo:hi][sel][j]),
                                "t_minus_now_s": float(ts[lo:hi][sel][j]) - rec.now}
    return out


def pool_people_bands(parts: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """`people_band_soundness` summaries pooled over runs."""
    out: dict[str, Any] = {**_empty_row(), "tracked": _empty_row(), "untracked": _empty_row(),
                           "verifications": 0, "verifications_with_bands": 0, "detections": 0, "unmatched": 0,
                           "band_sets": 0, "worst": None}

    def merge(dst: dict[str, Any], src: Mapping[str, Any]) -> None:
        dst["checks"] += int(src.get("checks", 0))
        dst["violations"] += int(src.get("violations", 0))
        w = src.get("worst_margin_m")
        if w is not None:
            dst["worst_margin_m"] = w if dst["worst_margin_m"] is None else min(dst["worst_margin_m"], w)

    for p in parts:
        if not p:
            continue
        merge(out, p)
        for k in ("tracked", "untracked"):
            merge(out[k], p.get(k) or {})
        for k in ("verifications", "verifications_with_bands", "detections", "unmatched", "band_sets"):
            out[k] += int(p.get(k, 0))
        w = p.get("worst")
        if w is not None and (out["worst"] is None or w["margin_m"] < out["worst"]["margin_m"]):
            out["worst"] = dict(w)
    return out
