"""Validation of a run directory: its guesses and each method's best trajectory, simulated with noise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from .._checks import choice, integer
from .._io import atomic_write, remove_stale_temporaries
from ..errors import GlobalcoopError
from ..experiment.store import directory_scenarios
from ..robots.montecarlo import FILTERS, MAX_TRIALS, validate, validation_row
from ..robots.scenario import get_scenario
from .tables import load_runs

__all__ = ["GAPS", "validate_runs", "validation_markdown"]


def validate_runs(directory, *, trials: int = 1000, seed: int = 0, n_jobs: int = 1, filter="ekf"):
    """Validate the initial guesses and each method's best solution of a run directory.

    ``filter``: one of :data:`FILTERS`, or a sequence of them. Writes
    ``validation.csv`` and ``validation.md`` into ``directory``; returns the
    table (one row per trajectory, filter and mode: open-loop and tracking).
    """
    filters = (filter,) if isinstance(filter, str) else tuple(filter)
    for f in filters:
        choice(f, "filter", FILTERS)
    integer(trials, "trials", 1, MAX_TRIALS)  # before anything runs: each scenario checks its own lower bound
    directory = Path(directory)
    df = load_runs(directory)
    remove_stale_temporaries(directory)  # of a report or validation killed half-way
    rows = []
    defined = directory_scenarios(directory)
    for scen in sorted(df["scenario"].unique()):
        try:
            sc = defined[scen] if scen in defined else get_scenario(scen)
        except GlobalcoopError:
            continue  # no definition in the manifest and no registered name: nothing to rebuild
        sub = df[df.scenario == scen]
        cands = [
            (f"guess: {g}", "", sc.initial_guess(g)) for g in sorted(sub["guess"].unique()) if g in sc.guess_names()
        ]
        for method, g in sub[np.isfinite(sub["cost"])].groupby("method"):
            r = g.loc[g["cost"].idxmin()]
            cands.append((method, f"{r['constraints']}, from {r['guess']}, seed {r['seed']}", np.asarray(r["x"])))
        for label, origin, U in cands:
            for f in filters:
                for tracking in (False, True):
                    v = validate(sc, U, trials=trials, seed=seed, n_jobs=n_jobs, tracking=tracking, filter=f)
                    rows.append({"scenario": scen, "trajectory": label, "origin": origin} | validation_row(v))
    table = pd.DataFrame(rows)
    if table.empty:
        raise GlobalcoopError(f"{directory}: no runs of a scenario it can rebuild to validate")
    atomic_write(directory / "validation.csv", table.to_csv(index=False, float_format="%.17g"))
    atomic_write(directory / "validation.md", validation_markdown(table))
    return table


#: What the columns' gaps mean, for every validation table.
GAPS = (
    "*Which gap means what.* `filter` is the ln det of the filter's trial-averaged P: `empirical - filter` is the "
    "filter's overconfidence (zero for a consistent filter), and `predicted - filter` is what linearising along the "
    "noisy paths instead of the plan does to P. `mean ln det P` is lower than `filter` by Jensen's gap alone (P "
    "turns from trial to trial), so it is no comparand for the pooled errors."
)


def validation_markdown(table) -> str:
    """The answer first (predicted vs empirical gain, ranking), then the full table."""
    from scipy.stats import spearmanr

    if "filter" not in table:  # a table from before the filters: all EKF
        table = table.assign(filter="ekf")
    out = ["# Monte-Carlo validation", ""]
    for (scen, filt, control), g in table.groupby(["scenario", "filter", "control"], sort=True):
        opt = g[~g.trajectory.str.startswith("guess:")]
        if not len(opt):
            continue
        best = opt.loc[opt["predicted_logdet"].idxmin()]
        rho = spearmanr(g["predicted_logdet"], g["empirical_logdet"]).statistic if len(g) > 2 else float("nan")
        rho_opt = (
            spearmanr(opt["predicted_logdet"], opt["empirical_logdet"]).statistic if len(opt) > 2 else float("nan")
        )
        gains = []
        for g0 in g[g.trajectory.str.startswith("guess:")].itertuples():
            pred = (g0.predicted_logdet - best.predicted_logdet) / math.log(10)
            emp = (g0.empirical_logdet - best.empirical_logdet) / math.log(10)
            lo = (g0.empirical_lo - best.empirical_hi) / math.log(10)
            hi = (g0.empirical_hi - best.empirical_lo) / math.log(10)
            gains.append(f"over {g0.trajectory[7:]}: predicted {pred:.2f}, empirical {emp:.2f} [{lo:.2f}, {hi:.2f}]")
        out.append(
            f"- **{scen}, {filt}, {control}**: best planned trajectory ({best.trajectory}), gain in orders of "
            f"magnitude of det P_m {'; '.join(gains)}. Rank correlation of predicted and empirical ln det: {rho:.2f} "
            f"over all {len(g)} trajectories, {rho_opt:.2f} among the {len(opt)} optimised ones. Filter consistent "
            f"(NEES in its 95% chi-square interval) for {int(g.consistent.sum())} of {len(g)}."
        )
    out.append(
        "\nEmpirical intervals: 95% bootstrap over trials; the gain's range combines the two trajectories' intervals."
    )
    out += ["", GAPS]
    has_split = "nees_observable" in table
    out += [
        "",
        "| scenario | trajectory | filter | control | predicted | empirical [95%] | filter | mean ln det P "
        "| NEES [chi2 95%] | NEES observable / rest | rms pos [m] |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in table.itertuples():
        mean_ld = getattr(r, "mean_filter_logdet", float("nan"))
        split = f"{r.nees_observable:.2f} / {r.nees_unobservable:.2f}" if has_split else ""
        # below TRIALS_PER_DIMENSION trials a dimension the interval is centred on a biased estimate: not shown
        few = not getattr(r, "enough_trials", True)
        interval = (
            f"(too few trials: biased by {r.logdet_bias:+.2f})"
            if few
            else f"[{r.empirical_lo:.2f}, {r.empirical_hi:.2f}]"
        )
        out.append(
            f"| {r.scenario} | {r.trajectory} | {r.filter} | {r.control} | {r.predicted_logdet:.3f} "
            f"| {r.empirical_logdet:.3f} {interval} | {r.filter_logdet:.3f} "
            f"| {mean_ld:.3f} | {r.nees_mean:.2f} [{r.nees_lo:.2f}, {r.nees_hi:.2f}]"
            f"{'' if r.consistent else ' (inconsistent)'} | {split} | {r.rms_position:.3f} |"
        )
    return "\n".join(out) + "\n"
