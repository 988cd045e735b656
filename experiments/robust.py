"""Plans that survive the noise: which criterion, optimised, gives the best localisation a real filter achieves?

    python experiments/robust.py             # train (if not done), run, validate, report: about 57 min on 2 cores
    python experiments/robust.py --quick     # a 1-minute rehearsal of every step, into /tmp/robust-quick

Writes ``results/robust/``: ``training.csv`` and ``training.json`` (the hybrid's settings, chosen on training
instances), ``runs.jsonl`` (one record per optimisation run, with its ``x``), ``validation.jsonl`` (one record
per instance and validation setting), and ``report.md`` with its tables as CSV. Every step is resumable: a
rerun skips what its files already hold.

Design (fixed before any test instance was run):

- **Instances.** The test instances 0-3 of the five families (20, none tuned on) and the two paper cases.
- **Arms**, all CMA-ES in repair mode, so that only the criterion differs:

  - ``planned``: the planned cost ``ln det P_m``, 20,000 evaluations;
  - ``perturbed``: the perturbed plan (docs/model.md), 20,000 evaluations;
  - ``unscented``: the unscented plan (docs/model.md), 20,000 evaluations. Added after the first pass, when
    the perturbed arm was seen to settle on cusps of ``C`` (its sigma points' negative centre weight); it
    ran on the same instances, seeds and validation draws, the other arms unchanged;
  - ``plan-then-refine``: :func:`globalcoop.plan_then_refine` on the Monte-Carlo objective, 20,000
    evaluations in all, its split, trials and step chosen on training instances;
  - ``mc-wall``: CMA-ES on the Monte-Carlo objective from the straight guess, stopped at the hybrid's whole
    wall time (matched wall time);
  - ``mc-evals``: the same run's best once it had spent as many evaluations of the Monte-Carlo objective as
    the hybrid's refinement (matched evaluations of the dear objective; 20,000 of them would take about
    15 minutes a run). One run read twice: the same CMA-ES seed would retrace it.

  Five seeds per instance; the Monte-Carlo objective's draws are one per cell, common to the three arms that
  use it.
- **Validation.** 1,000 trials per trajectory on draws independent of every objective's, common to all the
  trajectories of an instance (paired comparisons); the UKF open-loop for every trajectory (the primary
  endpoint), and the EKF open-loop, the UKF and the EKF with tracking for seed 0 and the straight guess.
- **Statistics.** The gain of a trajectory is ``empirical ln det(straight guess) - empirical ln det(it)``;
  per instance the mean over seeds. Over instances: paired differences to ``planned`` with t intervals,
  Wilcoxon signed-rank tests, Holm's correction. Within an instance: bootstrap intervals over the trials
  (one resampling for all trajectories). Per family: Spearman's rank correlation between each criterion and
  the empirical ``ln det`` over the instance's trajectories, averaged over the family's instances.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from scipy import stats

import globalcoop as gc
from globalcoop.report.stats import bootstrap_medians, percentile_interval
from globalcoop.report.stats import holm as stats_holm
from globalcoop.robots.montecarlo import MonteCarloObjective, Noise, empirical_logdet, simulate
from globalcoop.robots.perturbed import PerturbedObjective
from globalcoop.robots.testbed import families, instance_name

#: The CMA-ES that made the committed results: ``cmaes`` on the unit cube, as it was before it moved to the box.
CMAES = "cmaes-cube"

ROOT = Path(__file__).resolve().parents[1]
ENTROPY = 2027
BUDGET = 20_000
SEEDS = 5
TRIALS = 1000
BOOTSTRAP = 1000
ARMS = ("planned", "perturbed", "unscented", "plan-then-refine", "mc-evals", "mc-wall")
SETTINGS = (("ukf", False), ("ekf", False), ("ukf", True), ("ekf", True))  # (filter, tracking); the first is primary
FAILING = ("crossing-test-1", "rendezvous-test-0", "rendezvous-test-1")  # results/heldout/validation.md
#: The training grid at one cost (trials x refinement evaluations = 6,400 filter runs): few trials and many
#: steps, or many trials and few, each with two refinement step sizes.
GRID = [(t, r, s) for t, r in ((32, 200), (64, 100), (128, 50)) for s in (0.02, 0.05)]
TRAIN_SEEDS = 1
MC_FILTER = "ukf"
#: The step of CMA-ES on the Monte-Carlo objective from the straight guess: the one the planning study chose
#: for that arm on its training instances (results/planning/summary.md). A first pass ran these arms at cmaes's
#: default, 0.055; they are kept as the arms "mc-evals, sigma0 0.055" and "mc-wall, sigma0 0.055".
MC_SIGMA0 = 0.02
FIRST_PASS = ("mc-evals, sigma0 0.055", "mc-wall, sigma0 0.055")


@dataclasses.dataclass(frozen=True)
class Plan:
    """What one invocation runs."""

    test: list[str]
    train: list[str]
    seeds: int
    budget: int
    trials: int
    grid: list[tuple[int, int, float]]
    out: Path
    n_jobs: int


def full_plan(out: Path, n_jobs: int) -> Plan:
    fams = families()
    return Plan(
        test=[instance_name(f, "test", i) for f in fams for i in range(4)] + ["case1", "case2"],
        train=[instance_name(f, "train", 0) for f in fams],
        seeds=SEEDS,
        budget=BUDGET,
        trials=TRIALS,
        grid=GRID,
        out=out,
        n_jobs=n_jobs,
    )


def quick_plan(out: Path, n_jobs: int) -> Plan:
    return Plan(
        test=["case1", "rendezvous-test-0"],
        train=["line-train-0"],
        seeds=2,
        budget=2000,
        trials=200,
        grid=[(32, 40, 0.02), (64, 20, 0.02)],
        out=out,
        n_jobs=n_jobs,
    )


def family(name: str) -> str:
    return name.split("-")[0] if "-" in name else "paper"


def cell_seed(name: str, seed: int, instances: list[str]) -> np.random.SeedSequence:
    return np.random.SeedSequence(ENTROPY, spawn_key=(instances.index(name), seed))


def validation_noise(sc: gc.Scenario, index: int, trials: int) -> Noise:
    # entropy + 1: independent of every objective's draws; one draw per instance, common to its trajectories
    return Noise.draw(sc, trials, np.random.default_rng(np.random.SeedSequence(ENTROPY + 1, spawn_key=(index,))))


def record(name: str, arm: str, seed: int, res: gc.Result, mc_nfev: int, wall: float) -> dict:
    return {
        "scenario": name,
        "family": family(name),
        "arm": arm,
        "seed": seed,
        "x": [float(v) for v in res.x],
        "fun": float(res.fun),
        "planned_cost": gc.CostEvaluator(gc.get_scenario(name)).cost(res.x),
        "nfev": int(res.nfev),
        "mc_nfev": int(mc_nfev),
        "wall_time": float(wall),
        "feasible": bool(res.feasible),
        "max_violation": float(res.max_violation),
        "status": int(res.status),
        "success": bool(res.success),
        "message": res.message,
    }


def mc_problem(sc: gc.Scenario, trials: int, ss: np.random.SeedSequence) -> gc.TrajectoryProblem:
    return gc.TrajectoryProblem(
        sc,
        "repair",
        objective="monte-carlo",
        trials=trials,
        filter=MC_FILTER,
        seed=int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1)),
    )


def hybrid(
    sc: gc.Scenario,
    budget: int,
    trials: int,
    refine: int,
    sigma0: float,
    ss: np.random.SeedSequence,
    mc_ss: np.random.SeedSequence,
) -> tuple[gc.Result, int]:
    """:func:`globalcoop.plan_then_refine` and the evaluations of the Monte-Carlo objective it spent."""
    problem = mc_problem(sc, trials, mc_ss)
    res = gc.plan_then_refine(
        problem,
        budget=budget,
        seed=ss,
        plan_share=1.0 - refine / budget,
        plan_method=CMAES,
        refine_method=CMAES,
        refine_options={"sigma0": sigma0},
    )
    return res, problem.nfev  # the planning run has a problem of its own: this counter is the refinement's


def run_cell(
    name: str, seed: int, plan: Plan, chosen: dict, only: tuple[str, ...] = ARMS, hyb: dict | None = None
) -> list[dict]:
    """The arms (``only`` these) on one instance and seed; ``hyb`` is the cell's plan-then-refine record when
    it ran before. A failing arm is a recorded failure, not a lost cell."""
    sc = gc.get_scenario(name)
    ss, mc_ss = cell_seed(name, seed, plan.test).spawn(2)
    s_plan, s_pert, s_hyb, s_mc, s_ut = ss.spawn(5)  # the first four as before the unscented arm was added
    trials, refine, sigma0 = chosen["trials"], chosen["refine"], chosen["sigma0"]
    out = []

    def timed(arm, fn, dear=False):
        t0 = time.perf_counter()
        res = fn()
        res, mc_nfev = res if isinstance(res, tuple) else (res, res.nfev if dear else 0)
        out.append(record(name, arm, seed, res, mc_nfev, time.perf_counter() - t0))
        return out[-1]

    def on(kind, seed):
        return lambda: gc.minimize(
            gc.TrajectoryProblem(sc, "repair", objective=kind), CMAES, budget=plan.budget, seed=seed
        )

    for arm, kind, seed_of in (
        ("unscented", "unscented", s_ut),
        ("planned", "planned", s_plan),
        ("perturbed", "perturbed", s_pert),
    ):
        if arm in only:
            timed(arm, on(kind, seed_of))
    if "plan-then-refine" in only:
        hyb = timed("plan-then-refine", lambda: hybrid(sc, plan.budget, trials, refine, sigma0, s_hyb, mc_ss))
    if "mc-wall" not in only:
        return out
    # one Monte-Carlo run from the straight guess, read twice: its best once it has spent the hybrid's
    # evaluations of the dear objective (matched evaluations), and at the hybrid's wall time (matched wall time)
    problem, start, seen = mc_problem(sc, trials, mc_ss), time.perf_counter(), {}

    def watch(i):
        if "mc-evals" not in seen and i.nfev >= hyb["mc_nfev"]:
            seen["mc-evals"] = (problem.to_full(i.x[None])[0], i.fun, i.nfev, i.feasible, time.perf_counter() - start)
        return time.perf_counter() - start >= hyb["wall_time"]

    wall = timed(
        "mc-wall",
        lambda: gc.minimize(
            problem, CMAES, budget=100 * plan.budget, seed=s_mc, callback=watch, options={"sigma0": MC_SIGMA0}
        ),
        dear=True,
    )
    x, fun, nfev, feasible, elapsed = seen.get(
        "mc-evals", (np.array(wall["x"]), wall["fun"], wall["nfev"], wall["feasible"], wall["wall_time"])
    )
    worst = max(problem.violation_report(x).values())
    out.append(
        {
            **wall,
            "arm": "mc-evals",
            "x": [float(v) for v in x],
            "fun": float(fun),
            "planned_cost": gc.CostEvaluator(sc).cost(x),
            "nfev": int(nfev),
            "mc_nfev": int(nfev),
            "wall_time": float(elapsed),
            "feasible": bool(feasible),
            "max_violation": float(worst),
            "message": f"the mc-wall run's best after {nfev} evaluations",
        }
    )
    return out


def read_jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def append_jsonl(path: Path, rows: list[dict]) -> None:
    with path.open("a") as fh:  # one write per finished unit: an interrupted run loses at most the unit
        fh.write("".join(json.dumps(r) + "\n" for r in rows))


# --------------------------------------------------------------------------------------------- validation
def logdets(errors: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Empirical ``ln det`` of each trajectory's errors (N, T, d) on the trials finite for all of them, and on
    :data:`BOOTSTRAP` resamples of those trials, one resampling for all trajectories: (N,), (N, B)."""
    e = errors[:, np.isfinite(errors).all(axis=(0, 2))]  # a trial broken for one is dropped for all: paired
    idx = rng.integers(0, e.shape[1], (BOOTSTRAP, e.shape[1]))
    return empirical_logdet(e), np.stack([empirical_logdet(e[:, b]) for b in idx], axis=1)


