"""The reach gate's compiled kernels: numba, nopython, explicit loops.

Why compiled: the gate's arrays are small (a few hundred step sets of about ten
generators, a few dozen boundary segments) and every cycle evaluates them for every
robot, so the numpy versions cost numpy's per-call overhead (1-3 µs a call, hundreds of
calls), not arithmetic. Loops also stop where the answer is known: a set's obstacle test
stops at the first obstacle it meets (the result is that obstacle's index, the smallest),
a pair test at its first separating direction.

Floating point (the predicates are exact up to ``TOL``, the tubes padded by ``FP_PAD``:
neither may be spent by the port). numba compiles without fastmath, so every operation
is the IEEE operation written, in the order written: each value below is the expression
of the numpy version it replaces (kept as oracles in tests/reach/_oracles.py; the tests
compare them bit for bit), with sums over generator columns in numpy's pairwise order
(:func:`pairwise_sum`). One deliberate difference: where the numpy version multiplied
with ``@`` (facet supports, support along the fixed directions), numpy hands the product
to the BLAS, whose kernels fuse multiply-adds on FMA CPUs (so numpy's own bits depend on
the machine); here n·g is the plain ``n_x g_x + n_y g_y``. The two differ by at most one
rounding of a product (≈ 1e-16 m on metre-sized sets), seven orders below ``TOL``.

One thread (no ``parallel``): the gate runs beside the other services on few cores.
Compiling every kernel takes about 10 s, so the machine code is cached on disk (next to
this module, or in ``NUMBA_CACHE_DIR``: deploy/Dockerfile compiles it at image build,
``python -m services.reach.warm``); a process with a warm cache loads it in ~0.1 s.
Where no cache location is writable (a read-only install without ``NUMBA_CACHE_DIR``)
each process compiles its own and says so once (:func:`njit`). This module is imported
on first use (:func:`shared.reach._lazy.lazy_module`): numba's import (~0.5 s) is paid
only by processes that evaluate tubes.
"""

from __future__ import annotations

import math
import warnings

import numba
import numpy as np


def njit(fn):
    """``numba.njit(cache=True)`` (nopython, no fastmath, no parallel), or uncached where
    numba finds no writable cache location (it refuses ``cache=True`` there): the
    kernels then compile in every process instead of failing the gate."""
    try:
        return numba.njit(cache=True)(fn)
    except RuntimeError as exc:
        if "cannot cache" not in str(exc):
            raise
        global _UNCACHED_WARNED
        if not _UNCACHED_WARNED:
            _UNCACHED_WARNED = True
            warnings.warn(f"reach kernels compile in this process (~10 s, not cached): {exc}; "
                          "set NUMBA_CACHE_DIR to a writable directory", RuntimeWarning, stacklevel=2)
        return numba.njit(cache=False)(fn)


_UNCACHED_WARNED = False

# --------------------------------------------------------------------------
# numpy's summation order
# --------------------------------------------------------------------------

_PW_BLOCKSIZE = 128


@njit
def pairwise_sum(a, n):
    """``a[:n].sum()`` in numpy's order for a contiguous float64 reduction (pairwise
    summation, numpy/_core/src/umath/loops_utils.h.src): blocks of up to 128 elements
    (:func:`_block_sum`); above that, the sum of the two halves, the first rounded down
    to a multiple of 8."""
    if n <= _PW_BLOCKSIZE:
        return _block_sum(a, 0, n)
    # numpy recurses; the same tree is walked here with a stack (numba's on-disk cache
    # cannot hold a recursive function). Left halves are summed first, then added to
    # the right halves' sums.
    start = np.empty(128, dtype=np.int64)
    size = np.empty(128, dtype=np.int64)
    split = np.zeros(128, dtype=np.bool_)
    sums = np.empty(128)
    top, done = 0, 0
    start[0], size[0] = 0, n
    while top >= 0:
        if size[top] <= _PW_BLOCKSIZE:
            sums[done] = _block_sum(a, start[top], size[top])
            done += 1
            top -= 1
        elif not split[top]:
            split[top] = True
            half = size[top] // 2
            half -= half % 8
            start[top + 1], size[top + 1], split[top + 1] = start[top] + half, size[top] - half, False
            start[top + 2], size[top + 2], split[top + 2] = start[top], half, False
            top += 2
        else:
            sums[done - 2] = sums[done - 2] + sums[done - 1]
            done -= 1
            top -= 1
    return sums[0]


