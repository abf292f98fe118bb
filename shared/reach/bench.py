"""The LP reference of the engine's set-intersection test (``reachgate bench reach``).

The benchmark itself times the reach service (:mod:`services.reach.bench`); this module
gives it the like-with-like comparison: one zonotope–zonotope intersection test by the
LP method (min t s.t. [G1 −G2]ξ = c2 − c1, ‖ξ‖∞ ≤ t; intersect iff t ≤ 1;
``scipy.optimize.linprog``/HiGHS), one call per pair, divided by the time of one call
of this engine's test (:func:`~shared.reach.predicates.sets_intersect_sets`) on one
pair: both per call (``lp_reference_basis``). The engine's amortised time per pair in
one batched call is ``engine_us_per_test_batched`` (the LP has no batched form). The
pairs are step sets of real tubes (the service's candidate tubes). Wall-clock via
``time.perf_counter``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from .predicates import sets_intersect_sets
from .tube import Tube

__all__ = ["lp_intersects", "lp_reference"]

FloatArray = NDArray[np.float64]


def lp_intersects(c1: FloatArray, G1: FloatArray, c2: FloatArray, G2: FloatArray) -> bool:
    """Reference LP test: Z1 ∩ Z2 ≠ ∅ iff min ‖ξ‖∞ s.t. [G1, −G2]ξ = c2 − c1 is ≤ 1."""
    M = np.concatenate([G1, -G2], axis=1)
    m = M.shape[1]
    # variables (ξ, t): minimise t, −t ≤ ξ_i ≤ t
    cost = np.zeros(m + 1)
    cost[-1] = 1.0
    eye = np.eye(m)
    A_ub = np.block([[eye, -np.ones((m, 1))], [-eye, -np.ones((m, 1))]])
    b_ub = np.zeros(2 * m)
    A_eq = np.concatenate([M, np.zeros((M.shape[0], 1))], axis=1)
    res = linprog(
        cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=c2 - c1, bounds=(None, None), method="highs"
    )
    return bool(res.status == 0 and res.fun <= 1.0 + 1e-9)


def lp_reference(tubes: Sequence[Tube], *, pairs: int = 200, seed: int = 0) -> dict[str, Any]:
    """Time the LP test against the engine's on `pairs` pairs of step sets of `tubes`."""
    rng = np.random.default_rng(seed)
    pc = np.concatenate([t.pos_centers.reshape(-1, 2) for t in tubes])
    width = max(t.pos_generators.shape[-1] for t in tubes)
    pG = np.concatenate([
        np.pad(t.pos_generators, [(0, 0)] * 3 + [(0, width - t.pos_generators.shape[-1])]).reshape(-1, 2, width)
        for t in tubes
    ])
    i = rng.integers(0, pc.shape[0], size=pairs)
    j = rng.integers(0, pc.shape[0], size=pairs)
    # move half of the second sets next to the first so both outcomes occur
    shift = np.where(rng.uniform(size=(pairs, 1)) < 0.5, 0.0, 1.0)
    c2 = pc[j] * shift + (pc[i] + rng.normal(scale=0.4, size=(pairs, 2))) * (1.0 - shift)
    t = time.perf_counter()
    lp = np.array([lp_intersects(pc[i[k]], pG[i[k]], c2[k], pG[j[k]]) for k in range(pairs)])
    lp_time = (time.perf_counter() - t) / pairs
    reps = 50
    t = time.perf_counter()
    for _ in range(reps):
        ours = sets_intersect_sets(pc[i], pG[i], c2, pG[j])
    batched_time = (time.perf_counter() - t) / (reps * pairs)
    t = time.perf_counter()
    single = np.array([bool(sets_intersect_sets(pc[i[k]][None], pG[i[k]][None], c2[k][None], pG[j[k]][None])[0])
                       for k in range(pairs)])
    call_time = (time.perf_counter() - t) / pairs
    return {
        "lp_reference_ratio": round(float(lp_time / call_time), 1),
        "lp_reference_basis": "per_call: one linprog call vs one sets_intersect_sets call, one pair each",
        "lp_us_per_test": round(lp_time * 1e6, 2),
        "engine_us_per_test": round(call_time * 1e6, 3),
        "engine_us_per_test_batched": round(batched_time * 1e6, 4),
        "lp_agreement": float(np.mean(lp == ours)),
        "lp_agreement_per_call": float(np.mean(lp == single)),
    }
