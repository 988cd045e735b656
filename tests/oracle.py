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
    P = np.diag(np.tile(np.asarray(sc.p0_std) ** 2, n))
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
