"""Plans that keep their promise: replanning the rest of the plan from the filter's estimate at every ranging.

    python experiments/replan.py            # train (if not done), validate, report: about 25 min on 2 cores
    python experiments/replan.py --quick    # a 2-minute rehearsal of every step, into /tmp/replan-quick

Writes ``results/replan/``: ``training.csv`` and ``training.json`` (the replanning method and budget, chosen on
training instances), ``validation.jsonl`` (one record per instance and filter) and ``report.md`` with its tables
as CSV. Every step is resumable: a rerun skips what its files already hold.

Design (fixed before any test instance was run):

- **Instances and plans.** The 22 instances of ``results/robust`` (test instances 0-3 of the five families and
  the two paper cases) and that study's plans, read from its ``runs.jsonl``: the ``planned`` arm (CMA-ES on
  ``ln det P_m``, 20,000 evaluations, repair) and the ``unscented`` arm (the unscented plan), five seeds each.
  Nothing is optimised again open loop.
- **Arms.** ``straight`` (the straight guess), ``planned`` and ``unscented`` driven open loop;
  ``replanned``: the planned arm's plan driven with receding-horizon replanning (:func:`globalcoop.replan`:
  after every ranging the remaining segments are re-optimised from the filter's estimate and covariance on
  ``ln det P_m`` of the remaining horizon, warm-started from the plan, the new inputs adopted only if strictly
  feasible for the estimate; with one segment left it is solved again onto the goals); and
  ``replanned-unscented``: the same from the unscented plan (UKF only).
- **Replanning settings** (method and budget a ranging) chosen on the training instances (``<family>-train-0``,
  plans by CMA-ES at 20,000 evaluations, 100 UKF trials on draws of their own): the lowest mean realised
  ``ln det`` over the five instances, a cheaper setting preferred within 0.02 nats.
- **Validation.** The first :data:`TRIALS` of ``results/robust``'s 1,000 validation draws per instance (the
  same truths, so every arm is paired trial by trial with every other and with that study), for the UKF (the
  primary endpoint) and the EKF; every trajectory of every seed. The UKF open-loop figures on all 1,000 draws
  are checked against ``results/robust/validation.jsonl`` to the bit.
- **Statistics.** Gain: empirical ``ln det`` of the straight guess minus the arm's, per seed on the trials
  finite for every trajectory of the instance, then the seed mean. Per instance, the replanned arm against the
  best open-loop arm there (the larger seed-mean gain of ``planned`` and ``unscented``): the difference, its
  95% bootstrap interval over the trials (one resampling for all trajectories), and the Wilcoxon signed-rank
  p over the five seeds, Holm-corrected over the instances. Over instances: the median difference with its
  bootstrap interval over instances and the Wilcoxon p over instances, Holm-corrected over the comparisons.
  On the four instances where open-loop plans keep least of what they promise (crossing-test-1,
  rendezvous-test-0, -1 and -3), the share of the predicted gain (``C(straight) - C(plan)``) each arm keeps.
  In truth: the share of trials whose robots came closer than ``rho_min`` at a ranging, and the goal miss.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from scipy import stats

import globalcoop as gc
from globalcoop.report.stats import bootstrap_medians, holm, percentile_interval
from globalcoop.robots.montecarlo import Noise, empirical_logdet, simulate
from globalcoop.robots.testbed import families, instance_name

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the study reads and extends results/robust's files
from robust import CMAES, append_jsonl, read_jsonl  # (CMAES: the CMA-ES that made the committed results)

ROOT = Path(__file__).resolve().parents[1]
ROBUST = ROOT / "results" / "robust"
ENTROPY = 2027  # results/robust's: its validation draws are SeedSequence(ENTROPY + 1, spawn_key=(index,))
ROBUST_TRIALS = 1000
TRIALS = 200
SEEDS = 5
BOOTSTRAP = 1000
FILTERS = ("ukf", "ekf")
OPEN = ("straight", "planned", "unscented")
#: the open-loop plan each replanned arm starts from
SOURCE = {"replanned": "planned", "replanned-unscented": "unscented"}
FAILING = ("crossing-test-1", "rendezvous-test-0", "rendezvous-test-1", "rendezvous-test-3")
#: (method, budget a ranging) tried on the training instances
GRID = (("slsqp", 40), ("slsqp", 100), ("slsqp", 200), (CMAES, 100))
TRAIN_TRIALS = 100
TRAIN_BUDGET = 20_000


@dataclass(frozen=True)
class Plan:
    test: list[str]
    train: list[str]
    seeds: int
    trials: int
    train_trials: int
    train_budget: int
    grid: tuple
    out: Path
    n_jobs: int


def full_plan(out: Path, n_jobs: int) -> Plan:
    fams = families()
    test = [instance_name(f, "test", i) for f in fams for i in range(4)] + ["case1", "case2"]
    train = [instance_name(f, "train", 0) for f in fams]
    return Plan(test, train, SEEDS, TRIALS, TRAIN_TRIALS, TRAIN_BUDGET, GRID, out, n_jobs)


def quick_plan(out: Path, n_jobs: int) -> Plan:
    return Plan(["case1", "translate-test-0"], ["translate-train-0"], 2, 30, 20, 2000, GRID[:2], out, n_jobs)


def robust_noise(sc: gc.Scenario, index: int, trials: int) -> Noise:
    """The first ``trials`` of results/robust's validation draws of instance ``index``: the same truths."""
    full = Noise.draw(sc, ROBUST_TRIALS, np.random.default_rng(np.random.SeedSequence(ENTROPY + 1, spawn_key=(index,))))
    return Noise(full.start[:trials], full.odometry[:trials], full.ranges[:trials])


