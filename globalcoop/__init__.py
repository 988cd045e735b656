"""globalcoop: global optimisation of trajectories for cooperative localisation."""

from .evaluator import VIOLATION_COLUMNS, CostEvaluator, Rollout
from .montecarlo import Validation, validate
from .optimize import Result, methods, minimize
from .problem import FunctionProblem, TrajectoryProblem
from .scenario import Scenario, ScenarioError, get_scenario, load_scenario, make_formation, scenario_names
from .targets import best_known
from .testbed import families, instances

__version__ = "0.1.0"

__all__ = [
    "VIOLATION_COLUMNS",
    "CostEvaluator",
    "FunctionProblem",
    "Result",
    "Rollout",
    "Scenario",
    "ScenarioError",
    "TrajectoryProblem",
    "Validation",
    "best_known",
    "families",
    "get_scenario",
    "instances",
    "load_scenario",
    "make_formation",
    "methods",
    "minimize",
    "scenario_names",
    "validate",
]
