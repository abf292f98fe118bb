"""Exact simulation of the uncertain unicycle under piecewise-constant signals (test helper)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def simulate(
    q0: FloatArray,
    v: FloatArray,
    om: FloatArray,
    w: FloatArray,
    h: float,
) -> FloatArray:
    """Integrate exactly with inputs constant on each substep of length h.

    q0 (T, 3); v, om (T, K); w (T, K, 3).  Returns states (T, K + 1, 3) at
    substep boundaries.  With constant rates the heading is affine and the
    position increment is v·h·sinc(Ωh/2)·e(θ + Ωh/2) + w_p·h (exact).
    """
    T, K = v.shape
    out = np.empty((T, K + 1, 3))
    out[:, 0] = q0
    q = q0.copy()
    for j in range(K):
        Om = om[:, j] + w[:, j, 2]
        thm = q[:, 2] + 0.5 * Om * h
        chord = v[:, j] * h * np.sinc(Om * h / (2.0 * np.pi))
        q = q + np.stack(
            [chord * np.cos(thm) + w[:, j, 0] * h, chord * np.sin(thm) + w[:, j, 1] * h, Om * h],
            axis=-1,
        )
        out[:, j + 1] = q
    return out


def random_signals(
    rng: np.random.Generator,
    T: int,
    K: int,
    u: FloatArray,
    du: FloatArray,
    W: FloatArray,
    mode: str,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Signals within the bounds: 'uniform', 'bang' (vertices, switching each substep) or 'const' vertices."""
    if mode == "uniform":
        s = rng.uniform(-1, 1, size=(T, K, 5))
    elif mode == "bang":
        s = rng.choice([-1.0, 1.0], size=(T, K, 5))
    elif mode == "const":
        s = np.repeat(rng.choice([-1.0, 1.0], size=(T, 1, 5)), K, axis=1)
    elif mode == "slow":
        # vertex signals switching rarely: piecewise constant over blocks of 25 substeps
        blocks = -(-K // 25)
        s = np.repeat(rng.choice([-1.0, 1.0], size=(T, blocks, 5)), 25, axis=1)[:, :K]
    else:
        raise ValueError(mode)
    v = u[0] + du[0] * s[..., 0]
    om = u[1] + du[1] * s[..., 1]
    w = W * s[..., 2:5]
    return v, om, w


def boundary_initial(
    rng: np.random.Generator, T: int, x0: FloatArray, xr: FloatArray
) -> FloatArray:
    """Initial states on the boundary of the box x0 ± xr (half vertices, half random faces)."""
    s = rng.uniform(-1, 1, size=(T, 3))
    face = rng.integers(0, 3, size=T)
    s[np.arange(T), face] = rng.choice([-1.0, 1.0], size=T)
    half = T // 2
    s[:half] = rng.choice([-1.0, 1.0], size=(half, 3))
    return np.asarray(x0 + xr * s, dtype=np.float64)
