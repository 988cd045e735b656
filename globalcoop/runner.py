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
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import joblib
import numpy as np
from threadpoolctl import threadpool_limits

from .evaluator import CostEvaluator
from .optimize import minimize
from .optimize.core import methods as registered_methods
from .optimize.core import parse_options
from .problem import CONSTRAINT_MODES, EQ_TOL, INEQ_TOL, TrajectoryProblem
from .scenario import Scenario, ScenarioError, get_scenario, load_scenario, read_toml, scenario_names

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
}
_REQUIRED = ("scenarios", "methods", "constraints", "seeds", "budget")


class ExperimentError(ValueError):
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


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (format in the README); raises :class:`ExperimentError`."""
    path = Path(path)
    src = str(path)

    def fail(field: str, msg: str) -> ExperimentError:
        return ExperimentError(f"{src}: field '{field}': {msg}")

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

    scenarios: dict[str, Scenario] = {}
    for s in str_list("scenarios", e["scenarios"]):
        if s in scenario_names():
            sc = get_scenario(s)
        elif s.endswith(".toml"):
            try:
                sc = load_scenario((path.parent / s).resolve())
            except ScenarioError as exc:
                raise ExperimentError(f"{src}: field 'scenarios': {exc}") from None
        else:
            raise fail(
                "scenarios", f"unknown scenario {s!r} (built-in: {', '.join(scenario_names())}, or a .toml path)"
            )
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
        if m not in known:
            raise fail("methods", f"unknown method {m!r} (registered: {', '.join(known)})")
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

    root = e.get("seed", 0)
    if isinstance(root, bool) or not isinstance(root, int) or root < 0:
        raise fail("seed", f"root seed must be a non-negative integer, got {root!r}")
    seeds = e["seeds"]
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds > 0:
        # a count: independent seeds derived from the root seed
        seeds = [int(s) for s in np.random.SeedSequence(root).generate_state(seeds)]
    elif not (isinstance(seeds, list) and seeds and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
        raise fail("seeds", f"expected a positive count or a list of integers, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise fail("seeds", "repeated seeds")

    budget = e["budget"]
    if isinstance(budget, bool) or not isinstance(budget, int) or budget <= 0:
        raise fail("budget", f"must be a positive integer, got {budget!r}")
    n_jobs = e.get("n_jobs", 1)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
        raise fail("n_jobs", f"must be a positive integer, got {n_jobs!r}")
    backend = e.get("backend", "loky")
    if backend not in ("loky", "dask"):
        raise fail("backend", f"must be 'loky' or 'dask', got {backend!r}")
    scheduler = e.get("scheduler")
    if scheduler is not None and not isinstance(scheduler, str):
        raise fail("scheduler", f"expected an address string like 'tcp://host:8786', got {scheduler!r}")
    name = e.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise fail("name", f"must be a non-empty string, got {name!r}")
    tols = {}
    for key, default in (("ineq_tol", INEQ_TOL), ("eq_tol", EQ_TOL)):
        v = e.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise fail(key, f"must be a finite number >= 0, got {v!r}")
        tols[key] = float(v)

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
    fingerprint = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]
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
    )


# --------------------------------------------------------------------- runs
def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for pkg in ("globalcoop", "numpy", "scipy", "cma", "pymoo", "joblib"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _jsonable(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def run_one(
    exp_name: str,
    scenario: Scenario,
    spec: RunSpec,
    budget: int,
    options: dict,
    tolerances: dict[str, float] | None = None,
) -> dict:
    """One run as a flat record; a method that raises is recorded with its ``error``, never raised.

    ``feasible`` in the record is the strict test with ``tolerances``
    (``ineq_tol``, ``eq_tol``; the defaults of :class:`TrajectoryProblem`), and
    ``violations`` holds the largest violation of each constraint kind.
    """
    tolerances = dict(tolerances or {})
    U0 = scenario.initial_guess(spec.guess)
    base = {
        "experiment": exp_name,
        "scenario": spec.scenario,
        "guess": spec.guess,
        "method": spec.method,
        "constraints": spec.constraints,
        "seed": spec.seed,
        "budget": budget,
        "options": options,
        "initial_cost": _jsonable(CostEvaluator(scenario).cost(U0)),
        "versions": _versions(),
    }
    try:
        with threadpool_limits(1):  # runs may be parallel: no nested BLAS threads
            prob = TrajectoryProblem(scenario, spec.constraints, **tolerances)
            r = minimize(prob, spec.method, budget=budget, seed=spec.seed, x0=prob.from_full(U0), options=options)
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
    except Exception as exc:  # recorded, and the batch carries on
        rec = {
            "fun": None, "feasible": False, "success": False, "message": "", "nfev": 0, "njev": 0, "nit": 0,
            "max_violation": None, "violations": {}, "wall_time": 0.0, "x": None, "history": [],
            "error": f"{type(exc).__name__}: {exc}",
        }  # fmt: skip
    return base | rec


def read_runs(path: str | Path) -> list[dict]:
    """Complete records of a runs file; a partial last line (a killed run) is ignored."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines(keepends=True):
        if not line.endswith("\n"):
            break  # partial last line
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _drop_partial_tail(path: Path) -> None:
    if not path.exists():
        return
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end != len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)


