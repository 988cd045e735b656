"""Running an experiment: one run as a record, the grid in a run directory, and the backends (loky, Dask).

``globalcoop run EXPERIMENT.toml --out DIR`` appends one JSON line per
finished run to ``DIR/runs.jsonl``. Only the coordinating process writes;
each line is flushed and fsynced, so a killed run leaves at most a partial
last line, which the next run drops and redoes. Running the same file again
resumes; a changed file is refused unless ``--force`` (the old runs are then
kept aside as ``runs.jsonl.<timestamp>``, never deleted).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import joblib
from threadpoolctl import threadpool_limits

from .._checks import boolean, instance, integer
from .._checks import path as as_path
from .._io import atomic_write, file_part, follow_umask
from .._workers import LOKY_IDLE_TIMEOUT, loky_parallel
from ..catalogue import get_problem
from ..errors import GlobalcoopError
from ..optimize import minimize, start_point
from ..optimize.ecosystem import CocoProblem
from ..optimize.registry import method_spec
from ..robots.evaluator import CostEvaluator
from ..robots.problem import TrajectoryProblem
from ..robots.scenario import Scenario
from .cell import Cell, record_cell
from .plugins import Plugin, import_plugins
from .spec import MC_KEYS, Experiment, RunSpec, check_scheduler_address
from .store import (
    MANIFEST,
    RUNS_FILE,
    DirectoryLock,
    drop_partial_tail,
    failed_record,
    finish_interrupted_move,
    jsonable,
    keep_rejected_aside,
    read_manifest,
    read_runs,
    record_base,
    record_key,
    run_record,
    scan_runs,
    set_aside,
    set_lines_aside,
    warning_summary,
)

__all__ = ["LOKY_IDLE_TIMEOUT", "SCHEDULER_TIMEOUT", "run_cell", "run_experiment", "run_one"]

#: Seconds to reach a Dask scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0


# --------------------------------------------------------------------- runs
def _versions(*extra: str) -> dict[str, str]:
    """Versions of the packages a record depends on; ``extra``: a method's own library (a peer's)."""
    import importlib.metadata as md

    out = {}
    for pkg in dict.fromkeys(("globalcoop", "numpy", "scipy", "numba", "cma", "pymoo", "joblib", *extra)):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _worker_init(plugins: tuple[Plugin, ...]) -> None:
    """loky's worker initializer, after the watch on the coordinator: import the experiment's plugins."""
    import_plugins(plugins)


def run_cell(cell: Cell) -> dict:
    """The run of ``cell`` as a flat record; a method that raises is recorded with its ``error``, never raised.

    ``feasible`` in the record is the strict test under the cell's rule,
    and ``violations`` holds the largest violation of each constraint. Under
    the Monte-Carlo objective ``fun`` is its in-sample estimate, and
    ``simulations`` counts the filter runs spent. A COCO problem's run is
    also logged by cocoex's observer where the cell says (``coco_log``, in
    ``<method>/``, for cocopp). The record keeps the cell's :attr:`~Cell.id`.
    """
    return _record(cell) | {"cell": cell.id}


def _record(cell: Cell) -> dict:
    base, body = (_problem_run if isinstance(cell.problem, str) else _trajectory_run)(cell)
    if cell.plugins:  # a record says which version of each plugin made it
        base["versions"] = {f"plugin:{p.name}": p.version for p in cell.plugins} | base["versions"]
    return base | _recorded(body)


def run_one(
    exp_name: str,
    scenario: Scenario | str,
    spec: RunSpec,
    budget: int,
    options: dict,
    tolerances: dict[str, float] | None = None,
    fingerprint: str | None = None,
    objective: dict[str, Any] | None = None,
    cell: str | None = None,
    coco_log: str | None = None,
    timeout_s: float | None = None,
    plugins: tuple[Plugin, ...] = (),
) -> dict:
    """One run as a flat record, from its parts: :func:`run_cell` of the :class:`Cell` they make.

    ``tolerances``: ``ineq_tol``, ``eq_tol`` (absent or None: the problem's
    own rule); ``cell``: the id the record keeps, if any. The runner itself
    builds cells (:meth:`Cell.of`) and calls :func:`run_cell`.
    """
    tolerances = {k: v for k, v in (tolerances or {}).items() if v is not None}
    made = Cell(
        exp_name,
        fingerprint,
        scenario,
        spec,
        budget,
        options,
        tolerances,
        objective=dict(objective or {}),
        timeout_s=timeout_s,
        coco_log=coco_log,
        plugins=plugins,
    )
    return _record(made) | ({"cell": cell} if cell else {})


def _check_coco_folder(folder: Path) -> None:
    """``folder`` a writable directory of its own (made if missing): cocoex ends the process on one it cannot use."""
    if folder.is_symlink():
        raise GlobalcoopError(f"{folder}: is a symbolic link; coco_log writes COCO's logs into a folder of its own")
    if folder.exists() and not folder.is_dir():
        raise GlobalcoopError(f"{folder}: exists and is not a folder; coco_log writes COCO's logs into one")
    folder.mkdir(exist_ok=True)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise GlobalcoopError(f"{folder}: cannot be written; coco_log writes COCO's logs into it")


#: What a run's code may raise that becomes a failed record: any error, and ``sys.exit`` in a user's function or
#: plugin (which would end the grid half-done with exit status 0); Ctrl-C still stops the grid.
USER_FAILURES = (Exception, SystemExit)


def _recorded(body: Callable[[], dict]) -> dict:
    """The record fields ``body()`` returns, with the warnings it raised; an exception is recorded, never raised."""
    caught: list[warnings.WarningMessage] = []
    try:
        # a library's warnings belong to its run's record, not to the terminal; "always", so that what a
        # record holds does not depend on which runs a worker ran before it
        with threadpool_limits(1), warnings.catch_warnings(record=True) as caught:  # runs may be parallel
            warnings.simplefilter("always")
            rec = body()
    except USER_FAILURES as exc:  # recorded, and the batch carries on
        rec = failed_record(exc)
    if caught:
        rec["warnings"] = warning_summary(caught)
    return rec


def _trajectory_run(cell: Cell):
    """The record base of a trajectory problem's run, and the run (which completes the base)."""
    scenario, spec, budget, options, objective = cell.problem, cell.spec, cell.budget, cell.options, cell.objective
    U0 = scenario.initial_guess(spec.guess)
    initial = jsonable(CostEvaluator(scenario).cost(U0))
    base = record_base(
        cell.experiment, cell.fingerprint, spec, budget, options, initial, _versions(method_spec(spec.method).library)
    )
    monte_carlo = objective.get("objective") == "monte-carlo"
    if objective:
        base |= {
            "objective": objective["objective"],
            "objective_options": {k: objective.get(k) for k in MC_KEYS} if monte_carlo else {},
        }

    def body() -> dict:
        prob = TrajectoryProblem(scenario, spec.constraints, **cell.tolerances, **objective)
        if monte_carlo:  # the settings in force, defaults included
            mc = prob.monte_carlo
            base["objective_options"] = {k: getattr(mc, k) for k in MC_KEYS}
            base["initial_cost"] = jsonable(float(mc(U0[None])[0]))
        elif objective:  # the perturbed criterion at the start
            base["initial_cost"] = jsonable(float(prob.perturbed(U0[None])[0]))
        r = minimize(
            prob,
            spec.method,
            budget=budget,
            seed=spec.seed,
            x0=prob.from_full(U0),
            options=options,
            catch=USER_FAILURES,
            timeout_s=cell.timeout_s,
        )
        rec = run_record(r)
        rec["tolerance_rule"] = prob.tolerance_rule
        if objective:
            rec["simulations"] = prob.simulations
            rec["planned_cost"] = jsonable(CostEvaluator(scenario).cost(r.x))
        return rec

    return base, body


