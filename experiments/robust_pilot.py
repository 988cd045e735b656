"""A pilot for the robustness study, on data already committed: do two candidate predictors of where the
noise-free plan fails hold up on the held-out validation (UKF, 1,000 trials per trajectory)?

    python experiments/robust_pilot.py

1. The perturbed plan (``objective="perturbed"``, docs/model.md) as a predictor of the empirical ``ln det``:
   its Spearman rank correlation with it, against the planned cost's, per scenario and control; and the same
   second-order term for the start poses (each start coordinate +- its ``p0_std``, the plan driven open-loop),
   alone and added to the perturbed plan.
2. Properties of the best planned trajectory against the share of its planned gain that the filter realises:
   the perturbed plan's curvature term, and the closest ranging distance.

Exploratory: nothing is tuned on it, and the held-out instances stay held out for the study.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

import globalcoop as gc
from globalcoop.experiment import directory_scenarios, read_runs
from globalcoop.robots.perturbed import PerturbedObjective

ROOT = Path(__file__).resolve().parents[1]


def start_term(sc: gc.Scenario, U: np.ndarray, planned: float) -> float:
    """``1/2 sum_c [C_{start + d_c}(U) + C_{start - d_c}(U) - 2 C(U)]`` over the start coordinates, ``d_c`` its
    ``p0_std``: the second-order term of the planned cost's expectation over the start poses."""
    p0 = np.asarray(sc.p0_std, dtype=float)
    total = 0.0
    for r in range(sc.n_robots):
        for c in range(3):
            sides = []
            for sign in (1.0, -1.0):
                starts = np.array(sc.starts, dtype=float)
                starts[r, c] += sign * p0[c]
                sides.append(gc.CostEvaluator(dataclasses.replace(sc, starts=starts)).cost(U))
            total += 0.5 * (sides[0] + sides[1] - 2.0 * planned)
    return total


def trajectories(directory: Path) -> pd.DataFrame:
    """Every validated trajectory of ``directory`` with its planned, perturbed and empirical ``ln det``."""
    runs = read_runs(directory / "runs.jsonl")
    scenarios = directory_scenarios(directory)
    rows = []
    for _, row in pd.read_csv(directory / "validation.csv").iterrows():
        sc = scenarios[row["scenario"]]
        if row["trajectory"].startswith("guess"):
            U, kind = sc.initial_guess(row["trajectory"].split(": ")[1]), "guess"
        else:
            mode, guess, seed = re.match(r"(\w+), from (\S+), seed (\d+)", row["origin"]).groups()
            (rec,) = [
                r
                for r in runs
                if r["scenario"] == row["scenario"]
                and r["method"] == row["trajectory"]
                and r["constraints"] == mode
                and r["guess"] == guess
                and r["seed"] == int(seed)
            ]
            U, kind = np.array(rec["x"]), "optimised"
        ev = gc.CostEvaluator(sc)
        planned = ev.cost(U)
        pos = ev.forward(U[None]).positions[0]
        i, j = np.triu_indices(sc.n_robots, 1)
        rows.append(
            {
                "scenario": row["scenario"],
                "control": row["control"],
                "trajectory": row["trajectory"],
                "kind": kind,
                "planned": planned,
                "perturbed": float(PerturbedObjective(sc, ev)(U[None])[0]),
                "start_term": start_term(sc, U, planned),
                "empirical": row["empirical_logdet"],
                "rho_min": float(np.linalg.norm(pos[:, i] - pos[:, j], axis=-1).min()),
            }
        )
    return pd.DataFrame(rows)


def main() -> int:
    d = trajectories(ROOT / "results" / "heldout")
    d["starts"] = d.planned + d.start_term
    d["both"] = d.perturbed + d.start_term
    cells = []
    for (sc, ctl), g in d.groupby(["scenario", "control"]):
        cells.append(
            {"scenario": sc, "control": ctl, "trajectories": len(g)}
            | {
                f"rho_{k}": stats.spearmanr(g[k], g.empirical).statistic
                for k in ("planned", "perturbed", "starts", "both")
            }
        )
    c = pd.DataFrame(cells)
    print("Rank correlation with the empirical ln det (Spearman), per scenario and control\n")
    print(c.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    for k in ("perturbed", "starts", "both"):
        w = stats.wilcoxon(c[f"rho_{k}"], c.rho_planned)
        print(
            f"\nmean rank correlation: planned {c.rho_planned.mean():.3f}, {k} {c[f'rho_{k}'].mean():.3f}; "
            f"paired Wilcoxon over the {len(c)} cells p = {w.pvalue:.2f}"
        )
    print()
    o = d[d.control == "open-loop"]
    best = o[o.kind == "optimised"].sort_values("planned").groupby("scenario").first()
    start = o[o.kind == "guess"].set_index("scenario")
    best["curvature"] = best.perturbed - best.planned
    best["start_curvature"] = best.start_term
    best["gap"] = best.empirical - best.planned
    best["realised"] = (start.empirical - best.empirical) / (start.planned - best.planned)
    print("The best planned trajectory of each instance (open-loop)\n")
    print(
        best[["planned", "empirical", "gap", "realised", "curvature", "start_curvature", "rho_min"]].to_string(
            float_format=lambda v: f"{v:.3f}"
        )
    )
    for col in ("curvature", "start_curvature", "rho_min"):
        r = stats.spearmanr(best[col], best.realised)
        print(f"\n{col} against the realised share: Spearman {r.statistic:.2f} (p = {r.pvalue:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
