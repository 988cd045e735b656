"""Pluggable optimisers on one evaluation budget: ``minimize(problem, method, budget=..., seed=...)``.

The bottom of the optimiser layer: it imports nothing of the robots' domain
(scenario, evaluator, model, simulation). Its modules:

- :mod:`~globalcoop.optimize.problem`: the problem contract (:class:`BatchProblem`);
- :mod:`~globalcoop.optimize.base`: the budgeted :class:`Objective`, :class:`Result`, :class:`Options`;
- :mod:`~globalcoop.optimize.registry`: :func:`register_method`, :func:`methods`;
- :mod:`~globalcoop.optimize.minimize`: :func:`minimize`;
- :mod:`~globalcoop.optimize.space`, :mod:`~globalcoop.optimize.restoration`: shared by the methods;
- :mod:`~globalcoop.optimize.constraints`: scipy's constraint forms;
- :mod:`~globalcoop.optimize.ecosystem`: pymoo's and COCO's problems in, any problem out to pymoo;
- the methods: :mod:`~globalcoop.optimize.evolution`, :mod:`~globalcoop.optimize.shade`,
  :mod:`~globalcoop.optimize.annealing`,
  :mod:`~globalcoop.optimize.gradient`, :mod:`~globalcoop.optimize.peers`.

Importing this package registers every built-in method, so the registry is
complete before any lookup.
"""

from . import annealing, coordinate, evolution, gradient, peers, portfolio, shade  # noqa: F401  (registration)
from .asktell import Optimizer
from .base import (
    GRADIENT_COST,
    BudgetExhausted,
    IntermediateResult,
    MethodFailed,
    Objective,
    Options,
    Result,
    Status,
    StopRun,
    TimeLimitReached,
)
from .ecosystem import coco_problem, from_pymoo, to_pymoo
from .minimize import minimize, start_point
from .options import option
from .problem import EQ_TOL, INEQ_TOL, BatchEvaluation, BatchProblem, FunctionProblem, SmoothConstraints, as_problem
from .registry import (
    MethodSpec,
    method_options,
    method_spec,
    method_summary,
    methods,
    register_method,
    register_prefix,
)

__all__ = [
    "EQ_TOL",
    "GRADIENT_COST",
    "INEQ_TOL",
    "BatchEvaluation",
    "BatchProblem",
    "BudgetExhausted",
    "FunctionProblem",
    "IntermediateResult",
    "MethodFailed",
    "MethodSpec",
    "Objective",
    "Optimizer",
    "Options",
    "Result",
    "SmoothConstraints",
    "Status",
    "StopRun",
    "TimeLimitReached",
    "as_problem",
    "coco_problem",
    "from_pymoo",
    "method_options",
    "method_spec",
    "method_summary",
    "methods",
    "minimize",
    "option",
    "register_method",
    "register_prefix",
    "start_point",
    "to_pymoo",
]


def __getattr__(name: str):
    if name == "register":  # the former name of register_method: warns, from the registry
        from . import registry

        return registry.register
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
