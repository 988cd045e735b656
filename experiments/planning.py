"""Plan for the filter that runs: the planned objective against the Monte-Carlo one, at matched wall time.

The question (Trawny & Barfoot's open one): do trajectories optimised on the
noise-free covariance ``ln det P_m`` localise best when a real filter runs
on them, or does optimising the empirical criterion itself do better?

Procedure, in four resumable stages written to ``--out``:

1. ``tuning.csv``: CMA-ES's initial step for the Monte-Carlo objective,
   chosen on training instances only (:data:`TUNING`; never a paper case
   or a test instance). Each ``sigma0`` in :data:`SIGMAS` runs ``cmaes`` in
   repair mode on the Monte-Carlo objective for two seeds; its score is the
   median validated gain over the straight guess (EKF, open-loop, 500
   independent trials). The planned arm keeps its own default, tuned the
   same way (``experiments/tune.py``).
2. ``runs.jsonl``: for every problem of :data:`PROBLEMS` and seed, the
   Monte-Carlo arm first (``cmaes``, repair, :data:`MC` settings, the
   run's seed for the draws, ``--budget`` evaluations, each of them
   ``trials`` filter runs), then the planned arm (``cmaes``, repair, its
   defaults) stopped by a callback when it has used the same wall time
   (plus its unstoppable feasibility restoration). Both arms run one
   after the other in the same worker, so they see the same machine load.
   The planned arm's ``nfev`` is therefore set by the clock: rerunning it
   with ``budget = nfev`` reproduces it.
3. ``validation.csv``: every trajectory (the guesses and both arms' results)
   validated with independent draws (one seed per problem, shared by all of
   its trajectories: the comparisons are paired), ``--trials`` trials, for
   every filter, open-loop and with tracking.
4. ``summary.md``: the answer. Per filter and control, the median paired
   difference ``empirical(monte-carlo arm) - empirical(planned arm)`` over
   all problems and seeds, with a bootstrap 95% interval over the pairs and
   the Wilcoxon signed-rank p; then the same per problem, and the planned
   and in-sample figures beside the validated ones.

Usage::

    python experiments/planning.py --out results/planning --n-jobs 2
    python experiments/planning.py --out /tmp/planning-smoke --quick   # a minute: one problem, tiny budgets
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from scipy import stats
from threadpoolctl import threadpool_limits

import globalcoop as gc
from globalcoop._io import atomic_write
from globalcoop.report import GAPS, bootstrap_medians, percentile_interval
from globalcoop.robots.montecarlo import FILTERS, validation_row

#: The CMA-ES that made the committed results: ``cmaes`` on the unit cube, as it was before it moved to the box.
CMAES = "cmaes-cube"

#: (scenario, guess) pairs planned: the paper cases (case2 from both of the paper's guesses) and held-out instances.
PROBLEMS = (
    ("case1", "straight"),
    ("case2", "drive-then-range"),
    ("case2", "triangle-detour"),
    ("translate-test-1", "straight"),
    ("line-test-1", "straight"),
    ("disperse-test-2", "straight"),
)
#: Training instances for the Monte-Carlo arm's sigma0 (three robots, as the problems have).
TUNING = ("translate-train-2", "rendezvous-train-2")
SIGMAS = (0.005, 0.01, 0.02, 0.055)
#: The Monte-Carlo objective planned on: the paper's filter and open-loop inputs, 64 draws an evaluation.
MC = {"trials": 64, "filter": "ekf", "tracking": False}
#: Root of the validation seeds (independent of every planning seed).
VALIDATION_SEED = 20261215


def _mc_run(name: str, guess: str, seed: int, budget: int, sigma0: float, trials: int) -> dict:
    sc = gc.get_scenario(name)
    prob = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", seed=seed, **(MC | {"trials": trials}))
    r = gc.minimize(prob, CMAES, budget=budget, seed=seed, x0=prob.initial_guess(guess), options={"sigma0": sigma0})
    return {
        "scenario": name,
        "guess": guess,
        "arm": "monte-carlo",
        "seed": seed,
        "budget": budget,
        "options": {"sigma0": sigma0},
        "objective_options": MC | {"trials": trials, "seed": seed},
        "fun": r.fun,
        "planned_cost": gc.CostEvaluator(sc).cost(r.x),
        "feasible": r.feasible,
        "nfev": r.nfev,
        "simulations": prob.simulations,
        "wall_time": r.wall_time,
        "x": [float(v) for v in r.x],
        "message": r.message,
    }


def _planned_run(name: str, guess: str, seed: int, seconds: float) -> dict:
    sc = gc.get_scenario(name)
    prob = gc.TrajectoryProblem(sc, "repair")
    t0 = time.perf_counter()
    r = gc.minimize(
        prob,
        CMAES,
        budget=10**7,
        seed=seed,
        x0=prob.initial_guess(guess),
        callback=lambda info: time.perf_counter() - t0 >= seconds,
    )
    return {
        "scenario": name,
        "guess": guess,
        "arm": "planned",
        "seed": seed,
        "budget": None,
        "options": {},
        "objective_options": None,
        "fun": r.fun,
        "planned_cost": r.fun,
        "feasible": r.feasible,
        "nfev": r.nfev,
        "simulations": 0,
        "wall_time": r.wall_time,
        "x": [float(v) for v in r.x],
        "message": r.message,
        "matched_seconds": seconds,
    }


def _pair(name: str, guess: str, seed: int, budget: int, sigma0: float, trials: int) -> list[dict]:
    with threadpool_limits(1):
        mc = _mc_run(name, guess, seed, budget, sigma0, trials)
        return [mc, _planned_run(name, guess, seed, mc["wall_time"])]


def _tune_one(name: str, sigma0: float, seed: int, budget: int, trials: int, val_trials: int) -> dict:
    sc = gc.get_scenario(name)
    with threadpool_limits(1):
        rec = _mc_run(name, "straight", seed, budget, sigma0, trials)
        guess = gc.validate(sc, sc.initial_guess("straight"), trials=val_trials, seed=VALIDATION_SEED + 1)
        found = gc.validate(sc, np.array(rec["x"]), trials=val_trials, seed=VALIDATION_SEED + 1)
    return {"instance": name, "sigma0": sigma0, "seed": seed, "gain": guess.empirical_logdet - found.empirical_logdet}


def _validate_one(name: str, label: str, U: np.ndarray, seed: int, trials: int) -> list[dict]:
    sc = gc.get_scenario(name)
    rows = []
    with threadpool_limits(1):
        for f in FILTERS:
            for tracking in (False, True):
                v = gc.validate(sc, U, trials=trials, seed=seed, filter=f, tracking=tracking)
                rows.append({"scenario": name, "trajectory": label} | validation_row(v))
    return rows


def _read_jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def summarise(runs: pd.DataFrame, val: pd.DataFrame, tuning: pd.DataFrame, sigma0: float, args, trials: int) -> str:
    rng = np.random.default_rng(0)
    val = val.copy()
    val["key"] = val["trajectory"]
    runs = runs.copy()
    runs["problem"] = runs["scenario"] + " / " + runs["guess"]
    out = [
        "# Planning for the filter that runs: planned against Monte-Carlo objective",
        "",
        f"Generated by `python experiments/planning.py --out {args.out} --n-jobs {args.n_jobs}` "
        f"({len(runs) // 2} matched pairs: {runs.seed.nunique()} seeds x {runs.problem.nunique()} problems; "
        f"Monte-Carlo arm: `cmaes`, repair, {args.budget} evaluations of {trials} EKF open-loop runs each, "
        f"sigma0 = {sigma0} from the training instances; planned arm: `cmaes`, repair, its defaults, stopped at the "
        f"same wall time). Every trajectory validated on {args.trials} independent trials per filter and control, "
        "the same draws for every trajectory of a problem.",
        "",
        "## The answer",
        "",
        "Median paired difference of the validated empirical ln det, Monte-Carlo arm minus planned arm "
        "(negative: planning on the Monte-Carlo objective localises better), over all problems and seeds; "
        "95% bootstrap interval of the median; two-sided Wilcoxon signed-rank p.",
        "",
        "| filter | control | median difference [95%] | Monte-Carlo arm better in | p (Wilcoxon) |",
        "|---|---|---:|---:|---:|",
    ]
    merged = []
    for (f, c), g in val.groupby(["filter", "control"], sort=True):
        emp = dict(zip(g["key"], g["empirical_logdet"], strict=True))
        rows = []
        for (s, gu, seed), p in runs.groupby(["scenario", "guess", "seed"]):
            arms = {a: f"{a} seed {seed}" for a in p["arm"]}
            d = emp[f"{s}/{gu}/" + arms["monte-carlo"]] - emp[f"{s}/{gu}/" + arms["planned"]]
            rows.append({"scenario": s, "guess": gu, "seed": seed, "filter": f, "control": c, "diff": d})
        merged += rows
        d = np.array([r["diff"] for r in rows])
        lo, hi = percentile_interval(bootstrap_medians(d, rng))
        p = stats.wilcoxon(d).pvalue if np.any(d != 0) else 1.0
        out.append(
            f"| {f} | {c} | {np.median(d):+.2f} [{lo:+.2f}, {hi:+.2f}] | {int((d < 0).sum())} of {len(d)} | {p:.2g} |"
        )
    diffs = pd.DataFrame(merged)
    out += [
        "",
        "## Per problem (EKF and UKF, open-loop and tracking)",
        "",
        "Median over seeds of the paired difference (Monte-Carlo arm minus planned arm), 95% bootstrap interval.",
        "",
        "| problem | filter | control | median difference [95%] | better in |",
        "|---|---|---|---:|---:|",
    ]
    for (s, gu, f, c), g in diffs.groupby(["scenario", "guess", "filter", "control"], sort=False):
        if f == "iekf":
            continue
        d = g["diff"].to_numpy()
        lo, hi = percentile_interval(bootstrap_medians(d, rng))
        out.append(
            f"| {s} / {gu} | {f} | {c} | {np.median(d):+.2f} [{lo:+.2f}, {hi:+.2f}] "
            f"| {int((d < 0).sum())} of {len(d)} |"
        )
    ekf = val[(val["filter"] == "ekf") & (val["control"] == "open-loop")].set_index("key")
    out += [
        "",
        "## What each arm planned, and what the EKF delivered (open-loop)",
        "",
        "Medians over seeds. *planned*: `ln det P_m` of the noise-free EKF; *in-sample*: the Monte-Carlo "
        f"objective on its own {trials} draws (what the Monte-Carlo arm minimised; optimistic); *validated*: the "
        "empirical ln det on independent draws. Evaluations: the planned arm's count at the matched wall time.",
        "",
        "| problem | guess: planned / validated | arm | planned | in-sample | validated | evaluations | seconds |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for (s, gu), p in runs.groupby(["scenario", "guess"], sort=False):
        g0 = ekf.loc[f"{s}/{gu}/guess"]
        for arm, a in p.groupby("arm", sort=False):
            v = [ekf.loc[f"{s}/{gu}/{arm} seed {seed}", "empirical_logdet"] for seed in a["seed"]]
            ins = a["fun"].median() if arm == "monte-carlo" else float("nan")
            out.append(
                f"| {s} / {gu} | {g0.predicted_logdet:.2f} / {g0.empirical_logdet:.2f} | {arm} "
                f"| {a['planned_cost'].median():.2f} | {ins:.2f} | {np.median(v):.2f} | {int(a['nfev'].median())} "
                f"| {a['wall_time'].median():.1f} |"
            )
    out += ["", "## Tuning (training instances only)", "", "| sigma0 | median gain over straight [nats] |"]
    out += ["|---:|---:|"]
    for s0, g in tuning.groupby("sigma0"):
        out.append(f"| {s0:g} | {g['gain'].median():.2f} |")
    feas = runs["feasible"].all()
    out += ["", f"Every planned trajectory strictly feasible: {'yes' if feas else 'NO'}."]
    out += ["", GAPS, ""]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results/planning"))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=800, help="Monte-Carlo arm's evaluations")
    ap.add_argument("--trials", type=int, default=1000, help="validation trials")
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="smoke run: one problem, tiny budgets")
    args = ap.parse_args(argv)
    problems, tuning_set, sigmas, mc_trials, val_trials = PROBLEMS, TUNING, SIGMAS, MC["trials"], 500
    if args.quick:
        problems, tuning_set, sigmas = PROBLEMS[:1], TUNING[:1], SIGMAS[1:3]
        args.seeds, args.budget, args.trials, mc_trials, val_trials = 2, 24, 40, 16, 40
    args.out.mkdir(parents=True, exist_ok=True)
    par = joblib.Parallel(n_jobs=args.n_jobs)
    t0 = time.perf_counter()

    # 1. tuning, on training instances only
    tfile = args.out / "tuning.csv"
    if not tfile.exists():
        cells = [(i, s, seed) for s in sigmas for i in tuning_set for seed in (0, 1)]
        rows = par(joblib.delayed(_tune_one)(i, s, seed, args.budget, mc_trials, val_trials) for i, s, seed in cells)
        atomic_write(tfile, pd.DataFrame(rows).to_csv(index=False))
    tuning = pd.read_csv(tfile)
    sigma0 = float(tuning.groupby("sigma0")["gain"].median().idxmax())
    print(f"tuning: sigma0 = {sigma0} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)

    # 2. matched pairs, appended as they finish (a killed run resumes with the pairs it lacks)
    rfile = args.out / "runs.jsonl"
    done = {(r["scenario"], r["guess"], r["seed"]) for r in _read_jsonl(rfile) if r["arm"] == "planned"}
    todo = [(s, g, seed) for s, g in problems for seed in range(args.seeds) if (s, g, seed) not in done]
    with open(rfile, "a", encoding="utf-8") as fh:
        jobs = (joblib.delayed(_pair)(s, g, seed, args.budget, sigma0, mc_trials) for s, g, seed in todo)
        for pair in joblib.Parallel(n_jobs=args.n_jobs, return_as="generator_unordered")(jobs):
            fh.write("".join(json.dumps(r) + "\n" for r in pair))
            fh.flush()
    runs = pd.DataFrame(_read_jsonl(rfile))
    print(f"runs: {len(runs)} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)

    # 3. validation: the guesses and every result, paired draws per problem
    vfile = args.out / "validation.csv"
    if not vfile.exists():
        cands = []
        for k, (s, g) in enumerate(problems):
            seed = VALIDATION_SEED + 100 + k
            cands.append((s, f"{s}/{g}/guess", gc.get_scenario(s).initial_guess(g), seed))
            for r in runs[(runs.scenario == s) & (runs.guess == g)].itertuples():
                cands.append((s, f"{s}/{g}/{r.arm} seed {r.seed}", np.array(r.x), seed))
        parts = par(joblib.delayed(_validate_one)(s, label, U, seed, args.trials) for s, label, U, seed in cands)
        atomic_write(vfile, pd.DataFrame([row for p in parts for row in p]).to_csv(index=False, float_format="%.17g"))
    val = pd.read_csv(vfile)
    print(f"validation: {len(val)} rows ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)

    # 4. the answer
    atomic_write(args.out / "summary.md", summarise(runs, val, tuning, sigma0, args, mc_trials))
    print(f"wrote {args.out / 'summary.md'} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
