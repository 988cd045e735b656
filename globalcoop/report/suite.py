"""Aggregates over a benchmark suite, as COCO draws them: precision targets, runtime ECDFs by dimension and function
group, and paired tests between counterparts (a wrapped library against the library called directly).

A run's *precision* is its final cost minus its problem's reference
(:func:`~globalcoop.report.stats.reference_costs`: the known optimum
``f_opt`` of a bbob function, else the best run here). Targets are
precisions ``10^k``, COCO's, and a run reaches one at the evaluation its
``history`` first records a cost within it.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import warnings

import numpy as np
import pandas as pd
from scipy import stats

from ..optimize.ecosystem import coco_id_parts
from .stats import holm, reference_costs, runtimes

__all__ = [
    "BBOB_GROUPS",
    "BEST_2009",
    "ECDF_PRECISIONS",
    "FINAL_PRECISION",
    "best_2009_rows",
    "best_2009_runtimes",
    "coco_columns",
    "counterparts_markdown",
    "counterparts_table",
    "run_shares",
    "suite_markdown",
    "suite_table",
]

#: COCO's 51 targets of a runtime ECDF: precisions 10^2 to 10^-8, five a decade.
ECDF_PRECISIONS = tuple(10.0 ** (2 - k / 5) for k in range(51))

#: The precision below which two runs count as equal (COCO's final target).
FINAL_PRECISION = 1e-8

#: bbob's five function groups (Hansen et al. 2009), by function number.
BBOB_GROUPS = {
    **dict.fromkeys(range(1, 6), "1 separable"),
    **dict.fromkeys(range(6, 10), "2 moderate"),
    **dict.fromkeys(range(10, 15), "3 ill-conditioned"),
    **dict.fromkeys(range(15, 20), "4 multimodal, global structure"),
    **dict.fromkeys(range(20, 25), "5 multimodal, weak structure"),
}


def coco_columns(df: pd.DataFrame) -> pd.DataFrame:
    """The runs of COCO problems only, with ``suite``, ``function``, ``instance``, ``dimension`` and ``group``.

    ``group`` is bbob's function group; for other suites, the suite's name.
    """
    parts = {}
    for name in df["scenario"].unique():
        if name.startswith("coco:"):
            try:
                parts[name] = coco_id_parts(name[len("coco:") :])
            except ValueError:  # not an id (a registered name that happens to start so): reported one by one
                continue
    out = df[df["scenario"].isin(parts)].copy()
    cols = pd.DataFrame(
        [parts[n] for n in out["scenario"]], index=out.index, columns=["suite", "function", "instance", "dimension"]
    )
    out[cols.columns] = cols
    out["group"] = [BBOB_GROUPS[f] if s == "bbob" else s for s, f in zip(out["suite"], out["function"], strict=True)]
    return out


def _precision(df: pd.DataFrame, ref: pd.Series) -> np.ndarray:
    """Final precision of each run, at least :data:`FINAL_PRECISION`; ``inf`` for a failed or infeasible run."""
    p = df["cost"].to_numpy(dtype=float) - df["scenario"].map(ref).to_numpy(dtype=float)
    return np.where(np.isfinite(p), np.maximum(p, FINAL_PRECISION), np.inf)


def run_shares(df: pd.DataFrame, fraction: float = 0.1, ref: pd.Series | None = None) -> pd.DataFrame:
    """The runs of COCO problems (:func:`coco_columns`), each with the share of the 51 targets it reached.

    Adds ``solved`` (share of :data:`ECDF_PRECISIONS` reached within the
    run's budget), ``solved_early`` (within ``fraction`` of it) and
    ``log10_precision`` (of the final precision). :func:`suite_table` is
    their mean per group; pairing two methods' rows by problem and seed
    gives a paired comparison of the same quantity.
    """
    coco = coco_columns(df)
    if coco.empty:
        return coco
    ref = reference_costs(df)["reference"] if ref is None else ref
    hits = runtimes(coco, ref, ECDF_PRECISIONS)
    budget = pd.to_numeric(coco["budget"]).to_numpy(dtype=float)[:, None]
    return coco.assign(
        solved=(hits <= budget).mean(axis=1),
        solved_early=(hits <= fraction * budget).mean(axis=1),
        log10_precision=np.log10(_precision(coco, ref)),
    )


def suite_table(df: pd.DataFrame, fraction: float = 0.1, ref: pd.Series | None = None) -> pd.DataFrame:
    """Per suite, dimension, function group and method: how many (run, target) pairs were reached.

    Columns ``problems``, ``runs``, ``solved`` (share of the pairs of a run and
    one of the 51 :data:`ECDF_PRECISIONS` reached within the run's budget,
    the end of COCO's runtime ECDF), ``solved_early`` (within ``fraction`` of
    it) and ``median_log10_precision`` (of the final precisions). A group
    ``"all"`` aggregates a dimension's groups where it has several. ``ref``:
    the problems' references (:func:`reference_costs`), if computed already.
    """
    coco = run_shares(df, fraction, ref)
    if coco.empty:
        return pd.DataFrame()
    rows = []
    several = coco.groupby(["suite", "dimension"])["group"].nunique() > 1  # "all" only where it sums groups up
    for whole in (False, True):
        keys = ["suite", "dimension", "method"] if whole else ["suite", "dimension", "group", "method"]
        for key, g in coco.groupby(keys, sort=True):
            if whole and not several[key[:2]]:
                continue
            row = dict(zip(keys, key, strict=True))
            if whole:
                row["group"] = "all"
            row |= {
                "problems": int(g["scenario"].nunique()),
                "runs": len(g),
                "solved": float(g["solved"].mean()),
                "solved_early": float(g["solved_early"].mean()),
                "median_log10_precision": float(np.median(g["log10_precision"])),
            }
            rows.append(row)
    out = pd.DataFrame(rows)
    return out.sort_values(
        ["suite", "dimension", "group", "solved", "method"], ascending=[True, True, True, False, True]
    ).reset_index(drop=True)


#: The name of COCO's reference row and line: the best-2009 virtual best of bbob (``cocopp.bestalg``).
BEST_2009 = "COCO best 2009"


@functools.cache
def _best_2009(dims: tuple[int, ...]) -> pd.DataFrame | None:
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")  # cocopp looks for its online archive on import, and says it failed
            from cocopp import bestalg

            data = bestalg.load_reference_algorithm("refalgs/best2009-bbob.tar.gz")
    except (ImportError, OSError, ValueError):  # cocopp is an optional extra (globalcoop[coco])
        return None
    rows = []
    for d in dims:
        for f in range(1, 25):
            entry = data.get((d, f))
            if entry is None:
                continue
            evals, _, _ = entry.detEvals(list(ECDF_PRECISIONS))
            for p, e in zip(ECDF_PRECISIONS, evals, strict=True):
                art = float(np.asarray(e, dtype=float).ravel()[0])
                rows.append((f, d, BBOB_GROUPS[f], p, art if np.isfinite(art) else math.inf))
    return pd.DataFrame(rows, columns=["function", "dimension", "group", "precision", "art"]) if rows else None


def best_2009_runtimes(dims) -> pd.DataFrame | None:
    """COCO's best-2009 virtual best on ``bbob``: its aRT to each of the 51 targets, per function and dimension.

    From the reference data that ships inside cocopp (``cocopp.bestalg``,
    ``refalgs/best2009-bbob.tar.gz``; no download): for each function,
    dimension and target, the average runtime (evaluations) of the best of
    the 31 algorithms of BBOB 2009 on it, chosen after the fact. COCO draws
    its reference ECDF from these aRTs, one (function, target) pair each.

    Parameters
    ----------
    dims : iterable of int
        Dimensions (COCO's reference has 2, 3, 5, 10, 20 and 40).

    Returns
    -------
    DataFrame or None
        Columns ``function``, ``dimension``, ``group``, ``precision`` and
        ``art`` (``inf`` where no algorithm reached the target); None
        without cocopp (the optional extra ``globalcoop[coco]``) or data for
        those dimensions.
    """
    return _best_2009(tuple(sorted({int(d) for d in dims})))


def best_2009_rows(
    art: pd.DataFrame, budgets: dict[int, float], fraction: float = 0.1, functions: dict[int, set[int]] | None = None
) -> pd.DataFrame:
    """:func:`suite_table` rows of the best-2009 reference: share of (function, target) pairs with aRT within a budget.

    ``budgets`` maps a dimension to the study's budget there (evaluations);
    ``solved`` is the share within it, ``solved_early`` within ``fraction``
    of it; ``runs`` is 0 (no run here) and ``problems`` the functions.
    ``functions`` (dimension -> bbob function numbers): only those, as the
    study ran them (default: all 24). As in :func:`suite_table`, a group
    ``"all"`` only where a dimension has several groups.
    """
    rows = []
    art = art[art.dimension.isin(budgets)]
    if functions is not None:
        art = art[[f in functions.get(d, ()) for f, d in zip(art.function, art.dimension, strict=True)]]
    several = art.groupby("dimension")["group"].nunique() > 1
    for whole in (False, True):
        keys = ["dimension"] if whole else ["dimension", "group"]
        for key, g in art.groupby(keys, sort=True):
            key = key if isinstance(key, tuple) else (key,)
            if whole and not several[key[0]]:
                continue
            budget = budgets[int(key[0])]
            rows.append(
                {
                    "suite": "bbob",
                    "dimension": int(key[0]),
                    "group": "all" if whole else key[1],
                    "method": BEST_2009,
                    "problems": int(g.function.nunique()),
                    "runs": 0,
                    "solved": float((g.art <= budget).mean()),
                    "solved_early": float((g.art <= fraction * budget).mean()),
                    "median_log10_precision": math.nan,
                }
            )
    return pd.DataFrame(rows)


def suite_markdown(t: pd.DataFrame, fraction: float = 0.1) -> str:
    """:func:`suite_table` as Markdown: per dimension, methods by their share of (run, target) pairs reached."""
    lines = []
    for (suite, dim), g in t.groupby(["suite", "dimension"], sort=True):
        groups = [x for x in dict.fromkeys(g["group"]) if x != "all"]
        total = "all" if (g.group == "all").any() else groups[0]
        groups += ["all"] if total == "all" else []
        methods = g[g.group == total].sort_values("solved", ascending=False)["method"].tolist()
        if BEST_2009 in methods:  # the reference first, whatever its share
            methods = [BEST_2009] + [m for m in methods if m != BEST_2009]
        lines += [
            f"**{suite}, {dim}-D**: share of (run, target) pairs reached at the end of the budget "
            f"(in brackets: by {fraction:g} of it)"
            + (
                f"; *{BEST_2009}*: COCO's virtual best of 31 algorithms (its aRT to each function's targets, "
                "from `cocopp.bestalg`), the field's ceiling, not a run here"
                if BEST_2009 in methods
                else ""
            ),
            "",
            "| method | " + " | ".join(groups) + " |",
            "|---|" + "---:|" * len(groups),
        ]
        for m in methods:
            cells = []
            for grp in groups:
                r = g[(g.group == grp) & (g.method == m)]
                cells.append(f"{r.solved.iloc[0]:.0%} ({r.solved_early.iloc[0]:.0%})" if len(r) else "")
            lines.append((f"| *{m}* | " if m == BEST_2009 else f"| {m} | ") + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def counterparts_table(
    df: pd.DataFrame, pairs: dict[str, str], alpha: float = 0.05, ref: pd.Series | None = None
) -> pd.DataFrame:
    """Each method against its counterpart, per suite and function group: a paired test on final precision.

    Runs are paired by problem and seed. Columns ``pairs``, ``lower``,
    ``higher``, ``ties`` (the method's final precision below, above or equal
    to the counterpart's, equal meaning both within
    :data:`FINAL_PRECISION` or the same), the two ``median_log10_precision``,
    ``p_value`` (two-sided Wilcoxon signed-rank on the differences of
    ``log10`` precision, ties dropped; 1 where every pair ties), ``p_holm``
    (Holm across the table) and ``verdict`` ("indistinguishable" where
    ``p_holm >= alpha``, else which is better). Problems that are not COCO's
    form one group ``"other"``. ``ref``: as in :func:`suite_table`.
    """
    ref = reference_costs(df)["reference"] if ref is None else ref
    coco = coco_columns(df)
    other = df[~df.index.isin(coco.index)].assign(suite="other", group="other")
    frame = pd.concat([coco, other])
    frame = frame.assign(log10_precision=np.log10(_precision(frame, ref)))
    rows = []
    for method, counterpart in pairs.items():
        a = frame[frame.method == method].set_index(["scenario", "seed"])
        b = frame[frame.method == counterpart].set_index(["scenario", "seed"])
        shared = a.index.intersection(b.index)
        if not len(shared):
            continue
        a, b = a.loc[shared], b.loc[shared]
        for (suite, group), idx in a.groupby(["suite", "group"], sort=True).groups.items():
            x = a.loc[idx, "log10_precision"].to_numpy()
            y = b.loc[idx, "log10_precision"].to_numpy()
            big = 300.0  # an infeasible or failed run ranks last
            d = np.where(np.isfinite(x), x, big) - np.where(np.isfinite(y), y, big)
            d = np.where(np.abs(d) < 1e-12, 0.0, d)
            p = 1.0 if np.all(d == 0) else float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
            rows.append(
                {
                    "method": method,
                    "counterpart": counterpart,
                    "suite": suite,
                    "group": group,
                    "pairs": len(d),
                    "lower": int((d < 0).sum()),
                    "higher": int((d > 0).sum()),
                    "ties": int((d == 0).sum()),
                    "median_log10_precision": float(np.median(x)),
                    "counterpart_median_log10_precision": float(np.median(y)),
                    "p_value": p,
                }
            )
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    out["p_holm"] = holm(out["p_value"].to_numpy())
    out["verdict"] = [
        "indistinguishable" if r.p_holm >= alpha else ("method better" if r.lower > r.higher else "counterpart better")
        for r in out.itertuples()
    ]
    return out


def counterparts_markdown(t: pd.DataFrame) -> str:
    """:func:`counterparts_table` as Markdown."""
    lines = [
        "| method | counterpart | suite | group | pairs | lower / higher / ties | median log10 precision "
        "(method, counterpart) | p (Holm) | verdict |",
        "|---|---|---|---|---:|---:|---:|---:|---|",
    ]
    for r in t.itertuples():
        lines.append(
            f"| {r.method} | {r.counterpart} | {r.suite} | {r.group} | {r.pairs} | {r.lower} / {r.higher} / {r.ties} "
            f"| {_log(r.median_log10_precision)}, {_log(r.counterpart_median_log10_precision)} | {r.p_holm:.3g} "
            f"| {r.verdict} |"
        )
    return "\n".join(lines) + "\n"


def _log(v: float) -> str:
    return "failed" if math.isinf(v) else f"{v:.2f}"
