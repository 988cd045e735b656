"""Tables and pictures of a run directory: every method against the gradient baseline.

``globalcoop report DIR`` reads ``DIR/runs.jsonl`` and writes
``summary.{csv,md,tex}``, ``convergence_<scenario>.png``, ``ecdf.png``,
``trajectories_<scenario>.png`` and ``report.md`` into ``DIR``. The functions
take the runs as a pandas DataFrame (:func:`load_runs`), so they serve any
collection of records.

Conventions: a failed or infeasible run has cost ``+inf`` (it ranks last
and can make a median ``inf``); improvements are in orders of magnitude of
``det P_m``, ``(C0 - C) / ln 10`` (docs/model.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from ._io import atomic_path, atomic_write
from .errors import GlobalcoopError
from .runner import RUNS_FILE, directory_scenarios, read_runs

__all__ = [
    "DELTAS",
    "TARGET_GAP",
    "best_so_far",
    "bootstrap_medians",
    "compare_to_baseline",
    "evaluations_to_target",
    "fixed_target_table",
    "holm",
    "instances_table",
    "load_runs",
    "median_difference_interval",
    "percentile_interval",
    "reference_costs",
    "runtimes",
    "summary_table",
    "write_report",
]

#: A run "succeeds" when it ends within this of its scenario's best-known cost (:func:`reference_costs`).
TARGET_GAP = 0.05
GROUP = ["scenario", "guess", "method", "constraints"]
LN10 = math.log(10.0)


def load_runs(directory: str | Path) -> pd.DataFrame:
    """The runs of ``directory/runs.jsonl`` as a DataFrame, with ``cost`` (``inf`` if failed or infeasible).

    Raises
    ------
    ValueError
        If the file is missing or holds no complete record.
    """
    path = Path(directory) / RUNS_FILE
    if not path.exists():
        raise GlobalcoopError(f"{path}: no runs file (run an experiment into {directory} first)")
    recs = read_runs(path)
    if not recs:
        raise GlobalcoopError(f"{path}: no complete runs recorded")
    return runs_frame(recs)


def runs_frame(records: list[dict]) -> pd.DataFrame:
    """Records to a DataFrame with the derived ``cost`` column."""
    df = pd.DataFrame.from_records(records)
    if "guess" not in df:
        df["guess"] = "straight"
    fun = pd.to_numeric(df["fun"], errors="coerce").astype(float)
    ok = df["feasible"].fillna(False).astype(bool) & df["error"].isna() & np.isfinite(fun)
    df["cost"] = np.where(ok, fun, np.inf)
    df["ok"] = ok
    return df


def holm(p: np.ndarray) -> np.ndarray:
    """Holm's step-down adjustment of p-values (NaN entries are left out and kept NaN)."""
    p = np.asarray(p, dtype=float)
    out = np.full_like(p, np.nan)
    idx = np.flatnonzero(~np.isnan(p))
    if idx.size == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    m = order.size
    adj = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out[order] = np.minimum(adj, 1.0)
    return out


#: Fixed targets, in nats above each scenario's reference cost (COCO's precision targets).
DELTAS = (1.0, 0.3, 0.1, 0.03, 0.01)


