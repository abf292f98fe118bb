r"""Sound reachable sets of the uncertain continuous-time unicycle.

System (DESIGN.md, "Reachability: the system the tubes must contain"), world
frame, metres / radians / seconds, state q = (p_x, p_y, θ):

    ṗ = v(t)·e(θ) + w_p(t),   θ̇ = ω(t) + w_θ(t),   e(θ) = (cos θ, sin θ)

with measurable v(t) ∈ [v̄ − δv, v̄ + δv], ω(t) ∈ [ω̄ − δω, ω̄ + δω],
|w_i(t)| ≤ W_i and q(0) ∈ box(x0, x_radius).  Batch: B candidates, inputs
(B, 2), N steps of Δt.

Method: conservative linearisation (Althoff, Stursberg, Buss 2008, CDC,
"Reachability analysis of nonlinear systems with uncertain parameters using
conservative linearization"), done for the *continuous-time* flow over each
step with a Lagrange remainder bounded by interval arithmetic over the
θ-range of the step; time-interval sets with CORA's ``enclose`` (Girard 2005)
plus a bound on the curvature between samples.

Derivation (one step from R_k = ⟨c, G⟩, local time τ ∈ [0, Δt]):

Write θ̂ = c_θ (center heading), ρ = Σ_j |G_θj| (θ-radius of R_k), ε = δω + W_θ,
θ*(s) = θ̂ + ω̄s (center heading trajectory), δθ₀ = θ_k − θ̂ ∈ [−ρ, ρ],
e_θ(s) = ∫₀ˢ (ω + w_θ − ω̄) ∈ [−εs, εs], Δθ(s) = θ(s) − θ*(s) = δθ₀ + e_θ(s),
|Δθ(s)| ≤ ρ + εs, δ_v(s) = v(s) − v̄ ∈ [−δv, δv], θ_m = θ̂ + ω̄Δt/2 and

    Θ = [θ̂ − ρ + min(0, ω̄Δt) − εΔt,  θ̂ + ρ + max(0, ω̄Δt) + εΔt],

which contains θ(s), θ*(s), θ_m and every point between them for s ∈ [0, Δt].
C = sup_Θ |cos|, S = sup_Θ |sin| (interval cos/sin, :mod:`.interval`);
sup|e_x| = sup|e_x''| = C, sup|e_y| = sup|e_y''| = S, sup|e_x'| = S, sup|e_y'| = C.
Exactly, θ(τ) = θ_k + ω̄τ + e_θ(τ) and, adding and subtracting,

    v e(θ) = v̄ e(θ*) + v̄ J(θ*) Δθ + v̄ r + δ_v e(θ_m) + δ_v [e(θ*) − e(θ_m)] + δ_v [e(θ) − e(θ*)]

with J = e' and r = e(θ) − e(θ*) − J(θ*)Δθ.  Integrating over [0, τ]:

  T1 = v̄∫e(θ*) = a(τ) = v̄ τ sinc(ω̄τ/2) e(θ̂ + ω̄τ/2)                (deterministic)
  T2 = v̄∫J(θ*) · δθ₀ = b(τ) δθ₀,  b = ∂a/∂θ̂ = R₉₀ a(τ)              (linear in the set)
  T3 = v̄∫J(θ*) e_θ:             |T3_i| ≤ |v̄| ε τ²/2 · sup|e_i'|
  T4 = v̄∫r (Taylor, ξ ∈ Θ):    |T4_i| ≤ |v̄| sup|e_i''| · ∫₀^τ ½(ρ + εs)² ds
  T5 = (∫δ_v) e(θ_m) ∈ ⟨0, δv Δt e(θ_m)⟩  for every τ ≤ Δt          (one generator)
  T6: |e_i(θ*(s)) − e_i(θ_m)| ≤ sup|e_i'| |ω̄||s − Δt/2|  ⇒ |T6_i| ≤ δv sup|e_i'| |ω̄| Δt²/4
  T7: mean value theorem        ⇒ |T7_i| ≤ δv sup|e_i'| (ρτ + ετ²/2)
  T8 = ∫w_p ∈ [−W_p τ, W_p τ]

Every bound T3..T8 is non-decreasing in τ, so the box β_k of their values at
τ = Δt (plus the θ term e_θ ∈ [−εΔt, εΔt]) bounds the remainder uniformly on
the whole step.  Hence, with g = (a(Δt), ω̄Δt) and the shear
A = I + (b(Δt), 0) e₃ᵀ,

    R_{k+1} = A R_k ⊕ g ⊕ ⟨0, (δv Δt e(θ_m), 0)⟩ ⊕ box(β_k)               (point set)

For the time-interval set write λ = τ/Δt.  a(0) = 0, |a_i''| ≤ |v̄ω̄| sup|e_i'|,
|b_i''| ≤ |v̄ω̄| sup|e_i''|, so linear interpolation between τ = 0 and Δt errs
by at most M Δt²/8 (M the second-derivative bound): a(τ) = λa(Δt) + O₁,
b(τ)δθ₀ = λb(Δt)δθ₀ + O₂ with |O₁_i| + |O₂_i| ≤ |v̄ω̄| Δt²/8 (sup|e_i'| + ρ sup|e_i''|).
The deterministic-plus-linear part is (1 − λ) q_k + λ (A q_k + g) for the same
q_k = c + Gβ, which lies in enclose(R_k, A R_k + g) (Girard 2005; CORA
``enclose``).  Therefore for every τ ∈ [0, Δt]

    q(t_k + τ) ∈ I_k = enclose(R_k, A R_k + g) ⊕ ⟨0, (δv Δt e(θ_m), 0)⟩ ⊕ box(β_k + interp_k).

Closed form.  Centers evolve deterministically (θ̂_k = θ₀ + kω̄Δt) and the
θ-row of G is never sheared, so θ̂_k, ρ_k = r_θ + kεΔt, Θ_k, a_k, b_k and β_k
are known for all k without iterating; products of shears are shears
(A_j A_i = I + (b_i + b_j) e₃ᵀ, since e₃ᵀb = 0).  So R_k has the generators

    (X_k, 0, 0), (0, Y_k, 0)                       X_k = r_x + Σ_{j<k} β_j,x (boxes of collinear terms add)
    (δv Δt e(θ_m,j), 0)              j < k         speed generators
    ((S_k − S_i) τ_i, τ_i)           i ≤ k         θ generators, S_k = Σ_{j<k} b_j, τ_0 = r_θ, τ_i = εΔt

and I_k is, after merging the collinear (G1−G2)/2 columns of ``enclose``
(they are all multiples of (b_k, 0), total length ρ_k/2), the zonotope with
center c_k + g_k/2 and generators (X_k + β_k,x + interp_k,x) e₁,
(Y_k + β_k,y + interp_k,y) e₂, the speed generators j ≤ k,
((S_k − S_i + b_k/2) τ_i, τ_i) for i ≤ k, (0, 0, εΔt), −g_k/2 and (ρ_k b_k/2, 0).
No reduction is applied during propagation (it would not change the
remainder bounds: Girard reduction keeps centers and interval hulls), so the
sets are as tight as the linearisation allows; callers reduce once.

A floating-point pad of ``FP_PAD`` is added to every box radius.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .interval import TRIG_PAD

__all__ = ["FP_PAD", "UnicycleSets", "per_step_inputs", "unicycle_sets"]

FloatArray = NDArray[np.float64]

FP_PAD = 1e-9
"""Absolute pad (m, rad) added to every box radius against rounding."""


@dataclass(frozen=True, eq=False)
class UnicycleSets:
    """Unreduced 3-D sets of one propagation.

    Attributes:
        point_c: (B, N+1, 3) centers of R_0..R_N (sets at t_k).
        point_G: (B, N+1, 3, 2N+3) generators of R_0..R_N.
        interval_c: (B, N, 3) centers of I_0..I_{N-1} (sets over [t_k, t_{k+1}]).
        interval_G: (B, N, 3, 2N+5) generators of I_k.
    """

    point_c: FloatArray
    point_G: FloatArray
    interval_c: FloatArray
    interval_G: FloatArray


def unicycle_sets(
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

    Arrays are small (B ≈ 10, N ≈ 10) and the gate calls this every cycle, so the cost
    is numpy's per-call overhead: x- and y-quantities share one (B, N, 2) array,
    concatenations are written into preallocated arrays and the interval bounds of
    both ends are evaluated in one call. Every value is the same floating-point
    expression, in the same order, as the formulas written out one by one
    (tests/reach/test_kernel_equivalence.py holds them as the oracle).
    """
    N = int(steps)
    u, du = per_step_inputs(u, du, N)
    B = u.shape[0]
    # (B, 1)- or (1,)-shaped columns: they broadcast against the (B, N) step arrays.
    x0 = np.asarray(x0, np.float64)
    xr = np.asarray(x_radius, np.float64)
    W = np.asarray(disturbance, np.float64)

    # Per-step inputs (B, N): step k's signals lie in [v̄_k ± δv_k] × [ω̄_k ± δω_k]. The
    # one-step derivation above is local to the step, so it holds with the step's own
    # interval; only the centre heading and the θ-radius accumulate across steps.
    v = u[..., 0]
    w = u[..., 1]
    dv = du[..., 0]
    eps = du[..., 1] + W[..., 2:3]
    wdt = w * dt
    eps_dt = eps * dt
    th_all = _prefix_sums(wdt, B, N)  # Σ_{j<k} ω̄_j Δt, k = 0..N
    th_all += x0[..., 2:3]  # θ̂_0..θ̂_N
    th = th_all[:, :N]  # θ̂_k, (B, N)
    # ρ_k = Σ_{i<=k} τ_i: θ-radius of R_k including the floating-point pads
    tau = np.empty((B, N + 1))
    tau[:, :1] = xr[..., 2:3]
    np.add(eps_dt, FP_PAD, out=tau[:, 1:])
    rho = np.cumsum(tau, axis=1)[:, :N]
    bounds = np.empty((2, B, N))  # Θ_k = [lo, hi]
    lo, hi = bounds
    np.subtract(th, rho, out=lo)
    lo += np.minimum(wdt, 0.0)
    lo -= eps_dt
    np.add(th, rho, out=hi)
    hi += np.maximum(wdt, 0.0)
    hi += eps_dt
    # sup|e_i| = sup|e_i''| per axis (x: |cos|, y: |sin|) and sup|e_i'| (x: |sin|, y: |cos|)
    Esup = _sup_abs_cos_sin(bounds)  # (B, N, 2)
    Jsup = Esup[..., ::-1]

    thm = th + 0.5 * wdt
    em = np.empty((B, N, 2))  # e(θ_m)
    np.cos(thm, out=em[..., 0])
    np.sin(thm, out=em[..., 1])
    chord = v * dt * _sinc(wdt / (2.0 * np.pi))  # |a| / e(θ_m) scaling, (B, N)
    a = chord[..., None] * em  # (B, N, 2)
    b = np.empty((B, N, 2))
    np.negative(a[..., 1], out=b[..., 0])
    b[..., 1] = a[..., 0]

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
        + W[..., None, :2] * dt  # T8
        + FP_PAD
    )  # β_k position radii, (B, N, 2)
    interp = (np.abs(v * w)[..., None] * (dt * dt / 8.0)) * (Jsup + rho3 * Esup)
    speed = (dv * dt)[..., None] * em  # (B, N, 2)

    # cumulative quantities at k = 0..N
    pos_c = _prefix_sums(a, B, N)
    pos_c += x0[..., None, :2]  # (B, N+1, 2)
    S = _prefix_sums(b, B, N)  # S_k, (B, N+1, 2)
    XY = _prefix_sums(rem, B, N)
    XY += xr[..., None, :2]  # (B, N+1, 2)

    ki = np.arange(N + 1)
    if point_sets:
        pc, pG = _point_sets(B, N, XY, speed, S, tau, pos_c, th_all, ki)
    else:
        pc, pG = np.zeros((B, 0, 3)), np.zeros((B, 0, 3, 0))

    # ---- time-interval sets I_0..I_{N-1} -------------------------------------
    # g = (a, ω̄Δt) per step; the centre is c_k + g/2.
    ic = np.empty((B, N, 3))
    np.add(pos_c[:, :N], 0.5 * a, out=ic[..., :2])
    np.add(th, 0.5 * wdt, out=ic[..., 2])
    iG = np.zeros((B, N, 3, 2 * N + 5))
    box = XY[:, :N] + rem + interp
    iG[:, :, 0, 0] = box[..., 0]
    iG[:, :, 1, 1] = box[..., 1]
    smask_i, sheared, present = _interval_masks(N)
    # speed generators j <= k: (B, k, axis, j)
    iG[:, :, 0:2, 2 : 2 + N] = speed.transpose(0, 2, 1)[:, None, :, :] * smask_i[None, :, None, :]
    Sk_half = S[:, :N, :, None] + 0.5 * b[:, :, :, None]  # (B, k, axis, 1)
    tau_i = tau[:, None, :] * sheared[None]  # (B, k, i)
    iG[:, :, 0:2, 2 + N : 3 + 2 * N] = (Sk_half - S.transpose(0, 2, 1)[:, None, :, :]) * tau_i[:, :, None, :]
    iG[:, :, 2, 2 + N : 3 + 2 * N] = tau[:, None, :] * present[None]
    iG[:, :, 0:2, 3 + 2 * N] = -0.5 * a
    iG[:, :, 2, 3 + 2 * N] = -0.5 * wdt
    iG[:, :, 0:2, 4 + 2 * N] = 0.5 * rho3 * b
    return UnicycleSets(point_c=pc, point_G=pG, interval_c=ic, interval_G=iG)


