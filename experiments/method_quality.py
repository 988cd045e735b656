"""The strong methods beside the ones they replace and the issue's targets: ``results/methods.md`` and ``.csv``.

Reads the committed studies, runs nothing:

- ``results/bbob``: the share of (run, target) pairs each method reaches on
  ``bbob`` instances 1 to 3 at 1,000 x d evaluations (the report's suite
  table, all 24 functions of a dimension), beside the target each new
  default has to reach (issue 33) and the wall time its runs took;
- ``results/paper`` and ``results/heldout``: per cell (scenario, guess,
  constraint mode), the median over seeds of each run's gap to the
  best-known cost, new against replaced (and ``de`` and ``ga`` against
  issue 33's first versions, ``de-lshade`` and ``ga-g3pcx``), with the
  wall time, and whether every run is strictly feasible.

Usage::

    python experiments/method_quality.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

import globalcoop as gc
from globalcoop.report import load_runs

ROOT = Path(__file__).resolve().parent.parent
#: new default -> the method it replaces
REPLACES = {"de": "de-best1bin", "ga": "ga-sbx", "sa": "sa-metropolis", "cmaes": "cmaes-ipop"}
#: new default -> issue 33's first version of it, renamed when the default moved on (its records kept)
FIRST = {"de": "de-lshade", "ga": "ga-g3pcx"}
PAIRS = list(REPLACES.items()) + list(FIRST.items())
#: the issue's targets at 2, 5, 10, 20-D: a share, or the method the new default must match
TARGETS = {"de": (0.90, 0.70, 0.48, 0.30), "ga": (0.68, 0.40, 0.34, 0.34), "sa": "raw:dual_annealing",
           "cmaes": "raw:bipop"}  # fmt: skip
DIMS = (2, 5, 10, 20)


def bbob_table() -> pd.DataFrame:
    suite = pd.read_csv(ROOT / "results" / "bbob" / "suite.csv")
    suite = suite[suite.suite == "bbob"]
    runs = load_runs(ROOT / "results" / "bbob")
    runs = runs[runs.scenario.str.startswith("coco:bbob_")]
    runs["dim"] = runs.scenario.str.extract(r"_d(\d+)$")[0].astype(int)
    out = []
    for method in dict.fromkeys([m for pair in PAIRS for m in pair] + ["raw:dual_annealing", "raw:bipop", "raw:cma"]):
        s = suite[suite.method == method]
        if s.empty:
            continue
        row = {"method": method}
        for d in DIMS:
            g = s[s.dimension == d]
            row[f"{d}-D"] = float((g.solved * g.runs).sum() / g.runs.sum())
            row[f"time {d}-D [s]"] = float(runs[(runs.method == method) & (runs.dim == d)].wall_time.sum())
        out.append(row)
    return pd.DataFrame(out)


def trajectory_table() -> pd.DataFrame:
    out = []
    for study in ("paper", "heldout"):
        runs = load_runs(ROOT / "results" / study)
        runs = runs[runs.method.isin({m for pair in PAIRS for m in pair})]
        best = {s: gc.best_known(s)[0] for s in runs.scenario.unique()}
        runs["gap"] = runs.fun - runs.scenario.map(best)
        for (scen, guess, mode), cell in runs.groupby(["scenario", "guess", "constraints"]):
            for new, old in PAIRS:
                a, b = cell[cell.method == new], cell[cell.method == old]
                if a.empty or b.empty:
                    continue
                out.append({"study": study, "scenario": scen, "guess": guess, "constraints": mode, "method": new,
                            "replaces": old, "runs": len(a), "new_median_gap": float(a.gap.median()),
                            "old_median_gap": float(b.gap.median()),
                            "new_feasible": bool(a.feasible.all()), "old_feasible": bool(b.feasible.all()),
                            "new_median_wall_time": float(a.wall_time.median()),
                            "old_median_wall_time": float(b.wall_time.median())})  # fmt: skip
    return pd.DataFrame(out)


def _verdict(method: str, row: pd.Series, table: pd.DataFrame) -> str:
    target = TARGETS[method]
    marks = []
    for k, d in enumerate(DIMS):
        if isinstance(target, str):
            ref = table[table.method == target]
            goal = float(ref[f"{d}-D"].iloc[0]) if not ref.empty else np.nan
        else:
            goal = target[k]
        marks.append(f"{row[f'{d}-D']:.3f} {'>=' if row[f'{d}-D'] >= goal - 1e-12 else '<'} {goal:.3f}")
    return "; ".join(marks)


def main() -> int:
    bb = bbob_table()
    tr = trajectory_table()
    lines = ["# The strong methods beside the ones they replace", "",
             "`python experiments/method_quality.py`, from the committed `results/bbob`, `results/paper` and "
             "`results/heldout` (nothing is run). Issue 33's targets: `de` and `ga` a share of COCO's (run, target) "
             "pairs in each dimension, `sa` scipy's dual annealing called directly, `cmaes` pycma's BIPOP called "
             "directly, on `bbob` instances 1 to 3 at 1,000 x d evaluations.", "",
             "## bbob, instances 1-3, 1,000 x d: share of (run, target) pairs, and the runs' wall time", "",
             "| method | 2-D | 5-D | 10-D | 20-D | wall time 2 / 5 / 10 / 20-D [s] | against the target |",
             "|---|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for _, r in bb.iterrows():
        times = " / ".join(f"{r[f'time {d}-D [s]']:.0f}" for d in DIMS)
        verdict = _verdict(r.method, r, bb) if r.method in TARGETS else ""
        shares = " | ".join(f"{r[f'{d}-D']:.2f}" for d in DIMS)
        lines.append(f"| `{r.method}` | {shares} | {times} | {verdict} |")
    lines += ["", "## Paper cases and held-out instances, 20,000 evaluations: median gap to the best-known cost",
              "", "Per cell, the median over seeds of `C - C_best-known` (nats; lower is better), new against "
              "replaced, with the median wall time of a run.", "",
              "| study | scenario | guess | mode | method | gap | replaced | its gap | new - old | not worse? | "
              "all feasible | wall [s] new / old |",
              "|---|---|---|---|---|---:|---|---:|---:|---|---|---:|"]  # fmt: skip
    for _, r in tr.iterrows():
        better = "yes" if r.new_median_gap <= r.old_median_gap + 1e-12 else "**no**"
        feas = "yes" if r.new_feasible and r.old_feasible else "**no**"
        lines.append(f"| {r.study} | {r.scenario} | {r.guess} | {r.constraints} | `{r.method}` | "
                     f"{r.new_median_gap:.3f} | `{r.replaces}` | {r.old_median_gap:.3f} | "
                     f"{r.new_median_gap - r.old_median_gap:+.3f} | {better} | {feas} | "
                     f"{r.new_median_wall_time:.1f} / {r.old_median_wall_time:.1f} |")  # fmt: skip
    if not tr.empty:
        lines += ["", "Over the cells: how often the new default's median gap is at most the replaced one's.", "",
                  "| method | cells | not worse | median over cells of the gap difference (new - old) |",
                  "|---|---:|---:|---:|"]  # fmt: skip
        for (m, old), g in tr.groupby(["method", "replaces"], sort=False):
            diff = g.new_median_gap - g.old_median_gap
            lines.append(f"| `{m}` against `{old}` | {len(g)} | {int((diff <= 1e-12).sum())} | {diff.median():+.3f} |")
    text = "\n".join(lines) + "\n"
    (ROOT / "results" / "methods.md").write_text(text)
    bb.to_csv(ROOT / "results" / "methods_bbob.csv", index=False)
    tr.to_csv(ROOT / "results" / "methods_trajectories.csv", index=False)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