def validate_instance(name: str, index: int, trajectories: list[dict], plan: Plan, setting) -> dict:
    """Simulate every trajectory of an instance on one set of draws with one filter setting."""
    sc = gc.get_scenario(name)
    filt, tracking = setting
    U = np.array([t["x"] for t in trajectories])
    noise = validation_noise(sc, index, plan.trials)
    with np.errstate(all="ignore"):
        sim = simulate(sc, U, noise, filter=filt, tracking=tracking)
    broken = (~np.isfinite(sim.errors).all(axis=2)).sum(axis=1)
    ld, boot = logdets(sim.errors, np.random.default_rng(np.random.SeedSequence(ENTROPY + 2, spawn_key=(index,))))
    arms = np.array([t["arm"] for t in trajectories])
    return {
        "scenario": name,
        "filter": filt,
        "tracking": tracking,
        "trials": plan.trials,
        "trajectories": [{k: t[k] for k in ("arm", "seed")} for t in trajectories],
        "empirical": ld.tolist(),
        "broken": broken.tolist(),
        # per arm, the seed mean on each resample: what the intervals of seed-mean gains need
        "boot": {a: np.round(boot[arms == a].mean(axis=0), 4).tolist() for a in dict.fromkeys(arms)},
    }


def trajectories_of(name: str, runs: list[dict], primary: bool) -> list[dict]:
    """The straight guess and every run of ``name`` (seed 0 only, unless ``primary``)."""
    sc = gc.get_scenario(name)
    out = [{"arm": "straight", "seed": -1, "x": sc.initial_guess("straight").tolist()}]
    out += [r for r in runs if r["scenario"] == name and (primary or r["seed"] == 0)]
    return out