def _problem_run(cell: Cell):
    """The record base of a catalogue problem's run (not a trajectory problem), and the run."""
    name, spec, budget, options, coco_log = cell.problem, cell.spec, cell.budget, cell.options, cell.coco_log
    base = record_base(
        cell.experiment, cell.fingerprint, spec, budget, options, None, _versions(method_spec(spec.method).library)
    )

    def body() -> dict:
        prob = get_problem(name)
        for k, v in cell.tolerances.items():  # the experiment's strict tolerances, where set, hold for every problem
            setattr(prob, k, v)
        x0 = start_point(prob, spec.seed)
        logged = coco_log is not None and isinstance(prob, CocoProblem)
        if logged:
            folder = Path(coco_log) / file_part(spec.method)
            before = set(os.listdir(folder)) if folder.is_dir() else set()
            prob.observe(folder / f"{file_part(name)}_seed{spec.seed}", spec.method)
        try:
            r = minimize(
                prob,
                spec.method,
                budget=budget,
                seed=spec.seed,
                x0=x0,
                options=options,
                catch=USER_FAILURES,
                timeout_s=cell.timeout_s,
            )
        finally:
            if logged:
                prob.close()
                for path in (Path(coco_log), folder):  # cocoex made them 0700: the caller's umask instead
                    follow_umask(path, recursive=False)
                for new in set(os.listdir(folder)) - before:  # this run's folder, and what is in it
                    follow_umask(folder / new)
        # the start point's cost from the run's own first evaluation, under its time limit (a function that
        # hangs there is stopped by timeout_s; evaluated apart, before the run, it was not)
        base["initial_cost"] = None if r.initial_cost is None else jsonable(r.initial_cost)
        rec = run_record(r)
        rec["tolerance_rule"] = prob.tolerance_rule
        if getattr(prob, "target", None) is not None:
            rec["target"] = prob.target
        return rec

    return base, body


