"""Monte-Carlo validation, and the Monte-Carlo objective: what a filter really delivers on a trajectory.

Each trial draws the initial poses from ``P_0``, drives the true robots with
the inputs corrupted at every step by odometry noise from ``Q``, ranges
every ordered pair with noise at the end of every segment, and runs a full
filter (state and covariance, Jacobians at the estimate) on the nominal
odometry and the noisy ranges: the EKF, the iterated EKF or the unscented
ranging update of :mod:`globalcoop.filters`.

The noise is drawn once as standard normals (:class:`Noise`) and scaled by
the scenario's standard deviations, so every candidate trajectory of a
batch sees the same draws (common random numbers): the Monte-Carlo
objective is deterministic for its seed and ranks candidates on the same
luck. Validation draws its trials in fixed-size chunks, each with its own
child of the run's ``SeedSequence``, so its figures do not depend on ``n_jobs``.

Which gap means what (:class:`Validation`): ``predicted_logdet -
filter_logdet`` is what linearising along the noisy paths, instead of the
plan, does to the filter's own covariance, and ``empirical_logdet -
filter_logdet`` is the filter's overconfidence (its trial-averaged ``P``
against the covariance of its real errors; zero for a consistent filter).
``filter_logdet - mean_filter_logdet`` is no error at all: it is how much
``P`` turns from trial to trial (Jensen's gap of ``ln det``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import joblib
import numpy as np
from scipy import stats

from .._checks import boolean, choice, instance, integer, seed_sequence, vector
from .._workers import loky_parallel
from ..errors import GlobalcoopError
from ..filters import UPDATES, predict, ranges
from ..model import euler_poses, euler_step
from .evaluator import CostEvaluator
from .scenario import Scenario

__all__ = [
    "CHUNK",
    "FILTERS",
    "MAX_TRIALS",
    "TRIALS_PER_DIMENSION",
    "MonteCarloObjective",
    "Noise",
    "Trials",
    "Validation",
    "check_settings",
    "sample_logdet_bias",
    "simulate",
    "validate",
]

#: Below this many trials per state dimension, validation's intervals are not valid (the ln det of a sample
#: covariance is biased low, :func:`sample_logdet_bias`: 0.8 nats at 10 per dimension for 5 robots).
TRIALS_PER_DIMENSION = 10
#: Trials per chunk (the unit of parallel work and of random streams).
CHUNK = 250
#: The filters :func:`simulate` runs (:data:`globalcoop.filters.UPDATES`).
FILTERS = tuple(UPDATES)
#: Tracking law gains (longitudinal, lateral, heading) of the Kanayama-style unicycle controller.
TRACKING_GAINS = (1.0, 2.0, 1.0)
#: Dimensions the ranges cannot see: the fleet's translation (2) and rotation (1).
UNOBSERVABLE_DIM = 3


@dataclass(frozen=True)
class Validation:
    """Monte-Carlo figures of one trajectory, each compared with the like of it.

    Attributes
    ----------
    predicted_logdet : float
        The planning cost ``C(U) = ln det P_m`` (noise-free EKF covariance), from the shared evaluator.
    empirical_logdet : float
        ``ln det`` of the pooled sample covariance of the final estimation errors.
    empirical_interval : (float, float)
        95% bootstrap interval of ``empirical_logdet`` (resampling trials).
    filter_logdet : float
        ``ln det`` of the trial-averaged final ``P`` of the filter: the
        comparand of ``empirical_logdet`` (equal for a consistent filter).
    mean_filter_logdet : float
        The mean over trials of ``ln det P``; below ``filter_logdet`` by
        Jensen's gap, however consistent the filter.
    nees_mean : float
        Mean normalised estimation error squared ``e^T P^{-1} e`` (``3n`` if consistent).
    nees_interval : (float, float)
        The 95% chi-square interval of that mean for a consistent filter.
    nees_bootstrap : (float, float)
        95% bootstrap interval of ``nees_mean`` (resampling trials; wider for heavy-tailed errors).
    consistent : bool
        ``nees_mean`` inside ``nees_interval``.
    nees_observable, nees_unobservable : float
        The mean NEES split in the filter's whitened coordinates: the part
        outside the fleet's translation and rotation (``3n - 3`` if
        consistent) and the part along them (``3``), at each trial's estimate.
    nees_observable_interval, nees_unobservable_interval : (float, float)
        Their 95% chi-square intervals.
    rms_position : float
        Root-mean-square final position error over trials and robots [m].
    rms_interval : (float, float)
        95% bootstrap interval of ``rms_position``.
    trials, tracking, seed
    filter : str
        One of :data:`FILTERS`.
    logdet_bias : float
        The expected ``empirical_logdet`` minus the true ``ln det`` for
        Gaussian errors at these trials (:func:`sample_logdet_bias`):
        negative, and large for few trials.
    enough_trials : bool
        ``trials`` is at least :data:`TRIALS_PER_DIMENSION` times the state
        dimension; below it the intervals are not valid (they are centred on
        a biased estimate, by ``logdet_bias``).
    """

    predicted_logdet: float
    empirical_logdet: float
    empirical_interval: tuple[float, float]
    filter_logdet: float
    mean_filter_logdet: float
    nees_mean: float
    nees_interval: tuple[float, float]
    nees_bootstrap: tuple[float, float]
    consistent: bool
    nees_observable: float
    nees_observable_interval: tuple[float, float]
    nees_unobservable: float
    nees_unobservable_interval: tuple[float, float]
    rms_position: float
    rms_interval: tuple[float, float]
    trials: int
    tracking: bool
    seed: int | None
    filter: str = "ekf"
    logdet_bias: float = 0.0
    enough_trials: bool = True


@dataclass(frozen=True)
class Noise:
    """Standard-normal draws for ``trials`` runs of a scenario (scaled by its standard deviations when used).

    Attributes
    ----------
    start : ndarray, shape (T, 3n)
        Initial pose errors, in units of ``p0_std``.
    odometry : ndarray, shape (T, K, n, 2)
        Speed and turn-rate noise of every step, in units of ``sigma_v``, ``sigma_w``.
    ranges : ndarray, shape (T, m, n(n-1))
        Range noise of every ordered pair at every ranging, in units of ``sigma_range``.
    """

    start: np.ndarray
    odometry: np.ndarray
    ranges: np.ndarray

    @property
    def trials(self) -> int:
        return self.start.shape[0]

    @classmethod
    def draw(cls, scenario: Scenario, trials: int, rng: np.random.Generator) -> Noise:
        """Draws for ``trials`` runs of ``scenario`` from ``rng``, in a fixed order (start, odometry, ranges)."""
        n = scenario.n_robots
        arrays = (
            rng.standard_normal((trials, 3 * n)),
            rng.standard_normal((trials, sum(scenario.steps), n, 2)),
            rng.standard_normal((trials, scenario.n_segments, n * (n - 1))),
        )
        for a in arrays:
            a.setflags(write=False)
        return cls(*arrays)


@dataclass(frozen=True)
class Trials:
    """Final figures of simulated runs: leading shape ``(N, T)`` (candidates, trials).

    Attributes
    ----------
    errors : ndarray, shape (N, T, 3n)
        Truth minus estimate (headings wrapped to (-pi, pi]).
    covariances : ndarray, shape (N, T, 3n, 3n)
        The filter's final ``P``.
    estimates : ndarray, shape (N, T, 3n)
    separation : ndarray, shape (N, T), or None
        The smallest true distance between two robots at any ranging [m]
        (what the separation constraint bounds in truth).
    """

    errors: np.ndarray
    covariances: np.ndarray
    estimates: np.ndarray
    separation: np.ndarray | None = None


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _track(est: np.ndarray, ref: np.ndarray, V, w, sc: Scenario):
    """Kanayama-style tracking of the reference poses ``ref`` (N, n, 3) from the estimates (N, T, n, 3)."""
    k_long, k_lat, k_phi = TRACKING_GAINS
    ref = ref[:, None]
    dx, dy = ref[..., 0] - est[..., 0], ref[..., 1] - est[..., 1]
    c, s = np.cos(est[..., 2]), np.sin(est[..., 2])
    e_long, e_lat = c * dx + s * dy, -s * dx + c * dy
    e_phi = _wrap(ref[..., 2] - est[..., 2])
    V, w = V[:, None], w[:, None]
    Vc = V * np.cos(e_phi) + k_long * e_long
    wc = w + V * (k_lat * e_lat + k_phi * np.sin(e_phi))
    return np.clip(Vc, -sc.v_max, sc.v_max), np.clip(wc, -sc.turn_bound, sc.turn_bound)


def simulate(
    scenario: Scenario,
    U: np.ndarray,
    noise: Noise,
    *,
    filter: str = "ekf",
    tracking: bool = False,
    replan: Callable | None = None,
) -> Trials:
    """Run a filter on ``T`` noisy realisations of each of ``N`` trajectories, with the same draws for all.

    Parameters
    ----------
    scenario : Scenario
    U : ndarray, shape (N, 2nm)
        Full decision vectors (finite).
    noise : Noise
        The ``T`` trials' draws (:meth:`Noise.draw`); every trajectory sees them all.
    filter : {"ekf", "iekf", "ukf"}
    tracking : bool
        Follow each planned path with a feedback law on the estimated pose
        instead of replaying its inputs open-loop.
    replan : callable, optional
        Receding horizon (:class:`~globalcoop.robots.replan.Replanner`): after
        the ranging that ends segment ``j`` (all but the last),
        ``replan(scenario, j, est, P, V, w)`` gets the filter's estimates (N, T, 3n),
        covariances (N, T, 3n, 3n) and every trial's inputs ``V``, ``w``
        (N, T, m, n), and returns the inputs each trial drives from there on.
        Not with ``tracking``.

    Returns
    -------
    Trials
        Leading shape ``(N, T)``. A trial whose filter broke down (a range
        of zero, a covariance no longer positive definite) has NaN errors.
    """
    if replan is not None and tracking:
        raise GlobalcoopError("replan: a replanned trajectory is driven open-loop; tracking must be false")
    sc = scenario
    update = UPDATES[filter]
    U = np.asarray(U, dtype=float)
    N, n, dt, T = U.shape[0], sc.n_robots, sc.dt, noise.trials
    d = 3 * n
    V, w = sc.inputs(U)  # (N, m, n)
    x0 = np.asarray(sc.starts, dtype=float).reshape(d)
    # truth ~ N(start, P0); the filter starts at the nominal start with P0
    truth = np.broadcast_to(x0 + noise.start * np.tile(sc.p0_std, n), (N, T, d)).reshape(N, T, n, 3)
    est = np.broadcast_to(x0, (N, T, d)).copy()
    P = np.broadcast_to(sc.P0, (N, T, d, d)).copy()
    # the planned poses at every step, (K + 1, N, n, 3): what tracking follows
    plan = euler_poses(x0.reshape(n, 3), V, w, sc.steps, dt) if tracking else None
    sd = np.array([sc.sigma_v, sc.sigma_w])
    q = (sc.sigma_v**2, sc.sigma_w**2)
    r_idx, s_idx = np.where(~np.eye(n, dtype=bool))  # ordered pairs, independent noise
    broken = np.zeros((N, T), dtype=bool)
    separation = np.full((N, T), np.inf)
    per_trial = False  # inputs (N, m, n) shared by the trials, until a replanning gives each trial its own
    k = 0
    for j, steps in enumerate(sc.steps):
        Vj, wj = (V[:, :, j], w[:, :, j]) if per_trial else (V[:, j], w[:, j])
        for _ in range(steps):
            if tracking:
                Vc, wc = _track(est.reshape(N, T, n, 3), plan[k], Vj, wj, sc)
            elif per_trial:
                Vc, wc = Vj, wj
            else:
                Vc, wc = Vj[:, None], wj[:, None]
            e = noise.odometry[:, k] * sd  # (T, n, 2)
            # truth moves with the command corrupted by odometry noise
            truth = euler_step(truth, Vc + e[..., 0], wc + e[..., 1], dt)
            est, P = predict(est, P, Vc, wc, dt, q)
            k += 1
        true_ranges = ranges(truth, r_idx, s_idx)
        separation = np.minimum(separation, true_ranges.min(axis=-1))
        z = true_ranges + sc.sigma_range * noise.ranges[:, j]
        try:
            est, P = update(est, P, z, r_idx, s_idx, sc.sigma_range**2)
        except np.linalg.LinAlgError:  # one trial's covariance broke (UKF's factor): the others go on
            est, P = _update_each(update, est, P, z, r_idx, s_idx, sc.sigma_range**2)
        bad = ~(np.isfinite(est).all(axis=-1) & np.isfinite(P).all(axis=(-1, -2)))
        if bad.any():  # keep the arithmetic finite; the trial is reported as broken
            broken |= bad
            est[bad], P[bad] = x0, sc.P0
        if replan is not None and j < sc.n_segments - 1:
            if not per_trial:
                V, w = (np.broadcast_to(a[:, None], (N, T, *a.shape[1:])).copy() for a in (V, w))
                per_trial = True
            V, w = replan(sc, j, np.where(broken[..., None], np.nan, est), P, V, w)
    err = truth.reshape(N, T, d) - est
    err[..., 2::3] = _wrap(err[..., 2::3])
    err[broken] = np.nan
    return Trials(err, P, est, separation)


def _update_each(update, est, P, z, r_idx, s_idx, var):
    """The update trial by trial, a failing trial's result NaN (the batched call raised for one of them)."""
    est, P = est.copy(), P.copy()
    for idx in np.ndindex(est.shape[:-1]):
        try:
            est[idx], P[idx] = update(est[idx], P[idx], z[idx], r_idx, s_idx, var)
        except np.linalg.LinAlgError:
            est[idx], P[idx] = np.nan, np.nan
    return est, P


