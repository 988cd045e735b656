"""The statistics of a comparison: tests against a baseline, bootstrap intervals, targets and runtimes.

Conventions: a failed or infeasible run has cost ``+inf`` (it ranks last
and can make a median ``inf``); improvements are in orders of magnitude of
``det P_m``, ``(C0 - C) / ln 10`` (docs/model.md).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

from ..optimize.registry import method_spec
from ..robots.targets import best_known_for

__all__ = [
    "DELTAS",
    "GROUP",
    "LN10",
    "RELATIVE_GAP",
    "TARGET_GAP",
    "TIE",
    "best_so_far",
    "bootstrap_medians",
    "compare_to_baseline",
    "deterministic",
    "evaluations_to_target",
    "holm",
    "median_difference_interval",
    "percentile_interval",
    "quartiles",
    "rankable",
    "reference_costs",
    "runtimes",
    "within",
]

#: A run "succeeds" when it ends within this of its scenario's best-known cost (:func:`reference_costs`).
TARGET_GAP = 0.05
#: For a problem of its own (not a trajectory's, whose costs are nats): within this relative precision instead,
#: ``f - reference <= RELATIVE_GAP * max(1, |reference|)`` (an absolute 0.05 means nothing on a cost of 6,962).
RELATIVE_GAP = 1e-6


def within(cost, reference, own, gap: float = TARGET_GAP) -> np.ndarray:
    """Whether each cost is within the target of its reference: ``gap`` (nats), or :data:`RELATIVE_GAP` if ``own``.

    ``cost``, ``reference`` and ``own`` broadcast; an infeasible run's cost
    is ``inf`` (never within).
    """
    cost, reference, own = np.asarray(cost, dtype=float), np.asarray(reference, dtype=float), np.asarray(own)
    with np.errstate(invalid="ignore"):
        limit = np.where(own, RELATIVE_GAP * np.maximum(1.0, np.abs(reference)), gap)
        return cost - reference <= limit


GROUP = ["scenario", "guess", "method", "constraints"]


LN10 = math.log(10.0)


#: Fixed targets, in nats above each scenario's reference cost (COCO's precision targets).
DELTAS = (1.0, 0.3, 0.1, 0.03, 0.01)


#: Cost differences at most this [nats] are ties (rounding), not evidence.
TIE = 1e-9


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


def reference_costs(df: pd.DataFrame, scenarios: dict | None = None) -> pd.DataFrame:
    """Per problem: its known optimum or shipped best-known cost, the best run here, and the targets' reference.

    Columns ``best_known`` (the problem's known optimum where its records
    carry one, ``target``, as COCO's and pymoo's problems do; else the shipped
    best-known cost; NaN when neither), ``best_run``, ``reference`` (the
    best-known cost, or the best run where there is none), ``source``
    (``"optimum"``, ``"best-known"`` or ``"best run"``) and ``record`` (a run
    here beats the shipped best-known).

    ``scenarios``: the problems' definitions by name (a run directory's
    manifest's): a shipped record made for another definition of a name is
    not used. Runs on the Monte-Carlo objective have no best-known value
    (it is of the planned ``ln det P_m``). A damaged shipped record raises.
    """
    rows = []
    for scen, g in df.groupby("scenario", sort=True):
        best_run = float(g["cost"].min())
        targets = pd.to_numeric(g["target"], errors="coerce").dropna() if "target" in g else pd.Series(dtype=float)
        source = "optimum" if len(targets) else "best-known"
        planned = "objective" not in g or g["objective"].isna().all()  # a Monte-Carlo estimate is another quantity
        defined = (scenarios if scenarios is not None else df.attrs.get("scenarios") or {}).get(scen)
        found = best_known_for(scen, defined) if planned and not len(targets) else None
        if len(targets):
            bk = float(targets.min())
        elif found is not None:
            bk = found[0]
        else:
            bk, source = math.nan, "best run"
        rows.append(
            {
                "scenario": scen,
                "best_known": bk,
                "best_run": best_run,
                "reference": bk if bk == bk else best_run,
                "source": source,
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


def rankable(a: np.ndarray, worst: float) -> np.ndarray:
    """``a`` with every non-finite entry (an infeasible run) as ``worst``: it ranks last."""
    # infeasible runs rank last: a value worse than every finite cost in the comparison
    return np.where(np.isfinite(a), a, worst)


def deterministic(method: str) -> bool:
    """Whether a method ignores its seed (:class:`MethodSpec`); False for a name not registered here."""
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
        d = rankable(m.loc[common].to_numpy(), worst) - rankable(b.loc[common].to_numpy(), worst)
        d = np.where(np.abs(d) <= TIE, 0.0, d)  # rounding-level differences are ties, not evidence
        med = float(np.median(m.loc[common].to_numpy() - b.loc[common].to_numpy()))
        if np.all(d == 0):
            return med, 1.0, "wilcoxon"
        return med, float(stats.wilcoxon(d, alternative="two-sided").pvalue), "wilcoxon"
    if len(m) == 0 or len(b) == 0:
        return math.nan, math.nan, "none"
    with np.errstate(invalid="ignore"):  # inf - inf: both medians infeasible
        med = float(np.median(m.to_numpy()) - np.median(b.to_numpy()))
    x, y = rankable(m.to_numpy(), worst), rankable(b.to_numpy(), worst)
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


def quartiles(c: np.ndarray) -> np.ndarray:
    """Quartiles with failed runs as ``inf``; interpolating between two ``inf`` (``inf - inf``) is ``inf`` too."""
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(np.quantile(c, [0.25, 0.5, 0.75]), nan=np.inf)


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
