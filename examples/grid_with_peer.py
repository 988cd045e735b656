"""A grid from Python: the project's methods and a peer on a scenario and a pymoo problem, then the report.

python examples/grid_with_peer.py [--budget 2000] [--out runs/example-grid]
"""

import argparse

import globalcoop as gc
from globalcoop.report import write_report

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--budget", type=int, default=2000)
parser.add_argument("--out", default="runs/example-grid")
args = parser.parse_args()

exp = gc.Experiment(
    name="example-grid",
    problems=["case1", "pymoo:g6"],
    methods=["cmaes", "de", "scipy:dual_annealing"],
    seeds=2,
    budget=args.budget,
)
stats = gc.run_experiment(exp, args.out, quiet=True)  # run again: resumes; edit and run again: grows
print(f"{stats['ran']} run(s) now, {stats['done_before']} recorded before")
for path in write_report(args.out, baseline="cmaes"):
    print("wrote", path)
