"""Do optimised trajectories localise better with noise? A Monte-Carlo check of a planned optimum.

python examples/validate_run.py [--budget 3000] [--trials 300]
"""

import argparse

import globalcoop as gc

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--budget", type=int, default=3000)
parser.add_argument("--trials", type=int, default=300)
args = parser.parse_args()

sc = gc.get_scenario("case1")
r = gc.minimize(sc, "cmaes", budget=args.budget, seed=1)
for label, U in (("straight guess", sc.initial_guess("straight")), ("cmaes optimum", r.x)):
    v = gc.validate(sc, U, trials=args.trials, seed=0, filter="ukf")
    lo, hi = v.empirical_interval
    print(
        f"{label:15s} planned {v.predicted_logdet:8.3f}  with noise {v.empirical_logdet:8.3f} [{lo:.2f}, {hi:.2f}]"
        f"  NEES {v.nees_mean:.2f}"
    )
