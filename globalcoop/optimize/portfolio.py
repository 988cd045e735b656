"""``auto``: one method that picks, for a user who does not know which to pick.

It chooses from what is known before the run (whether the problem has
constraints, its dimension) and hands the whole budget, the generator and
the start point to the method it picks: its run is that method's run,
evaluation for evaluation. A schedule (``lead``: one method on a share of
the budget, then the chosen one from the best point) is an option, not the
default, which the training runs did not support. Every rule, and the training data
it was read from, is in :class:`AutoOptions`; nothing was chosen on what the
findings report (``bbob`` instances 1 to 3, the paper cases, the test
instances).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GlobalcoopError
from .base import BudgetExhausted, Objective, Options
from .options import option
from .registry import method_spec, register_method

__all__ = ["AutoOptions", "auto_choice"]


#: The text of ``AutoOptions``'s ``small``, ``large``.
_AUTOOPTIONS_SMALL = (
    "the method for an unconstrained problem of at most ``small_dim`` variables, and of more. "
    "``de`` (L-SHADE) and ``cmaes`` (BIPOP-aCMA), from the training runs that chose their own "
    "defaults (``results/tuning/``, ``bbob`` instances 4 to 15 at 1,000 x d): L-SHADE reached "
    "0.905 of the targets in 2-D and 0.717 in 5-D against CMA-ES's 0.811 and 0.663, and 0.523 / "
    "0.363 in 10 / 20-D against 0.642 / 0.551."
)


@dataclass(frozen=True)
class AutoOptions(Options):
    """Options of ``auto``: which method it runs, by the problem's constraints and dimension."""

    constrained: str = option(
        "mbh",
        doc=(
            "the method for a problem with constraints (every trajectory problem, in either mode, and a "
            "function with ``ineq`` or ``eq``). ``mbh`` (basin hopping on SLSQP) was chosen on training "
            "problems only (``experiments/auto_train.py``, ``results/tuning/auto-constrained.csv``): on "
            "``bbob-constrained`` instances 2 to 4 of the nine one-constraint objectives in 2-D and 5-D "
            "at 1,000 x d it reached 0.916 / 0.728 of the targets (over the best run of any candidate), "
            "against ``slsqp-multistart`` 0.922 / 0.675, ``de`` 0.807 / 0.744, ``sa`` 0.880 / 0.614 and "
            "``cmaes`` 0.737 / 0.546; on the families' ``-train-0`` instances (2 seeds, 20,000 "
            "evaluations) its median gap to the best run was 0.058 nats, against 0.149, 0.835, 0.221 and "
            "0.433."
        ),
    )
    small: str = option("de", doc=_AUTOOPTIONS_SMALL)
    large: str = option("cmaes", doc=_AUTOOPTIONS_SMALL)
    small_dim: int = option(
        7,
        low=0,
        doc=(
            "the largest dimension given to ``small``: 7, between the 5 where L-SHADE still led on the "
            "training instances and the 10 where it no longer did (no dimension between them was run)."
        ),
    )
    lead: str = option(
        "none",
        doc=(
            "a method run first, on ``lead_share`` of the budget, before ``large`` (which then starts "
            'from the best point found so far) on a problem that ``large`` gets; ``"none"`` (the '
            "default): ``large`` alone, on the whole budget. On ``bbob`` instances 4 to 6 in 10-D and "
            "20-D at 1,000 x d (``experiments/tune_methods.py auto``, "
            "``results/tuning/auto-lead-i04-06.csv``), ``de`` first on a tenth of the budget changed "
            "CMA-ES's share of the targets by +0.018 / +0.014 (95% bootstrap intervals over the 72 "
            "problems [-0.016, +0.063] and [-0.023, +0.053]: not told from noise), and on a fifth to a "
            "half by -0.011 to -0.130; so no lead is the default."
        ),
    )
    lead_share: float = option(
        0.2, low=0, high=1, open_low=True, doc="the share of the budget ``lead`` gets, in (0, 1)."
    )

    def _check(self) -> None:
        if self.lead_share >= 1:
            raise GlobalcoopError(
                f"lead_share: must be below 1 (the rest is the chosen method's), got {self.lead_share}"
            )
        for field in ("constrained", "small", "large", "lead"):
            name = getattr(self, field)
            if field == "lead" and name == "none":
                continue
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


@register_method(
    "auto",
    AutoOptions,
    "picks a method from the problem's constraints and dimension (mbh, de or cmaes) and gives it the whole budget",
)
def _auto(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: AutoOptions):
    name = auto_choice(obj.problem, opts)
    spec = method_spec(name)
    if opts.lead == "none" or name != opts.large:
        nit, message = spec.solve(obj, x0, rng, spec.options())
        return nit, f"auto ran {name}: {message}" if message else f"auto ran {name}"
    # a schedule: the lead on its share, then the large problem's method from the best point, on the rest
    lead = method_spec(opts.lead)
    first, second = rng.spawn(2)
    share = max(1, int(opts.lead_share * obj.remaining))
    nit = 0
    with obj.limit(obj.nfev + share):
        try:
            nit, _ = lead.solve(obj, x0, first, lead.options())
        except BudgetExhausted:  # the lead's share is spent: the schedule goes on
            pass
    best = obj.best
    start = x0 if best is None else best[0]  # a point of the decision space, as evaluated
    more, message = spec.solve(obj, np.clip(start, obj.lower, obj.upper), second, spec.options())
    return nit + more, f"auto ran {opts.lead} ({share} evaluations), then {name}: {message}"
