"""Decision rule of paper eq. 13 and per-candidate safety certificates.

The rule (most restrictive wins):

* SAFE    iff η_obs ∧ η_cor ∧ η_int
* REPLAN  iff η_obs ∧ ¬η_cor ∧ η_int
* STOP    iff ¬η_obs ∨ ¬η_int

A certificate is plain data (str/int/float/None/tuples) so it serialises to
JSON through :meth:`Certificate.to_dict`.  This module never approves a
candidate whose predicates were not all evaluated and true.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .predicates import PredicateResult

__all__ = [
    "REPLAN",
    "SAFE",
    "STOP",
    "Certificate",
    "Violation",
    "certify",
    "decide",
]

SAFE = "SAFE"
REPLAN = "REPLAN"
STOP = "STOP"


def decide(eta_obs: bool, eta_cor: bool, eta_int: bool) -> str:
    """Paper eq. 13 for one candidate."""
    if not eta_obs or not eta_int:
        return STOP
    if not eta_cor:
        return REPLAN
    return SAFE


@dataclass(frozen=True)
class Violation:
    """The first (earliest) violation of one predicate.

    ``predicate`` is ``"obs"``, ``"cor"`` or ``"int"``; ``obstacle_index`` is
    set for "obs", ``robot_id`` for "int"; times are absolute seconds. ``t1`` is None
    for a set that holds for ever (another robot standing in its final set): contracts
    carry finite numbers only.
    """

    predicate: str
    step: int | None
    t0: float | None
    t1: float | None
    obstacle_index: int | None = None
    robot_id: str | None = None


@dataclass(frozen=True)
class Certificate:
    """Verdict and evidence for one candidate input.

    Attributes:
        verdict: "SAFE", "REPLAN" or "STOP".
        reason: machine-readable reason: "clear", "obstacle_intersection",
            "robot_intersection", "corridor_exit" or "no_corridor".
        eta_obs, eta_cor, eta_int: the predicate values.
        violations: first violation of each failing predicate, most severe first.
        min_clearance: lower bound on the distance to the nearest obstacle in metres (None if not computed).
    """

    verdict: str
    reason: str
    eta_obs: bool
    eta_cor: bool
    eta_int: bool
    violations: tuple[Violation, ...] = ()
    min_clearance: float | None = None

    @property
    def failed_predicate(self) -> str | None:
        """The predicate that decided the verdict ("obs", "int", "cor") or None when SAFE."""
        return self.violations[0].predicate if self.violations else None

    @property
    def step(self) -> int | None:
        """Step of the deciding violation."""
        return self.violations[0].step if self.violations else None

    @property
    def obstacle_index(self) -> int | None:
        """Obstacle index of the deciding violation ("obs")."""
        return self.violations[0].obstacle_index if self.violations else None

    @property
    def robot_id(self) -> str | None:
        """Other robot's id of the deciding violation ("int")."""
        return self.violations[0].robot_id if self.violations else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (plain types only)."""
        # Field by field: dataclasses.asdict deep-copies recursively and was a tenth of
        # the reach service's cycle (9 certificates per robot per cycle).
        return {"verdict": self.verdict, "reason": self.reason, "eta_obs": self.eta_obs, "eta_cor": self.eta_cor,
                "eta_int": self.eta_int, "min_clearance": self.min_clearance,
                "violations": [{"predicate": v.predicate, "step": v.step, "t0": v.t0, "t1": v.t1,
                                "obstacle_index": v.obstacle_index, "robot_id": v.robot_id}
                               for v in self.violations]}


def _violation(pred: str, r: PredicateResult, i: int, *, obstacle: bool = False) -> Violation:
    step = int(r.step[i])
    if step < 0:
        return Violation(pred, None, None, None)
    return Violation(
        predicate=pred,
        step=step,
        t0=float(r.t0[i]),
        t1=float(r.t1[i]) if math.isfinite(float(r.t1[i])) else None,
        obstacle_index=int(r.index[i]) if obstacle else None,
        robot_id=r.robot_id[i] if pred == "int" else None,
    )


def certify(
    obs: PredicateResult,
    cor: PredicateResult | None,
    inter: PredicateResult,
    *,
    no_corridor_reason: str = "no_corridor",
) -> tuple[Certificate, ...]:
    """One certificate per candidate from the three predicate results.

    ``cor=None`` means no corridor is known: η_cor is False (fail closed) with
    reason ``no_corridor_reason``.
    """
    B = int(obs.ok.shape[0])
    cor_ok = np.zeros(B, dtype=np.bool_) if cor is None else cor.ok
    out = []
    for i in range(B):
        o, c, n = bool(obs.ok[i]), bool(cor_ok[i]), bool(inter.ok[i])
        verdict = decide(o, c, n)
        viols: list[Violation] = []
        # order: the violation that decided the verdict first (STOP causes, then corridor)
        stop_viols = []
        if not o:
            stop_viols.append(_violation("obs", obs, i, obstacle=True))
        if not n:
            stop_viols.append(_violation("int", inter, i))
        stop_viols.sort(key=lambda v: (v.step if v.step is not None else 1 << 30, v.predicate))
        viols.extend(stop_viols)
        if not c:
            viols.append(
                Violation("cor", None, None, None) if cor is None else _violation("cor", cor, i)
            )
        if verdict == SAFE:
            reason = "clear"
        elif verdict == REPLAN:
            reason = no_corridor_reason if cor is None else "corridor_exit"
        else:
            reason = (
                "obstacle_intersection" if viols[0].predicate == "obs" else "robot_intersection"
            )
        out.append(Certificate(verdict, reason, o, c, n, tuple(viols)))
    return tuple(out)
