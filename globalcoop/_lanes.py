"""The evaluator's kernel for batches: :data:`LANES` rows at once, the row as the innermost, contiguous dimension.

:mod:`globalcoop._kernel` runs one row in scalar loops; a case1 row is about
10^4 flops over 3 robots and 9 state columns, too short to vectorise within
the row. Here every quantity of a row is a vector of :data:`LANES` rows
(structure of arrays: ``P`` is ``(3n, 3n, LANES)``), every arithmetic loop
runs innermost over the lanes with a trip count fixed at compile time, and
LLVM turns it into vector instructions. Transcendental functions (``cos``,
``sin``, ``log``, ``atan2``, ``hypot``) stay library calls, in loops of their
own so that they do not keep the arithmetic around them scalar.

Each lane does exactly the operations of :func:`globalcoop._kernel.forward_rows`
in exactly its order, in IEEE arithmetic without fast-math (no reassociation,
no contraction into fused multiply-adds): the results are the row kernel's,
bit for bit (``tests/test_backends.py``). Where the row kernel branches per
row (two robots that coincide, a pivot that is not positive, a non-finite
row) a lane carries a flag and computes on; its result is discarded in the
same way as the row kernel's.

Only real rows and the information form of the ranging update (all pairs at
once up to 5 robots, a few pairs at a time up to
:data:`~globalcoop._kernel.MAX_BLOCKED`) have a lane kernel; the evaluator uses it
for real batches of at least :data:`MIN_BATCH` rows and the row kernel
otherwise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernel import (
    FAST,
    INTERNAL,
    MAX_BLOCKED,
    arc,
    combine,
    copy2,
    dims,
    finish_sums,
    noise_terms,
    pair_block,
    pair_table,
    refused_row,
    unpack_params,
    violation_sums,
)

#: The most rows computed together (a batch of fewer is one block as wide as the batch). Measured on case1 and
#: 5 robots at batch 256, against the row kernel (a side script, the figures in docs/speed.md): 8 lanes 1.6x,
#: 32 lanes 2.4x, 64 lanes 2.6x; a block of 64 keeps a 5-robot state (15 x 15 x 64 doubles, 115 kB) in the
#: second-level cache.
LANES = 64

#: The smallest batch the evaluator gives this kernel: at 8 rows the lanes were 1.2x to 1.6x the row kernel
#: (case1 and 5 robots); shorter vector loops were not measured to gain.
MIN_BATCH = 8

#: The largest fleet with a lane kernel: above it the row kernel's push-through form, which pivots row by row.
MAX_ROBOTS = MAX_BLOCKED

#: Rows a block computes together from 6 robots: a 10-robot state is 30 x 30 x 32 doubles (230 kB). At 6, 10
#: and 12 robots (a side script, docs/speed.md) 32 lanes were 1.0 to 1.6 x as fast as 16 and within noise of 64.
WIDE_LANES = 32


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _sums(theta, K, acc, blk, out):
    """:func:`globalcoop._kernel._segment_sums` for a lane vector ``theta`` (LANES,): ``out`` (9, LANES).

    The doubling's control flow depends on ``K`` alone, so it is the same for every lane; the
    combination of two blocks is the row kernel's, one lane at a time, in an inner loop LLVM vectorises.
    """
    nl = theta.shape[0]  # a run-time trip count: LLVM vectorises the loop (a constant 8 is unrolled instead)
    for lane in range(nl):
        z = theta[lane] * 0.0
        one = z + 1.0
        acc[0, lane], acc[1, lane], acc[2, lane], acc[3, lane] = one, z, z, z
        acc[4, lane], acc[5, lane], acc[6, lane], acc[7, lane], acc[8, lane], acc[9, lane], acc[10, lane] = (
            z,
            z,
            z,
            z,
            z,
            z,
            z,
        )
        blk[2, lane], blk[3, lane], blk[4, lane], blk[5, lane], blk[6, lane] = one, z, z, z, z
        blk[7, lane], blk[8, lane], blk[9, lane], blk[10, lane] = z, z, one, z
    for lane in range(nl):  # together, so that LLVM may call sincos once
        blk[0, lane] = np.cos(theta[lane])
        blk[1, lane] = np.sin(theta[lane])
    la, lb = 0, 1
    k = K
    while True:
        if k & 1:
            for lane in range(nl):
                _store(acc, lane, combine(_block(acc, lane, la), _block(blk, lane, lb)))
            la += lb
        k >>= 1
        if k == 0:
            break
        for lane in range(nl):
            b = _block(blk, lane, lb)
            _store(blk, lane, combine(b, b))
        lb += lb
    for lane in range(nl):
        g = finish_sums(_block(acc, lane, la), K)
        for c in range(9):
            out[c, lane] = g[c]


@njit(cache=True, error_model="numpy", fastmath=FAST, inline="always", **INTERNAL)
def _block(a, lane, length):
    return (
        length,
        a[0, lane],
        a[1, lane],
        a[2, lane],
        a[3, lane],
        a[4, lane],
        a[5, lane],
        a[6, lane],
        a[7, lane],
        a[8, lane],
        a[9, lane],
        a[10, lane],
    )


@njit(cache=True, error_model="numpy", fastmath=FAST, inline="always", **INTERNAL)
def _store(a, lane, t):
    a[0, lane], a[1, lane], a[2, lane], a[3, lane], a[4, lane], a[5, lane] = t[1], t[2], t[3], t[4], t[5], t[6]
    a[6, lane], a[7, lane], a[8, lane], a[9, lane], a[10, lane] = t[7], t[8], t[9], t[10], t[11]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _propagate(u, j, steps, dt, sigma_v, sigma_w, P, st, pos, ws):
    """:func:`globalcoop._kernel._propagate` for a block of lanes; ``pos`` (m, n, 2, LANES)."""
    n, nl = st.shape[1], st.shape[2]
    D = 3 * n
    K = steps[j]
    a = dt * dt * sigma_v * sigma_v
    q = dt * dt * sigma_w * sigma_w
    theta, sums, acc, blk, disp = ws[0], ws[1], ws[2], ws[3], ws[4]
    cp, sp = ws[11], ws[12]
    for r in range(n):
        iv = 2 * (j * n + r)
        for lane in range(nl):
            theta[lane] = dt * u[iv + 1, lane]
        _sums(theta, K, acc, blk, sums)
        for lane in range(nl):  # the heading's cosine and sine in a loop of their own
            cp[lane] = np.cos(st[0, r, lane])
            sp[lane] = np.sin(st[0, r, lane])
        for lane in range(nl):
            p0 = st[0, r, lane]
            s9 = (
                sums[0, lane],
                sums[1, lane],
                sums[2, lane],
                sums[3, lane],
                sums[4, lane],
                sums[5, lane],
                sums[6, lane],
                sums[7, lane],
                sums[8, lane],
            )
            dx, dy, s00, s11, s01, s02, s12, s22 = noise_terms(u[iv, lane], cp[lane], sp[lane], s9, K, dt, a, q)
            disp[r, 0, lane], disp[r, 1, lane] = dx, dy
            disp[r, 2, lane], disp[r, 3, lane], disp[r, 4, lane] = s00, s11, s01
            disp[r, 5, lane], disp[r, 6, lane], disp[r, 7, lane] = s02, s12, s22
            # phi after the segment; positions at its ranging
            st[0, r, lane] = p0 + K * theta[lane]
            st[1, r, lane] += dx
            st[2, r, lane] += dy
            pos[j, r, 0, lane] = st[1, r, lane]
            pos[j, r, 1, lane] = st[2, r, lane]
    # P <- A P A^T, A = [[1, 0, -dy], [0, 1, dx], [0, 0, 1]] per robot: rows, then columns
    for r in range(n):
        b = 3 * r
        for c in range(D):
            for lane in range(nl):
                P[b, c, lane] -= disp[r, 1, lane] * P[b + 2, c, lane]
                P[b + 1, c, lane] += disp[r, 0, lane] * P[b + 2, c, lane]
    for r in range(n):
        b = 3 * r
        for i in range(D):
            for lane in range(nl):
                P[i, b, lane] -= disp[r, 1, lane] * P[i, b + 2, lane]
                P[i, b + 1, lane] += disp[r, 0, lane] * P[i, b + 2, lane]
    # P <- P + the segment's process noise, block diagonal over robots
    for r in range(n):
        b = 3 * r
        for lane in range(nl):
            P[b, b, lane] += disp[r, 2, lane]
            P[b + 1, b + 1, lane] += disp[r, 3, lane]
            P[b, b + 1, lane] += disp[r, 4, lane]
            P[b + 1, b, lane] += disp[r, 4, lane]
            P[b, b + 2, lane] += disp[r, 5, lane]
            P[b + 2, b, lane] += disp[r, 5, lane]
            P[b + 1, b + 2, lane] += disp[r, 6, lane]
            P[b + 2, b + 1, lane] += disp[r, 6, lane]
            P[b + 2, b + 2, lane] += disp[r, 7, lane]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _range_update(P, st, sigma_range, pairs, ws, bad):
    """:func:`globalcoop._kernel._range_update` (information updates of :func:`~globalcoop._kernel.pair_block`
    pairs at a time) for a block of lanes.

    A lane whose robots coincide gets ``bad`` set (the row kernel returns False there) and computes on.
    """
    n, nl = st.shape[1], st.shape[2]
    D = 3 * n
    npairs = pairs.shape[1]
    ex, ey, B, M, acc = ws[5], ws[6], ws[7], ws[8], ws[9]
    scale = np.sqrt(2.0) / sigma_range
    for c in range(npairs):
        r, s = pairs[0, c], pairs[1, c]
        for lane in range(nl):
            ux = st[1, s, lane] - st[1, r, lane]
            uy = st[2, s, lane] - st[2, r, lane]
            rho2 = ux * ux + uy * uy
            bad[lane] |= not rho2 > 0.0
            f = scale / np.sqrt(rho2)
            ex[c, lane], ey[c, lane] = ux * f, uy * f
    G = pair_block(n)
    for c0 in range(0, npairs, max(G, 1)):
        g = min(G, npairs - c0)
        # B = L^T E P (g, 3n): P's rows at the first block; after it only the upper triangle is current
        for c in range(g):
            r3, s3 = 3 * pairs[0, c0 + c], 3 * pairs[1, c0 + c]
            for k in range(D):
                if c0 == 0:
                    a0, a1, b0, b1, e0, e1, f0, f1 = s3, k, r3, k, s3 + 1, k, r3 + 1, k
                else:
                    a0, a1, b0, b1 = min(s3, k), max(s3, k), min(r3, k), max(r3, k)
                    e0, e1, f0, f1 = min(s3 + 1, k), max(s3 + 1, k), min(r3 + 1, k), max(r3 + 1, k)
                for lane in range(nl):
                    B[c, k, lane] = ex[c0 + c, lane] * (P[a0, a1, lane] - P[b0, b1, lane]) + ey[c0 + c, lane] * (
                        P[e0, e1, lane] - P[f0, f1, lane]
                    )
        # M = I + B E^T L
        for c in range(g):
            for d in range(c, g):
                r3, s3 = 3 * pairs[0, c0 + d], 3 * pairs[1, c0 + d]
                for lane in range(nl):
                    M[c, d, lane] = ex[c0 + d, lane] * (B[c, s3, lane] - B[c, r3, lane]) + ey[c0 + d, lane] * (
                        B[c, s3 + 1, lane] - B[c, r3 + 1, lane]
                    )
            for lane in range(nl):
                M[c, c, lane] += 1.0
        # M = C C^T (C lower, in M's lower triangle); W = C^-1 B
        for c in range(g):
            for d in range(c):
                for lane in range(nl):
                    acc[lane] = M[d, c, lane]
                for e in range(d):
                    for lane in range(nl):
                        acc[lane] -= M[c, e, lane] * M[d, e, lane]
                for lane in range(nl):
                    M[c, d, lane] = acc[lane] / M[d, d, lane]
            for lane in range(nl):
                acc[lane] = M[c, c, lane]
            for e in range(c):
                for lane in range(nl):
                    acc[lane] -= M[c, e, lane] * M[c, e, lane]
            for lane in range(nl):
                M[c, c, lane] = np.sqrt(acc[lane])
        inv = ws[10]
        for c in range(g):
            for lane in range(nl):
                inv[lane] = 1.0 / M[c, c, lane]
            for k in range(D):
                for lane in range(nl):
                    acc[lane] = B[c, k, lane]
                for e in range(c):
                    for lane in range(nl):
                        acc[lane] -= M[c, e, lane] * B[e, k, lane]
                for lane in range(nl):
                    B[c, k, lane] = acc[lane] * inv[lane]
        _downdate(P, B, g)
    for i in range(D):
        for k in range(i + 1, D):
            for lane in range(nl):
                P[k, i, lane] = P[i, k, lane]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _downdate(P, B, rows):
    """``P -= W^T W`` on the upper triangle, ``W = B[:rows]``: four or three rows at a time, each element still
    taking them in order (the row kernel's bits), so that ``P`` is read and written a quarter as often."""
    D, nl = P.shape[0], P.shape[2]
    c = 0
    while c + 4 <= rows:
        for i in range(D):
            for k in range(i, D):
                for lane in range(nl):
                    p = P[i, k, lane] - B[c, i, lane] * B[c, k, lane]
                    p -= B[c + 1, i, lane] * B[c + 1, k, lane]
                    p -= B[c + 2, i, lane] * B[c + 2, k, lane]
                    P[i, k, lane] = p - B[c + 3, i, lane] * B[c + 3, k, lane]
        c += 4
    if c + 3 <= rows:
        for i in range(D):
            for k in range(i, D):
                for lane in range(nl):
                    p = P[i, k, lane] - B[c, i, lane] * B[c, k, lane]
                    p -= B[c + 1, i, lane] * B[c + 1, k, lane]
                    P[i, k, lane] = p - B[c + 2, i, lane] * B[c + 2, k, lane]
        c += 3
    for e in range(c, rows):
        for i in range(D):
            for k in range(i, D):
                for lane in range(nl):
                    P[i, k, lane] -= B[e, i, lane] * B[e, k, lane]


@njit(cache=True, error_model="numpy", fastmath=FAST, **INTERNAL)
def _logdet(P, A, out, bad):
    """:func:`globalcoop._kernel._logdet` for a block of lanes: ``out`` (LANES,); ``bad`` set where a pivot
    is not positive (the row kernel's NaN)."""
    D, nl = P.shape[0], P.shape[2]
    for i in range(D):
        copy2(A[i], P[i])
    piv, inv, f = np.empty(nl), np.empty(nl), np.empty(nl)
    for lane in range(nl):
        out[lane] = A[0, 0, lane] * 0.0
    for k in range(D):
        for lane in range(nl):
            piv[lane] = A[k, k, lane]
            bad[lane] |= not piv[lane] > 0.0
        for lane in range(nl):
            out[lane] += np.log(piv[lane])
        for lane in range(nl):
            inv[lane] = 1.0 / piv[lane]
        for i in range(k + 1, D):
            # the multipliers first, then each row's update lane-innermost (a lane-outer loop strides by LANES)
            for lane in range(nl):
                f[lane] = A[i, k, lane] * inv[lane]
            for j in range(k + 1, D):
                for lane in range(nl):
                    A[i, j, lane] -= f[lane] * A[k, j, lane]


@njit(cache=True, error_model="numpy", fastmath=FAST)
def forward_lanes(X, starts, goals, steps, params, P0, repair):
    """:func:`globalcoop._kernel.forward_rows` for a real batch, :data:`LANES` rows at a time; the same bits.

    ``X`` (N, 2nm), or (N, 2n(m-1)) with ``repair``, float64; the scenario's arrays as for ``forward_rows``
    (at most :data:`MAX_ROBOTS` robots). Returns ``cost, positions, total, worst, U`` as it does.
    """
    dt, sigma_v, sigma_w, sigma_range, v_max, r_min, rho_min = unpack_params(params)
    N, d, n, m, D, full, last = dims(X, starts, steps)
    npairs = n * (n - 1) // 2
    G = pair_block(n)
    if G == 0 and npairs > 0:
        raise ValueError("forward_lanes: more robots than MAX_ROBOTS (the push-through form has no lanes)")
    cost = np.empty(N)
    pos = np.zeros((N, m, n, 2))
    total = np.empty((N, 4))
    worst = np.empty((N, 4))
    U = np.empty((N, full))
    pairs = pair_table(n)
    # blocks of equal width, at most LANES (WIDE_LANES for larger fleets): the last one pads fewer lanes than
    # the number of blocks
    width = LANES if G == npairs else WIDE_LANES  # one block of all pairs: up to 5 robots
    blocks = max(1, (N + width - 1) // width)
    L = max(1, (N + blocks - 1) // blocks)
    ws = (
        np.empty(L),  # 0: theta
        np.empty((9, L)),  # 1: moment sums
        np.empty((11, L)),  # 2, 3: the doubling's two blocks
        np.empty((11, L)),
        np.empty((n, 8, L)),  # 4: displacements and process-noise entries
        np.empty((npairs, L)),  # 5, 6: e_rs per pair
        np.empty((npairs, L)),
        np.empty((G, D, L)),  # 7: B
        np.empty((G, G, L)),  # 8: M
        np.empty(L),  # 9, 10: accumulators
        np.empty(L),
        np.empty(L),  # 11, 12: cosine and sine of the headings
        np.empty(L),
    )
    P = np.empty((D, D, L))
    A = np.empty((D, D, L))
    st = np.empty((3, n, L))  # phi, x, y of every robot
    u = np.empty((full, L))
    bpos = np.zeros((m, n, 2, L))
    finite = np.empty(L, dtype=np.bool_)
    bad = np.empty(L, dtype=np.bool_)
    out = np.empty(L)
    nl = P.shape[2]
    for b0 in range(0, N, nl):
        # a short last block repeats the batch's last row in its spare lanes (computed, then dropped)
        for lane in range(nl):
            i = min(b0 + lane, N - 1)
            ok = True
            for k in range(d):
                if not math.isfinite(X[i, k]):
                    ok = False
            finite[lane] = ok
            bad[lane] = False
            for k in range(d):
                u[k, lane] = X[i, k] if ok else 0.0
        for k in range(D):
            for k2 in range(D):
                for lane in range(nl):
                    P[k, k2, lane] = P0[k, k2]
        for r in range(n):
            for lane in range(nl):
                st[0, r, lane], st[1, r, lane], st[2, r, lane] = starts[r, 2], starts[r, 0], starts[r, 1]
        for j in range(m):
            if repair and j == m - 1:
                for lane in range(nl):
                    for r in range(n):
                        u[last + 2 * r, lane], u[last + 2 * r + 1, lane] = arc(
                            st[1, r, lane], st[2, r, lane], st[0, r, lane], goals[r, 0], goals[r, 1], steps[m - 1], dt
                        )
            _propagate(u, j, steps, dt, sigma_v, sigma_w, P, st, bpos, ws)
            _range_update(P, st, sigma_range, pairs, ws, bad)
        _logdet(P, A, out, bad)
        for lane in range(min(nl, N - b0)):
            i = b0 + lane
            ok = finite[lane] and not bad[lane]
            cst = out[lane] if ok else np.inf
            cost[i] = cst if math.isfinite(cst) else np.inf
            for j in range(m):
                for r in range(n):
                    pos[i, j, r, 0] = bpos[j, r, 0, lane]
                    pos[i, j, r, 1] = bpos[j, r, 1, lane]
            if finite[lane]:
                for k in range(full):
                    U[i, k] = u[k, lane]
                violation_sums(U[i], pos[i], n, m, v_max, r_min, rho_min, goals, total[i], worst[i])
            else:
                refused_row(X, i, U, total, worst)
    return cost, pos, total, worst, U
