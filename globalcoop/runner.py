"""Batch experiments: scenario x initial guess x method x constraint mode x seed.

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
import hashlib
import json
import math
import os
import shutil
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import joblib
import numpy as np
from threadpoolctl import threadpool_limits

from ._checks import choice, field_error, integer, number
from ._io import atomic_write
from .errors import GlobalcoopError
from .evaluator import CostEvaluator
from .optimize import minimize
from .optimize.core import method_spec, parse_options
from .optimize.core import methods as registered_methods
from .problem import CONSTRAINT_MODES, EQ_TOL, INEQ_TOL, TrajectoryProblem
from .scenario import Scenario, load_scenario, read_toml, resolve_scenarios, scenario_names
from .testbed import families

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

RUNS_FILE = "runs.jsonl"
#: The fields that identify a run, in records and in :class:`RunSpec`.
RUN_KEY = ("scenario", "guess", "method", "constraints", "seed")
MANIFEST = "experiment.json"
_KEYS = {
    "name",
    "scenarios",
    "guesses",
    "methods",
    "constraints",
    "seeds",
    "seed",
    "budget",
    "n_jobs",
    "backend",
    "scheduler",
    "ineq_tol",
    "eq_tol",
    "plugins",
    "objective",
}
_REQUIRED = ("scenarios", "methods", "constraints", "seeds", "budget")


#: Limits of one experiment file: past them a grid or its records would not fit a machine.
MAX_SEEDS = 10_000
MAX_RUNS = 1_000_000
MAX_BUDGET = 10**9
#: Seconds an idle loky worker waits for work before it exits (loky's default is 300).
LOKY_IDLE_TIMEOUT = 10
#: Seconds to reach a Dask scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0


def _name(v) -> str:
    if not isinstance(v, str) or not v:
        raise GlobalcoopError(f"'name': must be a non-empty string, got {v!r}")
    return v


def _scheduler(v) -> str:
    try:
        return check_scheduler_address(v)
    except GlobalcoopError as exc:
        raise GlobalcoopError(f"'scheduler': {exc}") from None


#: The experiment file's scalar fields: field -> (check(value) -> value, default when absent).
_SCALARS: dict[str, tuple] = {
    "name": (_name, None),
    "budget": (lambda v: integer(v, "'budget'", 1, MAX_BUDGET), None),
    "seed": (lambda v: integer(v, "'seed'", 0, 2**63 - 1), 0),
    "n_jobs": (lambda v: integer(v, "'n_jobs'", 1, 1024), 1),
    "backend": (lambda v: choice(v, "'backend'", ("loky", "dask")), "loky"),
    "scheduler": (_scheduler, None),
    "ineq_tol": (lambda v: number(v, "'ineq_tol'", 0.0), INEQ_TOL),
    "eq_tol": (lambda v: number(v, "'eq_tol'", 0.0), EQ_TOL),
}


def check_scheduler_address(address) -> str:
    """A Dask scheduler address ``tcp://host:port`` (or ``host:port``), checked for form only."""
    from urllib.parse import urlsplit

    if not isinstance(address, str) or not address.strip():
        raise GlobalcoopError(f"expected an address string like 'tcp://host:8786', got {address!r}")
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("tcp", "tls", "inproc", "ws", "wss") or not parts.hostname or port is None:
        raise GlobalcoopError(f"expected an address like 'tcp://host:8786' with a host and a port, got {address!r}")
    return address


class ExperimentError(GlobalcoopError):
    """An experiment file that cannot be run; names the file and the field."""


@dataclass(frozen=True)
class RunSpec:
    """One cell of the grid."""

    scenario: str
    guess: str
    method: str
    constraints: str
    seed: int

    @property
    def key(self) -> tuple:
        return tuple(getattr(self, f) for f in RUN_KEY)


