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

import numpy as np
from numpy.typing import NDArray

from ._lazy import lazy_module
from .interval import TRIG_PAD

__all__ = ["FP_PAD", "UnicycleSets", "per_step_inputs", "unicycle_sets"]

FloatArray = NDArray[np.float64]

FP_PAD = 1e-9
"""Absolute pad (m, rad) added to every box radius against rounding."""

# The compiled loops (numba), imported when a tube is first computed.
_kernels = lazy_module(f"{__package__}._kernels")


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

    The gate calls this every cycle on small arrays (B ≈ 10-300, N ≈ 10-40), so it is
    a compiled loop (:func:`shared.reach._kernels.unicycle_sets`): numpy's per-call
    overhead, not arithmetic, was its cost. Every value is the same floating-point
    expression, in the same order, as the formulas written out one by one
    (tests/reach/_oracles.py holds them as the oracle, compared bit for bit).
    """
    N = int(steps)
    u, du = per_step_inputs(u, du, N)
    B = u.shape[0]

    def rows(x: FloatArray) -> FloatArray:  # (3,) or (B, 3) -> (B, 3)
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, np.float64), (B, 3)))

    dt = float(dt)
    pc, pG, ic, iG = _kernels.unicycle_sets(
        rows(x0), np.ascontiguousarray(u), np.ascontiguousarray(du), rows(x_radius), rows(disturbance),
        dt, dt**3, FP_PAD, TRIG_PAD, bool(point_sets))
    return UnicycleSets(point_c=pc, point_G=pG, interval_c=ic, interval_G=iG)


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
