"""Benchmarks, all measured side by side in one run; writes ``results/bench.md`` and ``results/scaling.png``.

    python experiments/bench.py [--quick]

The machine is shared and noisy: every figure that matters is a ratio of
two timings taken here, now, each the best of several repeats, on one core
(BLAS threads pinned to 1) unless it is about parallelism.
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

import joblib  # noqa: E402
from oracle import oracle_cost  # noqa: E402

import globalcoop as gc  # noqa: E402
from globalcoop.optimize.core import Objective  # noqa: E402
from globalcoop.problem import TrajectoryProblem  # noqa: E402


def best_time(fn, repeat: int) -> float:
    """Best wall time of ``fn()`` over ``repeat`` calls (the least disturbed one)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def batch(sc: gc.Scenario, N: int, seed: int = 0) -> np.ndarray:
    return sc.initial_guess() + np.random.default_rng(seed).normal(0, 0.02, (N, sc.dim))


def evaluator_vs_oracle(sc: gc.Scenario, repeat: int) -> dict:
    X = batch(sc, 256)
    ev = gc.CostEvaluator(sc)
    # interleaved, so that a disturbance of the shared machine hits both sides alike
    fast, slow = [], []
    for i in range(repeat):
        fast.append(best_time(lambda: ev.cost_batch(X), 1) / 256)
        slow.append(best_time(lambda i=i: oracle_cost(sc, X[i]), 1))
    t_fast, t_oracle = min(fast), min(slow)
    U = sc.initial_guess()
    pr = TrajectoryProblem(sc, "penalty")
    one, grad, smooth = [], [], []
    for _ in range(repeat):  # interleaved too: these three make the gradient's cost ratio
        one.append(best_time(lambda: ev.cost(U), 1))
        grad.append(best_time(lambda: ev.cost_gradient(U), 1))
        smooth.append(best_time(lambda: pr.smooth_constraints(U), 1))
    t_one, t_grad, t_smooth = min(one), min(grad), min(smooth)
    return {
        "scenario": sc.name,
        "oracle": 1 / t_oracle,
        "fast": 1 / t_fast,
        "ratio": t_oracle / t_fast,
        "single_us": t_one * 1e6,
        "grad_ratio": t_grad / t_one,
        "smooth_ratio": t_smooth / t_one,
    }


def throughputs(scenarios: list[gc.Scenario], repeat: int, N: int = 256) -> list[float]:
    """Evaluations/s of each scenario, timed in turn so that a disturbance hits all sizes alike."""
    evs = [(gc.CostEvaluator(sc), batch(sc, N)) for sc in scenarios]
    best = [np.inf] * len(evs)
    for _ in range(repeat):
        for i, (ev, X) in enumerate(evs):
            best[i] = min(best[i], best_time(lambda ev=ev, X=X: ev.cost_batch(X), 1))
    return [N / t for t in best]


def scaling(repeat: int, quick: bool) -> dict:
    ns = [2, 3, 5, 8, 10, 15, 20] if not quick else [3, 10]
    ms = [2, 5, 10, 15, 20] if not quick else [4, 10]
    ks = [100, 200, 500, 1000] if not quick else [100, 1000]
    return {
        "n": list(zip(ns, throughputs([gc.make_formation(n, 10) for n in ns], repeat), strict=True)),
        "m": list(zip(ms, throughputs([gc.make_formation(10, m) for m in ms], repeat), strict=True)),
        "K": list(zip(ks, throughputs([gc.make_formation(10, 10, dt=10 / k) for k in ks], repeat), strict=True)),
    }


class _Timed(TrajectoryProblem):
    """Counts the time spent inside the evaluator, to separate the optimiser's own overhead."""

    inside = 0.0

    def _evaluate(self, X):
        t = time.perf_counter()
        try:
            return super()._evaluate(X)
        finally:
            _Timed.inside += time.perf_counter() - t

    def smooth_constraints(self, x, jac=True):
        t = time.perf_counter()
        try:
            return super().smooth_constraints(x, jac)
        finally:
            _Timed.inside += time.perf_counter() - t


def optimiser_overhead(budget: int) -> list[dict]:
    rows = []
    for sc in (gc.get_scenario("case1"), gc.make_formation(10, 4)):
        for method in gc.methods():
            gc.minimize(sc, method, budget=50, seed=0)  # warm-up: imports and first-call costs
            prob = _Timed(sc, "repair")
            _Timed.inside = 0.0
            t = time.perf_counter()
            r = gc.minimize(prob, method, budget=budget, seed=0)
            wall = time.perf_counter() - t
            rows.append(
                {
                    "n": sc.n_robots,
                    "method": method,
                    "nfev": r.nfev,
                    "wall": wall,
                    "eval_us": _Timed.inside / max(r.nfev, 1) * 1e6,
                    "overhead_us": (wall - _Timed.inside) / max(r.nfev, 1) * 1e6,
                    "share": (wall - _Timed.inside) / wall,
                }
            )
    return rows


