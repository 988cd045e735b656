"""Batch experiments: scenario x initial guess x method x constraint mode x seed, in a run directory.

- :mod:`~globalcoop.experiment.spec`: the experiment file, its field checks and the grid;
- :mod:`~globalcoop.experiment.plugins`: modules an experiment imports for its registrations;
- :mod:`~globalcoop.experiment.store`: the run directory and its records (the one reader and writer);
- :mod:`~globalcoop.experiment.cell`: one cell of the grid as a value (:class:`Cell`) and its identity;
- :mod:`~globalcoop.experiment.execute`: a cell's run as a record, the grid, the loky and Dask backends.
"""

from .cell import Cell
from .execute import LOKY_IDLE_TIMEOUT, SCHEDULER_TIMEOUT, run_cell, run_experiment, run_one
from .plugins import Plugin, load_plugin
from .spec import Experiment, ExperimentError, RunSpec, check_scheduler_address, load_experiment
from .store import (
    MANIFEST,
    RUN_KEY,
    RUNS_FILE,
    RunsScan,
    best_run,
    directory_scenarios,
    read_manifest,
    read_runs,
    record_key,
    scan_runs,
)

__all__ = [
    "LOKY_IDLE_TIMEOUT",
    "MANIFEST",
    "RUNS_FILE",
    "RUN_KEY",
    "SCHEDULER_TIMEOUT",
    "Cell",
    "Experiment",
    "ExperimentError",
    "Plugin",
    "RunSpec",
    "RunsScan",
    "best_run",
    "check_scheduler_address",
    "directory_scenarios",
    "load_experiment",
    "load_plugin",
    "read_manifest",
    "read_runs",
    "record_key",
    "run_cell",
    "run_experiment",
    "run_one",
    "scan_runs",
]