def empirical_logdet(errors: np.ndarray) -> np.ndarray:
    """``ln det`` of the sample covariance of errors ``(..., T, d)`` per leading index; ``inf`` if degenerate."""
    e = errors - errors.mean(axis=-2, keepdims=True)
    C = np.swapaxes(e, -1, -2) @ e / (errors.shape[-2] - 1)
    sign, ld = np.linalg.slogdet(np.where(np.isfinite(C), C, 0.0))
    ok = (sign > 0) & np.isfinite(C).all(axis=(-1, -2))
    return np.where(ok, ld, np.inf)


#: The most filter runs one estimate may take: its noise draws and the bootstrap's resamples (2,000 x trials
#: indices) must fit in memory; 400 trials already give intervals that hold (docs/guide.md).
MAX_TRIALS = 20_000


def check_settings(need: int, trials=None, filter=None, tracking=None, seed=None) -> dict:
    """The Monte-Carlo objective's settings that are given (not None), checked; ``need`` is ``3n + 1``.

    The one check of these fields, for :class:`MonteCarloObjective` and for experiment files.
    """
    out: dict = {}
    if trials is not None:  # a covariance of the 3n-dimensional errors needs more trials than dimensions
        out["trials"] = integer(trials, f"trials (at least the state dimension 3n plus one, {need})", need, MAX_TRIALS)
    if filter is not None:
        out["filter"] = choice(filter, "filter", FILTERS)
    if tracking is not None:
        if not isinstance(tracking, bool):
            raise GlobalcoopError(f"tracking: expected true or false, got {tracking!r}")
        out["tracking"] = tracking
    if seed is not None:
        out["seed"] = integer(seed, "seed", 0, 2**63 - 1)
    return out


