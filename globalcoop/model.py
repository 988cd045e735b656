"""The estimation maths of docs/model.md as pure, batched functions.

Every function here is written in real arithmetic with analytic operations
only (no ``abs``, no ``conj``, no branch on a perturbed value), so that the
same code evaluated at ``U + i h e_k`` yields the exact directional
derivative in its imaginary part (complex-step differentiation). That is how
:mod:`globalcoop.robots.evaluator` gets exact gradients without a second
implementation.

Notation: ``n`` robots, ``m`` segments, ``K`` Euler steps in a segment,
``theta = dt * w`` the heading change per step, ``E = exp(i theta)``.
Complex quantities are carried as ``(re, im)`` pairs of real arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "GOAL_TOL",
    "SegmentSums",
    "arc_inputs",
    "complex_step_rows",
    "complex_step_split",
    "euler_poses",
    "heading_sums",
    "information_update",
    "ranging_information",
    "segment_headings",
    "segment_noise",
    "segment_sums",
    "shear_propagate",
]

#: Goal misses below this [m] are rounding, not violation (the evaluator's and the kernel's one threshold).
GOAL_TOL = 1e-9


#: Complex-step size: no subtraction is involved, so any tiny step is exact.
CS_STEP = 1e-30


def complex_step_rows(x: np.ndarray) -> np.ndarray:
    """``d + 1`` rows: ``x + i h e_k`` for each coordinate ``k``, then ``x`` itself (the values).

    Evaluate them in one batch with analytic code; :func:`complex_step_split` gives the derivatives.
    """
    x = np.asarray(x, dtype=float)
    d = x.shape[0]
    Z = np.tile(x.astype(complex), (d + 1, 1))
    Z[np.arange(d), np.arange(d)] += 1j * CS_STEP
    return Z


def complex_step_split(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values at ``x`` and the Jacobian ``(..., d)`` from a batch over :func:`complex_step_rows`."""
    values = np.asarray(values)
    return np.real(values[-1]), np.moveaxis(np.imag(values[:-1]) / CS_STEP, 0, -1)


def segment_headings(phi_start: np.ndarray, theta: np.ndarray, steps) -> tuple[np.ndarray, np.ndarray]:
    """Heading at each segment's start, shape (..., m, n), and after the last segment, (..., n).

    ``phi_j = phi_start + sum_{i<j} K_i theta_i`` with ``theta`` (..., m, n) the heading change per step.
    """
    turn = np.cumsum(np.asarray(steps, dtype=float)[:, None] * theta, axis=-2)
    start = phi_start + np.concatenate([np.zeros_like(turn[..., :1, :]), turn[..., :-1, :]], axis=-2)
    return start, phi_start + turn[..., -1, :]


def _cmul(ar, ai, br, bi):
    # (a_r + i a_i)(b_r + i b_i)
    return ar * br - ai * bi, ar * bi + ai * br


def atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``arctan2`` that also propagates a complex-step perturbation.

    For real input it is :func:`numpy.arctan2`. For complex input the real
    parts give the angle and the imaginary parts its first-order change,
    ``d atan2 = (x dy - y dx) / (x^2 + y^2)``, which is all complex-step needs.
    """
    if not (np.iscomplexobj(y) or np.iscomplexobj(x)):
        return np.arctan2(y, x)
    yr, xr = np.real(y), np.real(x)
    r2 = xr * xr + yr * yr
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(r2 > 0, (xr * np.imag(y) - yr * np.imag(x)) / np.where(r2 > 0, r2, 1.0), 0.0)
    return np.arctan2(yr, xr) + 1j * d


def _sinc(y: np.ndarray) -> np.ndarray:
    """``sin(y) / y`` (1 at 0), accurate for complex-step input.

    ``sin(y) / y`` as a complex division cancels in the imaginary part when
    the real part is tiny but not zero; below ``|y| = 1e-3`` the series
    ``1 - y^2/6 + y^4/120`` is exact to rounding instead.
    """
    small = np.abs(np.real(y)) < 1e-3
    ys = np.where(small, 1.0, y)
    y2 = y * y
    return np.where(small, 1.0 - y2 / 6.0 + y2 * y2 / 120.0, np.sin(ys) / ys)


def _sinc_ratio(K, theta: np.ndarray) -> np.ndarray:
    # sin(K theta / 2) / sin(theta / 2), equal to K at theta = 0
    return K * _sinc(K * theta / 2) / _sinc(theta / 2)


def heading_sums(theta: np.ndarray, K) -> tuple[np.ndarray, np.ndarray]:
    """``sum_{k<K} (cos k theta, sin k theta)``, stable at ``theta = 0``.

    ``sum_{k<K} e^{i k theta} = e^{i (K-1) theta / 2} sin(K theta / 2) / sin(theta / 2)``;
    a segment's displacement is ``dt V`` times this rotated by the start heading.
    (The same number as :attr:`SegmentSums.g`, by a closed form.)
    """
    ratio = _sinc_ratio(K, theta)
    half = (K - 1) * theta / 2
    return ratio * np.cos(half), ratio * np.sin(half)


def arc_inputs(poses: np.ndarray, targets: np.ndarray, K: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant ``(V, w)`` whose ``K``-step Euler rollout goes from a pose to a target point.

    docs/model.md, repair: the displacement is ``dt V e^{i phi} sum_{k<K} e^{i k theta}``,
    whose angle is ``(K-1) theta / 2`` relative to the heading.

    Parameters
    ----------
    poses : ndarray, shape (..., 3)
        Start poses ``(x, y, phi)``.
    targets : ndarray, shape (..., 2)
        Points to reach.
    K : int
        Steps; for ``K = 1`` the heading cannot change before the only step,
        so ``w = 0`` and the target is reached only when it lies straight ahead.
    dt : float

    Returns
    -------
    V, w : ndarray, shape (...)
        ``V >= 0``.
    """
    poses = np.asarray(poses)
    targets = np.asarray(targets)
    dx = targets[..., 0] - poses[..., 0]
    dy = targets[..., 1] - poses[..., 1]
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    # alpha = arg(dz e^{-i phi}) in (-pi, pi]; no turn when there is nothing to cover
    # (the angle of a rounding-sized dz is noise, and turning on the spot is infeasible)
    there = np.real(dx) ** 2 + np.real(dy) ** 2 <= (1e-12 * (1.0 + np.abs(np.real(poses[..., 0])))) ** 2
    alpha = np.where(there, 0.0, atan2(dy * c - dx * s, dx * c + dy * s))
    # theta = 2 alpha / (K - 1)
    theta = 2.0 * alpha / (K - 1) if K > 1 else 0.0 * alpha
    # V = |dz| / (dt |sin(K theta/2) / sin(theta/2)|); the ratio is positive for |K theta / 2| < pi
    dist = np.sqrt(dx * dx + dy * dy + 0.0)
    ratio = _sinc_ratio(K, theta)
    V = dist / (dt * np.where(np.real(ratio) < 0, -ratio, ratio))
    return V, theta / dt


