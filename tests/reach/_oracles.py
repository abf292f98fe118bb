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


# --------------------------------------------------------------------------
# predicates (shared/reach/predicates.py before its compiled loops)
# --------------------------------------------------------------------------
#
# The numpy versions, verbatim but for one change: numpy's `@` (N @ G, _DIRS @ G,
# d @ _DIRS.T) handed 2-term dot products to OpenBLAS, which fuses multiply-adds on FMA
# CPUs, so its bits depended on the machine. Here, as in the compiled loops, they are
# the plain n_x g_x + n_y g_y (elementwise products, as einsum computed the others): the
# difference is one rounding of a product, ~1e-16 m, far inside TOL = 1e-9.

from shared.reach.predicates import _DIRS, TOL, PredicateResult, StepwiseObstacles, _Segments  # noqa: E402
from shared.reach.tube import Tube  # noqa: E402


def _dot2(N: FloatArray, G: FloatArray) -> FloatArray:
    """N (..., k, 2) times G (..., 2, m) -> (..., k, m), as n_x g_x + n_y g_y."""
    return N[..., :, 0, None] * G[..., None, 0, :] + N[..., :, 1, None] * G[..., None, 1, :]


def reference_set_data(c: FloatArray, G: FloatArray) -> dict[str, FloatArray]:
    n = np.stack([-G[..., 1, :], G[..., 0, :]], axis=-1)
    ln = np.sqrt((n * n).sum(axis=-1, keepdims=True))
    N = np.where(ln > 0, n / np.where(ln > 0, ln, 1.0), 0.0)
    h = np.abs(_dot2(N, G)).sum(axis=-1)
    nz = np.any(N != 0.0, axis=-1)
    rin = np.where(nz, h, np.inf).min(axis=-1, initial=np.inf)
    rin = np.where(np.isfinite(rin), rin, 0.0) * (1.0 - 1e-9)
    absG = np.abs(G)
    return {"c": c, "G": G, "N": N, "h": h, "r": absG.sum(axis=-1),
            "s": np.abs(_dot2(np.broadcast_to(_DIRS, G.shape[:-2] + _DIRS.shape), G)).sum(axis=-1), "rin": rin}


def _rows(sd: dict[str, FloatArray], idx: NDArray[np.int64]) -> dict[str, FloatArray]:
    return {k: v[idx] for k, v in sd.items()}


def reference_segment_hits(sd: dict[str, FloatArray], seg: _Segments) -> tuple[NDArray[np.bool_], NDArray[np.int64],
                                                                               NDArray[np.int64]]:
    P, S = sd["c"].shape[0], seg.mid.shape[0]
    if P == 0 or S == 0:
        e = np.zeros(0, dtype=np.int64)
        return np.zeros(0, dtype=np.bool_), e, e
    slo, shi = sd["c"] - sd["r"] - TOL, sd["c"] + sd["r"] + TOL
    ov = ((slo[:, None, 0] <= seg.hi[None, :, 0]) & (seg.lo[None, :, 0] <= shi[:, None, 0])
          & (slo[:, None, 1] <= seg.hi[None, :, 1]) & (seg.lo[None, :, 1] <= shi[:, None, 1]))
    pi, si = np.nonzero(ov)
    if pi.size == 0:
        return np.zeros(0, dtype=np.bool_), pi, si
    d = seg.mid[si] - sd["c"][pi]
    hv = seg.half[si]
    Np = sd["N"][pi]
    dn = np.einsum("qmk,qk->qm", Np, d)
    hn = np.abs(np.einsum("qmk,qk->qm", Np, hv))
    ok1 = np.all(np.abs(dn) <= sd["h"][pi] + hn + TOL, axis=-1)
    ns = seg.normal[si]
    ds = np.abs((ns * d).sum(axis=-1))
    hs = np.abs(np.einsum("qk,qkm->qm", ns, sd["G"][pi])).sum(axis=-1)
    ok2 = ds <= hs + TOL
    return ok1 & ok2, pi, si


def reference_points_in_rings(p: FloatArray, seg: _Segments) -> NDArray[np.bool_]:
    ay, by = seg.a[None, :, 1], seg.b[None, :, 1]
    ax, bx = seg.a[None, :, 0], seg.b[None, :, 0]
    py, px = p[:, None, 1], p[:, None, 0]
    straddle = (ay > py) != (by > py)
    dy = np.where(straddle, by - ay, 1.0)
    xint = ax + (py - ay) * (bx - ax) / dy
    return straddle & (px < xint)


