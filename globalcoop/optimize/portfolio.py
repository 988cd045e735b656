"""``auto``: one method that picks, for a user who does not know which to pick.

It chooses from what is known before the run (whether the problem has
constraints, its dimension) and, for a problem of more than ``small_dim``
variables without constraints, from two probes during it. The first asks
whether the problem is separable (:func:`~globalcoop.optimize.coordinate.separability_probe`,
``d`` to ``3 d`` evaluations). A separable problem goes to ``coordinate``,
which solves it one coordinate at a time, and what is left of the budget to
``large`` from the best point. Any other meets the second, which asks
whether it has few large basins (:func:`~globalcoop.optimize.gradient.basin_probe`:
``slsqp-multistart``'s first local searches, on at most a quarter of the
budget): if so, restarting local searches (``slsqp-multistart``) gets the
rest of the budget, else ``large`` gets it from the run's start, with a
larger first population where the probe's searches saw plateaus (they all
stopped at once on a zero gradient, ``plateau_popsize``), a rugged landscape
(two long searches ended in basins of their own, ``rugged_popsize``) or a
rough one (long searches ended where the gradient is not small,
``rough_popsize``). Without the
probes a run is the picked method's, evaluation for evaluation
(``auto-dim``, the first ``auto``, is that; ``auto-sep``, the second, has
the first probe only). A schedule (``lead``: one method on a share of the
budget, then the chosen one from the best point) is an option, not the
default, which the training runs did not support. Every rule, and the
training data it was read from, is in :class:`AutoOptions`; nothing was
chosen on what the findings report (``bbob`` instances 1 to 3, the paper
cases, the test instances).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ..errors import GlobalcoopError
from .base import BudgetExhausted, Objective, Options
from .coordinate import probe_pairs, separability_probe
from .evolution import cma_popsize
from .gradient import basin_probe
from .options import inherited, option
from .registry import method_spec, register_method

__all__ = ["AutoDimOptions", "AutoOptions", "AutoSepOptions", "auto_choice"]


#: The text of ``AutoOptions``'s ``small``, ``large``.
_AUTOOPTIONS_SMALL = (
    "the method for an unconstrained problem of at most ``small_dim`` variables, and of more. "
    "``de`` (L-SHADE) and ``cmaes`` (BIPOP-aCMA), from the training runs that chose their own "
    "defaults (``results/tuning/``, ``bbob`` instances 4 to 15 at 1,000 x d): L-SHADE reached "
    "0.905 of the targets in 2-D and 0.717 in 5-D against CMA-ES's 0.811 and 0.663, and 0.523 / "
    "0.363 in 10 / 20-D against 0.642 / 0.551. ``cmaes`` searches the problem's box since its ``space`` "
    "default moved there; on ``bbob`` instances 4 to 9 in 10-D / 20-D (``experiments/tune_methods.py "
    "auto-space``, ``results/tuning/auto-space-i04-09.csv``) ``auto`` reached 0.780 / 0.716 of the targets "
    "with it against 0.774 / 0.709 with ``cmaes-cube`` (+0.006 over the 288 problems, 95% bootstrap "
    "interval [-0.002, +0.016])."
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
            "half by -0.011 to -0.130. With the separability probe, ``slsqp-multistart`` first on a tenth "
            "(``results/tuning/auto-lead-slsqp-i04-06.csv``, ``-i07-09.csv``) changed it by +0.027 / +0.033 on "
            "instances 4 to 6 and by -0.019 / +0.012 on 7 to 9 (over the 144 problems of each dimension: "
            "+0.004 [-0.029, +0.038] and +0.022 [-0.001, +0.048]), ``mbh`` first on a fifth by -0.009 / "
            "+0.026 (4 to 6), a fifth to three tenths of ``slsqp-multistart`` by less; none told from noise, "
            "so no lead is the default."
        ),
    )
    separable: str = option(
        "coordinate",
        doc=(
            "the method for an unconstrained problem of more than ``small_dim`` variables that "
            ":func:`~globalcoop.optimize.coordinate.separability_probe` finds separable, after which "
            "``large`` gets what is left, from the best point; ``'none'``: no probe. The probe costs ``d`` "
            "to ``3 d`` evaluations, once, and runs only where that is at most 5% of the budget. On ``bbob`` "
            "instances 4 to 6 at 1,000 x d (``experiments/tune_methods.py auto-separable``, "
            "``results/tuning/auto-separable-i04-06.csv``) it told the five separable functions from the "
            "19 others without a miss in 2, 5, 10 and 20-D, and ``coordinate`` reached every target of the "
            "five in every dimension. In 10-D and 20-D that took the two separable Rastrigins (f3, f4) from "
            "0.14 / 0.11 and 0.08 / 0.07 of their targets to 1.0, and ``auto`` from 0.655 to 0.728 and from "
            "0.525 to 0.602 of all; in 2-D and 5-D ``de`` reaches those targets already, and the probe's "
            "evaluations only reshuffled its runs on the other functions (+0.003 and -0.022 over all, "
            "Gallagher's functions swinging most), so there the probe does not run."
        ),
    )
    basins: str = option(
        "slsqp-multistart",
        doc=(
            "the method for an unconstrained problem of more than ``small_dim`` variables that is not separable "
            "and that :func:`~globalcoop.optimize.gradient.basin_probe` finds to have few large basins (two of "
            "its local searches end at one value and another elsewhere), on what is left of the budget; "
            "otherwise ``large`` gets it, from the run's start. The probe is ``slsqp-multistart``'s first local "
            "searches, on ``basin_share`` of the budget at most, and stops early on a long search or on "
            "searches that fail at once. ``'none'``: no probe. On ``bbob`` instances 4 to 9 in 10-D and 20-D "
            "at 1,000 x d (``experiments/tune_methods.py auto-basins``, ``results/tuning/auto-basins-i04-09.csv``) "
            "it found few large basins only on Gallagher's functions (f21, f22), whose share of the targets "
            "went from 0.20 / 0.17 to 0.85 / 0.82 in 10-D and from 0.33 / 0.14 to 0.71 / 0.56 in 20-D; over "
            "all 24 functions ``auto`` went from 0.680 to 0.723 in 10-D (+0.042, 95% bootstrap interval over "
            "the 144 problems [+0.003, +0.083]) and from 0.620 to 0.661 in 20-D (+0.041 [+0.009, +0.075]). "
            "What it costs elsewhere shows on CMA-ES's functions with the budget it takes (f12: 0.90 / 0.89 "
            "to 0.79 / 0.75)."
        ),
    )
    basin_share: float = option(
        0.25,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "the largest share of the budget the basin probe may take, in (0, 1): 0.25, which reached 0.723 / "
            "0.661 of the targets on the training runs above against 0.710 / 0.662 with 0.15 and 0.705 / 0.651 "
            "with 0.1 (not told apart in 20-D; in 10-D the larger share finds Gallagher's 101 peaks twice more "
            "often: f21 0.85 against 0.60)."
        ),
    )
    basin_long: int = option(
        30,
        low=1,
        doc=(
            "the basin probe stops, not few, after a converged search longer than this many gradients "
            "(``d + 1`` evaluations each): Gallagher's peaks took 11 to 30 on the training instances (a "
            "pilot of ``slsqp-multistart``'s searches on ``bbob`` instances 4 to 9 in 10-D and 20-D), the "
            "rugged and ill-conditioned functions 17 to 130. On the training runs of ``basins`` "
            "(``results/tuning/auto-basins-i04-09.csv``) 25 and 20 reached 0.710 / 0.650 and 0.704 / 0.644 "
            "of the targets in 10-D / 20-D, against 30's 0.723 / 0.661."
        ),
    )
    plateau_popsize: float = option(
        8.0,
        low=1,
        doc=(
            "on a landscape of plateaus (the basin probe's first searches all stopped at their start on a "
            "gradient of exactly zero), ``large`` starts with this many times CMA-ES's default population "
            "``4 + 3 ln d`` (its restarts grow from there), where ``large`` has a ``popsize`` option; 1: its "
            "default, as elsewhere. On ``bbob``'s step ellipsoid (f7), the one ``bbob`` function the probe "
            "calls flat, instances 4 to 15 at 1,000 x d (``experiments/tune_methods.py auto-plateau``, "
            "``results/tuning/auto-plateau-f07-i04-15.csv``), ``auto`` reached 0.938 / 0.219 of the targets "
            "in 10-D / 20-D with the default population, 0.877 / 0.667 with twice it, 0.948 / 0.866 with 4 "
            "times, 1.000 / 0.933 with 8, 1.000 / 0.395 with 16 and 0.933 / 0.245 with 32 (too few "
            "generations in the budget). Over all 24 functions, instances 4 to 9 "
            "(``results/tuning/auto-plateau-i04-09.csv``), the rule fired on f7's 12 runs and no other, and "
            "took ``auto`` from 0.723 / 0.661 to 0.723 / 0.687 (20-D: +0.026, 95% bootstrap interval over "
            "the 144 problems [+0.006, +0.052])."
        ),
    )
    rugged_popsize: float = option(
        4.0,
        low=1,
        doc=(
            "on a rugged landscape, ``large`` starts with this many times CMA-ES's default population, as "
            "on plateaus; 1: its default, and the basin probe stops after its first long search (as before "
            "this rule). Otherwise the probe stops after its second long search (more than ``basin_long`` "
            "gradients), and the landscape is rugged when the ends of its searches then lie in basins of "
            "their own. On ``bbob`` instances 4 to 9 at 1,000 x d (``experiments/tune_methods.py "
            "auto-rugged``, ``results/tuning/auto-rugged-i04-09.csv``) the probe called rugged Rastrigin's, "
            "Schaffer's, Schwefel's and Lunacek's functions (f15, f17, f18, f20, f24: 27 and 28 of their 30 "
            "runs in 10-D and 20-D; and two Rosenbrock runs in 10-D, whose searches ended at its two "
            "minima), and ``auto`` went from 0.723 / 0.687 of the targets to 0.754 / 0.696 with 4 times the "
            "population (10-D: +0.031, 95% bootstrap interval over the 144 problems [+0.015, +0.051]; 20-D: "
            "+0.009 [-0.007, +0.026]) and to 0.742 / 0.682 with twice it. The gains: Schaffer's f17 and f18 "
            "(0.44 / 0.49 and 0.33 / 0.30 to 0.67 / 0.56 and 0.53 / 0.50) and Gallagher's functions, whose "
            "probe, now longer, finds few basins more often (f21 0.85 / 0.71 to 0.97 / 0.82, f22 0.82 to "
            "0.96 in 10-D); the losses: Rosenbrock's f8 in 20-D (1.00 to 0.90) and Lunacek's f24 (0.05 to "
            "0.02). A pilot of ``cmaes`` alone (its default population against 4 times it, on all 24 "
            "functions, same instances) had shown where a large population pays: f15 to f18 (f16 0.28 to "
            "0.80 in 20-D), and where it costs: f6, f8, f9 and f12 (f12 0.80 to 0.49)."
        ),
    )
    rough_popsize: float = option(
        4.0,
        low=1,
        doc=(
            "on a rough landscape (the basin probe's first searches all long, each ending where SLSQP "
            "converged but the gradient is not small), ``large`` starts with this many times CMA-ES's "
            "default population, as on plateaus; 1: its default. The factor is the rugged rule's, not tuned "
            "apart. On ``bbob`` instances 4 to 9 at 1,000 x d (``experiments/tune_methods.py auto-rough``, "
            "``results/tuning/auto-rough-i04-09.csv``) the probe called rough Weierstrass's function (f16: 6 "
            "and 4 of its 6 runs in 10-D and 20-D), the different powers (f14: 6 and 3), f23 (2 in 10-D) "
            "and 3 ellipsoid runs; f16 went from 0.28 / 0.24 of its targets to 0.78 / 0.59, f14 in 20-D "
            "from 1.00 to 0.96, and ``auto`` from 0.754 / 0.696 to 0.774 / 0.709 (10-D: +0.021, 95% "
            "bootstrap interval over the 144 problems [+0.005, +0.041]; 20-D: +0.013 [-0.000, +0.030])."
        ),
    )
    lead_share: float = option(
        0.2, low=0, high=1, open_low=True, doc="the share of the budget ``lead`` gets, in (0, 1)."
    )
    constrained_lead: str = option(
        "none",
        doc=(
            "a method run first, on ``constrained_lead_share`` of the budget, before ``constrained`` (which "
            'then starts from the best point found so far) on a problem with constraints; ``"none"`` (the '
            "default): ``constrained`` alone, which the training runs supported (``experiments/auto_train.py "
            "--lead``, ``results/tuning/auto-constrained-lead.csv``). On the families' ``-train-1`` to "
            "``-train-4`` instances (20 instances, 3 seeds, 20,000 evaluations) ``mbh`` alone had a median gap "
            "of 0.055 nats to the best run and was within 0.05 nats of the best single method's median on 17 "
            "of the 20; ``slsqp-multistart`` first on a quarter or a half of the budget 0.072 / 0.038 and 15 / "
            "16, ``cmaes+slsqp`` first on a quarter 0.057 and 16 (``slsqp-multistart`` alone 0.128 and 13). On "
            "``bbob-constrained`` instances 2 to 4 in 2-D and 5-D every lead lowered the share of the targets: "
            "0.894 to 0.927 and 0.676 to 0.725 against ``mbh``'s 0.938 and 0.784."
        ),
    )
    constrained_lead_share: float = option(
        0.25, low=0, high=1, open_low=True, doc="the share of the budget ``constrained_lead`` gets, in (0, 1)."
    )

    def _check(self) -> None:
        for share in ("lead_share", "constrained_lead_share"):
            if getattr(self, share) >= 1:
                raise GlobalcoopError(
                    f"{share}: must be below 1 (the rest is the chosen method's), got {getattr(self, share)}"
                )
        for field in ("constrained", "small", "large", "lead", "constrained_lead", "separable", "basins"):
            name = getattr(self, field)
            if field in ("lead", "constrained_lead", "separable", "basins") and name == "none":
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


#: the largest share of the budget the separability probe may take
PROBE_SHARE = 0.05


@register_method(
    "auto",
    AutoOptions,
    "picks a method from the problem's constraints, dimension, separability and basins "
    "(mbh, coordinate, de, slsqp-multistart or cmaes)",
)
def _auto(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: AutoOptions):
    name = auto_choice(obj.problem, opts)
    spec = method_spec(name)
    d = obj.problem.n_var
    probed = name == opts.large and obj.problem.n_constraints == 0  # (constrained may name large's method too)
    if (
        probed
        and opts.separable != "none"
        and d + len(probe_pairs(d)) <= PROBE_SHARE * obj.remaining
        and separability_probe(obj, x0)
    ):
        return _schedule(obj, x0, rng, method_spec(opts.separable), obj.remaining, spec)
    if probed and opts.basins != "none" and opts.lead == "none":
        return _basins(obj, x0, rng, opts, spec)
    if obj.problem.n_constraints > 0 and opts.constrained_lead != "none":
        share = max(1, int(opts.constrained_lead_share * obj.remaining))
        return _schedule(obj, x0, rng, method_spec(opts.constrained_lead), share, spec)
    if opts.lead == "none" or name != opts.large:
        nit, message = spec.solve(obj, x0, rng, spec.options())
        return nit, f"auto ran {name}: {message}" if message else f"auto ran {name}"
    return _schedule(obj, x0, rng, method_spec(opts.lead), max(1, int(opts.lead_share * obj.remaining)), spec)


def _schedule(obj: Objective, x0: np.ndarray, rng: np.random.Generator, first, share: int, then):
    """``first`` on ``share`` evaluations at most, then ``then`` from the best point so far on what is left."""
    first_rng, then_rng = rng.spawn(2)
    start, nit = obj.nfev, 0
    with obj.limit(obj.nfev + share):
        try:
            nit, _ = first.solve(obj, x0, first_rng, first.options())
        except BudgetExhausted:  # the first method's share is spent: the schedule goes on
            pass
    head = f"auto ran {first.name} ({obj.nfev - start} evaluations)"
    if obj.exhausted:
        return nit, head
    best = obj.best
    begin = x0 if best is None else best[0]  # a point of the decision space, as evaluated
    more, message = then.solve(obj, np.clip(begin, obj.lower, obj.upper), then_rng, then.options())
    return nit + more, f"{head}, then {then.name}: {message}"


def _basins(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: AutoOptions, then):
    """The basin probe, then ``opts.basins`` from the best point (few large basins) or ``then`` from ``x0``."""
    probe_rng, rest_rng = rng.spawn(2)
    start = obj.nfev
    budget = max(1, int(opts.basin_share * obj.remaining))
    longs = 1 if opts.rugged_popsize == 1 else 2  # (two long searches tell a rugged landscape from one basin)
    v = basin_probe(obj, x0, probe_rng, budget, long=opts.basin_long, longs=longs)
    nit = v.nit
    head = f"auto's basin probe ran {v.starts} local search(es) ({obj.nfev - start} evaluations)"
    if obj.exhausted:
        return nit, head
    verdict = "few large basins" if v.few else "not few large basins"
    try:
        if v.few:  # restarts go on from the best end
            chosen = method_spec(opts.basins)
            more, message = chosen.solve(obj, np.clip(obj.best[0], obj.lower, obj.upper), rest_rng, chosen.options())
        else:  # from the run's start, as without the probe (better than from the probe's best on training runs)
            chosen, options = then, then.options()
            kind = "plateaus" if v.flat else "rugged" if v.rugged else "rough" if v.rough else ""  # (exclusive)
            factors = {"plateaus": opts.plateau_popsize, "rugged": opts.rugged_popsize, "rough": opts.rough_popsize}
            factor = factors.get(kind, 1.0)
            if factor != 1 and "popsize" in {f.name for f in fields(then.options)}:
                # a large population sees across plateaus and ripples to the global structure
                popsize = round(factor * cma_popsize(obj.problem.n_var))
                options = replace(options, popsize=popsize)
                verdict = f"{kind}, a population of {popsize}"
            more, message = then.solve(obj, x0, rest_rng, options)
    except BudgetExhausted:  # a local search stopped by the budget: the run ends, its account kept
        more, message = 0, "evaluation budget exhausted"
    return nit + more, f"{head}: {verdict}, then {chosen.name}: {message}"


@dataclass(frozen=True)
class AutoSepOptions(AutoOptions):
    """Options of ``auto-sep``: ``auto`` before its basin probe (dimension, constraints and separability)."""

    basins: str = option(
        "none",
        doc=(
            '``"none"``: no basin probe, the second portfolio (the committed studies\' ``auto`` until the basin '
            "probe came); a method name makes it ``auto``."
        ),
    )


register_method(
    "auto-sep",
    AutoSepOptions,
    "auto without the basin probe (the second portfolio): mbh, de, coordinate or cmaes by constraints, "
    "dimension and separability",
)(_auto)


@dataclass(frozen=True)
class AutoDimOptions(AutoOptions):
    """Options of ``auto-dim``: ``auto`` before its separability probe, by constraints and dimension alone."""

    separable: str = option(
        "none",
        doc=(
            '``"none"``: no probe, the first portfolio (the committed studies\' ``auto`` until the probe came); '
            "a method name makes it ``auto``."
        ),
    )
    basins: str = inherited(AutoSepOptions, "basins")


register_method(
    "auto-dim",
    AutoDimOptions,
    "auto without the separability probe (the first portfolio): mbh, de or cmaes by constraints and dimension",
)(_auto)
