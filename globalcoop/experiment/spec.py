"""The experiment file: its fields, one check each, and the validated :class:`Experiment` with its grid.

An experiment is scenario x initial guess x method x constraint mode x seed
(the README's "Experiment files"). :func:`load_experiment` reads the
``[experiment]`` table through :data:`FIELDS`, a table of one checker per
field, in the order in which a field may rely on an earlier one (plugins
first: they register the methods and scenarios named after them). What the
runs depend on, and nothing of how they are executed, makes the
:attr:`Experiment.fingerprint` that a run directory is checked against.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import check_name, choice, field_error, integer, number
from .._checks import path as as_path
from ..catalogue import expand_problem_names, get_problem
from ..errors import ExperimentError, GlobalcoopError
from ..optimize.registry import did_you_mean, method_spec, parse_options
from ..optimize.registry import methods as registered_methods
from ..robots.evaluator import CostEvaluator
from ..robots.montecarlo import check_settings
from ..robots.problem import CONSTRAINT_MODES, EQ_TOL, INEQ_TOL, OBJECTIVES, TrajectoryProblem
from ..robots.scenario import Scenario, load_scenario, read_toml, resolve_scenarios, scenario_names
from ..robots.testbed import families
from .plugins import Plugin, load_plugin
from .store import RUN_KEY

__all__ = [
    "FIELDS",
    "OWN",
    "START",
    "Experiment",
    "ExperimentError",
    "RunSpec",
    "check_scheduler_address",
    "fingerprint",
    "load_experiment",
]

#: The keys an ``[experiment]`` table (or :class:`Experiment`) may have.
_KEYS = frozenset(
    "name scenarios problems guesses methods constraints seeds seed budget budget_per_dim n_jobs backend scheduler "
    "ineq_tol eq_tol plugins objective baseline counterparts subsets coco_log timeout_s".split()
)

_REQUIRED = ("methods", "seeds")
#: The mode of a problem that is not a trajectory problem: its own constraints, as it declares them.
OWN = "own"
#: The start of a problem that is not a trajectory problem: its own, else a random point from the seed.
START = "start"


#: Limits of one experiment file: past them a grid or its records would not fit a machine.
MAX_SEEDS = 10_000


MAX_RUNS = 1_000_000


MAX_BUDGET = 10**9


def _name(v) -> str:
    return check_name(v, "'name'")


def _scheduler(v) -> str:
    try:
        return check_scheduler_address(v)
    except GlobalcoopError as exc:
        raise GlobalcoopError(f"'scheduler': {exc}") from None


#: The experiment file's scalar fields: field -> (check(value) -> value, default when absent).
_SCALARS: dict[str, tuple] = {
    "name": (_name, None),
    "budget": (lambda v: integer(v, "'budget'", 1, MAX_BUDGET), None),
    "budget_per_dim": (lambda v: integer(v, "'budget_per_dim'", 1, MAX_BUDGET), None),
    "seed": (lambda v: integer(v, "'seed'", 0, 2**63 - 1), 0),
    "n_jobs": (lambda v: integer(v, "'n_jobs'", 1, 1024), 1),
    "backend": (lambda v: choice(v, "'backend'", ("loky", "dask")), "loky"),
    "scheduler": (_scheduler, None),
    # absent: each problem's own rule (BatchProblem.tolerance_source); set: the same for every problem
    "ineq_tol": (lambda v: number(v, "'ineq_tol'", 0.0), None),
    "eq_tol": (lambda v: number(v, "'eq_tol'", 0.0), None),
    "coco_log": (lambda v: _flag(v, "'coco_log'"), False),
    "timeout_s": (lambda v: number(v, "'timeout_s' (seconds a run)", 0.0, above=True), None),
}


def _flag(v, what: str) -> bool:
    if not isinstance(v, bool):
        raise GlobalcoopError(f"{what}: must be true or false, got {v!r}")
    return v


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


@dataclass(frozen=True, init=False)
class Experiment:
    """An experiment: problems x guesses x methods x constraint modes x seeds, checked as it is made.

    Build one in Python with the file's fields as keywords, or read a file
    with :func:`load_experiment`; a file and the equal ``Experiment`` have the
    same :attr:`fingerprint` and give the same records. Every field is
    checked at construction, as the file's are (:data:`FIELDS`); a bad one
    raises :class:`ExperimentError` naming it.

    Parameters
    ----------
    name : str
    methods : list of str, or dict of str to dict
        Method names, or names mapped to their options.
    budget : int
        Evaluations a run.
    seeds : int or list of int
        A count (seeds derived from ``seed``) or the seeds themselves.
    problems, scenarios : list of str, optional
        Catalogue names (:func:`~globalcoop.get_problem`): scenarios, family
        instances and ranges, scenario files, ``coco:`` ids and ranges,
        ``pymoo:`` names, registered problems; ``scenarios`` takes trajectory
        problems only. At least one of the two.
    guesses : list of str, or dict of str to list, optional
        Initial guesses of the trajectory problems (default ``["straight"]``).
    constraints : list of str, optional
        Modes of the trajectory problems (default ``["repair"]``); the others
        run with their own constraints (mode ``"own"``).
    subsets : dict of str to list of str, optional
        Methods that run on part of the problems only: method -> problem
        names (as in ``problems``; a method not named runs on every problem).
    baseline : str, optional
        The method the report compares the others with (default: ``slsqp``
        where the experiment has it, else none).
    counterparts : dict of str to str, optional
        Pairs of methods the report tests against each other, such as a
        wrapped library and the library called directly (method -> its
        counterpart); both must be methods of the experiment.
    coco_log : bool, optional
        Log every run on a COCO problem with cocoex's observer as well, into
        ``OUT/coco/<method>/``, for ``python -m cocopp`` (default false).
    timeout_s : float, optional
        Seconds of wall time a run's method may take (no limit by default); a
        run that overruns is recorded as failed, and the grid goes on.
    seed, n_jobs, backend, scheduler, ineq_tol, eq_tol, plugins, objective
        As in the file (the README's "Files").
    source : str
        Where it was read from, for messages (``"<python>"`` when built here).
    folder : path, optional
        Where relative scenario files and plugins are looked for (default: the current directory).

    Examples
    --------
    >>> import globalcoop as gc
    >>> exp = gc.Experiment(name="taste", problems=["case1", "pymoo:ackley"], methods=["cmaes", "de"], seeds=2,
    ...                     budget=300)
    >>> len(exp.grid()), exp.problems, exp.fingerprint == gc.Experiment(**exp.fields()).fingerprint
    (8, ('pymoo:ackley',), True)
    """

    name: str
    scenarios: dict[str, Scenario]
    guesses: dict[str, tuple[str, ...]]
    methods: dict[str, dict[str, Any]]
    constraints: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int | None
    n_jobs: int
    backend: str
    scheduler: str | None
    source: str
    fingerprint: str
    #: Strict feasibility for every problem; None: each problem's own rule (the trajectory model's 1e-8 and
    #: 1e-4 m, pymoo's, COCO's, the generic one: see :attr:`~globalcoop.BatchProblem.tolerance_source`).
    ineq_tol: float | None = None
    eq_tol: float | None = None
    plugins: tuple[Plugin, ...] = ()
    #: :class:`TrajectoryProblem`'s objective and its Monte-Carlo settings; empty for the planned objective.
    objective: dict[str, Any] = field(default_factory=dict)
    #: Problems that are not trajectory problems, by their catalogue names (:func:`~globalcoop.get_problem`):
    #: each runs with its own constraints (mode ``"own"``) from its own start (guess ``"start"``).
    problems: tuple[str, ...] = ()
    #: Evaluations a run per variable (COCO's budgets): a run of a d-variable problem gets ``budget_per_dim * d``.
    budget_per_dim: int | None = None
    #: Methods that run on part of the problems only: method -> the problems' names.
    subsets: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: The report's baseline method, or None for its default.
    baseline: str | None = None
    #: Pairs of methods the report tests against each other: method -> counterpart.
    counterparts: dict[str, str] = field(default_factory=dict)
    #: Log runs on COCO problems with cocoex's observer too (``OUT/coco/<method>/``).
    coco_log: bool = False
    #: Seconds a run's method may take (:func:`~globalcoop.minimize`'s ``timeout_s``), or None.
    timeout_s: float | None = None

    def __init__(self, *, source: str = "<python>", folder: str | Path | None = None, **fields: Any) -> None:
        unknown = sorted(set(fields) - _KEYS)
        fail = field_error(ExperimentError, source)
        if unknown:
            raise fail(unknown[0], _unknown_key(unknown[0]))
        table = {k: v for k, v in fields.items() if v is not None}
        missing = [k for k in _REQUIRED if k not in table]
        if missing:
            raise fail(missing[0], "missing")
        r = _Reading(source, Path.cwd() if folder is None else Path(folder), table, fail)
        for key, check in FIELDS:
            r.checked[key] = check(r)
        c, scalars = r.checked, r.checked["scalars"]
        if scalars["name"] is None:
            raise fail("name", "missing")
        if (scalars["budget"] is None) == (scalars["budget_per_dim"] is None):
            both = "give either budget (evaluations a run) or budget_per_dim (this x a problem's dimension), not both"
            raise fail("budget", both if scalars["budget"] else "missing")
        cells = (  # an upper bound where subsets leave cells out
            (sum(len(c["guesses"][s]) for s in c["scenarios"]) * len(c["constraints"]) + len(c["problems"]))
            * len(c["methods"])
            * len(c["seeds"])
        )
        if cells > MAX_RUNS:
            raise fail("seeds", f"the grid has {cells} runs; at most {MAX_RUNS} in one experiment")
        values = {
            "name": scalars["name"],
            "scenarios": c["scenarios"],
            "guesses": c["guesses"],
            "methods": {m: dict(o) for m, o in c["methods"].items()},
            "constraints": tuple(c["constraints"]),
            "seeds": tuple(c["seeds"]),
            "budget": scalars["budget"],
            "budget_per_dim": scalars["budget_per_dim"],
            "n_jobs": scalars["n_jobs"],
            "backend": scalars["backend"],
            "scheduler": scalars["scheduler"],
            "source": source,
            "ineq_tol": scalars["ineq_tol"],
            "eq_tol": scalars["eq_tol"],
            "plugins": tuple(c["plugins"]),
            "objective": c["objective"],
            "problems": c["problems"],
            "subsets": c["subsets"],
            "baseline": c["roles"]["baseline"],
            "counterparts": c["roles"]["counterparts"],
            "coco_log": scalars["coco_log"],
            "timeout_s": scalars["timeout_s"],
        }
        for k, v in values.items():
            object.__setattr__(self, k, v)
        if self.budget_per_dim is not None:  # the cap holds for the product too, checked before anything runs
            largest = max(map(self.budget_of, self.grid()), default=0)
            if largest > MAX_BUDGET:
                raise fail(
                    "budget_per_dim",
                    f"{self.budget_per_dim} x {largest // self.budget_per_dim} variables "
                    f"is more than {MAX_BUDGET:.0e} evaluations a run",
                )
        object.__setattr__(self, "_fields", dict(table))
        object.__setattr__(self, "fingerprint", fingerprint(self.identity()))

    def fields(self) -> dict[str, Any]:
        """The fields this experiment was made from (as keywords of :class:`Experiment`)."""
        return dict(self._fields)

    def identity(self, scenarios: dict[str, dict] | None = None) -> dict[str, Any]:
        """What the runs depend on, not how they are executed: a changed one refuses to resume.

        ``scenarios``: scenario definitions to use instead of this experiment's
        own (as a run directory's manifest holds them).
        """
        identity = {
            "name": self.name,
            "scenarios": scenarios if scenarios is not None else {k: v.to_dict() for k, v in self.scenarios.items()},
            "guesses": self.guesses,
            "methods": self.methods,
            "constraints": list(self.constraints),
            "seeds": list(self.seeds),
            "budget": self.budget,
        }
        if self.budget_per_dim is not None:  # a fixed budget leaves older fingerprints as they were
            identity["budget_per_dim"] = self.budget_per_dim
        tols = {k: v for k, v in (("ineq_tol", self.ineq_tol), ("eq_tol", self.eq_tol)) if v is not None}
        if tols and tols != {"ineq_tol": INEQ_TOL, "eq_tol": EQ_TOL}:  # each problem's own: older ones as they were
            identity |= tols
        if self.plugins:
            identity["plugins"] = [p.name for p in self.plugins]
        if self.objective:  # the planned objective leaves older fingerprints as they were
            identity["objective"] = self.objective
        if self.problems:  # scenarios alone leave older fingerprints as they were
            identity["problems"] = list(self.problems)
        if self.timeout_s is not None:  # no limit leaves older fingerprints as they were
            identity["timeout_s"] = self.timeout_s
        if self.subsets:  # every method on every problem leaves older fingerprints as they were
            identity["subsets"] = {m: list(p) for m, p in self.subsets.items()}
        return identity

    def budget_of(self, spec: RunSpec) -> int:
        """The evaluations a run of cell ``spec`` may spend: ``budget``, or ``budget_per_dim`` x its dimension."""
        if self.budget_per_dim is None:
            return self.budget
        sc = self.scenarios.get(spec.scenario)
        d = TrajectoryProblem.dimension(sc, spec.constraints) if sc is not None else _dimension(spec.scenario)
        return self.budget_per_dim * d

    def grid(self) -> list[RunSpec]:
        """Every run, in a stable order; guesses a scenario does not offer, and cells out of a subset, are skipped."""

        def runs(m: str, problem: str) -> bool:
            return m not in self.subsets or problem in self.subsets[m]

        return [
            RunSpec(s, g, m, c, seed)
            for s, sc in self.scenarios.items()
            for g in self.guesses[s]
            if g in sc.guess_names()
            for m in self.methods
            if runs(m, s)
            for c in self.constraints
            for seed in self.seeds
        ] + [
            RunSpec(p, START, m, OWN, seed)
            for p in self.problems
            for m in self.methods
            if runs(m, p)
            for seed in self.seeds
        ]


def _unknown_key(key: str) -> str:
    """The message for a key an experiment does not have: the closest known ones, then every known key."""
    return f"unknown key{did_you_mean(key, _KEYS)} (known: {', '.join(sorted(_KEYS))})"


@functools.lru_cache(maxsize=4096)
def _dimension(name: str) -> int:
    """The number of variables of a catalogue problem (built once per name and process)."""
    return get_problem(name).n_var


@dataclass
class _Reading:
    """One experiment file while its fields are checked: the raw table and the fields checked so far."""

    source: str
    folder: Path
    table: dict[str, Any]
    fail: Callable[[str, str], ExperimentError]
    checked: dict[str, Any] = field(default_factory=dict)

    def names(self, field: str, value) -> list[str]:
        """A non-empty list of names (one name alone counts as a list of one, a tuple as a list)."""
        if isinstance(value, str):
            value = [value]
        if isinstance(value, tuple):
            value = list(value)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.fail(field, f"expected a non-empty list of names, got {value!r}")
        return value


def _plugins(r: _Reading) -> list[Plugin]:
    plugins = []
    for name in r.names("plugins", r.table["plugins"]) if "plugins" in r.table else []:
        try:
            plugins.append(load_plugin(name, r.folder))
        except GlobalcoopError as exc:
            raise r.fail("plugins", str(exc)) from None
    return plugins


def _scenarios(r: _Reading) -> dict[str, Scenario]:
    if "scenarios" not in r.table and "problems" not in r.table:
        raise r.fail("problems", "missing (or 'scenarios')")
    scenarios: dict[str, Scenario] = {}
    problems: list[str] = []
    for key in ("scenarios", "problems"):
        for s in r.names(key, r.table[key]) if key in r.table else []:
            try:
                found = _resolve_scenarios(s, r.folder, problems=key == "problems")
                for sc in found:
                    if isinstance(sc, Scenario):
                        CostEvaluator(sc)  # computable: a finite cost at the straight guess (raises ScenarioError)
            except ValueError as exc:
                raise r.fail(key, str(exc)) from None
            for sc in found:
                name = sc.name if isinstance(sc, Scenario) else sc
                if name in scenarios or name in problems:
                    raise r.fail(key, f"two problems named {name!r}")
                if isinstance(sc, Scenario):
                    scenarios[name] = sc
                else:
                    problems.append(name)
    r.checked["problems"] = tuple(problems)
    return scenarios


def _guesses(r: _Reading) -> dict[str, tuple[str, ...]]:
    scenarios = r.checked["scenarios"]
    raw = r.table.get("guesses", ["straight"])
    if isinstance(raw, dict):  # per scenario: [experiment.guesses] case2 = ["straight", ...]
        extra = sorted(set(raw) - set(scenarios))
        if extra:
            raise r.fail("guesses", f"names no scenario of this experiment: {extra[0]!r}")
        guesses = {s: tuple(r.names("guesses", raw.get(s, ["straight"]))) for s in scenarios}
    else:
        guesses = dict.fromkeys(scenarios, tuple(r.names("guesses", raw)))
    for s, gs in guesses.items():
        for g in gs:
            if g not in scenarios[s].guess_names():
                if isinstance(raw, dict) or not any(g in sc.guess_names() for sc in scenarios.values()):
                    raise r.fail(
                        "guesses",
                        f"scenario {s!r} offers no initial guess {g!r} ({', '.join(scenarios[s].guess_names())})",
                    )
    return guesses


def _methods(r: _Reading) -> dict[str, dict[str, Any]]:
    meths = r.table["methods"]
    if isinstance(meths, str):  # one name, as for every list field
        meths = [meths]
    if isinstance(meths, (list, tuple)) and meths:  # names, and inline tables {name = "de", popsize = 8}
        listed: dict[str, dict[str, Any]] = {}
        for m in meths:
            if isinstance(m, dict) and isinstance(m.get("name"), str):
                name, opts = m["name"], {k: v for k, v in m.items() if k != "name"}
            elif isinstance(m, str):
                name, opts = m, {}
            else:
                raise r.fail("methods", f"expected a method name or a table with its 'name' and options, got {m!r}")
            if name in listed:
                raise r.fail("methods", f"method {name!r} is listed twice")
            listed[name] = opts
        meths = listed
    if not isinstance(meths, dict) or not meths:
        raise r.fail(
            "methods",
            "expected a list of names (or of {name = ..., option = ...} tables) or a table of "
            "[experiment.methods.NAME] option tables",
        )
    for m, opts in meths.items():
        try:  # registered, or a name a library's registry resolves ("nevergrad:DE")
            spec = method_spec(m)
        except ValueError:
            raise r.fail(
                "methods",
                f"unknown method {m!r}{did_you_mean(m, registered_methods())} (registered: "
                f"{', '.join(registered_methods())})",
            ) from None
        if not spec.available():
            raise r.fail("methods", f"method {m!r} needs {spec.library}, which is not installed: {spec.install()}")
        if not isinstance(opts, dict):
            raise r.fail("methods", f"options of {m!r} must be a table")
        try:
            parse_options(m, opts)
        except ValueError as exc:
            raise r.fail("methods", str(exc)) from None
    return meths


def _constraints(r: _Reading) -> list[str]:
    constraints = r.names("constraints", r.table.get("constraints", ["repair"]))
    for c in constraints:
        if c not in CONSTRAINT_MODES:
            raise r.fail("constraints", f"unknown mode {c!r} (choose from {', '.join(CONSTRAINT_MODES)})")
    return constraints


#: The ``[experiment.objective]`` table's keys besides ``kind``, with their checks' names.
MC_KEYS = ("trials", "filter", "tracking", "seed")


def _objective(r: _Reading) -> dict[str, Any]:
    """The checked ``[experiment.objective]`` table: ``{}`` for the planned objective, else its settings."""
    table, fail = r.table.get("objective", {}), r.fail
    if not isinstance(table, dict):
        raise fail("objective", f"expected a table (kind = 'monte-carlo', trials = ..., ...), got {table!r}")
    unknown = sorted(set(table) - {"kind", *MC_KEYS})
    if unknown:
        raise fail(
            "objective",
            f"unknown key {unknown[0]!r}{did_you_mean(unknown[0], ('kind', *MC_KEYS))} "
            f"(known: kind, {', '.join(MC_KEYS)})",
        )
    kind = table.get("kind", "planned")
    if kind not in OBJECTIVES:
        raise fail("objective", f"kind: must be one of {', '.join(OBJECTIVES)}, got {kind!r}")
    if kind != "monte-carlo" and len(table) > ("kind" in table):
        raise fail("objective", f"{sorted(set(table) - {'kind'})[0]}: only for kind = 'monte-carlo'")
    if kind == "planned":
        return {}
    if r.checked["problems"] or not r.checked["scenarios"]:
        raise fail("objective", f"kind = {kind!r} is for trajectory problems only (scenarios)")
    if kind in ("perturbed", "unscented"):
        return {"objective": kind}
    need = max(3 * sc.n_robots + 1 for sc in r.checked["scenarios"].values())
    try:  # the trials bound of the largest scenario holds for every one
        return {"objective": kind} | check_settings(need, **{k: table.get(k) for k in MC_KEYS})
    except GlobalcoopError as exc:
        raise fail("objective", str(exc)) from None


def _subsets(r: _Reading) -> dict[str, tuple[str, ...]]:
    """``[experiment.subsets]``: method -> the problems it runs on, each named as under ``problems``."""
    table = r.table.get("subsets", {})
    if not isinstance(table, dict):
        raise r.fail("subsets", f"expected a table of method = [problem, ...], got {table!r}")
    known = list(r.checked["scenarios"]) + list(r.checked["problems"])
    out = {}
    for m, names in table.items():
        if m not in r.checked["methods"]:
            raise r.fail("subsets", f"{m!r} is not a method of this experiment{did_you_mean(m, r.checked['methods'])}")
        chosen: list[str] = []
        for entry in r.names(f"subsets.{m}", names):
            try:
                found = [
                    sc.name if isinstance(sc, Scenario) else sc
                    for sc in _resolve_scenarios(entry, r.folder, problems=True)
                ]
            except ValueError as exc:
                raise r.fail("subsets", f"{m}: {exc}") from None
            missing = [n for n in found if n not in known]
            if missing:
                raise r.fail("subsets", f"{m}: {missing[0]!r} is not a problem of this experiment")
            chosen += [n for n in found if n not in chosen]
        out[m] = tuple(n for n in known if n in chosen)  # the experiment's order
    return out


def _roles(r: _Reading) -> dict[str, Any]:
    """``baseline`` and ``counterparts``: methods of this experiment in the report's comparisons."""
    methods = r.checked["methods"]

    def method(v, what: str) -> str:
        if not isinstance(v, str) or v not in methods:
            raise r.fail(
                what,
                f"{v!r} is not a method of this experiment{did_you_mean(str(v), methods)} "
                f"(methods: {', '.join(methods)})",
            )
        return v

    baseline = method(r.table["baseline"], "baseline") if "baseline" in r.table else None
    table = r.table.get("counterparts", {})
    if not isinstance(table, dict):
        raise r.fail("counterparts", f"expected a table of method = counterpart, got {table!r}")
    pairs = {method(a, "counterparts"): method(b, "counterparts") for a, b in table.items()}
    same = [a for a, b in pairs.items() if a == b]
    if same:
        raise r.fail("counterparts", f"{same[0]!r} is paired with itself")
    return {"baseline": baseline, "counterparts": pairs}


def _scalars(r: _Reading) -> dict[str, Any]:
    """The scalar fields, one check each (table: ``_SCALARS``); a check's message names its field."""
    try:
        return {k: check(r.table[k]) if k in r.table else default for k, (check, default) in _SCALARS.items()}
    except GlobalcoopError as exc:
        raise ExperimentError(f"{r.source}: field {exc}") from None


def _seeds(r: _Reading) -> list[int]:
    seeds = r.table["seeds"]
    if isinstance(seeds, list):
        if not 0 < len(seeds) <= MAX_SEEDS:
            raise r.fail("seeds", f"expected a count up to {MAX_SEEDS} or a non-empty list of seeds, got {seeds!r}")
        try:
            seeds = [integer(s, "'seeds'", 0, 2**63 - 1) for s in seeds]
        except GlobalcoopError as exc:
            raise ExperimentError(f"{r.source}: field {exc}") from None
    else:  # a count: independent seeds derived from the root seed
        try:
            count = integer(seeds, "'seeds'", 1, MAX_SEEDS)
        except GlobalcoopError as exc:
            raise ExperimentError(f"{r.source}: field {exc} (a count, or a list of seeds)") from None
        seeds = [int(s) for s in np.random.SeedSequence(r.checked["scalars"]["seed"]).generate_state(count)]
    if len(set(seeds)) != len(seeds):
        raise r.fail("seeds", "repeated seeds")
    return seeds


#: The experiment file's checks, in order: each reads its fields from the raw table and may use the
#: results of the checks before it (``plugins`` first: they register what the later fields name).
FIELDS: tuple[tuple[str, Callable[[_Reading], Any]], ...] = (
    ("plugins", _plugins),
    ("scenarios", _scenarios),
    ("guesses", _guesses),
    ("methods", _methods),
    ("constraints", _constraints),
    ("objective", _objective),
    ("scalars", _scalars),
    ("seeds", _seeds),
    ("subsets", _subsets),
    ("roles", _roles),
)


def load_experiment(path: str | Path) -> Experiment:
    """Read and check an experiment file (format in the README): the :class:`Experiment` it defines.

    Raises
    ------
    ExperimentError
        Naming the file and the field.
    """
    path = as_path(path)
    src = str(path)
    data = read_toml(path, "experiment", ExperimentError)
    if set(data) != {"experiment"} or not isinstance(data["experiment"], dict):
        raise ExperimentError(f"{src}: expected a single [experiment] table")
    table = dict(data["experiment"])
    unknown = sorted(set(table) - _KEYS)  # first: a misspelt key is also a missing one
    if unknown:
        raise field_error(ExperimentError, src)(unknown[0], _unknown_key(unknown[0]))
    if "name" not in table:
        table["name"] = path.stem
    return Experiment(source=src, folder=path.parent, **table)


def fingerprint(identity: dict[str, Any]) -> str:
    """The 16 hex digits that name an experiment's :meth:`~Experiment.identity`."""
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]


def _resolve_scenarios(entry: str, folder: Path, problems: bool = False) -> list[Scenario | str]:
    """What one ``scenarios`` (or ``problems``) entry names: scenarios, or (for ``problems``) catalogue names.

    A built-in scenario, a family instance or range, or a TOML file are
    scenarios; under ``problems``, any other name :func:`~globalcoop.get_problem`
    knows (``coco:`` ids and ranges, ``pymoo:`` names, registered problems)
    stands for itself, checked by building the problem once.
    """
    found = resolve_scenarios(entry)
    if found is not None:
        return found
    if entry.endswith(".toml"):
        return [load_scenario((folder / entry).resolve())]
    if problems:
        names = expand_problem_names(entry)
        for name in names:
            get_problem(name)
        return names
    spellings = [*scenario_names(), *(f"{f}-{part}-0" for f in families() for part in ("train", "test"))]
    raise GlobalcoopError(
        f"unknown scenario {entry!r}{did_you_mean(entry, spellings)} (built-in: {', '.join(scenario_names())}; "
        "a family instance such as "
        f"'crossing-test-0' or range 'crossing-test-0..4', families: {', '.join(families())}; or a .toml path)"
    )