def record_key(record: dict) -> tuple:
    """The :data:`RUN_KEY` of a runs-file record."""
    return tuple(record[f] for f in RUN_KEY)


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file."""

    name: str
    scenarios: dict[str, Scenario]
    guesses: dict[str, tuple[str, ...]]
    methods: dict[str, dict[str, Any]]
    constraints: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int
    n_jobs: int
    backend: str
    scheduler: str | None
    source: str
    fingerprint: str
    ineq_tol: float = INEQ_TOL
    eq_tol: float = EQ_TOL
    plugins: tuple[Plugin, ...] = ()
    #: :class:`TrajectoryProblem`'s objective and its Monte-Carlo settings; empty for the planned objective.
    objective: dict[str, Any] = field(default_factory=dict)

    def grid(self) -> list[RunSpec]:
        """Every run, in a stable order; guesses a scenario does not offer are skipped."""
        return [
            RunSpec(s, g, m, c, seed)
            for s, sc in self.scenarios.items()
            for g in self.guesses[s]
            if g in sc.guess_names()
            for m in self.methods
            for c in self.constraints
            for seed in self.seeds
        ]


@dataclass(frozen=True)
class Plugin:
    """A module an experiment imports for its registrations (methods, scenarios, guesses).

    Attributes
    ----------
    name : str
        The module's import name.
    path : str or None
        Its file (``NAME.py`` or ``NAME/__init__.py``) when found beside the
        experiment file; None when it came from ``sys.path``.
    version : str
        ``__version__``, the installed distribution's version, or the first
        12 hex digits of the file's SHA-256.
    """

    name: str
    path: str | None
    version: str

    @property
    def folder(self) -> Path | None:
        """The folder to import it from again: where its file, or its package's folder, lies."""
        if not self.path:
            return None
        p = Path(self.path)
        return p.parent.parent if p.name == "__init__.py" else p.parent


def load_plugin(name: str, folder: Path | None = None) -> Plugin:
    """Import plugin module ``name``: from ``folder`` (``NAME.py`` or ``NAME/``) first, then from ``sys.path``.

    Raises
    ------
    GlobalcoopError
        If the module cannot be found or raises on import (its error is named).
    """
    import importlib
    import importlib.metadata as md
    import importlib.util

    if not isinstance(name, str) or not name.replace("_", "a").replace(".", "a").isalnum():
        raise GlobalcoopError(f"plugin {name!r}: not a module name")
    path = None
    if folder is not None:
        for cand in (folder / f"{name}.py", folder / name / "__init__.py"):
            if cand.is_file():
                path = cand.resolve()
                break
    try:
        if name in sys.modules:
            mod = sys.modules[name]
        elif path is not None:
            spec = importlib.util.spec_from_file_location(
                name, path, submodule_search_locations=[str(path.parent)] if path.name == "__init__.py" else None
            )
            mod = importlib.util.module_from_spec(spec)
            sys.modules[name] = mod
            try:
                spec.loader.exec_module(mod)
            except BaseException:
                del sys.modules[name]
                raise
        else:
            mod = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            where = f"{folder} or sys.path" if folder is not None else "sys.path"
            raise GlobalcoopError(f"plugin {name!r}: no module of that name in {where}") from None
        raise GlobalcoopError(f"plugin {name!r}: importing it failed: {exc}") from None
    except Exception as exc:  # the plugin's own error, named, is the user's to fix
        raise GlobalcoopError(f"plugin {name!r}: importing it failed: {type(exc).__name__}: {exc}") from None
    version = getattr(mod, "__version__", None)
    if version is None:
        try:
            version = md.version(name)
        except (md.PackageNotFoundError, ValueError):
            file = getattr(mod, "__file__", None)
            version = hashlib.sha256(Path(file).read_bytes()).hexdigest()[:12] if file else "unknown"
    return Plugin(name, str(path) if path is not None else getattr(mod, "__file__", None), str(version))