# ------------------------------------------------------------------------------------------------- training
def train(plan: Plan) -> dict:
    """Choose the hybrid's (trials, refinement evaluations, step) on the training instances: the lowest mean
    validated (UKF, open-loop) ``ln det`` over the instances."""
    path = plan.out / "training.json"
    if path.exists():
        return json.loads(path.read_text())

    def one(name, seed, cfg):
        sc = gc.get_scenario(name)
        ss, mc_ss = np.random.SeedSequence(ENTROPY + 3, spawn_key=(plan.train.index(name), seed)).spawn(2)
        if cfg is None:  # the plan alone, at the whole budget
            res = gc.minimize(gc.TrajectoryProblem(sc, "repair"), CMAES, budget=plan.budget, seed=ss)
        else:
            res, _ = hybrid(sc, plan.budget, *cfg, ss, mc_ss)
        return {
            "scenario": name,
            "seed": seed,
            "config": cfg,
            "arm": str(cfg),
            "x": res.x.tolist(),
            "feasible": bool(res.feasible),
        }

    jobs = [(n, s, c) for n in plan.train for s in range(TRAIN_SEEDS) for c in [None, *plan.grid]]
    rows = joblib.Parallel(n_jobs=plan.n_jobs)(joblib.delayed(one)(*j) for j in jobs)
    table = []
    for i, name in enumerate(plan.train):
        mine = [r for r in rows if r["scenario"] == name]
        v = validate_instance(name, 1000 + i, trajectories_of(name, [], True) + mine, plan, SETTINGS[0])
        for r, ld in zip(mine, v["empirical"][1:], strict=True):
            table.append(
                {
                    "scenario": name,
                    "seed": r["seed"],
                    "config": r["arm"],
                    "feasible": r["feasible"],
                    "empirical": ld,
                    "straight": v["empirical"][0],
                }
            )
    df = pd.DataFrame(table)
    df["gain"] = df.straight - df.empirical
    summary = df.groupby("config", sort=False)[["gain"]].mean().reset_index()
    df.to_csv(plan.out / "training.csv", index=False)
    refined = summary[summary.config != "None"]
    best = {str(c): c for c in plan.grid}[refined.loc[refined.gain.idxmax(), "config"]]
    chosen = {
        "trials": best[0],
        "refine": best[1],
        "sigma0": best[2],
        "mean_gain": {r.config: float(r.gain) for r in summary.itertuples()},
    }
    path.write_text(json.dumps(chosen, indent=1) + "\n")
    return chosen


