"""Problem families with numbered instances, as COCO has: held-out problems nobody tuned for.

A family is a generator of scenarios that share a structure: how the robots
start, where their goals lie, how many segments and how long. Instance
``i`` of a family, in split ``"train"`` or ``"test"`` and under root seed
``seed``, is drawn from ``SeedSequence(seed, spawn_key=(family, split, i))``
with numpy's PCG64, so it is the same on every machine and does not depend on
how many instances are asked for.

The split is the project's rule for honest verdicts: option defaults are
tuned on ``train`` instances only (``experiments/tune.py``), and comparisons
are reported on ``test`` instances (and on the paper cases, which no default
was tuned on either).

Every instance keeps the paper's noise, limits and step (``dt = 0.1 s``) and
is accepted only if its ``straight`` guess is strictly feasible in both
constraint modes (so every method has a feasible start) and its goals lie at
least ``rho_min`` apart.

Names: ``"<family>-<split>-<i>"``, e.g. ``"crossing-test-3"``, with
``"-s<seed>"`` appended for a root seed other than 0. :func:`get_scenario`
and experiment files accept these names, and ``"<family>-<split>-<a>..<b>"``
for the instances ``a`` to ``b`` inclusive.
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .._checks import integer
from ..errors import GlobalcoopError, ScenarioError
from .problem import TrajectoryProblem
from .scenario import PAPER_NUMBERS, Scenario, register_scenario_resolver

__all__ = ["FAMILIES", "SPLITS", "Family", "families", "instance", "instances", "parse_instance_name"]

SPLITS = ("train", "test")
#: Attempts at drawing an acceptable instance before giving up (a family that
#: needs more is broken, not unlucky).
_MAX_TRIES = 200
# ASCII digits only (re.ASCII): an Arabic-Indic one is not an instance number
_NAME = re.compile(r"^(?P<family>[a-z]+)-(?P<split>train|test)-(?P<i>\d+)(?:-s(?P<seed>\d+))?$", re.ASCII)
_RANGE = re.compile(
    r"^(?P<family>[a-z]+)-(?P<split>train|test)-(?P<a>\d+)\.\.(?P<b>\d+)(?:-s(?P<seed>\d+))?$", re.ASCII
)


@dataclass(frozen=True)
class Family:
    """A named generator of scenarios.

    Attributes
    ----------
    name : str
    robots : (int, int)
        Smallest and largest robot count, inclusive.
    summary : str
    layout : callable
        ``layout(rng, n, reach) -> (starts_xy (n, 2), goals_xy (n, 2))``, where
        ``reach`` [m] bounds how far a goal may lie from its start.
    """

    name: str
    robots: tuple[int, int]
    summary: str
    layout: Callable[[np.random.Generator, int, float], tuple[np.ndarray, np.ndarray]]


def _scatter(rng: np.random.Generator, n: int, side: float, gap: float) -> np.ndarray:
    """``n`` points uniform in a square of ``side`` m, pairwise at least ``gap`` apart (bounded rejection)."""
    pts: list[np.ndarray] = []
    for _ in range(200 * n):
        p = rng.uniform(-side / 2, side / 2, 2)
        if all(np.hypot(*(p - q)) >= gap for q in pts):
            pts.append(p)
            if len(pts) == n:
                return np.array(pts)
    raise ScenarioError(f"families: cannot place {n} points {gap} m apart in a {side} m square")


def _direction(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(0, 2 * math.pi)
    return np.array([math.cos(a), math.sin(a)])


def _translate(rng, n, reach):
    # the paper's set-up in general: any layout, every robot moved by the same vector
    starts = _scatter(rng, n, rng.uniform(2.0, 5.0) * math.sqrt(n), rng.uniform(1.0, 2.5))
    return starts, starts + rng.uniform(0.4, 0.9) * reach * _direction(rng)


def _line(rng, n, reach):
    # co-linear starts (case2's degenerate geometry), moved along a random direction
    spacing = rng.uniform(1.0, 3.0)
    axis = _direction(rng)
    starts = np.outer(spacing * (np.arange(n) - (n - 1) / 2), axis)
    return starts, starts + rng.uniform(0.4, 0.9) * reach * _direction(rng)


def _crossing(rng, n, reach):
    # goals are other robots' starts, shifted: every path crosses another one
    starts = _scatter(rng, n, rng.uniform(2.0, 4.0) * math.sqrt(n), 1.5)
    perm = np.roll(np.arange(n), int(rng.integers(1, n)))  # a cyclic shift: nobody keeps its own start
    shift = rng.uniform(0.0, 0.4) * reach * _direction(rng)
    return starts, starts[perm] + shift


def _rendezvous(rng, n, reach):
    # spread out, meet: goals in a tight cluster
    starts = _scatter(rng, n, rng.uniform(6.0, 9.0), 1.5)
    centre = starts.mean(axis=0) + rng.uniform(-1.0, 1.0, 2)
    return starts, centre + _scatter(rng, n, 1.2 * math.sqrt(n), 1.0)


def _disperse(rng, n, reach):
    # start in a tight cluster, spread out to goals far apart
    starts = _scatter(rng, n, 1.2 * math.sqrt(n), 1.0)
    return starts, starts.mean(axis=0) + _scatter(rng, n, rng.uniform(8.0, 12.0), 2.5)


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family(
            "translate",
            (2, 6),
            "random layout, every robot moved by one common vector (the paper's set-up)",
            _translate,
        ),
        Family("line", (3, 6), "co-linear starts, moved along a random direction (case2's geometry)", _line),
        Family("crossing", (2, 6), "goals are other robots' starts, shifted: paths cross", _crossing),
        Family("rendezvous", (3, 6), "spread-out starts, goals in a tight cluster", _rendezvous),
        Family("disperse", (3, 6), "starts in a tight cluster, goals spread out", _disperse),
    )
}


def families() -> tuple[str, ...]:
    """Names of the problem families (:data:`FAMILIES`).

    Examples
    --------
    >>> import globalcoop as gc
    >>> gc.families()
    ('translate', 'line', 'crossing', 'rendezvous', 'disperse')
    """
    return tuple(FAMILIES)


def instance_name(family: str, split: str, index: int, seed: int = 0) -> str:
    """The name of an instance, as :func:`get_scenario` and experiment files take it."""
    return f"{family}-{split}-{index}" + (f"-s{seed}" if seed else "")


def instance(family: str, index: int, *, split: str = "test", seed: int = 0) -> Scenario:
    """Instance ``index`` of ``family`` in ``split`` under root ``seed``.

    Raises
    ------
    ValueError
        For an unknown family or split, or a negative index or seed.
    """
    _family(family)
    if split not in SPLITS:
        raise GlobalcoopError(f"split: must be one of {', '.join(SPLITS)}, got {split!r}")
    index = integer(index, "index", 0)
    seed = integer(seed, "seed", 0)
    fam = FAMILIES[family]
    # a stable key: crc32 of the name, not Python's salted hash
    ss = np.random.SeedSequence(seed, spawn_key=(zlib.crc32(family.encode()), SPLITS.index(split), index))
    rng = np.random.default_rng(ss)
    name = instance_name(family, split, index, seed)
    for _ in range(_MAX_TRIES):
        sc = _draw(fam, rng, name)
        if sc is not None:
            return sc
    raise ScenarioError(f"family {family!r}: no acceptable instance in {_MAX_TRIES} draws for {name}")


def instances(family: str, count: int, *, seed: int = 0, split: str = "test") -> list[Scenario]:
    """The first ``count`` instances of ``family`` in ``split`` under root ``seed``.

    Parameters
    ----------
    family : str
        One of :func:`families`.
    count : int
        How many, from index 0.
    seed : int
        Root seed; the same family, split, count and seed give the same
        scenarios on every machine.
    split : {"test", "train"}
        ``train`` instances are for tuning defaults; ``test`` ones for reporting.

    Returns
    -------
    list of Scenario

    Examples
    --------
    >>> import globalcoop as gc
    >>> [sc.name for sc in gc.instances("crossing", 3, seed=0)]
    ['crossing-test-0', 'crossing-test-1', 'crossing-test-2']
    >>> gc.instances("line", 1)[0].to_dict() == gc.get_scenario("line-test-0").to_dict()
    True
    """
    count = integer(count, "count", 0, 1000)  # as a range name: at most 1000 instances at once
    _family(family)  # checked even when no instance is asked for
    return [instance(family, i, split=split, seed=seed) for i in range(count)]


def _family(family) -> str:
    """``family`` if it names one of :data:`FAMILIES`; else one clear error naming the argument."""
    if not isinstance(family, str) or family not in FAMILIES:
        raise GlobalcoopError(f"family: unknown {family!r}; known: {', '.join(FAMILIES)}")
    return family


def parse_instance_name(name: str) -> list[tuple[str, str, int, int]] | None:
    """``(family, split, index, seed)`` for each instance a name or range names; None if it names none."""
    m = _NAME.match(name)
    if m and m["family"] in FAMILIES:
        return [(m["family"], m["split"], int(m["i"]), int(m["seed"] or 0))]
    m = _RANGE.match(name)
    if m and m["family"] in FAMILIES:
        a, b = int(m["a"]), int(m["b"])
        if b < a:
            raise GlobalcoopError(f"scenario range {name!r}: {b} < {a}")
        if b - a >= 1000:
            raise GlobalcoopError(f"scenario range {name!r}: at most 1000 instances at once")
        return [(m["family"], m["split"], i, int(m["seed"] or 0)) for i in range(a, b + 1)]
    return None


def _draw(fam: Family, rng: np.random.Generator, name: str) -> Scenario | None:
    """One candidate instance, or None if it fails the acceptance rules."""
    n = int(rng.integers(fam.robots[0], fam.robots[1] + 1))
    m = int(rng.integers(2, 7))
    if rng.random() < 0.5:  # equal segments ...
        durations = (float(rng.choice([6.0, 8.0, 10.0, 12.0])),) * m
    else:  # ... or uneven ones, whole seconds
        durations = tuple(float(t) for t in rng.integers(5, 16, m))
    horizon = sum(durations)
    reach = 0.55 * PAPER_NUMBERS["v_max"] * horizon  # room for detours within the speed limit
    try:
        starts, goals = fam.layout(rng, n, reach)
    except ScenarioError:
        return None
    d = goals - starts
    if np.any(np.hypot(d[:, 0], d[:, 1]) > reach) or np.any(np.hypot(d[:, 0], d[:, 1]) < 0.5):
        return None
    gap = np.hypot(*(goals[:, None] - goals[None]).transpose(2, 0, 1))
    if np.min(gap + np.diag(np.full(n, np.inf))) < 1.0:
        return None
    # every robot faces its goal: the straight guess lands on it. math.atan2 (the C library's, correctly
    # rounded), not np.arctan2: numpy dispatches that to SIMD code by CPU (AVX-512 or not), which can differ
    # in the last bit, and an instance must be the same scenario on every machine
    heading = np.array([math.atan2(y, x) for x, y in d])
    try:
        sc = Scenario(
            **PAPER_NUMBERS,
            segment_durations=durations,
            starts=np.column_stack([starts, heading]),
            goals=goals,
            name=name,
            source=f"family {fam.name}",
        )
    except ScenarioError:
        return None
    U = sc.initial_guess("straight")
    for mode in ("penalty", "repair"):
        try:  # the evaluator refuses a layout whose straight guess has no finite cost: drawn again, as any other
            pr = TrajectoryProblem(sc, mode)
        except ScenarioError:
            return None
        if not pr.evaluate(pr.from_full(U)[None]).feasible[0]:
            return None
    return sc


def _resolve(name: str) -> list[Scenario] | None:
    parsed = parse_instance_name(name)
    if parsed is None:
        return None
    return [instance(f, i, split=sp, seed=sd) for f, sp, i, sd in parsed]


register_scenario_resolver(_resolve)
