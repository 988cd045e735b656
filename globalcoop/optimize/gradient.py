"""The gradient baseline: scipy's SLSQP, the counterpart of the paper's fmincon.

Speed, turning, separation and (without repair) the goal are real nonlinear
constraints, not penalties. ``slsqp`` uses the exact gradient and Jacobians
(complex-step through the evaluator, one batch per point), ``slsqp-fd``
scipy's finite differences as fmincon does by default, and
``slsqp-multistart`` restarts from random feasible guesses while budget remains.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import Bounds
from scipy.optimize import minimize as scipy_minimize

from ..errors import GlobalcoopError
from .base import BudgetExhausted, Objective, Options
from .evolution import CMAOptions
from .options import inherited, option
from .registry import register_method
from .restoration import SmoothView
from .space import LARGE, UnitCube, finite, reflect

__all__ = ["BasinVerdict", "SLSQPOptions", "basin_probe", "slsqp_local"]


@dataclass(frozen=True)
class SLSQPOptions(Options):
    """Options of the ``slsqp`` family."""

    maxiter: int = option(
        200, low=1, doc="SQP iterations per start; not tuned: scipy's 100 doubled, so that a start rarely stops on it."
    )
    ftol: float = option(
        1e-10,
        low=0,
        open_low=True,
        doc="scipy's stopping tolerance on the objective; not tuned: tight, so that a start ends at its local minimum.",
    )


def _slsqp(obj: Objective, x0: np.ndarray, opts: SLSQPOptions, exact: bool) -> tuple[int, str]:
    res = _slsqp_result(obj, x0, opts, exact)
    return int(res.nit), str(res.message)


def _slsqp_result(obj: Objective, x0: np.ndarray, opts: SLSQPOptions, exact: bool):
    """scipy's result of one SLSQP search from ``x0`` (``nit``, ``message``, ``success``)."""
    view = SmoothView(obj)
    exact = exact and view.smooth

    def fun(x):  # a degenerate point (inf cost) is large and finite to SLSQP, so it backs off
        return float(finite(np.array([view.at(x, False).cost]), LARGE)[0])

    return scipy_minimize(
        fun,
        x0,
        method="SLSQP",
        jac=(lambda x: view.at(x, True).grad) if exact else "2-point",
        bounds=Bounds(obj.lower, obj.upper),
        constraints=view.constraints(x0, exact),
        # without exact gradients, scipy's forward differences: each stencil one batch (the same points)
        options={"maxiter": opts.maxiter, "ftol": opts.ftol} | ({} if exact else {"workers": view.batch_map}),
    )


def slsqp_local(
    obj: Objective, x0: np.ndarray, exact: bool = False, opts: SLSQPOptions | None = None
) -> tuple[tuple[np.ndarray, float] | None, int]:
    """One SLSQP local search from ``x0`` on ``obj`` (constraints as constraints), within its budget.

    The local step ``mbh`` (exact gradients) and ``sa`` (on smoothly
    constrained problems, scipy's forward differences) share.

    Returns
    -------
    best : (ndarray (d,), float) or None
        The best strictly feasible point the step evaluated and its cost; None if it evaluated none.
    nit : int
        SLSQP's iterations.
    """
    with obj.tracking() as t:
        nit, _ = _slsqp(obj, x0, opts or SLSQPOptions(), exact)
    return t.best, nit


@register_method(
    "slsqp",
    SLSQPOptions,
    "SLSQP (scipy) from the initial guess, exact gradients, constraints as constraints",
    deterministic=True,
)
def _slsqp_exact(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SLSQPOptions):
    return _slsqp(obj, x0, opts, exact=True)


@register_method(
    "slsqp-fd",
    SLSQPOptions,
    "SLSQP (scipy) with finite-difference gradients, as fmincon by default",
    deterministic=True,
)
def _slsqp_fd(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SLSQPOptions):
    return _slsqp(obj, x0, opts, exact=False)


