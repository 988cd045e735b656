"""G3PCX against the former GA on the families' training instances (``<family>-train-0``), never the test ones.

Why ``ga`` (G3PCX) trails ``ga-sbx`` on the trajectories, and whether a first
population around the start point helps: five configurations, the five
``-train-0`` instances, seeds 0 and 1, 20,000 evaluations, repair mode; a
run's gap is its cost above the best any run reached on that instance.
Writes ``results/tuning/ga-trajectories-train.csv`` (every run) and
``ga-trajectories-train-summary.csv`` (the median gap of each).

Usage::

    python experiments/ga_trajectories_train.py
    python experiments/ga_trajectories_train.py --only "ga-sbx;G3PCX spread 0.055, share 0.5" --tag -2
    python experiments/ga_trajectories_train.py --only "ga;ga-sbx" --instances 1-4 --seeds 3 --tag -6
    python experiments/ga_trajectories_train.py --only "cmaes;cmaes, box" --instances 1-4 --seeds 3 --tag=-cmaes-space

The last candidates are ``cmaes`` on the unit cube and on the box
(``results/tuning/ga-trajectories-train-cmaes-space*.csv``), ``cmaes-ipop``, and
``sa`` with 4 chains and with 8. Fresh training instances, ``-train-5`` to
``-train-8``, checked what the first ones chose::

    python experiments/ga_trajectories_train.py --only "G3PCX + SBX, pop 150;ga-sbx;cmaes;cmaes, box" \
        --instances 5-8 --seeds 3 --tag=-i05-08
    python experiments/ga_trajectories_train.py --only "G3PCX + SBX, pop 150, spread 0.055;G3PCX + SBX, \
pop 150, spread 0.055, share 0.5;cmaes-ipop;sa;sa, chains 8" --instances 5-8 --seeds 3 --tag=-i05-08-b

``--instances`` takes other training instances (``-train-1`` to ``-train-4``:
20 instances), ``--seeds`` more seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import joblib
import pandas as pd
from threadpoolctl import threadpool_limits

import globalcoop as gc

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_methods import _range

OUT = Path(__file__).resolve().parent.parent / "results" / "tuning"
NAMES = [f"{f}-train-0" for f in ["translate", "line", "crossing", "rendezvous", "disperse"]]
CANDIDATES = {
    # each candidate as it last ran: a default that has moved on since is written out (ga's population was 200
    # in the -6 study; G3PCX alone, population 300, is ga-g3pcx)
    "ga": ("ga", {"pop_size": 200}),
    "ga (G3PCX, pop 300)": ("ga-g3pcx", {}),
    "ga-sbx": ("ga-sbx", {}),
    "G3PCX pop 100": ("ga-g3pcx", {"pop_size": 100}),
    "G3PCX spread 0.055": ("ga-g3pcx", {"init_spread": 0.055}),
    "G3PCX pop 100 spread 0.055": ("ga-g3pcx", {"pop_size": 100, "init_spread": 0.055}),
    "G3PCX no restarts": ("ga-g3pcx", {"restarts": False}),
    "G3PCX spread 0.055, no restarts": ("ga-g3pcx", {"init_spread": 0.055, "restarts": False}),
    "G3PCX spread 0.055, share 0.5": ("ga-g3pcx", {"init_spread": 0.055, "init_share": 0.5}),
    "G3PCX spread 0.055, share 0.25": ("ga-g3pcx", {"init_spread": 0.055, "init_share": 0.25}),
    "G3PCX spread 0.055, pop 600": ("ga-g3pcx", {"init_spread": 0.055, "pop_size": 600}),
    "G3PCX spread 0.02": ("ga-g3pcx", {"init_spread": 0.02}),
    "G3PCX spread 0.055, eta zeta 0.3": ("ga-g3pcx", {"init_spread": 0.055, "eta": 0.3, "zeta": 0.3}),
    "G3PCX spread 0.055, 4 families": ("ga-g3pcx", {"init_spread": 0.055, "families": 4}),
    "G3PCX eta zeta 0.05": ("ga-g3pcx", {"eta": 0.05, "zeta": 0.05}),
    "G3PCX spread 0.02, eta zeta 0.05": ("ga-g3pcx", {"init_spread": 0.02, "eta": 0.05, "zeta": 0.05}),
    "G3PCX spread 0.055, eta zeta 0.03": ("ga-g3pcx", {"init_spread": 0.055, "eta": 0.03, "zeta": 0.03}),
    "G3PCX eta 0.05": ("ga-g3pcx", {"eta": 0.05}),
    "G3PCX + SBX": ("ga", {"sbx": True, "pop_size": 300}),
    "G3PCX + SBX, spread 0.02": ("ga", {"sbx": True, "pop_size": 300, "init_spread": 0.02}),
    "G3PCX + SBX, pop 100": ("ga", {"sbx": True, "pop_size": 100}),
    "G3PCX + SBX, pop 150": ("ga", {"sbx": True, "pop_size": 150}),
    "G3PCX + SBX, pop 200": ("ga", {"sbx": True, "pop_size": 200}),
    "G3PCX + SBX, pop 150, spread 0.055": ("ga", {"sbx": True, "pop_size": 150, "init_spread": 0.055}),
    "G3PCX + SBX, pop 150, spread 0.055, share 0.5": (
        "ga",
        {"sbx": True, "pop_size": 150, "init_spread": 0.055, "init_share": 0.5},
    ),
    # CMA-ES on the unit cube (its default then) against the problem's own box (pycma's boundary margins differ)
    "cmaes": ("cmaes", {"space": "cube"}),
    "cmaes, box": ("cmaes", {"space": "box"}),
    # the method the box's BIPOP replaced as the default (issue 33's trajectory criterion compares the two)
    "cmaes-ipop": ("cmaes-ipop", {}),
    # the generalised SA with 4 chains (its default) and with 8
    "sa": ("sa", {"chains": 4}),
    "sa, chains 8": ("sa", {"chains": 8}),
}


def one(label, method, options, name, seed):
    with threadpool_limits(1):
        r = gc.minimize(gc.get_scenario(name), method, budget=20000, seed=seed, options=options)
    return label, name, seed, r.fun, r.feasible


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="candidate labels separated by semicolons (default: all)")
    ap.add_argument("--tag", default="", help="suffix of the output files' names")
    ap.add_argument("--instances", default="0", help="training instance numbers, e.g. 0 or 1-4 (default: 0)")
    ap.add_argument("--seeds", type=int, default=2, help="seeds 0 to this - 1 (default: 2)")
    args = ap.parse_args(argv)
    cands = CANDIDATES if args.only is None else {k: CANDIDATES[k] for k in args.only.split(";")}
    names = [n.replace("-train-0", f"-train-{k}") for k in _range(args.instances) for n in NAMES]
    jobs = [(lab, m, o, n, s) for lab, (m, o) in cands.items() for n in names for s in range(args.seeds)]
    rows = joblib.Parallel(n_jobs=2)(joblib.delayed(one)(*j) for j in jobs)
    df = pd.DataFrame(rows, columns=["cand", "scen", "seed", "fun", "feas"])
    df["gap"] = df.fun - df.scen.map(df.groupby("scen").fun.min())
    print(df.pivot_table(index="cand", columns="scen", values="gap", aggfunc="median").round(3).to_string())
    df.to_csv(OUT / f"ga-trajectories-train{args.tag}.csv", index=False)
    summary = df.groupby("cand").gap.median().rename("median_gap").reset_index()
    summary.to_csv(OUT / f"ga-trajectories-train{args.tag}-summary.csv", index=False)
    print(summary.to_string(), "all feasible:", bool(df.feas.all()))


if __name__ == "__main__":
    main()
