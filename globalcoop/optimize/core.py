"""Former home of the optimiser core, kept so that older imports work: see :mod:`globalcoop.optimize`.

``Result``, ``Objective`` and ``Options`` live in
:mod:`globalcoop.optimize.base`, the registry in
:mod:`globalcoop.optimize.registry` and ``minimize`` in
:mod:`globalcoop.optimize.minimize`.
"""

from .base import (  # noqa: F401
    GRADIENT_COST,
    BudgetExhausted,
    IntermediateResult,
    MethodFailed,
    Objective,
    Options,
    Result,
    Status,
    StopRun,
)
from .minimize import minimize  # noqa: F401
from .registry import (  # noqa: F401
    MethodSpec,
    method_spec,
    method_summary,
    methods,
    parse_options,
    register,
    register_method,
    register_prefix,
)
from .restoration import restoration_reserve  # noqa: F401
from .space import reflect  # noqa: F401
