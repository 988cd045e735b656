"""The strong methods beside the ones they replace and the issue's targets: ``results/methods.md`` and ``.csv``.

Reads the committed studies, runs nothing (and, for issue 34, ``auto``
against HCMA's shares, the best single method on ``bbob-constrained``, and
the best single method's median gap in every paper and held-out cell;
``results/methods_auto.csv``):

- ``results/bbob``: the share of (run, target) pairs each method reaches on
  ``bbob`` instances 1 to 3 at 1,000 x d evaluations (the report's suite
  table, all 24 functions of a dimension), beside the target each new
  default has to reach (issue 33) and the wall time its runs took;
- ``results/paper`` and ``results/heldout``: per cell (scenario, guess,
  constraint mode), the median over seeds of each run's gap to the
  best-known cost, new against replaced (and ``de`` and ``ga`` against
  issue 33's first versions, ``de-lshade`` and ``ga-g3pcx``, and ``cmaes``
  against ``cmaes-cube`` where the grid runs it), with the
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
#: new default -> an earlier version of it: issue 33's first ``de`` and ``ga``, renamed when the default moved on
#: (their records kept), and the BIPOP ``cmaes`` on the unit cube (run beside it in the paper grid)
FIRST = {"de": "de-lshade", "ga": "ga-g3pcx", "cmaes": "cmaes-cube"}
PAIRS = list(REPLACES.items()) + list(FIRST.items())
#: the issue's targets at 2, 5, 10, 20-D: a share, or the method the new default must match
TARGETS = {
    "de": (0.90, 0.70, 0.48, 0.30),
    "ga": (0.68, 0.40, 0.34, 0.34),
    "sa": "raw:dual_annealing",
    "cmaes": "raw:bipop",
    "auto": (0.85, 0.73, 0.71, 0.69),
}
#: issue 34: the project's own methods, the singles ``auto`` is measured against
SINGLES = (
    "cmaes",
    "ga",
    "de",
    "sa",
    "mbh",
    "slsqp-multistart",
    "cmaes+slsqp",
    "slsqp",
    "cmaes-ipop",
    "ga-sbx",
    "de-best1bin",
    "sa-metropolis",
    "ga-g3pcx",
    "de-lshade",
    "cmaes-single",
    "cmaes-cube",
    "de-rand1bin",
    "slsqp-fd",
)
DIMS = (2, 5, 10, 20)


def bbob_table() -> pd.DataFrame:
    suite = pd.read_csv(ROOT / "results" / "bbob" / "suite.csv")
    runs = load_runs(ROOT / "results" / "bbob")
    runs = runs[runs.scenario.str.startswith("coco:bbob_")]
    runs["dim"] = runs.scenario.str.extract(r"_d(\d+)$")[0].astype(int)
    out = []
    for method in dict.fromkeys(
        [m for pair in PAIRS for m in pair]
        + ["raw:dual_annealing", "raw:bipop", "raw:cma", "auto", "auto-sep", "auto-dim", "coordinate", "COCO best 2009"]
    ):
        s = suite[(suite.method == method) & (suite.suite == "bbob") & (suite.group == "all")]
        if s.empty:
            continue
        row = {"method": method}
        for d in DIMS:
            g = s[s.dimension == d]
            row[f"{d}-D"] = float(g.solved.iloc[0]) if len(g) else np.nan
            row[f"time {d}-D [s]"] = float(runs[(runs.method == method) & (runs.dim == d)].wall_time.sum())
        constrained = suite[(suite.method == method) & (suite.suite == "bbob-constrained")]
        row["bbob-constrained"] = float(constrained.solved.iloc[0]) if len(constrained) else np.nan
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
                out.append(
                    {
                        "study": study,
                        "scenario": scen,
                        "guess": guess,
                        "constraints": mode,
                        "method": new,
                        "replaces": old,
                        "runs": len(a),
                        "new_median_gap": float(a.gap.median()),
                        "old_median_gap": float(b.gap.median()),
                        "new_feasible": bool(a.feasible.all()),
                        "old_feasible": bool(b.feasible.all()),
                        "new_median_wall_time": float(a.wall_time.median()),
                        "old_median_wall_time": float(b.wall_time.median()),
                    }
                )
    return pd.DataFrame(out)


def auto_table() -> pd.DataFrame:
    """Per paper and held-out cell: ``auto``'s median gap against the best single project method's (issue 34)."""
    out = []
    for study in ("paper", "heldout"):
        runs = load_runs(ROOT / "results" / study)
        runs = runs[runs.method.isin(("auto", *SINGLES))]
        best = {s: gc.best_known(s)[0] for s in runs.scenario.unique()}
        runs["gap"] = runs.fun - runs.scenario.map(best)
        for (scen, guess, mode), cell in runs.groupby(["scenario", "guess", "constraints"]):
            a = cell[cell.method == "auto"]
            if a.empty:
                continue
            medians = cell[cell.method != "auto"].groupby("method").gap.median()
            out.append(
                {
                    "study": study,
                    "scenario": scen,
                    "guess": guess,
                    "constraints": mode,
                    "auto_median_gap": float(a.gap.median()),
                    "best_single": medians.idxmin(),
                    "best_single_median_gap": float(medians.min()),
                    "auto_feasible": bool(a.feasible.all()),
                    "auto_median_wall_time": float(a.wall_time.median()),
                }
            )
    return pd.DataFrame(out)


def _mean_interval(x: np.ndarray):
    """The 95% BCa bootstrap interval of ``x``'s mean (9,999 resamples, a fixed generator): ``.low``, ``.high``."""
    from scipy import stats

    return stats.bootstrap((x,), np.mean, n_resamples=9999, random_state=np.random.default_rng(33)).confidence_interval


