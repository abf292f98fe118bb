"""Benchmark of one reach-gate cycle (``reachgate bench reach``).

Two paths, side by side in one JSON object:

* ``p50_ms`` / ``p99_ms``: the reach SERVICE's work for one synced packet
  (``ReachService.on_packet`` on scenes from the geometry gate, robots verified one
  after another with per-robot O⁺, dynamic obstacles re-inflated per cycle; see
  :mod:`services.reach.bench`), ``--scene static|dynamic``.  This is what a cycle costs.
* ``kernel_p50_ms`` / ``kernel_p99_ms``: the engine kernel alone, below.

Kernel: one cycle = the committed tubes of all R robots (their last commands, input
intervals widened to cover stopping early) + the gate for all R robots
(9 arcs × 15 steps each, η_obs against K random convex obstacles, η_cor
against a non-convex corridor with a hole, η_int pairwise against every other
robot's committed tube), evaluated as one vectorised batch
(:func:`~shared.reach.gate.verify_cycle`).  Scenes are compiled once, outside
the timed region, as the reach service does per scene.

``lp_reference_ratio``: time of one zonotope–zonotope intersection test by the
LP method (min t s.t. [G1 −G2]ξ = c2 − c1, ‖ξ‖∞ ≤ t; intersect iff t ≤ 1;
``scipy.optimize.linprog``/HiGHS), one call per pair, divided by the time of one
call of this engine's test (:func:`~shared.reach.predicates.sets_intersect_sets`)
on one pair: like with like, both per call (``lp_reference_basis``).  The engine's
amortised time per pair in one batched call is ``engine_us_per_test_batched``
(the LP has no batched form).  Wall-clock via ``time.perf_counter``.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog
from shapely.geometry import MultiPoint, Polygon, box

from .footprint import Disc, Rectangle
from .gate import ReachConfig, RobotReachSpec, verify_cycle
from .predicates import compile_corridor, compile_obstacles, sets_intersect_sets

__all__ = ["bench_main", "lp_intersects", "run_bench"]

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


def _scene(
    rng: np.random.Generator, n_obstacles: int, size: float
) -> tuple[list[Polygon], Polygon]:
    obstacles = []
    for _ in range(n_obstacles):
        center = rng.uniform(1.0, size - 1.0, size=2)
        pts = center + rng.uniform(-0.4, 0.4, size=(8, 2))
        hull = MultiPoint([tuple(p) for p in pts]).convex_hull
        obstacles.append(hull if isinstance(hull, Polygon) else box(*center, *(center + 0.2)))
    outer = Polygon(
        [
            (0, 0),
            (size, 0),
            (size, size),
            (0.6 * size, size),
            (0.6 * size, 0.6 * size),
            (0, 0.6 * size),
        ]
    )
    corridor = outer.difference(box(0.3 * size, 0.2 * size, 0.35 * size, 0.3 * size))
    return obstacles, corridor


def _specs(n: int) -> list[RobotReachSpec]:
    specs = []
    for i in range(n):
        fp = Disc(0.3) if i % 2 == 0 else Rectangle(0.9, 0.5, heading_aware=True)
        specs.append(
            RobotReachSpec(
                robot_id=f"robot{i}",
                footprint=fp,
                v_max=1.0,
                omega_max=1.2,
                v_cruise=0.6,
                dv=0.05,
                domega=0.1,
                x_radius=(0.05, 0.05, 0.03),
            )
        )
    return specs


def run_bench(
    robots: int, obstacles: int, repeats: int, seed: int = 0, lp_pairs: int = 200
) -> dict[str, Any]:
    """Time ``repeats`` gate cycles; returns the JSON-able summary."""
    rng = np.random.default_rng(seed)
    size = 12.0
    obs_polys, corridor_poly = _scene(rng, obstacles, size)
    obs = compile_obstacles(obs_polys)
    cor = compile_corridor(corridor_poly)
    cfg = ReachConfig()
    specs = _specs(robots)
    states = [
        np.array(
            [rng.uniform(1, 0.55 * size), rng.uniform(1, 0.55 * size), rng.uniform(-np.pi, np.pi)]
        )
        for _ in range(robots)
    ]
    goals = [rng.uniform(1, 0.55 * size, size=2) for _ in range(robots)]
    last_cmds = [np.array([0.5, rng.uniform(-0.5, 0.5)]) for _ in range(robots)]
    modes = ["PROCEED" if i % 2 == 0 else "AVOID_AND_PROCEED" for i in range(robots)]

    robots_in = list(zip(states, specs, modes, goals, last_cmds, strict=True))

    def cycle() -> Any:
        return verify_cycle(robots_in, obs, cor, cfg)[0]

    for _ in range(min(20, repeats)):
        results = cycle()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        results = cycle()
        times.append(time.perf_counter() - t)
    ms = np.array(times) * 1e3

    # LP reference on pairs of real step sets
    tubes = [r.candidate_tubes for r in results if r.candidate_tubes is not None]
    pc = np.concatenate([t.pos_centers.reshape(-1, 2) for t in tubes])
    width = max(t.pos_generators.shape[-1] for t in tubes)
    pG = np.concatenate(
        [
            np.pad(
                t.pos_generators, [(0, 0)] * 3 + [(0, width - t.pos_generators.shape[-1])]
            ).reshape(-1, 2, width)
            for t in tubes
        ]
    )
    i = rng.integers(0, pc.shape[0], size=lp_pairs)
    j = rng.integers(0, pc.shape[0], size=lp_pairs)
    # move half of the second sets next to the first so both outcomes occur
    shift = np.where(rng.uniform(size=(lp_pairs, 1)) < 0.5, 0.0, 1.0)
    c2 = pc[j] * shift + (pc[i] + rng.normal(scale=0.4, size=(lp_pairs, 2))) * (1.0 - shift)
    t = time.perf_counter()
    lp = np.array([lp_intersects(pc[i[k]], pG[i[k]], c2[k], pG[j[k]]) for k in range(lp_pairs)])
    lp_time = (time.perf_counter() - t) / lp_pairs
    reps = 50
    t = time.perf_counter()
    for _ in range(reps):
        ours = sets_intersect_sets(pc[i], pG[i], c2, pG[j])
    batched_time = (time.perf_counter() - t) / (reps * lp_pairs)
    t = time.perf_counter()
    single = np.array([bool(sets_intersect_sets(pc[i[k]][None], pG[i[k]][None], c2[k][None], pG[j[k]][None])[0])
                       for k in range(lp_pairs)])
    call_time = (time.perf_counter() - t) / lp_pairs
    return {
        "robots": robots,
        "obstacles": obstacles,
        "repeats": repeats,
        "kernel_p50_ms": round(float(np.percentile(ms, 50)), 4),
        "kernel_p99_ms": round(float(np.percentile(ms, 99)), 4),
        "lp_reference_ratio": round(float(lp_time / call_time), 1),
        "lp_reference_basis": "per_call: one linprog call vs one sets_intersect_sets call, one pair each",
        "lp_us_per_test": round(lp_time * 1e6, 2),
        "engine_us_per_test": round(call_time * 1e6, 3),
        "engine_us_per_test_batched": round(batched_time * 1e6, 4),
        "lp_agreement": float(np.mean(lp == ours)),
        "lp_agreement_per_call": float(np.mean(lp == single)),
        "decisions": [r.decision for r in results],
    }


def bench_main(argv: list[str]) -> int:
    """``reachgate bench reach --robots R --obstacles K [--repeats N] [--json]``."""
    parser = argparse.ArgumentParser(
        prog="reachgate bench", description="Benchmark one reach-gate cycle."
    )
    parser.add_argument("target", choices=["reach"], help="what to benchmark")
    parser.add_argument("--robots", type=int, default=2, help="number of robots R (>= 1)")
    parser.add_argument(
        "--obstacles", type=int, default=10, help="number of random convex obstacles K (>= 0)"
    )
    parser.add_argument("--repeats", type=int, default=200, help="timed cycles (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--scene", choices=["static", "dynamic"], default="static",
                        help="service path: furniture only, or with a pedestrian (re-inflated every cycle)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.robots < 1:
        parser.error("argument --robots: expected an integer >= 1")
    if args.obstacles < 0:
        parser.error("argument --obstacles: expected an integer >= 0")
    if args.repeats < 1:
        parser.error("argument --repeats: expected an integer >= 1")
    from services.reach.bench import service_bench

    svc = service_bench(args.robots, repeats=args.repeats, dynamic=args.scene == "dynamic")
    out = {"robots": args.robots, "scene": args.scene,
           "p50_ms": round(svc["p50_ms"], 4), "p99_ms": round(svc["p99_ms"], 4),
           "cpu_p50_ms": round(svc["cpu_p50_ms"], 4), "new_scene_p50_ms": round(svc["new_scene_p50_ms"], 4),
           "service_obstacles": svc["obstacles"], "service_decisions": svc["decisions"]}
    out |= run_bench(args.robots, args.obstacles, args.repeats, seed=args.seed)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{'robots':<22}{out['robots']}")
        print(f"{'scene (service)':<22}{out['scene']} ({out['service_obstacles']} obstacles)")
        print(f"{'repeats':<22}{out['repeats']}")
        print(f"{'service p50 [ms]':<22}{out['p50_ms']:.3f}")
        print(f"{'service p99 [ms]':<22}{out['p99_ms']:.3f}")
        print(f"{'service CPU p50 [ms]':<22}{out['cpu_p50_ms']:.3f}")
        print(f"{'new scene p50 [ms]':<22}{out['new_scene_p50_ms']:.3f}")
        print(f"{'kernel obstacles':<22}{out['obstacles']}")
        print(f"{'kernel p50 [ms]':<22}{out['kernel_p50_ms']:.3f}")
        print(f"{'kernel p99 [ms]':<22}{out['kernel_p99_ms']:.3f}")
        print(f"{'LP test [us]':<22}{out['lp_us_per_test']:.2f}")
        print(f"{'engine test [us]':<22}{out['engine_us_per_test']:.4f}")
        print(f"{'lp_reference_ratio':<22}{out['lp_reference_ratio']:.1f}")
        print(f"{'LP agreement':<22}{out['lp_agreement']:.3f}")
    return 0
