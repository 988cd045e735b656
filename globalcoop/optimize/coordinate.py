"""Separable problems: a probe that tells them apart, and the coordinate-wise search that solves them.

A function is separable when ``f(x) = g_1(x_1) + ... + g_d(x_d) + c``. Then
every mixed second difference vanishes,

    D_ij = f(x + h_i e_i + h_j e_j) - f(x + h_i e_i) - f(x + h_j e_j) + f(x) = 0,

and the ``d``-dimensional problem is ``d`` one-dimensional ones: a grid along
each coordinate finds each ``g_i``'s global basin, and Brent's method in the
best grid cell its minimum, to the last digits, at a cost linear in ``d``. A
rotation-invariant method cannot use this: CMA-ES on separable Rastrigin in
20-D reaches 7% of COCO's targets at 1,000 x d evaluations. COCO's best
hybrids test for it for the same reason (HCMA runs STEP, a coordinate-wise
line search, on the separable functions; Loshchilov, Schoenauer & Sebag,
2013).

:func:`separability_probe` is the test ``auto`` runs before it picks a
method; ``coordinate`` (:class:`CoordinateOptions`) is the search, a method
of its own on any problem: on one that is not separable it is cyclic
coordinate descent, pass after pass while a pass improves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from .base import Objective, Options
from .options import option
from .registry import register_method

__all__ = ["CoordinateOptions", "probe_pairs", "separability_probe"]


def probe_pairs(d: int) -> list[tuple[int, int]]:
    """The coordinate pairs the probe crosses: each with its neighbour and with the one half-way round.

    Every coordinate is in at least two pairs (one when ``d == 2``), and for
    ``d`` up to 5 every pair is crossed; at most ``2 d`` pairs in all.
    """
    pairs = {tuple(sorted((i, (i + s) % d))) for s in {1, d // 2} for i in range(d) if s % d}
    return sorted(pairs)


def separability_probe(obj: Objective, x0: np.ndarray, rel_tol: float = 1e-9) -> bool:
    """Whether the problem looks separable at ``x0``: every probed mixed difference zero to ``rel_tol``.

    Evaluates, as one batch, ``x0`` moved by a tenth of the box along each
    coordinate (``d`` points, towards the wider side) and along each pair of
    :func:`probe_pairs` (at most ``2 d`` points); ``f(x0)`` is the run's
    start value. ``|D_ij| <= rel_tol * max(|f|)`` over the four values of
    each pair is separable: a separable function's differences are rounding
    (about ``1e-15`` of the values), a coupled one's are of the size of its
    curvature. A non-finite value answers no; a problem with one variable is
    separable without a test.

    Parameters
    ----------
    obj : Objective
        The run's objective, charged for the probe's ``d + len(probe_pairs(d))`` evaluations.
    x0 : ndarray, shape (d,)
    rel_tol : float

    Returns
    -------
    bool
    """
    d = len(x0)
    if d == 1:
        return True
    h = 0.1 * (obj.upper - obj.lower)
    h = np.where(x0 + h <= obj.upper, h, -h)
    i, j = np.array(probe_pairs(d)).T
    singles = x0 + np.diag(h)
    doubles = singles[i]
    doubles[np.arange(len(j)), j] = singles[j, j]
    f0 = obj.start_value if obj.start_value is not None else float(obj(x0[None])[0])
    f = obj(np.vstack([singles, doubles]))
    if not (np.isfinite(f).all() and np.isfinite(f0)):
        return False
    fi, fij = f[:d], f[d:]
    mixed = fij - fi[i] - fi[j] + f0
    scale = np.max(np.abs(np.stack([fij, fi[i], fi[j], np.full(len(i), f0)])), axis=0)
    return bool(np.all(np.abs(mixed) <= rel_tol * scale))


@dataclass(frozen=True)
class CoordinateOptions(Options):
    """Options of ``coordinate``. None is tuned: the grid must hold each coordinate's basins, Brent the rest."""

    grid_share: float = option(
        0.5,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "the share of a pass's budget spent on the grids (every coordinate's, in batches of ``batch`` "
            "rows); the rest goes to Brent's method in each coordinate's best grid cell."
        ),
    )
    passes: int = option(
        0,
        low=0,
        doc=(
            "passes over the coordinates at most; 0 (the default): until a pass improves by less than ``ftol`` "
            "or the budget is spent. On a separable problem a second pass finds nothing the first did not."
        ),
    )
    ftol: float = option(1e-12, low=0, doc="the relative improvement below which a pass ends the run.")
    batch: int = option(
        256,
        low=1,
        doc=(
            "rows per batch of the grids: the evaluator's throughput per row is flat beyond a few hundred "
            "(``results/bench.md``), and a callback or a time limit acts between batches."
        ),
    )


