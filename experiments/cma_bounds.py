"""Does pycma's boundary handling depend on the scale it sees? One CMA-ES run on the box against the unit cube.

``cmaes`` runs pycma on the unit cube (every coordinate's range mapped to
[0, 1], the step a fraction of it); ``raw:bipop`` and COCO's pycma entries
run it on the problem's own box. CMA-ES is invariant to that scaling, but
pycma's ``BoundTransform`` is not quite: its margins are
``min((ub - lb) / 2, (1 + |lb|) / 20)``, 5% of the range on [0, 1] and 3% on
[-5, 5]. This script runs plain pycma ask/tell, one run of its default
population and no restart, on ``bbob`` training instances (4 to 15, never
the reported 1 to 3), with the same start and the same normal draws in both
parametrisations (box: step 0.2 x range; cube: step 0.2), with pycma's
bounds and without, and prints the mean final log10 precision (floored at
-8) and the share of COCO's 51 targets reached, paired problem by problem.

Usage::

    python experiments/cma_bounds.py --functions 12 --dims 20 --instances 4-15 --seeds 3 \
        --out results/tuning/cma-bounds-f12-d20.csv
    python experiments/cma_bounds.py --functions 1-24 --dims 5 --instances 4-9 --seeds 1 \
        --out results/tuning/cma-bounds-d5.csv
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

import globalcoop as gc

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_methods import TARGETS, _range, training_instances


def one(problem: str, seed: int, space: str, bounded: bool) -> tuple:
    """One pycma run on ``problem`` (1,000 x d evaluations) in ``space`` ("box" or "cube"); its final precision."""
    import cma

    p = gc.get_problem(problem)
    lo, up = p.lower, p.upper
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(lo, up)
    opts = {"maxfevals": 1000 * p.n_var, "randn": lambda *s: rng.standard_normal(s), "seed": np.nan, "verbose": -9}
    if space == "cube":
        if bounded:
            opts["bounds"] = [0.0, 1.0]
        es = cma.CMAEvolutionStrategy((x0 - lo) / (up - lo), 0.2, opts)
        to_x = lambda Z: lo + (up - lo) * np.asarray(Z)  # noqa: E731
    else:
        if bounded:
            opts["bounds"] = [lo.tolist(), up.tolist()]
        es = cma.CMAEvolutionStrategy(x0, 0.2 * float((up - lo).mean()), opts)
        to_x = np.asarray
    best = np.inf
    with threadpool_limits(1):
        while not es.stop():
            Z = es.ask()
            f = p.evaluate(to_x(Z), count=False).objective
            es.tell(Z, f.tolist())
            best = min(best, float(f.min()))
    precision = max(best - p.target, 1e-8)
    return problem, p.n_var, seed, space, bounded, np.log10(precision), float(np.mean(best - p.target <= TARGETS))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--functions", default="12")
    ap.add_argument("--dims", default="20")
    ap.add_argument("--instances", default="4-15", help="bbob instances within 4-15 (1-3 are reported)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    instances = training_instances(args.instances)
    problems = [
        f"coco:bbob_f{f:03d}_i{i:02d}_d{d:02d}"
        for d in _range(args.dims)
        for f in _range(args.functions)
        for i in instances
    ]
    jobs = [
        (p, 100 * k + s, space, bounded)
        for k, p in enumerate(problems)
        for s in range(args.seeds)
        for space in ("box", "cube")
        for bounded in (True, False)
    ]
    rows = joblib.Parallel(n_jobs=2)(joblib.delayed(one)(*j) for j in jobs)
    df = pd.DataFrame(rows, columns=["problem", "dim", "seed", "space", "bounded", "log10_precision", "share"])
    for bounded, g in df.groupby("bounded"):
        w = g.pivot_table(index=["problem", "seed"], columns="space", values=["log10_precision", "share"])
        worse = int((w["share"]["cube"] < w["share"]["box"]).sum())
        better = int((w["share"]["cube"] > w["share"]["box"]).sum())
        print(
            f"{'with' if bounded else 'without'} pycma's bounds, {len(w)} runs each: mean log10 precision box "
            f"{w['log10_precision']['box'].mean():.2f}, cube {w['log10_precision']['cube'].mean():.2f}; share "
            f"box {w['share']['box'].mean():.3f}, cube {w['share']['cube'].mean():.3f} (cube lower in {worse}, "
            f"higher in {better})"
        )
    if args.out:
        df.to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
