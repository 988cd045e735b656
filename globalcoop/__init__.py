"""globalcoop: global optimisation of trajectories for cooperative localisation."""

from .evaluator import VIOLATION_COLUMNS, CostEvaluator, Rollout
from .optimize import Result, methods, minimize
from .problem import FunctionProblem, TrajectoryProblem
from .scenario import Scenario, ScenarioError, get_scenario, load_scenario, make_formation, scenario_names

__version__ = "0.1.0"

__all__ = [
    "CostEvaluator",
    "FunctionProblem",
    "Result",
    "TrajectoryProblem",
    "methods",
    "minimize",
    "Rollout",
    "Scenario",
    "ScenarioError",
    "VIOLATION_COLUMNS",
    "get_scenario",
    "load_scenario",
    "make_formation",
    "scenario_names",
]