# --------------------------------------------------------------------------------------------------- report
def t_interval(a: np.ndarray) -> tuple[float, float, float]:
    a = np.asarray(a, dtype=float)
    m = float(a.mean())
    if len(a) < 2:
        return m, math.nan, math.nan
    h = stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a))
    return m, m - h, m + h


def holm(p: list[float]) -> list[float]:
    return stats_holm(np.asarray(p, dtype=float)).tolist()


def markdown(df: pd.DataFrame, index: bool = True, digits: int = 3) -> str:
    """A pipe table of ``df``; numbers with ``digits`` significant digits."""
    d = df.reset_index() if index else df

    def cell(v):
        return f"{v:.{digits}g}" if isinstance(v, (float, np.floating)) else str(v)

    rows = [[str(c) for c in d.columns]] + [[cell(v) for v in r] for r in d.itertuples(index=False)]
    return "\n".join(
        ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
        + ["| " + " | ".join(r) + " |" for r in rows[1:]]
    )


def gains(vals: list[dict], filt: str, tracking: bool) -> pd.DataFrame:
    """Per instance, arm and seed: the empirical ``ln det`` and the gain over the straight guess."""
    rows = []
    for v in vals:
        if v["filter"] != filt or v["tracking"] != tracking:
            continue
        emp = np.array(v["empirical"])
        for t, ld in zip(v["trajectories"], emp, strict=True):
            rows.append(
                {"scenario": v["scenario"], "arm": t["arm"], "seed": t["seed"], "empirical": ld, "gain": emp[0] - ld}
            )
    return pd.DataFrame(rows)


def arm_gain_interval(v: dict, arm: str, against: str | None = None) -> tuple[float, float, float]:
    """Seed-mean gain of ``arm`` over the straight guess (or over ``against``) in one validation, with its
    bootstrap interval over the trials (the seeds held fixed)."""
    arms, emp = np.array([t["arm"] for t in v["trajectories"]]), np.array(v["empirical"])
    ref = against or "straight"
    g = emp[arms == ref].mean() - emp[arms == arm].mean()
    gb = np.array(v["boot"][ref]) - np.array(v["boot"][arm])
    lo, hi = np.quantile(gb, [0.025, 0.975])
    return float(g), float(lo), float(hi)


