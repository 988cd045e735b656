"""Your own scenario: a file of robots, optimised from its straight guess and compared with it.

python examples/own_scenario.py [--budget 5000]
"""

import argparse
import tempfile
from pathlib import Path

import globalcoop as gc

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--budget", type=int, default=5000)
budget = parser.parse_args().budget

SCENARIO = """
name = "convoy"
dt = 0.1
segments = 4
segment_duration = 10.0
sigma_v = 0.025
sigma_w = 0.035
sigma_range = 0.05
p0_std = [0.1, 0.1, 0.017453292519943295]
v_max = 0.5
r_min = 0.5
rho_min = 0.5

[[robots]]
start = [0.0, 0.0, 1.5707963267948966]
goal = [0.0, 10.0]

[[robots]]
start = [2.0, 0.0, 1.5707963267948966]
goal = [2.0, 10.0]

[[robots]]
start = [4.0, 0.0, 1.5707963267948966]
goal = [4.0, 10.0]
"""

with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "convoy.toml"
    path.write_text(SCENARIO)
    sc = gc.load_scenario(path)
guess = gc.CostEvaluator(sc).cost(sc.initial_guess("straight"))
r = gc.minimize(sc, "cmaes", budget=budget, seed=1)  # repair mode: the last segment lands on the goals
print(f"{sc.name}: ln det P_m {guess:.4f} (straight) -> {r.fun:.4f} (cmaes), strictly feasible: {r.feasible}")
print(f"that is {(guess - r.fun) / 2.302585:.2f} orders of magnitude of det P_m")