@njit
def _block_sum(a, start, n):
    """numpy's pairwise sum of a[start:start + n] for n <= 128: sequential below 8
    elements, else eight interleaved partial sums combined as a tree, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    while i < n - n % 8:
        j = start + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


# --------------------------------------------------------------------------
# 2-D set data (predicates._SetData)
# --------------------------------------------------------------------------


@njit
def set_data(G, dirs):
    """Facet normals N (P, m, 2), facet supports h (P, m), interval-hull radii r (P, 2),
    supports along `dirs` s (P, D) and inscribed-disc radii rin (P,) of the 2-D sets with
    generators G (P, 2, m) (see predicates._set_data for what each one is)."""
    P, m, D = G.shape[0], G.shape[2], dirs.shape[0]
    N = np.zeros((P, m, 2))
    h = np.empty((P, m))
    r = np.empty((P, 2))
    s = np.empty((P, D))
    rin = np.empty(P)
    buf = np.empty(max(m, 1))
    for p in range(P):
        for j in range(m):
            # unit perp of g_j; a zero generator has the zero normal
            nx, ny = -G[p, 1, j], G[p, 0, j]
            ln = math.sqrt(nx * nx + ny * ny)
            if ln > 0:
                N[p, j, 0] = nx / ln
                N[p, j, 1] = ny / ln
        smallest = math.inf
        for i in range(m):
            for j in range(m):
                buf[j] = abs(N[p, i, 0] * G[p, 0, j] + N[p, i, 1] * G[p, 1, j])
            h[p, i] = pairwise_sum(buf, m)
            if (N[p, i, 0] != 0.0 or N[p, i, 1] != 0.0) and h[p, i] < smallest:
                smallest = h[p, i]
        # the facet supports bound the largest disc centred at c (zero normals do not count)
        rin[p] = (smallest if math.isfinite(smallest) else 0.0) * (1.0 - 1e-9)
        for axis in range(2):
            for j in range(m):
                buf[j] = abs(G[p, axis, j])
            r[p, axis] = pairwise_sum(buf, m)
        for i in range(D):
            for j in range(m):
                buf[j] = abs(dirs[i, 0] * G[p, 0, j] + dirs[i, 1] * G[p, 1, j])
            s[p, i] = pairwise_sum(buf, m)
    return N, h, r, s, rin


# --------------------------------------------------------------------------
# sets against boundary segments (η_obs, η_cor)
# --------------------------------------------------------------------------


@njit
def _box_meets_segment(lox, loy, hix, hiy, s, seg_lo, seg_hi):
    """The set's padded box [lo, hi] meets segment s's box (a necessary condition: the
    axis-direction part of the exact test)."""
    return lox <= seg_hi[s, 0] and seg_lo[s, 0] <= hix and loy <= seg_hi[s, 1] and seg_lo[s, 1] <= hiy


@njit
def _meets_segment(p, s, c, N, h, G, mid, half, normal, tol, buf):
    """Set p meets segment s, exactly up to `tol` on the conservative side: the segment's
    midpoint lies in ⟨c, G⟩ ⊕ ⟨0, half⟩, tested along the set's facet normals and the
    segment's normal."""
    dx, dy = mid[s, 0] - c[p, 0], mid[s, 1] - c[p, 1]
    hx, hy = half[s, 0], half[s, 1]
    m = G.shape[2]
    for i in range(m):
        dn = N[p, i, 0] * dx + N[p, i, 1] * dy
        hn = abs(N[p, i, 0] * hx + N[p, i, 1] * hy)
        if not abs(dn) <= h[p, i] + hn + tol:
            return False
    nx, ny = normal[s, 0], normal[s, 1]
    ds = abs(nx * dx + ny * dy)
    for j in range(m):
        buf[j] = abs(nx * G[p, 0, j] + ny * G[p, 1, j])
    return ds <= pairwise_sum(buf, m) + tol


@njit
def _ray_crosses(px, py, s, a, b):
    """The ray from (px, py) towards +x crosses segment s (even-odd rule; a segment's
    upper end point does not count, so a vertex on the ray counts once)."""
    ay, by = a[s, 1], b[s, 1]
    if (ay > py) == (by > py):
        return False
    return px < a[s, 0] + (py - ay) * (b[s, 0] - a[s, 0]) / (by - ay)


