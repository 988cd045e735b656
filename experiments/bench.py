"""Benchmarks, all measured side by side in one run; writes ``results/bench.md`` and ``results/scaling.png``.

    python experiments/bench.py [--quick] [--paper COMMIT]

The machine is shared and noisy: every figure that matters is a ratio of
two timings taken here, now, each the best of several repeats, interleaved
so that a disturbance hits both sides alike, on one core (BLAS threads pinned
to 1) unless it is about parallelism. ``--paper COMMIT`` also times the
whole paper experiment of ``COMMIT`` (its ``experiments/paper.toml``) with the code of this
tree and of ``COMMIT`` (checked out in a temporary git worktree), one after
the other in the same run.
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
from globalcoop.optimize import Objective  # noqa: E402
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


BATCHES = (1, 4, 12, 16, 64, 256)


def by_batch(sc: gc.Scenario, repeat: int) -> list[dict]:
    """Per-row time of each backend at each batch size, against one step-by-step oracle evaluation."""
    X = batch(sc, max(BATCHES))
    evs = {b: gc.CostEvaluator(sc, backend=b) for b in ("numpy", "numba")}
    oracle = min(best_time(lambda i=i: oracle_cost(sc, X[i]), 1) for i in range(repeat))
    rows = []
    for N in BATCHES:
        calls = max(1, 512 // N)  # enough rows per timing that the clock's resolution does not matter
        t = {b: np.inf for b in evs}
        for _ in range(repeat):
            for b, ev in evs.items():
                t[b] = min(t[b], best_time(lambda ev=ev, N=N, k=calls: [ev.cost_batch(X[:N]) for _ in range(k)], 1))
        rows.append({"N": N, "oracle": oracle, **{b: t[b] / (calls * N) for b in evs}})
    return rows


def big_batch(sc: gc.Scenario, repeat: int) -> dict:
    """n = m = 10 at batch 256: both backends against the oracle at that size."""
    X = batch(sc, 256)
    oracle = min(best_time(lambda i=i: oracle_cost(sc, X[i]), 1) for i in range(max(2, repeat // 3)))
    t = {}
    for b in ("numpy", "numba"):
        ev = gc.CostEvaluator(sc, backend=b)
        t[b] = best_time(lambda ev=ev: ev.cost_batch(X), repeat) / 256
    return {"oracle": oracle, **t}


def thirty_robots() -> gc.Scenario:
    """30 robots in a line 2 m apart over 4 segments, goals 10 m ahead (beyond make_formation's 20)."""
    import dataclasses

    base = gc.make_formation(20, 4, "line")
    starts = np.array([(2.0 * i, 0.0, np.pi / 2) for i in range(30)])
    goals = starts[:, :2] + [0.0, 10.0]
    return dataclasses.replace(base, name="line-30", starts=starts, goals=goals)


def gradients(scenarios: list[gc.Scenario], repeat: int) -> list[dict]:
    """Gradient + constraint Jacobians (``smooth_constraints``) against one evaluation, both on one point.

    The ratio is what :data:`globalcoop.optimize.GRADIENT_COST` charges. The oracle column is one
    step-by-step evaluation (case1 only: it takes seconds at 30 robots).
    """
    rows = []
    for sc in scenarios:
        for mode in ("repair", "penalty"):
            for b in ("numba", "numpy"):
                if b == "numpy" and sc.n_robots > 10:
                    continue  # complex step over 2nm rows: minutes of repeats, and the point is made at 10
                pr = TrajectoryProblem(sc, mode, backend=b)
                x = pr.initial_guess() + np.random.default_rng(0).normal(0, 0.01, pr.n_var)
                ev = pr.evaluator
                one, grad, smooth = np.inf, np.inf, np.inf
                reps = repeat if sc.n_robots <= 10 else 3
                for _ in range(reps):
                    one = min(one, best_time(lambda pr=pr, x=x: pr.evaluate_rows(x[None]), 3))
                    grad = min(grad, best_time(lambda ev=ev, x=x, m=mode: ev.gradient(x, repair=m == "repair"), 1))
                    smooth = min(smooth, best_time(lambda pr=pr, x=x: pr.smooth_constraints(x), 1))
                rows.append(
                    {"scenario": sc.name, "n": sc.n_robots, "d": pr.n_var, "mode": mode, "backend": b,
                     "one": one, "grad": grad, "smooth": smooth}
                )  # fmt: skip
    return rows


def first_call() -> dict:
    """Seconds from a fresh interpreter to the first cost and gradient: with numba's cache, and compiling."""
    import os
    import subprocess
    import tempfile

    code = (
        "import time; t0 = time.perf_counter(); import globalcoop as gc; t1 = time.perf_counter(); "
        "sc = gc.get_scenario('case1'); pr = gc.TrajectoryProblem(sc); x = pr.initial_guess(); "
        "pr.evaluate_rows(x[None]); t2 = time.perf_counter(); pr.smooth_constraints(x); t3 = time.perf_counter(); "
        "print(t1 - t0, t2 - t1, t3 - t2)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as cold:
        for label, env in (("compiling", {"NUMBA_CACHE_DIR": cold}), ("cached", {})):
            if label == "cached":  # make sure the cache is there, then measure a clean start
                subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
            res = subprocess.run(
                [sys.executable, "-c", code], check=True, capture_output=True, text=True, env={**os.environ, **env}
            )
            out[label] = [float(v) for v in res.stdout.split()]
    return out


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


def whole_runs(budget: int, repeat_oracle: int) -> list[dict]:
    """Whole 20,000-evaluation runs on case1 (repair), in units of one oracle evaluation, per method and backend.

    ``inside`` is the time spent in the evaluator; the rest is the method's own work and the bookkeeping.
    """
    sc = gc.get_scenario("case1")
    U = sc.initial_guess()
    oracle = min(best_time(lambda: oracle_cost(sc, U), 1) for _ in range(repeat_oracle))
    rows = []
    for method in (m for m in gc.methods() if ":" not in m):  # the project's own; peers are timed by their libraries
        for b in ("numba", "numpy"):
            if b == "numpy" and method not in ("cmaes", "slsqp-multistart"):
                continue
            gc.minimize(_Timed(sc, "repair", backend=b), method, budget=50, seed=0)  # warm-up: imports, first calls
            prob = _Timed(sc, "repair", backend=b)
            _Timed.inside = 0.0
            t = time.perf_counter()
            r = gc.minimize(prob, method, budget=budget, seed=0)
            wall = time.perf_counter() - t
            rows.append(
                {"method": method, "backend": b, "nfev": r.nfev, "wall": wall, "oracle": oracle,
                 "inside": _Timed.inside, "fun": r.fun}
            )  # fmt: skip
    return rows


def paper_total(commit: str) -> dict:
    """Wall time of ``commit``'s paper experiment with that commit's code and with this tree's, one after the other.

    Both run the experiment file of ``commit``: the grid grew since (15 seeds and peers), and a speed
    ratio needs the same runs on both sides.
    """
    import subprocess
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), commit], check=True)
        try:
            for label, tree in ((commit[:7], old), ("this tree", ROOT)):
                t = time.perf_counter()
                subprocess.run(
                    [sys.executable, "-c", "import sys; from globalcoop.cli import main; sys.exit(main())",
                     "run", str(old / "experiments" / "paper.toml"), "--out", str(Path(tmp) / label.replace(" ", "_")),
                     "--quiet"],
                    check=True, cwd=tree, env={**__import__("os").environ, "PYTHONPATH": str(tree)},
                )  # fmt: skip
                out[label] = time.perf_counter() - t
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    return out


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
    ap.add_argument("--paper", metavar="COMMIT", help="also time the paper experiment here and at COMMIT")
    args = ap.parse_args(argv)
    repeat = 3 if args.quick else 7
    t0 = time.perf_counter()
    latency = first_call()
    with threadpool_limits(1):
        case1 = gc.get_scenario("case1")
        rows = by_batch(case1, repeat)
        big = big_batch(gc.make_formation(10, 10), repeat)
        grads = gradients([case1, gc.get_scenario("case2"), gc.make_formation(10, 4), thirty_robots()], repeat)
        sc = scaling(repeat, args.quick)
        runs = whole_runs(2000 if args.quick else 20000, repeat)
    be = joblib_break_even(repeat)
    paper = paper_total(args.paper) if args.paper else None
    oracle1 = rows[0]["oracle"]

    L = [
        "# Benchmarks",
        "",
        f"`python experiments/bench.py{' --paper ' + args.paper if args.paper else ''}` "
        f"({time.strftime('%Y-%m-%d')}, {time.perf_counter() - t0:.0f} s). One core (BLAS threads pinned to 1) "
        "unless stated; each timing the best of several interleaved repeats. The oracle is `tests/oracle.py`, "
        "the model stepped one Euler step at a time with full matrix products.",
        "",
        f"## The evaluator against the step-by-step oracle, case1 (oracle: {oracle1 * 1e3:.2f} ms an evaluation)",
        "",
        "| batch | numpy [us/row] | numba [us/row] | numpy vs oracle | numba vs oracle | numba vs numpy |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    L += [
        f"| {r['N']} | {r['numpy'] * 1e6:.1f} | {r['numba'] * 1e6:.2f} | {r['oracle'] / r['numpy']:.0f}x "
        f"| **{r['oracle'] / r['numba']:.0f}x** | {r['numpy'] / r['numba']:.1f}x |"
        for r in rows
    ]
    L += [
        "",
        f"n = m = 10, batch 256 (oracle {big['oracle'] * 1e3:.0f} ms): numpy {big['numpy'] * 1e6:.0f} us/row "
        f"({big['oracle'] / big['numpy']:.0f}x the oracle), numba {big['numba'] * 1e6:.0f} us/row "
        f"(**{big['oracle'] / big['numba']:.0f}x**).",
        "",
        "## Exact gradients at one point",
        "",
        "`gradient`: the cost's gradient with the positions' and solved segment's Jacobians "
        "(numba: adjoint; numpy: complex step). `smooth`: `TrajectoryProblem.smooth_constraints`, what gradient "
        "methods call, with every constraint's Jacobian. `one`: one evaluation of the same point "
        "(`evaluate_rows`, batch 1). `smooth / one` is what `GRADIENT_COST` charges.",
        "",
        "| scenario | n | d | mode | backend | one [us] | gradient [us] | smooth [us] | smooth / one "
        "| oracle / smooth |",
        "|---|---:|---:|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in grads:
        vs = f"{oracle1 / r['smooth']:.0f}x" if r["scenario"] == "case1" else ""
        L.append(
            f"| {r['scenario']} | {r['n']} | {r['d']} | {r['mode']} | {r['backend']} | {r['one'] * 1e6:.0f} "
            f"| {r['grad'] * 1e6:.0f} | {r['smooth'] * 1e6:.0f} | **{r['smooth'] / r['one']:.1f}** | {vs} |"
        )
    L += [
        "",
        "## First call in a fresh process (case1: import, first evaluation, first gradient) [s]",
        "",
        "| numba cache | import | first evaluation | first gradient |",
        "|---|---:|---:|---:|",
    ]
    L += [f"| {k} | {v[0]:.2f} | {v[1]:.2f} | {v[2]:.2f} |" for k, v in latency.items()]
    L += [
        "",
        "## Whole runs: case1, repair, one core, in units of one oracle evaluation",
        "",
        "| method | backend | evaluations | wall [s] | oracle evaluations' time | inside the evaluator | fun |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    L += [
        f"| {r['method']} | {r['backend']} | {r['nfev']} | {r['wall']:.2f} | **{r['wall'] / r['oracle']:.0f}** "
        f"| {r['inside'] / r['wall']:.0%} | {r['fun']:.4f} |"
        for r in runs
    ]
    if paper:
        L += ["", "## The paper experiment, whole (`experiments/paper.toml`, 2 workers)", ""]
        L += [f"- {k}: {v / 60:.1f} min" for k, v in paper.items()]
        a, b = paper.values()
        L += [f"- ratio: {a / b:.2f}x", ""]
    L += ["", "## Scaling, numba, batch 256 (`results/scaling.png`)", "", "| size | evals/s |", "|---|---:|"]
    L += [f"| n = {n}, m = 10 | {v:.0f} |" for n, v in sc["n"]]
    L += [f"| n = 10, m = {m} | {v:.0f} |" for m, v in sc["m"]]
    L += [f"| n = m = 10, K = {k} steps | {v:.0f} |" for k, v in sc["K"]]
    k0, k1 = sc["K"][0], sc["K"][-1]
    L += ["", f"{k1[0] // k0[0]}x the steps per segment costs {k0[1] / k1[1]:.2f}x the time.", ""]
    L += [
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
