"""Every public function and constructor: an argument of the wrong type is one GlobalcoopError naming it.

A table of valid calls, one per public callable; each argument in turn is
replaced by a value of a wrong type, and the call must raise
:class:`globalcoop.GlobalcoopError` (a ``ValueError``) whose message names that
argument, never a bare ``TypeError``, ``AttributeError`` or a traceback from
deep inside.
"""

from __future__ import annotations

import inspect
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pymoo.problems import get_problem as pymoo_problem

import globalcoop as gc

CASE1 = gc.get_scenario("case1")
U1 = CASE1.initial_guess("straight")


@dataclass(frozen=True)
class NoOptions(gc.Options):
    """No options."""


def sphere(X):
    return (np.asarray(X) ** 2).sum(axis=1)


class Opaque:
    """A value of no type any argument takes."""

    def __repr__(self) -> str:
        return "<opaque>"


TINY = gc.Experiment(name="x", scenarios=["case1"], methods=["sa"], seeds=1, budget=10)
PAPER = Path(__file__).parents[1] / "results" / "paper"
NEVER_WRITTEN = Path(tempfile.gettempdir()) / "globalcoop-api-types-never-written"

# name -> (callable, valid keyword arguments); every keyword is swept
CALLS = {
    "as_problem": (
        lambda problem, **kw: gc.as_problem(problem, **kw),
        {"problem": sphere, "bounds": ([-1, -1], [1, 1])},
    ),
    "best_known": (gc.best_known, {"name": "case1"}),
    "from_pymoo": (gc.from_pymoo, {"problem": pymoo_problem("ackley", n_var=2), "name": "ack"}),
    "get_problem": (gc.get_problem, {"name": "pymoo:ackley", "constraints": None}),
    "get_scenario": (gc.get_scenario, {"name": "case1"}),
    "instances": (gc.instances, {"family": "line", "count": 2, "seed": 0, "split": "test"}),
    "load_experiment": (gc.load_experiment, {"path": "nonexistent.toml"}),
    "load_scenario": (gc.load_scenario, {"path": "nonexistent.toml"}),
    "make_formation": (gc.make_formation, {"n": 2, "m": 3, "shape": "circle", "seed": 0}),
    "method_options": (gc.method_options, {"name": "cmaes"}),
    "option": (gc.option, {"default": 1, "low": 0, "high": 2, "open_low": False, "choices": None, "doc": "x"}),
    "replan": (
        gc.replan,
        {
            "scenario": CASE1,
            "U": U1,
            "segment": 0,
            "estimate": np.ravel(CASE1.starts),
            "covariance": CASE1.P0,
            "method": "slsqp",
            "budget": 0,
            "seed": 0,
            "options": None,
        },
    ),
    "minimize": (
        gc.minimize,
        {
            "problem": sphere,
            "method": "sa",
            "budget": 20,
            "seed": 0,
            "bounds": ([-1, -1], [1, 1]),
            "n_jobs": 1,
            "x0": None,
            "options": None,
            "ineq_tol": None,
            "eq_tol": None,
            "restore": True,
            "callback": None,
            "timeout_s": None,
        },
    ),
    "register_guess": (gc.register_guess, {"name": "api-types-guess", "maker": lambda sc: U1, "replace": True}),
    "register_method": (
        gc.register_method,
        {"name": "api-types-method", "options": NoOptions, "summary": "x", "replace": True},
    ),
    "register_problem": (gc.register_problem, {"name": "api-types-problem", "factory": lambda: None, "replace": True}),
    "register_scenario": (
        gc.register_scenario,
        {"name": "api-types-scenario", "factory": lambda: CASE1, "replace": True},
    ),
    "to_pymoo": (gc.to_pymoo, {"problem": gc.FunctionProblem(sphere, ([-1, -1], [1, 1]))}),
    "validate": (
        gc.validate,
        {
            "scenario": CASE1,
            "U": U1,
            "trials": 12,
            "seed": 0,
            "n_jobs": 1,
            "tracking": False,
            "filter": "ekf",
            "bootstrap": 10,
        },
    ),
    "FunctionProblem": (gc.FunctionProblem, {"f": sphere, "bounds": ([-1, -1], [1, 1]), "name": "f"}),
    "TrajectoryProblem": (gc.TrajectoryProblem, {"scenario": CASE1, "constraints": "repair"}),
    "CostEvaluator": (gc.CostEvaluator, {"scenario": CASE1}),
    "plan_then_refine": (
        gc.plan_then_refine,
        {
            "problem": gc.TrajectoryProblem(CASE1, objective="perturbed"),
            "budget": 40,
            "seed": 0,
            "plan_share": 0.5,
            "plan_method": "sa",
            "refine_method": "sa",
            "plan_options": None,
            "refine_options": None,
            "x0": None,
        },
    ),
    "best_run": (gc.best_run, {"directory": PAPER, "scenario": "case1", "objective": "planned"}),
    "run_experiment": (
        gc.run_experiment,
        {
            "exp": TINY,
            "out": NEVER_WRITTEN,
            "force": False,
            "quiet": True,
            "n_jobs": 1,
            "backend": None,
            "scheduler": None,
            "seeds": None,
        },
    ),
    "Experiment": (gc.Experiment, {"name": "x", "scenarios": ["case1"], "methods": ["sa"], "seeds": 1, "budget": 10}),
}

