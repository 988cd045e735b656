"""Issue 35's check: each project method's result against the true constrained optimum, at the default tolerances.

Two problems: the issue's 6-D Rosenbrock function in ``[-2, 2]^6`` with
``sum(x^2) <= 0.14`` and ``x0 + x1 = 0.5`` (optimum 4.358996, quoted by the
issue; the script recomputes it with SLSQP from many starts at tight
tolerances and prints both), and pymoo's ``g6`` (optimum
-6961.81387558015, pymoo's). One seed a method; prints the result minus the
optimum, the largest violation of each constraint, and whether the run is
strictly feasible, so a result below the optimum shows how far the
tolerance was used (at the defaults: the generic rule ``G <= 0``,
``|H| <= 1e-8`` for the Rosenbrock function, pymoo's ``G <= 0`` for g6).

Usage::

    python experiments/tolerance_check.py
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.optimize import minimize as scipy_minimize

import globalcoop as gc

METHODS = ("de", "ga", "sa", "cmaes", "mbh", "slsqp-multistart", "cmaes+slsqp", "auto")


def rosen(X):
    return (100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2).sum(axis=1)


def ineq(X):  # sum(x^2) <= 0.14
    return (X**2).sum(axis=1, keepdims=True) - 0.14


def eq(X):  # x0 + x1 = 0.5
    return X[:, :1] + X[:, 1:2] - 0.5


def rosenbrock_optimum() -> float:
    """The constrained optimum by SLSQP from 200 starts, constraints met to 1e-12 (a check of the issue's figure)."""
    rng = np.random.default_rng(0)
    cons = [{"type": "ineq", "fun": lambda x: 0.14 - x @ x}, {"type": "eq", "fun": lambda x: x[0] + x[1] - 0.5}]
    best = np.inf
    for _ in range(200):
        r = scipy_minimize(
            lambda x: float(rosen(x[None])[0]),
            rng.uniform(-0.3, 0.3, 6),
            method="SLSQP",
            constraints=cons,
            bounds=[(-2, 2)] * 6,
            options={"ftol": 1e-15, "maxiter": 500},
        )
        if r.success and r.x @ r.x <= 0.14 + 1e-12 and abs(r.x[0] + r.x[1] - 0.5) <= 1e-12:
            best = min(best, float(r.fun))
    return best


def main() -> int:
    opt = rosenbrock_optimum()
    print(
        f"6-D Rosenbrock, sum(x^2) <= 0.14, x0 + x1 = 0.5: optimum {opt:.6f} (SLSQP, 200 starts; the issue: 4.358996)"
    )
    problems = {
        "rosenbrock-6": (lambda: gc.FunctionProblem(rosen, ([-2.0] * 6, [2.0] * 6), ineq=ineq, eq=eq), opt, 20000),
        "pymoo:g6": (lambda: gc.get_problem("pymoo:g6"), -6961.81387558015, 5000),
    }
    print("| problem | method | fun | fun - optimum | largest violation per constraint | feasible |")
    print("|---|---|---:|---:|---|---|")
    for name, (make, optimum, budget) in problems.items():
        for method in METHODS:
            r = gc.minimize(make(), method, budget=budget, seed=0)
            viol = ", ".join(f"{k} {v:.1e}" for k, v in r.violations.items())
            print(f"| {name} | {method} | {r.fun:.6f} | {r.fun - optimum:+.2e} | {viol} | {r.feasible} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
