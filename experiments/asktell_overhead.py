"""What driving a method by ask and tell costs over ``gc.minimize``: wall time of the same runs, as a ratio.

The loop hands each batch between two threads (a queue each way), so its
cost is per ask: largest for a method that evaluates one point at a time.
Each pair is run in one process, alternately, and the ratio of the medians
is printed (the machine is shared: absolute times vary, ratios less).

Usage::

    python experiments/asktell_overhead.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import globalcoop as gc

BOUNDS = ([-2.0] * 5, [2.0] * 5)


def f(X):
    return ((X - 1.0) ** 2).sum(axis=1) + 0.1 * np.sin(5 * X).sum(axis=1)


def by_hand(method: str, budget: int) -> tuple[gc.Result, int]:
    opt = gc.Optimizer(method, bounds=BOUNDS, budget=budget, seed=0)
    asks = 0
    while not opt.done:
        X = opt.ask()
        opt.tell(X, f(X))
        asks += 1
    return opt.result(), asks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print("| method | budget | asks | minimize [s] | ask/tell [s] | ratio | per ask [us] |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for method, budget in (("cmaes", 5000), ("de", 5000), ("slsqp-multistart", 5000), ("mbh", 5000)):
        t_min, t_loop = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            r = gc.minimize(f, method, bounds=BOUNDS, budget=budget, seed=0)
            t_min.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            q, asks = by_hand(method, budget)
            t_loop.append(time.perf_counter() - t0)
            assert q.fun == r.fun and q.nfev == r.nfev  # the same run
        a, b = float(np.median(t_min)), float(np.median(t_loop))
        print(f"| `{method}` | {budget} | {asks} | {a:.3f} | {b:.3f} | {b / a:.2f} | {(b - a) / asks * 1e6:.0f} |")


if __name__ == "__main__":
    main()
