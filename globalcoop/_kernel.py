"""The evaluator's compiled kernel: the closed forms of :mod:`globalcoop.model`, one row at a time.

The maths is that of :mod:`globalcoop.model` (docs/model.md), line for line:
the moment sums by binary doubling, the shear, the block-diagonal process
noise, the information update through the smaller of the pair and position
systems, ``ln det`` from the pivots of an elimination. What changes is the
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

#: LLVM may fuse multiply-adds and reorder sums (rounding-level changes), but never assume away inf or NaN:
#: degenerate rows are detected by them.
_FAST = {"contract", "reassoc", "nsz", "arcp"}

#: Goal misses below this [m] are rounding, not violation (as in the numpy path).
GOAL_TOL = 1e-9


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _combine(a, b):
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _segment_sums(theta, K):
    """``g, d1, d2, dd, h`` of :func:`globalcoop.model.segment_sums` for one scalar ``theta``."""
    z = theta * 0.0
    one = z + 1.0
    acc = (0, one, z, z, z, z, z, z, z, z, z, z)
    # E = e^{i theta} as a pair: cos and sin of a complex-step theta are analytic
    blk = (1, np.cos(theta), np.sin(theta), one, z, z, z, z, z, z, one, z)
    k = K
    while True:
        if k & 1:
            acc = _combine(acc, blk)
        k >>= 1
        if k == 0:
            break
        blk = _combine(blk, blk)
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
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
    for col in range(k - 1, -1, -1):
        inv = 1.0 / M[col, col]
        for j in range(c):
            s = B[col, j]
            for i in range(col + 1, k):
                s -= M[col, i] * B[i, j]
            B[col, j] = s * inv
    return B


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _segment(x, j, steps, dt, sigma_v, sigma_w, sigma_range, P, phi, px, py, pos, ws):
    """Advance one row's state over segment ``j``: propagate, add noise, range. Returns False if degenerate.

    ``x`` (2nm,) is the row; ``P`` (3n, 3n), ``phi``, ``px``, ``py`` (n,) are its state, updated in place;
    ``pos`` (m, n, 2) receives the positions at this segment's ranging; ``ws`` is the row's workspace
    (:func:`_workspace`).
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
        gr, gi, d1r, d1i, d2, ddr, ddi, hr, hi = _segment_sums(theta, K)
        p0 = phi[r]
        cp, sp = np.cos(p0), np.sin(p0)
        # c = dt V e^{i phi0}
        cr, ci = dt * V * cp, dt * V * sp
        # displacement c g(K)
        disp[r, 0], disp[r, 1] = cr * gr - ci * gi, cr * gi + ci * gr
        # sum_k e^{2 i phi_k} = e^{2 i phi0} h
        c2r, c2i = cp * cp - sp * sp, 2.0 * cp * sp
        Hr, Hi = c2r * hr - c2i * hi, c2r * hi + c2i * hr
        # sum D_k (metres) = c d1;  sum |D_k|^2 = |c|^2 d2;  sum D_k^2 = c^2 dd
        Dr, Di = cr * d1r - ci * d1i, cr * d1i + ci * d1r
        DD2 = (dt * V) ** 2 * d2
        ccr, cci = cr * cr - ci * ci, 2.0 * cr * ci
        DDr, DDi = ccr * ddr - cci * ddi, ccr * ddi + cci * ddr
        # S = [[a sum u u^T + q sum d d^T, q sum d], [q sum d^T, K q]]: entries 00, 11, 01, 02, 12, 22
        S[r, 0] = a * (K + Hr) / 2 + q * (DD2 - DDr) / 2
        S[r, 1] = a * (K - Hr) / 2 + q * (DD2 + DDr) / 2
        S[r, 2] = a * Hi / 2 - q * DDi / 2
        S[r, 3] = -q * Di
        S[r, 4] = q * Dr
        S[r, 5] = K * q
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
    return _range_update(P, px, py, sigma_range, ws)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _workspace(n, dtype):
    """Scratch arrays for one row, allocated once per call: allocation, not arithmetic, is what small rows cost."""
    D = 3 * n
    npairs = n * (n - 1) // 2
    k = min(npairs, 2 * n)
    pairs = np.empty((2, npairs), dtype=np.int64)
    c = 0
    for r in range(n):
        for s in range(r + 1, n):
            pairs[0, c], pairs[1, c] = r, s
            c += 1
    return (
        np.empty((n, 2), dtype=dtype),  # 0: displacements
        np.empty((n, 6), dtype=dtype),  # 1: process-noise entries
        np.empty((2, npairs), dtype=dtype),  # 2: e_rs (x, y) per pair
        np.empty((max(npairs, 2 * n), D), dtype=dtype),  # 3: B = L^T E P, or E P
        np.empty((k, k), dtype=dtype),  # 4: the system matrix
        np.empty((k, D), dtype=dtype),  # 5: its right-hand side, then solution
        np.empty((2 * n, 2 * n), dtype=dtype),  # 6: J = L L^T
        np.empty((D, D), dtype=dtype),  # 7: elimination for ln det
        pairs,  # 8: the unordered pairs (r, s), triu order
    )


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _range_update(P, px, py, sigma_range, ws):
    """``P <- (P^-1 + H^T R^-1 H)^-1`` for all pairs' ranges (:func:`globalcoop.model.information_update`).

    Returns False when two robots coincide (no update is made).
    """
    n = px.shape[0]
    D = 3 * n
    npairs = n * (n - 1) // 2
    # one column of L per unordered pair (triu order): sqrt(2)/sigma e_rs on p_s, minus that on p_r
    ex, ey = ws[2][0], ws[2][1]
    B, M, Y, J = ws[3], ws[4], ws[5], ws[6]
    pr, ps = ws[8][0], ws[8][1]
    scale = np.sqrt(2.0) / sigma_range
    for c in range(npairs):
        r, s = pr[c], ps[c]
        ux, uy = px[s] - px[r], py[s] - py[r]
        rho2 = ux * ux + uy * uy
        if not rho2.real > 0.0:
            return False
        f = scale / np.sqrt(rho2)
        ex[c], ey[c] = ux * f, uy * f
    if npairs <= 2 * n:
        # B = L^T E P (pairs, 3n)
        for c in range(npairs):
            r3, s3 = 3 * pr[c], 3 * ps[c]
            for k in range(D):
                B[c, k] = ex[c] * (P[s3, k] - P[r3, k]) + ey[c] * (P[s3 + 1, k] - P[r3 + 1, k])
        # M = I + L^T P_pp L = I + B E^T L, symmetric positive definite with eigenvalues >= 1
        for c in range(npairs):
            for d in range(c, npairs):
                r3, s3 = 3 * pr[d], 3 * ps[d]
                M[c, d] = ex[d] * (B[c, s3] - B[c, r3]) + ey[d] * (B[c, s3 + 1] - B[c, r3 + 1])
            M[c, c] += 1.0
        # M = C C^T (C lower, stored in M's lower triangle); W = C^-1 B, so that B^T M^-1 B = W^T W
        for c in range(npairs):
            for d in range(c):
                acc = M[d, c]
                for e in range(d):
                    acc -= M[c, e] * M[d, e]
                M[c, d] = acc / M[d, d]
            acc = M[c, c]
            for e in range(c):
                acc -= M[c, e] * M[c, e]
            M[c, c] = np.sqrt(acc)
        for c in range(npairs):
            inv = 1.0 / M[c, c]
            for k in range(D):
                acc = B[c, k]
                for e in range(c):
                    acc -= M[c, e] * B[e, k]
                B[c, k] = acc * inv
        # P+ = P - W^T W, upper triangle
        for i in range(D):
            for k in range(i, D):
                acc = P[i, k]
                for c in range(npairs):
                    acc -= B[c, i] * B[c, k]
                P[i, k] = acc
    else:
        # push-through: P+ = P - (E P)^T (I + J P_pp)^{-1} J E P with J = L L^T (2n, 2n)
        Pp = B
        for r in range(n):
            for k in range(D):
                Pp[2 * r, k] = P[3 * r, k]
                Pp[2 * r + 1, k] = P[3 * r + 1, k]
        J[:, :] = 0.0
        for c in range(npairs):
            idx = (2 * pr[c], 2 * pr[c] + 1, 2 * ps[c], 2 * ps[c] + 1)
            val = (-ex[c], -ey[c], ex[c], ey[c])
            for u in range(4):
                for v in range(4):
                    J[idx[u], idx[v]] += val[u] * val[v]
        # Y = J E P; M = I + J P_pp
        _matmul(J, Pp, Y)
        for i in range(2 * n):
            for r in range(n):
                M[i, 2 * r] = Y[i, 3 * r]
                M[i, 2 * r + 1] = Y[i, 3 * r + 1]
            M[i, i] += 1.0
        _solve(M, Y)
        for i in range(D):
            for k in range(i, D):
                acc = P[i, k]
                for u in range(2 * n):
                    acc -= Pp[u, i] * Y[u, k]
                P[i, k] = acc
    # symmetric by construction: keep the upper triangle's values (numpy symmetrises the same way to rounding)
    for i in range(D):
        for k in range(i + 1, D):
            P[k, i] = P[i, k]
    return True


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _matmul(A, B, out):
    out[:, :] = 0.0
    for i in range(A.shape[0]):
        for u in range(A.shape[1]):
            a = A[i, u]
            if a != 0.0:
                for k in range(B.shape[1]):
                    out[i, k] += a * B[u, k]
    return out


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _logdet(P, A):
    """``ln det P`` from the pivots of an elimination without pivoting, ``A`` its scratch; NaN unless ``P > 0``."""
    D = P.shape[0]
    A[:, :] = P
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _violations(x, pos, n, m, v_max, r_min, rho_min, goals, total, worst):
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _finite(x):
    for v in x:
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):
            return False
    return True


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _atan2(y, x):
    """``arctan2`` that carries a complex-step perturbation: the angle of the real parts plus its first-order change.

    ``d atan2 = (x dy - y dx) / (x^2 + y^2)``; ``y - Re y`` is ``i Im y`` for complex-step input and 0 for real
    input, so one expression serves both.
    """
    yr, xr = y.real, x.real
    r2 = xr * xr + yr * yr
    d = (xr * (y - yr) - yr * (x - xr)) / (r2 if r2 > 0.0 else 1.0)
    return math.atan2(yr, xr) + d


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _sinc(y):
    # sin(y) / y, the series below |y| = 1e-3 (as globalcoop.model._sinc)
    if abs(y.real) < 1e-3:
        y2 = y * y
        return 1.0 - y2 / 6.0 + y2 * y2 / 120.0
    return np.sin(y) / y


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _arc(px, py, phi, gx, gy, K, dt):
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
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
    dt, sigma_v, sigma_w, sigma_range, v_max, r_min, rho_min = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6]
    )  # fmt: skip
    N, d = X.shape
    n = starts.shape[0]
    m = steps.shape[0]
    D = 3 * n
    full = 2 * n * m
    last = 2 * n * (m - 1)  # where the last segment's inputs start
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
    if shared:
        for k in range(d):
            base_u[k] = X[0, k].real
        shared = _finite(base_u)
    if shared:
        _reset(P, st, P0, starts)
        for j in range(m):
            base_P[j] = P
            base_st[j] = st
            if repair and j == m - 1:
                _repair(base_u, st, goals, steps[m - 1], dt, last)
            ranged = _segment(base_u, j, steps, dt, sigma_v, sigma_w, sigma_range, P, st[0], st[1], st[2], base_pos, ws)
            base_ok[j + 1] = base_ok[j] and ranged
        base_P[m] = P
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
            P[:, :] = base_P[j0]
            st[:, :] = base_st[j0]
            pos[i, :j0] = base_pos[:j0]
            if j0 == m:
                u[last:] = base_u[last:]
        else:
            _reset(P, st, P0, starts)
        for j in range(j0, m):
            if repair and j == m - 1:
                _repair(u, st, goals, steps[m - 1], dt, last)
            ranged = _segment(u, j, steps, dt, sigma_v, sigma_w, sigma_range, P, st[0], st[1], st[2], pos[i], ws)
            ok = ok and ranged
            if keep:
                covs[i, j] = P
        c = _logdet(P, ws[7]) if ok else P[0, 0] * 0.0 + np.inf
        if not (math.isfinite(c.real) and math.isfinite(c.imag)):
            c = P[0, 0] * 0.0 + np.inf
        cost[i] = c
        if _finite(X[i]):
            U[i] = u
            _violations(u, pos[i], n, m, v_max, r_min, rho_min, goals, total[i], worst[i])
        else:
            U[i, :d] = X[i]
            U[i, d:] = np.nan
            total[i, :] = np.inf
            worst[i, :] = np.inf
    return cost, pos, total, worst, U


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _reset(P, st, P0, starts):
    P[:, :] = P0
    for r in range(starts.shape[0]):
        st[0, r], st[1, r], st[2, r] = starts[r, 2], starts[r, 0], starts[r, 1]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _repair(u, st, goals, K, dt, last):
    # the last segment's (V, w) per robot, from the pose the earlier segments reach
    for r in range(goals.shape[0]):
        u[last + 2 * r], u[last + 2 * r + 1] = _arc(st[1, r], st[2, r], st[0, r], goals[r, 0], goals[r, 1], K, dt)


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