def paired_table() -> pd.DataFrame:
    """Issue 33's counterpart targets, paired by problem: per dimension, the mean difference of the runs' shares.

    For ``sa`` against scipy's dual annealing and ``cmaes`` against pycma's
    BIPOP, both run once on each of the 72 problems of a dimension (24
    functions x instances 1-3): the mean over problems of (method's share -
    counterpart's share), its 95% bootstrap interval (scipy's BCa, 9,999
    resamples, a fixed generator) and the two-sided Wilcoxon signed-rank
    p-value. An interval that holds 0 means the study cannot tell the two
    apart at its size.
    """
    from scipy import stats

    from globalcoop.report.suite import run_shares

    runs = load_runs(ROOT / "results" / "bbob")
    shares = run_shares(runs[runs.scenario.str.startswith("coco:bbob_")])
    out = []
    for method, counterpart in ((m, t) for m, t in TARGETS.items() if isinstance(t, str)):
        for d in DIMS:
            a = shares[(shares.method == method) & (shares.dimension == d)].set_index(["scenario", "seed"]).solved
            b = shares[(shares.method == counterpart) & (shares.dimension == d)].set_index(["scenario", "seed"]).solved
            shared = a.index.intersection(b.index)
            if len(shared) < 2:
                continue
            diff = (a.loc[shared] - b.loc[shared]).to_numpy()
            ci = _mean_interval(diff)
            p = float(stats.wilcoxon(diff).pvalue) if np.any(diff != 0) else 1.0
            out.append(
                {
                    "method": method,
                    "counterpart": counterpart,
                    "dimension": d,
                    "problems": len(diff),
                    "mean_difference": float(diff.mean()),
                    "ci_low": float(ci.low),
                    "ci_high": float(ci.high),
                    "wilcoxon_p": p,
                    "wins": int((diff > 0).sum()),
                    "losses": int((diff < 0).sum()),
                }
            )
    return pd.DataFrame(out)


def share_intervals() -> pd.DataFrame:
    """Issue 33's and 34's share targets with the uncertainty of the share: a 95% bootstrap interval over problems.

    For ``de``, ``ga`` and ``auto``, whose targets are numbers, per
    dimension: the share of (run, target) pairs (one run on each of the 72
    problems, the suite table's figure), and the 95% BCa bootstrap interval
    of that mean over the problems (9,999 resamples, a fixed generator). A
    target inside the interval is one this study's size cannot tell from
    the share it measured, either way.
    """
    from globalcoop.report.suite import run_shares

    runs = load_runs(ROOT / "results" / "bbob")
    shares = run_shares(runs[runs.scenario.str.startswith("coco:bbob_")])
    out = []
    for method, target in ((m, t) for m, t in TARGETS.items() if not isinstance(t, str)):
        for d, goal in zip(DIMS, target, strict=True):
            x = shares[(shares.method == method) & (shares.dimension == d)].solved.to_numpy(dtype=float)
            if len(x) < 2:
                continue
            ci = _mean_interval(x)
            low, high = float(ci.low), float(ci.high)
            out.append(
                {
                    "method": method,
                    "dimension": d,
                    "problems": len(x),
                    "share": float(x.mean()),
                    "ci_low": low,
                    "ci_high": high,
                    "target": goal,
                    "met": bool(x.mean() >= goal - 1e-12),
                    "target_inside": bool(low <= goal <= high),
                }
            )
    return pd.DataFrame(out)