class MonteCarloObjective:
    """The empirical criterion :func:`validate` measures, estimated on fixed draws: ``C_MC(U)``.

    ``C_MC(U) = ln det cov(e_1(U), ..., e_T(U))``, the final errors of the
    same ``trials`` noise realisations run through ``filter`` on each
    candidate. Deterministic for its seed.

    Parameters
    ----------
    scenario : Scenario
    trials : int, optional
        Simulated runs per evaluation, at least ``3n + 1``; default ``max(64, 2 (3n + 1))``.
    filter : {"ekf", "iekf", "ukf"}, optional
        Default ``"ekf"``.
    tracking : bool, optional
        Default False (open-loop).
    seed : int, optional
        Seed of the draws (common to every candidate); default 0.
    """

    def __init__(self, scenario: Scenario, trials=None, filter=None, tracking=None, seed=None) -> None:
        need = 3 * scenario.n_robots + 1
        given = check_settings(need, trials, filter, tracking, seed)
        self.trials = given.get("trials", max(64, 2 * need))
        self.filter = given.get("filter", "ekf")
        self.tracking = given.get("tracking", False)
        self.seed = given.get("seed", 0)
        self.scenario = scenario
        self.noise = Noise.draw(scenario, self.trials, np.random.default_rng(np.random.SeedSequence(self.seed)))

    def __call__(self, U: np.ndarray) -> np.ndarray:
        """``C_MC`` of full decision vectors ``U`` (N, 2nm), shape (N,); ``inf`` for non-finite rows."""
        U = np.asarray(U, dtype=float)
        ok = np.isfinite(U).all(axis=1)
        out = np.full(len(U), np.inf)
        if ok.any():
            with np.errstate(all="ignore"):
                sim = simulate(self.scenario, U[ok], self.noise, filter=self.filter, tracking=self.tracking)
                out[ok] = empirical_logdet(sim.errors)
        return out


