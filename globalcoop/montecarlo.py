"""Monte-Carlo validation: does a trajectory planned on noise-free covariances localise better with noise?

Each trial draws the initial poses from ``P_0``, drives the true robots with
the inputs corrupted at every step by odometry noise from ``Q``, ranges
with noise at the end of every segment, and runs a full EKF (state and
covariance, Jacobians at the estimate, Joseph-form update) on the nominal
odometry and the noisy ranges.

Trials run vectorised in fixed-size chunks, each with its own child of the
run's ``SeedSequence``, so the figures are the same whatever ``n_jobs``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import joblib
import numpy as np
from scipy import stats

from ._checks import integer
from .errors import GlobalcoopError
from .evaluator import CostEvaluator
from .scenario import Scenario

__all__ = ["CHUNK", "Validation", "validate"]

#: Trials per chunk (the unit of parallel work and of random streams).
CHUNK = 250


@dataclass(frozen=True)
class Validation:
    """Monte-Carlo figures of one trajectory.

    Attributes
    ----------
    predicted_logdet : float
        The planning cost ``C(U)`` (noise-free EKF covariance), from the shared evaluator.
    empirical_logdet : float
        ``ln det`` of the sample covariance of the final estimation errors.
    empirical_interval : (float, float)
        95% bootstrap interval of ``empirical_logdet`` (resampling trials).
    filter_logdet : float
        Mean ``ln det`` of the EKF's own final ``P``.
    nees_mean : float
        Mean normalised estimation error squared ``e^T P^{-1} e`` (dimension ``3n`` if consistent).
    nees_interval : (float, float)
        The 95% chi-square interval for that mean.
    consistent : bool
        ``nees_mean`` inside ``nees_interval``.
    rms_position : float
        Root-mean-square final position error over trials and robots [m].
    rms_interval : (float, float)
        95% bootstrap interval of ``rms_position``.
    trials, tracking, seed
    """

    predicted_logdet: float
    empirical_logdet: float
    empirical_interval: tuple[float, float]
    filter_logdet: float
    nees_mean: float
    nees_interval: tuple[float, float]
    consistent: bool
    rms_position: float
    rms_interval: tuple[float, float]
    trials: int
    tracking: bool
    seed: int | None


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _ekf_chunk(sc: Scenario, U: np.ndarray, trials: int, ss: np.random.SeedSequence, tracking: bool):
    """Final errors (T, 3n), final filter P (T, 3n, 3n) of ``trials`` Monte-Carlo runs."""
    rng = np.random.default_rng(ss)
    n, dt = sc.n_robots, sc.dt
    V, w = sc.inputs(U)
    plan = CostEvaluator(sc).rollout(U).poses if tracking else None
    d = 3 * n
    P0 = sc.P0
    x_nom = np.array(sc.starts, dtype=float).reshape(-1)
    # truth ~ N(start, P0); the filter starts at the nominal start with P0
    truth = x_nom + rng.standard_normal((trials, d)) * np.sqrt(np.diag(P0))
    est = np.tile(x_nom, (trials, 1))
    P = np.tile(P0, (trials, 1, 1))
    sq = np.array([sc.sigma_v, sc.sigma_w])
    Q = np.diag(np.tile(sq**2, n))
    r_idx, s_idx = np.where(~np.eye(n, dtype=bool))  # ordered pairs
    k = 0
    for j, K in enumerate(sc.steps):
        for _ in range(K):
            ex = est.reshape(trials, n, 3)
            if tracking:
                ref = plan[k]  # (n, 3): where the plan says each robot is at step k
                dx, dy = ref[:, 0] - ex[..., 0], ref[:, 1] - ex[..., 1]
                c, s = np.cos(ex[..., 2]), np.sin(ex[..., 2])
                e_long, e_lat = c * dx + s * dy, -s * dx + c * dy
                e_phi = _wrap(ref[:, 2] - ex[..., 2])
                # Kanayama-style unicycle tracking on the estimated pose
                Vc = V[j] * np.cos(e_phi) + 1.0 * e_long
                wc = w[j] + V[j] * (2.0 * e_lat + 1.0 * np.sin(e_phi))
                Vc = np.clip(Vc, -sc.v_max, sc.v_max)
                wc = np.clip(wc, -sc.turn_bound, sc.turn_bound)
            else:
                Vc = np.broadcast_to(V[j], (trials, n))
                wc = np.broadcast_to(w[j], (trials, n))
            # truth moves with the command corrupted by odometry noise
            noise = rng.standard_normal((trials, n, 2)) * sq
            tx = truth.reshape(trials, n, 3)
            Vt, wt = Vc + noise[..., 0], wc + noise[..., 1]
            c_t, s_t = np.cos(tx[..., 2]), np.sin(tx[..., 2])
            tx_new = np.stack([tx[..., 0] + dt * Vt * c_t, tx[..., 1] + dt * Vt * s_t, tx[..., 2] + dt * wt], axis=-1)
            truth = tx_new.reshape(trials, d)
            # EKF prediction with the commanded (odometry) inputs, Jacobians at the estimate
            phi = ex[..., 2]
            c, s = np.cos(phi), np.sin(phi)
            est = np.stack([ex[..., 0] + dt * Vc * c, ex[..., 1] + dt * Vc * s, phi + dt * wc], axis=-1).reshape(
                trials, d
            )
            F = np.tile(np.eye(d), (trials, 1, 1))
            G = np.zeros((trials, d, 2 * n))
            for r in range(n):
                # F_k = [[1, 0, -dt V sin phi], [0, 1, dt V cos phi], [0, 0, 1]]
                F[:, 3 * r, 3 * r + 2] = -dt * Vc[:, r] * s[:, r]
                F[:, 3 * r + 1, 3 * r + 2] = dt * Vc[:, r] * c[:, r]
                # G_k = dt [[cos phi, 0], [sin phi, 0], [0, 1]]
                G[:, 3 * r, 2 * r] = dt * c[:, r]
                G[:, 3 * r + 1, 2 * r] = dt * s[:, r]
                G[:, 3 * r + 2, 2 * r + 1] = dt
            # P <- F P F^T + G Q G^T
            P = F @ P @ np.swapaxes(F, 1, 2) + G @ Q @ np.swapaxes(G, 1, 2)
            k += 1
        # ranging: every ordered pair, independent noise
        tp = truth.reshape(trials, n, 3)[..., :2]
        ep = est.reshape(trials, n, 3)[..., :2]
        z = np.linalg.norm(tp[:, s_idx] - tp[:, r_idx], axis=-1) + sc.sigma_range * rng.standard_normal(
            (trials, len(r_idx))
        )
        diff = ep[:, s_idx] - ep[:, r_idx]
        rho = np.linalg.norm(diff, axis=-1)
        e = diff / rho[..., None]
        H = np.zeros((trials, len(r_idx), d))
        rows = np.arange(len(r_idx))
        for a in range(2):
            # d rho_rs / d p_r = -e, d rho_rs / d p_s = +e
            H[:, rows, 3 * r_idx + a] = -e[..., a]
            H[:, rows, 3 * s_idx + a] = e[..., a]
        R = sc.sigma_range**2 * np.eye(len(r_idx))
        Ht = np.swapaxes(H, 1, 2)
        # K = P H^T (H P H^T + R)^{-1}
        S = H @ P @ Ht + R
        Kg = np.swapaxes(np.linalg.solve(S, H @ P), 1, 2)
        # x <- x + K (z - h(x))
        est = est + (Kg @ (z - rho)[..., None])[..., 0]
        # Joseph form: P <- (I - K H) P (I - K H)^T + K R K^T
        A = np.eye(d) - Kg @ H
        P = A @ P @ np.swapaxes(A, 1, 2) + Kg @ R @ np.swapaxes(Kg, 1, 2)
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
    err = truth - est
    err[:, 2::3] = _wrap(err[:, 2::3])
    return err, P


def validate(
    scenario: Scenario,
    U: np.ndarray,
    *,
    trials: int = 1000,
    seed: int | np.random.SeedSequence | None = 0,
    n_jobs: int = 1,
    tracking: bool = False,
    bootstrap: int = 500,
) -> Validation:
    """Monte-Carlo check of a trajectory with a real EKF.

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
    bootstrap : int
        Bootstrap resamples for the intervals.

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
    """
    U = np.asarray(U, dtype=float)
    if U.shape != (scenario.dim,):
        raise GlobalcoopError(f"U: expected shape ({scenario.dim},) for scenario '{scenario.name}', got {U.shape}")
    if not np.all(np.isfinite(U)):
        raise GlobalcoopError("U: must be finite")
    # a covariance of the 3n-dimensional error needs more trials than dimensions
    need = 3 * scenario.n_robots + 1
    trials = integer(trials, f"trials (at least the state dimension 3n plus one, for scenario '{scenario.name}')", need)
    n_jobs = integer(n_jobs, "n_jobs", 1)
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    sizes = [CHUNK] * (trials // CHUNK) + ([trials % CHUNK] if trials % CHUNK else [])
    children = ss.spawn(len(sizes) + 1)
    calls = [(scenario, U, t, c, tracking) for t, c in zip(sizes, children, strict=False)]
    if n_jobs == 1:
        parts = [_ekf_chunk(*a) for a in calls]
    else:
        parts = joblib.Parallel(n_jobs=n_jobs)(joblib.delayed(_ekf_chunk)(*a) for a in calls)
    err = np.concatenate([p[0] for p in parts])
    Pf = np.concatenate([p[1] for p in parts])
    d = err.shape[1]
    n = scenario.n_robots

    def emp_logdet(e):
        return float(np.linalg.slogdet(np.cov(e, rowvar=False))[1])

    nees = np.einsum("ti,ti->t", err, np.linalg.solve(Pf, err[..., None])[..., 0])
    pos2 = (err.reshape(-1, n, 3)[..., :2] ** 2).sum(axis=-1).mean(axis=1)  # per trial, mean over robots
    brng = np.random.default_rng(children[-1])
    idx = brng.integers(0, trials, (bootstrap, trials))
    boot_ld = np.array([emp_logdet(err[i]) for i in idx])
    boot_rms = np.sqrt(pos2[idx].mean(axis=1))
    nees_mean = float(nees.mean())
    lo, hi = stats.chi2.ppf([0.025, 0.975], trials * d) / trials
    return Validation(
        predicted_logdet=CostEvaluator(scenario).cost(U),
        empirical_logdet=emp_logdet(err),
        empirical_interval=(float(np.quantile(boot_ld, 0.025)), float(np.quantile(boot_ld, 0.975))),
        filter_logdet=float(np.mean(np.linalg.slogdet(Pf)[1])),
        nees_mean=nees_mean,
        nees_interval=(float(lo), float(hi)),
        consistent=bool(lo <= nees_mean <= hi),
        rms_position=float(math.sqrt(pos2.mean())),
        rms_interval=(float(np.quantile(boot_rms, 0.025)), float(np.quantile(boot_rms, 0.975))),
        trials=int(trials),
        tracking=bool(tracking),
        seed=seed if isinstance(seed, (int, np.integer)) else None,
    )


# ---------------------------------------------------------------------- CLI
def validate_runs(directory, *, trials: int = 1000, seed: int = 0, n_jobs: int = 1):
    """Validate the initial guesses and each method's best solution of a run directory.

    Writes ``validation.csv`` and ``validation.md`` into ``directory``;
    returns the table (one row per trajectory and mode: open-loop and tracking).
    """
    from pathlib import Path

    import pandas as pd

    from ._io import atomic_write
    from .report import load_runs
    from .runner import directory_scenarios
    from .scenario import get_scenario

    directory = Path(directory)
    df = load_runs(directory)
    rows = []
    defined = directory_scenarios(directory)
    for scen in sorted(df["scenario"].unique()):
        try:
            sc = defined[scen] if scen in defined else get_scenario(scen)
        except GlobalcoopError:
            continue  # no definition in the manifest and no registered name: nothing to rebuild
        sub = df[df.scenario == scen]
        cands = [
            (f"guess: {g}", "", sc.initial_guess(g)) for g in sorted(sub["guess"].unique()) if g in sc.guess_names()
        ]
        for method, g in sub[np.isfinite(sub["cost"])].groupby("method"):
            r = g.loc[g["cost"].idxmin()]
            cands.append((method, f"{r['constraints']}, from {r['guess']}, seed {r['seed']}", np.asarray(r["x"])))
        for label, origin, U in cands:
            for tracking in (False, True):
                v = validate(sc, U, trials=trials, seed=seed, n_jobs=n_jobs, tracking=tracking)
                rows.append(
                    {
                        "scenario": scen,
                        "trajectory": label,
                        "origin": origin,
                        "control": "tracking" if tracking else "open-loop",
                        "predicted_logdet": v.predicted_logdet,
                        "empirical_logdet": v.empirical_logdet,
                        "empirical_lo": v.empirical_interval[0],
                        "empirical_hi": v.empirical_interval[1],
                        "filter_logdet": v.filter_logdet,
                        "nees_mean": v.nees_mean,
                        "nees_lo": v.nees_interval[0],
                        "nees_hi": v.nees_interval[1],
                        "consistent": v.consistent,
                        "rms_position": v.rms_position,
                        "rms_lo": v.rms_interval[0],
                        "rms_hi": v.rms_interval[1],
                        "trials": v.trials,
                    }
                )
    table = pd.DataFrame(rows)
    if table.empty:
        raise GlobalcoopError(f"{directory}: no runs of a scenario it can rebuild to validate")
    atomic_write(directory / "validation.csv", table.to_csv(index=False, float_format="%.17g"))
    atomic_write(directory / "validation.md", validation_markdown(table))
    return table


def validation_markdown(table) -> str:
    """The answer first (predicted vs empirical gain, ranking), then the full table."""
    from scipy.stats import spearmanr

    out = ["# Monte-Carlo validation", ""]
    for (scen, control), g in table.groupby(["scenario", "control"], sort=True):
        opt = g[~g.trajectory.str.startswith("guess:")]
        if not len(opt):
            continue
        best = opt.loc[opt["predicted_logdet"].idxmin()]
        rho = spearmanr(g["predicted_logdet"], g["empirical_logdet"]).statistic if len(g) > 2 else float("nan")
        rho_opt = (
            spearmanr(opt["predicted_logdet"], opt["empirical_logdet"]).statistic if len(opt) > 2 else float("nan")
        )
        gains = []
        for g0 in g[g.trajectory.str.startswith("guess:")].itertuples():
            pred = (g0.predicted_logdet - best.predicted_logdet) / math.log(10)
            emp = (g0.empirical_logdet - best.empirical_logdet) / math.log(10)
            lo = (g0.empirical_lo - best.empirical_hi) / math.log(10)
            hi = (g0.empirical_hi - best.empirical_lo) / math.log(10)
            gains.append(f"over {g0.trajectory[7:]}: predicted {pred:.2f}, empirical {emp:.2f} [{lo:.2f}, {hi:.2f}]")
        out.append(
            f"- **{scen}, {control}**: best planned trajectory ({best.trajectory}), gain in orders of magnitude of "
            f"det P_m {'; '.join(gains)}. Rank correlation of predicted and empirical ln det: {rho:.2f} over all "
            f"{len(g)} trajectories, {rho_opt:.2f} among the {len(opt)} optimised ones. EKF consistent (NEES in "
            f"its 95% interval) for {int(g.consistent.sum())} of {len(g)}."
        )
    out.append(
        "\nEmpirical intervals: 95% bootstrap over trials; the gain's range combines the two trajectories' intervals."
    )
    out += ["", "| scenario | trajectory | control | predicted | empirical [95%] | filter | NEES [95%] | rms pos [m] |"]
    out += ["|---|---|---|---:|---:|---:|---:|---:|"]
    for r in table.itertuples():
        out.append(
            f"| {r.scenario} | {r.trajectory} | {r.control} | {r.predicted_logdet:.3f} | {r.empirical_logdet:.3f} "
            f"[{r.empirical_lo:.2f}, {r.empirical_hi:.2f}] | {r.filter_logdet:.3f} | {r.nees_mean:.2f} "
            f"[{r.nees_lo:.2f}, {r.nees_hi:.2f}]{'' if r.consistent else ' (inconsistent)'} | {r.rms_position:.3f} |"
        )
    return "\n".join(out) + "\n"
