"""Benchmarks, all measured side by side in one run; writes ``results/bench.md`` and ``results/scaling.png``.

    python experiments/bench.py [--quick] [--before COMMIT] [--paper COMMIT]

The machine is shared and noisy: every figure that matters is a ratio of
two timings taken here, now, each the best of several repeats, interleaved
so that a disturbance hits both sides alike, on one core (BLAS threads pinned
to 1) unless it is about parallelism. ``--paper COMMIT`` also times the
whole paper experiment of ``COMMIT`` (its ``experiments/paper.toml``) with the code of this
tree and of ``COMMIT`` (checked out in a temporary git worktree), one after
the other in the same run. The targets table puts ``--before COMMIT``'s figures (its code checked out
the same way, measured by the same probe, alternately with this tree's) beside this tree's.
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
from globalcoop._kernel import MAX_BLOCKED  # noqa: E402
from globalcoop.optimize import Objective  # noqa: E402
from globalcoop.robots.problem import TrajectoryProblem  # noqa: E402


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


def line_fleet(n: int, m: int = 4) -> gc.Scenario:
    """``n`` robots in a line 2 m apart over ``m`` segments, goals 10 m ahead (past make_formation's 20 robots)."""
    import dataclasses

    base = gc.make_formation(20, m, "line")
    starts = np.array([(2.0 * i, 0.0, np.pi / 2) for i in range(n)])
    goals = starts[:, :2] + [0.0, 10.0]
    return dataclasses.replace(base, name=f"line-{n}", starts=starts, goals=goals)


def thirty_robots() -> gc.Scenario:
    """30 robots in a line 2 m apart over 4 segments, goals 10 m ahead."""
    return line_fleet(30, 4)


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
                    one = min(one, best_time(lambda pr=pr, x=x: pr.evaluate(x[None]), 3))
                    grad = min(grad, best_time(lambda ev=ev, x=x, m=mode: ev.gradient(x, repair=m == "repair"), 1))
                    smooth = min(smooth, best_time(lambda pr=pr, x=x: pr.smooth_constraints(x), 1))
                rows.append(
                    {
                        "scenario": sc.name,
                        "n": sc.n_robots,
                        "d": pr.n_var,
                        "mode": mode,
                        "backend": b,
                        "one": one,
                        "grad": grad,
                        "smooth": smooth,
                    }
                )
    return rows


FIRST_CALL = (
    "import time; t0 = time.perf_counter(); import globalcoop as gc; t1 = time.perf_counter(); "
    "sc = gc.get_scenario('case1'); pr = gc.TrajectoryProblem(sc); x = pr.initial_guess(); "
    "pr.evaluate(x[None]); t2 = time.perf_counter(); pr.smooth_constraints(x); t3 = time.perf_counter(); "
    "print(t1 - t0, t2 - t1, t3 - t2)"
)


def gradient_profile(scenarios: list[gc.Scenario], repeat: int) -> list[dict]:
    """Where one point's gradient with every constraint's Jacobian goes, in the kernels' own entry points.

    ``forward``: the real kernel on one row (what an evaluation computes); ``adjoint``: the gradient kernel
    (its forward pass and the reverse pass); ``jacobians``: the constraints' Jacobians filled from it;
    ``smooth``: the whole ``smooth_constraints`` call, so ``smooth - adjoint - jacobians`` is the Python
    around them (checks, the contract's negated copies); ``one``: a whole one-row ``evaluate``.
    """
    return [_gradient_parts(sc, repeat if sc.n_robots <= 10 else 3) for sc in scenarios]


def _gradient_parts(sc: gc.Scenario, reps: int) -> dict:
    from globalcoop import _kernel
    from globalcoop.robots.evaluator import _NO_COVS

    pr = TrajectoryProblem(sc, "repair")
    ev = pr.evaluator
    x = pr.initial_guess() + np.random.default_rng(0).normal(0, 0.01, pr.n_var)
    X1 = x[None].copy()
    cols = ev._columns(True)
    g = _kernel.gradient_row(x.copy(), *ev._arrays, True)
    U, pos, dpos, dlast = g[2], g[3], g[4], g[5]
    fns = {
        "forward": lambda: _kernel.forward_real(X1, *ev._arrays, _NO_COVS[X1.dtype], True),
        "adjoint": lambda: _kernel.gradient_row(x, *ev._arrays, True),
        "jacobians": lambda: _kernel.smooth_constraints_row(U, pos, dpos, dlast, cols, ev._arrays[3], True),
        "smooth": lambda: pr.smooth_constraints(x),
        "one": lambda: pr.evaluate(X1),
    }
    inner = 3 if sc.n_robots <= 10 else 1
    times = {k: min(best_time(f, inner) for _ in range(reps)) for k, f in fns.items()}
    return {"scenario": sc.name, "n": sc.n_robots, "d": pr.n_var, **times}


def first_call(tree: Path = ROOT, cached: bool = True) -> dict:
    """Seconds from a fresh interpreter to the first cost and gradient of ``tree``'s code: compiling (an empty
    numba cache) and, with ``cached``, from the cache."""
    import os
    import subprocess
    import tempfile

    out = {}
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryDirectory() as cold:
        for label, extra in (("compiling", {"NUMBA_CACHE_DIR": cold}), ("cached", {})):
            if label == "cached":
                if not cached:
                    break
                subprocess.run([sys.executable, "-c", FIRST_CALL], check=True, capture_output=True, cwd=tree, env=env)
            res = subprocess.run(
                [sys.executable, "-c", FIRST_CALL],
                check=True,
                capture_output=True,
                text=True,
                cwd=tree,
                env={**env, **extra},
            )
            out[label] = [float(v) for v in res.stdout.split()]
    return out


#: The figures of the speed targets, measured by the same code in any tree of this project (only public API
#: that every version has), printed as JSON: seconds per row, and the 30-robot gradient's ratio.
PROBE = """
import dataclasses, json, time
import numpy as np
from threadpoolctl import threadpool_limits
import globalcoop as gc

def best(fn, repeat, inner=1):
    fn()
    out = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        out = min(out, (time.perf_counter() - t) / inner)
    return out

def rows(sc, N):
    return sc.initial_guess() + np.random.default_rng(0).normal(0, 0.02, (N, sc.dim))

out = {}
with threadpool_limits(1):
    sc = gc.get_scenario("case1")
    ev, X = gc.CostEvaluator(sc), rows(sc, 256)
    for N in (1, 12, 256):
        out[f"case1 batch {N}"] = best(lambda: ev.cost_batch(X[:N]), 7, max(1, 1024 // N)) / N
    big = gc.make_formation(10, 10)
    evb, Xb = gc.CostEvaluator(big), rows(big, 256)
    out["n = m = 10, batch 256"] = best(lambda: evb.cost_batch(Xb), 5) / 256
    base = gc.make_formation(20, 4, "line")
    starts = np.array([(2.0 * i, 0.0, np.pi / 2) for i in range(30)])
    sc30 = dataclasses.replace(base, name="line-30", starts=starts, goals=starts[:, :2] + [0.0, 10.0])
    pr = gc.TrajectoryProblem(sc30, "repair")
    x = pr.initial_guess() + np.random.default_rng(0).normal(0, 0.01, pr.n_var)
    one = best(lambda: pr.evaluate(x[None]), 5, 3)
    smooth = best(lambda: pr.smooth_constraints(x), 5)
    out["n = 30 gradient / evaluation"] = smooth / one
print(json.dumps(out))
"""


def probe(tree: Path) -> dict:
    """The target figures of ``tree``'s code, measured in a subprocess."""
    import json
    import os
    import subprocess

    res = subprocess.run(
        [sys.executable, "-c", PROBE],
        check=True,
        capture_output=True,
        text=True,
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree)},
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