def _chunk(sc: Scenario, U: np.ndarray, trials: int, ss: np.random.SeedSequence, filter: str, tracking: bool, replan):
    noise = Noise.draw(sc, trials, np.random.default_rng(ss))
    sim = simulate(sc, U[None], noise, filter=filter, tracking=tracking, replan=replan)
    return sim.errors[0], sim.covariances[0], sim.estimates[0]


def _nees_split(err: np.ndarray, P: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per trial, the NEES along the fleet's translation and rotation (whitened) and the rest: (T,), (T,)."""
    T, d = err.shape
    n = d // 3
    L = np.linalg.cholesky(P)
    y = np.linalg.solve(L, err[..., None])[..., 0]  # whitened: |y|^2 = e^T P^-1 e
    pos = est.reshape(T, n, 3)
    N = np.zeros((T, n, 3, UNOBSERVABLE_DIM))
    N[..., 0, 0] = 1.0  # translation along x
    N[..., 1, 1] = 1.0  # translation along y
    # rotation about the origin: (x, y, phi) -> (-y, x, 1)
    N[..., 0, 2], N[..., 1, 2], N[..., 2, 2] = -pos[..., 1], pos[..., 0], 1.0
    Q, _ = np.linalg.qr(np.linalg.solve(L, N.reshape(T, d, UNOBSERVABLE_DIM)))
    unobs = (np.einsum("tdk,td->tk", Q, y) ** 2).sum(axis=-1)
    return (y**2).sum(axis=-1) - unobs, unobs


def validate(
    scenario: Scenario,
    U: np.ndarray,
    *,
    trials: int = 1000,
    seed: int | np.random.SeedSequence | None = 0,
    n_jobs: int = 1,
    tracking: bool = False,
    filter: str = "ekf",
    bootstrap: int = 500,
    replan: Callable | None = None,
) -> Validation:
    """Monte-Carlo check of a trajectory with a real filter.

    Parameters
    ----------
    scenario : Scenario
    U : ndarray, shape (2nm,)
        Full decision vector.
    trials : int
        Monte-Carlo trials, at least ``3n + 1`` (the state dimension plus one).
    seed : int or SeedSequence
    n_jobs : int
        Workers over chunks of :data:`CHUNK` trials (joblib); results do not depend on it.
    tracking : bool
        Follow the planned path with a feedback law on the estimated pose
        instead of replaying the inputs open-loop.
    filter : {"ekf", "iekf", "ukf"}
        The ranging update (:mod:`globalcoop.filters`); all share the EKF prediction.
    bootstrap : int
        Bootstrap resamples for the intervals.
    replan : Replanner, optional
        Drive with receding-horizon replanning from the filter's estimate
        after every ranging (:class:`~globalcoop.robots.replan.Replanner`)
        instead of the fixed inputs ``U``; the same draws either way, so the
        two validations are paired trial by trial.

    Returns
    -------
    Validation

    Examples
    --------
    >>> import globalcoop as gc
    >>> sc = gc.get_scenario("case1")
    >>> v = gc.validate(sc, sc.initial_guess("straight"), trials=200, seed=0)
    >>> round(v.predicted_logdet, 4), v.trials
    (-54.1195, 200)
    >>> v.empirical_interval[0] < v.empirical_logdet < v.empirical_interval[1]
    True
    >>> v.mean_filter_logdet < v.filter_logdet
    True
    """
    instance(scenario, "scenario", Scenario, "a Scenario")
    U = vector(U, f"U (for scenario {scenario.name!r})", scenario.dim)
    # a covariance of the 3n-dimensional error needs more trials than dimensions
    need = 3 * scenario.n_robots + 1
    trials = integer(
        trials, f"trials (at least the state dimension 3n plus one, for scenario '{scenario.name}')", need, MAX_TRIALS
    )
    n_jobs = integer(n_jobs, "n_jobs", 1)
    bootstrap = integer(bootstrap, "bootstrap", 1)
    filter = choice(filter, "filter", FILTERS)
    tracking = boolean(tracking, "tracking")
    ss = seed_sequence(seed)
    sizes = [CHUNK] * (trials // CHUNK) + ([trials % CHUNK] if trials % CHUNK else [])
    children = ss.spawn(len(sizes) + 1)
    calls = [(scenario, U, t, c, filter, tracking, replan) for t, c in zip(sizes, children, strict=False)]
    if n_jobs == 1:
        parts = [_chunk(*a) for a in calls]
    else:
        parts = loky_parallel(n_jobs)(joblib.delayed(_chunk)(*a) for a in calls)
    err, Pf, est = (np.concatenate([p[i] for p in parts]) for i in range(3))
    if trials < TRIALS_PER_DIMENSION * 3 * scenario.n_robots:
        D = 3 * scenario.n_robots
        warnings.warn(
            f"validate: {trials} trials for a {D}-dimensional state are too few for valid intervals (at least "
            f"{TRIALS_PER_DIMENSION * D}): the ln det of the sample covariance is biased by "
            f"{sample_logdet_bias(trials, D):+.2f} nats here, and its bootstrap interval is centred on the bias",
            stacklevel=2,
        )
    if not np.isfinite(err).all():
        raise GlobalcoopError(
            f"U: the {filter} broke down in {int((~np.isfinite(err).all(axis=1)).sum())} of {trials} trials "
            f"(robots met, or the covariance lost definiteness) on scenario '{scenario.name}'"
        )
    return _summary(
        scenario,
        U,
        err,
        Pf,
        est,
        np.random.default_rng(children[-1]),
        bootstrap,
        tracking,
        filter,
        seed if isinstance(seed, (int, np.integer)) else None,
    )


def _summary(scenario, U, err, Pf, est, brng, bootstrap, tracking, filter, seed) -> Validation:
    """The :class:`Validation` of the trials' final errors ``err`` (T, 3n), covariances ``Pf`` and estimates ``est``."""
    trials, d = err.shape
    n = scenario.n_robots
    nees = np.einsum("ti,ti->t", err, np.linalg.solve(Pf, err[..., None])[..., 0])
    observable, unobservable = _nees_split(err, Pf, est)
    pos2 = (err.reshape(-1, n, 3)[..., :2] ** 2).sum(axis=-1).mean(axis=1)  # per trial, mean over robots
    idx = brng.integers(0, trials, (bootstrap, trials))
    boot_ld = empirical_logdet(err[idx])
    boot_rms = np.sqrt(pos2[idx].mean(axis=1))
    boot_nees = nees[idx].mean(axis=1)
    nees_mean = float(nees.mean())

    def chi2_mean(dof: int) -> tuple[float, float]:
        lo, hi = stats.chi2.ppf([0.025, 0.975], trials * dof) / trials
        return float(lo), float(hi)

    def q95(a) -> tuple[float, float]:
        # few trials resample into singular covariances (ln det inf): the bound is then honestly inf
        with np.errstate(invalid="ignore"):
            lo, hi = np.quantile(a, [0.025, 0.975])
        return float(np.inf if np.isnan(lo) else lo), float(np.inf if np.isnan(hi) else hi)

    lo, hi = chi2_mean(d)
    return Validation(
        predicted_logdet=CostEvaluator(scenario).cost(U),
        empirical_logdet=float(empirical_logdet(err)),
        empirical_interval=q95(boot_ld),
        filter_logdet=float(np.linalg.slogdet(Pf.mean(axis=0))[1]),
        mean_filter_logdet=float(np.mean(np.linalg.slogdet(Pf)[1])),
        nees_mean=nees_mean,
        nees_interval=(lo, hi),
        nees_bootstrap=q95(boot_nees),
        consistent=bool(lo <= nees_mean <= hi),
        nees_observable=float(observable.mean()),
        nees_observable_interval=chi2_mean(d - UNOBSERVABLE_DIM),
        nees_unobservable=float(unobservable.mean()),
        nees_unobservable_interval=chi2_mean(UNOBSERVABLE_DIM),
        rms_position=float(math.sqrt(pos2.mean())),
        rms_interval=q95(boot_rms),
        trials=int(trials),
        tracking=bool(tracking),
        seed=seed,
        filter=filter,
        logdet_bias=sample_logdet_bias(int(trials), d),
        enough_trials=bool(trials >= TRIALS_PER_DIMENSION * d),
    )


def sample_logdet_bias(trials: int, dim: int) -> float:
    """``E[ln det C] - ln det Sigma`` for the sample covariance ``C`` of ``trials`` Gaussian vectors of ``dim``.

    ``(T - 1) C`` is Wishart with ``T - 1`` degrees of freedom, so the bias is
    ``dim ln(2 / (T - 1)) + sum_{i=1}^{dim} psi((T - i) / 2)`` (``psi`` the digamma
    function): always negative, about ``-dim (dim + 1) / (2 T)`` for many trials.
    At 50 trials of a 15-dimensional state (5 robots) it is -2.76 nats; at 150, -0.84; at 1,000, -0.12.

    Examples
    --------
    >>> from globalcoop.robots.montecarlo import sample_logdet_bias
    >>> round(sample_logdet_bias(50, 15), 2), round(sample_logdet_bias(1000, 15), 2)
    (-2.76, -0.12)
    """
    from scipy.special import digamma

    T, D = int(trials), int(dim)
    return float(D * math.log(2.0 / (T - 1)) + sum(digamma((T - i) / 2.0) for i in range(1, D + 1)))


# ---------------------------------------------------------------------- CLI
def validation_row(v: Validation) -> dict:
    """One flat table row of a :class:`Validation` (the columns of ``validation.csv``)."""
    return {
        "filter": v.filter,
        "control": "tracking" if v.tracking else "open-loop",
        "predicted_logdet": v.predicted_logdet,
        "empirical_logdet": v.empirical_logdet,
        "empirical_lo": v.empirical_interval[0],
        "empirical_hi": v.empirical_interval[1],
        "filter_logdet": v.filter_logdet,
        "mean_filter_logdet": v.mean_filter_logdet,
        "nees_mean": v.nees_mean,
        "nees_lo": v.nees_interval[0],
        "nees_hi": v.nees_interval[1],
        "nees_boot_lo": v.nees_bootstrap[0],
        "nees_boot_hi": v.nees_bootstrap[1],
        "consistent": v.consistent,
        "nees_observable": v.nees_observable,
        "nees_unobservable": v.nees_unobservable,
        "rms_position": v.rms_position,
        "rms_lo": v.rms_interval[0],
        "rms_hi": v.rms_interval[1],
        "trials": v.trials,
        "logdet_bias": v.logdet_bias,
        "enough_trials": v.enough_trials,
    }
