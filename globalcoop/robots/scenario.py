"""Scenarios: everything docs/model.md fixes about one cooperative-localisation problem.

A :class:`Scenario` is immutable and validated on construction, so every
object downstream (evaluator, problem, optimiser) can trust it. Scenarios
come from :func:`get_scenario` (the paper's two cases), :func:`load_scenario`
(a TOML file) or :func:`make_formation` (generated formations).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import check_name, field_error, function, instance, integer
from .._checks import path as as_path
from .._registry import Registry
from ..errors import GlobalcoopError, ScenarioError

__all__ = [
    "Scenario",
    "ScenarioError",
    "get_scenario",
    "load_scenario",
    "make_formation",
    "register_guess",
    "register_scenario",
    "register_scenario_resolver",
    "resolve_scenarios",
    "scenario_names",
]

#: Steps per segment must be an integer to this tolerance (docs/model.md).
_STEP_TOL = 1e-9
#: Limits that keep a scenario computable: memory and time grow with them, and past them nothing is finite.
MAX_SEGMENTS = 1000
MAX_STEPS = 10**6  # per segment
MAX_ROBOTS = 200
#: Noise standard deviations outside these ranges (SI units) are refused: nothing physical needs them,
#: and past them squares and products leave double precision.
NOISE_RANGES = {
    "sigma_range": (1e-9, 1e3),
    "sigma_v": (1e-9, 1e3),
    "sigma_w": (1e-9, 1e3),
    "p0_std": (1e-9, 1e2),
}
#: Ranging far more precise than the prior position makes the update ill-conditioned: at
#: sigma_range = 1e-5 x the prior's std the cost is off by 1e-5 against the step-by-step oracle, at
#: 1e-3 x by 1e-9. So sigma_range must be at least this times the larger prior position std.
MIN_RANGE_TO_PRIOR = 1e-3


def _frozen(a: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Scenario:
    """One cooperative-localisation problem (docs/model.md), validated and immutable.

    Parameters
    ----------
    dt : float
        Euler step [s].
    segment_durations : sequence of float, length m
        Duration ``T_j`` of each segment [s]; ``T_j / dt`` must be an integer.
    sigma_v, sigma_w, sigma_range : float
        Odometry noise std of speed [m/s] and turn rate [rad/s]; range noise std [m].
    p0_std : sequence of float, length 3
        Initial pose std per robot: x [m], y [m], phi [rad].
    v_max, r_min, rho_min : float
        Speed limit [m/s], minimum turning radius [m], minimum separation at ranging [m].
    starts : array_like, shape (n, 3)
        Start poses ``(x, y, phi)``.
    goals : array_like, shape (n, 2)
        Goal positions ``(x, y)``; final headings are free.
    name : str
        Label used in records and reports.
    source : str
        Where the scenario came from (a file path or ``"builtin"``), quoted in errors.
    p0_cov : array_like, shape (3n, 3n), optional
        A full initial covariance in place of ``diag(p0_std^2)`` per robot: a
        filter's covariance after some rangings, from which the rest of a plan
        is computed again (:func:`globalcoop.replan`). Symmetric, positive
        definite. ``p0_std`` still draws the truth's start in a simulation.
        Such a horizon starts at a ranging already made, so its starts need
        not be ``rho_min`` apart (the model bounds separation at rangings).
    """

    dt: float
    segment_durations: tuple[float, ...]
    sigma_v: float
    sigma_w: float
    sigma_range: float
    p0_std: np.ndarray
    v_max: float
    r_min: float
    rho_min: float
    starts: np.ndarray
    goals: np.ndarray
    name: str = "scenario"
    source: str = "<memory>"
    p0_cov: np.ndarray | None = None
    steps: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        src = self.source

        fail = field_error(ScenarioError, src)
        try:
            check_name(self.name, "name")
        except GlobalcoopError as exc:
            raise fail("name", str(exc).removeprefix("name: ")) from None

        for fld in ("dt", "sigma_v", "sigma_w", "sigma_range", "v_max", "r_min", "rho_min"):
            val = getattr(self, fld)
            if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
                raise fail(fld, f"expected a number, got {val!r}")
            if not math.isfinite(val) or val <= 0:
                raise fail(fld, f"must be a positive finite number, got {val!r}")
            object.__setattr__(self, fld, float(val))

        durations = self.segment_durations
        try:
            durations = tuple(float(t) for t in durations)
        except (TypeError, ValueError):
            raise fail("segment_duration", f"expected numbers, got {durations!r}") from None
        if not durations:
            raise fail("segments", "must be at least 1")
        if len(durations) > MAX_SEGMENTS:
            raise fail("segments", f"at most {MAX_SEGMENTS} segments, got {len(durations)}")
        steps = []
        for j, t in enumerate(durations):
            if not math.isfinite(t) or t <= 0:
                raise fail("segment_duration", f"segment {j + 1}: must be positive and finite, got {t!r}")
            k = t / self.dt
            if not math.isfinite(k) or k > MAX_STEPS:
                raise fail(
                    "segment_duration",
                    f"segment {j + 1}: {t:g} s / dt = {k:.3g} steps; at most {MAX_STEPS:g} steps a segment",
                )
            if abs(k - round(k)) > _STEP_TOL:
                raise fail("segment_duration", f"segment {j + 1}: {t} / dt = {k!r} is not an integer")
            steps.append(round(k))
        object.__setattr__(self, "segment_durations", durations)
        object.__setattr__(self, "steps", tuple(steps))

        p0 = np.asarray(self.p0_std, dtype=float) if _is_numeric_seq(self.p0_std) else None
        if p0 is None or p0.shape != (3,):
            raise fail("p0_std", f"expected 3 numbers (x, y, phi), got {self.p0_std!r}")
        if not np.all(np.isfinite(p0)) or np.any(p0 <= 0):
            raise fail("p0_std", f"must be positive and finite, got {p0.tolist()}")
        object.__setattr__(self, "p0_std", _frozen(p0))
        for fld, (lo, hi) in NOISE_RANGES.items():
            vals = np.atleast_1d(getattr(self, fld))
            if np.any(vals < lo) or np.any(vals > hi):
                raise fail(fld, f"must lie in [{lo:g}, {hi:g}], got {vals.tolist()}")
        prior = float(max(p0[0], p0[1]))
        if self.sigma_range < MIN_RANGE_TO_PRIOR * prior:
            raise fail(
                "sigma_range",
                f"{self.sigma_range:g} m is below {MIN_RANGE_TO_PRIOR:g} x the prior position std {prior:g} m: "
                "the ranging update cannot be computed faithfully in double precision",
            )

        starts = _as_matrix(self.starts, 3, "start", fail)
        turned = np.flatnonzero(np.abs(starts[:, 2]) > 2 * math.pi)
        if turned.size:  # a heading in degrees by mistake (90 for pi/2) would otherwise be taken silently
            k = int(turned[0])
            raise fail(
                "robots",
                f"robot {k + 1}: the start heading {float(starts[k, 2])!r} is outside [-2 pi, 2 pi]; "
                "headings are in radians",
            )
        goals = _as_matrix(self.goals, 2, "goal", fail)
        if len(starts) != len(goals):
            raise fail("robots", f"{len(starts)} starts but {len(goals)} goals")
        if len(starts) < 2:
            raise fail("robots", f"need at least two robots to range, got {len(starts)}")
        if len(starts) > MAX_ROBOTS:
            raise fail("robots", f"at most {MAX_ROBOTS} robots, got {len(starts)}")
        gap = np.linalg.norm(starts[:, None, :2] - starts[None, :, :2], axis=-1)
        gap[np.diag_indices(len(starts))] = np.inf
        r, s = np.unravel_index(np.argmin(gap), gap.shape)
        # a horizon continued from a ranging (p0_cov given) starts where that ranging left the robots
        if gap[r, s] < self.rho_min and self.p0_cov is None:
            raise fail(
                "robots",
                f"robots {r + 1} and {s + 1} start {gap[r, s]:.6g} m apart, closer than rho_min = {self.rho_min}",
            )
        object.__setattr__(self, "starts", _frozen(starts))
        object.__setattr__(self, "goals", _frozen(goals))
        if self.p0_cov is not None:
            object.__setattr__(self, "p0_cov", _frozen(_covariance(self.p0_cov, 3 * len(starts), fail)))
        reach = self.v_max * self.horizon
        dist = np.linalg.norm(goals - starts[:, :2], axis=1)
        far = int(np.argmax(dist))
        if dist[far] > reach:
            raise fail(
                "robots",
                f"robot {far + 1}: its goal is {dist[far]:.6g} m away, but at most v_max x horizon = {reach:.6g} m "
                "can be driven",
            )

    # ------------------------------------------------------------------ sizes
    @property
    def n_robots(self) -> int:
        """Number of robots ``n``."""
        return self.starts.shape[0]

    @property
    def n_segments(self) -> int:
        """Number of segments ``m``."""
        return len(self.steps)

    @property
    def dim(self) -> int:
        """Length ``2 n m`` of a full decision vector."""
        return 2 * self.n_robots * self.n_segments

    @property
    def horizon(self) -> float:
        """Total duration [s]."""
        return float(sum(self.segment_durations))

    @property
    def P0(self) -> np.ndarray:
        """Initial covariance, shape (3n, 3n): ``p0_cov`` if given, else block-diagonal over robots."""
        if self.p0_cov is not None:
            return np.array(self.p0_cov)
        return np.diag(np.tile(self.p0_std**2, self.n_robots))

    @property
    def speed_bound(self) -> float:
        """Bound on ``|V|`` [m/s]."""
        return self.v_max

    @property
    def turn_bound(self) -> float:
        """Bound on ``|w|`` [rad/s]: turning faster is never feasible (``|w| r_min <= |V| <= v_max``)."""
        return self.v_max / self.r_min

    # ----------------------------------------------------------- conversions
    def inputs(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split decision vectors into speeds and turn rates.

        Parameters
        ----------
        U : ndarray, shape (..., 2nm)

        Returns
        -------
        V, w : ndarray, shape (..., m, n)
        """
        U = np.asarray(U)
        u = U.reshape((*U.shape[:-1], self.n_segments, self.n_robots, 2))
        return u[..., 0], u[..., 1]

    def pack(self, V: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`inputs`: ``(..., m, n)`` speeds and rates to ``(..., 2nm)``."""
        V, w = np.broadcast_arrays(np.asarray(V), np.asarray(w))
        return np.stack([V, w], axis=-1).reshape((*V.shape[:-2], self.dim))

    # -------------------------------------------------------- initial guesses
    def guess_names(self) -> tuple[str, ...]:
        """Names accepted by :meth:`initial_guess` for this scenario (every registered guess that applies)."""
        return tuple(name for name in _GUESSES if _GUESSES.get(name)[1](self))

    def initial_guess(self, name: str = "straight") -> np.ndarray:
        """A named initial guess as a full decision vector, shape (2nm,).

        ``straight``: ``w = 0`` and the constant speed that covers the
        distance to the goal over the horizon. ``arc``: one constant
        ``(V, w)`` per robot over the whole horizon that lands on its goal.
        ``drive-then-range``: straight at the speed that covers the distance
        in the first ``m // 2`` segments, then standing still (the paper's
        Fig. 4 left for case2). ``triangle-detour`` (robots starting on one
        line): the middle robots leave the line into a triangle, advance in
        it, and return to the line in the last segment (Fig. 4 middle).
        Further guesses are added with :func:`register_guess`.
        """
        if name not in self.guess_names():
            raise GlobalcoopError(
                f"unknown initial guess {name!r} for scenario '{self.name}'; available: {', '.join(self.guess_names())}"
            )
        U = np.array(_GUESSES.get(name)[0](self), dtype=float)
        if U.shape != (self.dim,):
            raise GlobalcoopError(f"initial guess {name!r} gave shape {U.shape}, expected ({self.dim},)")
        U.setflags(write=False)
        return U

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with some fields changed."""
        kw = {f: getattr(self, f) for f in _INIT_FIELDS}
        kw.update(changes)
        return Scenario(**kw)

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form, in the TOML file's vocabulary."""
        return {
            "name": self.name,
            "dt": self.dt,
            "segments": self.n_segments,
            "segment_duration": list(self.segment_durations),
            "sigma_v": self.sigma_v,
            "sigma_w": self.sigma_w,
            "sigma_range": self.sigma_range,
            "p0_std": self.p0_std.tolist(),
            "v_max": self.v_max,
            "r_min": self.r_min,
            "rho_min": self.rho_min,
            "robots": [{"start": s.tolist(), "goal": g.tolist()} for s, g in zip(self.starts, self.goals, strict=True)],
        } | ({"p0_cov": self.p0_cov.tolist()} if self.p0_cov is not None else {})

    def __repr__(self) -> str:
        return f"Scenario(name={self.name!r}, n={self.n_robots}, m={self.n_segments}, steps={self.steps}, dt={self.dt})"


