"""The evaluator's compiled kernel: the closed forms of :mod:`globalcoop.model`, one row at a time.

The maths is that of :mod:`globalcoop.model` (docs/model.md), line for line:
the moment sums by binary doubling, the shear, the block-diagonal process
noise, the information update (all pairs at once, a few pairs at a time, or
the push-through form on the positions, by fleet size), ``ln det`` from the
pivots of an elimination. What changes is the
shape of the computation. numpy pays a few microseconds per array operation,
and a case1 row needs a few hundred of them; here a row is plain scalar
loops, so a batch of one costs what its floating-point work costs.

Every function is generic in the scalar type: compiled for ``float64`` it is
the evaluator, compiled for ``complex128`` it propagates a complex-step
perturbation (only analytic operations on values; branches and pivots look at
real parts only). Complex numbers of the model are carried as ``(re, im)``
pairs of that scalar type, as in :mod:`globalcoop.model`.

A complex-step batch (rows ``x + i h e_k`` sharing one real part) is where
gradients come from. A perturbation of segment ``j`` leaves segments before
``j`` real, so :func:`forward_rows` runs the real row once, keeps its state
at each segment's start, and starts each perturbed row at its first
perturbed segment: on average about half the work of running every row whole.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import GOAL_TOL

#: No fast-math: plain IEEE arithmetic gives the same bits wherever a function is inlined or compiled (a loky
#: worker, the gradient's forward pass), which reproducibility rests on; the flags bought about 10%.
FAST = False

#: Helpers called only from compiled code need no Python wrapper: one less function to generate and optimise each
#: (about 2 s of the first call's compilation). Such a helper cannot be called from Python: call it from a jitted
#: function.
INTERNAL = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def combine(a, b):
    # blocks of L steps: (L, E^L, g(L), s1 = sum_{k<L} g(k), s2 = sum |g(k)|^2, s3 = sum g(k)^2, h(L))
    La, Ear, Eai, gar, gai, s1ar, s1ai, s2a, s3ar, s3ai, har, hai = a
    Lb, Ebr, Ebi, gbr, gbi, s1br, s1bi, s2b, s3br, s3bi, hbr, hbi = b
    # E^La s1b and E^{2 La}
    es1r, es1i = Ear * s1br - Eai * s1bi, Ear * s1bi + Eai * s1br
    e2r, e2i = Ear * Ear - Eai * Eai, 2.0 * Ear * Eai
    # g(La)^2 and g(La) E^La s1b
    ggr, ggi = gar * gar - gai * gai, 2.0 * gar * gai
    ger, gei = gar * es1r - gai * es1i, gar * es1i + gai * es1r
    return (
        La + Lb,
        # E^{La+Lb} = E^La E^Lb
        Ear * Ebr - Eai * Ebi,
        Ear * Ebi + Eai * Ebr,
        # g(La + k) = g(La) + E^La g(k)
        gar + Ear * gbr - Eai * gbi,
        gai + Ear * gbi + Eai * gbr,
        # s1 = s1a + Lb g(La) + E^La s1b
        s1ar + Lb * gar + es1r,
        s1ai + Lb * gai + es1i,
        # s2 = s2a + Lb |g(La)|^2 + 2 Re(conj(g(La)) E^La s1b) + s2b      (|E^La| = 1)
        s2a + Lb * (gar * gar + gai * gai) + 2.0 * (gar * es1r + gai * es1i) + s2b,
        # s3 = s3a + Lb g(La)^2 + 2 g(La) E^La s1b + E^{2La} s3b
        s3ar + Lb * ggr + 2.0 * ger + e2r * s3br - e2i * s3bi,
        s3ai + Lb * ggi + 2.0 * gei + e2r * s3bi + e2i * s3br,
        # h(La + Lb) = h(La) + E^{2La} h(Lb)
        har + e2r * hbr - e2i * hbi,
        hai + e2r * hbi + e2i * hbr,
    )


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _segment_sums(theta, K):
    """``g, d1, d2, dd, h`` of :func:`globalcoop.model.segment_sums` for one scalar ``theta``."""
    z = theta * 0.0
    one = z + 1.0
    # block lengths as int64, not literals: one compiled combine instead of three
    acc = (np.int64(0), one, z, z, z, z, z, z, z, z, z, z)
    # E = e^{i theta} as a pair: cos and sin of a complex-step theta are analytic
    blk = (np.int64(1), np.cos(theta), np.sin(theta), one, z, z, z, z, z, z, one, z)
    k = K
    while True:
        if k & 1:
            acc = combine(acc, blk)
        k >>= 1
        if k == 0:
            break
        blk = combine(blk, blk)
    return finish_sums(acc, K)


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def finish_sums(acc, K):
    """``g, d1, d2, dd, h`` from the doubling's block of ``K`` steps (shared with :mod:`globalcoop._lanes`)."""
    _, _, _, gr, gi, s1r, s1i, s2, s3r, s3i, hr, hi = acc
    # sums over k = 1..K: add g(K), drop g(0) = 0
    t1r, t1i = s1r + gr, s1i + gi
    gg = gr * gr + gi * gi
    t2 = s2 + gg
    g2r, g2i = gr * gr - gi * gi, 2.0 * gr * gi
    t3r, t3i = s3r + g2r, s3i + g2i
    # sum_k D_k = K g(K) - sum_{k=1..K} g(k)
    d1r, d1i = K * gr - t1r, K * gi - t1i
    # sum_k |D_k|^2 = K |g(K)|^2 - 2 Re(conj(g(K)) t1) + t2
    d2 = K * gg - 2.0 * (gr * t1r + gi * t1i) + t2
    # sum_k D_k^2 = K g(K)^2 - 2 g(K) t1 + t3
    ddr = K * g2r - 2.0 * (gr * t1r - gi * t1i) + t3r
    ddi = K * g2i - 2.0 * (gr * t1i + gi * t1r) + t3i
    return gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _solve(M, B):
    """``M^{-1} B`` by elimination with partial pivoting on real parts; ``M`` (k, k), ``B`` (k, c), both overwritten."""
    k = M.shape[0]
    c = B.shape[1]
    for col in range(k):
        piv = col
        big = abs(M[col, col].real)
        for i in range(col + 1, k):
            if abs(M[i, col].real) > big:
                big = abs(M[i, col].real)
                piv = i
        if piv != col:
            for j in range(k):
                M[col, j], M[piv, j] = M[piv, j], M[col, j]
            for j in range(c):
                B[col, j], B[piv, j] = B[piv, j], B[col, j]
        inv = 1.0 / M[col, col]
        for i in range(col + 1, k):
            f = M[i, col] * inv
            if f != 0.0:
                for j in range(col + 1, k):
                    M[i, j] -= f * M[col, j]
                for j in range(c):
                    B[i, j] -= f * B[col, j]
    # back substitution row by row, so that the inner loop runs along B's contiguous rows
    for col in range(k - 1, -1, -1):
        for i in range(col + 1, k):
            f = M[col, i]
            for j in range(c):
                B[col, j] -= f * B[i, j]
        inv = 1.0 / M[col, col]
        for j in range(c):
            B[col, j] *= inv
    return B


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def noise_terms(V, cp, sp, sums, K, dt, a, q):
    """Displacement ``(dx, dy)`` and process noise ``S`` (00, 11, 01, 02, 12, 22) of one robot's segment.

    :func:`globalcoop.model.segment_noise` for scalars: ``V`` the speed, ``cp, sp`` the cosine and sine of the
    start heading (computed by the caller: the lane kernel takes them in a loop of their own), ``sums`` the nine
    numbers of :func:`_segment_sums`, ``a = dt^2 sigma_v^2``, ``q = dt^2 sigma_w^2``.
    """
    gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi = sums
    # c = dt V e^{i phi0}
    cr, ci = dt * V * cp, dt * V * sp
    # displacement c g(K)
    dx, dy = cr * gr - ci * gi, cr * gi + ci * gr
    # sum_k e^{2 i phi_k} = e^{2 i phi0} h
    c2r, c2i = cp * cp - sp * sp, 2.0 * cp * sp
    Hr, Hi = c2r * hr - c2i * hi, c2r * hi + c2i * hr
    # sum D_k (metres) = c d1;  sum |D_k|^2 = |c|^2 d2;  sum D_k^2 = c^2 dd
    Dr, Di = cr * d1r - ci * d1i, cr * d1i + ci * d1r
    DD2 = (dt * V) ** 2 * d2
    ccr, cci = cr * cr - ci * ci, 2.0 * cr * ci
    DDr, DDi = ccr * ddr - cci * ddi, ccr * ddi + cci * ddr
    # S = [[a sum u u^T + q sum d d^T, q sum d], [q sum d^T, K q]]
    return (
        dx,
        dy,
        a * (K + Hr) / 2 + q * (DD2 - DDr) / 2,
        a * (K - Hr) / 2 + q * (DD2 + DDr) / 2,
        a * Hi / 2 - q * DDi / 2,
        -q * Di,
        q * Dr,
        K * q + 0.0 * V,
    )


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _propagate(x, j, steps, dt, sigma_v, sigma_w, P, phi, px, py, pos, ws, sums, cache):
    """Propagate one row's state over segment ``j``: move, shear ``P`` and add the segment's process noise.

    ``x`` (2nm,) is the row; ``P`` (3n, 3n), ``phi``, ``px``, ``py`` (n,) are its state, updated in place;
    ``pos`` (m, n, 2) receives the positions at this segment's ranging; ``ws`` is the row's workspace
    (:func:`_workspace`). The moment sums depend on ``theta`` alone: ``cache`` 1 stores them in ``sums``
    (m, n, 9), 2 reuses them where this row's ``theta`` is real (a complex-step row that does not perturb it).
    """
    n = phi.shape[0]
    D = 3 * n
    K = steps[j]
    a = dt * dt * sigma_v * sigma_v
    q = dt * dt * sigma_w * sigma_w
    disp, S = ws[0], ws[1]
    for r in range(n):
        V = x[2 * (j * n + r)]
        theta = dt * x[2 * (j * n + r) + 1]
        if cache == 2 and theta.imag == 0.0:
            c9 = sums[j, r]
            gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi = c9[0], c9[1], c9[2], c9[3], c9[4], c9[5], c9[6], c9[7], c9[8]
        else:
            gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi = _segment_sums(theta, K)
            if cache == 1:
                c9 = sums[j, r]
                c9[0], c9[1], c9[2], c9[3], c9[4], c9[5], c9[6], c9[7], c9[8] = gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi
        p0 = phi[r]
        disp[r, 0], disp[r, 1], S[r, 0], S[r, 1], S[r, 2], S[r, 3], S[r, 4], S[r, 5] = noise_terms(
            V, np.cos(p0), np.sin(p0), (gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi), K, dt, a, q
        )
        # phi after the segment; positions at its ranging
        phi[r] = p0 + K * theta
        px[r] += disp[r, 0]
        py[r] += disp[r, 1]
        pos[j, r, 0] = px[r]
        pos[j, r, 1] = py[r]
    # P <- A P A^T, A = prod_k F_k = [[1, 0, -dy], [0, 1, dx], [0, 0, 1]] per robot: rows, then columns
    for r in range(n):
        b = 3 * r
        dx, dy = disp[r, 0], disp[r, 1]
        for c in range(D):
            P[b, c] -= dy * P[b + 2, c]
            P[b + 1, c] += dx * P[b + 2, c]
    for r in range(n):
        b = 3 * r
        dx, dy = disp[r, 0], disp[r, 1]
        for i in range(D):
            P[i, b] -= dy * P[i, b + 2]
            P[i, b + 1] += dx * P[i, b + 2]
    # P <- P + sum_k Phi G Q G^T Phi^T, block diagonal over robots
    for r in range(n):
        b = 3 * r
        P[b, b] += S[r, 0]
        P[b + 1, b + 1] += S[r, 1]
        P[b, b + 1] += S[r, 2]
        P[b + 1, b] += S[r, 2]
        P[b, b + 2] += S[r, 3]
        P[b + 2, b] += S[r, 3]
        P[b + 1, b + 2] += S[r, 4]
        P[b + 2, b + 1] += S[r, 4]
        P[b + 2, b + 2] += S[r, 5]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def pair_table(n):
    """The unordered robot pairs ``(r, s)``, ``r < s``, in ranging order: (2, n(n-1)/2) indices."""
    pairs = np.empty((2, n * (n - 1) // 2), dtype=np.int64)
    c = 0
    for r in range(n):
        for s in range(r + 1, n):
            pairs[0, c], pairs[1, c] = r, s
            c += 1
    return pairs


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _workspace(n, dtype):
    """Scratch arrays for one row, allocated once per call: allocation, not arithmetic, is what small rows cost."""
    D = 3 * n
    npairs = n * (n - 1) // 2
    k = min(npairs, 2 * n)
    pairs = pair_table(n)
    return (
        np.empty((n, 2), dtype=dtype),  # 0: displacements
        np.empty((n, 6), dtype=dtype),  # 1: process-noise entries
        np.empty((2, npairs), dtype=dtype),  # 2: e_rs (x, y) per pair
        np.empty((max(npairs, 2 * n), D), dtype=dtype),  # 3: B = L^T E P, or E P
        np.empty((k, k), dtype=dtype),  # 4: the system matrix
        np.empty((k, D), dtype=dtype),  # 5: its right-hand side, then solution
        np.empty((D, D), dtype=dtype),  # 6: elimination for ln det
        pairs,  # 7: the unordered pairs (r, s), triu order
    )


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _downdate(P, A, C, rows):
    """``P[i, k] -= sum_u A[u, i] C[u, k]`` over ``u < rows``, on the upper triangle (``k >= i``), ``u`` in order.

    Four rows at a time, then three (a case1 update's pairs), each element still taking them in order (the same
    bits as one at a time), so that ``P`` is read and written a quarter as often: both forms of the ranging
    update end with this product.
    """
    D = P.shape[0]
    u = 0
    while u + 4 <= rows:
        for i in range(D):
            a0, a1, a2, a3 = A[u, i], A[u + 1, i], A[u + 2, i], A[u + 3, i]
            for k in range(i, D):
                p = P[i, k] - a0 * C[u, k]
                p -= a1 * C[u + 1, k]
                p -= a2 * C[u + 2, k]
                P[i, k] = p - a3 * C[u + 3, k]
        u += 4
    if u + 3 <= rows:
        for i in range(D):
            a0, a1, a2 = A[u, i], A[u + 1, i], A[u + 2, i]
            for k in range(i, D):
                p = P[i, k] - a0 * C[u, k]
                p -= a1 * C[u + 1, k]
                P[i, k] = p - a2 * C[u + 2, k]
        u += 3
    for v in range(u, rows):
        for i in range(D):
            a = A[v, i]
            for k in range(i, D):
                P[i, k] -= a * C[v, k]


#: Fleets of 6 to :data:`MAX_BLOCKED` robots take the pairs' ranges :data:`PAIR_BLOCK` pairs at a time, each
#: block an information update of its own. The same posterior (the ranges are independent, linearised at one
#: point); a block's system is small and positive definite, so it needs no pivoting and runs in vector lanes
#: (:mod:`globalcoop._lanes`). Measured at 6 to 20 robots (a side script, the figures in docs/speed.md): blocks
#: of 3, 4 and 6 within noise of each other; the blocked rows cost about what the push-through form does up to
#: 10 robots (0.85 to 1.44 x; 1.0 to 1.12 x for blocks of 4), 1.5 x at 12 and 2.5 x at 20, where the
#: push-through's 2n-sized system wins.
PAIR_BLOCK = 4

#: The largest fleet whose ranging update goes block by block; larger fleets take the push-through form.
MAX_BLOCKED = 10


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def pair_block(n):
    """How many pairs one information update takes: all of them up to 5 robots (at most ``2n`` pairs), then
    :data:`PAIR_BLOCK` up to :data:`MAX_BLOCKED` robots, 0 above (the push-through form)."""
    npairs = n * (n - 1) // 2
    if npairs <= 2 * n:
        return npairs
    return PAIR_BLOCK if n <= MAX_BLOCKED else 0


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _range_update(P, px, py, sigma_range, ws):
    """``P <- (P^-1 + H^T R^-1 H)^-1`` for all pairs' ranges (:func:`globalcoop.model.information_update`).

    Up to :data:`MAX_BLOCKED` robots as information updates of :func:`pair_block` pairs at a time (one block
    up to 5 robots), above that in the push-through form. Returns False when two robots coincide (no update is
    made).
    """
    n = px.shape[0]
    D = 3 * n
    npairs = n * (n - 1) // 2
    # one column of L per unordered pair (triu order): sqrt(2)/sigma e_rs on p_s, minus that on p_r
    ex, ey = ws[2][0], ws[2][1]
    B, M, Y = ws[3], ws[4], ws[5]
    pr, ps = ws[7][0], ws[7][1]
    scale = np.sqrt(2.0) / sigma_range
    for c in range(npairs):
        r, s = pr[c], ps[c]
        ux, uy = px[s] - px[r], py[s] - py[r]
        rho2 = ux * ux + uy * uy
        if not rho2.real > 0.0:
            return False
        f = scale / np.sqrt(rho2)
        ex[c], ey[c] = ux * f, uy * f
    G = pair_block(n)
    push = G == 0 and npairs > 0
    for c0 in range(0, 0 if push else npairs, max(G, 1)):
        g = min(G, npairs - c0)
        # B = L^T E P (g, 3n): P's rows at the first block; after it only the upper triangle is current
        for c in range(g):
            r3, s3 = 3 * pr[c0 + c], 3 * ps[c0 + c]
            lx, ly = ex[c0 + c], ey[c0 + c]
            if c0 == 0:
                for k in range(D):
                    B[c, k] = lx * (P[s3, k] - P[r3, k]) + ly * (P[s3 + 1, k] - P[r3 + 1, k])
            else:
                for k in range(D):
                    B[c, k] = lx * (P[min(s3, k), max(s3, k)] - P[min(r3, k), max(r3, k)]) + ly * (
                        P[min(s3 + 1, k), max(s3 + 1, k)] - P[min(r3 + 1, k), max(r3 + 1, k)]
                    )
        # M = I + L^T P_pp L = I + B E^T L, symmetric positive definite with eigenvalues >= 1
        for c in range(g):
            for d in range(c, g):
                r3, s3 = 3 * pr[c0 + d], 3 * ps[c0 + d]
                M[c, d] = ex[c0 + d] * (B[c, s3] - B[c, r3]) + ey[c0 + d] * (B[c, s3 + 1] - B[c, r3 + 1])
            M[c, c] += 1.0
        # M = C C^T (C lower, stored in M's lower triangle); W = C^-1 B, so that B^T M^-1 B = W^T W
        for c in range(g):
            for d in range(c):
                acc = M[d, c]
                for e in range(d):
                    acc -= M[c, e] * M[d, e]
                M[c, d] = acc / M[d, d]
            acc = M[c, c]
            for e in range(c):
                acc -= M[c, e] * M[c, e]
            M[c, c] = np.sqrt(acc)
        for c in range(g):
            inv = 1.0 / M[c, c]
            for k in range(D):
                acc = B[c, k]
                for e in range(c):
                    acc -= M[c, e] * B[e, k]
                B[c, k] = acc * inv
        # P+ = P - W^T W, upper triangle
        _downdate(P, B, B, g)
    if push:
        # push-through: P+ = P - (E P)^T (I + J P_pp)^{-1} J E P with J = L L^T (2n, 2n)
        Pp = B
        for r in range(n):
            for k in range(D):
                Pp[2 * r, k] = P[3 * r, k]
                Pp[2 * r + 1, k] = P[3 * r + 1, k]
        # Y = J E P = sum_c l_c (l_c^T E P), from each pair's four entries of l_c
        Y[:, :] = 0.0
        for c in range(npairs):
            r3, s3 = 3 * pr[c], 3 * ps[c]
            r2, s2 = 2 * pr[c], 2 * ps[c]
            for k in range(D):
                b = ex[c] * (P[s3, k] - P[r3, k]) + ey[c] * (P[s3 + 1, k] - P[r3 + 1, k])
                Y[r2, k] -= ex[c] * b
                Y[r2 + 1, k] -= ey[c] * b
                Y[s2, k] += ex[c] * b
                Y[s2 + 1, k] += ey[c] * b
        # M = I + J P_pp
        for i in range(2 * n):
            for r in range(n):
                M[i, 2 * r] = Y[i, 3 * r]
                M[i, 2 * r + 1] = Y[i, 3 * r + 1]
            M[i, i] += 1.0
        _solve(M, Y)
        # P+ = P - (E P)^T Y, upper triangle
        _downdate(P, Pp, Y, 2 * n)
    # symmetric by construction: keep the upper triangle's values (numpy symmetrises the same way to rounding)
    for i in range(D):
        for k in range(i + 1, D):
            P[k, i] = P[i, k]
    return True


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def copy2(dst, src):
    """``dst[...] = src`` for 2-D arrays of one shape: numba compiles a slice assignment's broadcasting in
    seconds, this loop in a fraction of one (the kernel's first call is mostly compilation)."""
    for i in range(dst.shape[0]):
        for k in range(dst.shape[1]):
            dst[i, k] = src[i, k]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _matmul(A, B, out):
    """``out = A B`` for small matrices (``A`` may be a transposed view).

    Each ``out[i, k]`` is ``0.0 + A[i, 0] B[0, k] + A[i, 1] B[1, k] + ...``, left to right, as a dot product
    would sum it; the loops run along ``B``'s rows (contiguous, vectorised) instead of down its columns.
    """
    for i in range(A.shape[0]):
        for k in range(B.shape[1]):
            out[i, k] = 0.0
        for u in range(A.shape[1]):
            a = A[i, u]
            for k in range(B.shape[1]):
                out[i, k] += a * B[u, k]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _logdet(P, A):
    """``ln det P`` from the pivots of an elimination without pivoting, ``A`` its scratch; NaN unless ``P > 0``."""
    D = P.shape[0]
    copy2(A, P)
    out = A[0, 0] * 0.0
    for k in range(D):
        piv = A[k, k]
        if not piv.real > 0.0:
            return out + np.nan
        out += np.log(piv)
        inv = 1.0 / piv
        for i in range(k + 1, D):
            f = A[i, k] * inv
            for j in range(k + 1, D):
                A[i, j] -= f * A[k, j]
    return out


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def violation_sums(x, pos, n, m, v_max, r_min, rho_min, goals, total, worst):
    """Per-kind sums and maxima of every constraint's positive part, on real parts."""
    for k in range(4):
        total[k] = 0.0
        worst[k] = 0.0
    for j in range(m):
        for r in range(n):
            aV = abs(x[2 * (j * n + r)].real)
            aw = abs(x[2 * (j * n + r) + 1].real)
            v = max(aV - v_max, 0.0)
            total[0] += v
            worst[0] = max(worst[0], v)
            v = max(aw * r_min - aV, 0.0)
            total[1] += v
            worst[1] = max(worst[1], v)
        for r in range(n):
            for s in range(r + 1, n):
                ux = pos[j, r, 0].real - pos[j, s, 0].real
                uy = pos[j, r, 1].real - pos[j, s, 1].real
                v = max(rho_min - math.hypot(ux, uy), 0.0)
                total[2] += v
                worst[2] = max(worst[2], v)
    for r in range(n):
        miss = math.hypot(pos[m - 1, r, 0].real - goals[r, 0], pos[m - 1, r, 1].real - goals[r, 1])
        if miss <= GOAL_TOL:
            miss = 0.0
        total[3] += miss
        worst[3] = max(worst[3], miss)


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _finite(x):
    for v in x:
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):
            return False
    return True


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _atan2(y, x):
    """``arctan2`` that carries a complex-step perturbation: the angle of the real parts plus its first-order change.

    ``d atan2 = (x dy - y dx) / (x^2 + y^2)``; ``y - Re y`` is ``i Im y`` for complex-step input and 0 for real
    input, so one expression serves both.
    """
    yr, xr = y.real, x.real
    r2 = xr * xr + yr * yr
    d = (xr * (y - yr) - yr * (x - xr)) / (r2 if r2 > 0.0 else 1.0)
    return math.atan2(yr, xr) + d


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _sinc(y):
    # sin(y) / y, the series below |y| = 1e-3 (as globalcoop.model._sinc)
    if abs(y.real) < 1e-3:
        y2 = y * y
        return 1.0 - y2 / 6.0 + y2 * y2 / 120.0
    return np.sin(y) / y


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def arc(px, py, phi, gx, gy, K, dt):
    """Constant ``(V, w)`` whose ``K``-step rollout from ``(px, py, phi)`` ends on ``(gx, gy)`` (model.arc_inputs)."""
    dx, dy = gx - px, gy - py
    c, s = np.cos(phi), np.sin(phi)
    # no turn when there is nothing to cover: the angle of a rounding-sized displacement is noise
    there = dx.real**2 + dy.real**2 <= (1e-12 * (1.0 + abs(px.real))) ** 2
    # alpha = arg(dz e^{-i phi}); theta = 2 alpha / (K - 1)
    alpha = 0.0 * dx if there else _atan2(dy * c - dx * s, dx * c + dy * s)
    theta = 2.0 * alpha / (K - 1) if K > 1 else 0.0 * alpha
    # V = |dz| / (dt |sin(K theta/2) / sin(theta/2)|)
    dist = np.sqrt(dx * dx + dy * dy + 0.0)
    ratio = K * _sinc(K * theta / 2.0) / _sinc(theta / 2.0)
    return dist / (dt * (-ratio if ratio.real < 0.0 else ratio)), theta / dt


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def unpack_params(params):
    """``dt, sigma_v, sigma_w, sigma_range, v_max, r_min, rho_min`` from :func:`scenario_arrays`'s ``params``."""
    return params[0], params[1], params[2], params[3], params[4], params[5], params[6]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def dims(X, starts, steps):
    """Rows ``N`` and their length ``d``, robots ``n``, segments ``m``, the state's ``3n``, the full inputs'
    ``2nm``, and where the last segment's inputs start, ``2n(m - 1)``."""
    N, d = X.shape
    n, m = starts.shape[0], steps.shape[0]
    return N, d, n, m, 3 * n, 2 * n * m, 2 * n * (m - 1)


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def refused_row(X, i, U, total, worst):
    """Row ``i`` is not finite: its inputs as given with a NaN solved segment, violations ``inf``."""
    d = X.shape[1]
    for k in range(d):
        U[i, k] = X[i, k]
    for k in range(d, U.shape[1]):
        U[i, k] = np.nan
    for k in range(total.shape[1]):
        total[i, k] = np.inf
        worst[i, k] = np.inf


@njit(cache=True, error_model="numpy", fastmath=FAST)
def forward_rows(X, starts, goals, steps, params, P0, covs, share, repair):
    """Cost (N,), ranging positions (N, m, n, 2), violation sums and maxima (N, 4) and full inputs of every row.

    Parameters
    ----------
    X : ndarray, shape (N, 2nm), or (N, 2n(m-1)) with ``repair``; float64 or complex128
    starts, goals, steps, params, P0
        The scenario (:func:`scenario_arrays`): ``(n, 3)``, ``(n, 2)``, ``(m,)``,
        ``(dt, sigma_v, sigma_w, sigma_range, v_max, r_min, rho_min)`` and ``(3n, 3n)``.
    covs : ndarray, shape (N, m, 3n, 3n) or (0, 0, 0, 0)
        Receives ``P`` after every ranging, unless empty.
    share : bool
        Look for a complex-step batch (one real part in every row) and start each row at its first
        perturbed segment.
    repair : bool
        Solve the last segment onto the goals from the pose the others reach (docs/model.md, repair).

    Returns
    -------
    cost, positions, total, worst, U
        ``U`` (N, 2nm): the full inputs evaluated. Non-finite rows get cost and violations ``inf`` and a NaN
        last segment under repair; their positions are those of the zero row.
    """
    dt, sigma_v, sigma_w, sigma_range, v_max, r_min, rho_min = unpack_params(params)
    N, d, n, m, D, full, last = dims(X, starts, steps)
    keep = covs.shape[0] > 0
    cost = np.empty(N, dtype=X.dtype)
    pos = np.zeros((N, m, n, 2), dtype=X.dtype)
    total = np.empty((N, 4))
    worst = np.empty((N, 4))
    U = np.empty((N, full), dtype=X.dtype)
    ws = _workspace(n, X.dtype)
    P = np.empty((D, D), dtype=X.dtype)
    st = np.empty((3, n), dtype=X.dtype)  # phi, x, y of every robot
    u = np.empty(full, dtype=X.dtype)
    # a complex-step batch shares one real part: run it once and keep its state at each segment's start
    shared = share and N > 1 and not keep
    if shared:
        for i in range(1, N):
            for k in range(d):
                if X[i, k].real != X[0, k].real:
                    shared = False
    mb = m if shared else 0  # the shared state's arrays, empty unless used
    base_P = np.empty((mb + 1, D, D), dtype=X.dtype)
    base_st = np.empty((mb + 1, 3, n), dtype=X.dtype)
    base_pos = np.zeros((mb, n, 2), dtype=X.dtype)
    base_ok = np.ones(mb + 1, dtype=np.bool_)
    base_u = np.zeros(full, dtype=X.dtype)
    sums = np.empty((mb, n, 9), dtype=X.dtype)
    if shared:
        for k in range(d):
            base_u[k] = X[0, k].real
        shared = _finite(base_u)
    if shared:
        _reset(P, st, P0, starts)
        for j in range(m):
            copy2(base_P[j], P)
            copy2(base_st[j], st)
            if repair and j == m - 1:
                _repair(base_u, st, goals, steps[m - 1], dt, last)
            # propagate, then range (each called here, not through a helper: every level of calls is one more
            # optimisation of the code below it, and compilation is most of the kernel's first call)
            _propagate(base_u, j, steps, dt, sigma_v, sigma_w, P, st[0], st[1], st[2], base_pos, ws, sums, np.int64(1))
            ranged = _range_update(P, st[1], st[2], sigma_range, ws)
            base_ok[j + 1] = base_ok[j] and ranged
        copy2(base_P[m], P)
    cache = 2 if shared else 0
    for i in range(N):
        ok = _finite(X[i])
        for k in range(d):
            u[k] = X[i, k] if ok else 0.0
        # the first segment this row perturbs; before it, the shared real state holds
        j0 = 0
        if shared and ok:
            j0 = m
            for k in range(d):
                if X[i, k].imag != 0.0:
                    j0 = k // (2 * n)
                    break
            ok = base_ok[j0]
        if j0 > 0:
            copy2(P, base_P[j0])
            copy2(st, base_st[j0])
            for j in range(j0):
                copy2(pos[i, j], base_pos[j])
            if j0 == m:
                for k in range(last, full):
                    u[k] = base_u[k]
        else:
            _reset(P, st, P0, starts)
        for j in range(j0, m):
            if repair and j == m - 1:
                _repair(u, st, goals, steps[m - 1], dt, last)
            _propagate(u, j, steps, dt, sigma_v, sigma_w, P, st[0], st[1], st[2], pos[i], ws, sums, cache)
            ranged = _range_update(P, st[1], st[2], sigma_range, ws)
            ok = ok and ranged
            if keep:
                copy2(covs[i, j], P)
        c = _logdet(P, ws[6]) if ok else P[0, 0] * 0.0 + np.inf
        if not (math.isfinite(c.real) and math.isfinite(c.imag)):
            c = P[0, 0] * 0.0 + np.inf
        cost[i] = c
        if _finite(X[i]):
            U[i] = u
            violation_sums(u, pos[i], n, m, v_max, r_min, rho_min, goals, total[i], worst[i])
        else:
            refused_row(X, i, U, total, worst)
    return cost, pos, total, worst, U


@njit(cache=True, error_model="numpy", fastmath=FAST)
def judge(cost, total, worst, tolerances, weight):
    """What an optimiser sees of a batch, in one pass (``TrajectoryProblem.penalised``'s numpy, the same bits).

    ``cost`` (N,), ``total`` and ``worst`` (N, k) the violations' sums and maxima, ``tolerances`` (k,).
    Returns the objective ``cost + weight * violation`` (N,), the violation (N,) (the sum of ``total``,
    left to right as numpy sums four numbers), the excess ``worst - tolerances`` (N, k) and strict
    feasibility (N,); NaN counts as ``inf``.
    """
    N, k = total.shape
    objective = np.empty(N)
    violation = np.empty(N)
    excess = np.empty((N, k))
    feasible = np.empty(N, dtype=np.bool_)
    for i in range(N):
        acc = 0.0
        for c in range(k):
            acc += total[i, c]
        v = np.inf if math.isnan(acc) else acc
        violation[i] = v
        o = cost[i] + weight * v
        objective[i] = np.inf if math.isnan(o) else o
        ok = math.isfinite(cost[i])
        for c in range(k):
            w = worst[i, c]
            e = (np.inf if math.isnan(w) else w) - tolerances[c]
            excess[i, c] = e
            ok = ok and e <= 0.0
        feasible[i] = ok
    return objective, violation, excess, feasible


@njit(cache=True, error_model="numpy", fastmath=FAST)
def forward_real(X, starts, goals, steps, params, P0, covs, repair):
    """:func:`forward_rows` for real rows, without its complex-step sharing: the same operations, the same bits.

    The evaluator's row kernel for real batches (a complex batch goes to :func:`forward_rows`). Compiled
    alone, it is a third of the first call's compilation that ``forward_rows`` is.
    """
    dt, sigma_v, sigma_w, sigma_range, v_max, r_min, rho_min = unpack_params(params)
    N, d, n, m, D, full, last = dims(X, starts, steps)
    keep = covs.shape[0] > 0
    cost = np.empty(N)
    pos = np.zeros((N, m, n, 2))
    total = np.empty((N, 4))
    worst = np.empty((N, 4))
    U = np.empty((N, full))
    ws = _workspace(n, X.dtype)
    P = np.empty((D, D))
    st = np.empty((3, n))
    u = np.empty(full)
    nosums = np.zeros((0, 0, 9))
    for i in range(N):
        ok = _finite(X[i])
        for k in range(d):
            u[k] = X[i, k] if ok else 0.0
        _reset(P, st, P0, starts)
        for j in range(m):
            if repair and j == m - 1:
                _repair(u, st, goals, steps[m - 1], dt, last)
            _propagate(u, j, steps, dt, sigma_v, sigma_w, P, st[0], st[1], st[2], pos[i], ws, nosums, np.int64(0))
            ranged = _range_update(P, st[1], st[2], sigma_range, ws)
            ok = ok and ranged
            if keep:
                copy2(covs[i, j], P)
        c = _logdet(P, ws[6]) if ok else np.inf
        cost[i] = c if math.isfinite(c) else np.inf
        if _finite(X[i]):
            for k in range(full):
                U[i, k] = u[k]
            violation_sums(u, pos[i], n, m, v_max, r_min, rho_min, goals, total[i], worst[i])
        else:
            refused_row(X, i, U, total, worst)
    return cost, pos, total, worst, U


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _reset(P, st, P0, starts):
    copy2(P, P0)
    for r in range(starts.shape[0]):
        st[0, r], st[1, r], st[2, r] = starts[r, 2], starts[r, 0], starts[r, 1]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _repair(u, st, goals, K, dt, last):
    # the last segment's (V, w) per robot, from the pose the earlier segments reach
    for r in range(goals.shape[0]):
        u[last + 2 * r], u[last + 2 * r + 1] = arc(st[1, r], st[2, r], st[0, r], goals[r, 0], goals[r, 1], K, dt)


def scenario_arrays(scenario) -> tuple:
    """The arguments of :func:`forward_rows` that describe ``scenario``, in the types the kernel is compiled for."""
    sc = scenario
    params = np.array([sc.dt, sc.sigma_v, sc.sigma_w, sc.sigma_range, sc.v_max, sc.r_min, sc.rho_min], dtype=float)
    return (
        np.ascontiguousarray(sc.starts, dtype=float),
        np.ascontiguousarray(sc.goals, dtype=float),
        np.asarray(sc.steps, dtype=np.int64),
        params,
        np.ascontiguousarray(sc.P0, dtype=float),
    )


def decision_columns(n: int, free: int) -> np.ndarray:
    """Robot k's decision variables, (n, 2 free) int64: (V, w) of each free segment, ``x[2 (j n + k) + {0, 1}]``."""
    seg = np.arange(free)[None, :, None] * n + np.arange(n)[:, None, None]
    return (2 * seg + np.arange(2)).reshape(n, 2 * free)


# ----------------------------------------------------------------------------------------------------------------
# Exact gradients by the adjoint method: one forward pass that keeps every segment's state, one backward pass.
# Each segment's closed forms are differentiated locally by complex step on a handful of scalars (one robot's
# displacement and noise in three directions; the repair's arc in three); the matrix recursion is differentiated
# by hand. The work is a few forward passes, whatever the number of inputs.

#: Complex-step size of the local derivatives (no subtraction is involved, so any tiny step is exact).
_H = 1e-30


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _local_jacobian(V, theta, p0, K, dt, a, q, out):
    """``out`` (8, 3) = d(dx, dy, S00, S11, S01, S02, S12, S22) / d(V, theta, phi0) of one robot's segment."""
    s = _segment_sums(theta, K)
    # as complex numbers with zero imaginary parts: the same values, and one compiled noise_terms instead of two
    sums = (s[0] + 0j, s[1] + 0j, s[2] + 0j, s[3] + 0j, s[4] + 0j, s[5] + 0j, s[6] + 0j, s[7] + 0j, s[8] + 0j)
    sums_c = _segment_sums(theta + 1j * _H, K)
    for col in range(3):
        if col == 0:
            vals = noise_terms(V + 1j * _H, np.cos(p0 + 0j), np.sin(p0 + 0j), sums, K, dt, a, q)
        elif col == 1:
            vals = noise_terms(V + 0j, np.cos(p0 + 0j), np.sin(p0 + 0j), sums_c, K, dt, a, q)
        else:
            vals = noise_terms(V + 0j, np.cos(p0 + 1j * _H), np.sin(p0 + 1j * _H), sums, K, dt, a, q)
        for row in range(8):
            out[row, col] = vals[row].imag / _H


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _arc_jacobian(px, py, phi, gx, gy, K, dt, out):
    """``out`` (2, 3) = d(V, w) / d(px, py, phi) of :func:`arc`."""
    for col in range(3):
        zx = px + (1j * _H if col == 0 else 0j)
        zy = py + (1j * _H if col == 1 else 0j)
        zp = phi + (1j * _H if col == 2 else 0j)
        V, w = arc(zx, zy, zp, gx + 0j, gy + 0j, K, dt)
        out[0, col], out[1, col] = V.imag / _H, w.imag / _H


@njit(cache=True, error_model="numpy", fastmath=FAST)
def gradient_row(x, starts, goals, steps, params, P0, repair):
    """Cost, its exact gradient and the Jacobians the smooth constraints need, for one real row.

    Parameters
    ----------
    x : ndarray, shape (d,)
        ``d = 2nm``, or ``2n(m-1)`` with ``repair``.
    starts, goals, steps, params, P0, repair
        As :func:`forward_rows`.

    Returns
    -------
    cost : float
        ``ln det P_m``, ``inf`` if degenerate.
    grad : ndarray, shape (d,)
        ``d cost / d x`` (NaN if degenerate).
    U : ndarray, shape (2nm,)
        The full inputs (with the solved last segment under repair).
    pos : ndarray, shape (m, n, 2)
        Positions at each ranging.
    dpos : ndarray, shape (m, n, 2, d)
        ``d pos / d x``.
    dlast : ndarray, shape (2n, d)
        ``d U_last / d x`` of the solved segment (zeros without repair).
    total, worst : ndarray, shape (4,)
        The violations, as :func:`forward_rows`.
    """
    dt, sigma_v, sigma_w, sigma_range = params[0], params[1], params[2], params[3]
    v_max, r_min, rho_min = params[4], params[5], params[6]
    d = x.shape[0]
    n = starts.shape[0]
    m = steps.shape[0]
    D = 3 * n
    n2 = 2 * n
    last = 2 * n * (m - 1)
    npairs = n * (n - 1) // 2
    a = dt * dt * sigma_v * sigma_v
    q = dt * dt * sigma_w * sigma_w
    ws = _workspace(n, x.dtype)
    pr, ps = ws[7][0], ws[7][1]
    finite = _finite(x)
    U = np.zeros(2 * n * m)
    if finite:
        for k in range(d):
            U[k] = x[k]
    # ------------------------------------------------------------------ forward, keeping each segment's state
    Pa = np.empty((m, D, D))  # P after each ranging
    head = np.empty((m, n))  # heading at each segment's start
    disp = np.empty((m, n, 2))
    Jl = np.empty((m, n, 8, 3))
    arcJ = np.zeros((n, 2, 3))
    pos = np.zeros((m, n, 2))
    st = np.empty((3, n))
    P = np.empty((D, D))
    nosums = np.zeros((0, 0, 9))
    _reset(P, st, P0, starts)
    ok = finite
    for j in range(m):
        K = steps[j]
        if repair and j == m - 1:
            _repair(U, st, goals, K, dt, last)
            for r in range(n):
                _arc_jacobian(st[1, r], st[2, r], st[0, r], goals[r, 0], goals[r, 1], K, dt, arcJ[r])
        for r in range(n):
            head[j, r] = st[0, r]
            _local_jacobian(U[2 * (j * n + r)], dt * U[2 * (j * n + r) + 1], st[0, r], K, dt, a, q, Jl[j, r])
        _propagate(U, j, steps, dt, sigma_v, sigma_w, P, st[0], st[1], st[2], pos, ws, nosums, np.int64(0))
        copy2(disp[j], ws[0])
        ok = _range_update(P, st[1], st[2], sigma_range, ws) and ok
        copy2(Pa[j], P)
    total = np.empty(4)
    worst = np.empty(4)
    if finite:
        violation_sums(U, pos, n, m, v_max, r_min, rho_min, goals, total, worst)
    else:
        U[d:] = np.nan
        total[:] = np.inf
        worst[:] = np.inf
    grad = np.full(d, np.nan)
    dpos = np.zeros((m, n, 2, d))
    dlast = np.zeros((n2, d))
    cost = _logdet(P, ws[6]) if ok else np.inf
    if not (ok and math.isfinite(cost)):
        return np.inf, grad, U, pos, dpos, dlast, total, worst
    # ------------------------------------------------------------------ backward
    # d ln det P_m / d P_m = P_m^-1
    Pbar = np.eye(D)
    _solve(P.copy(), Pbar)
    gV = np.zeros((m, n))
    gth = np.zeros((m, n))
    psum = np.zeros((n, 2))  # adjoint of the positions, summed over this and every later ranging
    phisum = np.zeros(n)  # adjoint of the start headings of later segments
    Q = np.empty((D, n2))
    v = np.empty(D)
    G = np.empty((D, n2))
    R = np.empty((n2, D))
    Hb = np.empty((n2, n2))
    Ybar = np.empty((D, D))
    scale = np.sqrt(2.0) / sigma_range
    rows = np.empty(n2, dtype=np.int64)  # E: the position rows of P
    for u in range(n2):
        rows[u] = 3 * (u // 2) + u % 2
    for j in range(m - 1, -1, -1):
        Pj = Pa[j]
        # P = (Y^-1 + E^T J E)^-1 with J = sum_c l_c l_c^T. Q = P E^T J (D, 2n)
        Q[:, :] = 0.0
        for c in range(npairs):
            r3, s3, r2, s2 = 3 * pr[c], 3 * ps[c], 2 * pr[c], 2 * ps[c]
            ux, uy = pos[j, ps[c], 0] - pos[j, pr[c], 0], pos[j, ps[c], 1] - pos[j, pr[c], 1]
            rho = np.sqrt(ux * ux + uy * uy)
            lx, ly = scale * ux / rho, scale * uy / rho
            for i in range(D):  # P is symmetric to the bit (its upper triangle copied): rows, not columns
                v[i] = lx * (Pj[s3, i] - Pj[r3, i]) + ly * (Pj[s3 + 1, i] - Pj[r3 + 1, i])
            for i in range(D):
                Q[i, r2] -= lx * v[i]
                Q[i, r2 + 1] -= ly * v[i]
                Q[i, s2] += lx * v[i]
                Q[i, s2 + 1] += ly * v[i]
        # dP = P Y^-1 dY Y^-1 P - P dH P: Hbar = -(P Pbar P)[pos, pos]; Ybar = T^T Pbar T, T = P Y^-1 = I - Q E
        for u in range(n2):  # R = P[pos, :] Pbar, summed as _matmul does (the same bits, along rows)
            for k in range(D):
                R[u, k] = 0.0
            for i in range(D):
                a = Pj[rows[u], i]
                for k in range(D):
                    R[u, k] += a * Pbar[i, k]
        for u in range(n2):
            for w_ in range(n2):
                acc = 0.0
                for k in range(D):
                    acc += R[u, k] * Pj[rows[w_], k]
                Hb[u, w_] = -acc
        # each pair adds l^T Hbar l = (2 / sigma^2) e^T Gc e, e = (p_s - p_r) / rho; d e / d u = (I - e e^T) / rho
        for c in range(npairs):
            r2, s2 = 2 * pr[c], 2 * ps[c]
            ux, uy = pos[j, ps[c], 0] - pos[j, pr[c], 0], pos[j, ps[c], 1] - pos[j, pr[c], 1]
            rho = np.sqrt(ux * ux + uy * uy)
            ex, ey = ux / rho, uy / rho
            g00 = Hb[s2, s2] + Hb[r2, r2] - Hb[s2, r2] - Hb[r2, s2]
            g11 = Hb[s2 + 1, s2 + 1] + Hb[r2 + 1, r2 + 1] - Hb[s2 + 1, r2 + 1] - Hb[r2 + 1, s2 + 1]
            g01 = Hb[s2, s2 + 1] + Hb[r2, r2 + 1] - Hb[s2, r2 + 1] - Hb[r2, s2 + 1]
            g10 = Hb[s2 + 1, s2] + Hb[r2 + 1, r2] - Hb[s2 + 1, r2] - Hb[r2 + 1, s2]
            k2 = scale * scale
            fx = k2 * (2.0 * g00 * ex + (g01 + g10) * ey)
            fy = k2 * ((g01 + g10) * ex + 2.0 * g11 * ey)
            proj = fx * ex + fy * ey
            bx, by = (fx - proj * ex) / rho, (fy - proj * ey) / rho
            psum[ps[c], 0] += bx
            psum[ps[c], 1] += by
            psum[pr[c], 0] -= bx
            psum[pr[c], 1] -= by
        # Ybar = T^T Pbar T = W - E^T Q^T W with W = Pbar - (Pbar Q) E
        _matmul(Pbar, Q, G)
        copy2(Ybar, Pbar)
        for i in range(D):
            for u in range(n2):
                Ybar[i, rows[u]] -= G[i, u]
        _matmul(Q.T, Ybar, R)
        for u in range(n2):
            for k in range(D):
                Ybar[rows[u], k] -= R[u, k]
        for i in range(D):
            for k in range(i + 1, D):
                Ybar[i, k] = Ybar[k, i] = 0.5 * (Ybar[i, k] + Ybar[k, i])
        # Y = A Pprev A^T + S; A = I except A[b, b+2] = -dy, A[b+1, b+2] = dx per robot.
        # d/dA tr(Ybar^T A Pprev A^T) = 2 Ybar A Pprev, read at those two entries per robot
        Pprev = Pa[j - 1] if j > 0 else P0
        for r in range(n):
            b = 3 * r
            acc_x = 0.0
            acc_y = 0.0
            for k in range(D):
                kb = 3 * (k // 3)
                col = Pprev[k, b + 2]  # (A Pprev)[k, b + 2]
                if k % 3 == 0:
                    col -= disp[j, k // 3, 1] * Pprev[kb + 2, b + 2]
                elif k % 3 == 1:
                    col += disp[j, k // 3, 0] * Pprev[kb + 2, b + 2]
                acc_x += Ybar[b + 1, k] * col
                acc_y += Ybar[b, k] * col
            # displacement adjoint: the shear's, and every ranging from this one on
            out = (
                2.0 * acc_x + psum[r, 0],
                -2.0 * acc_y + psum[r, 1],
                Ybar[b, b],
                Ybar[b + 1, b + 1],
                2.0 * Ybar[b, b + 1],
                2.0 * Ybar[b, b + 2],
                2.0 * Ybar[b + 1, b + 2],
                Ybar[b + 2, b + 2],
            )
            gv, gt, gp = 0.0, 0.0, 0.0
            for row in range(8):
                gv += out[row] * Jl[j, r, row, 0]
                gt += out[row] * Jl[j, r, row, 1]
                gp += out[row] * Jl[j, r, row, 2]
            gV[j, r] = gv
            # phi0 of every later segment grows by K_j theta_j
            gth[j, r] = gt + steps[j] * phisum[r]
            phisum[r] += gp
        # Pbar_prev = A^T Ybar A: columns b+2 += -dy col b + dx col b+1, then the same on rows
        for r in range(n):
            b = 3 * r
            dx, dy = disp[j, r, 0], disp[j, r, 1]
            for i in range(D):
                Ybar[i, b + 2] += -dy * Ybar[i, b] + dx * Ybar[i, b + 1]
        for r in range(n):
            b = 3 * r
            dx, dy = disp[j, r, 0], disp[j, r, 1]
            for k in range(D):
                Ybar[b + 2, k] += -dy * Ybar[b, k] + dx * Ybar[b + 1, k]
        copy2(Pbar, Ybar)
        if repair and j == m - 1:
            # U_last = arc(pose after segment m-1): onto that pose's position and heading
            for r in range(n):
                for col in range(3):
                    g = arcJ[r, 0, col] * gV[j, r] + arcJ[r, 1, col] * dt * gth[j, r]
                    if col < 2:
                        psum[r, col] += g
                    else:
                        phisum[r] += g
    for j in range(m - 1 if repair else m):
        for r in range(n):
            grad[2 * (j * n + r)] = gV[j, r]
            grad[2 * (j * n + r) + 1] = dt * gth[j, r]
    # ------------------------------------------------------------------ positions' Jacobian, forward mode
    # p_r(j) = p_r(0) + sum_{i<=j} disp_ri(V_ri, theta_ri, phi0_ri), phi0_ri = phi_r + sum_{i'<i} K_i' theta_ri'
    free = m - 1 if repair else m
    for r in range(n):
        for i in range(free):
            kV, kw = 2 * (i * n + r), 2 * (i * n + r) + 1
            for c in range(2):
                turned = 0.0  # sum over i < i2 <= j of d disp_{r i2} / d phi0
                for j in range(i, free):
                    if j > i:
                        turned += Jl[j, r, c, 2]
                    dpos[j, r, c, kV] = Jl[i, r, c, 0]
                    dpos[j, r, c, kw] = dt * (Jl[i, r, c, 1] + steps[i] * turned)
        if repair:
            # the solved segment: (V, w)_last = arc(p_r(m-2), phi0_last), then its own displacement
            L = m - 1
            for k in range(d):
                if (k // 2) % n != r:
                    continue
                i = k // (2 * n)
                dpx, dpy = dpos[L - 1, r, 0, k], dpos[L - 1, r, 1, k]
                dphi = steps[i] * dt if k % 2 == 1 else 0.0
                dVl = arcJ[r, 0, 0] * dpx + arcJ[r, 0, 1] * dpy + arcJ[r, 0, 2] * dphi
                dwl = arcJ[r, 1, 0] * dpx + arcJ[r, 1, 1] * dpy + arcJ[r, 1, 2] * dphi
                dlast[2 * r, k], dlast[2 * r + 1, k] = dVl, dwl
                for c in range(2):
                    dpos[L, r, c, k] = (
                        dpos[L - 1, r, c, k] + Jl[L, r, c, 0] * dVl + Jl[L, r, c, 1] * dt * dwl + Jl[L, r, c, 2] * dphi
                    )
    return cost, grad, U, pos, dpos, dlast, total, worst


@njit(cache=True, error_model="numpy", fastmath=FAST)
def smooth_constraints_row(U, pos, dpos, dlast, cols, params, repair):
    """The smooth constraints of one point and their Jacobians, filled from each robot's own columns.

    Inequalities ``>= 0``: ``v_max^2 - V^2`` and ``V^2 - r_min^2 w^2`` per segment and robot, then
    ``rho_rs^2 - rho_min^2`` per ranging and pair; equalities (without ``repair``): the final position minus
    the goal. Robot ``k``'s inputs and positions depend on its own decision variables ``cols[k]`` alone, so
    each row of a Jacobian has at most two robots' columns: O(n^2) work, not O(n^3).

    Parameters
    ----------
    U : ndarray, shape (2nm,)
    pos, dpos, dlast
        As :func:`gradient_row`.
    cols : ndarray, shape (n, q)
        Robot ``k``'s decision variables.
    params : ndarray
        As :func:`forward_rows` (``v_max``, ``r_min``, ``rho_min`` are used).
    repair : bool

    Returns
    -------
    g : ndarray, shape (2mn + m n(n-1)/2,)
    g_jac : ndarray, shape (len(g), d)
    """
    v_max, r_min, rho_min = params[4], params[5], params[6]
    m, n = pos.shape[0], pos.shape[1]
    d = dpos.shape[3]
    npairs = n * (n - 1) // 2
    free = m - 1 if repair else m
    rows = 2 * m * n + m * npairs
    g = np.empty(rows)
    J = np.zeros((rows, d))
    for j in range(m):
        for k in range(n):
            V, w = U[2 * (j * n + k)], U[2 * (j * n + k) + 1]
            a, b = j * n + k, m * n + j * n + k
            # v_max^2 - V^2 and V^2 - r_min^2 w^2
            g[a] = v_max * v_max - V * V
            g[b] = V * V - r_min * r_min * w * w
            if j < free:  # a free segment: its own two variables
                cV, cw = 2 * (j * n + k), 2 * (j * n + k) + 1
                if cV < d:
                    J[a, cV] = -2.0 * V
                    J[b, cV] = 2.0 * V
                    J[b, cw] = -2.0 * r_min * r_min * w
            else:  # the solved segment: through the repair
                for q in range(cols.shape[1]):
                    c = cols[k, q]
                    dV, dw = dlast[2 * k, c], dlast[2 * k + 1, c]
                    J[a, c] = -2.0 * V * dV
                    J[b, c] = 2.0 * V * dV - 2.0 * r_min * r_min * w * dw
    row = 2 * m * n
    for j in range(m):
        for r in range(n):
            for s in range(r + 1, n):
                ux, uy = pos[j, r, 0] - pos[j, s, 0], pos[j, r, 1] - pos[j, s, 1]
                # rho_rs^2 - rho_min^2
                g[row] = ux * ux + uy * uy - rho_min * rho_min
                for q in range(cols.shape[1]):
                    c = cols[r, q]
                    J[row, c] = 2.0 * (ux * dpos[j, r, 0, c] + uy * dpos[j, r, 1, c])
                    c = cols[s, q]
                    J[row, c] = -2.0 * (ux * dpos[j, s, 0, c] + uy * dpos[j, s, 1, c])
                row += 1
    return g, J
