"""A plain, step-by-step implementation of docs/model.md: the oracle the fast evaluator is tested against.

Deliberately naive: explicit block-diagonal ``F_k``, ``G_k``, ``Q`` every
step, explicit ``H`` with one row per ordered pair, the update in
information form with explicit inverses. No shared code with ``globalcoop``.
"""

from __future__ import annotations

import numpy as np


def unpack(U, n, m):
    u = np.asarray(U, dtype=float).reshape(m, n, 2)
    return u[..., 0], u[..., 1]


def oracle_run(sc, U):
    """Return (cost, poses at each ranging (m, n, 3), P after each ranging (m, 3n, 3n))."""
    n, m, dt = sc.n_robots, sc.n_segments, sc.dt
    V, w = unpack(U, n, m)
    x = np.array(sc.starts, dtype=float).copy()
    # a full initial covariance if the scenario has one (a horizon continued from a ranging), else p0_std's
    P = np.array(sc.p0_cov, dtype=float) if sc.p0_cov is not None else np.diag(np.tile(np.asarray(sc.p0_std) ** 2, n))
    Q1 = np.diag([sc.sigma_v**2, sc.sigma_w**2])
    Q = np.zeros((2 * n, 2 * n))
    for r in range(n):
        Q[2 * r : 2 * r + 2, 2 * r : 2 * r + 2] = Q1
    ranged_poses, covs = [], []
    for j in range(m):
        for _ in range(sc.steps[j]):
            F = np.eye(3 * n)
            G = np.zeros((3 * n, 2 * n))
            for r in range(n):
                phi = x[r, 2]
                F[3 * r, 3 * r + 2] = -dt * V[j, r] * np.sin(phi)
                F[3 * r + 1, 3 * r + 2] = dt * V[j, r] * np.cos(phi)
                G[3 * r, 2 * r] = dt * np.cos(phi)
                G[3 * r + 1, 2 * r] = dt * np.sin(phi)
                G[3 * r + 2, 2 * r + 1] = dt
            P = F @ P @ F.T + G @ Q @ G.T
            for r in range(n):
                phi = x[r, 2]
                x[r, 0] = x[r, 0] + dt * V[j, r] * np.cos(phi)
                x[r, 1] = x[r, 1] + dt * V[j, r] * np.sin(phi)
                x[r, 2] = phi + dt * w[j, r]
        rows = []
        for r in range(n):
            for s in range(n):
                if r == s:
                    continue
                d = x[s, :2] - x[r, :2]
                rho = np.hypot(d[0], d[1])
                h = np.zeros(3 * n)
                h[3 * r : 3 * r + 2] = -d / rho
                h[3 * s : 3 * s + 2] = d / rho
                rows.append(h)
        H = np.array(rows)
        R = sc.sigma_range**2 * np.eye(len(rows))
        P = np.linalg.inv(np.linalg.inv(P) + H.T @ np.linalg.inv(R) @ H)
        P = 0.5 * (P + P.T)
        ranged_poses.append(x.copy())
        covs.append(P.copy())
    sign, logdet = np.linalg.slogdet(P)
    assert sign > 0
    return logdet, np.array(ranged_poses), np.array(covs)


def oracle_cost(sc, U):
    return oracle_run(sc, U)[0]


def oracle_perturbed(sc, U):
    """The planned cost averaged over the inputs' noise to second order, term by term (docs/model.md):
    C(U) + 1/2 sum_k [C(U + s_k e_k) + C(U - s_k e_k) - 2 C(U)], s_k = sigma / sqrt(K_j), one input at a time."""
    U = np.asarray(U, dtype=float)
    n, m = sc.n_robots, sc.n_segments
    c0 = oracle_cost(sc, U)
    total = c0
    for j in range(m):
        for r in range(n):
            for which, sigma in ((0, sc.sigma_v), (1, sc.sigma_w)):
                k = 2 * (j * n + r) + which
                s = sigma / np.sqrt(sc.steps[j])
                up, down = U.copy(), U.copy()
                up[k] += s
                down[k] -= s
                total += 0.5 * (oracle_cost(sc, up) + oracle_cost(sc, down) - 2.0 * c0)
    return total


def oracle_unscented(sc, U):
    """The unscented plan, term by term (docs/model.md): the plain mean of C over the 2L sigma points
    U +- sqrt(L) s_k e_k, L = 2nm, s_k = sigma / sqrt(K_j), one input at a time."""
    U = np.asarray(U, dtype=float)
    n, m = sc.n_robots, sc.n_segments
    L = 2 * n * m
    costs = []
    for j in range(m):
        for r in range(n):
            for which, sigma in ((0, sc.sigma_v), (1, sc.sigma_w)):
                k = 2 * (j * n + r) + which
                for sign in (1.0, -1.0):
                    V = U.copy()
                    V[k] += sign * np.sqrt(L) * sigma / np.sqrt(sc.steps[j])
                    costs.append(oracle_cost(sc, V))
    assert len(costs) == 2 * L
    return sum(costs) / len(costs)


def oracle_worst_violations(sc, U):
    """Per kind (speed, turning, separation, goal), the largest single violation, step by step.

    Speed ``|V| - v_max`` and turning ``|w| r_min - |V|`` [m/s] per robot and
    segment; separation ``rho_min - rho`` [m] per pair at each ranging; goal:
    each robot's final distance to its goal [m]. Clipped below at zero.
    """
    n, m = sc.n_robots, sc.n_segments
    V, w = unpack(U, n, m)
    _, poses, _ = oracle_run(sc, U)
    worst = [0.0, 0.0, 0.0, 0.0]
    for j in range(m):
        for r in range(n):
            worst[0] = max(worst[0], abs(V[j, r]) - sc.v_max)
            worst[1] = max(worst[1], abs(w[j, r]) * sc.r_min - abs(V[j, r]))
            for s in range(r + 1, n):
                rho = np.hypot(*(poses[j, s, :2] - poses[j, r, :2]))
                worst[2] = max(worst[2], sc.rho_min - rho)
    for r in range(n):
        worst[3] = max(worst[3], np.hypot(*(poses[-1, r, :2] - sc.goals[r])))
    return np.array(worst)


