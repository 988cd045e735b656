"""The one catalogue of problems by name: scenarios, family instances, COCO, pymoo, and a user's own.

``get_problem(name)`` knows:

- a registered scenario (``"case1"``), a family instance (``"crossing-test-3"``)
  or a scenario file (``"my.toml"``), as its :class:`~globalcoop.TrajectoryProblem`
  in the constraint mode asked for (``constraints="repair"`` by default, or ``"penalty"``);
- ``"coco:<id>"``: a COCO problem by its id (``"coco:bbob_f008_i01_d10"``,
  ``"coco:bbob-constrained_f010_i02_d05"``; the extra ``globalcoop[coco]``);
- ``"pymoo:<name>"``: a single-objective problem of pymoo's ``get_problem`` (``"pymoo:g1"``);
- a name registered with :func:`register_problem`.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from ._checks import check_name
from ._registry import Registry
from .errors import GlobalcoopError
from .optimize.ecosystem import coco_problem, from_pymoo
from .optimize.problem import BatchProblem
from .optimize.registry import did_you_mean
from .robots.problem import TrajectoryProblem
from .robots.scenario import load_scenario, resolve_scenarios, scenario_names
from .robots.testbed import families

__all__ = [
    "COCO_RANGES",
    "PREFIXES",
    "PYMOO_SINGLE",
    "expand_problem_names",
    "get_problem",
    "problem_names",
    "register_problem",
]

#: Name prefixes that stand for a library's own catalogue.
PREFIXES = ("coco:", "pymoo:")

_PROBLEMS: Registry[Callable[[], BatchProblem]] = Registry("problem")


def register_problem(name: str, factory: Callable[[], BatchProblem], *, replace: bool = False) -> None:
    """Make ``get_problem(name)`` (and experiment files) return ``factory()``, a :class:`~globalcoop.BatchProblem`.

    Examples
    --------
    >>> import globalcoop as gc
    >>> sphere = lambda: gc.FunctionProblem(lambda X: (X**2).sum(axis=1), ([-1.0] * 2, [1.0] * 2))
    >>> gc.register_problem("sphere-doc", sphere)
    >>> gc.get_problem("sphere-doc").n_var
    2
    """
    check_name(name, "register_problem: name")
    if not callable(factory):
        raise GlobalcoopError(f"register_problem: factory for {name!r} must be callable, got {factory!r}")
    if isinstance(name, str) and name.startswith(PREFIXES):
        raise GlobalcoopError(f"register_problem: {name!r} starts with a library's prefix ({', '.join(PREFIXES)})")
    if isinstance(name, str) and (name.endswith(".toml") or resolve_scenarios(name) is not None):
        # a scenario's, a family instance's or a file's name: get_problem and experiments would disagree on it
        raise GlobalcoopError(
            f"register_problem: {name!r} is a scenario's name already (a built-in scenario, a "
            "family instance or a scenario file); choose another"
        )
    _PROBLEMS.add(name, factory, replace=replace)


#: pymoo's single-objective problems that :func:`get_problem` builds by name alone (``pymoo:<name>``); pymoo's
#: other names are multi-objective or need arguments (``knp``)
PYMOO_SINGLE = (
    "ackley",
    "cantilevered_beam",
    "griewank",
    "himmelblau",
    "pressure_vessel",
    "rastrigin",
    "rosenbrock",
    "schwefel",
    "sphere",
    "zakharov",
    *(f"g{i}" for i in range(1, 25)),
)

#: COCO's single-objective continuous suites, each as one range :func:`expand_problem_names` expands (instances
#: 1-15 are COCO's usual trials; any instance number is a problem)
COCO_RANGES = (
    "coco:bbob_f001-024_i01-15_d02,03,05,10,20,40",
    "coco:bbob-boxed_f001-024_i01-15_d02,03,05,10,20,40",
    "coco:bbob-constrained_f001-054_i01-15_d02,03,05,10,20,40",
)


def problem_names(pattern: str | None = None) -> tuple[str, ...]:
    """Every name :func:`get_problem` knows, or those that match ``pattern``.

    In order: registered problems, scenarios, the first train and test
    instances of every family (``crossing-train-0`` ... ``-9``; any index is
    an instance), pymoo's single-objective problems (:data:`PYMOO_SINGLE`),
    and COCO's single-objective suites as ranges (:data:`COCO_RANGES`).

    Parameters
    ----------
    pattern : str, optional
        Shell wildcards (``"pymoo:g*"``), case-insensitive; without a
        wildcard, a substring (``"crossing"``).

    Examples
    --------
    >>> import globalcoop as gc
    >>> gc.problem_names("pymoo:g2*")
    ('pymoo:g2', 'pymoo:g20', 'pymoo:g21', 'pymoo:g22', 'pymoo:g23', 'pymoo:g24')
    >>> gc.problem_names("case")
    ('case1', 'case2')
    """
    import fnmatch

    names = (
        *_local_names(),
        *(f"{f}-{split}-{k}" for f in families() for split in ("train", "test") for k in range(10)),
        *(f"pymoo:{n}" for n in PYMOO_SINGLE),
        *COCO_RANGES,
    )
    if pattern is None:
        return names
    if not isinstance(pattern, str):
        raise GlobalcoopError(f"pattern: expected a string, got {pattern!r}")
    glob = pattern.lower() if any(c in pattern for c in "*?[") else f"*{pattern.lower()}*"
    return tuple(n for n in names if fnmatch.fnmatchcase(n.lower(), glob))


def _local_names() -> tuple[str, ...]:
    """Registered problems and scenarios: the names an unknown name's message lists."""
    return _PROBLEMS.names() + scenario_names()


