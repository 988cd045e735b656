"""The one registry of names: methods, scenarios, guesses and scenario resolvers all keep theirs in one."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Generic, TypeVar

from ._checks import boolean
from .errors import GlobalcoopError

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Names mapped to values, in registration order; a name is registered once unless replaced.

    Parameters
    ----------
    what : str
        What a value is ("method", "scenario", ...), for the messages.

    Notes
    -----
    Registering a name twice raises unless ``replace=True``, or unless the
    new value comes from the same place as the old (the same module and
    qualified name): a module imported again, as Dask's upload of a plugin
    does (import, then reload), registers what it registered before.
    """

    def __init__(self, what: str) -> None:
        self.what = what
        self._items: dict[str, T] = {}

    def add(self, name: str, value: T, *, replace: bool = False) -> T:
        """Register ``value`` as ``name``; returns ``value``."""
        if not isinstance(name, str) or not name:
            raise GlobalcoopError(f"register: the {self.what} name must be a non-empty string, got {name!r}")
        boolean(replace, f"register {self.what} {name!r}: replace")
        if name in self._items and not replace and not _same_origin(self._items[name], value):
            raise GlobalcoopError(f"{self.what} {name!r} is already registered (pass replace=True to replace it)")
        self._items[name] = value
        return value

    def get(self, name: str) -> T | None:
        """The value registered as ``name``, or None (also for a ``name`` that is not a string)."""
        if not isinstance(name, str):
            return None
        return self._items.get(name) if isinstance(name, str) else None

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._items)

    def values(self) -> tuple[T, ...]:
        return tuple(self._items.values())

    def remove(self, name: str) -> None:
        """Forget ``name`` (tests and plugins that clean up after themselves)."""
        self._items.pop(name, None)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)


def _origin(value) -> tuple[str, str, int] | None:
    """Where a registered value was defined: its (or its ``solve``'s) module and qualified name.

    A lambda's qualified name names nothing (``<lambda>``), so its first line
    tells two lambdas of one module apart; a named function is known by its
    name alone, so that a module imported again after an edit (Dask's upload
    imports, then reloads) registers what it registered before.
    """
    if isinstance(value, tuple) and value:  # (function, its companions), as a guess is kept
        value = value[0]
    fn = getattr(value, "solve", value)
    module, qualname = getattr(fn, "__module__", None), getattr(fn, "__qualname__", None)
    anonymous = isinstance(qualname, str) and qualname.endswith("<lambda>")
    line = getattr(getattr(fn, "__code__", None), "co_firstlineno", -1) if anonymous else -1
    return (module, qualname, line) if module and qualname else None


def _same_origin(old, new) -> bool:
    return _origin(old) is not None and _origin(old) == _origin(new)