def _prefix_sums(x: FloatArray, B: int, N: int) -> FloatArray:
    """(B, N+1, ...) sums Σ_{j<k} x_j along axis 1 for k = 0..N (0 first)."""
    out = np.empty((B, N + 1) + x.shape[2:])
    out[:, 0] = 0.0
    np.cumsum(x, axis=1, out=out[:, 1:])
    return out


def _sinc(x: FloatArray) -> FloatArray:
    """``np.sinc`` (the same operations, without its Python-level dispatch)."""
    y = np.pi * x
    y = np.where(y, y, _EPS)
    return np.sin(y) / y


_EPS = float(np.finfo(np.float64).eps)


def _sup_abs_cos_sin(bounds: FloatArray) -> FloatArray:
    """:func:`.interval.sup_abs_cos_sin` of the intervals ``bounds`` = (lo, hi) (2, B, N),
    as one (B, N, 2) array (sup|cos|, sup|sin|): the same operations on both ends at once."""
    q = bounds / np.pi
    qs = np.empty((2,) + q.shape)  # (cos|sin, lo|hi, B, N): multiples of π, of π/2 + kπ
    qs[0] = q
    np.subtract(q, 0.5, out=qs[1])
    has = np.ceil(qs[:, 0]) <= np.floor(qs[:, 1])
    trig = np.empty(qs.shape)
    np.cos(bounds, out=trig[0])
    np.sin(bounds, out=trig[1])
    np.abs(trig, out=trig)
    ends = np.maximum(trig[:, 0], trig[:, 1])
    ends += TRIG_PAD
    out = np.where(has, 1.0, ends)
    np.minimum(out, 1.0, out=out)
    return out.transpose(1, 2, 0)


