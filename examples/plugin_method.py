"""A method of your own: registered once, it runs through minimize, experiments and the report like any other.

python examples/plugin_method.py [--budget 2000]
"""

import argparse
from dataclasses import dataclass

import globalcoop as gc

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--budget", type=int, default=2000)
budget = parser.parse_args().budget


@dataclass(frozen=True)
class RandomSearchOptions(gc.Options):
    """Options of ``random-search``: ``batch``, points a batch (every field is checked against its type)."""

    batch: int = 64


@gc.register_method("random-search", RandomSearchOptions, "uniform random search in batches", replace=True)
def random_search(objective, x0, rng, options):
    # the budgeted objective is the only way to evaluate: it counts, and stops the run when the budget is spent
    while not objective.exhausted:
        objective(rng.uniform(objective.lower, objective.upper, (options.batch, len(x0))))
    return 0, "budget spent"


for method in ("random-search", "cmaes"):
    r = gc.minimize(
        gc.get_scenario("case1"),
        method,
        budget=budget,
        seed=0,
        options={"batch": 32} if method == "random-search" else None,
    )
    print(f"{method:14s} ln det P_m = {r.fun:.4f}, feasible = {r.feasible}, evaluations = {r.nfev}")