_INIT_FIELDS = (
    "dt",
    "segment_durations",
    "sigma_v",
    "sigma_w",
    "sigma_range",
    "p0_std",
    "v_max",
    "r_min",
    "rho_min",
    "starts",
    "goals",
    "name",
    "source",
    "p0_cov",
)


def _covariance(a: Any, d: int, fail) -> np.ndarray:
    """``a`` as a symmetric positive-definite (d, d) matrix, or the scenario's error naming ``p0_cov``."""
    if not _is_numeric_seq(a) or np.shape(a) != (d, d):
        raise fail("p0_cov", f"expected a ({d}, {d}) matrix of numbers, got shape {np.shape(a)}")
    C = np.array(a, dtype=float)
    if not np.all(np.isfinite(C)):
        raise fail("p0_cov", "must be finite")
    if not np.allclose(C, C.T, rtol=1e-9, atol=0.0):
        raise fail("p0_cov", "must be symmetric")
    try:
        np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        raise fail("p0_cov", "must be positive definite") from None
    return 0.5 * (C + C.T)


def _is_numeric_seq(a: Any) -> bool:
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError):
        return False
    return arr.dtype.kind in "iuf"


def _as_matrix(a: Any, width: int, what: str, fail) -> np.ndarray:
    rows = list(a)
    out = []
    for i, row in enumerate(rows):
        if not _is_numeric_seq(row) or np.asarray(row).shape != (width,):
            raise fail("robots", f"robot {i + 1}: '{what}' must be {width} numbers, got {row!r}")
        arr = np.asarray(row, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise fail("robots", f"robot {i + 1}: '{what}' must be finite, got {arr.tolist()}")
        out.append(arr)
    return np.array(out, dtype=float).reshape(len(out), width)


# ---------------------------------------------------------------- registries
#: name -> (maker(scenario) -> U (2nm,), applies(scenario) -> bool)
_GUESSES: Registry[tuple[Callable[[Scenario], np.ndarray], Callable[[Scenario], bool]]] = Registry("initial guess")


def register_guess(
    name: str,
    maker: Callable[[Scenario], np.ndarray],
    *,
    applies: Callable[[Scenario], bool] | None = None,
    replace: bool = False,
) -> None:
    """Add a named initial guess: ``maker(scenario) -> U`` of shape (2nm,), offered where ``applies(scenario)``.

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> gc.register_guess("still-doc", lambda sc: np.zeros(sc.dim))
    >>> "still-doc" in gc.get_scenario("case1").guess_names()
    True
    """
    check_name(name, "register_guess: name")
    function(maker, "register_guess: maker"), function(applies, "register_guess: applies", optional=True)
    _GUESSES.add(name, (maker, applies or (lambda sc: True)), replace=replace)


#: exact names -> factory() -> Scenario
_SCENARIOS: Registry[Callable[[], Scenario]] = Registry("scenario")
#: resolvers for patterned names: resolver(name) -> list of Scenario, or None if it does not know the name
_RESOLVERS: Registry[Callable[[str], list[Scenario] | None]] = Registry("scenario resolver")


def register_scenario(name: str, factory: Callable[[], Scenario], *, replace: bool = False) -> None:
    """Make ``get_scenario(name)`` (and experiment files) return ``factory()``."""
    check_name(name, "register_scenario: name")
    function(factory, "register_scenario: factory")
    _SCENARIOS.add(name, factory, replace=replace)


def register_scenario_resolver(resolver: Callable[[str], list[Scenario] | None]) -> None:
    """Add a resolver of patterned scenario names (as the families' ``"crossing-test-3"``).

    ``resolver(name)`` returns the scenarios the name stands for (one, or
    several for a range), or None when it does not know the name.
    """
    # keyed by identity: registering the same resolver twice keeps one
    _RESOLVERS.add(f"{getattr(resolver, '__qualname__', 'resolver')}@{id(resolver):x}", resolver, replace=True)


def resolve_scenarios(name: str) -> list[Scenario] | None:
    """The scenarios a registered name or pattern stands for; None if no registry knows it."""
    if name in _SCENARIOS:
        try:
            sc = _SCENARIOS.get(name)()
        except (ScenarioError, GlobalcoopError):
            raise
        except Exception as exc:  # a registered factory (a plugin's) that fails: named, not a traceback
            raise ScenarioError(f"scenario {name!r}: its factory raised {type(exc).__name__}: {exc}") from None
        if not isinstance(sc, Scenario):
            raise ScenarioError(f"scenario {name!r}: its factory returned {type(sc).__name__}, not a Scenario")
        return [sc]
    for resolver in _RESOLVERS.values():
        found = resolver(name)
        if found is not None:
            return found
    return None


# ---------------------------------------------------------------- builtins
_DEG = math.pi / 180.0


#: The numbers docs/model.md fixes for the paper cases (and the defaults of generated formations).
PAPER_NUMBERS: dict[str, Any] = {
    "dt": 0.1,
    "sigma_v": 0.025,
    "sigma_w": 0.035,
    "sigma_range": 0.05,
    "p0_std": (0.1, 0.1, _DEG),
    "v_max": 0.5,
    "r_min": 0.5,
    "rho_min": 0.5,
}


def _paper_case(name: str, starts_xy: list[tuple[float, float]]) -> Scenario:
    starts = [(x, y, math.pi / 2) for x, y in starts_xy]
    goals = [(x, y + 10.0) for x, y in starts_xy]
    return Scenario(
        **PAPER_NUMBERS,
        segment_durations=(10.0,) * 4,
        starts=starts,
        goals=goals,
        name=name,
        source="builtin",
    )


register_scenario("case1", lambda: _paper_case("case1", [(-1.0, 0.0), (1.0, 0.0), (0.0, math.sqrt(3.0))]))
register_scenario("case2", lambda: _paper_case("case2", [(-2.0, 0.0), (0.0, 0.0), (2.0, 0.0)]))


def scenario_names() -> tuple[str, ...]:
    """Names registered with :func:`register_scenario` (the paper's ``case1`` and ``case2``, and any a plugin adds)."""
    return _SCENARIOS.names()


def get_scenario(name: str) -> Scenario:
    """A registered scenario by name.

    ``"case1"`` (equilateral triangle), ``"case2"`` (co-linear), a family
    instance ``"<family>-<split>-<i>"`` such as ``"crossing-test-3"``
    (:mod:`globalcoop.robots.testbed`), or any name a plugin registered.

    Examples
    --------
    >>> import globalcoop as gc
    >>> gc.get_scenario("case2")
    Scenario(name='case2', n=3, m=4, steps=(100, 100, 100, 100), dt=0.1)
    >>> round(gc.CostEvaluator(gc.get_scenario("case1")).cost(gc.get_scenario("case1").initial_guess()), 8)
    -54.11953189
    """
    instance(name, "name", str, "a scenario name (str)")
    found = resolve_scenarios(name)
    if found is not None and len(found) == 1:
        return found[0]
    raise GlobalcoopError(
        f"unknown scenario {name!r}; registered: {', '.join(_SCENARIOS)}, or a family instance such as "
        "'crossing-test-0' (see globalcoop.families())"
    )


# -------------------------------------------------------------------- TOML
_REQUIRED = (
    "dt",
    "segments",
    "segment_duration",
    "sigma_v",
    "sigma_w",
    "sigma_range",
    "p0_std",
    "v_max",
    "r_min",
    "rho_min",
    "robots",
)
_OPTIONAL = ("name", "p0_cov")


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (format in the README).

    Raises
    ------
    ScenarioError
        Naming the file and the field, for unreadable or malformed TOML,
        missing or unknown keys, and any value :class:`Scenario` rejects.
    """
    path = as_path(path)
    data = read_toml(path, "scenario", ScenarioError)
    return scenario_from_dict(data, source=str(path), default_name=path.stem)


def read_toml(path: Path, what: str, error: type[ValueError]) -> dict[str, Any]:
    """Parse a TOML file; every failure becomes one ``error`` naming the file."""
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read {what} file: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: malformed TOML: {exc}") from None
    except RecursionError:
        raise error(f"{path}: malformed TOML: nested too deeply to read") from None


def scenario_from_dict(data: dict[str, Any], *, source: str, default_name: str = "scenario") -> Scenario:
    """Build a scenario from the TOML file's vocabulary (see :func:`load_scenario`)."""

    fail = field_error(ScenarioError, source)

    unknown = sorted(set(data) - set(_REQUIRED) - set(_OPTIONAL))  # first: a misspelt key is also a missing one
    if unknown:
        raise fail(unknown[0], f"unknown key (known: {', '.join(_REQUIRED + _OPTIONAL)})")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise fail(missing[0], "missing" + (f" (also missing: {', '.join(missing[1:])})" if missing[1:] else ""))
    try:
        m = integer(data["segments"], f"{source}: field 'segments'", 1, MAX_SEGMENTS)
    except GlobalcoopError as exc:
        raise ScenarioError(str(exc)) from None
    dur = data["segment_duration"]
    if isinstance(dur, list):
        if len(dur) != m:
            raise fail("segment_duration", f"list of {len(dur)} durations for {m} segments")
        durations = dur
    else:
        durations = [dur] * m
    for t in durations:
        if isinstance(t, bool) or not isinstance(t, (int, float)):
            raise fail("segment_duration", f"expected numbers, got {t!r}")
    robots = data["robots"]
    if not isinstance(robots, list) or not all(isinstance(r, dict) for r in robots):
        raise fail("robots", "expected an array of tables [[robots]] with 'start' and 'goal'")
    for i, r in enumerate(robots):
        for key in ("start", "goal"):
            if key not in r:
                raise fail("robots", f"robot {i + 1}: missing '{key}'")
        extra = sorted(set(r) - {"start", "goal"})
        if extra:
            raise fail("robots", f"robot {i + 1}: unknown key '{extra[0]}' (known: start, goal)")
    name = data.get("name", default_name)
    try:
        check_name(name, "name")
    except GlobalcoopError as exc:
        raise fail("name", str(exc).removeprefix("name: ")) from None
    return Scenario(
        dt=data["dt"],
        segment_durations=tuple(durations),
        sigma_v=data["sigma_v"],
        sigma_w=data["sigma_w"],
        sigma_range=data["sigma_range"],
        p0_std=data["p0_std"],
        v_max=data["v_max"],
        r_min=data["r_min"],
        rho_min=data["rho_min"],
        starts=[r["start"] for r in robots],
        goals=[r["goal"] for r in robots],
        name=name,
        source=source,
        p0_cov=data.get("p0_cov"),
    )


# --------------------------------------------------------------- formations
def make_formation(
    n: int,
    m: int,
    shape: str = "circle",
    seed: int | np.random.Generator | None = None,
    **overrides: Any,
) -> Scenario:
    """A generated formation of ``n`` robots over ``m`` segments, goals 10 m ahead (+y).

    Parameters
    ----------
    n : int
        Robots, 2..20.
    m : int
        Segments, 1..20.
    shape : {"circle", "line", "grid", "random"}
        Start layout; neighbours are 2 m apart (``random``: uniform in a
        square, at least ``2 rho_min`` apart).
    seed : int or Generator, optional
        Only used by ``"random"``.
    **overrides
        Any :class:`Scenario` field (``dt``, ``sigma_v``, ``segment_durations``, ...).
        ``segment_duration`` (a number) is accepted as in the TOML format.
    """
    n = integer(n, "make_formation: field 'n' (robots)", 2, 20)
    m = integer(m, "make_formation: field 'm' (segments)", 1, 20)
    if not (seed is None or isinstance(seed, np.random.Generator)):
        integer(seed, "make_formation: seed (an integer, a Generator or None)", 0)
    spacing = 2.0
    if shape == "circle":
        radius = spacing / (2 * math.sin(math.pi / n))
        ang = 2 * math.pi * np.arange(n) / n
        xy = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    elif shape == "line":
        xy = np.column_stack([spacing * (np.arange(n) - (n - 1) / 2), np.zeros(n)])
    elif shape == "grid":
        cols = math.ceil(math.sqrt(n))
        idx = np.arange(n)
        xy = spacing * np.column_stack([idx % cols, idx // cols]).astype(float)
        xy -= xy.mean(axis=0)
    elif shape == "random":
        rng = np.random.default_rng(seed)
        rho_min = float(overrides.get("rho_min", PAPER_NUMBERS["rho_min"]))
        side = spacing * math.sqrt(n)
        pts: list[np.ndarray] = []
        for _ in range(1000 * n):  # bounded: a square too small for the spacing is an error, not a hang
            p = rng.uniform(-side / 2, side / 2, size=2)
            if all(np.linalg.norm(p - q) >= 2 * rho_min for q in pts):
                pts.append(p)
                if len(pts) == n:
                    break
        if len(pts) < n:
            raise ScenarioError(
                f"make_formation: field 'rho_min': cannot place {n} robots {2 * rho_min:g} m apart in the "
                f"{side:.3g} m square of a random formation (rho_min = {rho_min:g} is too large)"
            )
        xy = np.array(pts)
    else:
        raise GlobalcoopError(f"make_formation: field 'shape': unknown {shape!r}; choose circle, line, grid or random")
    kw: dict[str, Any] = dict(
        PAPER_NUMBERS,
        segment_durations=(10.0,) * m,
        starts=np.column_stack([xy, np.full(n, math.pi / 2)]),
        goals=xy + np.array([0.0, 10.0]),
        name=f"{shape}-n{n}-m{m}",
        source=f"make_formation({n}, {m}, {shape!r})",
    )
    if "segment_duration" in overrides:
        kw["segment_durations"] = (float(overrides.pop("segment_duration")),) * m
    unknown = sorted(set(overrides) - set(_INIT_FIELDS))
    if unknown:
        raise GlobalcoopError(f"make_formation: field '{unknown[0]}': not a scenario field")
    kw.update(overrides)
    return Scenario(**kw)
