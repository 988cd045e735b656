"""``globalcoop report DIR``: every table and picture of a run directory, written into it."""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd

from .._io import atomic_write, file_part, remove_stale_temporaries
from ..errors import GlobalcoopError
from ..experiment.spec import OWN
from ..experiment.store import MANIFEST, RUNS_FILE, directory_scenarios, read_manifest
from ..robots.scenario import get_scenario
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
    report = _Report(directory, df, manifest, _baseline(directory, df, manifest, baseline))
    report.tables()
    report.pictures()
    suite_md = report.suites() + report.subsets() + report.counterparts()
    md = [*report.headline(), *report.scenarios(), *suite_md, *report.pictures_section(bool(suite_md))]
    atomic_write(directory / "report.md", "\n".join(md) + "\n")
    report.written += [*report.pics, directory / "report.md"]
    return report.written


def _baseline(directory: Path, df: pd.DataFrame, manifest: dict, baseline: str | None) -> str | None:
    """The method the report compares with: given (it must have runs), the experiment's, else ``slsqp`` if run."""
    methods = set(df["method"])
    if baseline is not None:
        if baseline not in methods:
            raise GlobalcoopError(
                f"--baseline: no runs of method {baseline!r} in {directory / RUNS_FILE} "
                f"(methods there: {', '.join(sorted(methods))})"
            )
        return baseline
    if manifest.get("baseline"):
        if manifest["baseline"] in methods:
            return manifest["baseline"]
        # the experiment file's, with no runs of it yet: the report has none
        warnings.warn(
            f"the experiment's baseline {manifest['baseline']!r} has no runs in {directory / RUNS_FILE} "
            "yet: no baseline in this report",
            stacklevel=3,
        )
        return None
    return "slsqp" if "slsqp" in methods else None


# ---------------------------------------------------------------------------- the report's prose
_SUITES = (
    "{problems} COCO problems, reported by suite, dimension and function group (each problem's runs are in "
    "`summary.csv`). A run reaches a target when its best strictly feasible cost is within a precision 10^k of the "
    "problem's reference, for COCO's 51 targets 10^2 to 10^-8 ({per_run} a run); the reference is {reference}. "
    "Picture: `ecdf_suite.png`, the same shares against evaluations / dimension, per group and dimension (in place "
    "of a convergence picture a problem)."
)
_REFERENCES = {
    "optimum": "the function's optimum f_opt (bbob)",
    "best run": "the best run here (no known optimum: bbob-constrained)",
    "best-known": "the shipped best-known value",
}
_SUBSETS = (
    "Methods run on part of the problems only (the experiment's `subsets`): {which}. Their shares above are over "
    "those problems alone."
)
_COUNTERPARTS = (
    "Each method against its counterpart (the experiment's `counterparts`), on the runs they share, paired by "
    "problem and seed: a run's final precision is its cost minus the problem's reference, at least {floor:g}; "
    "'lower' counts the pairs where the method ends closer to the reference. p: two-sided Wilcoxon signed-rank test "
    "on the differences of log10 precision (ties dropped; 1 where all tie), Holm-corrected across the table; "
    "'indistinguishable' where the corrected p is at least 0.05."
)
_NO_BASELINE = ". No baseline: no method is compared with another by a test (name one with --baseline)."
_BASELINE = (
    ". Baseline: `{baseline}`{what}. p-values: two-sided Wilcoxon signed-rank paired by seed (Mann-Whitney U when "
    "unpaired), Holm-corrected across the table, differences within {tie:g} ({unit}) counting as ties; none where "
    "both methods ignore their seeds (deterministic: the difference is exact). '[95%]': percentile bootstrap interval "
    "of the median difference, resampling seeds. With {seeds} seeds per cell the smallest attainable Wilcoxon p is "
    "{p_min:.4g}, before the correction over {tests} comparisons."
)
_WITHIN = (
    " 'within': share of strictly feasible runs ending {within} (its known optimum, the shipped value of "
    "`gc.best_known`, or the best run here where there is neither)."
)
_OVERALL = (
    "Per method and mode, every run of every scenario and guess: gaps ({unit}) to each scenario's best-known cost "
    "(infeasible runs count as infinite gaps); 'lowest median on': the scenario-guess pairs where its median is the "
    "lowest (ties count for each){paired}"
)
_PAIRED = (
    "; against `{baseline}`, paired by instance, the instances where its median cost is lower and a two-sided "
    "Wilcoxon p over the instances' median costs (uncorrected; the smallest attainable with k instances is 2 / 2^k)."
)
_TARGETS = (
    "Expected running time (aRT, COCO's definition: evaluations of all runs, each up to its success or in full, over "
    "the number of successes) to reach best-known + delta ({unit}), with successes/runs. Over all scenarios and "
    "guesses:"
)
_PICTURES = (
    "Convergence: the median over seeds of the best strictly feasible value found against evaluations (left) and "
    "wall time (right); the shaded band spans the quartiles over seeds. ECDF: the share of (run, target) pairs "
    "reached against evaluations, targets the reference + each delta.{suite}"
)


