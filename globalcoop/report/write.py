"""``globalcoop report DIR``: every table and picture of a run directory, written into it."""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd

from .._io import atomic_write, file_part, remove_stale_temporaries
from ..errors import GlobalcoopError
from ..experiment.spec import OWN
from ..experiment.store import MANIFEST, RUNS_FILE, directory_scenarios, read_manifest
from ..scenario import get_scenario
from .plots import plot_convergence, plot_ecdf, plot_suite_ecdf, plot_trajectories
from .stats import RELATIVE_GAP, TARGET_GAP, TIE, reference_costs
from .suite import (
    ECDF_PRECISIONS,
    FINAL_PRECISION,
    best_2009_rows,
    best_2009_runtimes,
    coco_columns,
    counterparts_markdown,
    counterparts_table,
    suite_markdown,
    suite_table,
)
from .tables import (
    fixed_target_table,
    headline,
    instances_markdown,
    instances_table,
    load_runs,
    records_markdown,
    summary_table,
    targets_markdown,
    to_latex,
    to_markdown,
)

__all__ = ["file_part", "write_report"]


def write_report(directory: str | Path, baseline: str | None = None) -> list[Path]:
    """Write every table and picture of ``directory``'s runs into it; returns the paths written.

    ``baseline`` is the method the others are compared with; by default the
    experiment's ``baseline``, else ``slsqp`` (the fmincon counterpart)
    where the directory has runs of it, else none (the report then compares
    no method with a baseline and says nothing of one). A baseline named
    explicitly must have runs in the directory.

    Runs on COCO problems are summarised by suite, dimension and function
    group (:mod:`globalcoop.report.suite`) rather than problem by problem,
    and the experiment's ``counterparts`` are tested pair by pair.
    """
    import matplotlib

    matplotlib.use("Agg")

    directory = Path(directory)
    df = load_runs(directory)
    remove_stale_temporaries(directory)  # of a report or validation killed half-way
    manifest = read_manifest(directory / MANIFEST) or {}
    explicit = baseline is not None
    if not explicit and manifest.get("baseline"):
        baseline = manifest["baseline"]  # the experiment file's: with no runs of it yet, the report has none
        if baseline not in set(df["method"]):
            warnings.warn(f"the experiment's baseline {baseline!r} has no runs in {directory / RUNS_FILE} yet: "
                          "no baseline in this report", stacklevel=2)  # fmt: skip
            baseline = None
    elif not explicit:
        baseline = "slsqp" if "slsqp" in set(df["method"]) else None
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
    coco = coco_columns(df)
    one_by_one = df[~df.index.isin(coco.index)]  # problems reported one by one; COCO's by suite below
    atomic_write(
        directory / "instances.csv",
        instances_table(df, baseline=baseline).to_csv(index=False, float_format="%.17g"),
    )
    written.append(directory / "instances.csv")
    if len(one_by_one):
        per_group = fixed_target_table(one_by_one)
        overall = fixed_target_table(one_by_one, by=["method", "constraints"])
        targets_csv = directory / "targets.csv"
        atomic_write(targets_csv, pd.concat([per_group, overall.assign(scenario="all", guess="all")]).to_csv(
            index=False, float_format="%.17g"))  # fmt: skip
        written.append(targets_csv)
    pics = []
    defined = directory_scenarios(directory)
    for scen in sorted(one_by_one["scenario"].unique()):
        ref = float(refs.loc[scen, "reference"]) if scen in refs.index else None
        pics.append(plot_convergence(df, scen, directory / f"convergence_{file_part(scen)}.png", ref=ref))
        if set(df.loc[df.scenario == scen, "constraints"]) == {OWN}:
            continue  # not a trajectory problem: no paths to draw
        try:
            sc = defined[scen] if scen in defined else get_scenario(scen)
        except GlobalcoopError:  # no definition in the manifest and no registered name: nothing to draw
            continue
        pics.append(plot_trajectories(df, sc, directory / f"trajectories_{file_part(scen)}.png"))
    if len(one_by_one):
        pics.append(plot_ecdf(one_by_one, directory / "ecdf.png"))
    suite_md: list[str] = []
    if len(coco):
        suite = suite_table(df, ref=refs["reference"])
        on_bbob = coco[coco.suite == "bbob"]
        budgets = pd.to_numeric(on_bbob["budget"]).groupby(on_bbob["dimension"]).max().to_dict()
        best = best_2009_runtimes(budgets) if budgets else None
        if best is not None:  # COCO's ceiling beside the methods
            ran = on_bbob.groupby("dimension")["function"].agg(set).to_dict()
            suite = pd.concat([suite, best_2009_rows(best, budgets, functions=ran)], ignore_index=True)
        atomic_write(directory / "suite.csv", suite.to_csv(index=False, float_format="%.17g"))
        written.append(directory / "suite.csv")
        pics.append(plot_suite_ecdf(df, directory / "ecdf_suite.png", ref=refs["reference"], best=best))
        sources = sorted(set(refs.loc[coco["scenario"].unique(), "source"]))
        suite_md = [
            "## Suites",
            "",
            f"{coco['scenario'].nunique()} COCO problems, reported by suite, dimension and function group (each "
            "problem's runs are in `summary.csv`). A run reaches a target when its best strictly feasible cost "
            f"is within a precision 10^k of the problem's reference, for COCO's 51 targets 10^2 to 10^-8 "
            f"({len(ECDF_PRECISIONS)} a run); the reference is "
            + " or ".join(
                {
                    "optimum": "the function's optimum f_opt (bbob)",
                    "best run": "the best run here (no known optimum: bbob-constrained)",
                    "best-known": "the shipped best-known value",
                }[x]
                for x in sources
            )
            + ". Picture: `ecdf_suite.png`, the same shares against evaluations / dimension, per group and "
            "dimension (in place of a convergence picture a problem).",
            "",
            suite_markdown(suite),
        ]
    subsets = manifest.get("subsets") or {}
    if subsets:
        total = df["scenario"].nunique()
        suite_md += [
            "Methods run on part of the problems only (the experiment's `subsets`): "
            + "; ".join(f"`{m}` on {len(p)} of {total}" for m, p in subsets.items())
            + ". Their shares above are over those problems alone.",
            "",
        ]
    pairs = manifest.get("counterparts") or {}
    if pairs:
        cp = counterparts_table(df, pairs, ref=refs["reference"])
        atomic_write(directory / "counterparts.csv", cp.to_csv(index=False, float_format="%.17g"))
        written.append(directory / "counterparts.csv")
        suite_md += [
            "## Counterparts",
            "",
            "Each method against its counterpart (the experiment's `counterparts`), on the runs they share, "
            "paired by problem and seed: a run's final precision is its cost minus the problem's reference, at "
            f"least {FINAL_PRECISION:g}; 'lower' counts the pairs where the method ends closer to the reference. "
            "p: two-sided Wilcoxon signed-rank test on the differences of log10 precision (ties dropped; 1 where "
            "all tie), Holm-corrected across the table; 'indistinguishable' where the corrected p is at least 0.05.",
            "",
            counterparts_markdown(cp) if len(cp) else "No runs shared by a method and its counterpart.\n",
        ]
    written += pics
    failed = df[~df["ok"]]
    # the unit of a cost difference, in the problems' own words: nats only where every problem is a trajectory's
    own = df["constraints"] == OWN
    unit = ("nats" if not own.any() else "the cost's own units" if own.all()
            else "nats for trajectory problems, the cost's own units for the others")  # fmt: skip
    within_words = ([] if own.all() else [f"within {TARGET_GAP} nats of a trajectory problem's best-known cost"]) + (
        [] if not own.any() else [f"within a relative precision of {RELATIVE_GAP:g} (f - reference <= "
                                  f"{RELATIVE_GAP:g} max(1, |reference|)) of another problem's reference"])  # fmt: skip
    shown = table[~table["scenario"].isin(set(coco["scenario"]))]
    md = [f"# Report: {directory.name}", "", "## Headline", ""]
    md += headline(shown, baseline) if len(shown) else ["Every problem is a COCO problem: see Suites.", ""]
    md += [
        f"{len(df)} runs; {len(failed)} failed or infeasible"
        + (
            f" ({', '.join(sorted({f'{r.method}/{r.constraints}' for r in failed.itertuples()}))})"
            if len(failed)
            else ""
        )
        + (
            ". No baseline: no method is compared with another by a test (name one with --baseline)."
            if baseline is None
            else f". Baseline: `{baseline}`"
            + (" (SLSQP from the initial guess, exact gradients)" if baseline == "slsqp" else "")
            + ". p-values: two-sided Wilcoxon signed-rank paired by seed (Mann-Whitney U when unpaired), "
            f"Holm-corrected across the table, differences within {TIE:g} ({unit}) counting as ties; none where both "
            "methods ignore their seeds (deterministic: the difference is exact). '[95%]': percentile bootstrap "
            f"interval of the median difference, resampling seeds. With {int(table['runs'].max())} seeds per cell "
            f"the smallest attainable Wilcoxon p is {2 / 2 ** int(table['runs'].max()):.4g}, before the correction "
            f"over {int(table['p_value'].notna().sum())} comparisons."
        )
        + feasibility_rules(df)
        + (
            " 'within': share of strictly feasible runs ending " + " or ".join(within_words)
            + " (its known optimum, the shipped value of `gc.best_known`, or the best run here where there is neither)."
            if len(one_by_one)
            else ""
        ),
        "",
    ]
    if len(one_by_one):
        md += [
            "## Best-known costs",
            "",
            *records_markdown(refs.loc[sorted(one_by_one["scenario"].unique())]),
            "",
            "## Over all scenarios",
            "",
            f"Per method and mode, every run of every scenario and guess: gaps ({unit}) to each scenario's best-known "
            "cost (infeasible runs count as infinite gaps); 'lowest median on': the scenario-guess pairs where its "
            "median is the lowest (ties count for each)"
            + (
                "."
                if baseline is None
                else f"; against `{baseline}`, paired by instance, the instances where its median cost is lower and "
                "a two-sided Wilcoxon p over the instances' median costs (uncorrected; the smallest attainable with k "
                "instances is 2 / 2^k)."
            ),
            "",
            instances_markdown(instances_table(df, baseline=baseline), baseline),  # as instances.csv: every problem
            "## Summary",
            "",
            to_markdown(shown),
            "## Fixed targets",
            "",
            "Expected running time (aRT, COCO's definition: evaluations of all runs, each up to its success or in "
            f"full, over the number of successes) to reach best-known + delta ({unit}), with successes/runs. "
            "Over all scenarios and guesses:",
            "",
            targets_markdown(overall, ["method", "constraints"]),
            "Per scenario and guess: `targets.csv`.",
            "",
        ]
    md += suite_md
    md += [
        "## Pictures",
        "",
    ]
    md += [f"![{p.stem}]({p.name})" for p in pics]
    md += [
        "",
        "Convergence: the median over seeds of the best strictly feasible value found against evaluations (left) "
        "and wall time (right); the shaded band spans the quartiles over seeds. ECDF: the share of (run, target) "
        "pairs reached against evaluations, targets the reference + each delta."
        + (" Suite ECDF: as the tables of Suites, against evaluations / dimension." if suite_md else ""),
    ]
    atomic_write(directory / "report.md", "\n".join(md) + "\n")
    written.append(directory / "report.md")
    return written