def in_truth(sc: gc.Scenario, sim) -> tuple[np.ndarray, np.ndarray]:
    """Per trajectory: the share of trials closer than ``rho_min`` at a ranging, and the median goal miss [m]."""
    n = sc.n_robots
    truth = (sim.estimates + sim.errors).reshape(*sim.errors.shape[:2], n, 3)
    miss = np.linalg.norm(truth[..., :2] - sc.goals, axis=-1).max(axis=-1)  # (N, T): the worst robot
    close = sim.separation < sc.rho_min - gc.optimize.INEQ_TOL
    return close.mean(axis=1), np.nanmedian(miss, axis=1)


# ----------------------------------------------------------------------------------------------- training
def train(plan: Plan) -> dict:
    """Choose the replanning method and budget on the training instances (lowest mean realised ln det)."""
    path = plan.out / "training.json"
    if path.exists():
        return json.loads(path.read_text())
    rows = []
    for i, name in enumerate(plan.train):
        sc = gc.get_scenario(name)
        res = gc.minimize(sc, CMAES, budget=plan.train_budget, seed=np.random.SeedSequence(ENTROPY + 4, spawn_key=(i,)))
        U = np.asarray(res.x)[None]
        noise = Noise.draw(
            sc, plan.train_trials, np.random.default_rng(np.random.SeedSequence(ENTROPY + 5, spawn_key=(i,)))
        )
        jobs = [(sc, U, noise, None)] + [(sc, U, noise, gc.Replanner(method=m, budget=b)) for m, b in plan.grid]
        for (m, b), (ld, secs) in zip(
            [("open-loop", 0), *plan.grid],
            joblib.Parallel(n_jobs=plan.n_jobs)(joblib.delayed(_train_one)(*j) for j in jobs),
            strict=True,
        ):
            rows.append({"instance": name, "method": m, "budget": b, "empirical": ld, "seconds_per_trial": secs})
            print(f"train {name} {m} {b}: {ld:.3f} ({secs * 1e3:.0f} ms a trial)", flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(plan.out / "training.csv", index=False)
    mean = (
        df[df.method != "open-loop"]
        .groupby(["method", "budget"], sort=False)
        .agg(empirical=("empirical", "mean"), seconds=("seconds_per_trial", "mean"))
        .reset_index()
    )
    best = mean.empirical.min()
    pick = mean[mean.empirical <= best + 0.02].sort_values("seconds").iloc[0]
    chosen = {
        "method": str(pick.method),
        "budget": int(pick.budget),
        "rule": "lowest mean realised ln det over the training instances; the cheapest within 0.02 nats",
        "means": mean.to_dict(orient="records"),
    }
    path.write_text(json.dumps(chosen, indent=1) + "\n")
    return chosen


def _train_one(sc, U, noise, replanner) -> tuple[float, float]:
    t0 = time.perf_counter()
    with np.errstate(all="ignore"):
        sim = simulate(sc, U, noise, filter="ukf", replan=replanner)
    e = sim.errors[0][np.isfinite(sim.errors[0]).all(axis=1)]
    return float(empirical_logdet(e)), (time.perf_counter() - t0) / noise.trials


# --------------------------------------------------------------------------------------------- validation
def plans_of(name: str, runs: list[dict], seeds: int) -> dict[str, np.ndarray]:
    sc = gc.get_scenario(name)
    out = {"straight": sc.initial_guess("straight")[None]}
    for arm in ("planned", "unscented"):
        xs = {r["seed"]: r["x"] for r in runs if r["scenario"] == name and r["arm"] == arm and r["seed"] < seeds}
        out[arm] = np.array([xs[s] for s in range(seeds)])
    return out


def validate_instance(name: str, index: int, filt: str, plans: dict, plan: Plan, chosen: dict) -> dict:
    """Every arm of one instance on one set of draws with one filter: the record of ``validation.jsonl``."""
    sc = gc.get_scenario(name)
    noise = robust_noise(sc, index, plan.trials)
    arms: list[tuple[str, int, np.ndarray, float, dict]] = []  # (arm, seed, errors (T, d), seconds, statuses)
    truths = {}
    with np.errstate(all="ignore"):
        U = np.vstack([plans[a] for a in OPEN])
        sim = simulate(sc, U, noise, filter=filt)
        close, miss = in_truth(sc, sim)
        labels = [(a, s) for a in OPEN for s in range(len(plans[a]))]
        for k, (a, s) in enumerate(labels):
            arms.append((a, s if a != "straight" else -1, sim.errors[k], 0.0, {}))
            truths[(a, s if a != "straight" else -1)] = (float(close[k]), float(miss[k]))
        sources = ("planned", "unscented") if filt == "ukf" else ("planned",)
        for src in sources:
            arm = next(a for a, b in SOURCE.items() if b == src)
            for s, Us in enumerate(plans[src]):
                rp = gc.Replanner(method=chosen["method"], budget=chosen["budget"], seed=s)
                t0 = time.perf_counter()
                sim = simulate(sc, Us[None], noise, filter=filt, replan=rp)
                secs = (time.perf_counter() - t0) / plan.trials
                c, m = in_truth(sc, sim)
                statuses = Counter(r.status.split(" (")[0] for r in rp.log)
                arms.append((arm, s, sim.errors[0], secs, dict(statuses)))
                truths[(arm, s)] = (float(c[0]), float(m[0]))
    E = np.stack([a[2] for a in arms])  # (N, T, d)
    finite = np.isfinite(E).all(axis=(0, 2))  # a trial broken for one trajectory is dropped for all: paired
    E = E[:, finite]
    ld = empirical_logdet(E)
    rng = np.random.default_rng(np.random.SeedSequence(ENTROPY + 6, spawn_key=(index, FILTERS.index(filt))))
    idx = rng.integers(0, E.shape[1], (BOOTSTRAP, E.shape[1]))
    boot = np.stack([empirical_logdet(E[:, b]) for b in idx], axis=1)  # (N, B)
    names = np.array([a[0] for a in arms])
    ev = gc.CostEvaluator(sc)
    return {
        "scenario": name,
        "index": index,
        "filter": filt,
        "trials": int(plan.trials),
        "finite_trials": int(finite.sum()),
        "replanning": {"method": chosen["method"], "budget": chosen["budget"]},
        "trajectories": [
            {
                "arm": a,
                "seed": s,
                "empirical": float(ld[k]),
                "predicted": float(ev.cost(plans[SOURCE.get(a, a)][max(s, 0)])),
                "below_rho_min": truths[(a, s)][0],
                "goal_miss": truths[(a, s)][1],
                "seconds_per_trial": secs,
                "statuses": st,
            }
            for k, (a, s, _, secs, st) in enumerate(arms)
        ],
        "boot": {a: np.round(boot[names == a].mean(axis=0), 4).tolist() for a in dict.fromkeys(names)},
    }


def check_robust(plan: Plan, runs: list[dict]) -> str:
    """The UKF open-loop figures on all 1,000 draws against results/robust's: the same to the bit?"""
    robust: dict[str, dict] = {}  # every part of an instance's UKF open-loop validation (each on the same draws)
    for v in read_jsonl(ROBUST / "validation.jsonl"):
        if v["filter"] == "ukf" and not v["tracking"]:
            part = {(t["arm"], t["seed"]): e for t, e in zip(v["trajectories"], v["empirical"], strict=True)}
            robust.setdefault(v["scenario"], {}).update(part)
    worst, count = 0.0, 0
    for i, name in enumerate(plan.test):
        want = robust.get(name, {})
        sc = gc.get_scenario(name)
        plans = plans_of(name, runs, plan.seeds)
        keys = [("straight", -1)] + [(a, s) for a in ("planned", "unscented") for s in range(plan.seeds)]
        U = np.vstack([plans["straight"], plans["planned"], plans["unscented"]])
        with np.errstate(all="ignore"):
            sim = simulate(sc, U, robust_noise(sc, i, ROBUST_TRIALS), filter="ukf")
        got = empirical_logdet(sim.errors)
        for k, key in enumerate(keys):
            if key in want:
                worst, count = max(worst, abs(float(got[k]) - want[key])), count + 1
    return (
        f"{count} open-loop UKF figures recomputed on results/robust's 1,000 draws; largest difference {worst:.3g} nats"
    )


# ------------------------------------------------------------------------------------------------- report
def markdown(df: pd.DataFrame, digits: int = 3) -> str:
    def cell(v):
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.{digits}f}"
        return str(v)

    rows = [[str(c) for c in df.columns]] + [[cell(v) for v in r] for r in df.itertuples(index=False)]
    head = "| " + " | ".join(rows[0]) + " |\n|" + "|".join("---" for _ in rows[0]) + "|\n"
    return head + "".join("| " + " | ".join(r) + " |\n" for r in rows[1:])