@contextlib.contextmanager
def _dask_backend(scheduler: str, plugins: tuple[Plugin, ...] = ()):
    try:
        from distributed import Client
    except ImportError:
        raise GlobalcoopError('backend "dask" needs the optional extra: pip install "globalcoop[dask]"') from None
    scheduler = check_scheduler_address(scheduler)
    box: dict = {}

    def connect():  # in a thread: a server that accepts but never answers must not hang the runner
        try:
            box["client"] = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT:g}s")
        except Exception as exc:  # any failure to connect is reported as unreachable, below
            box["error"] = exc

    t = threading.Thread(target=connect, daemon=True)
    t.start()
    t.join(SCHEDULER_TIMEOUT + 5.0)
    if "client" not in box:
        why = box.get("error") or f"no answer in {SCHEDULER_TIMEOUT + 5:g} s (is a Dask scheduler listening there?)"
        raise GlobalcoopError(f"scheduler {scheduler!r} is unreachable: {why}")
    client = box["client"]
    try:
        for p in plugins:  # ship file plugins, then import every plugin on every worker
            if p.path and Path(p.path).name != "__init__.py":
                client.upload_file(p.path)
        if plugins:
            client.run(import_plugins, tuple(Plugin(p.name, None, p.version) for p in plugins))
        with joblib.parallel_backend("dask"):
            yield client
    finally:
        client.close()


