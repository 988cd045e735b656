"""Tables and pictures of a run directory: every method against a baseline.

``globalcoop report DIR`` reads ``DIR/runs.jsonl`` and writes
``summary.{csv,md,tex}``, ``instances.csv``, ``targets.csv``,
``convergence_<scenario>.png``, ``ecdf.png``, ``trajectories_<scenario>.png``
and ``report.md`` into ``DIR`` (:func:`write_report`);
``globalcoop validate DIR`` writes ``validation.{csv,md}`` (:func:`validate_runs`).

- :mod:`~globalcoop.report.stats`: tests, bootstrap intervals, targets and runtimes;
- :mod:`~globalcoop.report.tables`: the runs as a DataFrame and the report's tables;
- :mod:`~globalcoop.report.plots`: the pictures;
- :mod:`~globalcoop.report.write`: the report of a directory;
- :mod:`~globalcoop.report.validation`: the Monte-Carlo validation of a directory.

Conventions: a failed or infeasible run has cost ``+inf`` (it ranks last
and can make a median ``inf``); improvements are in orders of magnitude of
``det P_m``, ``(C0 - C) / ln 10`` (docs/model.md).
"""

from .plots import plot_convergence, plot_ecdf, plot_suite_ecdf, plot_trajectories
from .stats import (
    DELTAS,
    GROUP,
    RELATIVE_GAP,
    TARGET_GAP,
    TIE,
    best_so_far,
    bootstrap_medians,
    compare_to_baseline,
    deterministic,
    evaluations_to_target,
    holm,
    median_difference_interval,
    percentile_interval,
    reference_costs,
    runtimes,
)
from .tables import (
    fixed_target_table,
    headline,
    instances_table,
    load_runs,
    records_markdown,
    runs_frame,
    summary_table,
    to_latex,
    to_markdown,
)
from .validation import GAPS, validate_runs, validation_markdown
from .write import write_report

__all__ = [
    "DELTAS",
    "GAPS",
    "GROUP",
    "RELATIVE_GAP",
    "TARGET_GAP",
    "TIE",
    "best_so_far",
    "bootstrap_medians",
    "compare_to_baseline",
    "deterministic",
    "evaluations_to_target",
    "fixed_target_table",
    "headline",
    "holm",
    "instances_table",
    "load_runs",
    "median_difference_interval",
    "percentile_interval",
    "plot_convergence",
    "plot_ecdf",
    "plot_suite_ecdf",
    "plot_trajectories",
    "records_markdown",
    "reference_costs",
    "runs_frame",
    "runtimes",
    "summary_table",
    "to_latex",
    "to_markdown",
    "validate_runs",
    "validation_markdown",
    "write_report",
]
