"""Which method ``auto`` hands a constrained problem to, chosen on training data only.

Two kinds of constrained problem, neither of them reported:

- COCO's ``bbob-constrained``, the nine objectives with one constraint that
  ``results/bbob`` reports on instance 1 in 5-D, here on instances 2 to 4 in
  5-D (and 2-D), 1,000 x d evaluations; a run is scored as the report scores
  that suite: the share of COCO's 51 targets its final precision reaches
  over the best run any candidate made on the problem (infeasible: none);
- the families' training instances (``<family>-train-0``), seeds 0 and 1,
  20,000 evaluations, repair mode; a run's gap is its cost above the best
  any candidate reached on the instance.

Writes ``results/tuning/auto-constrained.csv`` (every run) and prints the
mean share and the median gap of each candidate.

``--lead`` asks a second question on the same kinds of training data: does
``auto``'s constrained branch do better with a lead (``constrained_lead``:
another method on a share of the budget, then ``mbh`` from its best point)?
It runs the schedules beside ``mbh`` and the single methods a held-out cell
compares ``auto`` with, on the families' ``-train-1`` to ``-train-4``
instances (3 seeds) and the same ``bbob-constrained`` instances, and prints,
besides the means, in how many training instances each candidate's median
is within 0.05 nats of the best single method's median (the held-out
criterion). Writes ``results/tuning/auto-constrained-lead.csv``.

``--patience`` runs ``mbh``'s restart rule (its ``patience``, failed hops
in a row before a restart from random starts) on the same training data,
beside the same single methods; writes ``results/tuning/mbh-patience.csv``.

Usage::

    python experiments/auto_train.py [--lead | --patience]
"""

from __future__ import annotations

import sys
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

import globalcoop as gc

OUT = Path(__file__).resolve().parent.parent / "results" / "tuning"
#: (``cmaes-cube``: the CMA-ES of the committed tables, made while ``cmaes`` searched the unit cube; ``cmaes+slsqp``
#: runs on it alone, but as a lead inside ``auto`` it takes ``cmaes``'s box now, so that row no longer reproduces)
CANDIDATES = ("mbh", "slsqp-multistart", "sa", "cmaes-cube", "de")
COCO = [f"coco:bbob-constrained_f{f:03d}_i{i:02d}_d{d:02d}" for d in (2, 5) for f in range(1, 50, 6) for i in (2, 3, 4)]
FAMILIES = [f"{f}-train-0" for f in ("translate", "line", "crossing", "rendezvous", "disperse")]
TARGETS = 10.0 ** np.linspace(2, -8, 51)


#: the options of single methods whose defaults moved after these runs were made, as they ran then (``cmaes+slsqp``
#: on the unit cube, ``sa`` with 4 chains), so that the committed tables reproduce
AS_RUN = {"cmaes+slsqp": {"space": "cube"}, "sa": {"chains": 4}}

#: ``--lead``'s candidates: (label, method, options); the single methods first
SINGLE = ("mbh", "slsqp-multistart", "cmaes+slsqp", "sa")
LEADS = [(m, m, None) for m in SINGLE] + [
    (f"{lead} {share} then mbh", "auto", {"constrained_lead": lead, "constrained_lead_share": share})
    for lead, share in (("slsqp-multistart", 0.25), ("slsqp-multistart", 0.5), ("cmaes+slsqp", 0.25))
]
#: ``--patience``'s candidates: ``mbh``'s failed hops before a restart (8, its default, is the row ``mbh``)
PATIENCE = [(m, m, None) for m in SINGLE] + [(f"mbh, patience {k}", "mbh", {"patience": k}) for k in (1, 2, 4, 16, 32)]
LEAD_FAMILIES = [
    f"{f}-train-{k}" for f in ("translate", "line", "crossing", "rendezvous", "disperse") for k in (1, 2, 3, 4)
]


