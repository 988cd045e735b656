"""Pluggable optimisers on one evaluation budget: ``minimize(problem, method, budget=..., seed=...)``."""

from .core import GRADIENT_COST, BudgetExhausted, Objective, Result, method_summary, methods, minimize, register

__all__ = [
    "GRADIENT_COST",
    "BudgetExhausted",
    "Objective",
    "Result",
    "method_summary",
    "methods",
    "minimize",
    "register",
]
