"""A globalcoop problem out to pymoo: the robots' trajectory problem under pymoo's own GA.

python examples/export_to_pymoo.py [--budget 2000]
"""

import argparse

import numpy as np
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.optimize import minimize

import globalcoop as gc

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--budget", type=int, default=2000)
budget = parser.parse_args().budget

problem = gc.TrajectoryProblem(gc.get_scenario("case1"), "repair")
# start the population at the straight guess and random feasible starts, as the project's own GA does
start = np.vstack([problem.initial_guess(), problem.random_starts(np.random.default_rng(0), 39)])
res = minimize(gc.to_pymoo(problem), GA(pop_size=40, sampling=start), ("n_eval", budget), seed=1)
best = problem.evaluate(res.X[None])
print(
    f"pymoo GA: ln det P_m = {float(best.cost[0]):.4f}, strictly feasible = {bool(best.feasible[0])}, "
    f"evaluations counted = {problem.nfev}"
)
