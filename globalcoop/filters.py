"""The estimation maths of the Monte-Carlo filters: pure, batched functions.

Every function takes a state ``x`` of shape ``(..., d)`` with ``d = 3n``
(``[x_1, y_1, phi_1, ..., x_n, y_n, phi_n]``) and a covariance ``P`` of shape
``(..., d, d)``; the leading dimensions (candidates, trials) are any and are
kept. Nothing here draws random numbers or knows a scenario: the
simulation in :mod:`globalcoop.robots.montecarlo` calls these.

Three filters share the EKF prediction (:func:`predict`) and differ in the
ranging update (:data:`UPDATES`):

- ``"ekf"``: :func:`ekf_update`, the Jacobian at the prior estimate, Joseph form;
- ``"iekf"``: :func:`iekf_update`, Gauss-Newton iterations of the same update
  on the MAP cost, relinearising the ranges at each iterate;
- ``"ukf"``: :func:`ukf_update`, an unscented (sigma-point) ranging update on
  top of the EKF propagation. The motion model is nearly linear over one
  10 ms step and the excess error of the plain EKF enters at the ranges,
  so only the update is unscented.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .model import euler_step

__all__ = [
    "IEKF_MAX_ITER",
    "IEKF_TOL",
    "UKF_ALPHA",
    "UKF_BETA",
    "UKF_KAPPA",
    "UPDATES",
    "ekf_update",
    "iekf_update",
    "predict",
    "range_model",
    "ranges",
    "ukf_update",
]

#: Iterated EKF: stop a trial when no state component moves more than this (m or rad) in one iteration ...
IEKF_TOL = 1e-10
#: ... or after this many relinearisations.
IEKF_MAX_ITER = 20
#: Unscented transform (Wan & van der Merwe's scaled form): spread, prior-knowledge weight, secondary scaling.
UKF_ALPHA, UKF_BETA, UKF_KAPPA = 1.0, 2.0, 0.0


def predict(x: np.ndarray, P: np.ndarray, V: np.ndarray, w: np.ndarray, dt: float, q: tuple[float, float]):
    """One forward-Euler EKF prediction of ``n`` unicycles, Jacobians at the estimate.

    Parameters
    ----------
    x : ndarray, shape (..., 3n)
    P : ndarray, shape (..., 3n, 3n)
    V, w : ndarray, shape (..., n)
        The inputs the filter believes were applied (odometry).
    dt : float
    q : (float, float)
        Odometry variances ``(sigma_v^2, sigma_w^2)``.

    Returns
    -------
    x, P : the predicted state and covariance (new arrays).
    """
    lead, d = x.shape[:-1], x.shape[-1]
    n = d // 3
    xs = x.reshape(*lead, n, 3)
    phi = xs[..., 2]
    c, s = np.cos(phi), np.sin(phi)
    out = euler_step(xs, V, w, dt)
    # F_k = I + [[0, 0, a], [0, 0, b], [0, 0, 0]] per robot, a = -dt V sin(phi), b = dt V cos(phi):
    # F P F^T as two rank-structured row and column operations instead of two dense products
    a, b = -dt * V * s, dt * V * c
    P = P.reshape(*lead, n, 3, n, 3).copy()
    P[..., 0, :, :] += a[..., None, None] * P[..., 2, :, :]
    P[..., 1, :, :] += b[..., None, None] * P[..., 2, :, :]
    P[..., 0] += a[..., None, None, :] * P[..., 2]
    P[..., 1] += b[..., None, None, :] * P[..., 2]
    # + G_k Q G_k^T, G_k = dt [[cos phi, 0], [sin phi, 0], [0, 1]]: per robot
    # dt^2 [[c^2 q_v, c s q_v, 0], [c s q_v, s^2 q_v, 0], [0, 0, q_w]]
    r = np.arange(n)
    h = dt * dt
    P[..., r, 0, r, 0] += h * q[0] * c * c
    P[..., r, 0, r, 1] += h * q[0] * c * s
    P[..., r, 1, r, 0] += h * q[0] * c * s
    P[..., r, 1, r, 1] += h * q[0] * s * s
    P[..., r, 2, r, 2] += h * q[1]
    return out.reshape(*lead, d), P.reshape(*lead, d, d)


def range_model(x: np.ndarray, r_idx: np.ndarray, s_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted ranges and their Jacobian for the measured pairs ``(r_idx[i], s_idx[i])``.

    Parameters
    ----------
    x : ndarray, shape (..., 3n)
    r_idx, s_idx : ndarray of int, shape (M,)

    Returns
    -------
    rho : ndarray, shape (..., M)
    H : ndarray, shape (..., M, 3n)
    """
    lead, d = x.shape[:-1], x.shape[-1]
    rho, diff = _ranges(x.reshape(*lead, d // 3, 3), r_idx, s_idx)
    e = diff / rho[..., None]
    H = np.zeros((*lead, len(r_idx), d))
    rows = np.arange(len(r_idx))
    for a in range(2):
        # d rho_rs / d p_r = -(p_s - p_r) / rho_rs,  d rho_rs / d p_s = +(p_s - p_r) / rho_rs
        H[..., rows, 3 * r_idx + a] = -e[..., a]
        H[..., rows, 3 * s_idx + a] = e[..., a]
    return rho, H


def _ranges(poses: np.ndarray, r_idx: np.ndarray, s_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    diff = poses[..., s_idx, :2] - poses[..., r_idx, :2]
    # rho_rs = ||p_s - p_r||
    return np.sqrt((diff**2).sum(axis=-1)), diff


def ranges(poses: np.ndarray, r_idx: np.ndarray, s_idx: np.ndarray) -> np.ndarray:
    """Distances of the pairs ``(r_idx[i], s_idx[i])`` for poses (..., n, 3): shape (..., M)."""
    return _ranges(poses, r_idx, s_idx)[0]


def _gain(P: np.ndarray, H: np.ndarray, var: float) -> np.ndarray:
    Ht = np.swapaxes(H, -1, -2)
    # S = H P H^T + R,  R = sigma_range^2 I
    S = H @ P @ Ht + var * np.eye(H.shape[-2])
    # K = P H^T S^{-1}  (S and P symmetric: K^T = S^{-1} H P)
    return np.swapaxes(np.linalg.solve(S, H @ P), -1, -2)


def _joseph(P: np.ndarray, K: np.ndarray, H: np.ndarray, var: float) -> np.ndarray:
    # P+ = (I - K H) P (I - K H)^T + K R K^T
    A = np.eye(P.shape[-1]) - K @ H
    P = A @ P @ np.swapaxes(A, -1, -2) + var * K @ np.swapaxes(K, -1, -2)
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def ekf_update(x, P, z, r_idx, s_idx, var: float):
    """The EKF ranging update, linearised at the prior estimate, Joseph form.

    Parameters
    ----------
    x : ndarray, shape (..., 3n)
    P : ndarray, shape (..., 3n, 3n)
    z : ndarray, shape (..., M)
        Measured ranges of the pairs ``(r_idx, s_idx)``.
    var : float
        Range variance ``sigma_range^2``.

    Returns
    -------
    x, P : the posterior state and covariance.
    """
    rho, H = range_model(x, r_idx, s_idx)
    K = _gain(P, H, var)
    # x+ = x + K (z - h(x))
    x = x + (K @ (z - rho)[..., None])[..., 0]
    return x, _joseph(P, K, H, var)


def iekf_update(x, P, z, r_idx, s_idx, var: float, *, tol: float = IEKF_TOL, max_iter: int = IEKF_MAX_ITER):
    """The iterated EKF ranging update: Gauss-Newton on the MAP cost of prior and ranges.

    From ``x_0 = x^-`` each iteration relinearises the ranges at ``x_i``::

        x_{i+1} = x^- + K_i (z - h(x_i) - H_i (x^- - x_i)),   K_i = P^- H_i^T (H_i P^- H_i^T + R)^{-1}

    Stopping rule, per trial: stop when ``max |x_{i+1} - x_i| <= tol`` (in
    metres and radians), or after ``max_iter`` iterations. The covariance is
    the Joseph form with the Jacobian and gain at the last iterate. One
    iteration is the plain EKF update.

    Parameters and returns as :func:`ekf_update`.
    """
    x_prior, xi = x, x
    active = np.ones(x.shape[:-1], dtype=bool)
    for _ in range(max_iter):
        rho, H = range_model(xi, r_idx, s_idx)
        K = _gain(P, H, var)
        innovation = z - rho - (H @ (x_prior - xi)[..., None])[..., 0]
        nxt = x_prior + (K @ innovation[..., None])[..., 0]
        step = np.abs(nxt - xi).max(axis=-1)
        xi = np.where(active[..., None], nxt, xi)
        active &= step > tol
        if not active.any():
            break
    _, H = range_model(xi, r_idx, s_idx)
    K = _gain(P, H, var)
    return xi, _joseph(P, K, H, var)


def ukf_update(x, P, z, r_idx, s_idx, var: float, *, alpha=UKF_ALPHA, beta=UKF_BETA, kappa=UKF_KAPPA):
    """An unscented ranging update: sigma points of the prior through the range function.

    With ``lambda = alpha^2 (d + kappa) - d`` and ``L L^T = P^-``::

        X_0 = x^-,  X_{+-i} = x^- +- sqrt(d + lambda) L e_i          (2d + 1 points)
        W^m_0 = lambda / (d + lambda),  W^c_0 = W^m_0 + 1 - alpha^2 + beta,  W_i = 1 / (2 (d + lambda))
        z^ = sum W^m h(X),  P_zz = sum W^c (h(X) - z^)(h(X) - z^)^T + R,  P_xz = sum W^c (X - x^-)(h(X) - z^)^T
        K = P_xz P_zz^{-1},  x+ = x^- + K (z - z^),  P+ = P^- - K P_zz K^T

    Parameters and returns as :func:`ekf_update`; ``alpha, beta, kappa``
    default to :data:`UKF_ALPHA`, :data:`UKF_BETA`, :data:`UKF_KAPPA`.
    """
    d = x.shape[-1]
    lam = alpha**2 * (d + kappa) - d
    L = np.linalg.cholesky(P)
    spread = np.sqrt(d + lam) * np.swapaxes(L, -1, -2)  # rows: the scaled columns of L
    X = np.concatenate([x[..., None, :], x[..., None, :] + spread, x[..., None, :] - spread], axis=-2)
    wm = np.full(2 * d + 1, 0.5 / (d + lam))
    wc = wm.copy()
    wm[0] = lam / (d + lam)
    wc[0] = wm[0] + 1.0 - alpha**2 + beta
    Z = range_model(X, r_idx, s_idx)[0]  # (..., 2d + 1, M)
    zhat = np.einsum("k,...km->...m", wm, Z)
    dZ, dX = Z - zhat[..., None, :], X - x[..., None, :]
    Pzz = np.einsum("k,...ki,...kj->...ij", wc, dZ, dZ) + var * np.eye(len(r_idx))
    Pxz = np.einsum("k,...ki,...kj->...ij", wc, dX, dZ)
    K = np.swapaxes(np.linalg.solve(Pzz, np.swapaxes(Pxz, -1, -2)), -1, -2)
    x = x + (K @ (z - zhat)[..., None])[..., 0]
    P = P - K @ Pzz @ np.swapaxes(K, -1, -2)
    return x, 0.5 * (P + np.swapaxes(P, -1, -2))


#: The ranging update of each filter name.
UPDATES: dict[str, Callable] = {"ekf": ekf_update, "iekf": iekf_update, "ukf": ukf_update}
