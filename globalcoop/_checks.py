"""The shared checks of user input: one integer check, one number check, one choice check, one name check.

Each returns the value in its proper type or raises :class:`GlobalcoopError`
with a message that names ``what`` (a field or an argument).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import GlobalcoopError

__all__ = ["MAX_NAME", "check_name", "choice", "field_error", "integer", "number"]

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
