"""What a problem's verbs return: a batch's :class:`BatchEvaluation`, a point's :class:`SmoothConstraints`.

Kept apart from :mod:`globalcoop.optimize.problem`, which computes them and
re-exports both names.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

__all__ = ["BatchEvaluation", "SmoothConstraints"]


@dataclass(frozen=True)
class BatchEvaluation:
    """Everything one batch evaluation returns.

    Attributes
    ----------
    objective : ndarray, shape (N,)
        What the optimiser minimises (penalised for trajectory problems).
    violation : ndarray, shape (N,)
        Total constraint violation, ``>= 0`` (what a penalty weighs; mixed units).
    cost : ndarray, shape (N,)
        The true objective without penalty (``C(U)`` for trajectories).
    excess : ndarray, shape (N, c)
        Per constraint (per constraint kind for trajectory problems), the
        violation minus its tolerance: ``G - ineq_tol`` for the
        inequalities, ``|H| - eq_tol`` for the equalities. A row is feasible
        when every entry is ``<= 0``; ``c = 0`` for an unconstrained problem.
    """

    objective: np.ndarray
    violation: np.ndarray
    cost: np.ndarray
    excess: np.ndarray
    #: :attr:`feasible`, when whoever made the evaluation computed it already (the compiled kernel does)
    known_feasible: np.ndarray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def _of(cls, objective, violation, cost, excess, feasible) -> BatchEvaluation:
        """The instance ``cls(objective, violation, cost, excess, feasible)`` makes, without its field-by-field
        frozen ``__init__`` (every batch of every run makes one)."""
        out = object.__new__(cls)
        d = out.__dict__
        d["objective"], d["violation"], d["cost"], d["excess"], d["known_feasible"] = (
            objective,
            violation,
            cost,
            excess,
            feasible,
        )
        return out

    @property
    def feasible(self) -> np.ndarray:
        """Strictly feasible rows with a finite cost, shape (N,) bool."""
        if self.known_feasible is not None:
            return self.known_feasible
        return np.all(self.excess <= 0.0, axis=1) & np.isfinite(self.cost)

    def pad(self, rows: int) -> BatchEvaluation:
        """The same evaluation followed by ``rows`` unevaluated rows (objective, cost, violation ``inf``)."""
        if rows <= 0:
            return self
        inf = np.full(rows, np.inf)
        return BatchEvaluation(
            *(np.concatenate([a, inf]) for a in (self.objective, self.violation, self.cost)),
            np.concatenate([self.excess, np.full((rows, self.excess.shape[1]), np.inf)]),
        )

    @staticmethod
    def concatenate(parts: list[BatchEvaluation]) -> BatchEvaluation:
        """Row-wise concatenation of several evaluations of the same problem."""
        return BatchEvaluation(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("objective", "violation", "cost", "excess"))
        )


@dataclass(frozen=True)
class SmoothConstraints:
    """Values and Jacobians of the constraints at one point, for gradient methods (pymoo's signs).

    Attributes
    ----------
    cost : float
    violation : float
        The total violation, from the same pass.
    feasible : bool
        The strict test of the same point.
    grad : ndarray, shape (d,), or (0,) without Jacobians
    G : ndarray, shape (k,)
        Inequalities, satisfied where ``<= 0``.
    G_jac : ndarray, shape (k, d), or (k, 0) without Jacobians
    H : ndarray, shape (l,)
        Equalities, satisfied where ``= 0``.
    H_jac : ndarray, shape (l, d), or (l, 0)
    """

    cost: float
    violation: float
    feasible: bool
    grad: np.ndarray
    G: np.ndarray
    G_jac: np.ndarray
    H: np.ndarray
    H_jac: np.ndarray

    # computed once: SLSQP asks for them at every iteration, and a Jacobian of 30 robots is megabytes
    @functools.cached_property
    def ineq(self) -> np.ndarray:
        """The inequalities in scipy's sign, ``-G >= 0``."""
        return -self.G

    @functools.cached_property
    def ineq_jac(self) -> np.ndarray:
        return -self.G_jac

    @classmethod
    def from_scipy(cls, cost, violation, feasible, grad, ineq, ineq_jac, H, H_jac) -> SmoothConstraints:
        """From inequalities in scipy's sign (``ineq >= 0``), which it keeps as :attr:`ineq` and :attr:`ineq_jac`."""
        out = object.__new__(cls)  # frozen: the fields go in as the dataclass's own __init__ puts them
        # G and G_jac are left to __getattr__, made at first use: SLSQP reads only the scipy-sign pair, and a
        # 30-robot Jacobian's negated copy costs more than its own computation
        out.__dict__.update(
            cost=cost,
            violation=violation,
            feasible=feasible,
            grad=grad,
            H=H,
            H_jac=H_jac,
            ineq=ineq,  # the cached properties' values
            ineq_jac=ineq_jac,
        )
        return out

    def __getattr__(self, name: str):
        # only reached for an attribute not in the instance: the pymoo-sign pair of a from_scipy instance
        if name in ("G", "G_jac"):
            d = self.__dict__
            if "ineq" in d:
                value = -d["ineq" if name == "G" else "ineq_jac"]  # negation is exact: the same numbers
                d[name] = value
                return value
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @classmethod
    def values_rows(cls, cost, violation, feasible, ineq, H, jac_cols: int = 0) -> list[SmoothConstraints]:
        """One value-only instance per row of a batch, as :meth:`from_scipy` would make each.

        ``cost``, ``violation``, ``feasible`` (N,), ``ineq`` (N, k) in scipy's sign, ``H`` (N, l); the
        Jacobians are empty, ``(k, jac_cols)`` and ``(l, jac_cols)`` (``jac_cols`` is 0 or, with no
        constraint, may be ``d``). The rows are views of the batch's arrays, and the empty arrays are
        shared (they hold no element): gradient methods' forward differences ask for thousands of points.
        """
        k, d0 = ineq.shape[1], np.zeros(0)
        ineq_jac, H_jac = np.zeros((k, jac_cols)), np.zeros((H.shape[1], jac_cols))
        return [
            cls.from_scipy(c, v, f, d0, ineq[i], ineq_jac, H[i], H_jac)
            for i, (c, v, f) in enumerate(zip(cost.tolist(), violation.tolist(), feasible.tolist(), strict=True))
        ]

    @property
    def eq(self) -> np.ndarray:
        """The equalities, ``H = 0`` (the same in both conventions)."""
        return self.H

    @property
    def eq_jac(self) -> np.ndarray:
        return self.H_jac