def oracle_strictly_feasible(sc, U, ineq_tol=1e-8, eq_tol=1e-4):
    """The strict test of the model: every inequality to ``ineq_tol``, every goal to ``eq_tol``, per constraint."""
    v = oracle_worst_violations(sc, U)
    return bool(np.all(v[:3] <= ineq_tol) and v[3] <= eq_tol)


def oracle_filter_trial(sc, U, start, odometry, ranges, filter="ekf", iekf_tol=1e-10, iekf_max_iter=20):
    """One open-loop Monte-Carlo trial, step by step: (final error (3n,), final P (3n, 3n)).

    ``start`` (3n,), ``odometry`` (K, n, 2), ``ranges`` (m, n(n-1)): the
    standard-normal draws of the trial. The truth moves by Euler with noisy
    inputs; the filter predicts with the nominal inputs (explicit ``F_k``,
    ``G_k``) and updates with every ordered pair's noisy range: the EKF in
    Joseph form, the iterated EKF (Gauss-Newton on the MAP cost), or the
    unscented update (alpha 1, beta 2, kappa 0).
    """
    n, m, dt = sc.n_robots, sc.n_segments, sc.dt
    d = 3 * n
    V, w = unpack(U, n, m)
    x0 = np.array(sc.starts, dtype=float).reshape(d)
    p0 = np.tile(np.asarray(sc.p0_std), n)
    truth = x0 + start * p0
    est = x0.copy()
    P = np.diag(p0**2)
    Q = np.diag(np.tile([sc.sigma_v**2, sc.sigma_w**2], n))
    R = sc.sigma_range**2 * np.eye(n * (n - 1))
    pairs = [(r, s) for r in range(n) for s in range(n) if r != s]

    def h(x):
        return np.array([np.hypot(x[3 * s] - x[3 * r], x[3 * s + 1] - x[3 * r + 1]) for r, s in pairs])

    def jac(x):
        H = np.zeros((len(pairs), d))
        for i, (r, s) in enumerate(pairs):
            rho = np.hypot(x[3 * s] - x[3 * r], x[3 * s + 1] - x[3 * r + 1])
            for a in range(2):
                e = (x[3 * s + a] - x[3 * r + a]) / rho
                H[i, 3 * r + a], H[i, 3 * s + a] = -e, e
        return H

    def joseph(P, K, H):
        A = np.eye(d) - K @ H
        return A @ P @ A.T + K @ R @ K.T

    k = 0
    for j in range(m):
        for _ in range(sc.steps[j]):
            F, G = np.eye(d), np.zeros((d, 2 * n))
            new_truth, new_est = truth.copy(), est.copy()
            for r in range(n):
                phi, tphi = est[3 * r + 2], truth[3 * r + 2]
                F[3 * r, 3 * r + 2] = -dt * V[j, r] * np.sin(phi)
                F[3 * r + 1, 3 * r + 2] = dt * V[j, r] * np.cos(phi)
                G[3 * r, 2 * r], G[3 * r + 1, 2 * r], G[3 * r + 2, 2 * r + 1] = dt * np.cos(phi), dt * np.sin(phi), dt
                vt = V[j, r] + sc.sigma_v * odometry[k, r, 0]
                wt = w[j, r] + sc.sigma_w * odometry[k, r, 1]
                new_truth[3 * r : 3 * r + 3] += dt * np.array([vt * np.cos(tphi), vt * np.sin(tphi), wt])
                new_est[3 * r : 3 * r + 3] += dt * np.array([V[j, r] * np.cos(phi), V[j, r] * np.sin(phi), w[j, r]])
            truth, est = new_truth, new_est
            P = F @ P @ F.T + G @ Q @ G.T
            k += 1
        z = h(truth) + sc.sigma_range * ranges[j]
        if filter == "ekf":
            H = jac(est)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            est, P = est + K @ (z - h(est)), joseph(P, K, H)
        elif filter == "iekf":
            xi = est.copy()
            for _ in range(iekf_max_iter):
                H = jac(xi)
                K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
                nxt = est + K @ (z - h(xi) - H @ (est - xi))
                done = np.max(np.abs(nxt - xi)) <= iekf_tol
                xi = nxt
                if done:
                    break
            H = jac(xi)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            est, P = xi, joseph(P, K, H)
        else:  # unscented, alpha = 1, beta = 2, kappa = 0: lambda = 0
            L = np.linalg.cholesky(P)
            X = [est] + [est + np.sqrt(d) * L[:, i] for i in range(d)] + [est - np.sqrt(d) * L[:, i] for i in range(d)]
            wm = [0.0] + [1 / (2 * d)] * (2 * d)
            wc = [2.0] + [1 / (2 * d)] * (2 * d)
            Z = [h(x) for x in X]
            zhat = sum(a * zz for a, zz in zip(wm, Z))
            Pzz = R + sum(c * np.outer(zz - zhat, zz - zhat) for c, zz in zip(wc, Z))
            Pxz = sum(c * np.outer(x - est, zz - zhat) for c, x, zz in zip(wc, X, Z))
            K = Pxz @ np.linalg.inv(Pzz)
            est, P = est + K @ (z - zhat), P - K @ Pzz @ K.T
    err = truth - est
    err[2::3] = (err[2::3] + np.pi) % (2 * np.pi) - np.pi
    return err, P
