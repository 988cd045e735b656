"""globalcoop: global optimisation of trajectories for cooperative localisation."""

from .errors import ExperimentError, GlobalcoopError, ScenarioError
from .evaluator import VIOLATION_COLUMNS, CostEvaluator, Gradient, Rollout, compiled_available
from .montecarlo import Validation, validate
from .optimize import (
    BatchEvaluation,
    BatchProblem,
    BudgetExhausted,
    FunctionProblem,
    IntermediateResult,
    Objective,
    Options,
    Result,
    SmoothConstraints,
    Status,
    as_problem,
    methods,
    minimize,
    register_method,
)
from .problem import TrajectoryProblem
from .scenario import (
    Scenario,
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
    "BatchEvaluation",
    "BatchProblem",
    "BudgetExhausted",
    "CostEvaluator",
    "ExperimentError",
    "FunctionProblem",
    "GlobalcoopError",
    "Gradient",
    "IntermediateResult",
    "Objective",
    "Options",
    "Result",
    "Rollout",
    "Scenario",
    "ScenarioError",
    "SmoothConstraints",
    "Status",
    "TrajectoryProblem",
    "Validation",
    "as_problem",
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
