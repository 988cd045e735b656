"""scipy's constraint forms, as the problem contract's vectorised ``ineq(X) (N, k) <= 0`` and ``eq(X) (N, l) = 0``.

:func:`~globalcoop.minimize` on a plain callable takes ``constraints=`` in
any of scipy's forms, one or a list of them:

- ``{"type": "ineq", "fun": g, "args": ()}``: ``g(x) >= 0`` (scipy's sign);
- ``{"type": "eq", "fun": h}``: ``h(x) = 0``;
- ``scipy.optimize.NonlinearConstraint(fun, lb, ub)``: ``lb <= fun(x) <= ub``
  (an equality where ``lb == ub``, a side dropped where it is infinite);
- ``scipy.optimize.LinearConstraint(A, lb, ub)``: ``lb <= A x <= ub``, evaluated for a whole batch at once.

Functions of one point (dicts, ``NonlinearConstraint``) are called row by
row; a ``LinearConstraint`` is one matrix product for the batch.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import GlobalcoopError

__all__ = ["from_scipy"]

Vectorised = Callable[[np.ndarray], np.ndarray]


def from_scipy(constraints) -> tuple[Vectorised | None, Vectorised | None]:
    """``(ineq, eq)``: vectorised callables for scipy-style ``constraints`` (None where there are none).

    Raises
    ------
    GlobalcoopError
        For anything that is not one of scipy's forms, naming the argument.
    """
    from scipy.optimize import LinearConstraint, NonlinearConstraint

    items = list(constraints) if isinstance(constraints, (list, tuple)) else [constraints]
    ineq: list[Vectorised] = []
    eq: list[Vectorised] = []
    for i, c in enumerate(items):
        where = f"constraints[{i}]" if isinstance(constraints, (list, tuple)) else "constraints"
        if isinstance(c, dict):
            kind, fun, args = c.get("type"), c.get("fun"), tuple(c.get("args", ()))
            unknown = sorted(set(c) - {"type", "fun", "args", "jac"})
            if kind not in ("ineq", "eq") or not callable(fun) or unknown:
                raise GlobalcoopError(
                    f"{where}: a constraint dict needs 'type' ('ineq' or 'eq') and a callable 'fun' (scipy's form), "
                    f"got {c!r}"
                )
            rows = _rows(fun, args, where)
            if kind == "ineq":
                ineq.append(lambda X, rows=rows: -rows(X))  # scipy's fun(x) >= 0 is G = -fun(x) <= 0
            else:
                eq.append(rows)
        elif isinstance(c, NonlinearConstraint):
            _check_bounds(c.lb, c.ub, where)
            _bounded(_rows(c.fun, (), where), c.lb, c.ub, ineq, eq)
        elif isinstance(c, LinearConstraint):
            _check_bounds(c.lb, c.ub, where)
            A = np.atleast_2d(np.asarray(c.A, dtype=float))
            _bounded(lambda X, A=A: X @ A.T, c.lb, c.ub, ineq, eq)
        else:
            raise GlobalcoopError(
                f"{where}: expected scipy's constraint forms (a dict with 'type' and 'fun', NonlinearConstraint or "
                f"LinearConstraint), got {type(c).__name__}; for a scenario's mode pass the scenario itself"
            )
    return _stack(ineq), _stack(eq)


def _rows(fun: Callable, args: tuple, where: str) -> Vectorised:
    """``fun`` of one point, applied row by row: (N, d) -> (N, m)."""

    def rows(X: np.ndarray) -> np.ndarray:
        out = [np.atleast_1d(np.asarray(fun(x, *args), dtype=float)) for x in X]
        if len({o.shape for o in out}) > 1 or any(o.ndim != 1 for o in out):
            raise GlobalcoopError(f"{where}: fun(x) must return a number or a 1-D array of one length for every x")
        return np.stack(out) if out else np.zeros((0, 0))

    return rows


def _check_bounds(lb, ub, where: str) -> None:
    """``lb`` and ``ub`` numbers, none NaN (a NaN side would be dropped without a word) and ``lb <= ub``."""
    try:
        lo, hi = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
        lo, hi = np.broadcast_arrays(lo, hi)
    except (TypeError, ValueError):
        raise GlobalcoopError(
            f"{where}: lb and ub must be numbers or arrays of one shape, got {lb!r} and {ub!r}"
        ) from None
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise GlobalcoopError(f"{where}: lb and ub must not be NaN (use -inf or inf for a side without a bound)")
    if np.any(lo > hi):
        raise GlobalcoopError(f"{where}: need lb <= ub, got lb = {lb!r}, ub = {ub!r}")


def _bounded(values: Vectorised, lb, ub, ineq: list, eq: list) -> None:
    """``lb <= values(X) <= ub`` as contract constraints: equalities where ``lb == ub``, one side per finite bound."""

    def bounds(X):
        C = values(X)
        lo = np.broadcast_to(np.asarray(lb, dtype=float), C.shape[1:])
        hi = np.broadcast_to(np.asarray(ub, dtype=float), C.shape[1:])
        return C, lo, hi

    def g(X):
        C, lo, hi = bounds(X)
        both = lo != hi
        parts = [(lo - C)[:, both & np.isfinite(lo)], (C - hi)[:, both & np.isfinite(hi)]]
        return np.concatenate(parts, axis=1)

    def h(X):
        C, lo, hi = bounds(X)
        return (C - lo)[:, lo == hi]

    ineq.append(g)
    eq.append(h)


def _stack(parts: list[Vectorised]) -> Vectorised | None:
    if not parts:
        return None

    def stacked(X: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(p(X), dtype=float).reshape(len(X), -1) for p in parts], axis=1)

    return stacked
