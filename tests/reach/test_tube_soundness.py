"""Soundness of the tubes for the continuous-time system (DESIGN.md, "Reachability").

Trajectories are integrated exactly for piecewise-constant signals (50
substeps per step): random, bang-bang (vertex signals switching every
substep), constant vertices and slowly switching vertices, from initial
states on the boundary of the initial box.  Every sampled state for
t ∈ [kΔt, (k+1)Δt] must lie in step k's 3-D set, and every footprint point in
step k's 2-D set.  An optimiser then tries to push the support beyond the
set's support function.
"""

from __future__ import annotations

import numpy as np
import pytest
from _sim import boundary_initial, random_signals, simulate
from scipy.optimize import minimize

from shared.reach import (
    Disc,
    Rectangle,
    Zonotope,
    contains_points,
    reach_tube,
    support,
    unicycle_sets,
)

DT = 0.1
N = 15
SUB = 50
W = np.array([0.06, 0.05, 0.08])

SCENARIOS = {
    "straight": (np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.1, 0.1])),
    "left_arc": (np.array([1.0, -2.0, 0.7]), np.array([0.8, 0.9]), np.array([0.05, 0.2])),
    "tight_right_reverse": (
        np.array([0.0, 0.0, 3.0]),
        np.array([-0.6, -1.5]),
        np.array([0.1, 0.1]),
    ),
    "hold": (np.array([2.0, 1.0, np.pi / 2]), np.array([0.0, 0.0]), np.array([0.05, 0.1])),
    "spin_in_place": (
        np.array([0.0, 0.0, -np.pi / 2]),
        np.array([0.0, 1.2]),
        np.array([0.02, 0.3]),
    ),
    "fast_wide_uncertainty": (
        np.array([-1.0, 0.0, np.pi]),
        np.array([1.5, 0.3]),
        np.array([0.3, 0.5]),
    ),
}
XR = np.array([0.05, 0.04, 0.1])


def _trajectories(
    rng: np.random.Generator, x0: np.ndarray, u: np.ndarray, du: np.ndarray, per_mode: int
):
    out = []
    for mode in ("uniform", "bang", "const", "slow"):
        q0 = boundary_initial(rng, per_mode, x0, XR)
        v, om, w = random_signals(rng, per_mode, N * SUB, u, du, W, mode)
        out.append(simulate(q0, v, om, w, DT / SUB))
    return np.concatenate(out)  # (T, N*SUB + 1, 3)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_sampled_states_never_escape_the_3d_time_interval_sets(
    name: str, rng: np.random.Generator
) -> None:
    x0, u, du = SCENARIOS[name]
    traj = _trajectories(rng, x0, u, du, per_mode=60)
    tube = reach_tube(x0, u, x_radius=XR, du=du, disturbance=W, dt=DT, steps=N, max_order=20)
    checked = 0
    for k in range(N):
        pts = traj[:, k * SUB : (k + 1) * SUB + 1].reshape(-1, 3)
        z = Zonotope(tube.centers[0, k], tube.generators[0, k])
        inside = contains_points(z, pts, tol=1e-12)
        assert inside.all(), f"{(~inside).sum()} states escape step {k}"
        checked += pts.shape[0]
    assert checked >= 10_000


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_sampled_states_never_escape_the_point_sets(name: str, rng: np.random.Generator) -> None:
    x0, u, du = SCENARIOS[name]
    traj = _trajectories(rng, x0, u, du, per_mode=100)
    sets = unicycle_sets(x0, u[None], du[None], XR, W, DT, N, point_sets=True)
    for k in range(N + 1):
        z = Zonotope(sets.point_c[0, k], sets.point_G[0, k])
        assert contains_points(z, traj[:, k * SUB], tol=1e-12).all(), f"escape at t_{k}"


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.parametrize(
    "footprint",
    [
        None,
        Disc(0.3),
        Rectangle(0.8, 0.4, heading_aware=True),
        Rectangle(0.8, 0.4, heading_aware=False),
    ],
)
def test_footprint_points_never_escape_the_2d_sets(
    name: str, footprint, rng: np.random.Generator
) -> None:
    x0, u, du = SCENARIOS[name]
    traj = _trajectories(rng, x0, u, du, per_mode=150)
    tube = reach_tube(x0, u, x_radius=XR, du=du, disturbance=W, dt=DT, steps=N, footprint=footprint)
    if footprint is None:
        body = np.zeros((1, 2))
    elif isinstance(footprint, Disc):
        a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        body = footprint.radius * np.stack([np.cos(a), np.sin(a)], axis=-1)
    else:
        hl, hw = footprint.length / 2, footprint.width / 2
        body = np.array([[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw], [hl, 0.0], [0.0, hw]])
    total = 0
    for k in range(N):
        q = traj[:, k * SUB : (k + 1) * SUB + 1 : 5].reshape(-1, 3)
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (P, 2, 2)
        pts = (q[:, None, :2] + np.einsum("pij,bj->pbi", R, body)).reshape(-1, 2)
        z = Zonotope(tube.pos_centers[0, k], tube.pos_generators[0, k])
        inside = contains_points(z, pts, tol=1e-12)
        assert inside.all(), f"{(~inside).sum()} footprint points escape step {k}"
        total += pts.shape[0]
    assert total >= 10_000