def criteria_table(runs: list[dict], vals: list[dict], chosen: dict) -> pd.DataFrame:
    """Per instance, Spearman between each criterion's value and the empirical (UKF, open-loop) ``ln det``
    over the instance's validated trajectories."""
    rows = []
    for v in vals:
        if (v["filter"], v["tracking"]) != SETTINGS[0]:
            continue
        name = v["scenario"]
        sc = gc.get_scenario(name)
        ev = gc.CostEvaluator(sc)
        U = np.array(
            [
                next(r["x"] for r in runs if r["scenario"] == name and r["arm"] == t["arm"] and r["seed"] == t["seed"])
                if t["arm"] != "straight"
                else sc.initial_guess("straight")
                for t in v["trajectories"]
            ]
        )
        crit = {
            "planned ln det P_m": ev.cost_batch(U),
            "perturbed plan": PerturbedObjective(sc, ev)(U),
            "unscented plan": PerturbedObjective(sc, ev, unscented=True)(U),
            f"Monte-Carlo objective ({chosen['trials']} trials)": MonteCarloObjective(
                sc, trials=chosen["trials"], filter=MC_FILTER, seed=0
            )(U),
        }
        for k, c in crit.items():
            rho = stats.spearmanr(c, v["empirical"]).statistic
            rows.append({"scenario": name, "family": family(name), "criterion": k, "spearman": float(rho)})
    return pd.DataFrame(rows)


def linearisation_ratio(sc: gc.Scenario, U: np.ndarray) -> float:
    """The largest ``sigma_perp / rho`` over rangings and pairs: the standard deviation of the bearing between
    two robots under the prior covariance ``P-`` of a ranging, the angle by which the filter's ranging Jacobian
    is off when its estimate is off by one standard deviation."""
    ro = gc.CostEvaluator(sc).rollout(U)
    n = sc.n_robots
    worst = 0.0
    for k, step in enumerate(ro.ranging_steps):
        p = ro.poses[step, :, :2]
        # P-^{-1} = P+^{-1} - H^T R^{-1} H: the prior of this ranging, from its posterior
        info = np.linalg.inv(ro.covariances[k])
        for r in range(n):
            for s in range(n):
                if r != s:
                    h = np.zeros(3 * n)
                    u = (p[s] - p[r]) / np.linalg.norm(p[s] - p[r])
                    h[3 * r : 3 * r + 2], h[3 * s : 3 * s + 2] = -u, u
                    info -= np.outer(h, h) / sc.sigma_range**2
        prior = np.linalg.inv(info)
        for r in range(n):
            for s in range(r + 1, n):
                d = p[s] - p[r]
                rho = np.linalg.norm(d)
                a = np.zeros(3 * n)  # the relative position's component across the line of sight
                perp = np.array([-d[1], d[0]]) / rho
                a[3 * s : 3 * s + 2], a[3 * r : 3 * r + 2] = perp, -perp
                worst = max(worst, math.sqrt(max(a @ prior @ a, 0.0)) / rho)
    return worst


def heading_sensitivity(sc: gc.Scenario, U: np.ndarray) -> float:
    """RMS over robots of ``[C(phi_r + s) - C(phi_r - s)] / 2``, ``s`` the start heading's standard deviation:
    how much ``P_m`` moves when one robot starts one standard deviation off in heading."""
    out = []
    for r in range(sc.n_robots):
        side = []
        for sign in (1.0, -1.0):
            starts = np.array(sc.starts, dtype=float)
            starts[r, 2] += sign * sc.p0_std[2]
            side.append(gc.CostEvaluator(dataclasses.replace(sc, starts=starts)).cost(U))
        out.append(0.5 * (side[0] - side[1]))
    return float(np.sqrt(np.mean(np.square(out))))


def properties(runs: list[dict], primary: pd.DataFrame) -> pd.DataFrame:
    """Per instance: the share of the planned arm's predicted gain that the UKF realises, and candidate
    predictors of it, each the mean over the planned arm's seeds."""
    rows = []
    for name in primary.scenario.unique():
        sc = gc.get_scenario(name)
        ev = gc.CostEvaluator(sc)
        Ug = sc.initial_guess("straight")
        g = primary[(primary.scenario == name)]
        mine = [r for r in runs if r["scenario"] == name and r["arm"] == "planned"]
        props = []
        for r in mine:
            U = np.array(r["x"])
            pos = ev.forward(U[None]).positions[0]
            i, j = np.triu_indices(sc.n_robots, 1)
            predicted = ev.cost(Ug) - ev.cost(U)
            realised = float(g[(g.arm == "planned") & (g.seed == r["seed"])].gain.iloc[0])
            props.append(
                {
                    "share": realised / predicted,
                    "predicted gain": predicted,
                    "curvature term": float(PerturbedObjective(sc, ev)(U[None])[0]) - ev.cost(U),
                    "unscented term": float(PerturbedObjective(sc, ev, unscented=True)(U[None])[0]) - ev.cost(U),
                    "closest range": float(np.linalg.norm(pos[:, i] - pos[:, j], axis=-1).min()),
                    "bearing std / range": linearisation_ratio(sc, U),
                    "heading sensitivity": heading_sensitivity(sc, U),
                }
            )
        rows.append({"scenario": name, "family": family(name), **pd.DataFrame(props).mean().to_dict()})
    return pd.DataFrame(rows)