def per_step_inputs(u: FloatArray, du: FloatArray, steps: int) -> tuple[FloatArray, FloatArray]:
    """Input centres and half-widths as (B, N, 2): a (B, 2) input is held every step."""
    u = np.asarray(u, np.float64)
    if u.ndim == 2:
        u = np.broadcast_to(u[:, None, :], (u.shape[0], steps, 2))
    B = u.shape[0]
    du = np.asarray(du, np.float64)
    if du.ndim == 1:
        du = np.broadcast_to(du, (B, steps, 2))
    elif du.ndim == 2:
        du = np.broadcast_to(du[:, None, :], (B, steps, 2))
    if du.shape != (B, steps, 2):
        du = np.broadcast_to(du, (B, steps, 2))
    return u, du


@lru_cache(maxsize=16)
def _interval_masks(N: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Masks (j <= k) (N, N), (i <= k) (N, N+1), (i <= k+1) (N, N+1) of the interval sets."""
    kN = np.arange(N)[:, None]
    ki = np.arange(N + 1)[None, :]
    masks = (
        (np.arange(N)[None, :] <= kN).astype(np.float64),
        (ki <= kN).astype(np.float64),
        (ki <= kN + 1).astype(np.float64),
    )
    for m in masks:
        m.setflags(write=False)
    return masks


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
    """Point sets R_0..R_N in closed form (module docstring)."""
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