#: The strict-feasibility rule of a record without its own ``tolerance_rule``: the trajectory model's, and
#: before each kind of problem had its own rule, every problem's.
_MODEL_RULE = "G <= 1e-8, |H| <= 1e-4 (the trajectory model's rule: own units, goals in m)"
_OLD_RULE = "G <= 1e-8, |H| <= 1e-4 (every problem's rule when the run was recorded)"


def _unstated_rule(rec: pd.Series) -> str:
    """The rule a record made before records stated theirs was held to.

    Until then every problem was held to the trajectory model's tolerances; a
    record without violations had no constraints, and a catalogue name (one
    with a ``kind:`` prefix) is not a trajectory.
    """
    violations = rec.get("violations")
    if not isinstance(violations, dict) or not violations:
        return "no constraints"
    return _OLD_RULE if ":" in str(rec.get("scenario", "")) else _MODEL_RULE


def feasibility_rules(df: pd.DataFrame) -> str:
    """The report's sentence on strict feasibility: each rule in force and the problems it held for."""
    rules = df["tolerance_rule"] if "tolerance_rule" in df else pd.Series(None, index=df.index, dtype=object)
    rules = rules.where(rules.notna(), df.apply(_unstated_rule, axis=1) if len(df) else rules)
    parts = []
    for rule, names in df.groupby(rules.to_numpy())["scenario"]:
        names = sorted(set(names))
        if rule == "no constraints":
            continue
        shown = ", ".join(f"`{n}`" for n in names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        parts.append(f"{rule} on {shown}")
    return (" Strictly feasible: " + "; ".join(parts) + ".") if parts else ""