@register_method("slsqp-multistart", SLSQPOptions, "SLSQP restarted from random feasible guesses while budget remains")
def _slsqp_multistart(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SLSQPOptions):
    nit, starts, x = 0, 0, x0
    while not obj.exhausted:
        it, _ = _slsqp(obj, x, opts, exact=True)
        nit += it
        starts += 1
        if obj.remaining < 64:
            break
        x = _best_of_random(obj, rng)
    return nit, f"{starts} start(s)"


class BasinVerdict(NamedTuple):
    """What :func:`basin_probe` found."""

    #: a basin was found twice and another besides
    few: bool
    #: the first searches all stopped at their start on a zero gradient: a landscape of plateaus
    flat: bool
    #: the probe stopped on long searches (``longs`` of them) whose ends are each in a basin of its own
    rugged: bool
    #: the first searches were all long and ended where SLSQP converged but the gradient is not small
    rough: bool
    #: SLSQP's iterations over all searches
    nit: int
    #: the searches run
    starts: int


def basin_probe(
    obj: Objective,
    x0: np.ndarray,
    rng: np.random.Generator,
    budget: int,
    same: float = 1e-6,
    apart: float = 1e-3,
    long: int = 30,
    fails: int = 3,
    stall: float = 1e-3,
    longs: int = 1,
) -> BasinVerdict:
    """Whether a problem has few large basins: ``slsqp-multistart``'s local searches, on ``budget`` evaluations at most.

    The searches start from ``x0``, then from the best of 32 random
    points each, as ``slsqp-multistart``'s. A search counts when SLSQP
    says it converged, away from its start (a plateau's zero gradient stops
    it at once), at a stationary point: its last gradient times the box's
    mean width at most ``stall`` times ``max(1, |f|)`` (SLSQP also says it
    converged where its line search stalls, as on the bent cigar, with that
    product 2 to 40 times ``|f|``; at Gallagher's peaks and Rastrigin's
    minima it is 1e-8 to 1e-5 times ``|f|``). Few large basins means
    that one basin was found twice among several: two counted ends agree
    (to ``same``, relative to ``max(1, |f|)``) and another lies ``apart``
    from them (so that the imprecise ends of an ill-conditioned basin are
    not taken for two basins). Every end distinct (a rugged landscape), all
    in one basin, or the budget spent first: not few. (The probe does not
    stop early on ends that all agree: a dominant basin found three times
    in a row is no proof that there is no other.) It stops early, not few,
    when ``longs`` counted searches needed more than ``long`` gradients'
    evaluations each (Gallagher's peaks take 11 to 30 on the training
    instances in 10-D and 20-D; rugged and ill-conditioned landscapes, where
    restarting a local search is not the method, 20 to 130): ``rugged`` if
    their ends then lie in basins of their own (no two ends agree, some two
    are apart), as on Rastrigin's and Schaffer's functions, where one
    basin's ends agree on the ill-conditioned ones. Or when its first ``fails``
    searches all failed to count. When each of those stopped at its start on
    a gradient of exactly zero (forward differences inside one plateau of a
    piecewise-constant landscape, as on the step ellipsoid), the landscape
    is ``flat``; when each was long and SLSQP said it converged where the
    gradient is not small (ripples on every scale, as on Weierstrass's
    function), ``rough`` (also when the probe's share runs out after two or
    more such searches).

    Parameters
    ----------
    obj : Objective
        The run's objective; the probe's evaluations are charged to it.
    x0 : ndarray, shape (d,)
        The first search's start.
    rng : numpy.random.Generator
        Draws the later starts.
    budget : int
        The most evaluations the probe may spend.
    same, apart : float
        Relative tolerances (of ``max(1, |f|)``): two ends within ``same`` are
        one basin, two beyond ``apart`` two basins.
    long : int
        A counted search longer than this many gradients (``d + 1``
        evaluations each) is long.
    longs : int
        The probe ends after this many long searches.
    fails : int
        The probe ends if its first ``fails`` searches all failed to count.
    stall : float
        The stationarity test's tolerance (see above).

    Returns
    -------
    BasinVerdict
        ``few``, ``flat``, ``rugged``, ``rough``, and SLSQP's iterations ``nit`` over the ``starts`` searches run.
    """
    ends: list[float] = []
    twice = split = False  # some two ends in one basin; some two in different ones
    nit = starts = stuck = n_long = rough = done = 0  # stuck: searches that stopped at their start on a zero gradient
    x = x0
    d = obj.problem.n_var
    width = float(np.mean(obj.upper - obj.lower))

    def close(a: float, b: float, rtol: float) -> bool:
        return abs(a - b) <= rtol * max(1.0, abs(a), abs(b))

    with obj.limit(obj.nfev + budget):
        try:
            while obj.remaining >= 64 or starts == 0:
                spent = obj.nfev
                starts += 1
                with obj.tracking() as t:
                    res = _slsqp_result(obj, x, SLSQPOptions(), exact=True)
                nit += int(res.nit)
                moved = t.best is not None and not np.array_equal(t.best[0], x)
                gradients = (obj.nfev - spent) / (d + 1)
                slope = np.inf if getattr(res, "jac", None) is None else np.linalg.norm(np.asarray(res.jac)[:d])
                stationary = slope * width <= stall * max(1.0, abs(float(res.fun)))
                stuck += int(not moved and slope == 0.0)
                rough += int(res.success and moved and not stationary and gradients > long)
                done += 1
                if res.success and moved and stationary:
                    f = float(t.best[1])
                    twice |= any(close(f, e, same) for e in ends)
                    split |= any(not close(f, e, apart) for e in ends)
                    ends.append(f)
                    if twice and split:
                        return BasinVerdict(True, False, False, False, nit, starts)
                    n_long += int(gradients > long)
                    if n_long >= longs:
                        return BasinVerdict(False, False, split and not twice, False, nit, starts)
                elif not ends and starts >= fails:
                    return BasinVerdict(False, stuck == done, False, rough == done, nit, starts)
                x = _best_of_random(obj, rng)
        except BudgetExhausted:  # the probe's share is spent
            pass
    return BasinVerdict(False, False, False, not ends and done >= 2 and rough == done, nit, starts)


