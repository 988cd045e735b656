"""The pictures of a report: convergence, runtime ECDF, trajectories with their covariance ellipses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from .._io import atomic_path
from ..robots.evaluator import CostEvaluator
from .stats import DELTAS, best_so_far, reference_costs, runtimes
from .suite import BEST_2009, ECDF_PRECISIONS, coco_columns

__all__ = ["plot_convergence", "plot_ecdf", "plot_suite_ecdf", "plot_trajectories"]


def _bands(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median and quartiles across runs at each grid point; NaN where they are not defined yet.

    A run with no feasible point yet counts as the worst (``inf``), not as
    missing: each run's curve only falls, so their median only falls too
    (leaving such runs out lets a median rise when a poor run turns
    feasible). A quantile that lies among the ``inf`` is NaN: not drawn.
    """
    big = np.where(np.isnan(curves), np.inf, curves)
    with np.errstate(invalid="ignore"):
        q = np.quantile(big, [0.5, 0.25, 0.75], axis=0, method="inverted_cdf")  # order statistics: no inf - inf
    q = np.where(np.isfinite(q), q, np.nan)
    return q[0], q[1], q[2]


def _label(method: str, mode: str) -> str:
    return f"{method} ({mode})"


def _styles(df: pd.DataFrame) -> dict:
    import matplotlib.pyplot as plt

    methods = sorted(df["method"].unique())
    colours = plt.get_cmap("tab10" if len(methods) <= 10 else "tab20")
    return {m: colours(i % colours.N) for i, m in enumerate(methods)}


def plot_convergence(df: pd.DataFrame, scenario: str, path: Path, ref: float | None = None) -> Path:
    """Best feasible value against evaluations and against wall time: median and quartile band.

    For a trajectory problem, ``ln det P_m`` itself; for any other problem
    with a finite reference ``ref`` (:func:`reference_costs`), the gap to
    it on a log scale, COCO's convention (gaps below ``1e-8`` drawn at it);
    without one, ``f``. A run with no feasible point yet is the worst run at
    that count, so the median only falls; it is drawn from where half the
    runs have one (a tick marks that point).
    """
    import matplotlib.pyplot as plt

    from ..experiment.spec import OWN
    from .suite import FINAL_PRECISION

    sub = df[df.scenario == scenario]
    trajectory = set(sub["constraints"]) != {OWN}
    gap = not trajectory and ref is not None and math.isfinite(ref)
    ylabel = (
        "best feasible ln det P_m"
        if trajectory
        else ("best feasible f - reference (log)" if gap else "best feasible f")
    )
    guesses = sorted(sub["guess"].unique())
    colour = _styles(df)
    budget = max(int(sub["nfev"].max()), 2)
    grid = np.unique(np.geomspace(1, budget, 200).astype(int))
    fig, axes = plt.subplots(len(guesses), 2, figsize=(12, 4.2 * len(guesses)), squeeze=False)
    for row, guess in zip(axes, guesses, strict=True):
        for (method, mode), g in sub[sub.guess == guess].groupby(["method", "constraints"]):
            curves = np.array([best_so_far(h, grid) for h in g["history"]])
            if gap:
                curves = np.maximum(curves - ref, FINAL_PRECISION)
            med, lo, hi = _bands(curves)
            ls = "-" if mode == "repair" else "--"
            # wall time at an evaluation count: the run's wall time, spread evenly over its evaluations
            rate = float(np.median(g["wall_time"] / g["nfev"].clip(lower=1)))
            # failed runs spend no time: their curves have no place on a log time axis
            axes_xs = [(row[0], grid)] + ([(row[1], grid * rate)] if rate > 0 else [])
            first = np.flatnonzero(np.isfinite(med))
            for ax, xs in axes_xs:
                ax.plot(xs, med, ls, color=colour[method], label=_label(method, mode))
                ax.fill_between(xs, lo, hi, color=colour[method], alpha=0.12)
                if len(first) and first[0] > 0:  # where half the runs have a feasible point
                    ax.plot(xs[first[0]], med[first[0]], "|", color=colour[method], ms=10)
        # unknown (None) where every run ended before its first evaluation: no start line then
        c0 = float(pd.to_numeric(sub[sub.guess == guess]["initial_cost"], errors="coerce").iloc[0])
        start = max(c0 - ref, FINAL_PRECISION) if gap else c0
        for ax, xl in ((row[0], "cost evaluations"), (row[1], "wall time [s]")):
            if math.isfinite(start):
                what = "initial guess" if trajectory else "start point"
                ax.axhline(start, color="grey", lw=0.8, ls=":", label=f"{what} ({guess})")
            ax.set_xscale("log")
            if gap:
                ax.set_yscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel(ylabel)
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


def plot_suite_ecdf(
    df: pd.DataFrame, path: Path, ref: pd.Series | None = None, best: pd.DataFrame | None = None
) -> Path | None:
    """COCO's runtime ECDFs: one panel per function group (rows) and dimension (columns), and every group together.

    Each curve is a method's share of (run, target) pairs reached, over the
    51 :data:`ECDF_PRECISIONS`, against evaluations divided by the dimension.
    ``best``: :func:`~globalcoop.report.suite.best_2009_runtimes`, drawn as a
    dashed black line in the ``bbob`` panels (COCO's best-2009 virtual best,
    its (function, target) pairs at their aRT).
    """
    import matplotlib.pyplot as plt

    coco = coco_columns(df)
    if coco.empty:
        return None
    ref = reference_costs(df)["reference"] if ref is None else ref
    colour = _styles(df)
    dims = sorted(coco["dimension"].unique())
    groups = [*sorted(coco["group"].unique()), "all"]
    fig, axes = plt.subplots(len(groups), len(dims), figsize=(3.6 * len(dims), 2.6 * len(groups)), squeeze=False)
    for j, dim in enumerate(dims):
        at = coco[coco.dimension == dim]
        grid = np.unique(np.geomspace(1, max(int(at["nfev"].max()), 2), 120).astype(int))
        for i, grp in enumerate(groups):
            ax = axes[i][j]
            sub = at if grp == "all" else at[at.group == grp]
            for method, g in sub.groupby("method"):
                hits = runtimes(g, ref, ECDF_PRECISIONS).ravel()
                ax.plot(grid / dim, (hits[:, None] <= grid[None, :]).mean(axis=0), color=colour[method], label=method)
            if best is not None and "bbob" in set(sub["suite"]):
                b = best[(best.dimension == dim) & ((best.group == grp) | (grp == "all"))]
                if len(b):
                    art = b["art"].to_numpy(dtype=float)
                    ax.plot(
                        grid / dim,
                        (art[:, None] <= grid[None, :]).mean(axis=0),
                        color="black",
                        ls="--",
                        lw=1.2,
                        label=BEST_2009,
                    )
            ax.set_xscale("log")
            ax.set_ylim(0, 1)
            ax.grid(alpha=0.3)
            ax.set_title(f"{grp}, {dim}-D", fontsize=8)
            if i == len(groups) - 1:
                ax.set_xlabel("evaluations / dimension")
            if j == 0:
                ax.set_ylabel("pairs reached")
    axes[-1][-1].legend(fontsize=6, ncol=2)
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