def test_batched_candidates_match_single_candidate_tubes() -> None:
    x0 = np.array([0.3, -0.2, 0.4])
    u = np.array([[0.5, 0.2], [1.0, -0.7], [0.0, 0.0]])
    batch = reach_tube(x0, u, x_radius=XR, du=[0.1, 0.1], dt=DT, steps=N, footprint=Disc(0.2))
    for i in range(3):
        one = reach_tube(x0, u[i], x_radius=XR, du=[0.1, 0.1], dt=DT, steps=N, footprint=Disc(0.2))
        assert np.allclose(batch.pos_centers[i], one.pos_centers[0])
        assert np.allclose(batch.pos_generators[i], one.pos_generators[0])


def _flow(
    params: np.ndarray, x0: np.ndarray, u: np.ndarray, du: np.ndarray, k: int, pieces: int
) -> np.ndarray:
    """States (P, 3) at time (k + τ)Δt for parameter rows (P, 4 + 5·pieces) in [-1, 1].

    Row layout: initial offsets (3, times XR), τ (mapped to [0, 1]), then
    piecewise-constant values of v, ω, w_x, w_y, w_θ (each ``pieces`` long).
    """
    s0 = params[:, :3]
    tau = params[:, 3]
    sig = params[:, 4:].reshape(-1, 5, pieces)
    q = x0 + XR * s0
    h = (k + (tau + 1.0) / 2.0) * DT / pieces
    for j in range(pieces):
        v = u[0] + du[0] * sig[:, 0, j]
        om = u[1] + du[1] * sig[:, 1, j] + W[2] * sig[:, 4, j]
        thm = q[:, 2] + 0.5 * om * h
        chord = v * h * np.sinc(om * h / (2 * np.pi))
        q = q + np.stack(
            [
                chord * np.cos(thm) + W[0] * sig[:, 2, j] * h,
                chord * np.sin(thm) + W[1] * sig[:, 3, j] * h,
                om * h,
            ],
            axis=-1,
        )
    return q


def _maximise_support(d, x0, u, du, k, pieces, p0):
    """L-BFGS-B on -dᵀq with a batched forward-difference gradient."""
    eps = 1e-7

    def fun(p: np.ndarray) -> tuple[float, np.ndarray]:
        P = np.vstack([p, p + eps * np.eye(p.size)])
        P[1:] = np.clip(P[1:], -1.0, 1.0)
        vals = -(_flow(P, x0, u, du, k, pieces) @ d)
        step = np.diag(P[1:] - p)
        grad = (vals[1:] - vals[0]) / np.where(step != 0, step, 1.0)
        return float(vals[0]), grad

    res = minimize(
        fun,
        p0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(-1.0, 1.0)] * p0.size,
        options={"maxiter": 200},
    )
    return -float(res.fun)


@pytest.mark.parametrize(
    "name", ["left_arc", "fast_wide_uncertainty", "tight_right_reverse", "spin_in_place"]
)
def test_optimiser_cannot_push_the_state_beyond_the_support_function(
    name: str, rng: np.random.Generator
) -> None:
    x0, u, du = SCENARIOS[name]
    tube = reach_tube(x0, u, x_radius=XR, du=du, disturbance=W, dt=DT, steps=N, max_order=None)
    for k in (0, 5, 14):
        pieces = 2 * (k + 1)
        z = Zonotope(tube.centers[0, k], tube.generators[0, k])
        for _ in range(4):
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            h = float(support(z, d))
            p0 = rng.uniform(-1, 1, size=4 + 5 * pieces)
            best = _maximise_support(d, x0, u, du, k, pieces, p0)
            assert best <= h + 1e-9, f"step {k}: optimiser reached {best} > support {h}"