def tables(vals: list[dict]) -> dict[str, pd.DataFrame]:
    """Per instance and filter, per arm: seed-mean gains, intervals, shares kept, truth's constraints, compute."""
    per, cmp_rows, fail_rows, truth_rows = [], [], [], []
    for v in vals:
        t = pd.DataFrame(v["trajectories"])
        straight = t[t.arm == "straight"].iloc[0]
        t = t[t.arm != "straight"].copy()
        t["gain"] = straight.empirical - t.empirical
        t["predicted_gain"] = straight.predicted - t.predicted
        g = t.groupby("arm", sort=False)
        mean = g.gain.mean()
        for arm, row in g.agg(
            gain=("gain", "mean"),
            predicted_gain=("predicted_gain", "mean"),
            below=("below_rho_min", "mean"),
            miss=("goal_miss", "median"),
            ms=("seconds_per_trial", "mean"),
        ).iterrows():
            per.append({"scenario": v["scenario"], "filter": v["filter"], "arm": arm, **row.to_dict()})
        best = "planned" if mean["planned"] >= mean["unscented"] else "unscented"
        boot = {a: np.asarray(b) for a, b in v["boot"].items()}
        for arm, base, against in (
            ("replanned", best, "best open-loop"),
            ("replanned", "planned", "planned"),
            ("replanned", "unscented", "unscented"),
            ("replanned-unscented", "unscented", "unscented"),
            ("replanned-unscented", best, "best open-loop"),
        ):
            if arm not in mean:
                continue
            d = float(mean[arm] - mean[base])
            lo, hi = percentile_interval(boot[base] - boot[arm])  # a gain's difference is ln det(base) - ln det(arm)
            a_g = t[t.arm == arm].sort_values("seed").gain.to_numpy()
            b_g = t[t.arm == base].sort_values("seed").gain.to_numpy()
            p = float(stats.wilcoxon(a_g - b_g).pvalue) if np.any(a_g != b_g) else 1.0
            cmp_rows.append(
                {
                    "scenario": v["scenario"],
                    "filter": v["filter"],
                    "arm": arm,
                    "against": against,
                    "base_arm": base,
                    "difference": d,
                    "lo": lo,
                    "hi": hi,
                    "p_seeds": p,
                }
            )
    per = pd.DataFrame(per)
    cmp = pd.DataFrame(cmp_rows)
    cmp["holm_seeds"] = np.nan
    for _, g in cmp.groupby(["filter", "arm", "against"]):
        cmp.loc[g.index, "holm_seeds"] = holm(g.p_seeds.to_numpy())
    for _, r in per[per.scenario.isin(FAILING)].iterrows():
        fail_rows.append(
            {
                "scenario": r.scenario,
                "filter": r["filter"],
                "arm": r.arm,
                "predicted_gain": r.predicted_gain,
                "realised_gain": r.gain,
                "share_kept": r.gain / r.predicted_gain,
            }
        )
    for (filt, arm), g in per.groupby(["filter", "arm"], sort=False):
        truth_rows.append(
            {
                "filter": filt,
                "arm": arm,
                "trials_below_rho_min": g.below.mean(),
                "median_goal_miss_m": g.miss.median(),
                "ms_per_trial": 1e3 * g.ms.mean(),
            }
        )
    return {"per_arm": per, "comparisons": cmp, "failing": pd.DataFrame(fail_rows), "truth": pd.DataFrame(truth_rows)}