# arguments whose callable is not called at once (the call it would make is where it is checked)
DEFERRED = {("register_guess", "maker"), ("register_problem", "factory"), ("register_scenario", "factory")}
# a path of the wrong type is its own test below (the valid call's file does not exist)
SKIP = {("load_experiment", "path"), ("load_scenario", "path"), ("option", "default")}  # any default is a default
# calls whose valid form would do real work or register a name: the sweep alone calls them
NOT_CALLED = {
    "load_experiment",
    "load_scenario",
    "run_experiment",
    "register_guess",
    "register_problem",
    "register_scenario",
}

CASES = [(f, arg) for f, (_, kw) in CALLS.items() for arg in kw if (f, arg) not in DEFERRED | SKIP]


def test_every_public_function_is_in_the_table():
    public = {n for n in gc.__all__ if inspect.isfunction(getattr(gc, n))}
    missing = public - set(CALLS) - {"compiled_available", "families", "methods", "problem_names", "scenario_names"}
    assert not missing, missing


@pytest.mark.parametrize("function", sorted(set(CALLS) - NOT_CALLED))
def test_the_valid_calls_are_valid(function):
    """Each sweep starts from a call that works: an error in it is the wrong argument's doing."""
    fn, kwargs = CALLS[function]
    fn(**kwargs)


@pytest.mark.parametrize(("function", "argument"), CASES, ids=[f"{f}-{a}" for f, a in CASES])
def test_a_wrong_type_is_one_error_naming_the_argument(function, argument):
    fn, kwargs = CALLS[function]
    with pytest.raises(gc.GlobalcoopError) as err:
        fn(**{**kwargs, argument: Opaque()})
    assert argument in str(err.value), str(err.value)
    assert not NEVER_WRITTEN.exists()


@pytest.mark.parametrize("function", ["load_experiment", "load_scenario"])
def test_a_path_of_the_wrong_type_is_one_error(function):
    with pytest.raises(gc.GlobalcoopError, match="path"):
        getattr(gc, function)(Opaque())


def test_from_pymoo_refuses_what_is_not_a_pymoo_problem():
    with pytest.raises(gc.GlobalcoopError, match="problem"):
        gc.from_pymoo(Opaque())


# a near miss of the right type's neighbour: a number for a name, a string for a count, 1 for a flag
NEAR = {str: 5, int: "2", bool: 1, float: "1.0"}
NEAR_CASES = [(f, a) for f, a in CASES if type(CALLS[f][1][a]) in NEAR]


@pytest.mark.parametrize(("function", "argument"), NEAR_CASES, ids=[f"{f}-{a}" for f, a in NEAR_CASES])
def test_a_near_miss_of_the_type_is_refused_too(function, argument):
    fn, kwargs = CALLS[function]
    with pytest.raises(gc.GlobalcoopError) as err:
        fn(**{**kwargs, argument: NEAR[type(kwargs[argument])]})
    assert argument in str(err.value), str(err.value)