def run_experiment(
    exp: Experiment,
    out: str | Path,
    *,
    force: bool = False,
    quiet: bool = False,
    n_jobs: int | None = None,
    backend: str | None = None,
    scheduler: str | None = None,
    seeds: int | None = None,
) -> dict[str, int]:
    """Run (or resume) every run of ``exp`` not yet recorded in ``out/runs.jsonl``.

    ``seeds``: run only the grid's cells for the first ``seeds`` seeds of
    the experiment (a subset whose records are those of the full grid, so a
    later run without it completes the grid where the subset left off).

    Everything is checked before anything is written or moved: the
    arguments, the scheduler (reached), the manifest and every record. A
    directory holding another experiment's runs (by its manifest or by the
    records themselves) is refused, or with ``force`` its runs file is set
    aside under a name no file has. While running, a lock on the directory
    keeps a second runner out. Lines of the runs file that are not records
    are moved to ``runs.jsonl.rejected`` before the run resumes.

    Returns
    -------
    dict with ``total``, ``done_before`` and ``ran``.
    """
    instance(exp, "exp", Experiment, "an Experiment (see load_experiment)")
    if isinstance(out, str) and out.strip() == "":
        raise GlobalcoopError("--out: must name a directory, got an empty string")
    out = as_path(out, "out")
    force, quiet = boolean(force, "force"), boolean(quiet, "quiet")
    if n_jobs is not None:
        n_jobs = integer(n_jobs, "n_jobs", 1)
    for what, v in (("backend", backend), ("scheduler", scheduler)):
        if v is not None:
            instance(v, what, str, "a string")
    if seeds is not None:
        seeds = integer(seeds, "--seeds (how many of the experiment's seeds to run)", 1)
    if scheduler is not None and backend is None:  # as --scheduler does: an address means Dask
        backend = "dask"
    backend = backend or exp.backend
    scheduler = scheduler or exp.scheduler
    n_jobs = n_jobs or exp.n_jobs
    if backend == "dask" and not scheduler:
        raise GlobalcoopError(
            f"{exp.source}: field 'scheduler': backend 'dask' needs a scheduler address (or --scheduler)"
        )
    if out.exists() and not out.is_dir():
        raise GlobalcoopError(f"--out: {out} exists and is not a directory")
    manifest = out / MANIFEST
    runs = out / RUNS_FILE
    with contextlib.ExitStack() as stack:
        if backend == "dask":  # reached before anything is written or moved
            stack.enter_context(_dask_backend(scheduler, exp.plugins))
        try:  # the one process whose mkdir made the directory may remove it again, and only under its lock
            out.mkdir(parents=True)
            created = True
        except FileExistsError:
            created = False
        # a runner that finds the directory locked leaves it as it is: its owner is writing into it
        stack.enter_context(DirectoryLock(out))
        try:
            finish_interrupted_move(runs)
            if runs.is_symlink():  # records appended through a link would land outside --out
                raise GlobalcoopError(f"{runs}: is a symbolic link; the records file must be a file in {out}")
            if exp.coco_log:
                _check_coco_folder(out / "coco")
            plan = _plan(exp, out, manifest, runs, force)
        except ValueError:
            if created:
                shutil.rmtree(out, ignore_errors=True)
            raise
        # checked: now (and only now) write
        if plan["set_aside"]:
            set_aside(runs)
        else:
            if plan["rejected"]:
                keep_rejected_aside(runs, plan["rejected"])
                plan = _plan(exp, out, manifest, runs, force)  # the line numbers of the changed records moved
            if plan["changed"]:
                kept = set_lines_aside(runs, plan["changed"])
                print(
                    f"{exp.name}: {len(plan['changed'])} recorded run(s) whose cell changed or left the experiment "
                    f"set aside in {kept.name}{plan['why']}; the changed ones run again",
                    file=sys.stderr,
                )
        atomic_write(manifest, json.dumps(_manifest(exp, out), indent=1) + "\n")
        drop_partial_tail(runs)
        done = {record_key(r) for r in read_runs(runs, warn=False)}
        grid = exp.grid()
        if seeds is not None:
            first = set(exp.seeds[:seeds])
            grid = [s for s in grid if s.seed in first]
        todo = [s for s in grid if s.key not in done]
        ran = 0
        best: dict[str, float] = {}
        bar = _Progress(len(grid), len(grid) - len(todo), quiet)
        fd = os.open(runs, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        with open(fd, "a", encoding="utf-8") as fh, _terminate_cleanly(backend, n_jobs):
            for rec in _execute(exp, todo, n_jobs, backend, out.resolve()):
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
                ran += 1
                if rec["feasible"] and rec["fun"] is not None:
                    best[rec["scenario"]] = min(best.get(rec["scenario"], math.inf), rec["fun"])
                bar.update(rec, best)
        bar.close()
    return {"total": len(grid), "done_before": len(grid) - len(todo), "ran": ran}


def _manifest(exp: Experiment, out: Path) -> dict:
    """What a run directory keeps of its experiment: enough to report and validate it without the file.

    A plugin's path is kept relative to the directory, so that a clone of a
    repository holding both finds it again.
    """

    def where(p: Plugin) -> dict:
        d = dataclasses.asdict(p)
        if p.path:
            d["path"] = os.path.relpath(p.path, out.resolve())
        return d

    return {
        "fingerprint": exp.fingerprint,
        "source": exp.source,
        "name": exp.name,
        "scenarios": {k: sc.to_dict() for k, sc in exp.scenarios.items()},
        "problems": list(exp.problems),
        "plugins": [where(p) for p in exp.plugins],
        "baseline": exp.baseline,
        "counterparts": exp.counterparts,
        "subsets": {m: list(p) for m, p in exp.subsets.items()},
    }


def _plan(exp: Experiment, out: Path, manifest: Path, runs: Path, force: bool) -> dict:
    """Check the directory against the experiment; what must be moved before the run (nothing is moved here).

    A directory of another experiment (another name in its manifest or its
    records) is refused unless ``force``. Within the same experiment, a
    record whose cell is in the grid with the same definition is kept; one
    whose cell is in the grid with another definition (its budget, options,
    seed list, problem or tolerances changed) is set aside to be run again,
    and so is one whose cell the grid no longer has; every record is, where
    a plugin's version differs from the manifest's.
    """
    old = None
    try:
        old = read_manifest(manifest)
    except ValueError:
        if not force:
            raise
    scan = scan_runs(runs)
    foreign = [r for r in scan.records if r.get("experiment") != exp.name]
    other = (old is not None and old.get("name", exp.name) != exp.name) or bool(foreign)
    if other and not force:
        what = (
            f"holds runs of a different experiment ({old.get('source')})"
            if old is not None and old.get("name", exp.name) != exp.name
            else f"holds {len(foreign)} run record(s) that do not belong to this experiment "
            f"(e.g. {foreign[0].get('experiment')!r}, budget {foreign[0].get('budget')})"
        )
        raise GlobalcoopError(f"{out}: {what}; use another --out, or --force to set the old runs aside and start anew")
    set_all = bool(
        force
        and (other or (old is None and scan.records) or (old or {}).get("fingerprint") != exp.fingerprint)
        and runs.exists()
    )
    changed = []
    was = {p["name"]: p.get("version") for p in (old or {}).get("plugins") or [] if isinstance(p, dict)}
    now = {p.name: p.version for p in exp.plugins}
    moved = sorted(n for n in was.keys() & now.keys() if was[n] != now[n])
    why = ""
    if moved and not set_all:  # the plugins' code is part of every cell's definition: every record runs again
        why = f" (plugin {moved[0]!r} changed: version {was[moved[0]]} -> {now[moved[0]]})"
        changed = list(scan.lines)
    elif not set_all:
        cells = {s.key: Cell.of(exp, s).id for s in exp.grid()}
        defined = (old or {}).get("scenarios") or {}
        for no, r in zip(scan.lines, scan.records, strict=True):
            key = record_key(r)
            # a cell defined otherwise, or one the experiment no longer has (a method, seed or problem
            # removed): set aside, so that the directory holds this experiment's runs and nothing is lost
            if key not in cells or record_cell(r, defined) != cells[key]:
                changed.append(no)
    return {"set_aside": set_all, "rejected": scan.rejected, "changed": changed, "why": why}


@contextlib.contextmanager
def _terminate_cleanly(backend: str, n_jobs: int):
    """SIGTERM ends the run like Ctrl-C, and loky's workers are shut down however the run ends.

    loky keeps idle workers for reuse for 300 s; a finished or interrupted
    runner has no use for them, so they are killed rather than left holding
    the caller's terminal.
    """
    import signal

    def _raise(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _raise) if threading.current_thread() is threading.main_thread() else None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if backend == "loky" and n_jobs > 1:
            from joblib.externals.loky import get_reusable_executor

            get_reusable_executor().shutdown(wait=False, kill_workers=True)


def _execute(exp: Experiment, todo: list[RunSpec], n_jobs: int, backend: str, exp_out: Path) -> Iterator[dict]:
    coco_log = str(Path(exp_out) / "coco")
    calls = (joblib.delayed(run_cell)(Cell.of(exp, s, coco_log)) for s in todo)
    if not todo:
        return iter(())
    if backend == "loky" and n_jobs == 1:
        return (fn(*a, **k) for fn, a, k in calls)
    if backend == "loky":  # each worker watches this coordinator: a SIGKILL of it ends them too
        par = loky_parallel(n_jobs, initializer=_worker_init, initargs=(exp.plugins,), return_as="generator_unordered")
        return par(calls)
    return joblib.Parallel(n_jobs=-1, return_as="generator_unordered")(calls)


class _Progress:
    """tqdm over runs with the best cost so far per scenario; plain log lines with ``quiet``."""

    def __init__(self, total: int, initial: int, quiet: bool) -> None:
        self.quiet = quiet
        self.n, self.total = initial, total
        if not quiet:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="run", file=sys.stderr, dynamic_ncols=True)

    def update(self, rec: dict, best: dict[str, float]) -> None:
        self.n += 1
        if self.quiet:
            fun = "failed" if rec["fun"] is None else f"{rec['fun']:.6f}"
            print(
                f"[{self.n}/{self.total}] {rec['scenario']} {rec['guess']} {rec['method']} {rec['constraints']} "
                f"seed={rec['seed']}: {fun}{'' if rec['feasible'] else ' (infeasible)'}",
                file=sys.stderr,
                flush=True,
            )
        else:
            self.bar.set_postfix_str(" ".join(f"{k}={v:.4f}" for k, v in sorted(best.items())))
            self.bar.update(1)

    def close(self) -> None:
        if not self.quiet:
            self.bar.close()
