"""What the evaluator's calls return: one batched pass, one gradient, one smooth view, one rollout.

Kept apart from :mod:`globalcoop.robots.evaluator`, which computes them;
the evaluator re-exports every name here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["Forward", "Gradient", "Rollout", "SmoothValues"]


class Forward(NamedTuple):
    """Everything one batched pass of :meth:`CostEvaluator.forward` computes.

    Attributes
    ----------
    cost : ndarray, shape (N,)
        ``C(U) = ln det P_m``; ``inf`` for degenerate rows.
    positions : ndarray, shape (N, m, n, 2)
        Robot positions at each ranging (the end of each segment).
    violations : ndarray, shape (N, 4)
        Per kind (:data:`~globalcoop.robots.evaluator.VIOLATION_COLUMNS`), the sum of the positive parts of
        every constraint of that kind (what a penalty weighs).
    worst : ndarray, shape (N, 4)
        Per kind, the largest single violation, in that kind's own unit
        (what strict feasibility tests).
    inputs : ndarray, shape (N, 2nm)
        The full decision vectors evaluated: under ``repair``, with the
        solved last segment.
    """

    cost: np.ndarray
    positions: np.ndarray
    violations: np.ndarray
    worst: np.ndarray
    inputs: np.ndarray


class Gradient(NamedTuple):
    """What :meth:`CostEvaluator.gradient` computes at one point ``x`` of length ``d``.

    Attributes
    ----------
    cost : float
        ``C = ln det P_m`` (``inf`` if degenerate).
    grad : ndarray, shape (d,)
        ``dC / dx``.
    inputs : ndarray, shape (2nm,)
        The full decision vector (with the solved last segment under repair).
    positions : ndarray, shape (m, n, 2)
        Positions at each ranging.
    positions_jac : ndarray, shape (m, n, 2, d)
        Their derivatives in ``x``.
    inputs_jac : ndarray, shape (2nm, d)
        ``d inputs / dx``: the identity on the free segments, the repair's
        derivatives on the solved one.
    violations, worst : ndarray, shape (4,)
        As :class:`Forward`.
    """

    cost: float
    grad: np.ndarray
    inputs: np.ndarray
    positions: np.ndarray
    positions_jac: np.ndarray
    inputs_jac: np.ndarray
    violations: np.ndarray
    worst: np.ndarray


class SmoothValues(NamedTuple):
    """What :meth:`CostEvaluator.smooth_constraints` computes at one point ``x`` of length ``d``.

    Attributes
    ----------
    cost : float
        ``C = ln det P_m``, from the real pass that reports results everywhere.
    violation : float
        Total violation (the sum of :attr:`Forward.violations`' row).
    worst : ndarray, shape (4,)
        Per kind, the largest single violation (what strict feasibility tests).
    grad : ndarray, shape (d,), or (0,) without ``jac``
        ``dC / dx``.
    ineq : ndarray, shape (k,)
        The smooth inequalities, each ``>= 0`` where satisfied: ``v_max^2 - V^2``
        and ``V^2 - r_min^2 w^2`` per segment and robot, ``rho_rs^2 - rho_min^2``
        per ranging and unordered pair.
    ineq_jac : ndarray, shape (k, d), or (k, 0) without ``jac``
    positions : ndarray, shape (m, n, 2)
        Positions at each ranging.
    positions_jac : ndarray, shape (m, n, 2, d), or (m, n, 2, 0) without ``jac``
    """

    cost: float
    violation: float
    worst: np.ndarray
    grad: np.ndarray
    ineq: np.ndarray
    ineq_jac: np.ndarray
    positions: np.ndarray
    positions_jac: np.ndarray


@dataclass(frozen=True)
class Rollout:
    """The noise-free trajectory of one decision vector and its covariances.

    Attributes
    ----------
    times : ndarray, shape (K_total + 1,)
        Time of every step [s].
    poses : ndarray, shape (K_total + 1, n, 3)
        Poses ``(x, y, phi)`` at every step.
    ranging_steps : ndarray, shape (m,)
        Step index of each ranging (the end of each segment).
    covariances : ndarray, shape (m, 3n, 3n)
        ``P`` just after each ranging; the last one is ``P_m``.
    cost : float
        ``ln det P_m``.
    """

    times: np.ndarray
    poses: np.ndarray
    ranging_steps: np.ndarray
    covariances: np.ndarray
    cost: float