@njit
def obstacle_hits(c, r, N, h, G, n_steps, k0, k1, obs_lo, obs_hi, seg_start, mid, half, normal,
                  seg_lo, seg_hi, a, b, tol, first):
    """η_obs: for the sets p = b·n_steps + k with k0 <= k < k1, first[p] = the smallest
    index of an obstacle the set meets (a boundary segment meets it, or its centre lies
    inside: the set is connected), or K if none. Other entries of `first` are left alone.

    An obstacle is tested only where its bounding box meets the set's box padded by
    `tol`: every segment of it lies in that box, so no other obstacle can be met."""
    K = obs_lo.shape[0]
    buf = np.empty(max(G.shape[2], 1))
    for cand in range(c.shape[0] // n_steps):
        for k in range(k0, k1):
            p = cand * n_steps + k
            first[p] = K
            lox, loy = c[p, 0] - r[p, 0] - tol, c[p, 1] - r[p, 1] - tol
            hix, hiy = c[p, 0] + r[p, 0] + tol, c[p, 1] + r[p, 1] + tol
            for o in range(K):
                if not (lox <= obs_hi[o, 0] and obs_lo[o, 0] <= hix and loy <= obs_hi[o, 1] and obs_lo[o, 1] <= hiy):
                    continue
                met = False
                for s in range(seg_start[o], seg_start[o + 1]):
                    if _box_meets_segment(lox, loy, hix, hiy, s, seg_lo, seg_hi) and \
                            _meets_segment(p, s, c, N, h, G, mid, half, normal, tol, buf):
                        met = True
                        break
                if not met:
                    crossings = 0
                    for s in range(seg_start[o], seg_start[o + 1]):
                        if _ray_crosses(c[p, 0], c[p, 1], s, a, b):
                            crossings += 1
                    met = crossings % 2 == 1
                if met:
                    first[p] = o
                    break


@njit
def corridor_exits(c, r, N, h, G, cor_lo, cor_hi, mid, half, normal, seg_lo, seg_hi, a, b, tol):
    """η_cor: per set, True where it is not inside the corridor: its box leaves the
    corridor's box, a boundary segment meets it, or its centre lies outside (the set is
    connected: if no boundary segment meets it, it lies wholly inside or wholly outside)."""
    P, S = c.shape[0], mid.shape[0]
    out = np.zeros(P, dtype=np.bool_)
    if P == 0:
        return out
    # Only segments near the tube can meet a set (their box must meet some set's padded
    # box), and the ray from a centre only crosses segments spanning its height: both
    # lists keep a superset of what the exact tests below count.
    lo_x, lo_y, hi_x, hi_y = math.inf, math.inf, -math.inf, -math.inf
    cy_min, cy_max = math.inf, -math.inf
    for p in range(P):
        lo_x = min(lo_x, c[p, 0] - r[p, 0])
        lo_y = min(lo_y, c[p, 1] - r[p, 1])
        hi_x = max(hi_x, c[p, 0] + r[p, 0])
        hi_y = max(hi_y, c[p, 1] + r[p, 1])
        cy_min = min(cy_min, c[p, 1])
        cy_max = max(cy_max, c[p, 1])
    near = np.empty(S, dtype=np.int64)
    level = np.empty(S, dtype=np.int64)
    n_near = n_level = 0
    for s in range(S):
        if _box_meets_segment(lo_x - tol, lo_y - tol, hi_x + tol, hi_y + tol, s, seg_lo, seg_hi):
            near[n_near] = s
            n_near += 1
        if seg_hi[s, 1] >= cy_min and seg_lo[s, 1] <= cy_max:
            level[n_level] = s
            n_level += 1
    buf = np.empty(max(G.shape[2], 1))
    for p in range(P):
        if c[p, 0] - r[p, 0] < cor_lo[0] or c[p, 1] - r[p, 1] < cor_lo[1] or \
                c[p, 0] + r[p, 0] > cor_hi[0] or c[p, 1] + r[p, 1] > cor_hi[1]:
            out[p] = True
            continue
        lox, loy = c[p, 0] - r[p, 0] - tol, c[p, 1] - r[p, 1] - tol
        hix, hiy = c[p, 0] + r[p, 0] + tol, c[p, 1] + r[p, 1] + tol
        touches = False
        for i in range(n_near):
            s = near[i]
            if _box_meets_segment(lox, loy, hix, hiy, s, seg_lo, seg_hi) and \
                    _meets_segment(p, s, c, N, h, G, mid, half, normal, tol, buf):
                touches = True
                break
        if touches:
            out[p] = True
            continue
        crossings = 0
        for i in range(n_level):
            if _ray_crosses(c[p, 0], c[p, 1], level[i], a, b):
                crossings += 1
        out[p] = crossings % 2 == 0
    return out


# --------------------------------------------------------------------------
# sets against sets (η_int)
# --------------------------------------------------------------------------


@njit
def _sets_meet(p, q, c1, N1, G1, h1, s1, c2, N2, G2, h2, s2, dirs, tol, buf1, buf2):
    """Z1[p] ∩ Z2[q] ≠ ∅ exactly up to `tol` (conservative): c2 − c1 ∈ ⟨0, [G1, G2]⟩,
    tested along the fixed directions (the axes among them: exact for degenerate sets),
    then the facet normals of Z1 and of Z2 (h_{[G1,G2]}(n) = h_{G1}(n) + h_{G2}(n))."""
    dx, dy = c2[q, 0] - c1[p, 0], c2[q, 1] - c1[p, 1]
    for i in range(dirs.shape[0]):
        if not abs(dx * dirs[i, 0] + dy * dirs[i, 1]) <= s1[p, i] + s2[q, i] + tol:
            return False
    return (_facets_hold(p, N1, h1, q, G2, dx, dy, tol, buf2)
            and _facets_hold(q, N2, h2, p, G1, dx, dy, tol, buf1))


@njit
def _facets_hold(k, N, h, other, G, dx, dy, tol, buf):
    """Along every facet normal n of set k (supports h): |n·d| ≤ h_k(n) + Σ_j |n·g_j| over
    the generators of set `other` (its support along n), + tol. `buf` holds the terms, so
    the sum runs in numpy's pairwise order."""
    m = G.shape[2]
    for i in range(N.shape[1]):
        nx, ny = N[k, i, 0], N[k, i, 1]
        for j in range(m):
            buf[j] = abs(nx * G[other, 0, j] + ny * G[other, 1, j])
        if not abs(nx * dx + ny * dy) <= h[k, i] + pairwise_sum(buf, m) + tol:
            return False
    return True


@njit
def robot_hits(c1, N1, G1, h1, s1, rin1, t0, t1, c2, N2, G2, h2, s2, rin2, ot0, ot1, owner, n_owners,
               time_agnostic, time_tol, dirs, tol):
    """η_int: first[p] for this tube's sets p = b·N + k (N = len(t0)): the smallest owner
    (position in ``others``) of another robot's set q that meets it over overlapping
    times, or `n_owners`. `owner` is non-decreasing in q, so a set's scan stops at its
    first hit.

    As predicates.eta_int documents: first the definite hits (inscribed discs overlap)
    of every set, then the exact tests only where they can still change the result,
    the steps up to a candidate's first definite hit and owners before a set's definite
    hit."""
    P, Q, n_steps = c1.shape[0], c2.shape[0], t0.shape[0]
    # The time structure first (steps × other sets, the same for every candidate): the
    # other sets whose interval overlaps step k are at[start[k]:start[k + 1]], ascending.
    start = np.zeros(n_steps + 1, dtype=np.int64)
    for k in range(n_steps):
        start[k + 1] = start[k]
        for q in range(Q):
            if time_agnostic or (t0[k] <= ot1[q] + time_tol and ot0[q] <= t1[k] + time_tol):
                start[k + 1] += 1
    at = np.empty(start[n_steps], dtype=np.int64)
    for k in range(n_steps):
        i = start[k]
        for q in range(Q):
            if time_agnostic or (t0[k] <= ot1[q] + time_tol and ot0[q] <= t1[k] + time_tol):
                at[i] = q
                i += 1
    first = np.full(P, n_owners, dtype=np.int64)
    buf1 = np.empty(max(G1.shape[2], 1))
    buf2 = np.empty(max(G2.shape[2], 1))
    for p in range(P):
        k = p % n_steps
        for i in range(start[k], start[k + 1]):
            q = at[i]
            if owner[q] >= first[p]:
                break
            dx, dy = c2[q, 0] - c1[p, 0], c2[q, 1] - c1[p, 1]
            if math.sqrt(dx * dx + dy * dy) <= rin1[p] + rin2[q]:
                first[p] = owner[q]
    for cand in range(P // n_steps):
        last = n_steps - 1
        for k in range(n_steps):
            if first[cand * n_steps + k] < n_owners:
                last = k
                break
        for k in range(last + 1):
            p = cand * n_steps + k
            for i in range(start[k], start[k + 1]):
                q = at[i]
                # a definite hit of p (if any) has owner >= first[p]: the scan ends before it
                if owner[q] >= first[p]:
                    break
                if _sets_meet(p, q, c1, N1, G1, h1, s1, c2, N2, G2, h2, s2, dirs, tol, buf1, buf2):
                    first[p] = owner[q]
                    break
    return first


# --------------------------------------------------------------------------
# predicate results
# --------------------------------------------------------------------------


@njit
def first_violations(viol, t0, t1):
    """Per candidate of the (B, N) smallest violated index per step (-1: none): ok, the
    first violating step and its index (-1 if none), and that step's times (NaN)."""
    B, n_steps = viol.shape
    ok = np.ones(B, dtype=np.bool_)
    step = np.full(B, -1, dtype=np.int64)
    index = np.full(B, -1, dtype=np.int64)
    s0 = np.full(B, np.nan)
    s1 = np.full(B, np.nan)
    for cand in range(B):
        for k in range(n_steps):
            if viol[cand, k] >= 0:
                ok[cand] = False
                step[cand] = k
                index[cand] = viol[cand, k]
                s0[cand] = t0[k]
                s1[cand] = t1[k]
                break
    return ok, step, index, s0, s1


@njit
def pairs_meet(c1, N1, G1, h1, s1, c2, N2, G2, h2, s2, dirs, tol):
    """Z1[i] ∩ Z2[i] ≠ ∅ for aligned batches (predicates.sets_intersect_sets)."""
    Q = c1.shape[0]
    out = np.zeros(Q, dtype=np.bool_)
    buf1 = np.empty(max(G1.shape[2], 1))
    buf2 = np.empty(max(G2.shape[2], 1))
    for i in range(Q):
        out[i] = _sets_meet(i, i, c1, N1, G1, h1, s1, c2, N2, G2, h2, s2, dirs, tol, buf1, buf2)
    return out


# --------------------------------------------------------------------------
# unicycle sets (shared/reach/unicycle.py)
# --------------------------------------------------------------------------


_EPS = float(np.finfo(np.float64).eps)  # np.sinc's stand-in for sin(0)/0


@njit
def _minimum(a, b):
    """``np.minimum``: NaN if either is NaN (an overflow must stay visible to the tube's
    finiteness check), else the smaller, `b` when they compare equal (signed zeros)."""
    if a != a or b != b:
        return a + b
    return a if a < b else b


@njit
def _maximum(a, b):
    """``np.maximum`` (as :func:`_minimum`)."""
    if a != a or b != b:
        return a + b
    return a if a > b else b


@njit
def _sup_abs_trig(lo, hi, trig_pad):
    """(sup |cos|, sup |sin|) over [lo, hi] (interval.sup_abs_cos_sin, same operations)."""
    qlo, qhi = lo / math.pi, hi / math.pi
    if math.ceil(qlo) <= math.floor(qhi):
        cos_sup = 1.0
    else:
        cos_sup = _maximum(abs(math.cos(lo)), abs(math.cos(hi))) + trig_pad
    if math.ceil(qlo - 0.5) <= math.floor(qhi - 0.5):
        sin_sup = 1.0
    else:
        sin_sup = _maximum(abs(math.sin(lo)), abs(math.sin(hi))) + trig_pad
    return _minimum(cos_sup, 1.0), _minimum(sin_sup, 1.0)


@njit
def unicycle_sets(x0, u, du, xr, W, dt, dt3, fp_pad, trig_pad, point_sets):
    """The closed-form sets of shared/reach/unicycle.py (see its docstring for the
    derivation), row by row: x0, xr, W (B, 3); u, du (B, N, 2) per-step input centres and
    half-widths; dt3 = dt**3 (Python's, as the formulas use it). Returns the point sets'
    centres (B, N+1, 3) and generators (B, N+1, 3, 2N+3) (empty unless `point_sets`)
    and the interval sets' (B, N, 3), (B, N, 3, 2N+5).

    Each value is the expression of the formulas written out term by term
    (tests/reach/_oracles.py: reference_unicycle_sets), in their order; prefix sums are
    sequential like ``np.cumsum``, and masked generator entries are multiplied by 0.0 as
    there (a negative value times 0.0 is -0.0)."""
    B, N = u.shape[0], u.shape[1]
    npc = N + 1 if point_sets else 0
    pc = np.zeros((B, npc, 3))
    pG = np.zeros((B, npc, 3, 2 * N + 3 if point_sets else 0))
    ic = np.zeros((B, N, 3))
    iG = np.zeros((B, N, 3, 2 * N + 5))
    c_t3 = 0.5 * dt * dt  # the scalar factors, as the formulas group them
    c_t6 = 0.25 * dt * dt
    c_interp = dt * dt / 8.0
    two_pi = 2.0 * math.pi
    # per step (index k): quantities of R_k / I_k
    th = np.empty(N + 1)  # θ̂_0..θ̂_N
    tau = np.empty(N + 1)  # θ generator lengths τ_0..τ_N
    rho = np.empty(N)
    eps = np.empty(N)
    wdt = np.empty(N)
    a = np.empty((N, 2))
    b = np.empty((N, 2))
    rem = np.empty((N, 2))
    interp = np.empty((N, 2))
    speed = np.empty((N, 2))
    pos = np.empty((N + 1, 2))  # c_k (position)
    S = np.empty((N + 1, 2))  # S_k = Σ_{j<k} b_j
    XY = np.empty((N + 1, 2))  # X_k, Y_k
    for r in range(B):
        for k in range(N):
            eps[k] = du[r, k, 1] + W[r, 2]
            wdt[k] = u[r, k, 1] * dt
        # prefix sums start from the first term (np.cumsum), then add the initial value
        acc = 0.0
        for k in range(N + 1):
            if k == 1:
                acc = wdt[0]
            elif k > 1:
                acc = acc + wdt[k - 1]
            th[k] = x0[r, 2] + acc
        tau[0] = xr[r, 2]
        for k in range(N):
            tau[k + 1] = eps[k] * dt + fp_pad
        acc = tau[0]
        for k in range(N):
            if k > 0:
                acc = acc + tau[k]
            rho[k] = acc
        for k in range(N):
            v, w, dv = u[r, k, 0], u[r, k, 1], du[r, k, 0]
            e = eps[k]
            eps_dt = e * dt
            lo = th[k] - rho[k] + _minimum(wdt[k], 0.0) - eps_dt
            hi = th[k] + rho[k] + _maximum(wdt[k], 0.0) + eps_dt
            cos_sup, sin_sup = _sup_abs_trig(lo, hi, trig_pad)
            thm = th[k] + 0.5 * wdt[k]
            em_x, em_y = math.cos(thm), math.sin(thm)
            y = math.pi * (wdt[k] / two_pi)  # np.sinc
            if y == 0.0:
                y = _EPS
            chord = v * dt * (math.sin(y) / y)
            a[k, 0], a[k, 1] = chord * em_x, chord * em_y
            b[k, 0], b[k, 1] = -a[k, 1], a[k, 0]
            absv, absw, rk = abs(v), abs(w), rho[k]
            t4 = rk * rk * dt + rk * e * dt * dt + e * e * dt3 / 3.0
            t7 = rk * dt + 0.5 * e * dt * dt
            abs_vw = abs(v * w) * c_interp
            for axis in range(2):
                # sup|e_i| = sup|e_i''| (x: |cos|, y: |sin|), sup|e_i'| (x: |sin|, y: |cos|)
                E = cos_sup if axis == 0 else sin_sup
                J = sin_sup if axis == 0 else cos_sup
                rem[k, axis] = (absv * e * c_t3 * J  # T3
                                + absv * E * 0.5 * t4  # T4
                                + dv * absw * c_t6 * J  # T6
                                + dv * J * t7  # T7
                                + W[r, axis] * dt  # T8
                                + fp_pad)
                interp[k, axis] = abs_vw * (J + rk * E)
            speed[k, 0], speed[k, 1] = dv * dt * em_x, dv * dt * em_y
        for axis in range(2):
            acc_p = acc_s = acc_r = 0.0
            for k in range(N + 1):
                if k == 1:
                    acc_p, acc_s, acc_r = a[0, axis], b[0, axis], rem[0, axis]
                elif k > 1:
                    acc_p = acc_p + a[k - 1, axis]
                    acc_s = acc_s + b[k - 1, axis]
                    acc_r = acc_r + rem[k - 1, axis]
                pos[k, axis] = x0[r, axis] + acc_p
                S[k, axis] = acc_s
                XY[k, axis] = xr[r, axis] + acc_r
        if point_sets:
            for k in range(N + 1):
                pc[r, k, 0], pc[r, k, 1], pc[r, k, 2] = pos[k, 0], pos[k, 1], th[k]
                pG[r, k, 0, 0] = XY[k, 0]
                pG[r, k, 1, 1] = XY[k, 1]
                for j in range(N):  # speed generators j < k
                    mask = 1.0 if j < k else 0.0
                    for axis in range(2):
                        pG[r, k, axis, 2 + j] = speed[j, axis] * mask
                for i in range(N + 1):  # θ generators i <= k, sheared by S_k − S_i
                    tm = tau[i] * (1.0 if i <= k else 0.0)
                    for axis in range(2):
                        pG[r, k, axis, 2 + N + i] = (S[k, axis] - S[i, axis]) * tm
                    pG[r, k, 2, 2 + N + i] = tm
        for k in range(N):
            ic[r, k, 0] = pos[k, 0] + 0.5 * a[k, 0]
            ic[r, k, 1] = pos[k, 1] + 0.5 * a[k, 1]
            ic[r, k, 2] = th[k] + 0.5 * wdt[k]
            iG[r, k, 0, 0] = XY[k, 0] + rem[k, 0] + interp[k, 0]
            iG[r, k, 1, 1] = XY[k, 1] + rem[k, 1] + interp[k, 1]
            for j in range(N):  # speed generators j <= k
                mask = 1.0 if j <= k else 0.0
                for axis in range(2):
                    iG[r, k, axis, 2 + j] = speed[j, axis] * mask
            for i in range(N + 1):  # θ generators, sheared by S_k + b_k/2 − S_i
                sheared = tau[i] * (1.0 if i <= k else 0.0)
                for axis in range(2):
                    iG[r, k, axis, 2 + N + i] = (S[k, axis] + 0.5 * b[k, axis] - S[i, axis]) * sheared
                iG[r, k, 2, 2 + N + i] = tau[i] * (1.0 if i <= k + 1 else 0.0)
            iG[r, k, 0, 3 + 2 * N] = -0.5 * a[k, 0]
            iG[r, k, 1, 3 + 2 * N] = -0.5 * a[k, 1]
            iG[r, k, 2, 3 + 2 * N] = -0.5 * wdt[k]
            iG[r, k, 0, 4 + 2 * N] = 0.5 * rho[k] * b[k, 0]
            iG[r, k, 1, 4 + 2 * N] = 0.5 * rho[k] * b[k, 1]
    return pc, pG, ic, iG


# --------------------------------------------------------------------------
# Girard reduction (zonotope.reduce_girard_batched)
# --------------------------------------------------------------------------


@njit
def girard_rank_keys(G):
    """−(‖g‖₁ − ‖g‖∞) per generator of the sets G (P, n, m), as (P, m): numpy's
    argpartition of these picks the generators Girard's reduction keeps (the largest
    ‖g‖₁ − ‖g‖∞, i.e. min(|g_x|, |g_y|) in 2-D)."""
    P, n, m = G.shape
    out = np.empty((P, m))
    for p in range(P):
        for j in range(m):
            if n == 2:
                score = _minimum(abs(G[p, 0, j]), abs(G[p, 1, j]))
            else:
                total = abs(G[p, 0, j])
                largest = abs(G[p, 0, j])
                for i in range(1, n):
                    total = total + abs(G[p, i, j])
                    largest = _maximum(largest, abs(G[p, i, j]))
                score = total - largest
            out[p, j] = -score
    return out


@njit
def girard_reduced(G, kept):
    """The reduced generators (P, n, keep + n) of the sets G (P, n, m): the columns
    `kept` (P, keep), in that order, then the box of the others as n axis generators,
    radius max(Σ|G| − Σ|G_kept|, 0) + 1e-12 Σ|G| (the interval hull of the removed
    generators, never smaller: see zonotope.reduce_girard_batched)."""
    P, n, m = G.shape
    keep = kept.shape[1]
    out = np.empty((P, n, keep + n))
    buf = np.empty(max(m, 1))
    for p in range(P):
        for i in range(n):
            for j in range(m):
                buf[j] = abs(G[p, i, j])
            total = pairwise_sum(buf, m)
            for j in range(keep):
                out[p, i, j] = G[p, i, kept[p, j]]
                buf[j] = abs(out[p, i, j])
            rest = _maximum(total - pairwise_sum(buf, keep), 0.0) + 1e-12 * total
            for k in range(n):
                out[p, i, keep + k] = rest * (1.0 if k == i else 0.0)
    return out


# --------------------------------------------------------------------------
# input schedules and nominal arcs (stop.input_schedule, candidates.nominal_endpoints)
# --------------------------------------------------------------------------


@njit
def input_schedule(lo, hi, slack_v, slack_w, n_exec, n_total, dt, lag, decel, omega_decel, curvature_limited,
                   max_curvature):
    """Per-step input centres and half-widths (B, n_total, 2) of stop.input_schedule (same
    operations: the hull with 0, the execution intervals for n_exec steps, then the stop
    envelope at each step's start; the yaw rate bound by `max_curvature` if
    `curvature_limited`)."""
    B = lo.shape[0]
    centre = np.empty((B, n_total, 2))
    half = np.empty((B, n_total, 2))
    d = (slack_v, slack_w)
    rate = (decel, omega_decel)
    lo_k = np.empty(2)
    hi_k = np.empty(2)
    up = np.empty(2)
    down = np.empty(2)
    for b in range(B):
        lo0, lo1 = _minimum(lo[b, 0], 0.0), _minimum(lo[b, 1], 0.0)
        hi0, hi1 = _maximum(hi[b, 0], 0.0), _maximum(hi[b, 1], 0.0)
        for k in range(n_total):
            if k < n_exec:
                lo_k[0], lo_k[1] = lo0 - d[0], lo1 - d[1]
                hi_k[0], hi_k[1] = hi0 + d[0], hi1 + d[1]
            else:
                # the envelope is non-increasing: its value at a step's start bounds the step
                after_lag = _maximum(0.0, float(k - n_exec) * dt - lag)
                up[0] = _maximum(0.0, hi0 - rate[0] * after_lag)
                up[1] = _maximum(0.0, hi1 - rate[1] * after_lag)
                down[0] = _maximum(0.0, -lo0 - rate[0] * after_lag)
                down[1] = _maximum(0.0, -lo1 - rate[1] * after_lag)
                if curvature_limited:
                    yaw = max_curvature * (_maximum(up[0], down[0]) + d[0])
                    up[1] = yaw
                    down[1] = yaw
                for a in range(2):
                    lo_k[a] = -down[a] - d[a]
                    hi_k[a] = up[a] + d[a]
            for a in range(2):
                centre[b, k, a] = 0.5 * (lo_k[a] + hi_k[a])
                half[b, k, a] = 0.5 * (hi_k[a] - lo_k[a])
    return centre, half


@njit
def nominal_endpoints(state, inputs, horizon):
    """End points (B, 2) of the nominal arcs after `horizon` (candidates.nominal_endpoints,
    same operations; np.sinc as in :func:`unicycle_sets`)."""
    B = inputs.shape[0]
    out = np.empty((B, 2))
    two_pi = 2.0 * math.pi
    for b in range(B):
        v, w = inputs[b, 0], inputs[b, 1]
        thm = state[2] + 0.5 * w * horizon
        y = math.pi * (w * horizon / two_pi)
        if y == 0.0:
            y = _EPS
        chord = v * horizon * (math.sin(y) / y)
        out[b, 0] = state[0] + chord * math.cos(thm)
        out[b, 1] = state[1] + chord * math.sin(thm)
    return out
