"""Former home of the optimiser core, kept so that older imports work: see :mod:`globalcoop.optimize`.

``Result``, ``Objective`` and ``Options`` live in
:mod:`globalcoop.optimize.base`, the registry in
:mod:`globalcoop.optimize.registry` and ``minimize`` in
:mod:`globalcoop.optimize.minimize`.
"""

import warnings

warnings.warn(
    "globalcoop.optimize.core is gone in the next release: import from globalcoop.optimize (or its base, "
    "registry and minimize modules)",
    DeprecationWarning,
    stacklevel=2,
)

from .base import (  # noqa: E402, F401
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
from .minimize import minimize  # noqa: E402, F401
from .registry import (  # noqa: E402, F401
    MethodSpec,
    method_spec,
    method_summary,
    methods,
    parse_options,
    register_method,
    register_prefix,
)
from .registry import register_method as register  # noqa: E402, F401
from .restoration import restoration_reserve  # noqa: E402, F401
from .space import reflect  # noqa: E402, F401
