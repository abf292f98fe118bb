"""Oracles for the kernels' fast paths: the formulas as first written, one numpy call per
term (before the per-call overhead was cut), and checks that the kernels the gate runs
give bit-identical sets on random inputs. A divergence of a fast path fails here."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from shared.reach.interval import Interval, sup_abs_cos_sin
from shared.reach.unicycle import FP_PAD, UnicycleSets, per_step_inputs

FloatArray = NDArray[np.float64]


def reference_unicycle_sets(
    x0: FloatArray,
    u: FloatArray,
    du: FloatArray,
    x_radius: FloatArray,
    disturbance: FloatArray,
    dt: float,
    steps: int,
    *,
    point_sets: bool = True,
) -> UnicycleSets:
    """Kernel (no validation): closed-form sound sets, see the module docstring.

    Shapes: x0 (3,) or (B, 3); u (B, 2) nominal (v̄, ω̄) held over the horizon or
    (B, N, 2) one input interval centre per step; du (B, 2) or (B, N, 2) half-widths
    (δv, δω) >= 0; x_radius (3,) or (B, 3); disturbance (3,) or (B, 3) rates W.
    """
    u, du = per_step_inputs(u, du, int(steps))
    B = u.shape[0]
    N = int(steps)
    x0 = np.broadcast_to(np.asarray(x0, np.float64), (B, 3))
    xr = np.broadcast_to(np.asarray(x_radius, np.float64), (B, 3))
    W = np.broadcast_to(np.asarray(disturbance, np.float64), (B, 3))

    # Per-step inputs (B, N): step k's signals lie in [v̄_k ± δv_k] × [ω̄_k ± δω_k]. The
    # one-step derivation above is local to the step, so it holds with the step's own
    # interval; only the centre heading and the θ-radius accumulate across steps.
    v = u[..., 0]
    w = u[..., 1]
    dv = du[..., 0]
    eps = du[..., 1] + W[:, 2:3]
    wdt = w * dt
    zeros1 = np.zeros((B, 1))
    th_all = x0[:, 2:3] + np.concatenate([zeros1, np.cumsum(wdt, axis=1)], axis=1)  # θ̂_0..θ̂_N
    th = th_all[:, :N]  # θ̂_k, (B, N)
    # ρ_k = Σ_{i<=k} τ_i: θ-radius of R_k including the floating-point pads
    tau = np.concatenate([xr[:, 2:3], eps * dt + FP_PAD], axis=1)  # (B, N+1)
    rho = np.cumsum(tau, axis=1)[:, :N]
    lo = th - rho + np.minimum(wdt, 0.0) - eps * dt
    hi = th + rho + np.maximum(wdt, 0.0) + eps * dt
    Csup, Ssup = sup_abs_cos_sin(Interval(lo, hi))
    # sup|e_i'| per axis (x: |sin|, y: |cos|) and sup|e_i| = sup|e_i''| (x: |cos|, y: |sin|)
    Jsup = np.stack([Ssup, Csup], axis=-1)  # (B, N, 2)
    Esup = np.stack([Csup, Ssup], axis=-1)

    thm = th + 0.5 * wdt
    em = np.stack([np.cos(thm), np.sin(thm)], axis=-1)  # e(θ_m), (B, N, 2)
    chord = v * dt * np.sinc(wdt / (2.0 * np.pi))  # |a| / e(θ_m) scaling, (B, N)
    a = chord[..., None] * em  # (B, N, 2)
    b = np.stack([-a[..., 1], a[..., 0]], axis=-1)

    absv = np.abs(v)[..., None]
    eps3 = eps[..., None]
    dv3 = dv[..., None]
    rho3 = rho[..., None]
    absw = np.abs(w)[..., None]
    rem = (
        absv * eps3 * (0.5 * dt * dt) * Jsup  # T3
        + absv
        * Esup
        * 0.5
        * (rho3 * rho3 * dt + rho3 * eps3 * dt * dt + eps3 * eps3 * dt**3 / 3.0)  # T4
        + dv3 * absw * (0.25 * dt * dt) * Jsup  # T6
        + dv3 * Jsup * (rho3 * dt + 0.5 * eps3 * dt * dt)  # T7
        + W[:, None, :2] * dt  # T8
        + FP_PAD
    )  # β_k position radii, (B, N, 2)
    interp = (np.abs(v * w)[..., None] * (dt * dt / 8.0)) * (Jsup + rho3 * Esup)
    speed = (dv * dt)[..., None] * em  # (B, N, 2)

    # cumulative quantities at k = 0..N
    zeros2 = np.zeros((B, 1, 2))
    pos_c = x0[:, None, :2] + np.concatenate([zeros2, np.cumsum(a, axis=1)], axis=1)  # (B, N+1, 2)
    S = np.concatenate([zeros2, np.cumsum(b, axis=1)], axis=1)  # S_k, (B, N+1, 2)
    XY = xr[:, None, :2] + np.concatenate([zeros2, np.cumsum(rem, axis=1)], axis=1)  # (B, N+1, 2)

    ki = np.arange(N + 1)
    if point_sets:
        pc, pG = _point_sets(B, N, XY, speed, S, tau, pos_c, th_all, ki)
    else:
        pc, pG = np.zeros((B, 0, 3)), np.zeros((B, 0, 3, 0))

    # ---- time-interval sets I_0..I_{N-1} -------------------------------------
    g = np.concatenate([a, wdt[:, :, None]], axis=-1)  # (B, N, 3)
    ic = np.concatenate([pos_c[:, :N], th_all[:, :N, None]], axis=-1) + 0.5 * g
    iG = np.zeros((B, N, 3, 2 * N + 5))
    iG[:, :, 0, 0] = XY[:, :N, 0] + rem[..., 0] + interp[..., 0]
    iG[:, :, 1, 1] = XY[:, :N, 1] + rem[..., 1] + interp[..., 1]
    smask_i, sheared, present = _interval_masks(N)
    iG[:, :, 0:2, 2 : 2 + N] = np.moveaxis(speed[:, None, :, :] * smask_i[None, :, :, None], -1, -2)
    Sk_half = S[:, :N, None, :] + 0.5 * b[:, :, None, :]  # (B, N, 1, 2)
    ishear = (Sk_half - S[:, None, :, :]) * (tau[:, None, :] * sheared[None])[..., None]
    iG[:, :, 0:2, 2 + N : 3 + 2 * N] = np.moveaxis(ishear, -1, -2)
    iG[:, :, 2, 2 + N : 3 + 2 * N] = tau[:, None, :] * present[None]
    iG[:, :, :, 3 + 2 * N] = -0.5 * g
    iG[:, :, 0:2, 4 + 2 * N] = 0.5 * rho3 * b
    return UnicycleSets(point_c=pc, point_G=pG, interval_c=ic, interval_G=iG)


def _interval_masks(N: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Masks (j <= k) (N, N), (i <= k) (N, N+1), (i <= k+1) (N, N+1) of the interval sets."""
    kN = np.arange(N)[:, None]
    ki = np.arange(N + 1)[None, :]
    return (
        (np.arange(N)[None, :] <= kN).astype(np.float64),
        (ki <= kN).astype(np.float64),
        (ki <= kN + 1).astype(np.float64),
    )