def fixed_method_cells() -> pd.DataFrame:
    """Issue 34's trajectory criterion applied to every single project method, as to ``auto``.

    Per method: in how many paper and held-out cells its median gap is
    within 0.05 nats of the best single method's median in that cell (the
    best single being the lowest of the methods' medians there, itself
    included), and the median over cells of its excess over the best. It
    shows how far any one fixed method gets on the criterion: the best of
    several noisy medians is lower than any one method's expected median.
    """
    rows = []
    for study in ("paper", "heldout"):
        runs = load_runs(ROOT / "results" / study)
        runs = runs[runs.method.isin(("auto", *SINGLES))]
        best = {s: gc.best_known(s)[0] for s in runs.scenario.unique()}
        runs["gap"] = runs.fun - runs.scenario.map(best)
        for _, cell in runs.groupby(["scenario", "guess", "constraints"]):
            medians = cell.groupby("method").gap.median()
            floor = medians.drop("auto", errors="ignore").min()
            rows += [(m, g - floor) for m, g in medians.items()]
    df = pd.DataFrame(rows, columns=["method", "excess"])
    return (
        df.groupby("method")
        .excess.agg(cells="size", within=lambda e: int((e <= 0.05 + 1e-12).sum()), median_excess="median")
        .reset_index()
        .sort_values(["within", "median_excess"], ascending=[False, True])
    )


