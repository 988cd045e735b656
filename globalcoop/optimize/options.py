"""Method options: frozen dataclasses whose fields carry their checks and their documentation.

Each field of an options class is declared with :func:`option`: its
default, its range or its choices, and a sentence on what it does and where
its default comes from, side by side. The checks run on construction; the
class's docstring gains an ``Attributes`` section written from the same
fields, and :func:`~globalcoop.method_options` (``globalcoop methods NAME``)
reads them. A method that reuses another's option takes it with
:func:`inherited`, default and documentation included, instead of repeating
its value.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import textwrap
import typing
import warnings
from typing import Any, ClassVar

import numpy as np

from .._checks import boolean, choice, instance, integer, number
from ..errors import GlobalcoopError

__all__ = ["Options", "allowed_values", "field_doc", "inherited", "option"]

#: The metadata keys of an option's field.
_KEYS = ("low", "high", "open_low", "choices", "doc")


def option(
    default: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    open_low: bool = False,
    choices: tuple | None = None,
    doc: str = "",
) -> Any:
    """A field of an :class:`Options` class: its default, its allowed values and its documentation.

    Parameters
    ----------
    default : object
        The default value (immutable: a number, a string, a tuple or None).
    low, high : float, optional
        The inclusive range of a number (of each number of a tuple); None
        for no bound on that side. ``None`` as a value is always allowed for
        a field typed ``X | None``.
    open_low : bool
        Exclude ``low`` itself (``(low, high]``).
    choices : tuple, optional
        The allowed values, for a string.
    doc : str
        What the option does and where its default comes from (a rule, a
        paper, a library's default, or the training data it was chosen on).

    Returns
    -------
    dataclasses.Field

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> import globalcoop as gc
    >>> @dataclass(frozen=True)
    ... class RandomOptions(gc.Options):
    ...     batch: int = gc.option(16, low=1, doc="points a batch (not tuned)")
    >>> RandomOptions(batch=0)
    Traceback (most recent call last):
    ...
    globalcoop.errors.GlobalcoopError: batch: must be a finite number >= 1, got 0
    """
    for name, bound in (("low", low), ("high", high)):
        if bound is not None:
            number(bound, f"option: {name}")
    boolean(open_low, "option: open_low")
    if choices is not None:
        instance(choices, "option: choices", tuple, "a tuple of the allowed values")
    instance(doc, "option: doc", str, "text (str)")
    meta = {"low": low, "high": high, "open_low": bool(open_low), "choices": choices, "doc": str(doc)}
    return dataclasses.field(default=default, metadata=meta)


def inherited(options: type, name: str, default: Any = dataclasses.MISSING) -> Any:
    """The field ``name`` of another options class, with its checks and documentation (and its default unless given).

    ``cmaes+slsqp`` reads its ``sigma0`` from :class:`CMAOptions` this way,
    so that the two cannot drift apart.
    """
    f = options.__dataclass_fields__[name]
    meta = _metadata(options, name)
    return dataclasses.field(default=f.default if default is dataclasses.MISSING else default, metadata=meta)


def _metadata(cls: type, name: str) -> dict[str, Any]:
    """The checks and documentation of field ``name``: its own, else the nearest base class's that has them.

    A subclass that only changes a default (``restarts: str = "ipop"``)
    keeps its base's checks this way.
    """
    for klass in cls.__mro__:
        f = getattr(klass, "__dataclass_fields__", {}).get(name)
        if f is not None and f.metadata:
            return dict(f.metadata)
    return {}


def _legacy(cls: type, name: str) -> dict[str, Any]:
    """A field's checks from the former class dictionaries ``_ranges``, ``_open`` and ``_choices``."""
    out: dict[str, Any] = {}
    ranges, opened, choices = (getattr(cls, k, None) or {} for k in ("_ranges", "_open", "_choices"))
    if name in ranges:
        out["low"], out["high"] = ranges[name]
        out["open_low"] = name in opened
    if name in choices:
        out["choices"] = tuple(choices[name])
    return out


@functools.cache
def _checks(cls: type) -> tuple[tuple[str, Any, dict[str, Any]], ...]:
    """Per field of an options class: its name, its resolved type and its checks (once per class)."""
    hints = typing.get_type_hints(cls)
    return tuple(
        (f.name, hints[f.name], _metadata(cls, f.name) or _legacy(cls, f.name)) for f in dataclasses.fields(cls)
    )


def allowed_values(cls: type, name: str) -> str:
    """What field ``name`` of ``cls`` allows, in words: ``"[1, inf)"``, ``"one of 'a', 'b'"`` or ``""``."""
    meta = _metadata(cls, name) or _legacy(cls, name)
    if meta.get("choices"):
        return "one of " + ", ".join(map(repr, meta["choices"]))
    lo, hi = meta.get("low"), meta.get("high")
    if lo is None and hi is None:
        return ""
    left = "(" if meta.get("open_low") else "["
    return f"{left}{'-inf' if lo is None else f'{lo:g}'}, {'inf)' if hi is None else f'{hi:g}]'}"


def field_doc(cls: type, name: str) -> str:
    """What field ``name`` of options class ``cls`` does and where its default comes from (its ``doc``; "" if none)."""
    return str(_metadata(cls, name).get("doc", ""))


class Options:
    """Base of every method's options: a frozen dataclass whose fields are checked on construction.

    Each field is checked against its type hint (``int``, ``float``, ``bool``,
    ``str``, ``X | None``, ``tuple[float, ...]``; an ``int`` is accepted for a
    ``float`` and a list for a tuple), then against the range or the choices
    its :func:`option` declares. A subclass adds cross-field rules in
    ``_check``. (The former class dictionaries ``_ranges``, ``_open`` and
    ``_choices`` still work, with a ``DeprecationWarning``.)
    """

    _ranges: ClassVar[dict[str, tuple]] = {}
    _open: ClassVar[frozenset[str]] = frozenset()
    _choices: ClassVar[dict[str, tuple]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if any(k in cls.__dict__ for k in ("_ranges", "_open", "_choices")):
            warnings.warn(
                f"{cls.__name__}: the class dictionaries _ranges, _open and _choices are deprecated; declare each "
                "field with globalcoop.option(default, low=..., high=..., choices=..., doc=...)",
                DeprecationWarning,
                stacklevel=2,
            )
        section = _attributes_section(cls)
        if section:
            cls.__doc__ = inspect.cleandoc(cls.__doc__ or "") + "\n\n" + section + "\n"

    def __post_init__(self) -> None:
        for name, hint, meta in _checks(type(self)):
            v = _coerce(name, getattr(self, name), hint)
            object.__setattr__(self, name, v)
            if v is None:
                continue
            if meta.get("choices"):
                choice(v, name, meta["choices"])
            if meta.get("low") is not None or meta.get("high") is not None:
                for x in v if isinstance(v, tuple) else (v,):
                    number(x, name, meta.get("low"), meta.get("high"), above=meta.get("open_low", False))
        self._check()

    def _check(self) -> None:
        """Cross-field rules of a subclass."""


def _attributes_section(cls: type) -> str:
    """The numpydoc ``Attributes`` section of the fields ``cls`` itself declares with a ``doc`` (at class creation).

    Consecutive fields that share one text are listed together, as numpydoc does.
    """
    annotations = inspect.get_annotations(cls)
    rows: list[tuple[list[str], str, str]] = []
    for name, hint in annotations.items():
        f = cls.__dict__.get(name)
        if not isinstance(f, dataclasses.Field) or not f.metadata.get("doc"):
            continue
        head = f"{hint}, default {f.default!r}"
        if rows and rows[-1][2] == f.metadata["doc"]:
            rows[-1][0].append(name)
            continue
        rows.append(([name], head, f.metadata["doc"]))
    if not rows:
        return ""
    out = ["Attributes", "----------"]
    for names, head, doc in rows:
        out.append(f"{', '.join(names)} : {head if len(names) == 1 else head.split(',')[0]}")
        out += textwrap.wrap(doc, 100, initial_indent="    ", subsequent_indent="    ")
    return "\n".join(out)


def _coerce(name: str, v, hint):
    """``v`` as the type ``hint`` names (checked by :mod:`globalcoop._checks`), or an error naming the field."""
    args = typing.get_args(hint)
    if type(None) in args:  # X | None
        if v is None:
            return None
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(v, (tuple, list)) or (args[-1] is not Ellipsis and len(v) != len(args)):
            raise GlobalcoopError(f"{name} must be a sequence of {len(args)} numbers, got {v!r}")
        return tuple(_coerce(name, x, args[0]) for x in v)
    if hint is bool:
        if not isinstance(v, (bool, np.bool_)):
            raise GlobalcoopError(f"{name} must be true or false, got {v!r}")
        return bool(v)
    if hint is int:
        return integer(v, name)
    if hint is float:
        return number(v, name)
    if hint is str:
        if not isinstance(v, str):
            raise GlobalcoopError(f"{name} must be a string, got {v!r}")
        return v
    return v
