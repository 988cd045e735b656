"""The former import paths of modules that moved, kept for one release behind a ``DeprecationWarning``.

``import globalcoop.scenario`` (or ``from globalcoop.scenario import Scenario``)
gives the module now at ``globalcoop.robots.scenario``, the same module object,
and warns once a process. No file stands at the old path: a finder on
``sys.meta_path`` answers for it, as pymoo's and optuna's deprecation helpers
do with ``__getattr__``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

__all__ = ["MOVED", "install"]

#: former dotted path -> present one
MOVED = {
    **{
        f"globalcoop.{m}": f"globalcoop.robots.{m}"
        for m in ("scenario", "evaluator", "montecarlo", "perturbed", "problem", "refine", "testbed", "targets")
    },
    "globalcoop.runner": "globalcoop.experiment",
}


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def __init__(self) -> None:
        self._specs: dict[str, importlib.machinery.ModuleSpec] = {}

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, is_package=False)

    def create_module(self, spec):
        new = MOVED[spec.name]
        # stacklevel 2: the import line (warnings skips the frames of importlib's machinery itself)
        warnings.warn(
            f"{spec.name} moved to {new}; the old path goes in the next release", DeprecationWarning, stacklevel=2
        )
        module = importlib.import_module(new)
        self._specs[spec.name] = module.__spec__  # the import system sets __spec__ to the old name's: put it back
        return module

    def exec_module(self, module) -> None:  # the module is the present one, already run: only its own spec back
        module.__spec__ = self._specs.pop(module.__spec__.name, module.__spec__)


def install() -> None:
    """Put the finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