def _import_plugins(plugins: tuple[Plugin, ...]) -> None:
    """In a worker: import every plugin, from its recorded folder when it has one."""
    for p in plugins:
        load_plugin(p.name, p.folder)


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (format in the README); raises :class:`ExperimentError`."""
    path = Path(path)
    src = str(path)

    fail = field_error(ExperimentError, src)

    data = read_toml(path, "experiment", ExperimentError)
    if set(data) != {"experiment"} or not isinstance(data["experiment"], dict):
        raise ExperimentError(f"{src}: expected a single [experiment] table")
    e = data["experiment"]
    unknown = sorted(set(e) - _KEYS)  # first: a misspelt key is also a missing one
    if unknown:
        raise fail(unknown[0], f"unknown key (known: {', '.join(sorted(_KEYS))})")
    missing = [k for k in _REQUIRED if k not in e]
    if missing:
        raise fail(missing[0], "missing")

    def str_list(field: str, value) -> list[str]:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise fail(field, f"expected a non-empty list of names, got {value!r}")
        return value

    # plugins first: the methods, scenarios and guesses they register are named below
    plugins = []
    for name in str_list("plugins", e["plugins"]) if "plugins" in e else []:
        try:
            plugins.append(load_plugin(name, path.parent))
        except GlobalcoopError as exc:
            raise fail("plugins", str(exc)) from None

    scenarios: dict[str, Scenario] = {}
    for s in str_list("scenarios", e["scenarios"]):
        try:
            found = _resolve_scenarios(s, path.parent)
        except ValueError as exc:
            raise fail("scenarios", str(exc)) from None
        for sc in found:
            if sc.name in scenarios:
                raise fail("scenarios", f"two scenarios named {sc.name!r}")
            scenarios[sc.name] = sc

    raw_guesses = e.get("guesses", ["straight"])
    if isinstance(raw_guesses, dict):  # per scenario: [experiment.guesses] case2 = ["straight", ...]
        extra = sorted(set(raw_guesses) - set(scenarios))
        if extra:
            raise fail("guesses", f"names no scenario of this experiment: {extra[0]!r}")
        guesses = {s: tuple(str_list("guesses", raw_guesses.get(s, ["straight"]))) for s in scenarios}
    else:
        guesses = dict.fromkeys(scenarios, tuple(str_list("guesses", raw_guesses)))
    for s, gs in guesses.items():
        for g in gs:
            if g not in scenarios[s].guess_names():
                if isinstance(raw_guesses, dict) or not any(g in sc.guess_names() for sc in scenarios.values()):
                    raise fail(
                        "guesses",
                        f"scenario {s!r} offers no initial guess {g!r} ({', '.join(scenarios[s].guess_names())})",
                    )

    known = registered_methods()
    meths = e["methods"]
    if isinstance(meths, list) and all(isinstance(m, str) for m in meths) and meths:
        meths = {m: {} for m in meths}
    if not isinstance(meths, dict) or not meths:
        raise fail("methods", "expected a list of names or a table of [experiment.methods.NAME] option tables")
    for m, opts in meths.items():
        try:  # registered, or a name a library's registry resolves ("nevergrad:DE")
            spec = method_spec(m)
        except ValueError:
            raise fail("methods", f"unknown method {m!r} (registered: {', '.join(known)})") from None
        if not spec.available():
            raise fail("methods", f"method {m!r} needs {spec.library}, which is not installed: {spec.install()}")
        if not isinstance(opts, dict):
            raise fail("methods", f"options of {m!r} must be a table")
        try:
            parse_options(m, opts)
        except ValueError as exc:
            raise fail("methods", str(exc)) from None

    constraints = str_list("constraints", e["constraints"])
    for c in constraints:
        if c not in CONSTRAINT_MODES:
            raise fail("constraints", f"unknown mode {c!r} (choose from {', '.join(CONSTRAINT_MODES)})")

    objective = _objective(e.get("objective", {}), scenarios, fail)

    # the scalar fields, one check each (table: _SCALARS); a check's message names its field
    try:
        scalars = {k: check(e[k]) if k in e else default for k, (check, default) in _SCALARS.items()}
    except GlobalcoopError as exc:
        raise ExperimentError(f"{src}: field {exc}") from None
    name = scalars["name"] or path.stem
    root, budget, n_jobs = scalars["seed"], scalars["budget"], scalars["n_jobs"]
    backend, scheduler = scalars["backend"], scalars["scheduler"]
    tols = {"ineq_tol": scalars["ineq_tol"], "eq_tol": scalars["eq_tol"]}
    seeds = e["seeds"]
    if isinstance(seeds, list):
        if not 0 < len(seeds) <= MAX_SEEDS:
            raise fail("seeds", f"expected a count up to {MAX_SEEDS} or a non-empty list of seeds, got {seeds!r}")
        try:
            seeds = [integer(s, "'seeds'", 0, 2**63 - 1) for s in seeds]
        except GlobalcoopError as exc:
            raise ExperimentError(f"{src}: field {exc}") from None
    else:  # a count: independent seeds derived from the root seed
        try:
            count = integer(seeds, "'seeds'", 1, MAX_SEEDS)
        except GlobalcoopError as exc:
            raise ExperimentError(f"{src}: field {exc} (a count, or a list of seeds)") from None
        seeds = [int(s) for s in np.random.SeedSequence(root).generate_state(count)]
    if len(set(seeds)) != len(seeds):
        raise fail("seeds", "repeated seeds")

    # what the runs depend on (not how they are executed): a changed one refuses to resume
    identity = {
        "name": name,
        "scenarios": {k: v.to_dict() for k, v in scenarios.items()},
        "guesses": guesses,
        "methods": meths,
        "constraints": constraints,
        "seeds": seeds,
        "budget": budget,
    }
    if tols != {"ineq_tol": INEQ_TOL, "eq_tol": EQ_TOL}:  # the defaults leave older fingerprints as they were
        identity |= tols
    if plugins:
        identity["plugins"] = [p.name for p in plugins]
    if objective:  # the planned objective leaves older fingerprints as they were
        identity["objective"] = objective
    fingerprint = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]
    cells = sum(len(guesses[s]) for s in scenarios) * len(meths) * len(constraints) * len(seeds)
    if cells > MAX_RUNS:
        raise fail("seeds", f"the grid has {cells} runs; at most {MAX_RUNS} in one experiment")
    return Experiment(
        name=name,
        scenarios=scenarios,
        guesses=guesses,
        methods={m: dict(o) for m, o in meths.items()},
        constraints=tuple(constraints),
        seeds=tuple(seeds),
        budget=budget,
        n_jobs=n_jobs,
        backend=backend,
        scheduler=scheduler,
        source=src,
        fingerprint=fingerprint,
        **tols,
        plugins=tuple(plugins),
        objective=objective,
    )


#: The ``[experiment.objective]`` table's keys besides ``kind``, with their checks' names.
_MC_KEYS = ("trials", "filter", "tracking", "seed")


def _objective(table, scenarios: dict[str, Scenario], fail) -> dict[str, Any]:
    """The checked ``[experiment.objective]`` table: ``{}`` for the planned objective, else its settings."""
    from .montecarlo import check_settings
    from .problem import OBJECTIVES

    if not isinstance(table, dict):
        raise fail("objective", f"expected a table (kind = 'monte-carlo', trials = ..., ...), got {table!r}")
    unknown = sorted(set(table) - {"kind", *_MC_KEYS})
    if unknown:
        raise fail("objective", f"unknown key {unknown[0]!r} (known: kind, {', '.join(_MC_KEYS)})")
    kind = table.get("kind", "planned")
    if kind not in OBJECTIVES:
        raise fail("objective", f"kind: must be one of {', '.join(OBJECTIVES)}, got {kind!r}")
    if kind == "planned":
        if len(table) > ("kind" in table):
            raise fail("objective", f"{sorted(set(table) - {'kind'})[0]}: only for kind = 'monte-carlo'")
        return {}
    need = max(3 * sc.n_robots + 1 for sc in scenarios.values())
    try:  # the trials bound of the largest scenario holds for every one
        return {"objective": kind} | check_settings(need, **{k: table.get(k) for k in _MC_KEYS})
    except GlobalcoopError as exc:
        raise fail("objective", str(exc)) from None


def _resolve_scenarios(entry: str, folder: Path) -> list[Scenario]:
    """The scenarios one ``scenarios`` entry names: a built-in, a family instance or range, or a TOML file."""
    found = resolve_scenarios(entry)
    if found is not None:
        return found
    if entry.endswith(".toml"):
        return [load_scenario((folder / entry).resolve())]
    raise GlobalcoopError(
        f"unknown scenario {entry!r} (built-in: {', '.join(scenario_names())}; a family instance such as "
        f"'crossing-test-0' or range 'crossing-test-0..4', families: {', '.join(families())}; or a .toml path)"
    )


# --------------------------------------------------------------------- runs
def _versions(*extra: str, plugins: tuple[Plugin, ...] = ()) -> dict[str, str]:
    """Versions of the packages a record depends on; ``extra``: a method's own library (a peer's)."""
    import importlib.metadata as md

    out = {f"plugin:{p.name}": p.version for p in plugins}
    for pkg in dict.fromkeys(("globalcoop", "numpy", "scipy", "numba", "cma", "pymoo", "joblib", *extra)):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _jsonable(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _worker_init(coordinator: int, plugins: tuple[Plugin, ...]) -> None:
    """loky's worker initializer: watch the coordinator, then import the experiment's plugins."""
    _watch_coordinator(coordinator)
    _import_plugins(plugins)


def _watch_coordinator(coordinator: int) -> None:
    """loky's worker initializer: exit as soon as the coordinator that started the worker is gone.

    A worker's parent is the coordinator; when the coordinator dies (SIGKILL
    included) the worker is re-parented, which a daemon thread notices
    within half a second. A worker that finishes starting up after its
    coordinator died exits at once. Without this, workers would go on with
    every run already dispatched to them.
    """
    if os.getppid() != coordinator:
        os._exit(1)

    def watch():
        while os.getppid() == coordinator:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="globalcoop-watchdog", daemon=True).start()


def run_one(
    exp_name: str,
    scenario: Scenario,
    spec: RunSpec,
    budget: int,
    options: dict,
    tolerances: dict[str, float] | None = None,
    fingerprint: str | None = None,
    objective: dict[str, Any] | None = None,
) -> dict:
    """One run as a flat record; a method that raises is recorded with its ``error``, never raised.

    ``feasible`` in the record is the strict test with ``tolerances``
    (``ineq_tol``, ``eq_tol``; the defaults of :class:`TrajectoryProblem`), and
    ``violations`` holds the largest violation of each constraint kind.
    ``objective``: :class:`TrajectoryProblem`'s ``objective`` and Monte-Carlo
    settings (empty: planned). Under the Monte-Carlo objective ``fun`` is its
    in-sample estimate, and ``simulations`` counts the filter runs spent.
    """
    tolerances = dict(tolerances or {})
    objective = dict(objective or {})
    U0 = scenario.initial_guess(spec.guess)
    base = {
        "experiment": exp_name,
        "fingerprint": fingerprint,
        "scenario": spec.scenario,
        "guess": spec.guess,
        "method": spec.method,
        "constraints": spec.constraints,
        "seed": spec.seed,
        "budget": budget,
        "options": options,
        "initial_cost": _jsonable(CostEvaluator(scenario).cost(U0)),
        "versions": _versions(method_spec(spec.method).library),
    }
    if objective:
        base |= {"objective": objective["objective"], "objective_options": {k: objective.get(k) for k in _MC_KEYS}}
    caught: list[warnings.WarningMessage] = []
    try:
        # a library's warnings belong to its run's record, not to the terminal; "always", so that what a
        # record holds does not depend on which runs a worker ran before it
        with threadpool_limits(1), warnings.catch_warnings(record=True) as caught:  # runs may be parallel
            warnings.simplefilter("always")
            prob = TrajectoryProblem(scenario, spec.constraints, **tolerances, **objective)
            if objective:  # the settings in force, defaults included
                mc = prob.monte_carlo
                base["objective_options"] = {k: getattr(mc, k) for k in _MC_KEYS}
                base["initial_cost"] = _jsonable(float(mc(U0[None])[0]))
            r = minimize(
                prob, spec.method, budget=budget, seed=spec.seed, x0=prob.from_full(U0), options=options,
                catch=(Exception,),
            )  # fmt: skip
        rec = {
            "fun": _jsonable(r.fun),
            "feasible": r.feasible,
            "success": r.success,
            "message": r.message,
            "nfev": r.nfev,
            "njev": r.njev,
            "nit": r.nit,
            "max_violation": _jsonable(r.max_violation),
            "violations": {k: _jsonable(v) for k, v in r.violations.items()},
            "wall_time": r.wall_time,
            "x": [float(v) for v in r.x],
            "history": [[n, f] for n, f in r.history],
            "error": r.error,
        }
        if objective:
            rec["simulations"] = prob.simulations
            rec["planned_cost"] = _jsonable(CostEvaluator(scenario).cost(r.x))
    except Exception as exc:  # recorded, and the batch carries on
        rec = {
            "fun": None, "feasible": False, "success": False, "message": "", "nfev": 0, "njev": 0, "nit": 0,
            "max_violation": None, "violations": {}, "wall_time": 0.0, "x": None, "history": [],
            "error": f"{type(exc).__name__}: {exc}",
        }  # fmt: skip
    if caught:
        rec["warnings"] = _warning_summary(caught)
    return base | rec


#: At most this many distinct warnings are kept in a record, each message cut to :data:`WARNING_CHARS`.
MAX_WARNINGS, WARNING_CHARS = 5, 160


def _warning_summary(caught: list[warnings.WarningMessage]) -> list[dict[str, Any]]:
    """Distinct warnings of a run, in order of first appearance: category, first message line, count."""
    seen: dict[tuple[str, str], int] = {}
    for w in caught:
        key = (w.category.__name__, str(w.message).strip().split("\n")[0][:WARNING_CHARS])
        seen[key] = seen.get(key, 0) + 1
    return [{"category": c, "message": m, "count": n} for (c, m), n in list(seen.items())[:MAX_WARNINGS]]


@dataclass(frozen=True)
class RunsScan:
    """What a runs file holds: its complete records and the lines that are not records.

    Attributes
    ----------
    records : list of dict
        Every complete line that is a record, in file order.
    rejected : list of (int, str, str)
        ``(line number, line, reason)`` of complete lines that are not
        records (corrupt JSON, or JSON that is not a run record).
    partial_tail : bool
        The file ends in a line without its newline (a run killed mid-write).
    """

    records: list[dict]
    rejected: list[tuple[int, str, str]]
    partial_tail: bool


def _not_a_record(obj) -> str | None:
    """Why ``obj`` is not a run record, or None if it is one."""
    if not isinstance(obj, dict):
        return f"a JSON {type(obj).__name__}, not a record"
    missing = [k for k in (*RUN_KEY, "fun", "feasible", "nfev", "history") if k not in obj]
    if missing:
        return f"no field {missing[0]!r}"
    for k in ("scenario", "guess", "method", "constraints"):
        if not isinstance(obj[k], str):
            return f"field {k!r} is not a string"
    if isinstance(obj["seed"], bool) or not isinstance(obj["seed"], int):
        return "field 'seed' is not an integer"
    if obj["fun"] is not None and (isinstance(obj["fun"], bool) or not isinstance(obj["fun"], (int, float))):
        return "field 'fun' is not a number"
    if not isinstance(obj["feasible"], bool) or not isinstance(obj["history"], list):
        return "field 'feasible' or 'history' has the wrong type"
    return None


def scan_runs(path: str | Path) -> RunsScan:
    """Read a runs file without ever failing on its content (see :class:`RunsScan`)."""
    path = Path(path)
    if not path.exists():
        return RunsScan([], [], False)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise GlobalcoopError(f"{path}: cannot read the runs file: {exc}") from None
    lines = text.splitlines(keepends=True)
    partial = bool(lines) and not lines[-1].endswith("\n")
    if partial:
        lines = lines[:-1]
    records, rejected = [], []
    for no, line in enumerate(lines, start=1):
        try:
            obj = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            rejected.append((no, line, "not valid JSON"))
            continue
        why = _not_a_record(obj)
        if why is None:
            records.append(obj)
        else:
            rejected.append((no, line, why))
    return RunsScan(records, rejected, partial)


def read_runs(path: str | Path, *, warn: bool = True) -> list[dict]:
    """Complete records of a runs file, each run key once.

    A partial last line (a killed run) is ignored. A line that is not a
    record, and a repeated run key (only the first counts), is skipped with a
    warning naming the file and the line.
    """
    import warnings

    scan = scan_runs(path)
    if warn:
        for no, _, why in scan.rejected:
            warnings.warn(f"{path}:{no}: skipped, not a run record ({why})", stacklevel=2)
    out, seen = [], {}
    for i, r in enumerate(scan.records):
        k = record_key(r)
        if k in seen:
            if warn:
                warnings.warn(
                    f"{path}: run {dict(zip(RUN_KEY, k, strict=True))} is recorded more than once; "
                    f"counting it once (record {seen[k] + 1})",
                    stacklevel=2,
                )
            continue
        seen[k] = i
        out.append(r)
    return out


def _drop_partial_tail(path: Path) -> None:
    """Cut a line left without its newline by a killed run; the next run redoes that run."""
    if not path.exists():
        return
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end != len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)


def _archive_name(runs: Path) -> Path:
    """A name beside ``runs`` that no file has: ``runs.jsonl.<time>``, then ``-2``, ``-3`` ... if taken."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(1, 10_000):
        cand = runs.with_name(f"{runs.name}.{stamp}" + (f"-{k}" if k > 1 else ""))
        if not cand.exists():
            return cand
    raise GlobalcoopError(f"{runs.parent}: cannot find a free archive name for {runs.name}")