@dataclass(frozen=True)
class HybridOptions(Options):
    """Options of ``cmaes+slsqp``: CMA-ES's ``sigma0``, ``popsize``, ``space``; SLSQP's ``maxiter``; the polish's share.

    The first four are the fields of :class:`~globalcoop.optimize.evolution.CMAOptions` and
    :class:`SLSQPOptions`, defaults and documentation included.
    """

    sigma0: float = inherited(CMAOptions, "sigma0")
    popsize: int | None = inherited(CMAOptions, "popsize")
    space: str = inherited(CMAOptions, "space")
    polish_fraction: float = option(
        0.2, low=0, high=1, open_low=True, doc="share of the budget left to SLSQP (not tuned)."
    )
    maxiter: int = inherited(SLSQPOptions, "maxiter")

    def _check(self) -> None:
        if self.polish_fraction >= 1:
            raise GlobalcoopError(f"polish_fraction must be in (0, 1), got {self.polish_fraction!r}")


@register_method("cmaes+slsqp", HybridOptions, "CMA-ES, then SLSQP (exact gradients) polishing its best point")
def _hybrid(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: HybridOptions):
    from .evolution import run_cmaes

    with obj.limit(obj.nfev + int((1 - opts.polish_fraction) * obj.remaining)):
        nit, msg = run_cmaes(obj, x0, rng, CMAOptions(popsize=opts.popsize, sigma0=opts.sigma0, space=opts.space))
    polished = 0
    while not obj.exhausted and obj.best is not None:
        start = obj.best[0]
        it, _ = _slsqp(obj, start, SLSQPOptions(maxiter=opts.maxiter), exact=True)
        nit += it
        polished += 1
        if np.array_equal(obj.best[0], start):
            break  # the polish found nothing better: keep the rest of the budget unspent
    return nit, f"{msg}; {polished} SLSQP polish(es)"


