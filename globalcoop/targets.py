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

from .errors import GlobalcoopError
from .problem import TrajectoryProblem
from .scenario import get_scenario, scenario_from_dict
from .testbed import families  # noqa: F401  (registers the families' instance names)

__all__ = ["BEST_KNOWN_FILE", "best_known", "best_known_names", "best_known_table", "check_record"]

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
    rec = _table().get(name)
    if rec is None:
        known = ", ".join(_table()) or "none"
        raise GlobalcoopError(f"best_known: no best-known value for scenario {name!r} (known: {known})")
    U = np.array(rec["U"], dtype=float)
    U.setflags(write=False)
    return float(rec["cost"]), U


def check_record(name: str, rec: dict[str, Any], scenario=None) -> None:
    """Recompute a best-known record: its cost to 1e-9 and its strict feasibility; raises ``ValueError``."""
    sc = scenario if scenario is not None else get_scenario(name)
    if scenario_from_dict(rec["scenario"], source=name).to_dict() != sc.to_dict():
        raise GlobalcoopError(f"best_known: the record for {name!r} was made for a different scenario definition")
    U = np.asarray(rec["U"], dtype=float)
    pr = TrajectoryProblem(sc, "penalty")
    ev = pr.evaluate_full(U[None])
    if not ev.feasible[0]:
        raise GlobalcoopError(f"best_known: the record for {name!r} is not strictly feasible")
    if not math.isclose(float(ev.cost[0]), float(rec["cost"]), abs_tol=1e-9):
        raise GlobalcoopError(f"best_known: the record for {name!r} has cost {rec['cost']}, recomputed {ev.cost[0]}")