def _set_aside(src: Path) -> Path:
    """Move ``src`` to a fresh archive name; never replaces an existing file (a hard link fails if it exists)."""
    while True:
        dst = _archive_name(src)
        try:
            os.link(src, dst)
        except FileExistsError:
            continue  # taken between the check and the link: try the next name
        src.unlink()
        return dst


class _DirectoryLock:
    """An exclusive, non-blocking ``flock`` on ``DIR/.lock`` while a runner writes into ``DIR``.

    The kernel releases it when the process ends, however it ends, so a
    killed runner never leaves a stale lock.
    """

    def __init__(self, directory: Path) -> None:
        self.path = directory / ".lock"
        self._fh = None

    def __enter__(self):
        import fcntl

        fh = open(self.path, "a+", encoding="utf-8")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise GlobalcoopError(
                f"{self.path.parent}: another globalcoop run is writing into this directory ({holder}); "
                "wait for it to finish, or use another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc):
        self._fh.close()


def _read_manifest(manifest: Path) -> dict | None:
    if not manifest.exists():
        return None
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GlobalcoopError(
            f"{manifest}: unreadable experiment manifest ({exc}); delete it to let the runs in "
            f"{manifest.parent / RUNS_FILE} be checked against the experiment again, or use --force"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("fingerprint"), str):
        raise GlobalcoopError(f"{manifest}: not an experiment manifest (no 'fingerprint'); delete it or use --force")
    return data


def _foreign(exp: Experiment, records: list[dict]) -> list[dict]:
    """Records that belong to another experiment than ``exp``."""
    grid = {s.key for s in exp.grid()}
    out = []
    for r in records:
        fp = r.get("fingerprint")
        if fp is not None:
            same = fp == exp.fingerprint
        else:  # records written before fingerprints: compare what they say of their experiment
            same = (
                r.get("experiment") == exp.name
                and r.get("budget") == exp.budget
                and r.get("options") == exp.methods.get(r["method"])
            )
        if not same or record_key(r) not in grid:
            out.append(r)
    return out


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
            client.run(_import_plugins, tuple(Plugin(p.name, None, p.version) for p in plugins))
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
    if str(out).strip() == "":
        raise GlobalcoopError("--out: must name a directory, got an empty string")
    if seeds is not None:
        seeds = integer(seeds, "--seeds (how many of the experiment's seeds to run)", 1)
    out = Path(out)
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
    created = not out.exists()
    with contextlib.ExitStack() as stack:
        if backend == "dask":  # reached before anything is written or moved
            stack.enter_context(_dask_backend(scheduler, exp.plugins))
        out.mkdir(parents=True, exist_ok=True)
        try:
            stack.enter_context(_DirectoryLock(out))
            plan = _plan(exp, out, manifest, runs, force)
        except ValueError:
            if created:
                shutil.rmtree(out, ignore_errors=True)
            raise
        # checked: now (and only now) write
        if plan["set_aside"]:
            _set_aside(runs)
        elif plan["rejected"]:
            _keep_rejected_aside(runs, plan["rejected"])
        atomic_write(manifest, json.dumps(_manifest(exp), indent=1) + "\n")
        _drop_partial_tail(runs)
        done = {record_key(r) for r in read_runs(runs, warn=False)}
        grid = exp.grid()
        if seeds is not None:
            first = set(exp.seeds[:seeds])
            grid = [s for s in grid if s.seed in first]
        todo = [s for s in grid if s.key not in done]
        ran = 0
        best: dict[str, float] = {}
        bar = _Progress(len(grid), len(grid) - len(todo), quiet)
        with open(runs, "a", encoding="utf-8") as fh, _terminate_cleanly(backend, n_jobs):
            for rec in _execute(exp, todo, n_jobs, backend):
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
                ran += 1
                if rec["feasible"] and rec["fun"] is not None:
                    best[rec["scenario"]] = min(best.get(rec["scenario"], math.inf), rec["fun"])
                bar.update(rec, best)
        bar.close()
    return {"total": len(grid), "done_before": len(grid) - len(todo), "ran": ran}


def _manifest(exp: Experiment) -> dict:
    """What a run directory keeps of its experiment: enough to report and validate it without the file."""
    return {
        "fingerprint": exp.fingerprint,
        "source": exp.source,
        "name": exp.name,
        "scenarios": {k: sc.to_dict() for k, sc in exp.scenarios.items()},
        "plugins": [dataclasses.asdict(p) for p in exp.plugins],
    }


def directory_scenarios(directory: str | Path) -> dict[str, Scenario]:
    """The scenarios a run directory's manifest defines, after importing its recorded plugins.

    Report and validation use them, so a directory is self-contained: its
    scenario files may have moved or changed. Older manifests without
    definitions give an empty mapping (names are then looked up as registered).
    """
    import warnings

    from .scenario import scenario_from_dict

    manifest = Path(directory) / MANIFEST
    try:
        data = _read_manifest(manifest)
    except GlobalcoopError as exc:  # the runs are still there: report them, say why no definitions
        warnings.warn(str(exc), stacklevel=2)
        return {}
    if not data:
        return {}
    for p in data.get("plugins", []):
        try:
            _import_plugins((Plugin(p["name"], p.get("path"), p.get("version", "")),))
        except (GlobalcoopError, KeyError, TypeError) as exc:
            warnings.warn(f"{manifest}: plugin {p!r} could not be imported: {exc}", stacklevel=2)
    out = {}
    for name, d in (data.get("scenarios") or {}).items():
        try:
            out[name] = scenario_from_dict(dict(d), source=f"{manifest} (scenario {name!r})")
        except (GlobalcoopError, TypeError, AttributeError) as exc:
            warnings.warn(f"{manifest}: scenario {name!r} cannot be rebuilt: {exc}", stacklevel=2)
    return out


def _plan(exp: Experiment, out: Path, manifest: Path, runs: Path, force: bool) -> dict:
    """Check the directory against the experiment; what must be moved before the run (nothing is moved here)."""
    old = None
    try:
        old = _read_manifest(manifest)
    except ValueError:
        if not force:
            raise
    scan = scan_runs(runs)
    foreign = _foreign(exp, scan.records)
    other = (old is not None and old.get("fingerprint") != exp.fingerprint) or bool(foreign)
    if other and not force:
        what = (
            f"holds runs of a different experiment ({old.get('source')})"
            if old is not None and old.get("fingerprint") != exp.fingerprint
            else f"holds {len(foreign)} run record(s) that do not belong to this experiment "
            f"(e.g. {foreign[0].get('experiment')!r}, budget {foreign[0].get('budget')})"
        )
        raise GlobalcoopError(f"{out}: {what}; use another --out, or --force to set the old runs aside and start anew")
    return {"set_aside": bool(force and (other or (old is None and scan.records)) and runs.exists()),
            "rejected": scan.rejected}  # fmt: skip


def _keep_rejected_aside(runs: Path, rejected: list[tuple[int, str, str]]) -> None:
    """Append the non-record lines to ``runs.jsonl.rejected`` and rewrite the runs file without them."""
    import warnings

    aside = runs.with_name(runs.name + ".rejected")
    with open(aside, "a", encoding="utf-8") as fh:
        for no, line, why in rejected:
            fh.write(line if line.endswith("\n") else line + "\n")
            warnings.warn(f"{runs}:{no}: not a run record ({why}); kept aside in {aside.name}", stacklevel=3)
        fh.flush()
        os.fsync(fh.fileno())
    drop = {no for no, _, _ in rejected}
    lines = runs.read_text(encoding="utf-8", errors="replace").splitlines(keepends=True)
    atomic_write(runs, "".join(line for no, line in enumerate(lines, start=1) if no not in drop))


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


def _execute(exp: Experiment, todo: list[RunSpec], n_jobs: int, backend: str) -> Iterator[dict]:
    tols = {"ineq_tol": exp.ineq_tol, "eq_tol": exp.eq_tol}
    calls = (
        joblib.delayed(run_one)(
            exp.name,
            exp.scenarios[s.scenario],
            s,
            exp.budget,
            exp.methods[s.method],
            tols,
            exp.fingerprint,
            exp.objective,
        )
        for s in todo
    )
    if not todo:
        return iter(())
    if backend == "loky" and n_jobs == 1:
        return (fn(*a, **k) for fn, a, k in calls)
    kw = {"n_jobs": n_jobs if backend == "loky" else -1, "return_as": "generator_unordered"}
    if backend == "loky":
        # idle workers exit after this; it bounds how long they outlive a coordinator killed by SIGKILL
        # and each worker watches its coordinator from the start, so that a SIGKILL of it ends them too
        kw |= {
            "backend": "loky",
            "idle_worker_timeout": LOKY_IDLE_TIMEOUT,
            "initializer": _worker_init,
            "initargs": (os.getpid(), exp.plugins),
        }
    return joblib.Parallel(**kw)(calls)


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


# ---------------------------------------------------------------------- CLI
