"""Team-mate tube soundness in the simulated lab: the tubes OTHER robots were verified against.

η_int (paper eq. 12) approves robot B only if B's tube misses the committed tube of every
other robot A: the gate's claim of where A may be, from its ledger of A's unexpired
commands and A's stop manoeuvre (`services.reach.decide.committed_tubes_for`, and the
approved tube once A is approved this cycle, `committed_after_approval`). The full-horizon
check (shared.sim.soundness) tests each robot only against its OWN approved tube, so a
ledger that forgets A's commands, or no η_int at all, left every figure perfect. This
module tests the committed tubes themselves:

- `CommittedTubeLog` is the gate's observer (`TeamGate.observer`, set by the runner): at
  every verification it records each committed tube exactly as η_int is given it
  (`others`), once per tube object, stamped with how many approvals of its robot the gate
  had made by then; it also counts every verification whose `others` lack a committed
  tube of another robot (`mates_not_given`: η_int was not given a tube the gate had).
- `committed_soundness` (after the run) tests the robot's TRUE position at every physics
  step (`World.trace_paths`) against the reference-point set (`Tube.centre_view`: η_int
  tests bodies, body set = point set ⊕ footprint, so the body is in its body set when
  the centre is in the point set) of every step whose time window holds that instant.
  A committed tube only claims the motion of the commands in the ledger at its time:
  the window ends when the robot receives a command the gate approved later (the
  simulated agent's receipt time on the simulated clock), or at the run's end. Its last
  set holds for ever (standstill), so it is checked up to that end.

Fault injection (`shrink_mates`, `--shrink-mates F`): the gate verifies every robot
against its mates' committed tubes shrunk by F; the full-horizon check (a robot against its
own tube) cannot see that, this check should. A ledger that forgets every command (the
issue before commit 9a15d7d, made total) is NOT seen on S3 at its network: commands are
renewed at 30 Hz and a HOLD stops the robot on receipt, so a mate never outruns the tube
of its measured state before its next command (0 of 71 117 checks, worst +0.016 m, 10 s);
the ledger matters for late and lost packets, which the S3 links rarely produce.

Units: metres, seconds. A margin is the signed distance by which the true centre lies
inside a set (≥ 0 inside; < 0: outside by that much).
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contracts import Decision
from services.reach.decide import TeamCycle, TeamGate
from shared.reach import GateResult, PlannedCandidates, Tube
from shared.sim.soundness import TOLERANCE_M, body_margins

__all__ = ["CommittedTubeLog", "MateTube", "committed_soundness", "shrink_mates", "summarise_committed"]


@dataclass(frozen=True)
class MateTube:
    """One committed tube as η_int used it, in arrays (B = 1 per row of `others`)."""

    robot_id: str
    #: The robot verified against it first, the cycle and the gate's time then.
    used_by: str
    cycle_id: int
    now: float
    #: Approvals of `robot_id` the gate had made when the tube was used.
    approvals_seen: int
    t0: np.ndarray
    t1: np.ndarray
    centers: np.ndarray  # (N, 2)
    generators: np.ndarray  # (N, 2, m): reference-point sets (radius 0), else body sets
    radius: float
    #: Steps of the execution phase (None: no stop phase).
    exec_steps: int | None


@dataclass
class CommittedTubeLog:
    """The observer of `TeamGate` (`services.reach.decide.GateObserver`)."""

    #: Radius of each robot's true body disc, for tubes without reference-point sets.
    radius: Mapping[str, float]
    tubes: list[MateTube] = field(default_factory=list)
    #: Per robot, the cycle ids of its approvals in ledger order.
    approvals: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    verifications: int = 0
    mates_given: int = 0
    mates_not_given: int = 0
    _seen: set[int] = field(default_factory=set)
    _keep: list[Tube] = field(default_factory=list)

    def verifying(self, cycle: TeamCycle, robot_id: str, others: Sequence[tuple[str, Tube]],
                  committed: Mapping[str, Sequence[Tube]]) -> None:
        self.verifications += 1
        given = {id(t) for _, t in others}
        for rid, tubes in committed.items():
            if rid == robot_id:
                continue
            for t in tubes:
                if id(t) in given:
                    self.mates_given += 1
                else:
                    self.mates_not_given += 1
        cycle_id = cycle.inputs[robot_id].cycle_id if robot_id in cycle.inputs else -1
        for rid, tube in others:
            if id(tube) in self._seen:
                continue
            self._seen.add(id(tube))
            self._keep.append(tube)  # ids stay unique while the run lasts
            self.tubes.extend(self._rows(rid, robot_id, cycle_id, cycle.now, tube))

    def approved(self, robot_id: str, decision: Decision) -> None:
        self.approvals[robot_id].append(decision.cycle_id)

    def _rows(self, rid: str, used_by: str, cycle_id: int, now: float, tube: Tube) -> list[MateTube]:
        point = tube.point_generators is not None
        gens = tube.point_generators if tube.point_generators is not None else tube.pos_generators
        return [MateTube(robot_id=rid, used_by=used_by, cycle_id=cycle_id, now=now,
                         approvals_seen=len(self.approvals.get(rid, [])),
                         t0=np.array(tube.t0, dtype=float), t1=np.array(tube.t1, dtype=float),
                         centers=np.array(tube.pos_centers[b], dtype=float),
                         generators=np.array(gens[b], dtype=float),
                         radius=0.0 if point else float(self.radius.get(rid, 0.0)),
                         exec_steps=tube.exec_steps)
                for b in range(tube.n_candidates)]


def shrink_mates(gate: TeamGate, fraction: float) -> None:
    """FAULT INJECTION (`--shrink-mates F`): make `gate` verify every robot against its
    mates' committed tubes shrunk by `fraction` about their step centres (η_int is given
    the shrunk tubes, and so is the observer). For showing that `committed_soundness` can
    fail; it changes this gate instance only, never the class."""
    if not (0.0 <= fraction < 1.0):
        raise ValueError(f"shrink_mates: expected a fraction in [0, 1), got {fraction!r}")
    verify = gate.verify
    scale = 1.0 - fraction
    memo: dict[int, tuple[Tube, Tube]] = {}

    def shrunk(t: Tube) -> Tube:
        hit = memo.get(id(t))
        if hit is None or hit[0] is not t:
            small = dataclasses.replace(
                t, pos_generators=scale * t.pos_generators,
                point_generators=None if t.point_generators is None else scale * t.point_generators)
            hit = memo[id(t)] = (t, small)
        return hit[1]

    def faulty(cycle: TeamCycle, rid: str, committed: Mapping[str, Sequence[Tube]],
               planned: Mapping[str, PlannedCandidates]) -> tuple[Decision, GateResult | None]:
        if len(memo) > 64:
            memo.clear()
        return verify(cycle, rid, {r: [shrunk(t) for t in ts] for r, ts in committed.items()}, planned)

    gate.verify = faulty  # type: ignore[method-assign]


@dataclass
class MateResult:
    robot_id: str
    used_by: str
    cycle_id: int
    checks: int = 0
    violations: int = 0
    worst_margin_m: float | None = None
    #: Seconds of truth the tube was tested over (its window).
    window_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"robot_id": self.robot_id, "used_by": self.used_by, "cycle_id": self.cycle_id,
                "checks": self.checks, "violations": self.violations, "worst_margin_m": self.worst_margin_m,
                "window_s": self.window_s}


def switch_times(log: CommittedTubeLog, receipts: Mapping[str, Sequence[tuple[int, float]]]) -> dict[str, list[float]]:
    """Per robot and per count n of approvals: the earliest time the robot received a
    command approved after its n-th approval (inf: never). `receipts`: per robot,
    (cycle_id, simulated receipt time) of every SAFE command its agent accepted."""
    out: dict[str, list[float]] = {}
    for rid, cycles in log.approvals.items():
        first: dict[int, float] = {}
        for cyc, t in receipts.get(rid, ()):
            first[cyc] = min(t, first.get(cyc, math.inf))
        times = [first.get(c, math.inf) for c in cycles]
        # suffix minimum: after n approvals, the earliest receipt among approvals n, n+1, …
        suffix = [math.inf] * (len(times) + 1)
        for i in range(len(times) - 1, -1, -1):
            suffix[i] = min(times[i], suffix[i + 1])
        out[rid] = suffix
    return out


def committed_soundness(log: CommittedTubeLog, path_t: Sequence[float], path_xy: Mapping[str, Sequence[tuple[float, float]]],
                        receipts: Mapping[str, Sequence[tuple[int, float]]], *, dt: float) -> list[MateResult]:
    """Test every logged committed tube against its robot's true path (module doc).

    A command received at time t moves the robot from the physics step that starts at the
    last tick at or before t, so samples up to that tick are still the old commands'."""
    ts = np.asarray(path_t, dtype=float)
    if len(ts) == 0:
        return []
    xy = {rid: np.asarray(p, dtype=float).reshape(-1, 2) for rid, p in path_xy.items()}
    switch = switch_times(log, receipts)
    t_run_end = float(ts[-1])
    out = []
    for tube in log.tubes:
        res = MateResult(tube.robot_id, tube.used_by, tube.cycle_id)
        out.append(res)
        pts_all = xy.get(tube.robot_id)
        if pts_all is None:
            continue
        s = switch.get(tube.robot_id, [math.inf])
        t_switch = s[tube.approvals_seen] if tube.approvals_seen < len(s) else math.inf
        t_end = t_run_end if not math.isfinite(t_switch) else min(
            t_run_end, math.floor(t_switch / dt + 1e-9) * dt)
        t_begin = float(tube.t0[0])
        lo = int(np.searchsorted(ts, t_begin - TOLERANCE_M, side="left"))
        hi = int(np.searchsorted(ts, t_end + TOLERANCE_M, side="right"))
        if hi <= lo:
            continue
        res.window_s = max(0.0, t_end - t_begin)
        t = ts[lo:hi]
        pts = pts_all[lo:hi]
        best = np.full(len(t), -np.inf)
        covered = np.zeros(len(t), dtype=bool)
        for k in range(len(tube.t0)):
            mask = (t >= tube.t0[k] - TOLERANCE_M) & (t <= tube.t1[k] + TOLERANCE_M)
            if not mask.any():
                continue
            m = body_margins(pts[mask], tube.radius, tube.centers[k], tube.generators[k].T)
            idx = np.flatnonzero(mask)
            best[idx] = np.maximum(best[idx], m)
            covered[idx] = True
        if not covered.any():
            continue
        b = best[covered]
        res.checks = int(covered.sum())
        res.violations = int((b < -TOLERANCE_M).sum())
        res.worst_margin_m = float(b.min())
    return out


def summarise_committed(rows: Sequence[Mapping[str, Any]], *, verifications: int = 0, mates_given: int = 0,
                        mates_not_given: int = 0, shrink_mates: float = 0.0) -> dict[str, Any]:
    """Totals of `committed_soundness` rows (dicts of `MateResult.to_dict`)."""
    checked = [r for r in rows if r["checks"]]
    worst = [r["worst_margin_m"] for r in checked if r["worst_margin_m"] is not None]
    bad = sorted((r for r in rows if r["violations"]), key=lambda r: r["worst_margin_m"])
    return {
        "tubes": len(rows),
        "tubes_checked": len(checked),
        "tubes_violating": sum(1 for r in rows if r["violations"]),
        "checks": sum(int(r["checks"]) for r in rows),
        "violations": sum(int(r["violations"]) for r in rows),
        "worst_margin_m": min(worst) if worst else None,
        "seconds_checked": float(sum(float(r["window_s"]) for r in checked)),
        "verifications": verifications,
        "mates_given": mates_given,
        "mates_not_given": mates_not_given,
        "worst_tubes": [dict(r) for r in bad[:10]],
        "shrink_mates": shrink_mates,
    }
