"""Produce or update the shipped best-known costs (globalcoop/data/best_known.json).

The procedure, for each scenario named:

1. large-budget runs (default 60,000 evaluations) of the methods given
   (default ``slsqp-multistart``, ``cmaes+slsqp`` and ``mbh``) in repair
   mode, for the seeds given;
2. every strictly feasible record of the run directories given with
   ``--runs`` (committed experiments), so that a run that beats a record
   updates it;
3. the lowest strictly feasible cost wins; it is recomputed from its ``U``
   (cost to 1e-9, strict feasibility) before it is written. A record is only
   ever replaced by a lower cost.

Usage::

    python experiments/best_known.py case1 case2 crossing-test-0..1 --budget 60000 --seeds 0 1 --n-jobs 2
    python experiments/best_known.py case2 --methods mbh slsqp-multistart --seeds 1 2 3
    python experiments/best_known.py --runs results/paper results/families   # fold in experiments only
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import joblib

import globalcoop as gc
from globalcoop.experiment import read_runs
from globalcoop.robots.targets import BEST_KNOWN_FILE, best_known_table, check_record
from globalcoop.robots.testbed import instance_name, parse_instance_name

DATA = Path(gc.__file__).parent / "data" / BEST_KNOWN_FILE
METHODS = ("slsqp-multistart", "cmaes+slsqp", "mbh")


def _names(entries: list[str]) -> list[str]:
    out = []
    for e in entries:
        parsed = parse_instance_name(e)
        out += [instance_name(f, sp, i, sd) for f, sp, i, sd in parsed] if parsed else [e]
    return out


def _run(name: str, method: str, seed: int, budget: int) -> dict:
    from threadpoolctl import threadpool_limits

    sc = gc.get_scenario(name)
    with threadpool_limits(1):
        r = gc.minimize(sc, method, budget=budget, seed=seed, constraints="repair")
    return {
        "name": name,
        "cost": r.fun,
        "U": r.x.tolist(),
        "feasible": r.feasible,
        "source": f"{method} repair seed {seed}, budget {budget}",
        "wall_time": r.wall_time,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="*", help="scenario names or family ranges to run at large budget")
    ap.add_argument("--budget", type=int, default=60_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--methods", nargs="+", default=list(METHODS))
    ap.add_argument("--runs", nargs="*", default=[], help="run directories whose feasible records are folded in")
    args = ap.parse_args(argv)

    table = best_known_table()
    candidates: list[dict] = []
    names = _names(args.scenarios)
    tasks = [(n, m, s) for n in names for m in args.methods for s in args.seeds]
    t0 = time.perf_counter()
    if tasks:
        par = joblib.Parallel(n_jobs=args.n_jobs, return_as="generator_unordered")
        for rec in par(joblib.delayed(_run)(n, m, s, args.budget) for n, m, s in tasks):
            print(f"{rec['name']:<22} {rec['source']:<48} {rec['cost']:.6f} {rec['wall_time']:.0f}s", flush=True)
            if rec["feasible"]:
                candidates.append(rec)
    for d in args.runs:
        manifest = json.loads((Path(d) / "experiment.json").read_text())
        exp = manifest.get("name", d)
        for r in read_runs(Path(d) / "runs.jsonl"):
            if r.get("feasible") and r.get("fun") is not None and r.get("x") is not None:
                src = f"experiment {exp}: {r['method']} {r['constraints']} seed {r['seed']}"
                candidates.append({"name": r["scenario"], "cost": r["fun"], "U": r["x"], "source": src})
    changed = []
    for c in sorted(candidates, key=lambda c: c["cost"]):
        old = table.get(c["name"])
        if old is not None and old["cost"] <= c["cost"]:
            continue
        sc = gc.get_scenario(c["name"])
        rec = {
            "cost": float(c["cost"]),
            "U": [float(v) for v in c["U"]],
            "source": c["source"],
            "found": time.strftime("%Y-%m-%d"),
            "scenario": sc.to_dict(),
        }
        try:
            check_record(c["name"], rec, sc)
        except ValueError as exc:
            print(f"skipped: {exc}", file=sys.stderr)
            continue
        if old is not None:
            rec["previous"] = float(old["cost"])
        table[c["name"]] = rec
        changed.append(c["name"])
    DATA.parent.mkdir(parents=True, exist_ok=True)
    tmp = DATA.with_suffix(".tmp")
    tmp.write_text(json.dumps(dict(sorted(table.items())), indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, DATA)
    for n in sorted(set(changed)):
        prev = table[n].get("previous")
        print(f"best-known {n}: {table[n]['cost']:.6f}" + (f" (was {prev:.6f})" if prev is not None else " (new)"))
    print(f"{len(set(changed))} record(s) changed in {time.perf_counter() - t0:.0f} s -> {DATA}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