@contextlib.contextmanager
def _dask_backend(scheduler: str):
    try:
        from distributed import Client
    except ImportError:
        raise ValueError('backend "dask" needs the optional extra: pip install "globalcoop[dask]"') from None
    try:
        client = Client(scheduler, timeout="5s")
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"scheduler {scheduler!r} is unreachable: {exc}") from None
    try:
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
) -> dict[str, int]:
    """Run (or resume) every run of ``exp`` not yet recorded in ``out/runs.jsonl``.

    Returns
    -------
    dict with ``total``, ``done_before`` and ``ran``.
    """
    out = Path(out)
    backend = backend or exp.backend
    scheduler = scheduler or exp.scheduler
    n_jobs = n_jobs or exp.n_jobs
    if backend == "dask" and not scheduler:
        raise ValueError(f"{exp.source}: field 'scheduler': backend 'dask' needs a scheduler address (or --scheduler)")
    manifest = out / MANIFEST
    runs = out / RUNS_FILE
    if manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("fingerprint") != exp.fingerprint:
            if not force:
                raise ValueError(
                    f"{out}: holds runs of a different experiment ({old.get('source')}); "
                    "use another --out, or --force to set the old runs aside and start anew"
                )
            if runs.exists():
                runs.rename(runs.with_name(f"{RUNS_FILE}.{time.strftime('%Y%m%d-%H%M%S')}"))
    # validated: now (and only now) write
    with contextlib.ExitStack() as stack:
        if backend == "dask":
            stack.enter_context(_dask_backend(scheduler))
        out.mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps({"fingerprint": exp.fingerprint, "source": exp.source, "name": exp.name}) + "\n")
        _drop_partial_tail(runs)
        done = {record_key(r) for r in read_runs(runs)}
        grid = exp.grid()
        todo = [s for s in grid if s.key not in done]
        ran = 0
        best: dict[str, float] = {}
        bar = _Progress(len(grid), len(grid) - len(todo), quiet)
        with open(runs, "a", encoding="utf-8") as fh:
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


def _execute(exp: Experiment, todo: list[RunSpec], n_jobs: int, backend: str) -> Iterator[dict]:
    tols = {"ineq_tol": exp.ineq_tol, "eq_tol": exp.eq_tol}
    calls = (
        joblib.delayed(run_one)(exp.name, exp.scenarios[s.scenario], s, exp.budget, exp.methods[s.method], tols)
        for s in todo
    )
    if not todo:
        return iter(())
    if backend == "loky" and n_jobs == 1:
        return (fn(*a, **k) for fn, a, k in calls)
    kw = {"n_jobs": n_jobs if backend == "loky" else -1, "return_as": "generator_unordered"}
    if backend == "loky":
        kw["backend"] = "loky"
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
def _cmd_run(args) -> int:
    exp = load_experiment(args.experiment)
    if args.n_jobs is not None and args.n_jobs < 1:
        raise ValueError(f"--n-jobs: must be a positive integer, got {args.n_jobs}")
    stats = run_experiment(
        exp,
        args.out,
        force=args.force,
        quiet=args.quiet,
        n_jobs=args.n_jobs,
        backend="dask" if args.scheduler else None,
        scheduler=args.scheduler,
    )
    print(
        f"{exp.name}: {stats['ran']} run(s) done now, {stats['done_before']} already recorded, "
        f"{stats['total']} in the grid -> {Path(args.out) / RUNS_FILE}"
    )
    return 0


def add_commands(sub) -> None:
    """Register ``run`` (and the report's commands) on the CLI."""
    p = sub.add_parser("run", help="run (or resume) an experiment file into a directory")
    p.add_argument("experiment", help="experiment TOML file")
    p.add_argument("--out", required=True, help="directory for runs.jsonl")
    p.add_argument("--force", action="store_true", help="run a changed experiment into DIR, setting old runs aside")
    p.add_argument("--quiet", action="store_true", help="plain log lines instead of a progress bar")
    p.add_argument("--n-jobs", type=int, default=None, help="parallel runs (default: the file's n_jobs)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address; implies backend dask")
    p.set_defaults(func=_cmd_run)
