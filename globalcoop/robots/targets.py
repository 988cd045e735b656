"""Best-known costs: the fixed targets that runs are measured against.

``globalcoop/data/best_known.json`` holds, per scenario name, the lowest
strictly feasible cost any run of the project has found, the full decision
vector ``U`` that attains it, where it came from, and the scenario's
definition (so a record can never be read against a different scenario of
the same name). ``experiments/best_known.py`` produces and updates it with
large-budget runs and by folding in the runs of committed experiments.
"""

from __future__ import annotations

import json
import math
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from .._checks import instance
from ..errors import GlobalcoopError
from .problem import TrajectoryProblem
from .scenario import get_scenario, scenario_from_dict
from .testbed import families  # noqa: F401  (registers the families' instance names)

__all__ = ["BEST_KNOWN_FILE", "best_known", "best_known_for", "best_known_names", "best_known_table", "check_record"]

BEST_KNOWN_FILE = "best_known.json"


@cache
def _table() -> dict[str, dict[str, Any]]:
    path = resources.files("globalcoop") / "data" / BEST_KNOWN_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, json.JSONDecodeError) as exc:
        raise GlobalcoopError(f"{path}: unreadable best-known file: {exc}") from None
    if not isinstance(data, dict):
        raise GlobalcoopError(f"{path}: expected a JSON object of scenario records")
    return data


def best_known_table() -> dict[str, dict[str, Any]]:
    """Every record of the shipped best-known file (a copy): name -> ``{cost, U, source, scenario, ...}``."""
    return json.loads(json.dumps(_table()))


def best_known_names() -> tuple[str, ...]:
    """Scenario names with a shipped best-known value."""
    return tuple(_table())


def best_known(name: str) -> tuple[float, np.ndarray]:
    """The best-known cost of a scenario and the strictly feasible ``U`` (2nm,) that attains it.

    Parameters
    ----------
    name : str
        A scenario name: ``"case1"``, ``"case2"`` or an instance used in a
        committed experiment (:func:`best_known_names`).

    Raises
    ------
    GlobalcoopError
        If no best-known value is shipped for ``name``.

    Examples
    --------
    >>> import globalcoop as gc
    >>> cost, U = gc.best_known("case1")
    >>> cost <= -57.85, U.shape
    (True, (24,))
    >>> abs(gc.CostEvaluator(gc.get_scenario("case1")).cost(U) - cost) < 1e-9
    True
    """
    instance(name, "name", str, "a scenario name (str)")
    rec = _table().get(name)
    if rec is None:
        known = ", ".join(_table()) or "none"
        raise GlobalcoopError(f"best_known: no best-known value for scenario {name!r} (known: {known})")
    return _checked(name)


@cache
def _checked(name: str) -> tuple[float, np.ndarray]:
    """A shipped record, recomputed once a process: a damaged one raises instead of becoming a target."""
    rec = _table()[name]
    where = f"{resources.files('globalcoop') / 'data' / BEST_KNOWN_FILE}: record {name!r}"
    if not isinstance(rec, dict) or not {"cost", "U", "scenario"} <= set(rec):
        raise GlobalcoopError(f"{where}: expected the fields cost, U and scenario")
    try:
        cost = float(rec["cost"])
        U = np.array(rec["U"], dtype=float)
    except (TypeError, ValueError):
        raise GlobalcoopError(f"{where}: cost and U must be numbers") from None
    if not math.isfinite(cost) or U.ndim != 1 or not np.all(np.isfinite(U)):
        raise GlobalcoopError(f"{where}: cost and U must be finite numbers, U a flat list")
    sc = scenario_from_dict(rec["scenario"], source=where)
    if U.size != 2 * sc.n_robots * sc.n_segments:
        raise GlobalcoopError(f"{where}: U has {U.size} numbers; its scenario needs {2 * sc.n_robots * sc.n_segments}")
    check_record(name, rec, scenario=sc)  # its cost to 1e-9 and its strict feasibility, recomputed
    U.setflags(write=False)
    return cost, U


def best_known_for(name: str, scenario=None) -> tuple[float, np.ndarray] | None:
    """The best-known record of scenario ``name``, or None where none is shipped for it.

    With ``scenario`` (a :class:`~globalcoop.Scenario` or its ``to_dict()``),
    a record made for another definition of that name (a file scenario
    called ``case1`` with other noise, say) is no record of it: None.
    A damaged record raises :class:`GlobalcoopError`.
    """
    rec = _table().get(name)
    if rec is None:
        return None
    if scenario is not None:
        definition = scenario if isinstance(scenario, dict) else scenario.to_dict()
        try:
            same = _alike(scenario_from_dict(rec["scenario"], source=name).to_dict(), definition)
        except (KeyError, TypeError, ValueError):
            same = True  # a damaged record: _checked names what is wrong with it
        if not same:
            return None
    return _checked(name)


def _alike(a, b) -> bool:
    """Two scenario definitions alike to rounding (1e-12): a heading recomputed by another formula is one ulp off."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_alike(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_alike(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)
    return a == b


def check_record(name: str, rec: dict[str, Any], scenario=None) -> None:
    """Recompute a best-known record: its cost to 1e-9 and its strict feasibility; raises ``ValueError``."""
    sc = scenario if scenario is not None else get_scenario(name)
    if scenario_from_dict(rec["scenario"], source=name).to_dict() != sc.to_dict():
        raise GlobalcoopError(f"best_known: the record for {name!r} was made for a different scenario definition")
    U = np.asarray(rec["U"], dtype=float)
    pr = TrajectoryProblem(sc, "penalty")
    ev = pr.evaluate(U[None])
    if not ev.feasible[0]:
        raise GlobalcoopError(f"best_known: the record for {name!r} is not strictly feasible")
    if not math.isclose(float(ev.cost[0]), float(rec["cost"]), abs_tol=1e-9):
        raise GlobalcoopError(f"best_known: the record for {name!r} has cost {rec['cost']}, recomputed {ev.cost[0]}")