def _segment_subset(seg: _Segments, keep: NDArray[np.bool_]) -> _Segments:
    return _Segments(mid=seg.mid[keep], half=seg.half[keep], normal=seg.normal[keep], lo=seg.lo[keep],
                     hi=seg.hi[keep], a=seg.a[keep], b=seg.b[keep], owner=seg.owner[keep])


def _tube_set_data(tube: Tube) -> dict[str, FloatArray]:
    B, N = tube.pos_centers.shape[:2]
    return reference_set_data(tube.pos_centers.reshape(B * N, 2), tube.pos_generators.reshape(B * N, 2, -1))


def reference_result(tube: Tube, viol_idx: NDArray[np.int64], ids: list[str] | None = None) -> PredicateResult:
    violated = viol_idx >= 0
    ok = np.asarray(~violated.any(axis=1), dtype=np.bool_)
    step = np.where(ok, -1, np.argmax(violated, axis=1)).astype(np.int64)
    B = violated.shape[0]
    idx = np.where(ok, -1, viol_idx[np.arange(B), np.maximum(step, 0)]).astype(np.int64)
    t0 = np.where(ok, np.nan, tube.t0[np.maximum(step, 0)]) if tube.n_steps else np.full(B, np.nan)
    t1 = np.where(ok, np.nan, tube.t1[np.maximum(step, 0)]) if tube.n_steps else np.full(B, np.nan)
    rid = tuple(None if i < 0 else ids[int(i)] for i in idx) if ids is not None else (None,) * B
    return PredicateResult(ok=ok, violated=violated, step=step, index=idx, t0=t0, t1=t1, robot_id=rid)


def reference_eta_obs(tube: Tube, obstacles) -> PredicateResult:  # type: ignore[no-untyped-def]
    if isinstance(obstacles, StepwiseObstacles):
        n = tube.n_steps
        parts = [(start, reference_eta_obs(tube.steps(slice(start, min(stop, n))), obs))
                 for start, stop, obs in obstacles.bands if start < n]
        B = tube.n_candidates
        step = np.full(B, -1, dtype=np.int64)
        index = np.full(B, -1, dtype=np.int64)
        t0 = np.full(B, np.nan)
        t1 = np.full(B, np.nan)
        for start, r in reversed(parts):
            hit = ~r.ok
            step[hit] = start + r.step[hit]
            index[hit] = r.index[hit]
            t0[hit] = r.t0[hit]
            t1[hit] = r.t1[hit]
        violated = np.concatenate([r.violated for _, r in parts], axis=1)
        return PredicateResult(ok=np.asarray(~violated.any(axis=1), dtype=np.bool_), violated=violated, step=step,
                               index=index, t0=t0, t1=t1, robot_id=(None,) * B)
    B, N = tube.pos_centers.shape[:2]
    P = B * N
    K = obstacles.count
    first = np.full(P, K, dtype=np.int64)
    if K > 0:
        full = _tube_set_data(tube)
        c, r = full["c"], full["r"]
        slo = c[:, None, :] - r[:, None, :] - TOL
        shi = c[:, None, :] + r[:, None, :] + TOL
        ov = np.all((slo <= obstacles.hi[None]) & (obstacles.lo[None] <= shi), axis=-1)
        sets = np.nonzero(ov.any(axis=1))[0]
        if sets.size:
            sd = _rows(full, sets)
            hit, pi, si = reference_segment_hits(sd, obstacles.seg)
            hit_obs = np.zeros((sets.size, K), dtype=np.bool_)
            hit_obs[pi[hit], obstacles.seg.owner[si[hit]]] = True
            cross = reference_points_in_rings(sd["c"], obstacles.seg)
            counts = np.add.reduceat(cross.astype(np.int64), obstacles.seg_start[:-1], axis=1)
            inside = (counts % 2 == 1) & ov[sets]
            bad = hit_obs | inside
            first[sets] = np.where(bad.any(axis=1), np.argmax(bad, axis=1), K)
    return reference_result(tube, np.where(first < K, first, -1).reshape(B, N))


