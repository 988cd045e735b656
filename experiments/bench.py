"""Evaluator benchmark: the fast batched path against the step-by-step oracle, in one run.

    python experiments/bench.py            # prints the table, writes results/bench.md

Both sides are timed here, now, on one core (BLAS threads pinned to 1), so
the ratio is meaningful on a shared, noisy machine; the absolute numbers are not.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the oracle lives with the tests

from oracle import oracle_cost  # noqa: E402

import globalcoop as gc  # noqa: E402


def best_time(fn, repeat: int) -> float:
    """Best wall time of ``fn()`` over ``repeat`` calls (the least disturbed one)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def evaluator_vs_oracle(sc: gc.Scenario, batch: int = 256, repeat: int = 15) -> dict:
    rng = np.random.default_rng(0)
    X = sc.initial_guess() + rng.normal(0, 0.05, (batch, sc.dim))
    ev = gc.CostEvaluator(sc)
    ev.cost_batch(X)
    t_fast = best_time(lambda: ev.cost_batch(X), repeat) / batch
    t_oracle = best_time(lambda: oracle_cost(sc, X[0]), max(3, repeat // 3))
    U = sc.initial_guess()
    t_cost1 = best_time(lambda: ev.cost(U), repeat)
    t_grad = best_time(lambda: ev.cost_gradient(U), repeat)
    return {
        "scenario": sc.name,
        "n": sc.n_robots,
        "m": sc.n_segments,
        "oracle_evals_per_s": 1 / t_oracle,
        "fast_evals_per_s": 1 / t_fast,
        "ratio": t_oracle / t_fast,
        "single_eval_us": t_cost1 * 1e6,
        "gradient_over_single_eval": t_grad / t_cost1,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench.md")
    args = ap.parse_args(argv)
    lines = ["# Evaluator benchmark", "", "Measured by `python experiments/bench.py`, one core, batch 256.", ""]
    with threadpool_limits(1):
        rows = [evaluator_vs_oracle(gc.get_scenario(n)) for n in ("case1", "case2")]
    lines += [
        "| scenario | oracle evals/s | batched evals/s | ratio | single eval [us] | gradient / single eval |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['oracle_evals_per_s']:.0f} | {r['fast_evals_per_s']:.0f} | "
            f"**{r['ratio']:.0f}x** | {r['single_eval_us']:.0f} | {r['gradient_over_single_eval']:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