class _Report:
    """One report being written: its runs, the tables and pictures written so far, and each section's lines."""

    def __init__(self, directory: Path, df: pd.DataFrame, manifest: dict, baseline: str | None) -> None:
        self.directory, self.df, self.manifest, self.baseline = directory, df, manifest, baseline
        self.table = summary_table(df, baseline=baseline)
        self.refs = reference_costs(df)
        self.coco = coco_columns(df)
        self.one_by_one = df[~df.index.isin(self.coco.index)]  # problems reported one by one; COCO's by suite
        self.shown = self.table[~self.table["scenario"].isin(set(self.coco["scenario"]))]
        self.written: list[Path] = []
        self.pics: list[Path] = []
        self.suite = None
        # the unit of a cost difference, in the problems' own words: nats only where every problem is a trajectory's
        own = df["constraints"] == OWN
        self.own_all, self.own_any = bool(own.all()), bool(own.any())
        self.unit = (
            "nats"
            if not self.own_any
            else "the cost's own units"
            if self.own_all
            else "nats for trajectory problems, the cost's own units for the others"
        )

    def _csv(self, name: str, frame: pd.DataFrame) -> None:
        atomic_write(self.directory / name, frame.to_csv(index=False, float_format="%.17g"))
        self.written.append(self.directory / name)

    def tables(self) -> None:
        d = self.directory
        self._csv("summary.csv", self.table)
        atomic_write(d / "summary.md", to_markdown(self.table))
        atomic_write(d / "summary.tex", to_latex(self.table))
        self.written += [d / "summary.md", d / "summary.tex"]
        self._csv("instances.csv", instances_table(self.df, baseline=self.baseline))
        if len(self.one_by_one):
            per_group = fixed_target_table(self.one_by_one)
            self.overall = fixed_target_table(self.one_by_one, by=["method", "constraints"])
            self._csv("targets.csv", pd.concat([per_group, self.overall.assign(scenario="all", guess="all")]))

    def pictures(self) -> None:
        df, d = self.df, self.directory
        defined = directory_scenarios(d)
        for scen in sorted(self.one_by_one["scenario"].unique()):
            ref = float(self.refs.loc[scen, "reference"]) if scen in self.refs.index else None
            self.pics.append(plot_convergence(df, scen, d / f"convergence_{file_part(scen)}.png", ref=ref))
            if set(df.loc[df.scenario == scen, "constraints"]) == {OWN}:
                continue  # not a trajectory problem: no paths to draw
            try:
                sc = defined[scen] if scen in defined else get_scenario(scen)
            except GlobalcoopError:  # no definition in the manifest and no registered name: nothing to draw
                continue
            self.pics.append(plot_trajectories(df, sc, d / f"trajectories_{file_part(scen)}.png"))
        if len(self.one_by_one):
            self.pics.append(plot_ecdf(self.one_by_one, d / "ecdf.png"))

    def suites(self) -> list[str]:
        """COCO's problems by suite, dimension and group, beside COCO's best-2009 where the suite is bbob."""
        coco, refs = self.coco, self.refs
        if not len(coco):
            return []
        suite = suite_table(self.df, ref=refs["reference"])
        on_bbob = coco[coco.suite == "bbob"]
        budgets = pd.to_numeric(on_bbob["budget"]).groupby(on_bbob["dimension"]).max().to_dict()
        best = best_2009_runtimes(budgets) if budgets else None
        if best is not None:  # COCO's ceiling beside the methods
            ran = on_bbob.groupby("dimension")["function"].agg(set).to_dict()
            suite = pd.concat([suite, best_2009_rows(best, budgets, functions=ran)], ignore_index=True)
        self._csv("suite.csv", suite)
        self.pics.append(plot_suite_ecdf(self.df, self.directory / "ecdf_suite.png", ref=refs["reference"], best=best))
        sources = sorted(set(refs.loc[coco["scenario"].unique(), "source"]))
        text = _SUITES.format(
            problems=coco["scenario"].nunique(),
            per_run=len(ECDF_PRECISIONS),
            reference=" or ".join(_REFERENCES[x] for x in sources),
        )
        return ["## Suites", "", text, "", suite_markdown(suite)]

    def subsets(self) -> list[str]:
        subsets = self.manifest.get("subsets") or {}
        if not subsets:
            return []
        total = self.df["scenario"].nunique()
        which = "; ".join(f"`{m}` on {len(p)} of {total}" for m, p in subsets.items())
        return [_SUBSETS.format(which=which), ""]

    def counterparts(self) -> list[str]:
        pairs = self.manifest.get("counterparts") or {}
        if not pairs:
            return []
        cp = counterparts_table(self.df, pairs, ref=self.refs["reference"])
        self._csv("counterparts.csv", cp)
        body = counterparts_markdown(cp) if len(cp) else "No runs shared by a method and its counterpart.\n"
        return ["## Counterparts", "", _COUNTERPARTS.format(floor=FINAL_PRECISION), "", body]

    def headline(self) -> list[str]:
        df, table, baseline = self.df, self.table, self.baseline
        failed = df[~df["ok"]]
        md = [f"# Report: {self.directory.name}", "", "## Headline", ""]
        everything_coco = ["Every problem is a COCO problem: see Suites.", ""]
        md += headline(self.shown, baseline) if len(self.shown) else everything_coco
        which = (
            f" ({', '.join(sorted({f'{r.method}/{r.constraints}' for r in failed.itertuples()}))})"
            if len(failed)
            else ""
        )
        if baseline is None:
            compared = _NO_BASELINE
        else:
            seeds = int(table["runs"].max())
            what = " (SLSQP from the initial guess, exact gradients)" if baseline == "slsqp" else ""
            compared = _BASELINE.format(
                baseline=baseline,
                what=what,
                tie=TIE,
                unit=self.unit,
                seeds=seeds,
                p_min=2 / 2**seeds,
                tests=int(table["p_value"].notna().sum()),
            )
        within = [] if self.own_all else [f"within {TARGET_GAP} nats of a trajectory problem's best-known cost"]
        if self.own_any:
            within.append(
                f"within a relative precision of {RELATIVE_GAP:g} (f - reference <= {RELATIVE_GAP:g} "
                "max(1, |reference|)) of another problem's reference"
            )
        tail = _WITHIN.format(within=" or ".join(within)) if len(self.one_by_one) else ""
        runs = f"{len(df)} runs; {len(failed)} failed or infeasible{which}"
        return [*md, f"{runs}{compared}{feasibility_rules(df)}{tail}", ""]

    def scenarios(self) -> list[str]:
        """The problems reported one by one: best-known costs, the overall table, the summary, fixed targets."""
        if not len(self.one_by_one):
            return []
        baseline = self.baseline
        paired = "." if baseline is None else _PAIRED.format(baseline=baseline)
        return [
            "## Best-known costs",
            "",
            *records_markdown(self.refs.loc[sorted(self.one_by_one["scenario"].unique())]),
            "",
            "## Over all scenarios",
            "",
            _OVERALL.format(unit=self.unit, paired=paired),
            "",
            instances_markdown(instances_table(self.df, baseline=baseline), baseline),  # every problem, as the csv
            "## Summary",
            "",
            to_markdown(self.shown),
            "## Fixed targets",
            "",
            _TARGETS.format(unit=self.unit),
            "",
            targets_markdown(self.overall, ["method", "constraints"]),
            "Per scenario and guess: `targets.csv`.",
            "",
        ]

    def pictures_section(self, suites: bool) -> list[str]:
        suite = " Suite ECDF: as the tables of Suites, against evaluations / dimension." if suites else ""
        return ["## Pictures", "", *[f"![{p.stem}]({p.name})" for p in self.pics], "", _PICTURES.format(suite=suite)]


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