def reference_costs(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario: the shipped best-known cost, the best run here, and the reference the targets use.

    Columns ``best_known`` (NaN when none is shipped), ``best_run``,
    ``reference`` (the best-known cost, or the best run where none is
    shipped), ``record`` (a run here beats the shipped best-known).
    """
    from .targets import best_known

    rows = []
    for scen, g in df.groupby("scenario", sort=True):
        best_run = float(g["cost"].min())
        try:
            bk = best_known(scen)[0]
        except ValueError:
            bk = math.nan
        rows.append(
            {
                "scenario": scen,
                "best_known": bk,
                "best_run": best_run,
                "reference": bk if bk == bk else best_run,
                "record": bool(bk == bk and best_run < bk - 1e-9),
            }
        )
    return pd.DataFrame(rows).set_index("scenario")


def evaluations_to_target(history: list, target: float) -> float:
    """Evaluations a run needed to reach a feasible cost ``<= target`` (``inf`` if it never did)."""
    for n, f in history:
        if f <= target:
            return float(n)
    return math.inf


def runtimes(g: pd.DataFrame, ref: pd.Series, deltas) -> np.ndarray:
    """Evaluations each run of ``g`` needed for each target ``ref[scenario] + delta``: shape (runs, deltas).

    A failed or infeasible run never reaches a target (``inf``).
    """
    return np.array(
        [
            [evaluations_to_target(h, ref[s] + d) if ok else math.inf for d in deltas]
            for h, s, ok in zip(g["history"], g["scenario"], g["ok"], strict=True)
        ]
    ).reshape(len(g), len(deltas))


def fixed_target_table(df: pd.DataFrame, deltas=DELTAS, by=GROUP) -> pd.DataFrame:
    """COCO's fixed-target view: per group and target ``reference + delta``, successes and aRT.

    aRT (average running time) is the evaluations spent by all runs, each up
    to its success or, if unsuccessful, in full, divided by the number of
    successful runs (``inf`` when none succeeds). Grouping by ``["method",
    "constraints"]`` aggregates over scenarios and guesses.
    """
    ref = reference_costs(df)["reference"]
    rows = []
    for key, g in df.groupby(list(by), sort=True):
        row = dict(zip(by, key if isinstance(key, tuple) else (key,), strict=True))
        row["runs"] = len(g)
        spans = runtimes(g, ref, deltas)
        for d, hits in zip(deltas, spans.T, strict=True):
            ok = np.isfinite(hits)
            spent = np.where(ok, hits, g["nfev"].to_numpy(dtype=float)).sum()
            row[f"succ_{d:g}"] = int(ok.sum())
            row[f"aRT_{d:g}"] = spent / ok.sum() if ok.any() else math.inf
        rows.append(row)
    return pd.DataFrame(rows)


def instances_table(df: pd.DataFrame, gap: float = TARGET_GAP, baseline: str = "slsqp") -> pd.DataFrame:
    """Per method and mode, aggregated over every scenario and guess: the view of a family experiment.

    Columns: ``instances`` (scenario-guess pairs), ``runs``,
    ``feasible_rate``, ``median_gap`` (over all runs, cost minus the
    scenario's reference of :func:`reference_costs`; ``inf`` for an infeasible
    run), ``median_instance_gap`` (median over instances of the per-instance
    median gap), ``within`` (share of runs within ``gap`` of the reference),
    ``best_on`` (instances where this method and mode has the lowest
    median, ties shared) and ``median_wall_time``.
    """
    ref = reference_costs(df)["reference"]
    df = df.assign(gap=df["cost"] - df["scenario"].map(ref))
    medians = df.groupby(["scenario", "guess", "method", "constraints"])["gap"].median()
    lowest = medians.groupby(level=[0, 1]).transform("min")
    winners = medians[medians <= lowest + 1e-12].reset_index()
    rows = []
    cost = df.groupby(["method", "constraints", "scenario", "guess"])["cost"].median()
    for (method, mode), g in df.groupby(["method", "constraints"], sort=True):
        per = g.groupby(["scenario", "guess"])["gap"].median()
        lower, p = 0, math.nan
        if method != baseline and (baseline, mode) in cost.index.droplevel([2, 3]):
            mine, base = cost.loc[(method, mode)], cost.loc[(baseline, mode)]
            shared = mine.index.intersection(base.index)
            with np.errstate(invalid="ignore"):
                d = _rankable(mine.loc[shared].to_numpy(), 1e300) - _rankable(base.loc[shared].to_numpy(), 1e300)
            d = np.where(np.abs(d) <= TIE, 0.0, d)
            lower = int((d < 0).sum())
            if len(shared) >= 2:
                p = 1.0 if np.all(d == 0) else float(stats.wilcoxon(d, alternative="two-sided").pvalue)
        rows.append(
            {
                "method": method,
                "constraints": mode,
                "instances": len(per),
                "runs": len(g),
                "feasible_rate": float(g["ok"].mean()),
                "median_gap": float(np.median(g["gap"])),
                "median_instance_gap": float(np.median(per)),
                "within": float(np.mean(g["gap"] <= gap)),
                "best_on": int(((winners.method == method) & (winners.constraints == mode)).sum()),
                "median_wall_time": float(np.median(g["wall_time"])),
                "lower_than_baseline": lower,
                "p_instances": p,
            }
        )
    return pd.DataFrame(rows).sort_values(["median_gap", "method"]).reset_index(drop=True)


def _instances_markdown(t: pd.DataFrame, baseline: str) -> str:
    lines = [
        "| method | mode | instances | runs | feasible | median gap | median of instance medians "
        f"| within {TARGET_GAP} | lowest median on | time [s] | lower than {baseline} on | p (over instances) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in t.itertuples():
        p = "" if r.p_instances != r.p_instances else f"{r.p_instances:.2g}"
        vs = "" if r.method == baseline else str(r.lower_than_baseline)
        lines.append(
            f"| {r.method} | {r.constraints} | {r.instances} | {r.runs} | {r.feasible_rate:.0%} "
            f"| {_num(r.median_gap, 3)} | {_num(r.median_instance_gap, 3)} | {r.within:.0%} | {r.best_on} "
            f"| {r.median_wall_time:.1f} | {vs} | {p} |"
        )
    return "\n".join(lines) + "\n"


def _rankable(a: np.ndarray, worst: float) -> np.ndarray:
    # infeasible runs rank last: a value worse than every finite cost in the comparison
    return np.where(np.isfinite(a), a, worst)


#: Cost differences at most this [nats] are ties (rounding), not evidence.
TIE = 1e-9


def deterministic(method: str) -> bool:
    """Whether a method ignores its seed (:class:`MethodSpec`); False for a name not registered here."""
    from .optimize.core import method_spec

    try:
        return method_spec(method).deterministic
    except ValueError:
        return False


def _pair_by_seed(method: pd.DataFrame, base: pd.DataFrame):
    """Costs by seed of both, and the seeds they share when every run pairs (at least 2), else None."""
    m = method.set_index("seed")["cost"]
    b = base.set_index("seed")["cost"]
    common = m.index.intersection(b.index)
    return m, b, (common if len(common) >= 2 and len(common) == len(m) == len(b) else None)


def compare_to_baseline(method: pd.DataFrame, base: pd.DataFrame, *, exact: bool = False) -> tuple[float, float, str]:
    """Median difference (method - baseline; negative is better) and a two-sided p-value.

    Paired by seed (Wilcoxon signed-rank) when both have runs for the same
    seeds, otherwise unpaired (Mann-Whitney U, difference of medians).
    Differences within :data:`TIE` are ties. With ``exact`` (both methods
    deterministic: their seeds replicate nothing) the difference is exact
    and no test applies: p is NaN and the test ``"exact"``.
    """
    m, b, common = _pair_by_seed(method, base)
    if exact and len(m) and len(b):
        with np.errstate(invalid="ignore"):  # inf - inf: both infeasible
            return float(np.median(m.to_numpy()) - np.median(b.to_numpy())), math.nan, "exact"
    allv = np.concatenate([m.to_numpy(), b.to_numpy()])
    finite = allv[np.isfinite(allv)]
    worst = (finite.max() + 1.0 + abs(finite.max())) if finite.size else 0.0
    if common is not None:
        d = _rankable(m.loc[common].to_numpy(), worst) - _rankable(b.loc[common].to_numpy(), worst)
        d = np.where(np.abs(d) <= TIE, 0.0, d)  # rounding-level differences are ties, not evidence
        med = float(np.median(m.loc[common].to_numpy() - b.loc[common].to_numpy()))
        if np.all(d == 0):
            return med, 1.0, "wilcoxon"
        return med, float(stats.wilcoxon(d, alternative="two-sided").pvalue), "wilcoxon"
    if len(m) == 0 or len(b) == 0:
        return math.nan, math.nan, "none"
    with np.errstate(invalid="ignore"):  # inf - inf: both medians infeasible
        med = float(np.median(m.to_numpy()) - np.median(b.to_numpy()))
    x, y = _rankable(m.to_numpy(), worst), _rankable(b.to_numpy(), worst)
    if np.all(x == x[0]) and np.all(y == x[0]):
        return med, 1.0, "mannwhitney"
    return med, float(stats.mannwhitneyu(x, y, alternative="two-sided").pvalue), "mannwhitney"


def median_difference_interval(
    method: pd.DataFrame, base: pd.DataFrame, *, resamples: int = 2000, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap interval of the median difference (method - baseline), in nats.

    Paired by seed (resampling the seeds) as :func:`compare_to_baseline`
    pairs them; otherwise the two samples are resampled independently and
    the difference of their medians is taken. Infeasible runs count as
    ``+inf``, so an interval can be unbounded above. Deterministic for ``seed``.
    """
    m, b, common = _pair_by_seed(method, base)
    if len(m) == 0 or len(b) == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    with np.errstate(invalid="ignore"):  # inf - inf: both infeasible, no difference to speak of
        if common is not None:
            d = m.loc[common].to_numpy(dtype=float) - b.loc[common].to_numpy(dtype=float)
            med = bootstrap_medians(np.where(np.isnan(d), 0.0, d), rng, resamples)
        else:
            med = bootstrap_medians(m.to_numpy(dtype=float), rng, resamples) - bootstrap_medians(
                b.to_numpy(dtype=float), rng, resamples
            )
            med = np.where(np.isnan(med), 0.0, med)
    return percentile_interval(med, level)


def bootstrap_medians(a: np.ndarray, rng: np.random.Generator, resamples: int = 2000) -> np.ndarray:
    """Medians of ``resamples`` bootstrap resamples (with replacement) of ``a`` (k,): shape (resamples,)."""
    return np.median(a[rng.integers(0, len(a), (resamples, len(a)))], axis=1)


def percentile_interval(samples: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """The central ``level`` percentile interval of bootstrap ``samples``, without interpolation.

    Without interpolation between resamples an infinite median stays infinite.
    """
    lo, hi = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
    return float(lo), float(hi)


def summary_table(df: pd.DataFrame, baseline: str = "slsqp", gap: float = TARGET_GAP) -> pd.DataFrame:
    """One row per scenario x guess x method x constraint mode.

    Columns: ``runs, feasible_rate, best, median, iqr, improvement_om``
    (of the median over the initial guess), ``median_nfev``,
    ``median_wall_time``, ``gap_to_reference`` (median minus the scenario's
    best-known cost, :func:`reference_costs`), ``success_rate`` (within
    ``gap`` of it), ``vs_baseline_median_diff`` and its 95% bootstrap
    interval ``diff_lo``, ``diff_hi`` (:func:`median_difference_interval`),
    ``p_value`` (two-sided), ``test``, ``p_holm`` (Holm across the table),
    ``best_in_scenario``.
    """
    ref = reference_costs(df)["reference"]
    rows = []
    for key, g in df.groupby(GROUP, sort=True):
        scen, guess, method, mode = key
        c = g["cost"].to_numpy()
        q1, med, q3 = _quartiles(c)
        c0 = float(pd.to_numeric(g["initial_cost"]).iloc[0])
        row = {
            "scenario": scen,
            "guess": guess,
            "method": method,
            "constraints": mode,
            "runs": len(g),
            "feasible_rate": float(g["ok"].mean()),
            "best": float(c.min()),
            "median": float(med),
            "iqr": float(q3 - q1) if np.isfinite(q3) else math.inf,
            "initial_cost": c0,
            "improvement_om": (c0 - med) / LN10 if np.isfinite(med) else -math.inf,
            "median_nfev": float(np.median(g["nfev"])),
            "median_wall_time": float(np.median(g["wall_time"])),
            "gap_to_reference": float(med - ref[scen]) if np.isfinite(med) else math.inf,
            "success_rate": float(np.mean(c <= ref[scen] + gap)),
        }
        base = df[(df.scenario == scen) & (df.guess == guess) & (df.constraints == mode) & (df.method == baseline)]
        if method != baseline and len(base):
            exact = deterministic(method) and deterministic(baseline)
            row["vs_baseline_median_diff"], row["p_value"], row["test"] = compare_to_baseline(g, base, exact=exact)
            row["diff_lo"], row["diff_hi"] = median_difference_interval(g, base)
        else:
            row["vs_baseline_median_diff"], row["p_value"], row["test"] = math.nan, math.nan, ""
            row["diff_lo"], row["diff_hi"] = math.nan, math.nan
        rows.append(row)
    out = pd.DataFrame(rows)
    out["p_holm"] = holm(out["p_value"].to_numpy())
    out["best_in_scenario"] = False
    for _, g in out.groupby("scenario"):
        finite = g[np.isfinite(g["median"])]
        if len(finite):
            out.loc[finite["median"].idxmin(), "best_in_scenario"] = True
    return out


def _quartiles(c: np.ndarray) -> np.ndarray:
    """Quartiles with failed runs as ``inf``; interpolating between two ``inf`` (``inf - inf``) is ``inf`` too."""
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(np.quantile(c, [0.25, 0.5, 0.75]), nan=np.inf)


# ------------------------------------------------------------------ curves
def best_so_far(history: list, grid: np.ndarray) -> np.ndarray:
    """The best feasible cost reached by each evaluation count of ``grid`` (NaN before the first)."""
    out = np.full(len(grid), np.nan)
    if not history:
        return out
    h = np.asarray(history, dtype=float)
    idx = np.searchsorted(h[:, 0], grid, side="right") - 1
    ok = idx >= 0
    out[ok] = h[idx[ok], 1]
    return out


def _bands(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median and quartiles across runs at each grid point, NaN where no run is feasible yet."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: before the first feasible point
        q = np.nanquantile(curves, [0.5, 0.25, 0.75], axis=0)
    return q[0], q[1], q[2]


def _label(method: str, mode: str) -> str:
    return f"{method} ({mode})"


def _styles(df: pd.DataFrame) -> dict:
    import matplotlib.pyplot as plt

    methods = sorted(df["method"].unique())
    colours = plt.get_cmap("tab10")
    return {m: colours(i % 10) for i, m in enumerate(methods)}


def plot_convergence(df: pd.DataFrame, scenario: str, path: Path) -> Path:
    """Best feasible cost against evaluations and against wall time: median and quartile band."""
    import matplotlib.pyplot as plt

    sub = df[df.scenario == scenario]
    guesses = sorted(sub["guess"].unique())
    colour = _styles(df)
    budget = max(int(sub["nfev"].max()), 2)
    grid = np.unique(np.geomspace(1, budget, 200).astype(int))
    fig, axes = plt.subplots(len(guesses), 2, figsize=(12, 4.2 * len(guesses)), squeeze=False)
    for row, guess in zip(axes, guesses, strict=True):
        for (method, mode), g in sub[sub.guess == guess].groupby(["method", "constraints"]):
            curves = np.array([best_so_far(h, grid) for h in g["history"]])
            med, lo, hi = _bands(curves)
            ls = "-" if mode == "repair" else "--"
            # wall time at an evaluation count: the run's wall time, spread evenly over its evaluations
            rate = float(np.median(g["wall_time"] / g["nfev"].clip(lower=1)))
            # failed runs spend no time: their curves have no place on a log time axis
            axes_xs = [(row[0], grid)] + ([(row[1], grid * rate)] if rate > 0 else [])
            for ax, xs in axes_xs:
                ax.plot(xs, med, ls, color=colour[method], label=_label(method, mode))
                ax.fill_between(xs, lo, hi, color=colour[method], alpha=0.12)
        c0 = float(sub[sub.guess == guess]["initial_cost"].iloc[0])
        for ax, xl in ((row[0], "cost evaluations"), (row[1], "wall time [s]")):
            ax.axhline(c0, color="grey", lw=0.8, ls=":", label=f"initial guess ({guess})")
            ax.set_xscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel("best feasible ln det P_m")
            ax.set_title(f"{scenario}, from {guess}")
            ax.grid(alpha=0.3)
        # fixed ranges: a panel whose runs all failed has no data for a log axis to scale to
        row[0].set_xlim(1, budget)
        times = sub[sub.guess == guess]["wall_time"]
        row[1].set_xlim(1e-4, max(float(times.max()), 1e-3))
        row[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    _save(fig, path)
    return path


def plot_ecdf(df: pd.DataFrame, path: Path, deltas=DELTAS) -> Path:
    """COCO-style runtime ECDF: the fraction of (run, target) pairs reached against evaluations.

    Targets are each scenario's reference cost (its best-known,
    :func:`reference_costs`) plus every ``delta`` in ``deltas`` nats. One panel
    aggregates every scenario and guess; with at most four (scenario, guess)
    pairs each also gets its own panel.
    """
    import matplotlib.pyplot as plt

    colour = _styles(df)
    ref = reference_costs(df)["reference"]
    budget = max(int(df["nfev"].max()), 2)
    grid = np.unique(np.geomspace(1, budget, 200).astype(int))
    pairs = sorted(df.groupby(["scenario", "guess"]).groups)
    panels = [("all scenarios", df)] + (
        [(f"{s}, from {g}", df[(df.scenario == s) & (df.guess == g)]) for s, g in pairs] if len(pairs) <= 4 else []
    )
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), squeeze=False)
    for ax, (title, sub) in zip(axes[0], panels, strict=True):
        for (method, mode), g in sub.groupby(["method", "constraints"]):
            pairs = runtimes(g, ref, deltas).ravel()  # every (run, target) pair
            frac = (pairs[:, None] <= grid[None, :]).mean(axis=0)
            ax.plot(grid, frac, "-" if mode == "repair" else "--", color=colour[method], label=_label(method, mode))
        ax.set_xscale("log")
        ax.set_ylim(0, 1)
        ax.set_xlabel("cost evaluations")
        ax.set_ylabel("fraction of (run, target) pairs")
        ax.set_title(f"{title}: targets best-known + {', '.join(f'{d:g}' for d in deltas)}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    _save(fig, path)
    return path


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)


def _ellipse(ax, mean, cov, colour):
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(cov)
    ang = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    ax.add_patch(
        Ellipse(mean, 2 * math.sqrt(vals[1]), 2 * math.sqrt(vals[0]), angle=ang, fill=False, color=colour, lw=0.9)
    )


def plot_trajectories(df: pd.DataFrame, scenario, path: Path) -> Path:
    """The paper's Fig. 3/4 view: the initial guess beside each method's best solution.

    Each robot's path, its 1-sigma position ellipse (the x-y block of ``P``)
    after every ranging, and its goal.
    """
    import matplotlib.pyplot as plt

    from .evaluator import CostEvaluator

    sc = scenario
    sub = df[(df.scenario == sc.name) & np.isfinite(df["cost"])]
    ev = CostEvaluator(sc)
    # a guess a plugin registered is drawn only where that plugin is importable
    panels = [
        (f"initial guess: {g}", sc.initial_guess(g))
        for g in sorted(df[df.scenario == sc.name]["guess"].unique())
        if g in sc.guess_names()
    ]
    for method, g in sub.groupby("method"):
        r = g.loc[g["cost"].idxmin()]
        panels.append((f"{method} ({r['constraints']}, from {r['guess']})", np.asarray(r["x"], dtype=float)))
    cols = min(4, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 4.6 * rows), squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    for ax, (title, U) in zip(axes.ravel(), panels, strict=False):
        ro = ev.rollout(U)
        for r in range(sc.n_robots):
            col = colours(r % 10)
            ax.plot(ro.poses[:, r, 0], ro.poses[:, r, 1], color=col, lw=1.2)
            for j, k in enumerate(ro.ranging_steps):
                P = ro.covariances[j][3 * r : 3 * r + 2, 3 * r : 3 * r + 2]
                _ellipse(ax, ro.poses[k, r, :2], P, col)
                ax.plot(*ro.poses[k, r, :2], ".", color=col, ms=3)
            ax.plot(*sc.goals[r], "x", color="k", ms=7)
            ax.plot(*sc.starts[r, :2], "o", color=col, ms=4)
        ax.set_title(f"{title}\nln det P_m = {ro.cost:.3f}", fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{sc.name}: paths, 1-sigma position ellipses after each ranging, goals (x)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return path


# ------------------------------------------------------------------ tables
_SHOW = [
    ("scenario", "scenario", str),
    ("guess", "guess", str),
    ("method", "method", str),
    ("constraints", "mode", str),
    ("runs", "runs", lambda v: f"{v:d}"),
    ("feasible_rate", "feasible", lambda v: f"{v:.0%}"),
    ("best", "best", lambda v: _num(v, 4)),
    ("median", "median", lambda v: _num(v, 4)),
    ("iqr", "IQR", lambda v: _num(v, 3)),
    ("improvement_om", "gain [OoM]", lambda v: _num(v, 2)),
    ("median_nfev", "evals", lambda v: f"{v:.0f}"),
    ("median_wall_time", "time [s]", lambda v: f"{v:.1f}"),
    ("gap_to_reference", "median - best-known", lambda v: _num(v, 3, signed=True)),
    ("success_rate", f"within {TARGET_GAP}", lambda v: f"{v:.0%}"),
    ("vs_baseline_median_diff", "vs slsqp", lambda v: _num(v, 3, signed=True)),
    ("diff_interval", "[95%]", lambda v: v),
    ("p_holm", "p (Holm)", lambda v: "" if v != v else f"{v:.3g}"),
]


def _num(v: float, digits: int, signed: bool = False) -> str:
    if v != v:
        return ""
    if math.isinf(v):
        return "infeasible" if v > 0 else "-inf"
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def _interval(lo: float, hi: float) -> str:
    def end(v: float) -> str:
        return ("+inf" if v > 0 else "-inf") if math.isinf(v) else f"{v:+.2f}"

    return "" if lo != lo else f"[{end(lo)}, {end(hi)}]"


def _cells(table: pd.DataFrame) -> list[list[str]]:
    rows = []
    table = table.assign(diff_interval=[_interval(a, b) for a, b in zip(table["diff_lo"], table["diff_hi"])])
    for _, r in table.iterrows():
        cells = [fmt(r[c]) for c, _, fmt in _SHOW]
        if r["best_in_scenario"]:
            cells[2] = f"**{cells[2]}** (best)"
        rows.append(cells)
    return rows


def to_markdown(table: pd.DataFrame) -> str:
    head = [h for _, h, _ in _SHOW]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---:" if i > 3 else "---" for i in range(len(head))) + "|"]
    lines += ["| " + " | ".join(c) + " |" for c in _cells(table)]
    return "\n".join(lines) + "\n"


def to_latex(table: pd.DataFrame) -> str:
    def esc(s: str) -> str:
        return s.replace("\\", r"\textbackslash{}").replace("_", r"\_").replace("%", r"\%").replace("&", r"\&")

    head = [esc(h) for _, h, _ in _SHOW]
    out = [r"\begin{tabular}{" + "l" * 4 + "r" * (len(head) - 4) + "}", r"\hline", " & ".join(head) + r" \\", r"\hline"]
    for c in _cells(table):
        c = [esc(x.replace("**", "")) for x in c]
        out.append(" & ".join(c) + r" \\")
    out += [r"\hline", r"\end{tabular}"]
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------ report
def headline(table: pd.DataFrame, baseline: str = "slsqp") -> list[str]:
    """Per scenario and guess: the best method, the baseline, who beats it; then a table of gains.

    Gains are the median (and best) improvement over the initial guess in
    orders of magnitude of ``det P_m``; "beats" compares medians in the same
    constraint mode, with the Holm-corrected p-value.
    """
    lines = []
    global_ = [m for m in table["method"].unique() if not m.startswith(baseline)]
    for (scen, guess), g in table.groupby(["scenario", "guess"], sort=True):
        c0 = g["initial_cost"].iloc[0]
        top = g.loc[g["median"].idxmin()]
        base = g[g.method == baseline].set_index("constraints")
        beats = []
        for r in g[g.method.isin(global_)].sort_values("median").itertuples():
            if r.constraints in base.index and r.median < base.loc[r.constraints, "median"]:
                p = "" if r.p_holm != r.p_holm else f", p(Holm) = {r.p_holm:.2g}"
                beats.append(f"{r.method}/{r.constraints} ({_num(r.vs_baseline_median_diff, 3, signed=True)}{p})")
        base_txt = ", ".join(f"{_num(v, 2)} ({mode})" for mode, v in base["improvement_om"].items())
        if not np.isfinite(top["median"]):
            head = f"### {scen}, from `{guess}` (C0 = {c0:.4f})"
            lines += [head, "", "No method has a strictly feasible median.", ""]
            continue
        lines += [
            f"### {scen}, from `{guess}` (C0 = {c0:.4f})",
            "",
            f"Best median: **{top.method}/{top.constraints}**, {_num(top.improvement_om, 2)} orders of magnitude "
            f"of det P_m (best run {_num((c0 - top.best) / LN10, 2)}). Gradient baseline `{baseline}`: {base_txt}. "
            + (
                "Global methods with a lower median than the baseline in the same mode: " + "; ".join(beats) + "."
                if beats
                else "No global method has a lower median than the baseline in the same mode."
            ),
            "",
            "| method | gain, repair: median (best) | gain, penalty: median (best) |",
            "|---|---:|---:|",
        ]
        for method, mg in g.groupby("method", sort=False):
            cells = []
            for mode in ("repair", "penalty"):
                row = mg[mg.constraints == mode]
                if len(row):
                    r = row.iloc[0]
                    cells.append(f"{_num(r.improvement_om, 2)} ({_num((c0 - r.best) / LN10, 2)})")
                else:
                    cells.append("")
            lines.append(f"| {method} | {cells[0]} | {cells[1]} |")
        lines.append("")
    return lines


def write_report(directory: str | Path, baseline: str | None = None) -> list[Path]:
    """Write every table and picture of ``directory``'s runs into it; returns the paths written.

    ``baseline`` is the method the others are compared with; by default
    ``slsqp`` (the fmincon counterpart). A baseline named explicitly must
    have runs in the directory; the default is only used where it has.
    """
    import matplotlib

    matplotlib.use("Agg")
    from .scenario import get_scenario

    directory = Path(directory)
    df = load_runs(directory)
    explicit = baseline is not None
    baseline = baseline or "slsqp"
    if explicit and baseline not in set(df["method"]):
        raise GlobalcoopError(
            f"--baseline: no runs of method {baseline!r} in {directory / RUNS_FILE} "
            f"(methods there: {', '.join(sorted(df['method'].unique()))})"
        )
    table = summary_table(df, baseline=baseline)
    written = []
    csv = directory / "summary.csv"
    atomic_write(csv, table.to_csv(index=False, float_format="%.17g"))
    atomic_write(directory / "summary.md", to_markdown(table))
    atomic_write(directory / "summary.tex", to_latex(table))
    written += [csv, directory / "summary.md", directory / "summary.tex"]
    refs = reference_costs(df)
    per_group = fixed_target_table(df)
    overall = fixed_target_table(df, by=["method", "constraints"])
    atomic_write(
        directory / "instances.csv",
        instances_table(df, baseline=baseline).to_csv(index=False, float_format="%.17g"),
    )
    written.append(directory / "instances.csv")
    targets_csv = directory / "targets.csv"
    atomic_write(
        targets_csv,
        pd.concat([per_group, overall.assign(scenario="all", guess="all")]).to_csv(index=False, float_format="%.17g"),
    )
    written.append(targets_csv)
    pics = []
    defined = directory_scenarios(directory)
    for scen in sorted(df["scenario"].unique()):
        pics.append(plot_convergence(df, scen, directory / f"convergence_{scen}.png"))
        try:
            sc = defined[scen] if scen in defined else get_scenario(scen)
        except GlobalcoopError:  # no definition in the manifest and no registered name: nothing to draw
            continue
        pics.append(plot_trajectories(df, sc, directory / f"trajectories_{scen}.png"))
    pics.append(plot_ecdf(df, directory / "ecdf.png"))
    written += pics
    failed = df[~df["ok"]]
    md = [f"# Report: {directory.name}", "", "## Headline", "", *headline(table, baseline)]
    md += [
        f"{len(df)} runs; {len(failed)} failed or infeasible"
        + (
            f" ({', '.join(sorted({f'{r.method}/{r.constraints}' for r in failed.itertuples()}))})"
            if len(failed)
            else ""
        )
        + f". Baseline: `{baseline}` (SLSQP from the initial guess, exact gradients). p-values: two-sided "
        "Wilcoxon signed-rank paired by seed (Mann-Whitney U when unpaired), Holm-corrected across the table, "
        f"differences within {TIE:g} nats counting as ties; none where both methods ignore their seeds "
        "(deterministic: the difference is exact). '[95%]': percentile bootstrap interval of the median "
        f"difference, resampling seeds. With {int(table['runs'].max())} seeds per cell the smallest attainable "
        f"Wilcoxon p is {2 / 2 ** int(table['runs'].max()):.4g}, before the correction over "
        f"{int(table['p_value'].notna().sum())} comparisons. 'within {TARGET_GAP}': share of runs ending "
        f"within {TARGET_GAP} of the scenario's best-known cost "
        "(the shipped value of `gc.best_known`, or the best run here where none is shipped).",
        "",
        "## Best-known costs",
        "",
        *_records_lines(refs),
        "",
        "## Over all scenarios",
        "",
        "Per method and mode, every run of every scenario and guess: gaps in nats to each scenario's best-known "
        "cost (infeasible runs count as infinite gaps); 'lowest median on': the scenario-guess pairs where its "
        f"median is the lowest (ties count for each); against `{baseline}`, paired by instance, the instances "
        "where its median cost is lower and a two-sided Wilcoxon p over the instances' median costs "
        "(uncorrected; the smallest attainable with k instances is 2 / 2^k).",
        "",
        _instances_markdown(instances_table(df, baseline=baseline), baseline),
        "## Summary",
        "",
        to_markdown(table),
        "## Fixed targets",
        "",
        "Expected running time (aRT, COCO's definition: evaluations of all runs, each up to its success or in "
        "full, over the number of successes) to reach best-known + delta nats, with successes/runs. "
        "Over all scenarios and guesses:",
        "",
        _targets_markdown(overall, ["method", "constraints"]),
        "Per scenario and guess: `targets.csv`.",
        "",
        "## Pictures",
        "",
    ]
    md += [f"![{p.stem}]({p.name})" for p in pics]
    atomic_write(directory / "report.md", "\n".join(md) + "\n")
    written.append(directory / "report.md")
    return written


def _records_lines(refs: pd.DataFrame) -> list[str]:
    lines = ["| scenario | best-known | best run here | |", "|---|---:|---:|---|"]
    for scen, r in refs.iterrows():
        if r.best_known != r.best_known:
            note = "no best-known value shipped: targets relative to the best run here"
        elif r.record:
            note = f"**new record**: {r.best_run - r.best_known:+.4f} below the best-known"
        else:
            note = f"best run {r.best_run - r.best_known:+.4f} above the best-known"
        lines.append(f"| {scen} | {_num(r.best_known, 4)} | {_num(r.best_run, 4)} | {note} |")
    return lines


def _targets_markdown(t: pd.DataFrame, keys: list[str]) -> str:
    deltas = [c[len("aRT_") :] for c in t.columns if c.startswith("aRT_")]
    head = [*keys, *(f"aRT, +{d}" for d in deltas)]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join("---" if i < len(keys) else "---:" for i in range(len(head))) + "|",
    ]
    for _, r in t.iterrows():
        cells = [str(r[k]) for k in keys]
        for d in deltas:
            a = r[f"aRT_{d}"]
            cells.append(f"{'-' if math.isinf(a) else f'{a:.0f}'} ({r[f'succ_{d}']}/{r['runs']})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
