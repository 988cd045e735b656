"""Plugins: modules an experiment imports for their registrations (methods, scenarios, guesses)."""

from __future__ import annotations

import hashlib
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from ..errors import GlobalcoopError

__all__ = ["Plugin", "import_plugins", "load_plugin"]

#: A plugin is named as a module is: ASCII identifiers joined by dots (never a path such as "..").
_MODULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")


@dataclass(frozen=True)
class Plugin:
    """A module an experiment imports for its registrations (methods, scenarios, guesses).

    Attributes
    ----------
    name : str
        The module's import name.
    path : str or None
        Its file (``NAME.py`` or ``NAME/__init__.py``) when found beside the
        experiment file; None when it came from ``sys.path``.
    version : str
        ``__version__``, the installed distribution's version, or the first
        12 hex digits of the file's SHA-256.
    """

    name: str
    path: str | None
    version: str

    @property
    def folder(self) -> Path | None:
        """The folder to import it from again: where its file, or its package's folder, lies."""
        if not self.path:
            return None
        p = Path(self.path)
        return p.parent.parent if p.name == "__init__.py" else p.parent


def load_plugin(name: str, folder: Path | None = None) -> Plugin:
    """Import plugin module ``name``: from ``folder`` (``NAME.py`` or ``NAME/``) first, then from ``sys.path``.

    Raises
    ------
    GlobalcoopError
        If the module cannot be found or raises on import (its error is named).
    """
    import importlib
    import importlib.metadata as md
    import importlib.util

    if not isinstance(name, str) or not _MODULE.fullmatch(name):
        raise GlobalcoopError(f"plugin {name!r}: not a module name (letters, digits and _, dotted: no paths)")
    path = None
    if folder is not None:
        for cand in (folder / f"{name}.py", folder / name / "__init__.py"):
            if cand.is_file():
                path = cand.resolve()
                break
    loaded = sys.modules.get(name)
    if loaded is not None and path is not None and Path(getattr(loaded, "__file__", "") or "").resolve() != path:
        raise GlobalcoopError(
            f"plugin {name!r}: {path} would be shadowed by the module of that name imported already "
            f"({getattr(loaded, '__file__', None) or 'built in'}); rename the plugin"
        )
    try:
        if name in sys.modules:
            mod = sys.modules[name]
        elif path is not None:
            spec = importlib.util.spec_from_file_location(
                name, path, submodule_search_locations=[str(path.parent)] if path.name == "__init__.py" else None
            )
            mod = importlib.util.module_from_spec(spec)
            sys.modules[name] = mod
            try:
                spec.loader.exec_module(mod)
            except BaseException:
                del sys.modules[name]
                raise
        else:
            mod = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            where = f"{folder} or sys.path" if folder is not None else "sys.path"
            raise GlobalcoopError(f"plugin {name!r}: no module of that name in {where}") from None
        raise GlobalcoopError(f"plugin {name!r}: importing it failed: {exc}") from None
    except SystemExit as exc:  # a plugin must not end the run, least of all with a success status
        raise GlobalcoopError(f"plugin {name!r}: importing it called sys.exit({exc.code!r})") from None
    except Exception as exc:  # the plugin's own error, named, is the user's to fix
        raise GlobalcoopError(f"plugin {name!r}: importing it failed: {type(exc).__name__}: {exc}") from None
    version = getattr(mod, "__version__", None)
    if version is None:
        try:
            version = md.version(name)
        except (md.PackageNotFoundError, ValueError):
            file = getattr(mod, "__file__", None)
            version = hashlib.sha256(Path(file).read_bytes()).hexdigest()[:12] if file else "unknown"
    return Plugin(name, str(path) if path is not None else getattr(mod, "__file__", None), str(version))


def import_plugins(plugins: tuple[Plugin, ...]) -> None:
    """In a worker: import every plugin, from its recorded folder when it has one."""
    for p in plugins:
        load_plugin(p.name, p.folder)
