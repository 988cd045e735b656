"""The checks of what a problem gives and takes: its bounds, the rows its functions return, its integer coordinates."""

from __future__ import annotations

import math
import operator

import numpy as np

from ..errors import GlobalcoopError

__all__ = ["as_bounds", "as_rows", "integer_indices", "round_integers", "violations_by_name"]


def integer_indices(integers, problem) -> tuple[int, ...]:
    """``integers`` checked against ``problem``: distinct indices in ``[0, d)``, each box holding a whole value.

    Returns them as a sorted tuple; raises one clear error otherwise.
    """
    d = problem.n_var
    try:
        idx = [operator.index(i) for i in integers]
    except TypeError:
        raise GlobalcoopError(
            f"integers: expected indices of coordinates (whole numbers in [0, {d})), got {integers!r}"
        ) from None
    bad = [i for i in idx if not 0 <= i < d]
    if bad:
        raise GlobalcoopError(f"integers: index {bad[0]} is not a coordinate of a problem of {d} variables")
    if len(set(idx)) != len(idx):
        raise GlobalcoopError(f"integers: {sorted(idx)} names a coordinate twice")
    for i in idx:
        if math.ceil(problem.lower[i]) > math.floor(problem.upper[i]):
            raise GlobalcoopError(
                f"integers: coordinate {i}'s bounds [{problem.lower[i]:g}, {problem.upper[i]:g}] hold no whole number"
            )
    return tuple(sorted(idx))


def round_integers(X: np.ndarray, problem) -> np.ndarray:
    """A copy of ``X`` (N, d) with ``problem.integers`` rounded to the nearest whole values inside the bounds."""
    idx = list(problem.integers)
    X = np.array(X, dtype=float)
    X[:, idx] = np.clip(np.round(X[:, idx]), np.ceil(problem.lower[idx]), np.floor(problem.upper[idx]))
    return X


def as_rows(a, shape: tuple[int, ...], what: str, name: str) -> np.ndarray:
    """``a`` as a float array of ``shape`` ((N,) for F, (N, k) for G and H; None is no constraint)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == shape:  # the common case, checked first
        return a
    if a is None:
        if len(shape) == 1:
            raise GlobalcoopError(f"{name}: {what} returned None, expected numbers of shape {shape}")
        if shape[1] > 0:
            raise GlobalcoopError(f"{name}: {what} missing: the problem declares {shape[1]}")
        return np.zeros(shape)
    try:
        raw = np.asarray(a)
    except (TypeError, ValueError):  # ragged nested sequences
        raise GlobalcoopError(f"{name}: {what} must return numbers, got {type(a).__name__}") from None
    # real numbers only: numpy would drop an imaginary part, or parse strings, without a word
    if raw.dtype.kind not in "biuf" and not (raw.dtype.kind == "O" and _all_real(raw)):
        kind = "complex numbers" if raw.dtype.kind == "c" else f"values of type {raw.dtype}"
        raise GlobalcoopError(f"{name}: {what} must return real numbers, got {kind}")
    a = raw.astype(float, copy=False)
    if a.ndim == 0 and len(shape) == 1:
        raise GlobalcoopError(
            f"{name}: {what} returned a single number for a batch of {shape[0]}, expected shape "
            f"{shape}: a per-point function f(x) -> float needs vectorized=False"
        )
    if len(shape) == 1 and a.shape in ((shape[0], 1),):
        a = a[:, 0]
    if len(shape) == 2 and a.ndim == 1 and shape[1] == 1 and a.shape == (shape[0],):
        a = a[:, None]
    if a.shape != shape:
        raise GlobalcoopError(f"{name}: {what} returned shape {a.shape} for a batch of {shape[0]}, expected {shape}")
    return a


def _all_real(a: np.ndarray) -> bool:
    """Whether an object array holds real numbers only (Python's or numpy's ints, floats and bools)."""
    import numbers

    return all(isinstance(v, numbers.Real) for v in a.flat)


def as_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` as float arrays of one shape (d,), finite, with ``lower < upper``; one clear error else."""
    try:
        lower, upper = (np.atleast_1d(np.asarray(b, dtype=float)) for b in bounds)
    except (TypeError, ValueError):
        raise GlobalcoopError("bounds: expected (lower, upper) arrays of numbers") from None
    if lower.shape != upper.shape or lower.ndim != 1 or lower.size == 0:
        raise GlobalcoopError(f"bounds: lower {lower.shape} and upper {upper.shape} must be equal 1-D shapes")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
        raise GlobalcoopError("bounds: need finite lower < upper in every coordinate")
    return lower, upper


def violations_by_name(G: np.ndarray, H: np.ndarray) -> dict[str, float]:
    """Each constraint's violation at one point, ``G`` (k,) and ``H`` (l,): ``g1..gk``, ``h1..hl`` (NaN as inf)."""
    viol = np.concatenate([np.maximum(G, 0.0), np.abs(H)])
    viol = np.where(np.isnan(viol), np.inf, viol)  # NaN is never satisfied
    names = [f"g{i + 1}" for i in range(len(G))] + [f"h{i + 1}" for i in range(len(H))]
    return dict(zip(names, map(float, viol), strict=True))