@dataclass(frozen=True)
class BasinHoppingOptions(Options):
    """Options of ``mbh`` (monotonic basin hopping with SLSQP local steps); ``maxiter`` is :class:`SLSQPOptions`'s."""

    step: float = option(
        0.02,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "std of the Gaussian hop, as a fraction of each coordinate's range (the unit-cube scaling of "
            "the population methods). The default, 0.02, was chosen on training instances only "
            "(``experiments/tune.py --method mbh``, a grid over 0.01, 0.02, 0.05 and 0.1 on three "
            "``-train-1`` instances at 20,000 evaluations)."
        ),
    )
    patience: int = option(
        8,
        low=1,
        doc=(
            "failed hops in a row before the walk restarts from the best of 32 random feasible starts "
            "(the best point found is kept). The default, 8, set by hand, was kept on training data: on the "
            "families' ``-train-1`` to ``-train-4`` instances (20 instances, 3 seeds, 20,000 evaluations, "
            "repair; ``experiments/auto_train.py --patience``, ``results/tuning/mbh-patience.csv``) 1 / 2 / "
            "4 / 8 / 16 / 32 had medians per instance averaging 0.113 / 0.108 / 0.098 / 0.092 / 0.101 / "
            "0.097 nats above the best run, within 0.05 nats of the best single method's in 12 / 14 / 14 / "
            "17 / 14 / 14 of the 20, and on ``bbob-constrained`` instances 2 to 4 reached 0.879 / 0.816 / "
            "0.893 / 0.938 / 0.938 / 0.938 of the targets in 2-D and 0.733 / 0.797 / 0.789 / 0.800 / 0.783 "
            "/ 0.784 in 5-D."
        ),
    )
    maxiter: int = inherited(SLSQPOptions, "maxiter")


def _best_of_random(obj: Objective, rng: np.random.Generator, k: int = 32) -> np.ndarray:
    """The best of ``k`` random starts: the cheapest strictly feasible one, else the least violating."""
    X = obj.problem.random_starts(rng, k)
    ev = obj.evaluate(X)
    return X[np.argmin(np.where(ev.feasible, ev.cost, np.inf))] if ev.feasible.any() else X[np.argmin(ev.violation)]


@register_method(
    "mbh",
    BasinHoppingOptions,
    "monotonic basin hopping: SLSQP (exact gradients) from Gaussian hops off the current local minimum",
)
def _mbh(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: BasinHoppingOptions):
    cube = UnitCube(obj.lower, obj.upper)
    sopts = SLSQPOptions(maxiter=opts.maxiter)

    def local(x: np.ndarray) -> tuple[tuple[np.ndarray, float], int]:
        # the local minimum: the best strictly feasible point this local step evaluated
        best, it = slsqp_local(obj, x, exact=True, opts=sopts)
        return (best if best is not None else (x, np.inf)), it

    nit, hops, restarts, fails = 0, 0, 0, 0
    (cur, fcur), it = local(x0)
    nit += it
    while obj.remaining >= 64:
        if fails >= opts.patience or not np.isfinite(fcur):
            restarts += 1
            (cur, fcur), it = local(_best_of_random(obj, rng))
            nit += it
            fails = 0
            continue
        z = reflect(cube.to_cube(cur) + opts.step * rng.standard_normal(cube.d))
        (x, f), it = local(cube.from_cube(z))
        nit += it
        hops += 1
        if f < fcur - 1e-12:
            cur, fcur, fails = x, f, 0
        else:
            fails += 1
    return nit, f"{hops} hop(s), {restarts} restart(s)"
