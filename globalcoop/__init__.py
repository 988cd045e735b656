"""globalcoop: global optimisation of trajectories for cooperative localisation."""

from .errors import GlobalcoopError
from .evaluator import VIOLATION_COLUMNS, CostEvaluator, Gradient, Rollout, compiled_available
from .montecarlo import Validation, validate
from .optimize import IntermediateResult, Options, Result, Status, methods, minimize, register_method
from .problem import FunctionProblem, TrajectoryProblem
from .scenario import (
    Scenario,
    ScenarioError,
    get_scenario,
    load_scenario,
    make_formation,
    register_guess,
    register_scenario,
    scenario_names,
)
from .targets import best_known
from .testbed import families, instances

__version__ = "0.1.0"

__all__ = [
    "VIOLATION_COLUMNS",
    "CostEvaluator",
    "FunctionProblem",
    "GlobalcoopError",
    "Gradient",
    "IntermediateResult",
    "Options",
    "Result",
    "Rollout",
    "Scenario",
    "ScenarioError",
    "Status",
    "TrajectoryProblem",
    "Validation",
    "best_known",
    "compiled_available",
    "families",
    "get_scenario",
    "instances",
    "load_scenario",
    "make_formation",
    "methods",
    "minimize",
    "register_guess",
    "register_method",
    "register_scenario",
    "scenario_names",
    "validate",
]