def plot_gains(inst: pd.DataFrame, path: Path) -> None:
    """Per instance, every arm's seed-mean gain with its trial-bootstrap interval, and the planned promise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = inst[inst.arm == "planned"].sort_values("predicted_gain").scenario.tolist()
    fig, ax = plt.subplots(figsize=(7.5, 0.32 * len(order) + 1.2))
    y = np.arange(len(order))
    for k, arm in enumerate(ARMS):
        d = inst[inst.arm == arm].set_index("scenario").loc[order]
        off = (k - (len(ARMS) - 1) / 2) * 0.12
        err = [(d.gain - d.lo).clip(lower=0), (d.hi - d.gain).clip(lower=0)]  # percentile ends may exclude it
        ax.errorbar(d.gain, y + off, xerr=err, fmt="o", ms=3, lw=0.8, label=arm)
    pred = inst[inst.arm == "planned"].set_index("scenario").loc[order].predicted_gain
    ax.scatter(pred, y, marker="|", s=120, color="k", label="planned, predicted", zorder=3)
    ax.set_yticks(y, order, fontsize=7)
    ax.axvline(0.0, color="grey", lw=0.5)
    ax.set_xlabel("gain over the straight guess, empirical ln det (UKF, open-loop, 1,000 trials) [nats]")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=130)
    plt.close(fig)
    tmp.replace(path)


def fmt_ci(m, lo, hi, digits=2) -> str:
    return f"{m:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"


def merged(parts: list[dict]) -> list[dict]:
    """One validation per instance and setting from its parts (each on the same draws and resampling): the
    straight guess of a later part must match the first's to the bit, and no trial may have broken (else
    the parts' resamplings would differ)."""
    out: dict = {}
    for v in parts:
        key = (v["scenario"], v["filter"], v["tracking"])
        if any(v["broken"]):
            raise RuntimeError(f"{key}: {sum(v['broken'])} broken trials; parts cannot be merged")
        if key not in out:
            out[key] = {
                **v,
                "trajectories": list(v["trajectories"]),
                "empirical": list(v["empirical"]),
                "broken": list(v["broken"]),
                "boot": dict(v["boot"]),
            }
            continue
        first = out[key]
        if v["empirical"][0] != first["empirical"][0] or v["boot"]["straight"] != first["boot"]["straight"]:
            raise RuntimeError(f"{key}: a part's straight guess differs from the first's: not the same draws")
        first["trajectories"] += v["trajectories"][1:]
        first["empirical"] += v["empirical"][1:]
        first["broken"] += v["broken"][1:]
        first["boot"].update({a: b for a, b in v["boot"].items() if a != "straight"})
    return list(out.values())


