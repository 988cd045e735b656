"""Your own constrained function: two methods, the same problem, strictly feasible results.

python examples/own_constrained_function.py [--budget 3000]
"""

import argparse

import numpy as np

import globalcoop as gc

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--budget", type=int, default=3000)
budget = parser.parse_args().budget


def f(X):  # X (N, d) -> (N,): the distance to (1, 1, 1), squared
    return ((X - 1.0) ** 2).sum(axis=1)


def ineq(X):  # (N, 1), satisfied where <= 0: sum(x) <= 1
    return X.sum(axis=1, keepdims=True) - 1.0


def eq(X):  # (N, 1), satisfied where = 0: x0 - x2 = 0.5
    return X[:, :1] - X[:, 2:] - 0.5


problem = gc.FunctionProblem(f, ([-2.0] * 3, [2.0] * 3), ineq=ineq, eq=eq, name="quadratic")
for method in ("cmaes", "de", "slsqp"):
    r = gc.minimize(problem, method, budget=budget, seed=0)
    print(f"{method:6s} f = {r.fun:.6f}  x = {np.round(r.x, 4)}  feasible = {r.feasible}  evaluations = {r.nfev}")
print("closed form: f = 1.458333 at x = [0.5833 0.3333 0.0833]")
