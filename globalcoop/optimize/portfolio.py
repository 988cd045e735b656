"""``auto``: one method that picks, for a user who does not know which to pick.

This first version chooses from what is known before the run (whether the
problem has constraints, its dimension) and hands the whole budget, the
generator and the start point to the method it picks: its run is that
method's run, evaluation for evaluation. Every rule, and the training data
it was read from, is in :class:`AutoOptions`; nothing was chosen on what the
findings report (``bbob`` instances 1 to 3, the paper cases, the test
instances).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import GlobalcoopError
from .base import Objective, Options
from .registry import method_spec, register

__all__ = ["AutoOptions", "auto_choice"]


@dataclass(frozen=True)
class AutoOptions(Options):
    """Options of ``auto``: which method it runs, by the problem's constraints and dimension.

    constrained : the method for a problem with constraints (every trajectory
        problem, in either mode, and a function with ``ineq`` or ``eq``).
        ``mbh`` (basin hopping on SLSQP) was chosen on training problems
        only (``experiments/auto_train.py``, ``results/tuning/auto-constrained.csv``):
        on ``bbob-constrained`` instances 2 to 4 of the nine one-constraint
        objectives in 2-D and 5-D at 1,000 x d it reached 0.916 / 0.728 of
        the targets (over the best run of any candidate), against
        ``slsqp-multistart`` 0.922 / 0.675, ``de`` 0.807 / 0.744, ``sa``
        0.880 / 0.614 and ``cmaes`` 0.737 / 0.546; on the families'
        ``-train-0`` instances (2 seeds, 20,000 evaluations) its median gap
        to the best run was 0.058 nats, against 0.149, 0.835, 0.221 and
        0.433.
    small, large : the method for an unconstrained problem of at most
        ``small_dim`` variables, and of more. ``de`` (L-SHADE) and ``cmaes``
        (BIPOP-aCMA), from the training runs that chose their own defaults
        (``results/tuning/``, ``bbob`` instances 4 to 15 at 1,000 x d):
        L-SHADE reached 0.905 of the targets in 2-D and 0.717 in 5-D against
        CMA-ES's 0.811 and 0.663, and 0.523 / 0.363 in 10 / 20-D against
        0.642 / 0.551.
    small_dim : the largest dimension given to ``small``: 7, between the 5
        where L-SHADE still led on the training instances and the 10 where it
        no longer did (no dimension between them was run).
    """

    constrained: str = "mbh"
    small: str = "de"
    large: str = "cmaes"
    small_dim: int = 7

    _ranges: ClassVar[dict] = {"small_dim": (0, None)}

    def _check(self) -> None:
        for field in ("constrained", "small", "large"):
            name = getattr(self, field)
            if name == "auto":
                raise GlobalcoopError(f"{field}: auto cannot pick itself")
            try:
                spec = method_spec(name)
            except GlobalcoopError as exc:
                raise GlobalcoopError(f"{field}: {exc}") from None
            if not spec.available():
                raise GlobalcoopError(f"{field}: {name} needs {spec.library}, which is not installed: {spec.install()}")


def auto_choice(problem, opts: AutoOptions | None = None) -> str:
    """The method ``auto`` runs on ``problem`` (a :class:`~globalcoop.BatchProblem`), by the rules of ``opts``."""
    opts = opts or AutoOptions()
    if problem.n_constraints > 0:
        return opts.constrained
    return opts.small if problem.n_var <= opts.small_dim else opts.large


@register("auto", AutoOptions, "picks a method from the problem's constraints and dimension (mbh, de or cmaes) "
          "and gives it the whole budget")  # fmt: skip
def _auto(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: AutoOptions):
    name = auto_choice(obj.problem, opts)
    spec = method_spec(name)
    nit, message = spec.solve(obj, x0, rng, spec.options())
    return nit, f"auto ran {name}: {message}" if message else f"auto ran {name}"