def reference_eta_cor(tube: Tube, corridor) -> PredicateResult:  # type: ignore[no-untyped-def]
    B, N = tube.pos_centers.shape[:2]
    P = B * N
    sd = _tube_set_data(tube)
    c = sd["c"]
    seg = corridor.seg
    lo_all, hi_all = (c - sd["r"]).min(axis=0) - TOL, (c + sd["r"]).max(axis=0) + TOL
    near = np.all((seg.hi >= lo_all) & (seg.lo <= hi_all), axis=-1)
    level = (seg.hi[:, 1] >= c[:, 1].min()) & (seg.lo[:, 1] <= c[:, 1].max())
    hit, pi, _ = reference_segment_hits(sd, _segment_subset(seg, near))
    touches = np.zeros(P, dtype=np.bool_)
    touches[pi[hit]] = True
    inside = reference_points_in_rings(c, _segment_subset(seg, level)).sum(axis=1) % 2 == 1
    outside_box = np.any((c - sd["r"] < corridor.lo) | (c + sd["r"] > corridor.hi), axis=-1)
    bad = touches | ~inside | outside_box
    return reference_result(tube, np.where(bad, 0, -1).reshape(B, N))


def reference_pairs_intersect(z1: dict[str, FloatArray], z2: dict[str, FloatArray], p: NDArray[np.int64],
                              q: NDArray[np.int64]) -> NDArray[np.bool_]:
    out = np.zeros(p.shape[0], dtype=np.bool_)
    if p.size == 0:
        return out
    d = z2["c"][q] - z1["c"][p]
    pre = np.all(np.abs(d[:, None, 0] * _DIRS[None, :, 0] + d[:, None, 1] * _DIRS[None, :, 1])
                 <= z1["s"][p] + z2["s"][q] + TOL, axis=-1)
    idx = np.nonzero(pre)[0]
    if idx.size == 0:
        return out
    pp, qq, dd = p[idx], q[idx], d[idx]
    N1, G1, N2, G2 = z1["N"][pp], z1["G"][pp], z2["N"][qq], z2["G"][qq]
    ok1 = np.all(np.abs(np.einsum("qmk,qk->qm", N1, dd)) <= z1["h"][pp] + np.abs(_dot2(N1, G2)).sum(axis=-1) + TOL,
                 axis=-1)
    ok2 = np.all(np.abs(np.einsum("qmk,qk->qm", N2, dd)) <= z2["h"][qq] + np.abs(_dot2(N2, G1)).sum(axis=-1) + TOL,
                 axis=-1)
    out[idx] = ok1 & ok2
    return out


def _padded(sd: dict[str, FloatArray], m: int) -> dict[str, FloatArray]:
    extra = m - sd["G"].shape[-1]
    if extra <= 0:
        return sd
    P = sd["c"].shape[0]
    return sd | {"G": np.concatenate([sd["G"], np.zeros((P, 2, extra))], axis=-1),
                 "N": np.concatenate([sd["N"], np.zeros((P, extra, 2))], axis=1),
                 "h": np.concatenate([sd["h"], np.zeros((P, extra))], axis=-1)}