class _Pass:
    """One pass: the grids of every coordinate from ``x`` in batches, then Brent coordinate by coordinate."""

    def __init__(self, obj: Objective, opts: CoordinateOptions) -> None:
        self.obj, self.opts = obj, opts

    def run(self, x: np.ndarray, fx: float) -> tuple[np.ndarray, float]:
        obj, d = self.obj, len(x)
        per = obj.remaining // d
        size = max(3, int(self.opts.grid_share * per))
        grids = np.linspace(obj.lower, obj.upper, size).T  # (d, size)
        X = np.repeat(x[None], d * size, axis=0)
        X[np.arange(d * size), np.repeat(np.arange(d), size)] = grids.ravel()
        F = np.concatenate([obj(X[i : i + self.opts.batch]) for i in range(0, len(X), self.opts.batch)])
        F = F.reshape(d, size)
        refine = max(1, (obj.remaining // d) - 1)
        x = x.copy()
        for k in range(d):
            j = int(np.argmin(F[k]))
            if grids[k, j] != x[k]:  # the grid's best, evaluated at the pass's base: again at the current point
                trial = x.copy()
                trial[k] = grids[k, j]
                value = float(obj(trial[None])[0])
                if value < fx:
                    x, fx = trial, value
            a, b = grids[k, max(j - 1, 0)], grids[k, min(j + 1, size - 1)]
            x, fx = self._brent(x, fx, k, a, b, refine)
        return x, fx

    def _brent(self, x: np.ndarray, fx: float, k: int, a: float, b: float, maxiter: int) -> tuple[np.ndarray, float]:
        if not b > a:
            return x, fx
        obj, trial = self.obj, x.copy()

        def g(t: float) -> float:
            trial[k] = t
            return float(obj(trial[None])[0])

        xatol = 1e-12 * float(obj.upper[k] - obj.lower[k])  # Brent's own sqrt(eps) |x| term rules
        res = minimize_scalar(g, bounds=(a, b), method="bounded", options={"xatol": xatol, "maxiter": maxiter})
        if res.fun < fx:
            x = x.copy()
            x[k] = res.x
            return x, float(res.fun)
        return x, fx


@register_method(
    "coordinate",
    CoordinateOptions,
    "coordinate-wise global line search: every coordinate's grid in batches, then Brent; exact on separable problems",
    deterministic=True,
)
def _coordinate(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: CoordinateOptions):
    x = np.clip(np.asarray(x0, dtype=float), obj.lower, obj.upper)
    fx = obj.start_value if obj.start_value is not None and np.array_equal(x, x0) else float(obj(x[None])[0])
    run, nit = _Pass(obj, opts), 0
    while obj.remaining > len(x) and (opts.passes == 0 or nit < opts.passes):
        before = fx
        x, fx = run.run(x, fx)
        nit += 1
        if not before - fx > opts.ftol * max(1.0, abs(fx)):
            return nit, f"a pass improved by less than ftol after {nit} pass(es)"
    return nit, f"{nit} pass(es)"
