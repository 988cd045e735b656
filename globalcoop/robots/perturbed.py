"""A noise-aware planning criterion: the planned ``ln det P_m`` averaged over the inputs' noise, to second order.

The planned cost ``C(U) = ln det P_m`` is the covariance of an EKF linearised
on the noise-free path. A real robot's path drifts from it: each step's speed
and turn rate carry noise of standard deviation ``sigma_v`` and ``sigma_w``,
so over a segment of ``K_j`` steps the mean input a robot really drove is off
by about ``s = sigma / sqrt(K_j)``. A trajectory whose low ``C`` rests on a
ranging geometry that such a drift destroys sits in a sharp minimum of ``C``;
the filter that runs on the drifted path does not get it.

The criterion is the expectation of ``C`` over independent input offsets of
those standard deviations, to second order (the central-difference form of an
unscented mean, with the offsets as its sigma points)::

    C_pert(U) = C(U) + 1/2 sum_k [C(U + s_k e_k) + C(U - s_k e_k) - 2 C(U)]

over the ``2nm`` inputs ``k`` (``s_k = sigma_v / sqrt(K_j)`` for robot r's speed
in segment j, ``sigma_w / sqrt(K_j)`` for its turn rate). It is the planned
cost plus half its curvature along each input, weighted by that input's
variance: a flat minimum keeps its value, a sharp one pays. One evaluation is
``4nm + 1`` rows of the same batched evaluator (49 for the paper's cases,
about 2% of a Monte-Carlo evaluation's time), deterministic (no draws), and
:meth:`globalcoop.TrajectoryProblem` minimises it with ``objective="perturbed"``.

That form is an unscented mean whose centre weight is ``1 - 2nm``, negative:
where ``C`` has a cusp (a ranging geometry at the edge of singular, as
co-linear robots are, where any offset gains information), every one of the
``2nm`` curvature terms is strongly negative and ``C_pert`` runs far below any
value ``C`` takes near ``U`` (on ``line-test-3``'s straight guess -397 against
``C = -70``), and an optimiser settles there (``results/robust``). The
*unscented plan* (``objective="unscented"``) is the same idea with positive
weights, the unscented transform with ``kappa = 0``::

    C_ut(U) = 1/(2L) sum_k [C(U + sqrt(L) s_k e_k) + C(U - sqrt(L) s_k e_k)],   L = 2nm

a mean of ``C`` over its ``2L`` sigma points, so it lies between their least
and largest values; it is exact, as ``C_pert`` is, when ``C`` is quadratic.
"""

from __future__ import annotations

import numpy as np

from .._checks import boolean
from .evaluator import CostEvaluator
from .scenario import Scenario

__all__ = ["PerturbedObjective", "input_sigmas"]


def input_sigmas(scenario: Scenario) -> np.ndarray:
    """The offsets ``s_k`` (2nm,): ``sigma_v / sqrt(K_j)`` for a speed, ``sigma_w / sqrt(K_j)`` for a turn rate.

    The standard deviation of the mean of ``K_j`` independent step noises, in the
    decision vector's order (segment-major, then robot, then ``(V, w)``).
    """
    sc = scenario
    K = np.repeat(np.asarray(sc.steps, dtype=float), sc.n_robots)  # (m n,), each (j, r)
    # s = sigma / sqrt(K): the mean of K independent step noises
    return np.column_stack([sc.sigma_v / np.sqrt(K), sc.sigma_w / np.sqrt(K)]).ravel()


class PerturbedObjective:
    """``C_pert`` (or ``C_ut``) of full decision vectors (see the module): ``objective(U (N, 2nm)) -> (N,)``.

    Parameters
    ----------
    scenario : Scenario
    evaluator : CostEvaluator, optional
        The evaluator of ``C`` (the problem's own, so that its backend is used).
    unscented : bool
        ``C_ut``, the mean over the sigma points ``U +- sqrt(2nm) s_k e_k``, instead of ``C_pert``.
    """

    def __init__(self, scenario: Scenario, evaluator: CostEvaluator | None = None, *, unscented: bool = False) -> None:
        self.scenario = scenario
        self.evaluator = evaluator if evaluator is not None else CostEvaluator(scenario)
        self.unscented = boolean(unscented, "unscented")
        self.sigmas = input_sigmas(scenario)
        #: evaluator rows one evaluation costs: the point and two offsets per input
        self.rows_per_evaluation = 2 * scenario.dim + 1

    def __call__(self, U: np.ndarray, nominal: np.ndarray | None = None) -> np.ndarray:
        """``C_pert`` (N,) of ``U`` (N, 2nm); ``nominal`` is ``C(U)`` when it is known already. Non-finite: ``inf``."""
        U = np.asarray(U, dtype=float)
        N, L = U.shape
        c0 = self.evaluator.cost_batch(U) if nominal is None else np.asarray(nominal, dtype=float)
        # the unscented transform's sigma points with kappa = 0 lie sqrt(L) standard deviations out
        steps = np.diag(self.sigmas * (np.sqrt(L) if self.unscented else 1.0))
        # U + s_k e_k and U - s_k e_k for every k, (N, 2, L, L) -> (2 N L, L) rows
        rows = np.stack([U[:, None, :] + steps[None], U[:, None, :] - steps[None]], axis=1).reshape(-1, L)
        with np.errstate(invalid="ignore"):
            c = self.evaluator.cost_batch(rows).reshape(N, 2, L)
            if self.unscented:
                # 1/(2L) sum_k [C(U + sqrt(L) s_k e_k) + C(U - sqrt(L) s_k e_k)]
                out = (c[:, 0] + c[:, 1]).sum(axis=1) / (2 * L)
                out = np.where(np.isfinite(c0), out, np.inf)  # a nominal path that breaks down is refused
            else:
                # C(U) + 1/2 sum_k [C(U + s_k e_k) + C(U - s_k e_k) - 2 C(U)]
                out = c0 + 0.5 * (c[:, 0] + c[:, 1] - 2.0 * c0[:, None]).sum(axis=1)
        return np.where(np.isfinite(out), out, np.inf)
