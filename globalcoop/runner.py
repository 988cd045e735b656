"""Former home of the experiment runner, kept so that older runner scripts work: see :mod:`globalcoop.experiment`."""

from .experiment import (  # noqa: F401
    LOKY_IDLE_TIMEOUT,
    MANIFEST,
    RUN_KEY,
    RUNS_FILE,
    SCHEDULER_TIMEOUT,
    Experiment,
    ExperimentError,
    Plugin,
    RunSpec,
    RunsScan,
    check_scheduler_address,
    directory_scenarios,
    load_experiment,
    load_plugin,
    read_runs,
    record_key,
    run_experiment,
    run_one,
    scan_runs,
)

__all__ = [
    "RUNS_FILE",
    "RUN_KEY",
    "Experiment",
    "RunSpec",
    "load_experiment",
    "read_runs",
    "record_key",
    "run_experiment",
]
