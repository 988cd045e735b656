"""G3PCX against the former GA on the families' training instances (``<family>-train-0``), never the test ones.

Why ``ga`` (G3PCX) trails ``ga-sbx`` on the trajectories, and whether a first
population around the start point helps: five configurations, the five
``-train-0`` instances, seeds 0 and 1, 20,000 evaluations, repair mode; a
run's gap is its cost above the best any run reached on that instance.
Writes ``results/tuning/ga-trajectories-train.csv`` (every run) and
``ga-trajectories-train-summary.csv`` (the median gap of each).

Usage::

    python experiments/ga_trajectories_train.py
"""

from __future__ import annotations

from pathlib import Path

import joblib
import pandas as pd
from threadpoolctl import threadpool_limits

import globalcoop as gc

OUT = Path(__file__).resolve().parent.parent / "results" / "tuning"
NAMES = [f"{f}-train-0" for f in ["translate", "line", "crossing", "rendezvous", "disperse"]]
CANDIDATES = {
    "ga (G3PCX, pop 300)": ("ga", {}),
    "ga-sbx": ("ga-sbx", {}),
    "G3PCX pop 100": ("ga", {"pop_size": 100}),
    "G3PCX spread 0.055": ("ga", {"init_spread": 0.055}),
    "G3PCX pop 100 spread 0.055": ("ga", {"pop_size": 100, "init_spread": 0.055}),
    "G3PCX no restarts": ("ga", {"restarts": False}),
    "G3PCX spread 0.055, no restarts": ("ga", {"init_spread": 0.055, "restarts": False}),
}


def one(label, method, options, name, seed):
    with threadpool_limits(1):
        r = gc.minimize(gc.get_scenario(name), method, budget=20000, seed=seed, options=options)
    return label, name, seed, r.fun, r.feasible


def main() -> None:
    jobs = [(lab, m, o, n, s) for lab, (m, o) in CANDIDATES.items() for n in NAMES for s in (0, 1)]
    rows = joblib.Parallel(n_jobs=2)(joblib.delayed(one)(*j) for j in jobs)
    df = pd.DataFrame(rows, columns=["cand", "scen", "seed", "fun", "feas"])
    df["gap"] = df.fun - df.scen.map(df.groupby("scen").fun.min())
    print(df.pivot_table(index="cand", columns="scen", values="gap", aggfunc="median").round(3).to_string())
    df.to_csv(OUT / "ga-trajectories-train.csv", index=False)
    summary = df.groupby("cand").gap.median().rename("median_gap").reset_index()
    summary.to_csv(OUT / "ga-trajectories-train-summary.csv", index=False)
    print(summary.to_string(), "all feasible:", bool(df.feas.all()))


if __name__ == "__main__":
    main()