def joblib_break_even(repeat: int) -> list[tuple[int, float, float]]:
    """Evaluating one batch in process vs split over 2 loky workers, by batch size."""
    sc = gc.get_scenario("case1")
    prob = TrajectoryProblem(sc, "repair")
    rows = []
    with joblib.Parallel(n_jobs=2, backend="loky") as par:
        for N in (16, 64, 256, 1024, 4096):
            X = prob.initial_guess() + np.random.default_rng(0).normal(0, 0.02, (N, prob.n_var))
            serial = Objective(prob, 10**9)
            parallel = Objective(prob, 10**9, par)
            t1 = best_time(lambda s=serial, X=X: s(X), repeat)
            t2 = best_time(lambda p=parallel, X=X: p(X), repeat)
            rows.append((N, t1 * 1e3, t2 * 1e3))
    return rows


def plot_scaling(sc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    panels = [("n", "robots n (m = 10)"), ("m", "segments m (n = 10)"), ("K", "steps per segment K (n = m = 10)")]
    for ax, (key, label) in zip(axes, panels, strict=True):
        x, y = zip(*sc[key], strict=True)
        ax.plot(x, 1e6 / np.array(y), "o-")
        ax.set_xlabel(label)
        ax.set_ylabel("time per evaluation [us], batch 256")
        ax.set_xscale("log")
        if key != "K":
            ax.set_yscale("log")
        else:
            ax.set_ylim(0, 1.3e6 / min(y))  # linear from 0: flat means the steps cost nothing
        ax.set_xticks(x, [str(v) for v in x])
        ax.minorticks_off()
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("CostEvaluator scaling (one core)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results")
    ap.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for a smoke run)")
    args = ap.parse_args(argv)
    repeat = 3 if args.quick else 9
    t0 = time.perf_counter()
    with threadpool_limits(1):
        oracle = [evaluator_vs_oracle(gc.get_scenario(n), repeat) for n in ("case1", "case2")]
        big = throughputs([gc.make_formation(10, 10)], repeat)[0]
        sc = scaling(repeat, args.quick)
        over = optimiser_overhead(2000 if args.quick else 6000)
    be = joblib_break_even(repeat)

    L = [
        "# Benchmarks",
        "",
        f"`python experiments/bench.py` ({time.strftime('%Y-%m-%d')}, {time.perf_counter() - t0:.0f} s). One core "
        "(BLAS threads pinned to 1) unless stated; each timing the best of several repeats.",
        "",
        "## Batched evaluator against the step-by-step oracle (batch 256)",
        "",
        "| scenario | oracle evals/s | batched evals/s | ratio | one evaluation alone [us] "
        "| exact gradient / one evaluation | gradient + constraint Jacobians / one evaluation |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in oracle:
        L.append(
            f"| {r['scenario']} | {r['oracle']:.0f} | {r['fast']:.0f} | **{r['ratio']:.0f}x** "
            f"| {r['single_us']:.0f} | {r['grad_ratio']:.2f} | {r['smooth_ratio']:.2f} |"
        )
    L += ["", f"n = 10 robots, m = 10 segments, batch 256: **{big:.0f} evaluations/s**.", ""]
    L += ["## Scaling (`results/scaling.png`)", "", "| size | evals/s |", "|---|---:|"]
    L += [f"| n = {n}, m = 10 | {v:.0f} |" for n, v in sc["n"]]
    L += [f"| n = 10, m = {m} | {v:.0f} |" for m, v in sc["m"]]
    L += [f"| n = m = 10, K = {k} steps | {v:.0f} |" for k, v in sc["K"]]
    k0, k1 = sc["K"][0], sc["K"][-1]
    L += ["", f"{k1[0] // k0[0]}x the steps per segment costs {k0[1] / k1[1]:.2f}x the time.", ""]
    L += [
        "## Optimiser overhead: time outside the evaluator, per evaluation (repair mode)",
        "",
        "| n | method | evaluations | inside evaluator [us/eval] | outside [us/eval] | outside share |",
        "|---:|---|---:|---:|---:|---:|",
    ]
    L += [
        f"| {r['n']} | {r['method']} | {r['nfev']} | {r['eval_us']:.1f} | {r['overhead_us']:.1f} | {r['share']:.0%} |"
        for r in over
    ]
    L += [
        "",
        "## joblib: one batch in process vs split over 2 loky workers (case1)",
        "",
        "| batch | in process [ms] | 2 workers [ms] | speed-up |",
        "|---:|---:|---:|---:|",
    ]
    L += [f"| {N} | {a:.2f} | {b:.2f} | {a / b:.2f}x |" for N, a, b in be]
    text = "\n".join(L) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.md").write_text(text)
    plot_scaling(sc, args.out / "scaling.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