def reference_eta_int(tube: Tube, others: list[tuple[str, Tube]], *, time_agnostic: bool = False,
                      time_tol: float = 1e-9) -> PredicateResult:
    ids = [str(rid) for rid, _ in others]
    B, N = tube.pos_centers.shape[:2]
    if not others:
        return reference_result(tube, np.full((B, N), -1, dtype=np.int64), ids)
    m_max = max(int(t.pos_generators.shape[-1]) for _, t in others)

    def box(t: Tube) -> tuple[FloatArray, FloatArray]:
        r = np.abs(t.pos_generators).sum(axis=-1)
        return (t.pos_centers - r).reshape(-1, 2).min(axis=0), (t.pos_centers + r).reshape(-1, 2).max(axis=0)

    lo, hi = box(tube)
    boxes = [box(ot) for _, ot in others]
    olo = np.array([b[0] for b in boxes])
    ohi = np.array([b[1] for b in boxes])
    missed = ((olo > hi + TOL) | (ohi < lo - TOL)).any(axis=1)
    near = [j for j, m in enumerate(missed.tolist()) if not m]
    if not near:
        return reference_result(tube, np.full((B, N), -1, dtype=np.int64), ids)
    sd_l, ot0_l, ot1_l, sizes = [], [], [], []
    for j in near:
        ot = others[j][1]
        Bo, No = ot.pos_centers.shape[:2]
        sd_l.append(_padded(_tube_set_data(ot), m_max))
        ot0_l.append(ot.t0 if Bo == 1 else np.tile(ot.t0, Bo))
        ot1_l.append(ot.t1 if Bo == 1 else np.tile(ot.t1, Bo))
        sizes.append(Bo * No)
    ot0, ot1 = np.concatenate(ot0_l), np.concatenate(ot1_l)
    oown = np.repeat(np.array(near, dtype=np.int64), sizes)
    z_self = _tube_set_data(tube)
    z_oth = {k: np.concatenate([sd[k] for sd in sd_l]) for k in sd_l[0]}
    if time_agnostic:
        tmask = np.ones((N, z_oth["c"].shape[0]), dtype=np.bool_)
    else:
        tmask = (tube.t0[:, None] <= ot1[None, :] + time_tol) & (ot0[None, :] <= tube.t1[:, None] + time_tol)
    kk, ll = np.nonzero(tmask)
    p = (np.arange(B)[:, None] * N + kk[None, :]).reshape(-1)
    q = np.broadcast_to(ll, (B, ll.size)).reshape(-1)
    K = len(others)
    first = np.full(B * N, K, dtype=np.int64)
    if p.size:
        d = z_oth["c"][q] - z_self["c"][p]
        sure = np.sqrt((d * d).sum(axis=-1)) <= z_self["rin"][p] + z_oth["rin"][q]
        np.minimum.at(first, p[sure], oown[q[sure]])
        fstep = np.where((first < K).reshape(B, N).any(axis=1), np.argmax((first < K).reshape(B, N), axis=1), N)
        rest = ~sure & (p % N <= fstep[p // N]) & (oown[q] < first[p])
        pr, qr = p[rest], q[rest]
        hit = reference_pairs_intersect(z_self, z_oth, pr, qr)
        np.minimum.at(first, pr[hit], oown[qr[hit]])
    return reference_result(tube, np.where(first < K, first, -1).reshape(B, N), ids)


# --------------------------------------------------------------------------
# input schedules and nominal arcs (stop.py, candidates.py before their compiled loops)
# --------------------------------------------------------------------------


def reference_input_schedule(lo: FloatArray, hi: FloatArray, slack: tuple[float, float], n_exec: int, n_total: int,
                             dt: float, stop, *, max_curvature: float | None = None  # type: ignore[no-untyped-def]
                             ) -> tuple[FloatArray, FloatArray]:
    lo, hi = np.minimum(np.asarray(lo, np.float64), 0.0), np.maximum(np.asarray(hi, np.float64), 0.0)
    B = lo.shape[0]
    d = np.asarray(slack, np.float64)
    lo_k = np.empty((B, n_total, 2))
    hi_k = np.empty((B, n_total, 2))
    lo_k[:, :n_exec] = (lo - d)[:, None, :]
    hi_k[:, :n_exec] = (hi + d)[:, None, :]
    if n_total > n_exec:
        s = (np.arange(n_total - n_exec, dtype=np.float64) * dt)[None, :]
        after_lag = np.maximum(0.0, s - stop.lag)
        rate = np.array([stop.decel, stop.omega_decel])
        up = np.maximum(0.0, hi[:, None, :] - rate * after_lag[..., None])
        down = np.maximum(0.0, -lo[:, None, :] - rate * after_lag[..., None])
        if max_curvature is not None:
            yaw = max_curvature * (np.maximum(up[..., 0], down[..., 0]) + d[0])
            up[..., 1] = yaw
            down[..., 1] = yaw
        lo_k[:, n_exec:] = -down - d
        hi_k[:, n_exec:] = up + d
    return 0.5 * (lo_k + hi_k), 0.5 * (hi_k - lo_k)


def reference_nominal_endpoints(state: FloatArray, inputs: FloatArray, horizon: float) -> FloatArray:
    v, w = inputs[:, 0], inputs[:, 1]
    thm = state[2] + 0.5 * w * horizon
    chord = v * horizon * np.sinc(w * horizon / (2.0 * np.pi))
    return np.asarray(state[:2] + np.stack([chord * np.cos(thm), chord * np.sin(thm)], axis=-1))

