"""The shared checks of user input: integers, numbers, choices, names, flags, types, callables, paths, seeds.

Each returns the value in its proper type or raises :class:`GlobalcoopError`
with a message that names ``what`` (a field or an argument).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .errors import GlobalcoopError

__all__ = [
    "MAX_NAME",
    "boolean",
    "check_name",
    "choice",
    "field_error",
    "function",
    "instance",
    "integer",
    "number",
    "path",
    "seed_sequence",
    "vector",
]

#: The longest name of a scenario, problem or experiment: names become parts of file names and table cells.
MAX_NAME = 100


def check_name(name, what: str) -> str:
    """A name safe as a file name's part and a table's cell: printable, at most :data:`MAX_NAME` characters,
    without ``/``, ``\\``, ``|`` or control characters; raises :class:`GlobalcoopError` naming ``what``."""
    if not isinstance(name, str) or not name.strip():
        raise GlobalcoopError(f"{what}: must be a non-empty string, got {name!r}")
    if len(name) > MAX_NAME:
        raise GlobalcoopError(f"{what}: at most {MAX_NAME} characters, got {len(name)}")
    bad = next((ch for ch in name if not ch.isprintable() or ch in "/\\|"), None)
    if bad is not None:
        raise GlobalcoopError(f"{what}: {name!r} holds {bad!r}; a name may not hold /, \\, | or control characters")
    return name


def field_error(error: type[GlobalcoopError], source: str):
    """``fail(field, message)`` making one ``error`` that names ``source`` (a file) and the field.

    The one way a file's bad field is reported: ``"<source>: field '<field>': <message>"``.
    """

    def fail(field: str, message: str) -> GlobalcoopError:
        return error(f"{source}: field '{field}': {message}")

    return fail


def integer(value, what: str, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an ``int`` in ``[low, high]`` (bools are not integers)."""
    ok = not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, np.integer))
    if ok and (low is None or value >= low) and (high is None or value <= high):
        return int(value)
    raise GlobalcoopError(f"{what}: must be {_span('an integer', low, high)}, got {value!r}")


def number(value, what: str, low: float | None = None, high: float | None = None, *, above: bool = False) -> float:
    """``value`` as a finite ``float`` in ``[low, high]`` (``(low, high]`` with ``above``)."""
    ok = not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))
    if ok and math.isfinite(value):
        v = float(value)
        if (low is None or (v > low if above else v >= low)) and (high is None or v <= high):
            return v
    if above and low is not None:
        want = f"a finite number > {low:g}" + (f" and <= {high:g}" if high is not None else "")
    else:
        want = _span("a finite number", low, high)
    raise GlobalcoopError(f"{what}: must be {want}, got {value!r}")


def boolean(value, what: str) -> bool:
    """``value`` if it is ``True`` or ``False`` (a NumPy bool too); a number or a string is not a flag."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise GlobalcoopError(f"{what}: must be True or False, got {value!r}")


def instance(value, what: str, types: type | tuple[type, ...], expected: str) -> object:
    """``value`` if it is an instance of ``types``; else an error saying what was ``expected``."""
    if isinstance(value, types):
        return value
    raise GlobalcoopError(f"{what}: expected {expected}, got {type(value).__name__}")


def function(value, what: str, optional: bool = False):
    """``value`` if it is callable (or None, when ``optional``)."""
    if callable(value) or (optional and value is None):
        return value
    raise GlobalcoopError(f"{what}: must be callable, got {value!r}")


def seed_sequence(seed, what: str = "seed") -> np.random.SeedSequence:
    """``seed`` (an integer >= 0, a ``SeedSequence`` or None, fresh entropy) as a ``SeedSequence``."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence(None if seed is None else integer(seed, f"{what} (or a SeedSequence, or None)", 0))


def vector(value, what: str, size: int) -> np.ndarray:
    """``value`` as a float array of shape ``(size,)``, finite in every coordinate."""
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GlobalcoopError(f"{what}: expected an array of {size} numbers, got {type(value).__name__}") from None
    if out.shape != (size,):
        raise GlobalcoopError(f"{what}: expected shape ({size},), got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise GlobalcoopError(f"{what}: must be finite in every coordinate")
    return out


def path(value, what: str = "path") -> Path:
    """``value`` (a ``str`` or an ``os.PathLike``) as a :class:`~pathlib.Path`."""
    if isinstance(value, (str, os.PathLike)) and str(value).strip():
        return Path(value)
    raise GlobalcoopError(f"{what}: expected a file path (str or os.PathLike), got {value!r}")


def choice(value, what: str, options: tuple) -> object:
    """``value`` if it is one of ``options``."""
    if value in options:
        return value
    raise GlobalcoopError(f"{what}: must be one of {', '.join(map(repr, options))}, got {value!r}")


def _span(kind: str, low, high) -> str:
    if low is not None and high is not None:
        return f"{kind} from {low:g} to {high:g}"
    if low is not None:
        return f"{kind} >= {low:g}"
    if high is not None:
        return f"{kind} <= {high:g}"
    return kind