class worktree:
    """``commit`` checked out in a temporary git worktree, removed afterwards."""

    def __init__(self, commit: str) -> None:
        self.commit = commit

    def __enter__(self) -> Path:
        import subprocess
        import tempfile

        self._tmp = tempfile.TemporaryDirectory()
        self.path = Path(self._tmp.name) / "tree"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(self.path), self.commit],
            check=True,
            capture_output=True,
        )
        return self.path

    def __exit__(self, *exc) -> None:
        import subprocess

        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(self.path)], check=False)
        self._tmp.cleanup()


def targets(before: str, rounds: int) -> dict:
    """The speed targets' figures for ``before`` and this tree, each the best of ``rounds`` interleaved probes."""
    figures: dict[str, dict] = {}
    with worktree(before) as old:
        for _ in range(rounds):
            for label, tree in ((before, old), ("this tree", ROOT)):
                for k, v in probe(tree).items():
                    figures.setdefault(label, {})[k] = min(v, figures.get(label, {}).get(k, np.inf))
        for label, tree in ((before, old), ("this tree", ROOT)):
            t = first_call(tree, cached=False)["compiling"]
            figures[label]["first evaluation + first gradient, cold cache [s]"] = t[1] + t[2]
    return figures


def per_evaluation(scenarios: list[gc.Scenario], repeat: int) -> list[float]:
    """Seconds per evaluation of each scenario (batch 256 up to 10 robots, 64 up to 20, 8 beyond), timed in
    turn so that a disturbance hits all sizes alike."""
    evs = []
    for sc in scenarios:
        N = 256 if sc.n_robots <= 10 else 64 if sc.n_robots <= 20 else 8
        evs.append((gc.CostEvaluator(sc), batch(sc, N)))
    best = [np.inf] * len(evs)
    for _ in range(repeat):
        for i, (ev, X) in enumerate(evs):
            best[i] = min(best[i], best_time(lambda ev=ev, X=X: ev.cost_batch(X), 1) / len(X))
    return best