def report(plan: Plan, chosen: dict) -> str:
    runs, vals = read_jsonl(plan.out / "runs.jsonl"), merged(read_jsonl(plan.out / "validation.jsonl"))
    out = plan.out
    lines = [
        "# Plans that survive the noise",
        "",
        f"`python experiments/robust.py`: {len(plan.test)} test instances, {plan.seeds} seeds, "
        f"{len(runs)} runs, {plan.trials} validation trials per trajectory. The design is in the script's "
        "docstring; the hybrid's settings were chosen on the training instances "
        f"({', '.join(plan.train)}; `training.csv`): {chosen['trials']} trials per Monte-Carlo evaluation "
        f"({MC_FILTER.upper()}), {chosen['refine']} refinement evaluations of {plan.budget:,} "
        f"(plan_share {1 - chosen['refine'] / plan.budget:g}), sigma0 {chosen['sigma0']:g}.",
        "",
    ]
    rdf = pd.DataFrame(runs)
    lines += [
        f"Feasible: {int(rdf.feasible.sum())} of {len(rdf)} runs (repair mode; per constraint, to its "
        "tolerance). Median wall time per run (s), and evaluations of the Monte-Carlo objective:",
        "",
    ]
    wt = rdf.groupby("arm", sort=False).agg(wall_time=("wall_time", "median"), mc_nfev=("mc_nfev", "median"))
    lines += [markdown(wt), ""]

    # --- over instances, every setting
    summary_rows = []
    for filt, tracking in SETTINGS:
        g = gains(vals, filt, tracking)
        if g.empty:
            continue
        per = g.groupby(["scenario", "arm"]).gain.mean().unstack()
        ps = []
        arms = ARMS + tuple(a for a in FIRST_PASS if a in per.columns)
        for arm in arms:
            d = per[arm] - per["planned"]
            m, lo, hi = t_interval(d)
            p = 1.0 if arm == "planned" or np.allclose(d, 0) else float(stats.wilcoxon(d).pvalue)
            ps.append(p)
            med_lo, med_hi = percentile_interval(bootstrap_medians(d.to_numpy(), np.random.default_rng(0)))
            summary_rows.append(
                {
                    "filter": filt,
                    "tracking": tracking,
                    "seeds": "all" if (filt, tracking) == SETTINGS[0] else "0",
                    "arm": arm,
                    "mean_gain": float(per[arm].mean()),
                    "median_gain": float(per[arm].median()),
                    "diff_vs_planned": m,
                    "lo": lo,
                    "hi": hi,
                    "median_diff": float(d.median()),
                    "median_lo": med_lo,
                    "median_hi": med_hi,
                    "wilcoxon_p": p,
                    "better_on": int((d > 0).sum()),
                    "instances": len(d),
                }
            )
        for row, q in zip(summary_rows[-len(arms) :], [math.nan, *holm(ps[1:])], strict=True):
            row["holm_p"] = q
    summ = pd.DataFrame(summary_rows)
    summ.to_csv(out / "summary.csv", index=False)
    lines += [
        "## Over all instances",
        "",
        "Gain: empirical `ln det` of the straight guess minus the trajectory's (nats; higher is better), "
        "mean and median over instances of the seed mean. Difference to `planned`: mean over instances "
        "with its 95% t interval, median with its bootstrap interval over the instances (one "
        "instance, line-test-3, moves the mean by nats); Wilcoxon signed-rank p over instances, "
        "Holm-corrected over the other arms.",
        "",
    ]
    for (filt, tracking), s in summ.groupby(["filter", "tracking"], sort=False):
        lines += [
            f"**{filt.upper()}, {'tracking' if tracking else 'open-loop'}** (seeds: {s.seeds.iloc[0]})",
            "",
            "| arm | mean gain | median gain | vs planned: mean [95% t] | median [95% bootstrap] | better on "
            "| Wilcoxon p | Holm p |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in s.itertuples():
            lines.append(
                f"| {r.arm} | {r.mean_gain:.3f} | {r.median_gain:.3f} | "
                f"{fmt_ci(r.diff_vs_planned, r.lo, r.hi)} | {fmt_ci(r.median_diff, r.median_lo, r.median_hi)}"
                f" | {r.better_on}/{r.instances} | {r.wilcoxon_p:.3g} | {r.holm_p:.3g} |"
            )
        lines.append("")

    # --- per instance, primary setting, with trial-bootstrap intervals
    prim = [v for v in vals if (v["filter"], v["tracking"]) == SETTINGS[0]]
    inst_rows = []
    for v in prim:
        sc = gc.get_scenario(v["scenario"])
        ev = gc.CostEvaluator(sc)
        for arm in ARMS:
            g, lo, hi = arm_gain_interval(v, arm)
            xs = [np.array(r["x"]) for r in runs if r["scenario"] == v["scenario"] and r["arm"] == arm]
            pred = ev.cost(sc.initial_guess("straight")) - float(np.mean(ev.cost_batch(np.array(xs))))
            inst_rows.append(
                {"scenario": v["scenario"], "arm": arm, "gain": g, "lo": lo, "hi": hi, "predicted_gain": pred}
            )
    inst = pd.DataFrame(inst_rows)
    inst.to_csv(out / "instances.csv", index=False)
    plot_gains(inst, out / "gains.png")
    wide = inst.pivot(index="scenario", columns="arm", values="gain")[list(ARMS)]
    wide.insert(0, "planned, predicted", inst[inst.arm == "planned"].set_index("scenario").predicted_gain)
    lines += [
        "## Per instance (UKF, open-loop)",
        "",
        "Seed-mean gain over the straight guess (nats); `planned, predicted` is what `ln det P_m` promised "
        "for the planned arm. Intervals over the trials are in `instances.csv` and `gains.png`.",
        "",
        markdown(wide),
        "",
    ]

    fail = [v for v in prim if v["scenario"] in FAILING]
    if fail:
        lines += [
            "## The three instances where the plan failed in the held-out study",
            "",
            "Seed-mean gain over the straight guess with its 95% bootstrap interval over the 1,000 trials, "
            "and the best arm's difference to `planned` with its interval.",
            "",
            "| instance | planned | best arm | its gain | best - planned |",
            "|---|---:|---|---:|---:|",
        ]
        for v in fail:
            best = max(ARMS, key=lambda a: arm_gain_interval(v, a)[0])
            lines.append(
                f"| {v['scenario']} | {fmt_ci(*arm_gain_interval(v, 'planned'))} | {best} | "
                f"{fmt_ci(*arm_gain_interval(v, best))} | {fmt_ci(*arm_gain_interval(v, best, 'planned'))} |"
            )
        lines.append("")

    crit = criteria_table(runs, vals, chosen)
    crit.to_csv(out / "criteria.csv", index=False)
    fam = crit.groupby(["family", "criterion"]).spearman.mean().unstack()
    fam.loc["all instances"] = crit.groupby("criterion").spearman.mean()
    lines += [
        "## Which criterion predicts the filter",
        "",
        "Spearman's rank correlation between a criterion and the empirical `ln det` (UKF, open-loop) over "
        "each instance's validated trajectories (the straight guess and every run), averaged over the "
        "family's instances (`criteria.csv` per instance). Wilcoxon over instances, each criterion against "
        "the planned cost:",
        "",
        markdown(fam, digits=2),
        "",
    ]
    piv = crit.pivot(index="scenario", columns="criterion", values="spearman")
    for k in piv.columns:
        if k != "planned ln det P_m":
            d = piv[k] - piv["planned ln det P_m"]
            lines.append(f"- {k}: mean difference {d.mean():+.3f}, Wilcoxon p = {stats.wilcoxon(d).pvalue:.3g}")
    lines.append("")

    g0 = gains(vals, *SETTINGS[0])
    props = properties(runs, g0)
    props.to_csv(out / "properties.csv", index=False)
    names = [c for c in props.columns if c not in ("scenario", "family", "share")]
    ps = [stats.spearmanr(props[c], props.share) for c in names]
    q = holm([float(p.pvalue) for p in ps])
    lines += [
        "## What predicts where the plan fails",
        "",
        "Per instance, the share of the planned arm's predicted gain that the UKF realises (seed means), "
        "against candidate properties of the planned trajectories. Spearman over the instances, p Holm-"
        "corrected over the properties:",
        "",
        "| property | Spearman with the share | p | Holm p |",
        "|---|---:|---:|---:|",
    ]
    for c, p, qq in zip(names, ps, q, strict=True):
        lines.append(f"| {c} | {p.statistic:+.2f} | {p.pvalue:.3g} | {qq:.3g} |")
    lines += ["", markdown(props.sort_values("share"), index=False), ""]
    text = "\n".join(lines)
    tmp = out / "report.md.tmp"
    tmp.write_text(text)
    tmp.replace(out / "report.md")
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a small rehearsal into /tmp/robust-quick")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args(argv)
    out = args.out or (Path("/tmp/robust-quick") if args.quick else ROOT / "results" / "robust")
    out.mkdir(parents=True, exist_ok=True)
    plan = (quick_plan if args.quick else full_plan)(out, args.n_jobs)
    t0 = time.perf_counter()
    chosen = train(plan)
    print(f"training: {chosen} ({time.perf_counter() - t0:.0f} s)", flush=True)
    if not args.report_only:
        runs_path = out / "runs.jsonl"
        have: dict = {}
        for r in read_jsonl(runs_path):
            have.setdefault((r["scenario"], r["seed"]), set()).add(r["arm"])
        todo = [
            (n, s, tuple(a for a in ARMS if a not in have.get((n, s), ())))
            for s in range(plan.seeds)
            for n in plan.test
        ]
        par = joblib.Parallel(n_jobs=plan.n_jobs, return_as="generator_unordered")
        hybrids = {(r["scenario"], r["seed"]): r for r in read_jsonl(runs_path) if r["arm"] == "plan-then-refine"}
        cells = (joblib.delayed(run_cell)(n, s, plan, chosen, only, hybrids.get((n, s))) for n, s, only in todo if only)
        for rows in par(cells):
            append_jsonl(runs_path, rows)
            print(f"{rows[0]['scenario']} seed {rows[0]['seed']} ({time.perf_counter() - t0:.0f} s)", flush=True)
        runs = read_jsonl(runs_path)
        val_path = out / "validation.jsonl"
        seen: dict = {}
        for v in read_jsonl(val_path):
            key = (v["scenario"], v["filter"], v["tracking"])
            seen.setdefault(key, set()).update(t["arm"] for t in v["trajectories"])
        jobs = []
        for s in SETTINGS:
            for i, n in enumerate(plan.test):
                # a part: the straight guess again, and the arms not validated yet
                fresh = [r for r in runs if r["arm"] not in seen.get((n, *s), set())]
                part = trajectories_of(n, fresh, s == SETTINGS[0])
                if (n, *s) not in seen or len(part) > 1:
                    jobs.append((n, i, part, plan, s))
        for v in par(joblib.delayed(validate_instance)(*j) for j in jobs):
            append_jsonl(val_path, [v])
            print(
                f"validated {v['scenario']} {v['filter']} tracking={v['tracking']} ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    print(report(plan, chosen))
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
