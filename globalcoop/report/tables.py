"""A run directory's runs as a table, and the tables of a report: summary, instances, targets, headline.

The functions take the runs as a pandas DataFrame (:func:`load_runs`), so
they serve any collection of records.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from ..errors import GlobalcoopError
from ..experiment.spec import OWN
from ..experiment.store import MANIFEST, RUNS_FILE, read_manifest, read_runs
from .stats import (
    DELTAS,
    GROUP,
    LN10,
    RELATIVE_GAP,
    TARGET_GAP,
    TIE,
    compare_to_baseline,
    deterministic,
    holm,
    median_difference_interval,
    quartiles,
    rankable,
    reference_costs,
    runtimes,
    within,
)

__all__ = [
    "fixed_target_table",
    "headline",
    "instances_markdown",
    "instances_table",
    "load_runs",
    "records_markdown",
    "runs_frame",
    "summary_table",
    "targets_markdown",
    "to_latex",
    "to_markdown",
]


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
    df = runs_frame(recs)
    manifest = read_manifest(Path(directory) / MANIFEST) or {}
    # the problems' definitions: a shipped best-known value is used only for the definition it was made for
    df.attrs["scenarios"] = manifest.get("scenarios") or {}
    return df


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


def instances_table(df: pd.DataFrame, gap: float = TARGET_GAP, baseline: str | None = "slsqp") -> pd.DataFrame:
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
        # an infeasible or failed run is never within (its gap can be NaN or compare against inf)
        hit = g["ok"].to_numpy(dtype=bool) & within(g["cost"], g["scenario"].map(ref), mode == OWN, gap)
        lower, p = 0, math.nan
        if baseline is not None and method != baseline and (baseline, mode) in cost.index.droplevel([2, 3]):
            mine, base = cost.loc[(method, mode)], cost.loc[(baseline, mode)]
            shared = mine.index.intersection(base.index)
            with np.errstate(invalid="ignore"):
                d = rankable(mine.loc[shared].to_numpy(), 1e300) - rankable(base.loc[shared].to_numpy(), 1e300)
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
                "within": float(np.mean(hit)),
                "best_on": int(((winners.method == method) & (winners.constraints == mode)).sum()),
                "median_wall_time": float(np.median(g["wall_time"])),
                "lower_than_baseline": lower,
                "p_instances": p,
            }
        )
    return pd.DataFrame(rows).sort_values(["median_gap", "method"]).reset_index(drop=True)


def within_label(own, gap: float = TARGET_GAP) -> str:
    """The heading of a "within" column whose rows are problems of their own (``own`` true) or trajectories."""
    own = np.asarray(own, dtype=bool)
    if own.size and own.all():
        return f"within {RELATIVE_GAP:g} (relative)"
    if own.any():
        return f"within {gap} (nats) or {RELATIVE_GAP:g} (relative)"
    return f"within {gap}"


def instances_markdown(t: pd.DataFrame, baseline: str | None) -> str:
    """:func:`instances_table` as Markdown (without a baseline, without its two columns)."""
    vs_head = "" if baseline is None else f" lower than {baseline} on | p (over instances) |"
    lines = [
        "| method | mode | instances | runs | feasible | median gap | median of instance medians "
        f"| {within_label(t['constraints'] == OWN)} | lowest median on | time [s] |{vs_head}",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if baseline is not None else ""),
    ]
    for r in t.itertuples():
        p = "" if r.p_instances != r.p_instances else f"{r.p_instances:.2g}"
        vs = "" if r.method == baseline else str(r.lower_than_baseline)
        lines.append(
            f"| {r.method} | {r.constraints} | {r.instances} | {r.runs} | {r.feasible_rate:.0%} "
            f"| {_num(r.median_gap, 3)} | {_num(r.median_instance_gap, 3)} | {r.within:.0%} | {r.best_on} "
            f"| {r.median_wall_time:.1f} |" + ("" if baseline is None else f" {vs} | {p} |")
        )
    return "\n".join(lines) + "\n"


def summary_table(df: pd.DataFrame, baseline: str | None = "slsqp", gap: float = TARGET_GAP) -> pd.DataFrame:
    """One row per scenario x guess x method x constraint mode.

    Columns: ``runs, feasible_rate, best, median, iqr, improvement_om``
    (of the median over the initial guess), ``median_nfev``,
    ``median_wall_time``, ``gap_to_reference`` (median minus the scenario's
    best-known cost, :func:`reference_costs`), ``success_rate`` (within
    ``gap`` of it), ``vs_baseline_median_diff`` and its 95% bootstrap
    interval ``diff_lo``, ``diff_hi`` (:func:`median_difference_interval`),
    ``p_value`` (two-sided), ``test``, ``p_holm`` (Holm across the table),
    ``below_optimum`` (runs whose cost lies more than :data:`BELOW`,
    relative, under the problem's known optimum: reached through the
    feasibility tolerance), ``median_below_optimum``, and
    ``best_in_scenario`` (the lowest median of the scenario that is not
    below its optimum, and every median within :data:`TIE` of it).
    """
    refs = reference_costs(df)
    ref = refs["reference"]
    # a known optimum (COCO's, pymoo's): a feasible cost below it was reached through the feasibility tolerance
    optimum = refs["best_known"].where(refs["source"] == "optimum")
    rows = []
    for key, g in df.groupby(GROUP, sort=True):
        scen, guess, method, mode = key
        c = g["cost"].to_numpy()
        q1, med, q3 = quartiles(c)
        floor = optimum.get(scen, math.nan) - BELOW * max(1.0, abs(optimum.get(scen, 0.0)))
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
            # orders of magnitude of det P_m: a trajectory's quantity, none for a problem of its own ("own" mode)
            "improvement_om": math.nan if mode == OWN else (c0 - med) / LN10 if np.isfinite(med) else -math.inf,
            "median_nfev": float(np.median(g["nfev"])),
            "median_wall_time": float(np.median(g["wall_time"])),
            "gap_to_reference": float(med - ref[scen]) if np.isfinite(med) else math.inf,
            "success_rate": float(np.mean(g["ok"].to_numpy(dtype=bool) & within(c, ref[scen], mode == OWN, gap))),
            "below_optimum": int(np.sum(c < floor)) if floor == floor else 0,
            "median_below_optimum": bool(floor == floor and med < floor),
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
    out.attrs["baseline"] = baseline  # the tables' headings name it
    out.attrs["within"] = within_label(out["constraints"] == OWN if len(out) else [], gap)
    out["p_holm"] = holm(out["p_value"].to_numpy())
    out["best_in_scenario"] = False
    for _, g in out.groupby("scenario"):
        finite = g[np.isfinite(g["median"]) & ~g["median_below_optimum"]]  # below the optimum: flagged, not best
        if len(finite):  # the lowest median, and every median tied with it (within TIE): all best
            low = finite["median"].min()
            out.loc[finite.index[finite["median"] <= low + TIE], "best_in_scenario"] = True
    return out


# ------------------------------------------------------------------ tables
_SHOW = [
    ("scenario", "scenario", str),
    ("guess", "guess", str),
    ("method", "method", str),
    ("constraints", "mode", str),
    ("runs", "runs", lambda v: f"{v:d}"),
    ("feasible_rate", "feasible", lambda v: f"{v:.0%}"),
    ("best", "best", None),  # costs: to the scenario's separating digits (_cells)
    ("median", "median", None),
    ("iqr", "IQR", lambda v: _num(v, 3)),
    ("improvement_om", "gain [OoM]", lambda v: _num(v, 2)),
    ("median_nfev", "evals", lambda v: f"{v:.0f}"),
    ("median_wall_time", "time [s]", lambda v: f"{v:.1f}"),
    ("gap_to_reference", "median - best-known", lambda v: _num(v, 3, signed=True)),
    ("success_rate", "{within}", lambda v: f"{v:.0%}"),
    ("vs_baseline_median_diff", "vs {baseline}", lambda v: _num(v, 3, signed=True)),
    ("diff_interval", "[95%]", lambda v: v),
    ("p_holm", "p (Holm)", lambda v: "" if v != v else f"{v:.3g}"),
]


def _num(v: float, digits: int, signed: bool = False) -> str:
    """A table cell: empty for NaN, ``infeasible`` for ``+inf``, else ``digits`` decimals."""
    if v != v:
        return ""
    if math.isinf(v):
        return "infeasible" if v > 0 else "-inf"
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def _interval(lo: float, hi: float) -> str:
    def end(v: float) -> str:
        return ("+inf" if v > 0 else "-inf") if math.isinf(v) else f"{v:+.2f}"

    return "" if lo != lo else f"[{end(lo)}, {end(hi)}]"


#: a cost this far below a known optimum (relative, at least absolute) was reached through the tolerance
BELOW = 1e-9


def separating_digits(values: np.ndarray, best: np.ndarray, least: int = 4, most: int = 12) -> int:
    """Decimals that tell each ``best`` value from every other finite value (at least ``least``, at most ``most``).

    Values tied with the best (``best`` true) may print the same; a value
    that is not tied must not print as the best does.
    """
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values)
    tops, rest = values[ok & best], values[ok & ~best]
    for k in range(least, most + 1):
        shown = {f"{v:.{k}f}" for v in tops}
        if not any(f"{v:.{k}f}" in shown for v in rest):
            return k
    return most


def _cells(table: pd.DataFrame, show=None) -> tuple[list[str], list[list[str]]]:
    """The header and the rows of a summary table; a column that is empty in every row is left out.

    Costs (``best``, ``median``) are shown per scenario to as many decimals
    as tell its best medians (ties within :data:`TIE`, all marked best) from
    the others (:func:`separating_digits`), at least four.
    """
    show = _SHOW if show is None else show
    baseline = table.attrs.get("baseline", "slsqp")
    rows = []
    table = table.assign(diff_interval=[_interval(a, b) for a, b in zip(table["diff_lo"], table["diff_hi"])])
    digits = {
        scen: separating_digits(g["median"].to_numpy(), g["best_in_scenario"].to_numpy(dtype=bool))
        for scen, g in table.groupby("scenario")
    }
    for _, r in table.iterrows():
        k = digits[r["scenario"]]
        cells = [_num(r[c], k) if fmt is None else fmt(r[c]) for c, _, fmt in show]
        if r["best_in_scenario"]:
            cells[2] = f"**{cells[2]}** (best)"
        elif r.get("median_below_optimum", False):
            cells[2] = f"{cells[2]} (below the optimum: uses the tolerance)"
        rows.append(cells)
    keep = [i for i in range(len(show)) if i < 4 or any(row[i] for row in rows)]
    label = table.attrs.get("within", f"within {TARGET_GAP}")
    head = [show[i][1].format(baseline=baseline, within=label) for i in keep]
    return head, [[row[i] for i in keep] for row in rows]


def md_cell(s: str) -> str:
    """Text as one Markdown table cell: ``|`` escaped, line breaks and other control characters as spaces."""
    return "".join(" " if not ch.isprintable() else ch for ch in str(s)).replace("|", r"\|")


#: LaTeX's special characters, each as the text that prints it.
_LATEX = {
    "\\": r"\textbackslash{}",
    "_": r"\_",
    "%": r"\%",
    "&": r"\&",
    "$": r"\$",
    "#": r"\#",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
}


def tex_cell(s: str) -> str:
    """Text as one LaTeX table cell: every special character escaped, in one pass."""
    return "".join(_LATEX.get(ch, ch if ch.isprintable() else " ") for ch in str(s))


def to_markdown(table: pd.DataFrame) -> str:
    """:func:`summary_table` as Markdown (columns empty in every row left out)."""
    head, rows = _cells(table)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---:" if i > 3 else "---" for i in range(len(head))) + "|"]
    lines += ["| " + " | ".join(md_cell(x) for x in c) + " |" for c in rows]
    return "\n".join(lines) + "\n"


#: summary.tex's columns: the table a paper shows (the Markdown and the CSV keep every figure)
_TEX = (
    "scenario",
    "guess",
    "method",
    "constraints",
    "runs",
    "feasible_rate",
    "median",
    "iqr",
    "gap_to_reference",
    "success_rate",
    "median_wall_time",
)


def to_latex(table: pd.DataFrame) -> str:
    """:func:`summary_table` as a LaTeX ``tabular`` with booktabs rules (``\\usepackage{booktabs}``).

    A paper's columns (:data:`_TEX`); the best medians of a scenario in
    bold, a rule between scenarios.
    """
    esc = tex_cell
    head, rows = _cells(table, [c for c in _SHOW if c[0] in _TEX])
    head = [esc(h) for h in head]
    out = [
        r"\begin{tabular}{" + "l" * 4 + "r" * (len(head) - 4) + "}",
        r"\toprule",
        " & ".join(head) + r" \\",
        r"\midrule",
    ]
    previous = None
    for c in rows:
        if previous is not None and c[0] != previous:
            out.append(r"\midrule")
        previous = c[0]
        bold = c[2].endswith("(best)")
        c = [esc(x.replace("**", "").replace(" (best)", "")) for x in c]
        if bold:
            c[2] = r"\textbf{" + c[2] + "}"
        out.append(" & ".join(c) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(out) + "\n"


def headline(table: pd.DataFrame, baseline: str | None = "slsqp") -> list[str]:
    """Per scenario and guess: the best method, the baseline, who beats it; then a table of gains.

    Gains are the median (and best) improvement over the initial guess in
    orders of magnitude of ``det P_m``; "beats" compares medians in the same
    constraint mode, with the Holm-corrected p-value. Without a baseline
    (None) nothing is said of one; the gains table has a column per mode run.
    """
    lines = []
    global_ = [m for m in table["method"].unique() if baseline is None or not m.startswith(baseline)]
    for (scen, guess), g in table.groupby(["scenario", "guess"], sort=True):
        modes = [m for m in ("repair", "penalty", "own") if m in set(g["constraints"])]
        own = modes == ["own"]  # not a trajectory problem: values, not orders of magnitude of det P_m
        c0 = g["initial_cost"].iloc[0]
        top = g.loc[g["median"].idxmin()]
        base = g[g.method == baseline].set_index("constraints")
        beats = []
        for r in g[g.method.isin(global_)].sort_values("median").itertuples():
            if r.constraints in base.index and r.median < base.loc[r.constraints, "median"]:
                p = "" if r.p_holm != r.p_holm else f", p(Holm) = {r.p_holm:.2g}"
                beats.append(f"{r.method}/{r.constraints} ({_num(r.vs_baseline_median_diff, 3, signed=True)}{p})")
        base_txt = ", ".join(
            f"median {v:.6g} ({mode})" if own else f"{_num(v, 2)} ({mode})"
            for mode, v in base["median" if own else "improvement_om"].items()
        )
        if not np.isfinite(top["median"]):
            head = f"### {scen}, from `{guess}` (C0 = {c0:.4f})"
            lines += [head, "", "No method has a strictly feasible median.", ""]
            continue
        if baseline is None:
            verdict = ""
        elif len(base) == 0:
            verdict = f" Baseline `{baseline}`: no runs here."
        else:
            verdict = f" Baseline `{baseline}`: {base_txt}. " + (
                f"Methods with a lower median than `{baseline}` in the same mode: " + "; ".join(beats) + "."
                if beats
                else f"No method has a lower median than `{baseline}` in the same mode."
            )
        gain = (
            f"median {top['median']:.6g} (best run {top.best:.6g}), from {c0:.6g} at the start"
            if own
            else f"{_num(top.improvement_om, 2)} orders of magnitude of det P_m (best run "
            f"{_num((c0 - top.best) / LN10, 2)}) below the start"
        )
        lines += [
            f"### {scen}, from `{guess}` (C0 = {c0:.6g})",
            "",
            f"Best median: **{top.method}/{top.constraints}**, {gain}.{verdict}",
            "",
            "| method | "
            + " | ".join("median (best)" if own else f"gain, {mode}: median (best) [OoM]" for mode in modes)
            + " |",
            "|---|" + "---:|" * len(modes),
        ]
        for method, mg in g.groupby("method", sort=False):
            cells = []
            for mode in modes:
                row = mg[mg.constraints == mode]
                if len(row) and own:
                    r = row.iloc[0]
                    cells.append(f"{r['median']:.6g} ({r.best:.6g})")
                elif len(row):
                    r = row.iloc[0]
                    cells.append(f"{_num(r.improvement_om, 2)} ({_num((c0 - r.best) / LN10, 2)})")
                else:
                    cells.append("")
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def records_markdown(refs: pd.DataFrame) -> list[str]:
    """Lines of the best-known table: each scenario's best-known cost against its best run (:func:`reference_costs`)."""
    lines = ["| scenario | best-known | best run here | |", "|---|---:|---:|---|"]
    for scen, r in refs.iterrows():
        if r.best_known != r.best_known:
            note = "no known optimum or best-known value: targets relative to the best run here"
        elif getattr(r, "source", "best-known") == "optimum":
            note = f"the problem's known optimum; best run {r.best_run - r.best_known:+.4g} above it"
        elif r.record:
            note = f"**new record**: {r.best_run - r.best_known:+.4f} below the best-known"
        else:
            note = f"best run {r.best_run - r.best_known:+.4f} above the best-known"
        lines.append(f"| {scen} | {_num(r.best_known, 4)} | {_num(r.best_run, 4)} | {note} |")
    return lines


def targets_markdown(t: pd.DataFrame, keys: list[str]) -> str:
    """:func:`fixed_target_table` as Markdown: aRT and successes per target."""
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
