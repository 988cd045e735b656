"""Re-tune the defaults that were tuned, on training instances only (never case1, case2 or test instances).

What is tuned, and nothing else (every other option keeps its library's
default or a stated, untuned choice, as each options docstring says):

- ``--method cmaes`` (default): CMA-ES's initial step ``sigma0``, the
  default of ``cmaes`` and of ``cmaes+slsqp``;
- ``--method mbh``: the hop size ``step`` of ``mbh``, on a grid.

The procedure: optuna's TPE sampler (seeded) proposes ``sigma0`` on a log
scale in [0.01, 0.5]; each proposal runs ``cmaes`` in repair mode on the
first training instance of every family (``<family>-train-0``), for the
given seeds and budget, and scores the mean improvement over the straight
guess in nats. The best proposal, rounded to two significant digits, is the
default. The printed table is the record of the tuning.

For ``mbh`` the procedure is a grid: each ``step`` in {0.01, 0.02, 0.05,
0.1} runs ``mbh`` at 20,000 evaluations on ``<family>-train-1`` of the
translate, crossing and rendezvous families, and scores the mean gap to the
best cost any configuration reached on that instance (lower is better).

Usage (the cmaes part needs the optional extra: pip install "globalcoop[tune]")::

    python experiments/tune.py --trials 14 --budget 5000 --seeds 2 --n-jobs 2
    python experiments/tune.py --method mbh --budget 20000 --seeds 1 --n-jobs 2
"""

from __future__ import annotations

import argparse
import sys
import time

import joblib
import numpy as np

import globalcoop as gc


def _run(name: str, sigma0: float, seed: int, budget: int) -> float:
    from threadpoolctl import threadpool_limits

    sc = gc.get_scenario(name)
    c0 = gc.CostEvaluator(sc).cost(sc.initial_guess("straight"))
    with threadpool_limits(1):
        # on the unit cube, where sigma0 was tuned (cmaes searched it then)
        r = gc.minimize(sc, "cmaes", budget=budget, seed=seed, options={"sigma0": sigma0, "space": "cube"})
    return c0 - r.fun if r.feasible else 0.0


def _mbh(name: str, step: float, seed: int, budget: int) -> tuple[str, float, int, float]:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        r = gc.minimize(gc.get_scenario(name), "mbh", budget=budget, seed=seed, options={"step": step})
    return name, step, seed, r.fun if r.feasible else np.inf


def tune_mbh(args) -> int:
    import pandas as pd

    names = [f"{f}-train-1" for f in ("translate", "crossing", "rendezvous")]
    steps = (0.01, 0.02, 0.05, 0.1)
    t0 = time.perf_counter()
    rows = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(_mbh)(n, st, s, args.budget) for n in names for st in steps for s in range(args.seeds)
    )
    df = pd.DataFrame(rows, columns=["scenario", "step", "seed", "fun"])
    df["gap"] = df["fun"] - df.groupby("scenario")["fun"].transform("min")
    print(df.pivot_table(index="step", columns="scenario", values="fun", aggfunc="median").round(4).to_string())
    score = df.groupby("step")["gap"].mean()
    print(score.rename("mean gap to the best [nats]").round(4).to_string())
    print(f"best step = {score.idxmin()} ({len(df)} runs in {time.perf_counter() - t0:.0f} s)")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", choices=("cmaes", "mbh"), default="cmaes")
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--budget", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    args = ap.parse_args(argv)
    if args.method == "mbh":
        return tune_mbh(args)
    try:
        import optuna
    except ImportError:
        print('tune.py needs optuna: pip install "globalcoop[tune]"', file=sys.stderr)
        return 2

    names = [f"{f}-train-0" for f in gc.families()]
    par = joblib.Parallel(n_jobs=args.n_jobs)
    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def objective(trial) -> float:
        sigma0 = trial.suggest_float("sigma0", 0.01, 0.5, log=True)
        gains = par(joblib.delayed(_run)(n, sigma0, s, args.budget) for n in names for s in range(args.seeds))
        score = float(np.mean(gains))
        print(f"trial {trial.number:>3}  sigma0 = {sigma0:.4f}  mean gain = {score:.4f} nats", flush=True)
        return score

    t0 = time.perf_counter()
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=args.seed))
    study.enqueue_trial({"sigma0": 0.05})  # the previous default, measured on the same footing
    study.optimize(objective, n_trials=args.trials)
    best = study.best_params["sigma0"]
    print(f"training instances: {', '.join(names)}; {args.seeds} seed(s), budget {args.budget}")
    print(f"best sigma0 = {best:.4f} (mean gain {study.best_value:.4f} nats); default: {float(f'{best:.2g}')}")
    print(f"{args.trials} trials in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