def _point_sets(
    B: int,
    N: int,
    XY: FloatArray,
    speed: FloatArray,
    S: FloatArray,
    tau: FloatArray,
    pos_c: FloatArray,
    th_all: FloatArray,
    ki: NDArray[np.int64],
) -> tuple[FloatArray, FloatArray]:
    """Point sets R_0..R_N in closed form (shared/reach/unicycle.py docstring)."""
    speed_mask = (np.arange(N)[None, :] < ki[:, None]).astype(np.float64)  # (N+1, N): j < k
    theta_mask = (ki[None, :] <= ki[:, None]).astype(np.float64)  # (N+1, N+1): i <= k
    pG = np.zeros((B, N + 1, 3, 2 * N + 3))
    pG[:, :, 0, 0] = XY[..., 0]
    pG[:, :, 1, 1] = XY[..., 1]
    pG[:, :, 0:2, 2 : 2 + N] = np.moveaxis(
        speed[:, None, :, :] * speed_mask[None, :, :, None], -1, -2
    )
    tm = tau[:, None, :] * theta_mask[None]  # (B, N+1, N+1)
    shear = (S[:, :, None, :] - S[:, None, :, :]) * tm[..., None]  # (B, k, i, 2)
    pG[:, :, 0:2, 2 + N :] = np.moveaxis(shear, -1, -2)
    pG[:, :, 2, 2 + N :] = tm
    pc = np.concatenate([pos_c, th_all[..., None]], axis=-1)
    return pc, pG


def reference_reduce_girard(c: FloatArray, G: FloatArray, max_generators: int) -> tuple[FloatArray, FloatArray]:
    """zonotope.reduce_girard_batched in numpy, as it was before the compiled loops."""
    n, m = G.shape[-2], G.shape[-1]
    if m <= max_generators:
        return c, G
    keep = max_generators - n
    absG = np.abs(G)
    total = absG.sum(axis=-1)  # (..., n)
    if keep <= 0:
        return c, total[..., :, None] * np.eye(n)
    if n == 2:
        score = np.minimum(absG[..., 0, :], absG[..., 1, :])  # ‖g‖₁ − ‖g‖∞ in 2-D
    else:
        score = absG.sum(axis=-2) - absG.max(axis=-2)
    idx = np.argpartition(-score, keep - 1, axis=-1)[..., :keep]
    kept = np.take_along_axis(G, idx[..., None, :], axis=-1)
    rest = np.maximum(total - np.abs(kept).sum(axis=-1), 0.0) + 1e-12 * total
    return c, np.concatenate([kept, rest[..., :, None] * np.eye(n)], axis=-1)