def _one(method: str, name: str, seed: int, options: dict | None = None, label: str | None = None) -> tuple:
    options = AS_RUN.get(method) if options is None else options
    with threadpool_limits(1):
        if name.startswith("coco:"):
            p = gc.get_problem(name)
            r = gc.minimize(p, method, budget=1000 * p.n_var, seed=seed, options=options)
            kind = "bbob-constrained"
        else:
            r = gc.minimize(gc.get_scenario(name), method, budget=20_000, seed=seed, options=options)
            kind = "trajectories"
    return kind, label or method, name, seed, r.fun if r.feasible else np.inf, r.feasible, r.wall_time


def _scored(rows: list) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every run with its gap to the best run on its problem, and the ``bbob-constrained`` runs' shares."""
    df = pd.DataFrame(rows, columns=["kind", "method", "problem", "seed", "fun", "feasible", "wall_time"])
    df["best"] = df.problem.map(df[np.isfinite(df.fun)].groupby("problem").fun.min())
    df["gap"] = df.fun - df.best
    coco = df[df.kind == "bbob-constrained"].copy()
    coco["share"] = [float(np.mean(g <= TARGETS)) for g in np.maximum(coco.gap, 1e-8)]
    coco["dim"] = coco.problem.str.extract(r"_d(\d+)$")[0].astype(int)
    return df, coco


def lead(candidates: list = LEADS, out: str = "auto-constrained-lead.csv") -> int:
    """``--lead``: schedules for the constrained branch against ``mbh`` alone, on training data.

    ``--patience`` asks the same of ``mbh``'s own restart rule (:data:`PATIENCE`).
    """
    jobs = [(m, n, s, o, label) for label, m, o in candidates for n in COCO for s in (0,)]
    jobs += [(m, n, s, o, label) for label, m, o in candidates for n in LEAD_FAMILIES for s in (0, 1, 2)]
    rows = joblib.Parallel(n_jobs=2)(joblib.delayed(_one)(*j) for j in jobs)
    df, coco = _scored(rows)
    print("bbob-constrained, instances 2-4: share of (run, target) pairs over the best run here")
    print(coco.pivot_table(index="method", columns="dim", values="share").round(3).to_string())
    traj = df[df.kind == "trajectories"]
    medians = traj.pivot_table(index="problem", columns="method", values="gap", aggfunc="median")
    best_single = medians[list(SINGLE)].min(axis=1)
    summary = pd.DataFrame(
        {
            "median gap": traj.groupby("method").gap.median(),
            "mean of medians": medians.mean(),
            "within 0.05 of the best single": (medians.sub(best_single, axis=0) <= 0.05).sum(),
            "wall [s]": traj.groupby("method").wall_time.median(),
        }
    )
    print(f"families' -train-1 to -train-4 ({medians.shape[0]} instances), 3 seeds: gaps to the best run here [nats]")
    print(summary.round(3).to_string())
    print("all feasible:", bool(df.feasible.all()))
    df.merge(coco[["problem", "method", "seed", "share"]], on=["problem", "method", "seed"], how="left").to_csv(
        OUT / out, index=False
    )
    return 0


def main() -> int:
    if "--lead" in sys.argv[1:]:
        return lead()
    if "--patience" in sys.argv[1:]:
        return lead(PATIENCE, "mbh-patience.csv")
    jobs = [(m, n, s) for m in CANDIDATES for n in COCO for s in (0,)]
    jobs += [(m, n, s) for m in CANDIDATES for n in FAMILIES for s in (0, 1)]
    rows = joblib.Parallel(n_jobs=2)(joblib.delayed(_one)(*j) for j in jobs)
    df, coco = _scored(rows)
    print("bbob-constrained, instances 2-4: share of (run, target) pairs over the best run here")
    print(coco.pivot_table(index="method", columns="dim", values="share").round(3).to_string())
    traj = df[df.kind == "trajectories"]
    print("families' -train-0, 2 seeds: median gap to the best run here [nats]")
    print(traj.groupby("method").gap.median().round(3).to_string())
    print("all feasible:", bool(df.feasible.all()))
    df.merge(coco[["problem", "method", "share"]], on=["problem", "method"], how="left").to_csv(
        OUT / "auto-constrained.csv", index=False
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