def overall(cmp: pd.DataFrame) -> pd.DataFrame:
    rng = np.random.default_rng(np.random.SeedSequence(ENTROPY + 7))
    rows = []
    for (filt, arm, against), g in cmp.groupby(["filter", "arm", "against"], sort=False):
        d = g.difference.to_numpy()
        lo, hi = percentile_interval(bootstrap_medians(d, rng, 9999))
        p = float(stats.wilcoxon(d).pvalue) if np.any(d != 0) else 1.0
        rows.append(
            {
                "filter": filt,
                "arm": arm,
                "against": against,
                "median": float(np.median(d)),
                "lo": lo,
                "hi": hi,
                "better_on": f"{int((d > 0).sum())}/{len(d)}",
                "wilcoxon_p": p,
            }
        )
    out = pd.DataFrame(rows)
    out["holm_p"] = holm(out.wilcoxon_p.to_numpy())
    return out


def report(plan: Plan, chosen: dict, check: str) -> str:
    vals = read_jsonl(plan.out / "validation.jsonl")
    if not vals:
        return "no validation yet"
    t = tables(vals)
    over = overall(t["comparisons"])
    for k, df in (*t.items(), ("overall", over)):
        df.to_csv(plan.out / f"{k}.csv", index=False)
    train = pd.read_csv(plan.out / "training.csv")
    L = ["# Plans that keep their promise: replanning from the filter's estimate", ""]
    L.append(
        f"`python experiments/replan.py`: {len(plan.test)} test instances, {plan.seeds} seeds of the plans of "
        f"`results/robust`, {plan.trials} trials a trajectory (the first of that study's validation draws: "
        f"the same truths), the UKF and the EKF. The design is in the script's docstring. {check}."
    )
    L += ["", "## Replanning settings, chosen on the training instances", ""]
    L.append(
        f"Chosen: **{chosen['method']}, {chosen['budget']} evaluations a ranging** ({chosen['rule']}). "
        "Realised `ln det` (UKF, lower is better) and seconds a trial, per training instance:"
    )
    L += [
        "",
        markdown(
            train.pivot_table(
                index=["method", "budget"], columns="instance", values="empirical", sort=False
            ).reset_index()
        ),
    ]
    L += ["## Over all instances", ""]
    L.append(
        "Difference of seed-mean gains (nats; positive: replanning localises better), per instance, then "
        "over instances: the median, its 95% bootstrap interval over instances, the instances where "
        "replanning is better, Wilcoxon's signed-rank p over instances and Holm's correction over the rows. "
        "`best open-loop` is, per instance, the open-loop arm with the larger gain there."
    )
    L += ["", markdown(over), ""]
    L += ["## The four instances where open-loop plans keep least", ""]
    L.append("Share of the predicted gain `C(straight) - C(plan)` (seed means) that the realised gain keeps:")
    f = t["failing"].copy()
    L += ["", markdown(f), ""]
    L += ["## In truth: separation and goals, and the compute", ""]
    L.append(
        "Share of trials whose true positions came closer than `rho_min` at a ranging (the plans hold the "
        "separation on the nominal or estimated paths only), the median over instances of the median goal "
        "miss of the worst robot, and the replanning's wall time a trial (one core):"
    )
    L += ["", markdown(t["truth"]), ""]
    L += ["## Per instance", ""]
    L.append(
        "Each replanned arm against the best open-loop arm: the difference of seed-mean gains, its 95% "
        "bootstrap interval over the trials, Wilcoxon's p over the seeds and Holm's over the instances."
    )
    c = t["comparisons"]
    c = c[c.against == "best open-loop"][
        ["scenario", "filter", "arm", "base_arm", "difference", "lo", "hi", "p_seeds", "holm_seeds"]
    ].sort_values(["filter", "arm", "scenario"], ascending=[False, True, True])
    L += ["", markdown(c), ""]
    statuses: Counter = Counter()
    for v in vals:
        for tr in v["trajectories"]:
            statuses.update(tr["statuses"])
    total = sum(statuses.values())
    L.append(
        "What the replannings did (all instances, filters and arms): "
        + ", ".join(f"{k} {n / total:.0%}" for k, n in statuses.most_common())
        + "."
    )
    text = "\n".join(L) + "\n"
    (plan.out / "report.md").write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--n-jobs", type=int, default=2)
    args = ap.parse_args(argv)
    out = args.out or (Path("/tmp/replan-quick") if args.quick else ROOT / "results" / "replan")
    out.mkdir(parents=True, exist_ok=True)
    plan = (quick_plan if args.quick else full_plan)(out, args.n_jobs)
    t0 = time.perf_counter()
    chosen = train(plan)
    print(f"replanning with {chosen['method']}, {chosen['budget']} evaluations ({time.perf_counter() - t0:.0f} s)")
    runs = read_jsonl(ROBUST / "runs.jsonl")
    path = out / "validation.jsonl"
    done = {(v["scenario"], v["filter"]) for v in read_jsonl(path)}
    jobs = [
        (n, i, f, plans_of(n, runs, plan.seeds), plan, chosen)
        for f in FILTERS
        for i, n in enumerate(plan.test)
        if (n, f) not in done
    ]
    jobs.sort(key=lambda j: -gc.get_scenario(j[0]).dim * gc.get_scenario(j[0]).n_segments)  # the longest first
    par = joblib.Parallel(n_jobs=plan.n_jobs, return_as="generator_unordered")
    for v in par(joblib.delayed(validate_instance)(*j) for j in jobs):
        append_jsonl(path, [v])
        print(f"validated {v['scenario']} {v['filter']} ({time.perf_counter() - t0:.0f} s)", flush=True)
    check = check_robust(plan, runs) if not args.quick else "robust check skipped (quick)"
    print(report(plan, chosen, check))
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
