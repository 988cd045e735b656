"""One cell of an experiment's grid as a value: :class:`Cell`, what its run depends on, and its identity.

A cell is everything one run depends on: the problem (a scenario's
definition, or a catalogue name), the guess, the method and its options, the
constraint mode, the seed, the budget, the strict tolerances, the objective
and the time limit; and what its record says besides (the experiment, its
fingerprint, its plugins, where COCO's logs go). The runner builds the cells
of a grid (:meth:`Cell.of`), hands each to :func:`~globalcoop.experiment.execute.run_cell`,
and keeps a record only while its cell's :meth:`Cell.identity` is the same.

The identity is versioned (:data:`IDENTITY_VERSION`). Version 1 leaves out
what was added after the first records with its default (no time limit, the
trajectory model's tolerances, the planned objective), so that the records of
every committed experiment keep the identity they were written with; a
version 2 would name every field and say its version, and a record would
then be read by the version it carries.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

from ..catalogue import get_problem
from ..optimize.problem import EQ_TOL, INEQ_TOL
from ..robots.scenario import Scenario
from .plugins import Plugin
from .spec import OWN, Experiment, RunSpec, fingerprint

__all__ = ["IDENTITY_VERSION", "Cell", "cell_tolerances", "problem_tolerances", "record_cell"]

#: The version of :meth:`Cell.identity` this code writes (records without one are version 1).
IDENTITY_VERSION = 1


@dataclass(frozen=True)
class Cell:
    """One run of a grid: what it depends on (its identity) and what its record names besides.

    Attributes
    ----------
    experiment, fingerprint : str
        The experiment's name and fingerprint, which the record keeps.
    problem : Scenario or str
        The scenario, or a problem's catalogue name.
    spec : RunSpec
        The grid's key: problem name, guess, method, constraint mode, seed.
    budget : int
    options : dict
        The method's options.
    tolerances : dict
        The experiment's strict tolerances, where it sets them (else empty:
        each problem's own rule holds).
    rule : dict
        The tolerances the run is held to (``ineq_tol``, ``eq_tol``): those
        set, else the problem's own rule; part of the identity.
    objective : dict
        The trajectory problem's objective and its settings (empty: planned).
    timeout_s : float or None
    coco_log : str or None
        The folder COCO's logs go under, if the experiment logs them.
    plugins : tuple of Plugin
    """

    experiment: str
    fingerprint: str | None
    problem: Scenario | str
    spec: RunSpec
    budget: int
    options: dict[str, Any] = field(default_factory=dict)
    tolerances: dict[str, float] = field(default_factory=dict)
    rule: dict[str, float] = field(default_factory=lambda: {"ineq_tol": INEQ_TOL, "eq_tol": EQ_TOL})
    objective: dict[str, Any] = field(default_factory=dict)
    timeout_s: float | None = None
    coco_log: str | None = None
    plugins: tuple[Plugin, ...] = ()

    @classmethod
    def of(cls, exp: Experiment, spec: RunSpec, coco_log: str | None = None) -> Cell:
        """The cell ``spec`` of ``exp``'s grid; ``coco_log``: the folder for COCO's logs, if ``exp.coco_log``."""
        tolerances = {k: v for k, v in (("ineq_tol", exp.ineq_tol), ("eq_tol", exp.eq_tol)) if v is not None}
        return cls(
            exp.name,
            exp.fingerprint,
            exp.scenarios.get(spec.scenario, spec.scenario),
            spec,
            exp.budget_of(spec),
            exp.methods[spec.method],
            tolerances,
            cell_tolerances(exp, spec),
            exp.objective,
            exp.timeout_s,
            coco_log if exp.coco_log else None,
            exp.plugins,
        )

    def identity(self) -> dict[str, Any]:
        """What the run depends on, as the dict :attr:`id` hashes (version :data:`IDENTITY_VERSION`)."""
        problem = self.problem.to_dict() if isinstance(self.problem, Scenario) else self.problem
        return _identity(problem, self.spec, self.options, self.budget, self.rule, self.objective, self.timeout_s)

    @functools.cached_property
    def id(self) -> str:
        """The identity as 16 hex digits; a record keeps it (``cell``)."""
        return fingerprint(self.identity())


def _identity(problem, spec: RunSpec, options: dict, budget, rule: dict, objective: dict, timeout_s=None) -> dict:
    """Version 1: what was added after the first records enters only where it is not its default."""
    d = {
        "problem": problem,
        "guess": spec.guess,
        "method": spec.method,
        "options": options,
        "constraints": spec.constraints,
        "seed": spec.seed,
        "budget": budget,
    }
    if timeout_s is not None:
        d["timeout_s"] = timeout_s
    if rule != {"ineq_tol": INEQ_TOL, "eq_tol": EQ_TOL}:
        d |= rule
    if objective:
        d["objective"] = objective
    return d


@functools.lru_cache(maxsize=4096)
def problem_tolerances(name: str) -> tuple[float, float]:
    """A catalogue problem's own strict tolerances ``(ineq_tol, eq_tol)``, by its kind's rule.

    A tolerance on constraints the problem does not have changes nothing, so
    it reads as the trajectory model's (:data:`INEQ_TOL`, :data:`EQ_TOL`): the
    cells of unconstrained problems keep the identity they had before each
    kind of problem had its own rule.
    """
    prob = get_problem(name)
    return (prob.ineq_tol if prob.n_ieq else INEQ_TOL), (prob.eq_tol if prob.n_eq else EQ_TOL)


def cell_tolerances(exp: Experiment, spec: RunSpec) -> dict[str, float]:
    """The strict tolerances cell ``spec`` runs under: the experiment's where set, else its problem's own rule.

    A cell's identity holds them, so a run made under another rule (the
    rule of a problem's kind changed, or the experiment's) is run again.
    """
    own = (INEQ_TOL, EQ_TOL) if spec.scenario in exp.scenarios else problem_tolerances(spec.scenario)
    return {
        "ineq_tol": own[0] if exp.ineq_tol is None else exp.ineq_tol,
        "eq_tol": own[1] if exp.eq_tol is None else exp.eq_tol,
    }


def record_cell(record: dict, scenarios: dict[str, dict], rule: dict[str, float] | None = None) -> str | None:
    """A record's cell: its own ``cell``, or for a record written before cells, rebuilt from what it says.

    ``scenarios``: the run directory's scenario definitions (its manifest's).
    ``rule``: the strict tolerances ``{"ineq_tol", "eq_tol"}`` the record ran
    under; by default the trajectory model's, under which every record
    written before cells was made.
    """
    if "cell" in record:
        return record["cell"]
    problem = scenarios.get(record["scenario"], record["scenario"] if record.get("constraints") == OWN else None)
    if problem is None:
        return None
    objective = (
        {"objective": record["objective"]} | (record.get("objective_options") or {}) if record.get("objective") else {}
    )
    spec = RunSpec(record["scenario"], record["guess"], record["method"], record["constraints"], record["seed"])
    return fingerprint(
        _identity(
            problem,
            spec,
            record.get("options") or {},
            record.get("budget"),
            rule or {"ineq_tol": INEQ_TOL, "eq_tol": EQ_TOL},
            objective,
        )
    )