def segments(m: int, horizon: float = 40.0) -> gc.Scenario:
    """10 robots over ``m`` equal segments of a 40 s horizon (past make_formation's 20 segments)."""
    import dataclasses

    return dataclasses.replace(line_fleet(10, 10), name=f"line-10-m{m}", segment_durations=(horizon / m,) * m)


def exponent(points: list[tuple[float, float]]) -> float:
    """The least-squares slope of log(time) against log(size)."""
    x, y = np.log([p[0] for p in points]), np.log([p[1] for p in points])
    return float(np.polyfit(x, y, 1)[0])


def scaling(repeat: int, quick: bool) -> dict:
    """Seconds per evaluation against the robots n (m = 10), the segments m (n = 10) and the steps K."""
    ns = [2, 3, 4, 5, 6, 8, 10, 15, 20, 30, 40, 50] if not quick else [3, 10, 30]
    ms = [2, 4, 5, 10, 20, 40] if not quick else [4, 10]
    ks = [100, 200, 500, 1000] if not quick else [100, 1000]
    return {
        "n": list(zip(ns, per_evaluation([line_fleet(n, 10) for n in ns], repeat), strict=True)),
        "m": list(zip(ms, per_evaluation([segments(m) for m in ms], max(2, repeat // 2)), strict=True)),
        "K": list(zip(ks, per_evaluation([gc.make_formation(10, 10, dt=10 / k) for k in ks], repeat), strict=True)),
    }


class _Split:
    """A whole run's time in three parts: inside the evaluator, inside the method or library, and the harness.

    The evaluator's part is the time in the compiled evaluator's entry points; the harness's the time in the
    run's ``Objective`` outside the evaluator, plus everything ``minimize`` does outside the method; the
    method's (or library's) the rest of the time inside the method: cma's ask/tell, pymoo's, scipy's and
    nevergrad's own work, or our own loops for ``sa`` and ``mbh``.
    """

    def __init__(self) -> None:
        import dataclasses
        import functools

        from globalcoop.optimize import base
        from globalcoop.robots import evaluator

        mod = sys.modules["globalcoop.optimize.minimize"]
        self.acc = {"evaluator": 0.0, "objective": 0.0, "solve": 0.0, "objective in solve": 0.0}
        self.depth = {"evaluator": 0, "objective": 0, "solve": 0}

        def timed(key, fn):
            @functools.wraps(fn)
            def wrapper(*a, **k):
                if self.depth[key]:
                    return fn(*a, **k)
                self.depth[key] += 1
                t = time.perf_counter()
                try:
                    return fn(*a, **k)
                finally:
                    dt = time.perf_counter() - t
                    self.acc[key] += dt
                    if key == "objective" and self.depth["solve"]:
                        self.acc["objective in solve"] += dt
                    self.depth[key] -= 1

            return wrapper

        C = evaluator._CompiledEvaluator
        names = (
            "_forward_checked",
            "_repair_checked",
            "_gradient_checked",
            "_smooth_checked",
            "_forward",
            "smooth_values",
            "_smooth_arrays",
        )
        for name in names:
            if hasattr(C, name):  # smooth_values, _smooth_arrays: batched _smooth_checked (not in older trees)
                setattr(C, name, timed("evaluator", getattr(C, name)))
        for name in ("evaluate", "smooth", "smooth_values"):
            if hasattr(base.Objective, name):
                setattr(base.Objective, name, timed("objective", getattr(base.Objective, name)))
        spec = mod.method_spec
        mod.method_spec = lambda name: dataclasses.replace(spec(name), solve=timed("solve", spec(name).solve))

    def run_function(self, problem, method: str, budget: int) -> dict:
        """:meth:`run` on a vectorised function, its calls timed as the evaluator."""
        f = problem.f
        acc = self.acc

        def timed_f(X):
            t = time.perf_counter()
            try:
                return f(X)
            finally:
                acc["evaluator"] += time.perf_counter() - t

        problem.f = timed_f
        try:
            return self.run(problem, method, budget)
        finally:
            problem.f = f

    def run(self, sc: gc.Scenario, method: str, budget: int) -> dict:
        gc.minimize(sc, method, budget=min(budget, 300), seed=1)  # imports and first calls, not timed
        for k in self.acc:
            self.acc[k] = 0.0
        t = time.perf_counter()
        r = gc.minimize(sc, method, budget=budget, seed=0)
        wall = time.perf_counter() - t
        library = self.acc["solve"] - self.acc["objective in solve"]
        evaluator = self.acc["evaluator"]
        return {
            "method": method,
            "nfev": r.nfev,
            "wall": wall,
            "evaluator": evaluator,
            "library": library,
            "harness": wall - evaluator - library,
            "fun": r.fun,
        }


def whole_runs(budget: int, peer_budget: int) -> list[dict]:
    """Every registered method's whole run on case1 (repair), its time split three ways (:class:`_Split`).

    The project's methods spend ``budget`` evaluations; the peers ``peer_budget`` (optuna's and nevergrad's
    own work is milliseconds an evaluation).
    """
    from globalcoop.optimize.registry import method_spec

    split = _Split()
    sc = gc.get_scenario("case1")
    rows = []
    for method in gc.methods():
        if not method_spec(method).available():
            continue
        rows.append(split.run(sc, method, budget if ":" not in method else peer_budget))
    return rows


def _rastrigin20(X):
    return 10 * X.shape[1] + (X**2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)


def objective_overhead(sizes=(1, 4, 21, 100), calls: int = 20000, repeat: int = 5) -> list[dict]:
    """The budgeted objective's own time a call, beside the function's, for batches of ``sizes`` rows.

    A vectorised 20-D Rastrigin function through ``Objective`` (counting,
    the problem's checks and judgement, the best-point bookkeeping) against
    the function called directly, in one run, alternating; the smallest of
    ``repeat`` rounds of ``calls`` calls each.
    """
    from globalcoop.optimize.base import Objective

    problem = gc.FunctionProblem(_rastrigin20, ([-5.0] * 20, [5.0] * 20))
    rows = []
    for n in sizes:
        X = np.random.default_rng(0).uniform(-5.0, 5.0, (n, 20))
        obj = Objective(problem, 10**12)
        alone, through = [], []
        for _ in range(repeat):
            t = time.perf_counter()
            for _ in range(calls):
                _rastrigin20(X)
            alone.append((time.perf_counter() - t) / calls)
            t = time.perf_counter()
            for _ in range(calls):
                obj(X)
            through.append((time.perf_counter() - t) / calls)
        rows.append({"rows": n, "function_us": 1e6 * min(alone), "harness_us": 1e6 * (min(through) - min(alone))})
    return rows


def methods_only(methods: list[str], out: Path, repeat: int) -> int:
    """The whole-run split of ``methods`` (each the run with the smallest harness share of ``repeat``), in one run.

    Two problems: case1 in repair mode (the batched trajectory evaluator, 20,000 evaluations) and a vectorised
    20-D Rastrigin function (20,000 evaluations; a user's batched function, no smooth constraints). The harness
    is what the run's ``Objective`` and ``minimize`` spend outside the evaluator (case1) or the function
    (Rastrigin), and outside the method's own work.
    """
    t0 = time.perf_counter()
    split = _Split()
    sc = gc.get_scenario("case1")
    box = ([-5.0] * 20, [5.0] * 20)
    rows = []
    with threadpool_limits(1):
        for method in methods:
            for label, problem in (("case1", sc), ("rastrigin 20-D", gc.FunctionProblem(_rastrigin20, box))):
                runs = []
                for _ in range(repeat):
                    if label == "case1":
                        runs.append(split.run(problem, method, 20000))
                    else:
                        runs.append(split.run_function(problem, method, 20000))
                best = min(runs, key=lambda r: r["harness"] / r["wall"])
                rows.append({"problem": label, **best})
    L = [
        "# Whole runs of the project's methods, split three ways",
        "",
        f"`python experiments/bench.py --methods {','.join(methods)}` ({time.strftime('%Y-%m-%d')}, "
        f"{time.perf_counter() - t0:.0f} s, one core, BLAS threads pinned to 1; each row the run with the "
        f"smallest harness share of {repeat}). `evaluator`: inside the compiled evaluator (case1) or the "
        "vectorised function (Rastrigin); `method / library`: inside the method outside the evaluations; "
        "`harness`: the rest (the budgeted objective's bookkeeping, the problem's judgement of a batch, "
        "`minimize`'s start, restoration and end).",
        "",
        "| problem | method | evaluations | wall [s] | evaluator | method / library | harness | fun |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    L += [
        f"| {r['problem']} | {r['method']} | {r['nfev']} | {r['wall']:.2f} | {r['evaluator'] / r['wall']:.0%} "
        f"| {r['library'] / r['wall']:.0%} | **{r['harness'] / r['wall']:.0%}** | {r['fun']:.4f} |"
        for r in rows
    ]
    over = objective_overhead()
    L += [
        "",
        "The budgeted objective's own time a call (`objective_overhead`: the same 20-D Rastrigin function "
        "through it and alone, alternating, the best of 5 rounds of 20,000 calls):",
        "",
        "| rows a call | the function [us] | the harness [us] |",
        "|---:|---:|---:|",
    ]
    L += [f"| {r['rows']} | {r['function_us']:.1f} | {r['harness_us']:.1f} |" for r in over]
    text = "\n".join(L) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench-methods.md").write_text(text)
    print(text)
    return 0


def paper_total(commit: str) -> dict:
    """Wall time of ``commit``'s paper experiment with that commit's code and with this tree's, one after the other.

    Both run the experiment file of ``commit``: the grid grew since (15 seeds and peers), and a speed
    ratio needs the same runs on both sides.
    """
    import os
    import subprocess
    import tempfile

    out = {}
    with worktree(commit) as old, tempfile.TemporaryDirectory() as tmp:
        for label, tree in ((commit[:7], old), ("this tree", ROOT)):
            t = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-c",
                    "import sys; from globalcoop.cli import main; sys.exit(main())",
                    "run",
                    str(old / "experiments" / "paper.toml"),
                    "--out",
                    str(Path(tmp) / label.replace(" ", "_")),
                    "--quiet",
                ],
                check=True,
                cwd=tree,
                env={**os.environ, "PYTHONPATH": str(tree)},
            )
            out[label] = time.perf_counter() - t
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
    panels = [("n", "robots n (m = 10)"), ("m", "segments m (n = 10, 40 s)"), ("K", "steps per segment K (n = m = 10)")]
    for ax, (key, label) in zip(axes, panels, strict=True):
        x, y = zip(*sc[key], strict=True)
        ax.plot(x, 1e6 * np.array(y), "o-")
        ax.set_xlabel(label)
        ax.set_ylabel("time per evaluation [us]")
        ax.set_xscale("log")
        if key != "K":
            ax.set_yscale("log")
        else:
            ax.set_ylim(0, 1.3e6 * max(y))  # linear from 0: flat means the steps cost nothing
        ax.set_xticks(x, [str(v) for v in x])
        ax.minorticks_off()
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("CostEvaluator scaling (one core)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The issue's targets (ratios to one step-by-step oracle evaluation, unless said), and which way is better.
TARGETS = {
    "case1 batch 256": (4000, "x"),
    "case1 batch 12": (2500, "x"),
    "case1 batch 1": (1000, "x"),
    "n = m = 10, batch 256": (1500, "x"),
    "n = 30 gradient / evaluation": (3, "<="),
    "first evaluation + first gradient, cold cache [s]": (10, "<="),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results")
    ap.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for a smoke run)")
    ap.add_argument(
        "--before",
        metavar="COMMIT",
        default="1ec63da",
        help="the commit whose figures the targets table puts beside this tree's (default: %(default)s)",
    )
    ap.add_argument("--paper", metavar="COMMIT", help="also time the paper experiment here and at COMMIT")
    ap.add_argument(
        "--methods",
        metavar="NAMES",
        help="only the whole-run split of these comma-separated "
        "methods, on case1 and on a batched 20-D function, into OUT/bench-methods.md",
    )
    args = ap.parse_args(argv)
    if args.methods:
        return methods_only(args.methods.split(","), args.out, 3 if args.quick else 5)
    repeat = 3 if args.quick else 7
    t0 = time.perf_counter()
    figures = targets(args.before, 1 if args.quick else 2)
    latency = first_call()
    with threadpool_limits(1):
        case1 = gc.get_scenario("case1")
        oracle = {"case1": min(best_time(lambda: oracle_cost(case1, case1.initial_guess()), 1) for _ in range(repeat))}
        big10 = gc.make_formation(10, 10)
        oracle["n = m = 10"] = min(best_time(lambda: oracle_cost(big10, big10.initial_guess()), 1) for _ in range(2))
        rows = by_batch(case1, repeat)
        grads = gradients([case1, gc.get_scenario("case2"), gc.make_formation(10, 4), thirty_robots()], repeat)
        anatomy = gradient_profile([case1, gc.make_formation(10, 4), thirty_robots()], repeat)
        sc = scaling(repeat, args.quick)
        runs = whole_runs(2000 if args.quick else 20000, 300 if args.quick else 1000)
    be = joblib_break_even(repeat)
    paper = paper_total(args.paper) if args.paper else None
    oracle1 = rows[0]["oracle"]

    def shown(key: str, value: float) -> str:
        if key.startswith("n = 30") or key.startswith("first"):
            return f"{value:.1f}"
        ref = oracle["n = m = 10"] if key.startswith("n = m = 10") else oracle["case1"]
        return f"{ref / value:,.0f}x"

    L = [
        "# Benchmarks",
        "",
        f"`python experiments/bench.py{' --paper ' + args.paper if args.paper else ''}` "
        f"({time.strftime('%Y-%m-%d')}, {time.perf_counter() - t0:.0f} s). One core (BLAS threads pinned to 1) "
        "unless stated; each timing the best of several interleaved repeats. The oracle is `tests/oracle.py`, "
        "the model stepped one Euler step at a time with full matrix products "
        f"(case1: {oracle['case1'] * 1e3:.2f} ms an evaluation; n = m = 10: {oracle['n = m = 10'] * 1e3:.0f} ms).",
        "",
        "## The targets: the code before this round and this tree, measured side by side in this run",
        "",
        "Each tree's figures come from the same probe (`PROBE` in this script, public API only) run in a fresh "
        "process of that tree, alternately, the best of the rounds. Ratios are to the oracle; the gradient row "
        "is `smooth_constraints` (every constraint's Jacobian) over one `evaluate` at 30 robots.",
        "",
        f"| figure | {args.before} | this tree | target |",
        "|---|---:|---:|---:|",
    ]
    for key, (goal, way) in TARGETS.items():
        a, b = figures[args.before][key], figures["this tree"][key]
        L.append(
            f"| {key} | {shown(key, a)} | **{shown(key, b)}** | {'>= ' if way == 'x' else '<= '}{goal:,}"
            f"{'x' if way == 'x' else ''} |"
        )
    project = [r for r in runs if ":" not in r["method"]]
    worst = max(project, key=lambda r: r["harness"] / r["wall"])
    L += [
        f"| harness share of a whole run (project methods, case1, 20,000 evaluations; the largest) | not measured "
        f"| **{worst['harness'] / worst['wall']:.0%}** ({worst['method']}) | <= 5% |",
        "",
        "## The evaluator against the step-by-step oracle, case1, by batch size",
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
        "## Exact gradients at one point",
        "",
        "`gradient`: the cost's gradient with the positions' and solved segment's Jacobians "
        "(numba: adjoint; numpy: complex step). `smooth`: `TrajectoryProblem.smooth_constraints`, what gradient "
        "methods call, with every constraint's Jacobian. `one`: one evaluation of the same point "
        "(`evaluate`, batch 1). `smooth / one` is what `GRADIENT_COST` charges.",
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
        "### Where a gradient goes (repair mode, one point)",
        "",
        "Each part timed at its own entry point, in units of the real kernel on one row (`forward`): the "
        "adjoint kernel (its own forward pass, then the reverse pass), the constraints' Jacobians filled from "
        "it, and the Python around them in `smooth_constraints` (checks, the contract's negated copies). "
        "`smooth / one` is the target's ratio (one: a whole one-row `evaluate`).",
        "",
        "| scenario | n | d | forward [us] | adjoint / forward | Jacobians / forward | Python / forward "
        "| smooth / one |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in anatomy:
        py = r["smooth"] - r["adjoint"] - r["jacobians"]
        L.append(
            f"| {r['scenario']} | {r['n']} | {r['d']} | {r['forward'] * 1e6:.0f} | {r['adjoint'] / r['forward']:.2f} "
            f"| {r['jacobians'] / r['forward']:.2f} | {py / r['forward']:.2f} | **{r['smooth'] / r['one']:.2f}** |"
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
        "## Whole runs, split three ways: case1, repair, one core",
        "",
        "`evaluator`: inside the compiled evaluator; `method / library`: inside the method outside the "
        "evaluations (cma's ask/tell, pymoo's, scipy's, nevergrad's, pygmo's and optuna's own work, or our own "
        "loops); `harness`: the rest (the budgeted objective's bookkeeping, the trackers, the problem's "
        "judgement of a batch, `minimize`'s start and end). The project's methods spend 20,000 evaluations, "
        "the peers 1,000.",
        "",
        "| method | evaluations | wall [s] | evaluator | method / library | harness | fun |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    L += [
        f"| {r['method']} | {r['nfev']} | {r['wall']:.2f} | {r['evaluator'] / r['wall']:.0%} "
        f"| {r['library'] / r['wall']:.0%} | **{r['harness'] / r['wall']:.0%}** | {r['fun']:.4f} |"
        for r in runs
    ]
    if paper:
        L += ["", "## The paper experiment, whole (`experiments/paper.toml`, 2 workers)", ""]
        L += [f"- {k}: {v / 60:.1f} min" for k, v in paper.items()]
        a, b = paper.values()
        L += [f"- ratio: {a / b:.2f}x", ""]
    small = [(n, t) for n, t in sc["n"] if n <= 5]
    blocked = [(n, t) for n, t in sc["n"] if 6 <= n <= MAX_BLOCKED]
    large = [(n, t) for n, t in sc["n"] if n > MAX_BLOCKED]
    L += [
        "",
        "## Scaling (`results/scaling.png`)",
        "",
        "Time per evaluation, numba, batch 256 up to 10 robots, 64 up to 20, 8 beyond.",
        "",
        "| size | us / evaluation | evaluations / s |",
        "|---|---:|---:|",
    ]
    L += [f"| n = {n}, m = 10 | {t * 1e6:,.1f} | {1 / t:,.0f} |" for n, t in sc["n"]]
    L += [f"| n = 10, m = {m} | {t * 1e6:,.1f} | {1 / t:,.0f} |" for m, t in sc["m"]]
    L += [f"| n = m = 10, K = {k} steps | {t * 1e6:,.1f} | {1 / t:,.0f} |" for k, t in sc["K"]]
    k0, k1 = sc["K"][0], sc["K"][-1]
    L += [
        "",
        "Measured exponents (least squares of log time against log size) beside the operation count's:",
        "",
        f"- robots, n > {MAX_BLOCKED} (the push-through update, O(n^3) a segment): **{exponent(large):.2f}**"
        if len(large) > 1
        else "",
        f"- robots, 6 <= n <= {MAX_BLOCKED} (the information form four pairs at a time, O(n^4) a segment, in "
        f"vector lanes): **{exponent(blocked):.2f}**"
        if len(blocked) > 1
        else "",
        f"- robots, n <= 5 (the information form, O(n^4) flops a segment, in vector lanes; per-row "
        f"overheads dominate at these sizes): **{exponent(small):.2f}**"
        if len(small) > 1
        else "",
        f"- segments m (O(m)): **{exponent(sc['m']):.2f}**",
        f"- steps K (O(log K), the moment sums by doubling): {k1[0] // k0[0]}x the steps cost "
        f"{k1[1] / k0[1]:.2f}x the time",
        "",
    ]
    L += [
        "## joblib: one batch in process vs split over 2 loky workers (case1)",
        "",
        "| batch | in process [ms] | 2 workers [ms] | speed-up |",
        "|---:|---:|---:|---:|",
    ]
    L += [f"| {N} | {a:.2f} | {b:.2f} | {a / b:.2f}x |" for N, a, b in be]
    text = "\n".join(line for line in L if line is not None) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.md").write_text(text)
    plot_scaling(sc, args.out / "scaling.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