def _section(title: str | None, intro: str, header: str, align: str, rows: list[str]) -> list[str]:
    """A markdown section's lines: a ``###`` title (if any), a paragraph, and a table of ``rows``.

    ``header`` is the table's first line; ``align`` has one letter a column, ``l`` or ``r`` (right-aligned).
    """
    rule = "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|"
    return (["", f"### {title}"] if title else []) + ["", intro, "", header, rule, *rows]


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
    lines = [
        "# The strong methods beside the ones they replace",
        "",
        "`python experiments/method_quality.py`, from the committed `results/bbob`, `results/paper` and "
        "`results/heldout` (nothing is run). Issue 33's targets: `de` and `ga` a share of COCO's (run, target) "
        "pairs in each dimension, `sa` scipy's dual annealing called directly, `cmaes` pycma's BIPOP called "
        "directly, on `bbob` instances 1 to 3 at 1,000 x d evaluations; issue 34's: `auto` at HCMA's level "
        "(0.85 / 0.73 / 0.71 / 0.69). *COCO best 2009* is COCO's virtual best (not a run).",
        "",
        "## bbob, instances 1-3, 1,000 x d: share of (run, target) pairs, and the runs' wall time",
        "",
        "| method | 2-D | 5-D | 10-D | 20-D | bbob-constrained, 5-D | wall time 2 / 5 / 10 / 20-D [s] "
        "| against the target |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for _, r in bb.iterrows():
        times = "" if r.method == "COCO best 2009" else " / ".join(f"{r[f'time {d}-D [s]']:.0f}" for d in DIMS)
        verdict = _verdict(r.method, r, bb) if r.method in TARGETS else ""
        shares = " | ".join(f"{r[f'{d}-D']:.2f}" for d in DIMS)
        constrained = "" if np.isnan(r["bbob-constrained"]) else f"{r['bbob-constrained']:.2f}"
        lines.append(f"| `{r.method}` | {shares} | {constrained} | {times} | {verdict} |")
    pt = paired_table()
    if not pt.empty:
        lines += _section(
            "The counterpart targets, paired by problem",
            "Each method and its counterpart ran once on the same 72 problems of a dimension; the difference "
            "of their shares, problem by problem (method - counterpart): its mean, a 95% bootstrap interval "
            "and the Wilcoxon signed-rank p-value. An interval that holds 0 is a difference this study "
            "cannot tell from seed noise.",
            "| method | counterpart | dim | mean difference | 95% interval | Wilcoxon p | problems better / worse |",
            "llrrrrr",
            [
                f"| `{r.method}` | `{r.counterpart}` | {r.dimension} | {r.mean_difference:+.3f} | "
                f"[{r.ci_low:+.3f}, {r.ci_high:+.3f}] | {r.wilcoxon_p:.2f} | {r.wins} / {r.losses} |"
                for r in pt.itertuples()
            ],
        )
        pt.to_csv(ROOT / "results" / "methods_paired.csv", index=False)
    si = share_intervals()
    if not si.empty:
        lines += _section(
            "The share targets, with the share's uncertainty",
            "The share each method reached (one run on each of a dimension's 72 problems) and its 95% "
            "bootstrap interval over the problems. A target inside the interval is one this study's size "
            "cannot tell from the measured share, either way: met or missed, it is within seed noise.",
            "| method | dim | share | 95% interval | target | met | target inside the interval |",
            "lrrrrll",
            [
                f"| `{r.method}` | {r.dimension} | {r.share:.3f} | [{r.ci_low:.3f}, {r.ci_high:.3f}] | "
                f"{r.target:.2f} | {'yes' if r.met else '**no**'} | {'yes' if r.target_inside else 'no'} |"
                for r in si.itertuples()
            ],
        )
        si.to_csv(ROOT / "results" / "methods_intervals.csv", index=False)
    lines += [
        "",
        "## Paper cases and held-out instances, 20,000 evaluations: median gap to the best-known cost",
        "",
        "Per cell, the median over seeds of `C - C_best-known` (nats; lower is better), new against "
        "replaced, with the median wall time of a run.",
        "",
        "| study | scenario | guess | mode | method | gap | replaced | its gap | new - old | not worse? | "
        "all feasible | wall [s] new / old |",
        "|---|---|---|---|---|---:|---|---:|---:|---|---|---:|",
    ]
    for _, r in tr.iterrows():
        better = "yes" if r.new_median_gap <= r.old_median_gap + 1e-12 else "**no**"
        feas = "yes" if r.new_feasible and r.old_feasible else "**no**"
        lines.append(
            f"| {r.study} | {r.scenario} | {r.guess} | {r.constraints} | `{r.method}` | "
            f"{r.new_median_gap:.3f} | `{r.replaces}` | {r.old_median_gap:.3f} | "
            f"{r.new_median_gap - r.old_median_gap:+.3f} | {better} | {feas} | "
            f"{r.new_median_wall_time:.1f} / {r.old_median_wall_time:.1f} |"
        )
    if not tr.empty:
        lines += [
            "",
            "Over the cells: how often the new default's median gap is at most the replaced one's.",
            "",
            "| method | cells | not worse | median over cells of the gap difference (new - old) |",
            "|---|---:|---:|---:|",
        ]
        for (m, old), g in tr.groupby(["method", "replaces"], sort=False):
            diff = g.new_median_gap - g.old_median_gap
            lines.append(f"| `{m}` against `{old}` | {len(g)} | {int((diff <= 1e-12).sum())} | {diff.median():+.3f} |")
    au = auto_table()
    if not au.empty:
        suite = pd.read_csv(ROOT / "results" / "bbob" / "suite.csv")
        singles = suite[(suite.suite == "bbob-constrained") & suite.method.isin(SINGLES)]
        best_c = singles.loc[singles.solved.idxmax()].rename({"solved": "bbob-constrained"})
        a = bb[bb.method == "auto"]
        lines += [
            "",
            "## `auto` (issue 34)",
            "",
            "On `bbob` (above): its shares against HCMA's 0.85 / 0.73 / 0.71 / 0.69 and, in 20-D, COCO's "
            "best-2009 virtual best. On `bbob-constrained`, 5-D: "
            + (
                f"`auto` {float(a['bbob-constrained'].iloc[0]):.3f} against the best single project method, "
                f"`{best_c.method}`, {best_c['bbob-constrained']:.3f}."
                if len(a)
                else "no runs."
            ),
            "",
            "Paper cases and held-out instances at 20,000 evaluations: `auto`'s median gap to the "
            "best-known cost against the best single project method's median in the same cell (issue 34: "
            "within 0.05 nats, and every run strictly feasible).",
            "",
            "| study | scenario | guess | mode | `auto` | best single | its gap | auto - best | within 0.05? "
            "| all feasible | wall [s] |",
            "|---|---|---|---|---:|---|---:|---:|---|---|---:|",
        ]
        for _, r in au.iterrows():
            diff = r.auto_median_gap - r.best_single_median_gap
            lines.append(
                f"| {r.study} | {r.scenario} | {r.guess} | {r.constraints} | {r.auto_median_gap:.3f} | "
                f"`{r.best_single}` | {r.best_single_median_gap:.3f} | {diff:+.3f} | "
                f"{'yes' if diff <= 0.05 + 1e-12 else '**no**'} | {'yes' if r.auto_feasible else '**no**'} | "
                f"{r.auto_median_wall_time:.1f} |"
            )
        within = int((au.auto_median_gap - au.best_single_median_gap <= 0.05 + 1e-12).sum())
        lines += [
            "",
            f"Within 0.05 nats in {within} of {len(au)} cells; every run strictly feasible: "
            f"{'yes' if au.auto_feasible.all() else '**no**'}.",
        ]
        lines += _section(
            None,
            "The same criterion for every single project method (the best single in a cell is the lowest of "
            "their medians there, its own included): the most cells any one fixed method reaches.",
            "| method | cells | within 0.05 of the best single | median excess over the best single |",
            "lrrr",
            [
                f"| `{r.method}` | {r.cells} | {r.within} | {r.median_excess:+.3f} |"
                for r in fixed_method_cells().itertuples()
            ],
        )
        au.to_csv(ROOT / "results" / "methods_auto.csv", index=False)
    text = "\n".join(lines) + "\n"
    (ROOT / "results" / "methods.md").write_text(text)
    bb.to_csv(ROOT / "results" / "methods_bbob.csv", index=False)
    tr.to_csv(ROOT / "results" / "methods_trajectories.csv", index=False)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
