"""globalcoop: global optimisation of trajectories for cooperative localisation, and a batched black-box toolkit.

The public names below are loaded on first use (PEP 562), by layer:
``import globalcoop.optimize`` (or ``gc.minimize`` on a function of your
own) loads the optimiser alone, and the first robot name (``gc.Scenario``,
``gc.get_scenario``, ...) loads the whole domain, with its registrations
(the families' instance names, a scenario as a problem). See
docs/architecture.md.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._moved import install as _install_moved
from .errors import ExperimentError, GlobalcoopError, ScenarioError  # noqa: F401  (in __all__)

_install_moved()  # the former module paths (globalcoop.scenario, globalcoop.runner, ...) still import, with a warning

__version__ = "0.1.0"

#: The optimiser's public names: loading them loads :mod:`globalcoop.optimize` only.
_OPTIMIZE = (
    "BatchEvaluation",
    "BatchProblem",
    "BudgetExhausted",
    "FunctionProblem",
    "IntermediateResult",
    "Objective",
    "Optimizer",
    "Options",
    "Result",
    "SmoothConstraints",
    "Status",
    "as_problem",
    "from_pymoo",
    "method_options",
    "methods",
    "minimize",
    "option",
    "register_method",
    "to_pymoo",
)
#: The domain's public names, by module: the first of them loads every module listed here.
_DOMAIN = {
    "catalogue": ("get_problem", "problem_names", "register_problem"),
    "robots.evaluator": ("VIOLATION_COLUMNS", "CostEvaluator", "Gradient", "Rollout", "compiled_available"),
    "robots.montecarlo": ("Validation", "validate"),
    "robots.problem": ("TrajectoryProblem",),
    "robots.scenario": (
        "Scenario",
        "get_scenario",
        "load_scenario",
        "make_formation",
        "register_guess",
        "register_scenario",
        "scenario_names",
    ),
    "robots.targets": ("best_known",),
    "robots.refine": ("plan_then_refine",),
    "robots.replan": ("Replanner", "replan"),
    "robots.testbed": ("families", "instances"),
}
#: The experiment's public names (the layer above the domain).
_EXPERIMENT = ("Experiment", "best_run", "load_experiment", "run_experiment")
_HOME = (
    {name: "optimize" for name in _OPTIMIZE}
    | {n: mod for mod, names in _DOMAIN.items() for n in names}
    | dict.fromkeys(_EXPERIMENT, "experiment")
)

__all__ = sorted(["ExperimentError", "GlobalcoopError", "ScenarioError", *_HOME])


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        try:  # a subpackage or module by attribute: gc.report, gc.montecarlo
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    if home != "optimize":
        for module in _DOMAIN:  # the domain as a whole: its modules register into one another
            importlib.import_module(f"{__name__}.{module}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # for type checkers and IDEs: the names as if imported eagerly
    from .catalogue import get_problem, problem_names, register_problem  # noqa: F401
    from .experiment import Experiment, best_run, load_experiment, run_experiment  # noqa: F401
    from .optimize import (  # noqa: F401
        BatchEvaluation,
        BatchProblem,
        BudgetExhausted,
        FunctionProblem,
        IntermediateResult,
        Objective,
        Optimizer,
        Options,
        Result,
        SmoothConstraints,
        Status,
        as_problem,
        from_pymoo,
        method_options,
        methods,
        minimize,
        option,
        register_method,
        to_pymoo,
    )
    from .robots.evaluator import VIOLATION_COLUMNS, CostEvaluator, Gradient, Rollout, compiled_available  # noqa: F401
    from .robots.montecarlo import Validation, validate  # noqa: F401
    from .robots.problem import TrajectoryProblem  # noqa: F401
    from .robots.refine import plan_then_refine  # noqa: F401
    from .robots.replan import Replanner, replan  # noqa: F401
    from .robots.scenario import (  # noqa: F401
        Scenario,
        get_scenario,
        load_scenario,
        make_formation,
        register_guess,
        register_scenario,
        scenario_names,
    )
    from .robots.targets import best_known  # noqa: F401
    from .robots.testbed import families, instances  # noqa: F401