def euler_step(poses: np.ndarray, V: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """One forward-Euler step of unicycles (docs/model.md, motion): poses (..., n, 3), inputs (..., n)."""
    x, y, phi = poses[..., 0], poses[..., 1], poses[..., 2]
    return np.stack(
        [
            # x_{k+1} = x_k + dt V cos(phi_k)
            x + dt * V * np.cos(phi),
            # y_{k+1} = y_k + dt V sin(phi_k)
            y + dt * V * np.sin(phi),
            # phi_{k+1} = phi_k + dt w
            phi + dt * w,
        ],
        axis=-1,
    )


def euler_poses(starts: np.ndarray, V: np.ndarray, w: np.ndarray, steps: tuple[int, ...], dt: float) -> np.ndarray:
    """Noise-free Euler rollout, every step (docs/model.md, motion).

    Parameters
    ----------
    starts : ndarray, shape (n, 3)
    V, w : ndarray, shape (..., m, n)
        Inputs of one trajectory, or of a batch of them.
    steps : tuple of int, length m
    dt : float

    Returns
    -------
    ndarray, shape (sum(steps) + 1, ..., n, 3)
        Poses at every step, the start included.
    """
    lead = V.shape[:-2]
    out = np.empty((sum(steps) + 1, *lead, *starts.shape))
    out[0] = starts
    k = 0
    for j, K in enumerate(steps):
        for _ in range(K):
            out[k + 1] = euler_step(out[k], V[..., j, :], w[..., j, :], dt)
            k += 1
    return out


class SegmentSums(NamedTuple):
    """Geometric moment sums of one constant-input segment, for unit ``dt V`` and ``phi_0 = 0``.

    With ``g(k) = sum_{i<k} E^i`` (so ``z_k - z_0 = dt V e^{i phi_0} g(k)``)
    and ``D_k = g(K) - g(k+1)`` (the displacement still to come after step ``k``):

    ``g``: ``g(K)``; ``d1``: ``sum_k D_k``; ``d2``: ``sum_k |D_k|^2``;
    ``dd``: ``sum_k D_k^2``; ``h``: ``sum_{k<K} E^{2k}``. Complex ones as
    ``(re, im)`` pairs; ``d2`` is real.
    """

    g: tuple[np.ndarray, np.ndarray]
    d1: tuple[np.ndarray, np.ndarray]
    d2: np.ndarray
    dd: tuple[np.ndarray, np.ndarray]
    h: tuple[np.ndarray, np.ndarray]


class _Pair:
    """A complex number as two arrays, for complex-step input (whose real and imaginary parts are complex)."""

    __slots__ = ("im", "re")

    def __init__(self, re, im):
        self.re, self.im = re, im

    def __add__(self, o):
        if isinstance(o, _Pair):
            return _Pair(self.re + o.re, self.im + o.im)
        return _Pair(self.re + o, self.im)

    __radd__ = __add__

    def __sub__(self, o):
        return self + (-1) * o

    def __mul__(self, o):
        if isinstance(o, _Pair):
            return _Pair(*_cmul(self.re, self.im, o.re, o.im))
        return _Pair(self.re * o, self.im * o)

    __rmul__ = __mul__


def _redot(a, b):
    # Re(conj(a) b)
    if isinstance(a, _Pair):
        return a.re * b.re + a.im * b.im
    return (np.conj(a) * b).real


def _parts(z) -> tuple[np.ndarray, np.ndarray]:
    return (z.re, z.im) if isinstance(z, _Pair) else (z.real, z.imag)


def segment_sums(theta: np.ndarray, K: int) -> SegmentSums:
    """The moment sums of a ``K``-step segment in ``O(log K)`` array operations.

    Closed forms of these sums divide by ``1 - E`` and lose all precision as
    ``theta -> 0``; instead the sums of a block of ``L`` steps are combined
    by binary doubling, which only adds and multiplies bounded numbers and
    is exact at ``theta = 0``. Real ``theta`` runs in numpy complex
    arithmetic; complex-step ``theta`` in :class:`_Pair` arithmetic (the
    same recurrence, the derivative carried in the parts' imaginary parts).

    Parameters
    ----------
    theta : ndarray
        Heading change per step, any shape.
    K : int
        Steps in the segment, ``K >= 1``.
    """
    if np.iscomplexobj(theta):
        zero = _Pair(np.zeros_like(theta), np.zeros_like(theta))
        E1 = _Pair(np.cos(theta), np.sin(theta))
    else:
        zero = np.zeros(np.shape(theta), dtype=complex)
        E1 = np.exp(1j * theta)
    one = zero + 1.0
    # block of length L: (L, E^L, g(L), s1 = sum_{k<L} g(k), s2 = sum |g(k)|^2, s3 = sum g(k)^2, h(L))
    acc = (0, one, zero, zero, 0.0, zero, zero)
    blk = (1, E1, one, zero, 0.0, zero, one)

    def combine(a, b):
        La, Ea, ga, s1a, s2a, s3a, ha = a
        Lb, Eb, gb, s1b, s2b, s3b, hb = b
        Es1 = Ea * s1b
        Ea2 = Ea * Ea
        return (
            La + Lb,
            # E^{La+Lb} = E^La E^Lb
            Ea * Eb,
            # g(La + k) = g(La) + E^La g(k)
            ga + Ea * gb,
            # s1 = s1a + Lb g(La) + E^La s1b
            s1a + Lb * ga + Es1,
            # s2 = s2a + Lb |g(La)|^2 + 2 Re(conj(g(La)) E^La s1b) + s2b      (|E^La| = 1)
            s2a + Lb * _redot(ga, ga) + 2 * _redot(ga, Es1) + s2b,
            # s3 = s3a + Lb g(La)^2 + 2 g(La) E^La s1b + E^{2La} s3b
            s3a + Lb * (ga * ga) + 2 * (ga * Es1) + Ea2 * s3b,
            # h(La + Lb) = h(La) + E^{2La} h(Lb)
            ha + Ea2 * hb,
        )

    k = K
    while True:
        if k & 1:
            acc = combine(acc, blk)
        k >>= 1
        if not k:
            break
        blk = combine(blk, blk)
    _, _, g, s1, s2, s3, h = acc
    # sums over k = 1..K: add g(K), drop g(0) = 0
    t1 = s1 + g
    t2 = s2 + _redot(g, g)
    g2 = g * g
    t3 = s3 + g2
    # sum_k D_k = K g(K) - sum_{k=1..K} g(k)
    d1 = K * g - t1
    # sum_k |D_k|^2 = K |g(K)|^2 - 2 Re(conj(g(K)) t1) + t2
    d2 = K * _redot(g, g) - 2 * _redot(g, t1) + t2
    # sum_k D_k^2 = K g(K)^2 - 2 g(K) t1 + t3
    dd = K * g2 - 2 * (g * t1) + t3
    return SegmentSums(g=_parts(g), d1=_parts(d1), d2=np.asarray(d2), dd=_parts(dd), h=_parts(h))


def segment_noise(
    sums: SegmentSums, V: np.ndarray, phi0: np.ndarray, K: int, dt: float, sigma_v: float, sigma_w: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Displacement and accumulated process noise of one constant-input segment, per robot.

    ``sum_k Phi(K, k+1) G_k Q G_k^T Phi(K, k+1)^T`` where ``Phi(K, k+1)`` is
    the shear ``[[1, 0, -Im D_k], [0, 1, Re D_k], [0, 0, 1]]`` (in metres):

    ``[[a sum u u^T + q sum d d^T, q sum d], [q sum d^T, K q]]`` with
    ``u_k = (cos phi_k, sin phi_k)``, ``d_k = (-Im D_k, Re D_k)``,
    ``a = dt^2 sigma_v^2``, ``q = dt^2 sigma_w^2``.

    Parameters
    ----------
    sums : SegmentSums
        From :func:`segment_sums`, arrays of shape (...).
    V, phi0 : ndarray, shape (...)
        Speed and heading at the segment's start.

    Returns
    -------
    dx, dy : ndarray, shape (...)
        Displacement over the segment.
    S : ndarray, shape (..., 3, 3)
        Process-noise covariance added over the segment.
    """
    # c = dt V e^{i phi0}
    cr, ci = dt * V * np.cos(phi0), dt * V * np.sin(phi0)
    dx, dy = _cmul(cr, ci, *sums.g)
    # sum_k e^{2 i phi_k} = e^{2 i phi0} h
    c2r, c2i = np.cos(2 * phi0), np.sin(2 * phi0)
    hr, hi = _cmul(c2r, c2i, *sums.h)
    # sum D_k (metres) = c d1;  sum |D_k|^2 = |c|^2 d2;  sum D_k^2 = c^2 dd
    Dr, Di = _cmul(cr, ci, *sums.d1)
    DD2 = (dt * V) ** 2 * sums.d2
    ccr, cci = _cmul(cr, ci, cr, ci)
    DDr, DDi = _cmul(ccr, cci, *sums.dd)
    a = dt * dt * sigma_v * sigma_v
    q = dt * dt * sigma_w * sigma_w
    S = np.empty((*np.shape(V), 3, 3), dtype=np.result_type(V, phi0, float))
    # sum cos^2 = K/2 + Re(h)/2, sum sin^2 = K/2 - Re(h)/2, sum cos sin = Im(h)/2
    # sum Im(D)^2 = (|D|^2 - Re D^2)/2, sum Re(D)^2 = (|D|^2 + Re D^2)/2, sum Re D Im D = Im(D^2)/2
    S[..., 0, 0] = a * (K + hr) / 2 + q * (DD2 - DDr) / 2
    S[..., 1, 1] = a * (K - hr) / 2 + q * (DD2 + DDr) / 2
    S[..., 0, 1] = S[..., 1, 0] = a * hi / 2 - q * DDi / 2
    S[..., 0, 2] = S[..., 2, 0] = -q * Di
    S[..., 1, 2] = S[..., 2, 1] = q * Dr
    S[..., 2, 2] = K * q
    return dx, dy, S


def shear_propagate(P5: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> None:
    """``P <- A P A^T`` in place, ``A`` the product of a segment's ``F_k``.

    Per robot ``prod_k F_k = [[1, 0, -dy], [0, 1, dx], [0, 0, 1]]``, so the
    product is row and column operations, ``O(n^2)`` instead of a matrix product.

    Parameters
    ----------
    P5 : ndarray, shape (N, n, 3, n, 3)
        Covariance viewed per robot block; modified in place.
    dx, dy : ndarray, shape (N, n)
        Segment displacement per robot.
    """
    # rows: x_r += -dy_r phi_r ; y_r += dx_r phi_r
    P5[:, :, 0] -= dy[:, :, None, None] * P5[:, :, 2]
    P5[:, :, 1] += dx[:, :, None, None] * P5[:, :, 2]
    # columns, the same
    P5[..., 0] -= dy[:, None, None, :] * P5[..., 2]
    P5[..., 1] += dx[:, None, None, :] * P5[..., 2]


def ranging_information(pos: np.ndarray, sigma_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Square-root information of all ordered-pair ranges, on the position block.

    ``d rho_rs / d p_r = -e_rs``, ``d rho_rs / d p_s = +e_rs`` with
    ``e_rs = (p_s - p_r) / rho_rs``. The pairs ``(r, s)`` and ``(s, r)`` give
    the same row up to sign, so ``H^T R^{-1} H = L L^T`` with one column of
    ``L`` per unordered pair, scaled by ``sqrt(2) / sigma_range``.

    Parameters
    ----------
    pos : ndarray, shape (N, n, 2)
    sigma_range : float

    Returns
    -------
    L : ndarray, shape (N, 2n, n(n-1)/2)
        Rows ``(x_1, y_1, ..., x_n, y_n)``; NaN where two robots coincide.
    rho2 : ndarray, shape (N, n(n-1)/2)
        Squared distances of the pairs ``numpy.triu_indices(n, 1)``.
    """
    N, n, _ = pos.shape
    r, s = np.triu_indices(n, k=1)
    diff = pos[:, s] - pos[:, r]  # p_s - p_r, (N, pairs, 2)
    rho2 = diff[..., 0] ** 2 + diff[..., 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        # sqrt(2)/sigma * e_rs
        e = diff * (np.sqrt(2.0) / sigma_range / np.sqrt(rho2))[..., None]
    cols = np.arange(len(r))
    L = np.zeros((N, n, 2, len(r)), dtype=e.dtype)
    L[:, r, :, cols] = -e.transpose(1, 0, 2)
    L[:, s, :, cols] = e.transpose(1, 0, 2)
    return L.reshape(N, 2 * n, len(r)), rho2


def information_update(P: np.ndarray, L: np.ndarray) -> np.ndarray:
    """``P+ = (P^{-1} + E^T L L^T E)^{-1}`` with ``E`` selecting positions, without inverting ``P``.

    The smaller of ``r`` (the columns of ``L``, one per pair) and ``2n`` (the positions) sets the system solved:

    - ``r <= 2n`` (up to 5 robots): ``P+ = P - B^T (I_r + L^T P_pp L)^{-1} B`` with
      ``B = L^T E P``, an SPD system with eigenvalues >= 1;
    - ``r > 2n``: the push-through identity ``P+ = P - (E P)^T (I + J P_pp)^{-1} J E P``
      with ``J = L L^T``, valid for the rank-deficient ``J`` of relative ranging.

    Parameters
    ----------
    P : ndarray, shape (N, 3n, 3n)
    L : ndarray, shape (N, 2n, r)

    Returns
    -------
    ndarray, shape (N, 3n, 3n), symmetrised.
    """
    pos = _position_rows(P.shape[1] // 3)
    Pp = P[:, pos, :]  # E P, (N, 2n, 3n)
    Lt = np.swapaxes(L, 1, 2)
    if L.shape[2] <= len(pos):
        B = Lt @ Pp  # L^T E P, (N, r, 3n)
        M = np.eye(L.shape[2]) + B[:, :, pos] @ L
        # P+ = P - B^T M^{-1} B
        Pn = P - np.swapaxes(B, 1, 2) @ (np.linalg.inv(M) @ B)
    else:
        J = L @ Lt
        M = np.eye(len(pos)) + J @ Pp[:, :, pos]
        # P+ = P - (E P)^T M^{-1} J E P
        Pn = P - np.swapaxes(Pp, 1, 2) @ (np.linalg.inv(M) @ (J @ Pp))
    return 0.5 * (Pn + np.swapaxes(Pn, 1, 2))


def _position_rows(n: int) -> np.ndarray:
    return (np.arange(n)[:, None] * 3 + np.arange(2)[None, :]).ravel()
