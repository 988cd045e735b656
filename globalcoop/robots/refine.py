"""Plan, then refine: a planned optimum refined on a noise-aware objective, within one evaluation budget.

The planned cost ``ln det P_m`` is cheap and smooth; the Monte-Carlo objective
(what a filter really achieves, :mod:`globalcoop.robots.montecarlo`) is about 240
times dearer, and the perturbed plan (:mod:`globalcoop.robots.perturbed`) some 49
times. :func:`plan_then_refine` spends a share of one budget planning on the
cheap cost and the rest refining its optimum on the dear one; to start a
refinement from an earlier experiment's optimum instead, pass
``x0=problem.from_full(np.array(gc.best_run(directory, scenario)["x"]))`` to
:func:`~globalcoop.minimize`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .._checks import instance, integer, number, seed_sequence
from ..errors import GlobalcoopError
from ..optimize import Result, minimize
from .problem import TrajectoryProblem

__all__ = ["plan_then_refine"]


def plan_then_refine(
    problem: TrajectoryProblem,
    *,
    budget: int,
    seed: int | np.random.SeedSequence | None,
    plan_share: float = 0.99,
    plan_method: str = "cmaes",
    refine_method: str = "cmaes",
    plan_options: dict[str, Any] | None = None,
    refine_options: dict[str, Any] | None = None,
    x0: np.ndarray | None = None,
) -> Result:
    """Minimise ``problem``'s objective from the optimum of its planned cost: two runs, one budget.

    Parameters
    ----------
    problem : TrajectoryProblem
        On the objective to refine on (``"monte-carlo"``, ``"perturbed"`` or ``"unscented"``); the planning problem is
        the same scenario, constraint mode, tolerances and penalty on the planned cost.
    budget : int
        Evaluations of both runs together: at most ``round(plan_share * budget)`` planned ones and at
        most the rest on ``problem``'s objective. A planned evaluation counts as one, as a refined one
        does; planned evaluations the planning run leaves unspent (CMA-ES stops short of its budget by up
        to a generation, or on its own criteria) are not handed to the dearer refinement.
    seed : int or SeedSequence
        Split into one seed for each run.
    plan_share : float
        The planning run's share of the budget, in ``(0, 1)``. The default leaves 200 of 20,000
        evaluations to the refinement: chosen by ``experiments/robust.py`` on the five training
        instances (``*-train-0``, never the test ones it reports on), from three splits of one cost in
        filter runs (200 evaluations of 32 trials, 100 of 64, 50 of 128) and two steps. The six were
        within 0.24 nats of validated ``ln det`` of each other, and the best two within 0.001
        (``results/robust/training.csv``): it is a cheap split, not a sharply better one. With a
        Monte-Carlo objective, ``trials=32`` is the matching choice.
    plan_method, refine_method : str
        Registered methods for the two runs.
    plan_options, refine_options : dict, optional
        Their options. The refinement's default is ``{"sigma0": 0.05}`` for ``cmaes`` (steps of 5% of
        the box around the planned optimum), chosen with ``plan_share`` from 0.02 and 0.05.
    x0 : ndarray, optional
        The planning run's start (the problem's own start by default).

    Returns
    -------
    Result
        The refinement's result, with ``nfev`` and ``history`` of both runs (the planning run's
        history is of the planned cost), and a ``message`` naming both.
    """
    instance(problem, "problem", TrajectoryProblem, "a TrajectoryProblem")
    if problem.objective == "planned":
        raise GlobalcoopError("problem: already on the planned cost; plan_then_refine refines on another objective")
    budget = integer(budget, "budget", 1)
    for what, name in (("plan_method", plan_method), ("refine_method", refine_method)):
        instance(name, what, str, "a registered method's name (str)")
    for what, given in (("plan_options", plan_options), ("refine_options", refine_options)):
        instance(given, what, (dict, type(None)), "a dict of a method's options, or None")
    plan_share = number(plan_share, "plan_share", 0.0, 1.0, above=True)
    if plan_share >= 1.0:
        raise GlobalcoopError("plan_share: must be below 1, so that something is left to refine with")
    plan_budget = max(1, round(plan_share * budget))
    if budget - plan_budget < 1:
        raise GlobalcoopError(f"budget: {budget} leaves nothing to refine with after {plan_budget} planned evaluations")
    plan_seed, refine_seed = seed_sequence(seed).spawn(2)
    planned = TrajectoryProblem(
        problem.scenario,
        problem.constraints,
        penalty_weight=problem.penalty_weight,
        ineq_tol=problem.ineq_tol,
        eq_tol=problem.eq_tol,
        backend=problem.evaluator.backend,
    )
    plan = minimize(planned, plan_method, budget=plan_budget, seed=plan_seed, x0=x0, options=plan_options)
    if refine_options is None and refine_method == "cmaes":
        refine_options = {"sigma0": 0.05}
    start = problem.from_full(plan.x)
    # the complement of the share, not what the plan left: unspent cheap evaluations are not turned into dear ones
    refined = minimize(
        problem, refine_method, budget=budget - plan_budget, seed=refine_seed, x0=start, options=refine_options
    )
    history = tuple(plan.history) + tuple((plan.nfev + n, f) for n, f in refined.history)
    return dataclasses.replace(
        refined,
        nfev=plan.nfev + refined.nfev,
        history=history,
        method=f"{plan_method}>{refine_method}",
        message=f"planned with {plan_method} ({plan.nfev} evaluations, ln det P_m {plan.fun:.6g}); "
        f"refined with {refine_method}: {refined.message}",
        wall_time=plan.wall_time + refined.wall_time,
    )
