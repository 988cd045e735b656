"""The search space the population methods and the peers share: the unit cube, and values a library can rank.

The GAs, DE, simulated annealing, basin hopping and every peer search the
unit cube mapped affinely onto the problem's bounds, so that one step size
fits every coordinate (a trajectory's speeds and turn rates have different
ranges); ``cmaes`` scales its steps per coordinate in the box instead
(``cmaes-cube`` keeps the cube).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LARGE", "UnitCube", "finite", "reflect"]

#: What a library is told for a degenerate (``inf``) point when it takes one fixed value: large, finite.
LARGE = 1e10


class UnitCube:
    """The affine map between the box ``[lower, upper]`` and the unit cube ``[0, 1]^d``.

    Parameters
    ----------
    lower, upper : ndarray, shape (d,)
    integers : sequence of int, optional
        Coordinates kept on their whole values instead: shifted by
        ``ceil(lower)`` and not scaled, so that the cube's integers are the
        box's (a library's own integer handling works on the lattice). Their
        range in the cube is ``[zlower, zupper]``, not ``[0, 1]``.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, integers=()) -> None:
        self.lower = np.array(lower, dtype=float)
        self.span = upper - lower
        self.d = len(lower)
        self.zlower, self.zupper = np.zeros(self.d), np.ones(self.d)
        idx = list(integers)
        if idx:
            self.lower[idx] = np.ceil(lower[idx])
            self.span = np.array(self.span, dtype=float)
            self.span[idx] = 1.0
            self.zlower[idx] = lower[idx] - self.lower[idx]
            self.zupper[idx] = upper[idx] - self.lower[idx]

    def to_cube(self, x: np.ndarray) -> np.ndarray:
        """Points ``x`` (..., d) of the box as points of the cube."""
        return (x - self.lower) / self.span

    def from_cube(self, z: np.ndarray) -> np.ndarray:
        """Points ``z`` (..., d) of the cube as points of the box."""
        return self.lower + z * self.span


def reflect(z: np.ndarray) -> np.ndarray:
    """Mirror points into the unit cube ``[0, 1]^d`` (a step symmetric in the box, unlike clipping)."""
    z = np.mod(z, 2.0)
    return np.where(z > 1.0, 2.0 - z, z)


def finite(f: np.ndarray, fill: float | None = None) -> np.ndarray:
    """Objective values a library can rank: every non-finite entry replaced.

    Parameters
    ----------
    f : array_like, shape (N,)
    fill : float, optional
        The value for a non-finite entry (:data:`LARGE` for libraries that
        are told one point at a time). By default, a value worse than every
        finite entry of ``f``, so that ``inf`` rows (degenerate, or past the
        budget) rank last within the batch.
    """
    f = np.asarray(f, dtype=float)
    if fill is not None:
        return np.where(np.isfinite(f), f, fill)
    bad = ~np.isfinite(f)
    if bad.any():
        top = np.max(f[~bad]) if (~bad).any() else 0.0
        f = np.where(bad, top + 1e6 * (1 + abs(top)), f)
    return f
