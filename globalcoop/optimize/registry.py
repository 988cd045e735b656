"""The method registry: ``register_method``, ``methods``, ``method_spec`` and the typed options of a method."""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .._checks import boolean, check_name, instance
from .._registry import Registry
from ..errors import GlobalcoopError
from .options import allowed_values, field_doc

__all__ = [
    "MethodSpec",
    "OptionInfo",
    "did_you_mean",
    "method_options",
    "method_spec",
    "method_summary",
    "methods",
    "parse_options",
    "register_method",
    "register_prefix",
]


@dataclass(frozen=True)
class MethodSpec:
    name: str
    solve: Callable[..., tuple[int, str]]
    options: type
    summary: str
    #: the library that does the work, the module to import for it, and the extra that installs it
    library: str = "globalcoop"
    module: str | None = None
    extra: str | None = None
    #: the method ignores its seed: runs with different seeds are one run repeated
    deterministic: bool = False
    #: fields of a shared options class that this method does not use: giving one is refused
    ignores: frozenset[str] = frozenset()

    def available(self) -> bool:
        """Whether the method's library imports here."""
        if self.module is None:
            return True
        import importlib.util

        return importlib.util.find_spec(self.module) is not None

    def version(self) -> str | None:
        """The installed version of the method's library, or None if it is absent."""
        from importlib import metadata

        try:
            return metadata.version(self.library if self.module else "globalcoop")
        except metadata.PackageNotFoundError:
            return None

    def install(self) -> str:
        return f'pip install "globalcoop[{self.extra}]"' if self.extra else ""


#: Every registered method, by name.
REGISTRY: Registry[MethodSpec] = Registry("method")
#: prefix -> resolver(name after the prefix) -> MethodSpec or None: every optimizer of a library's own registry
PREFIXES: Registry[Callable[[str], MethodSpec | None]] = Registry("method prefix")


def register_prefix(prefix: str, resolve: Callable[[str], MethodSpec | None]) -> None:
    """Resolve ``"<prefix>:<NAME>"`` method names that are not registered one by one (a library's registry)."""
    PREFIXES.add(prefix, resolve, replace=True)


def register_method(
    name: str,
    options: type,
    summary: str,
    *,
    replace: bool = False,
    library: str = "globalcoop",
    module: str | None = None,
    extra: str | None = None,
    deterministic: bool = False,
    ignores: frozenset[str] | tuple[str, ...] = (),
):
    """Decorator: register ``solve(objective, x0, rng, options) -> (nit, message)`` as method ``name``.

    Parameters
    ----------
    name : str
        The name :func:`minimize` and experiment files use.
    options : type
        A frozen dataclass of the method's options (subclass
        :class:`Options` to get every field checked); :func:`minimize`
        builds it from the ``options`` mapping.
    summary : str
        One line for ``globalcoop methods``.
    replace : bool
        Registering a name that exists raises unless this is true.
    library, module, extra : str
        The library that does the work (a PyPI name, for its version), the
        module to import for it, and the optional extra that installs it; a
        method whose module is absent stays listed, with that install command.
    ignores : tuple of str
        Fields of a shared options class that this method does not use
        (``optuna:tpe`` has no ``sigma0``): giving one is refused.
    deterministic : bool
        The method ignores its seed (the report then compares two such
        methods exactly, without a test: their seeds replicate nothing).

    Notes
    -----
    ``solve`` sees the problem only through its :class:`Objective`: ``objective(X)``
    evaluates a batch ``X (N, d)`` within the budget, ``objective.lower`` and
    ``.upper`` are the bounds, and :class:`BudgetExhausted` ends the run normally.

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class RandomOptions(gc.Options):
    ...     batch: int = 32
    >>> @gc.register_method("random-search-doc", RandomOptions, "uniform random search")
    ... def random_search(obj, x0, rng, opts):
    ...     while not obj.exhausted:
    ...         obj(rng.uniform(obj.lower, obj.upper, (opts.batch, len(x0))))
    ...     return 0, "budget spent"
    >>> r = gc.minimize(lambda X: (X**2).sum(axis=1), "random-search-doc", budget=500, seed=0,
    ...                 bounds=([-1.0] * 2, [1.0] * 2))
    >>> r.nfev, r.fun < 0.05
    (500, True)
    """
    check_name(name, "register_method: name")  # names become table cells and parts of file names
    instance(summary, "register_method: summary", str, "one line of text (str)")
    boolean(replace, "register_method: replace")
    boolean(deterministic, "register_method: deterministic")
    if not (isinstance(options, type) and dataclasses.is_dataclass(options)):
        raise GlobalcoopError(f"register_method: options for {name!r} must be a dataclass type, got {options!r}")

    def deco(fn):
        REGISTRY.add(
            name,
            MethodSpec(name, fn, options, summary, library, module, extra, deterministic, frozenset(ignores)),
            replace=replace,
        )
        return fn

    return deco


