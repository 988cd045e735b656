"""Pluggable optimisers on one evaluation budget: ``minimize(problem, method, budget=..., seed=...)``.

Importing this package registers every built-in method, so the registry is
complete before any lookup.
"""

from . import annealing, evolution, gradient, peers  # noqa: F401  (registration: after the core)
from .core import (
    GRADIENT_COST,
    BudgetExhausted,
    IntermediateResult,
    Objective,
    Options,
    Result,
    Status,
    method_summary,
    methods,
    minimize,
    register,
    register_method,
)

__all__ = [
    "GRADIENT_COST",
    "BudgetExhausted",
    "IntermediateResult",
    "Objective",
    "Options",
    "Result",
    "Status",
    "method_summary",
    "methods",
    "minimize",
    "register",
    "register_method",
]