def get_problem(name: str, constraints: str | None = None) -> BatchProblem:
    """The problem a name stands for (see the module's list).

    Parameters
    ----------
    name : str
    constraints : {"repair", "penalty"}, optional
        For a scenario: the constraint mode (default ``"repair"``); refused for the others.

    Raises
    ------
    GlobalcoopError
        For a name nothing knows, naming what is known.

    Examples
    --------
    >>> import globalcoop as gc
    >>> gc.get_problem("case1", constraints="penalty").n_var
    24
    >>> gc.get_problem("pymoo:g1").n_ieq
    9
    """
    if not isinstance(name, str) or not name:
        raise GlobalcoopError(f"problem: expected a name, got {name!r}")
    factory = _PROBLEMS.get(name)
    scenario = None
    if factory is None and not name.startswith(PREFIXES):
        found = resolve_scenarios(name)
        if found is not None and len(found) == 1:
            scenario = found[0]
        elif name.endswith(".toml"):
            scenario = load_scenario(Path(name))
    if scenario is not None:
        return TrajectoryProblem(scenario, "repair" if constraints is None else constraints)
    if constraints is not None:
        raise GlobalcoopError(f"constraints: a constraint mode is for scenarios, not for problem {name!r}")
    if factory is not None:
        prob = factory()
        if not isinstance(prob, BatchProblem):
            raise GlobalcoopError(f"problem {name!r}: its factory returned {type(prob).__name__}, not a BatchProblem")
        return prob
    if name.startswith("coco:"):
        return coco_problem(name[len("coco:") :])
    if name.startswith("pymoo:"):
        return _pymoo(name[len("pymoo:") :])
    raise GlobalcoopError(
        f"problem: unknown {name!r}{did_you_mean(name, _spellings())}; known: {', '.join(_local_names())}, "
        "a family instance such as "
        f"'crossing-test-0' (families: {', '.join(families())}), a scenario .toml file, 'coco:<id>' or 'pymoo:<name>'"
    )


def _spellings() -> list[str]:
    """Names a misspelt one may have meant: the registered ones and each family's first instances."""
    return [
        *_local_names(),
        *(f"{f}-{part}-0" for f in families() for part in ("train", "test")),
        *(f"pymoo:{n}" for n in PYMOO_SINGLE),
    ]


def _pymoo(name: str) -> BatchProblem:
    from pymoo.problems import get_problem as pymoo_get

    try:
        problem = pymoo_get(name)
    except Exception as exc:  # pymoo raises its own error for an unknown name
        raise GlobalcoopError(f"pymoo:{name}: pymoo has no such problem ({type(exc).__name__}: {exc})") from None
    return from_pymoo(problem, name=f"pymoo:{name}")


#: A COCO range: ``coco:<suite>_f<F>_i<I>_d<D>``, each of F, I, D a number, a range ``a-b`` or a list ``a,b,c``.
_COCO_RANGE = re.compile(r"^coco:(?P<suite>[a-z-]+)_f(?P<f>[\d,-]+)_i(?P<i>[\d,-]+)_d(?P<d>[\d,-]+)$")


def expand_problem_names(name: str) -> list[str]:
    """The names one catalogue entry stands for: a COCO range expanded, any other name as itself.

    ``"coco:bbob_f001-024_i01-03_d05,10"`` is the 24 bbob functions, instances
    1 to 3, in dimensions 5 and 10 (144 ids, in that order: dimension, then
    function, then instance, as COCO lists them).

    Examples
    --------
    >>> from globalcoop.catalogue import expand_problem_names
    >>> expand_problem_names("coco:bbob_f001-002_i01_d02,05")
    ['coco:bbob_f001_i01_d02', 'coco:bbob_f002_i01_d02', 'coco:bbob_f001_i01_d05', 'coco:bbob_f002_i01_d05']
    """
    m = _COCO_RANGE.match(name) if isinstance(name, str) else None
    if m is None or not any(c in name for c in ",-" if c in m.group("f") + m.group("i") + m.group("d")):
        return [name]
    f, i, d = (_numbers(m.group(k), name) for k in ("f", "i", "d"))
    count = len(f) * len(i) * len(d)
    if count > MAX_RANGE:  # counted before anything is expanded
        raise GlobalcoopError(f"problem {name!r}: the range stands for {count:,} problems, more than {MAX_RANGE:,}")
    return [f"coco:{m.group('suite')}_f{a:03d}_i{b:02d}_d{c:02d}" for c in d for a in f for b in i]


#: The most problems one COCO range may stand for (bbob's whole suite, 24 x 15 x 6, is 2,160).
MAX_RANGE = 100_000


def _numbers(spec: str, name: str) -> range | list[int]:
    """The numbers of one part of a range, a lazy ``range`` for ``a-b`` (its length known without expanding it)."""
    parts = []
    for part in spec.split(","):
        lo, _, hi = part.partition("-")
        if not lo.isdigit() or (hi and not hi.isdigit()) or (hi and int(hi) < int(lo)):
            raise GlobalcoopError(f"problem {name!r}: {part!r} is not a number or a range a-b with a <= b")
        parts.append(range(int(lo), int(hi or lo) + 1))
    if len(parts) == 1:
        return parts[0]
    if sum(len(p) for p in parts) > MAX_RANGE:
        raise GlobalcoopError(f"problem {name!r}: {spec!r} stands for more than {MAX_RANGE:,} numbers")
    return [n for p in parts for n in p]