#: The internal spelling of :func:`register_method`.
def __getattr__(name: str):
    if name == "register":  # the former name of register_method, kept for one release
        import warnings

        warnings.warn(
            "globalcoop.optimize.registry.register is now register_method; the old name goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return register_method
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register_variants(solve: Callable[..., tuple[int, str]], *variants: tuple[str, type, str]) -> None:
    """Register one solver under several names, each ``(name, options class, summary)``.

    The options class is what tells the variants apart (their defaults), so
    a former default stays registered, bit for bit, beside the new one.
    """
    for name, options, summary in variants:
        register_method(name, options, summary)(solve)


def methods() -> tuple[str, ...]:
    """Names of the registered methods (complete on import of :mod:`globalcoop`)."""
    return REGISTRY.names()


def method_summary(name: str) -> str:
    """The one-line summary of a registered method."""
    return _spec(name).summary


def method_spec(name: str) -> MethodSpec:
    """The registration of method ``name`` (library, version, availability); unknown names raise."""
    return _spec(name)


def _spec(name: str) -> MethodSpec:
    spec = REGISTRY.get(name)
    if spec is not None:
        return spec
    if isinstance(name, str) and ":" in name:
        prefix, rest = name.split(":", 1)
        if prefix in PREFIXES:
            spec = PREFIXES.get(prefix)(rest)
            if spec is not None:
                return spec
    raise GlobalcoopError(
        f"method: unknown {name!r}{did_you_mean(name, REGISTRY.names())}; registered: {', '.join(REGISTRY)}"
    )


def did_you_mean(name, known) -> str:
    """``" (did you mean 'x'?)"`` for the known names closest to ``name`` (case aside), or ``""``."""
    if not isinstance(name, str):
        return ""
    lower = {k.lower(): k for k in known}
    close = [lower[c] for c in difflib.get_close_matches(name.lower(), list(lower), n=2, cutoff=0.6)]
    return f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""


@dataclass(frozen=True)
class OptionInfo:
    """One option of a method (:func:`method_options`).

    Attributes
    ----------
    name : str
    type : str
        Its type as written in the options class.
    default : object
    allowed : str
        Its range (``[low, high]``, ``(low, high]``) or its choices; ``""`` when any value of its type is allowed.
    source : str
        Where the default comes from, from the options class's documentation.
    """

    name: str
    type: str
    default: Any
    allowed: str
    source: str


def method_options(name: str) -> tuple[OptionInfo, ...]:
    """The options of method ``name``: each one's type, default, allowed values and where its default comes from.

    Examples
    --------
    >>> import globalcoop as gc
    >>> [(o.name, o.default) for o in gc.method_options("cmaes")][:3]
    [('popsize', None), ('sigma0', 0.055), ('restarts', 'bipop')]
    >>> [(o.name, o.default) for o in gc.method_options("cmaes")][3:]
    [('active', True), ('space', 'box'), ('restart_sigma', 0.2)]
    """
    instance(name, "name", str, "a method name (str)")
    spec = _spec(name)
    cls = spec.options
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name in spec.ignores:  # not this method's option
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        doc = field_doc(cls, f.name)
        out.append(OptionInfo(f.name, _type_name(hints[f.name]), default, allowed_values(cls, f.name), doc))
    return tuple(out)


def _type_name(hint) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def parse_options(method: str, options: dict[str, Any] | None):
    """Method options from a mapping into the method's typed, frozen options class."""
    spec = _spec(method)
    if options is not None and not isinstance(options, dict):
        raise GlobalcoopError(f"options for method {method!r}: expected a mapping of option names, got {options!r}")
    options = dict(options or {})
    fields = {f.name: f for f in dataclasses.fields(spec.options)}
    unknown = sorted(set(options) - (set(fields) - spec.ignores))
    if unknown:
        known = ", ".join(f for f in fields if f not in spec.ignores) or "none"
        unused = [u for u in unknown if u in spec.ignores]
        why = (
            f"{', '.join(map(repr, unused))} does nothing for {method!r}"
            if unused
            else f"unknown option(s) {', '.join(map(repr, unknown))} for method {method!r}"
        )
        raise GlobalcoopError(f"options: {why} (known: {known})")
    try:
        return spec.options(**options)
    except (TypeError, ValueError) as exc:
        raise GlobalcoopError(f"options for method {method!r}: {exc}") from None
