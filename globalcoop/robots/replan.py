"""Receding-horizon replanning: the rest of a plan computed again from the filter's estimate after every ranging.

An open-loop plan fixes every segment's inputs before the robots move. After
each ranging the robots have a new estimate ``x_j`` and covariance ``P_j``;
:func:`replan` treats them as the start of a scenario of the remaining
segments (starts ``x_j``, initial covariance ``P_j``, the same goals and
limits) and re-optimises its inputs with any registered method, warm-started
from the plan's remaining segments, on the planned cost ``ln det P_m`` of
the remaining horizon (the same criterion as the plan). The robots then drive
the next segment open loop. With one segment left there is nothing to
optimise: its inputs are solved again onto the goals from the estimate
(docs/model.md, repair). The new inputs are used only if they are strictly
feasible for the estimated scenario (speed, turning, separation at the
remaining rangings, the goals): a replanned path stays feasible as far as the
filter can know. Otherwise the robots keep the plan they had.

:class:`Replanner` applies it to every trial of a simulation
(:func:`~globalcoop.robots.montecarlo.simulate`, :func:`~globalcoop.validate`).
A budget of 0 replans nothing: the trials drive the open-loop plan.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._checks import choice, instance, integer, seed_sequence, vector
from ..errors import GlobalcoopError
from ..model import arc_inputs
from ..optimize import methods, minimize
from .problem import TrajectoryProblem
from .scenario import Scenario

__all__ = ["DEFAULT_BUDGET", "DEFAULT_METHOD", "Replan", "Replanner", "replan"]

#: The replanning method and budget (evaluations a ranging), chosen on training instances only
#: (``experiments/replan.py``'s training step, ``results/replan/training.csv``).
DEFAULT_METHOD = "slsqp"
DEFAULT_BUDGET = 200


@dataclass(frozen=True)
class Replan:
    """What one replanning did.

    Attributes
    ----------
    inputs : ndarray, shape (2nm,)
        The full inputs from now on: the driven segments as they were, the remaining ones replanned (or kept).
    replanned : bool
        Whether the remaining segments changed.
    status : str
        ``"replanned"``, ``"re-solved onto the goals"`` (one segment left), or why the plan was kept.
    nfev : int
        Cost evaluations spent.
    cost : float
        The planned cost ``ln det P_m`` of the remaining horizon from the estimate, for the inputs returned
        (``nan`` when the estimate's scenario could not be built).
    """

    inputs: np.ndarray
    replanned: bool
    status: str
    nfev: int = 0
    cost: float = float("nan")


def _remaining(scenario: Scenario, segment: int, estimate: np.ndarray, covariance: np.ndarray) -> Scenario:
    """The scenario of the segments after ranging ``segment``, starting from the estimate."""
    n = scenario.n_robots
    starts = np.array(estimate, dtype=float).reshape(n, 3)
    starts[:, 2] = (starts[:, 2] + np.pi) % (2 * np.pi) - np.pi  # a heading, wrapped: the scenario's own range
    P = np.asarray(covariance, dtype=float)
    return scenario.replace(
        starts=starts,
        segment_durations=scenario.segment_durations[segment + 1 :],
        p0_cov=0.5 * (P + P.T),
        name=f"{scenario.name}-after-{segment + 1}",
    )


def replan(
    scenario: Scenario,
    U: np.ndarray,
    segment: int,
    estimate: np.ndarray,
    covariance: np.ndarray,
    *,
    method: str = DEFAULT_METHOD,
    budget: int = DEFAULT_BUDGET,
    seed: int | np.random.SeedSequence = 0,
    options: dict[str, Any] | None = None,
) -> Replan:
    """Re-optimise the segments after ranging ``segment`` from the filter's estimate (receding horizon).

    Parameters
    ----------
    scenario : Scenario
    U : ndarray, shape (2nm,)
        The inputs planned so far (full decision vector).
    segment : int
        The ranging just made, ``0`` for the end of the first segment, at most ``m - 2``.
    estimate : ndarray, shape (3n,)
        The filter's pose estimate after that ranging.
    covariance : ndarray, shape (3n, 3n)
        Its covariance: the initial covariance of the remaining horizon.
    method : str
        Any registered method (:func:`~globalcoop.methods`); it gets ``budget``
        evaluations and starts from the plan's remaining segments.
    budget : int
        Evaluations for this replanning; 0 keeps the plan.
    seed : int or SeedSequence
    options : mapping, optional
        The method's options.

    Returns
    -------
    Replan

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> sc = gc.get_scenario("case1")
    >>> U = sc.initial_guess("straight")
    >>> roll = gc.CostEvaluator(sc).rollout(U)  # the nominal poses and covariances at every ranging
    >>> est = roll.poses[roll.ranging_steps[0]].ravel() + 0.05  # a filter's estimate after the first ranging
    >>> r = gc.replan(sc, U, 0, est, roll.covariances[0], budget=200)
    >>> r.status, r.nfev <= 200, bool(np.array_equal(r.inputs[:6], U[:6])), r.cost < roll.cost
    ('replanned', True, True, True)
    """
    instance(scenario, "scenario", Scenario, "a Scenario")
    sc = scenario
    U = vector(U, "U", sc.dim)
    m, n = sc.n_segments, sc.n_robots
    segment = integer(segment, f"segment (a ranging before the last, for scenario '{sc.name}')", 0, m - 2)
    budget = integer(budget, "budget", 0)
    choice(method, "method", methods())
    seed = seed_sequence(seed)
    if options is not None:
        instance(options, "options", dict, "a mapping of the method's options")
    estimate = vector(estimate, "estimate", 3 * n)
    try:
        covariance = np.asarray(covariance, dtype=float)
    except (TypeError, ValueError):
        covariance = np.zeros(0)
    if covariance.shape != (3 * n, 3 * n):
        raise GlobalcoopError(f"covariance: expected a ({3 * n}, {3 * n}) matrix, got shape {covariance.shape}")
    if budget == 0:
        return Replan(U, False, "budget 0: the plan kept")
    try:
        sub = _remaining(sc, segment, estimate, covariance)
    except GlobalcoopError as exc:  # the estimate is no scenario (robots too close, a goal out of reach)
        return Replan(U, False, f"kept: the estimate's horizon is not a valid scenario ({exc})")
    V, w = sc.inputs(U)
    rest = sub.pack(V[segment + 1 :], w[segment + 1 :])
    judge = TrajectoryProblem(sub, "penalty")
    if sub.n_segments == 1:  # nothing to optimise: the last segment solved onto the goals from the estimate
        Vr, wr = arc_inputs(sub.starts, sub.goals, sub.steps[0], sub.dt)
        candidate = sub.pack(Vr[None], wr[None])
        status, nfev = "re-solved onto the goals", 0
    else:
        prob = TrajectoryProblem(sub, "repair")
        x0 = np.clip(prob.from_full(rest), prob.lower, prob.upper)
        res = minimize(prob, method, budget=budget, seed=seed, x0=x0, options=options)
        candidate = np.asarray(res.x, dtype=float) if res.feasible else None  # the full inputs, as results give them
        status, nfev = ("replanned" if res.feasible else f"kept: no feasible point ({res.message})"), int(res.nfev)
    if candidate is not None:
        ev = judge.evaluate(candidate[None], count=False)
        if bool(ev.feasible[0]):
            full = np.concatenate([U[: 2 * n * (segment + 1)], candidate])
            return Replan(full, True, status, nfev, float(ev.cost[0]))
        status = "kept: the re-solved segment is not feasible for the estimate"
    cost = float(judge.evaluate(rest[None], count=False).cost[0])
    return Replan(U, False, status, nfev, cost)


@dataclass(frozen=True)
class Replanner:
    """Receding-horizon replanning for every trial of a simulation (:func:`replan`, trial by trial).

    Pass it as ``replan=`` to :func:`~globalcoop.robots.montecarlo.simulate` or :func:`~globalcoop.validate`.

    Attributes
    ----------
    method : str
    budget : int
        Evaluations a replanning (a ranging and a trial); 0: the plan is driven as it is.
    seed : int
        With the ranging and the trial's index, the seed of every replanning (the default method is
        deterministic).
    options : mapping, optional
        The method's options.
    log : list
        Appended to by each call in this process: one :class:`Replan` per trial and ranging, in order (what a
        study counts; a copy sent to a worker keeps its own).
    """

    method: str = DEFAULT_METHOD
    budget: int = DEFAULT_BUDGET
    seed: int = 0
    options: dict[str, Any] | None = None
    log: list = field(default_factory=list, compare=False, repr=False)

    def __post_init__(self) -> None:
        choice(self.method, "method", methods())
        integer(self.budget, "budget", 0)
        integer(self.seed, "seed", 0)

    def __call__(self, scenario: Scenario, segment: int, est, P, V, w) -> tuple[np.ndarray, np.ndarray]:
        """New inputs ``V``, ``w`` (N, T, m, n) after ranging ``segment``, from the estimates (N, T, 3n)."""
        if self.budget == 0:
            return V, w
        V, w = V.copy(), w.copy()
        N, T = est.shape[:2]
        for i in range(N):
            for t in range(T):
                if not np.isfinite(est[i, t]).all():  # a broken trial: nothing to plan from
                    continue
                U = scenario.pack(V[i, t], w[i, t])
                ss = np.random.SeedSequence(self.seed, spawn_key=(segment, i, t))
                r = replan(scenario, U, segment, est[i, t], P[i, t], **self._settings(ss))
                self.log.append(r)
                if r.replanned:
                    V[i, t], w[i, t] = scenario.inputs(r.inputs)
        return V, w

    def _settings(self, seed: np.random.SeedSequence) -> dict[str, Any]:
        return {"method": self.method, "budget": self.budget, "seed": seed, "options": self.options}
