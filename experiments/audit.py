"""Issue 36's audit, the examples it names in each class: one line per case, passed or not, and the counts.

A case passes when the surface gives what the issue asks for: a clear
``ValueError`` (a ``GlobalcoopError``) naming the field, a command-line error
of one line with exit status 2, a correct result, or a failed run that says
why. Each case is run as a user would, in a fresh temporary directory.
Class 5 (kills and races) needs processes killed at chosen moments; its
cases are tests (``tests/experiment/test_reliability.py``), counted by process.

Usage::

    python experiments/audit.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

import globalcoop as gc
from globalcoop import report

B2 = ([-1.0, -1.0], [1.0, 1.0])
CASES: list[tuple[int, str, Callable[[Path], tuple[bool, str]]]] = []


def case(cls: int, what: str):
    def add(fn):
        CASES.append((cls, what, fn))
        return fn

    return add


def clear_error(fn: Callable[[], object], *needles: str) -> tuple[bool, str]:
    """A GlobalcoopError whose message holds every needle, and nothing else raised."""
    try:
        out = fn()
    except gc.GlobalcoopError as exc:
        msg = str(exc)
        return all(n in msg for n in needles), msg.splitlines()[0][:110]
    except BaseException as exc:
        return False, f"{type(exc).__name__}: {str(exc)[:100]}"
    return False, f"accepted: {out!r}"[:120]


def failed_or_error(fn: Callable[[], gc.Result]) -> tuple[bool, str]:
    """Either a clear error or a result that is not a success and says so."""
    try:
        r = fn()
    except gc.GlobalcoopError as exc:
        return True, str(exc).splitlines()[0][:110]
    except BaseException as exc:
        return False, f"{type(exc).__name__}: {str(exc)[:100]}"
    return (not r.success and "success" not in r.message), f"success={r.success}: {r.message[:90]}"


def cli(tmp: Path, *args: str) -> tuple[bool, str]:
    """One line on stderr, exit status 2, no traceback."""
    p = subprocess.run(
        [sys.executable, "-m", "globalcoop.cli", *args], cwd=tmp, capture_output=True, text=True, timeout=120
    )
    err = p.stderr.strip()
    ok = p.returncode == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    return ok, f"exit {p.returncode}: {err.splitlines()[-1][:100] if err else '(nothing on stderr)'}"


# 1. A user's function that misbehaves
@case(1, "objective returns None")
def _(tmp):
    return clear_error(lambda: gc.minimize(lambda X: None, "de", bounds=B2, budget=50, seed=0), "None")


@case(1, "objective returns complex values")
def _(tmp):
    return clear_error(lambda: gc.minimize(lambda X: X.sum(1) + 1j, "de", bounds=B2, budget=50, seed=0), "complex")


@case(1, "objective returns strings")
def _(tmp):
    f = lambda X: np.array(["1"] * len(X))  # noqa: E731
    return clear_error(lambda: gc.minimize(f, "de", bounds=B2, budget=50, seed=0), "real numbers")


@case(1, "objective returns a transposed shape")
def _(tmp):
    f = lambda X: (X**2).sum(1)[None, :]  # noqa: E731
    return clear_error(lambda: gc.minimize(f, "de", bounds=B2, budget=50, seed=0), "shape")


def _writes(X):
    v = (X**2).sum(1)
    X[:] = 5.0
    return v


for _m in ("de", "ga", "sa", "cmaes", "mbh", "slsqp-multistart", "cmaes+slsqp"):

    @case(1, f"objective writes into its input X ({_m})")
    def _(tmp, m=_m):
        try:
            r = gc.minimize(_writes, m, bounds=B2, budget=100, seed=0)
        except ValueError as exc:  # numpy's own refusal to write into the read-only batch
            return "read-only" in str(exc), str(exc)[:100]
        inside = bool(np.all(r.x >= -1) and np.all(r.x <= 1))
        return inside and r.fun == float((r.x**2).sum()), f"fun={r.fun}, x={r.x}"


@case(1, "objective NaN everywhere")
def _(tmp):
    return failed_or_error(lambda: gc.minimize(lambda X: np.full(len(X), np.nan), "de", bounds=B2, budget=60, seed=0))


# 2. Sizes and numbers that cannot work
@case(2, "100,000 variables")
def _(tmp):
    n = 100_000
    return clear_error(lambda: gc.minimize(lambda X: X.sum(1), "cmaes", bounds=([-1] * n, [1] * n), budget=10, seed=0))


@case(2, "bounds of +-1e308")
def _(tmp):
    b = ([-1e308] * 2, [1e308] * 2)
    return clear_error(lambda: gc.minimize(lambda X: (X**2).sum(1), "de", bounds=b, budget=50, seed=0), "bounds")


class _Backwards(gc.BatchProblem):
    def __init__(self):
        super().__init__()
        self.lower, self.upper = np.ones(2), -np.ones(2)

    def functions(self, X):
        return (X**2).sum(1), None


@case(2, "BatchProblem subclass with lower > upper")
def _(tmp):
    return clear_error(lambda: gc.minimize(_Backwards(), "de", budget=50, seed=0))


class _NoInit(gc.BatchProblem):
    def __init__(self):
        self.lower, self.upper = -np.ones(2), np.ones(2)

    def functions(self, X):
        return (X**2).sum(1), None


@case(2, "BatchProblem subclass without super().__init__()")
def _(tmp):
    return clear_error(lambda: gc.minimize(_NoInit(), "de", budget=50, seed=0))


class _InfTol(gc.BatchProblem):
    ineq_tol = float("inf")
    n_ieq = 1

    def __init__(self):
        super().__init__()
        self.lower, self.upper = -np.ones(2), np.ones(2)

    def functions(self, X):
        return (X**2).sum(1), np.ones((len(X), 1))


@case(2, "ineq_tol = inf on a subclass")
def _(tmp):
    return clear_error(lambda: gc.minimize(_InfTol(), "de", budget=50, seed=0), "ineq_tol")


@case(2, "NonlinearConstraint with NaN bounds")
def _(tmp):
    from scipy.optimize import NonlinearConstraint

    c = NonlinearConstraint(lambda x: x.sum(), np.nan, 1.0)
    return clear_error(
        lambda: gc.minimize(lambda X: (X**2).sum(1), "de", bounds=B2, budget=50, seed=0, constraints=[c])
    )


for _m in ("cmaes", "cmaes+slsqp"):

    @case(2, f"one variable ({_m})")
    def _(tmp, m=_m):
        r = gc.minimize(lambda X: ((X - 0.3) ** 2).sum(1), m, bounds=([-1.0], [1.0]), budget=300, seed=0)
        return abs(r.x[0] - 0.3) < 1e-3, f"x={r.x}"


@case(2, "a COCO mixed-integer problem (issue 37: its integers kept whole)")
def _(tmp):
    r = gc.minimize(gc.get_problem("coco:bbob-mixint_f001_i01_d05"), "de", budget=500, seed=0)
    return bool(np.all(r.x[:4] == np.round(r.x[:4]))), f"x[:4] = {r.x[:4]}"


# 3. Time limits
@case(3, "timeout_s = 1e-9")
def _(tmp):
    try:
        r = gc.minimize(lambda X: (X**2).sum(1), "de", bounds=B2, budget=100, seed=0, timeout_s=1e-9)
    except BaseException as exc:
        return False, f"{type(exc).__name__}: {exc}"
    return "time" in r.message, r.message[:100]


# 4. The catalogue
@case(4, "a plugin registers case1")
def _(tmp):
    return clear_error(lambda: gc.register_problem("case1", lambda: None), "case1")


@case(4, "a name that looks like a file")
def _(tmp):
    return clear_error(lambda: gc.register_problem("my/problem.toml", lambda: None))


@case(4, "a two-objective COCO problem")
def _(tmp):
    def exp():
        return gc.Experiment(
            name="t",
            problems=["coco:bbob-biobj_f01_i01_d02"],
            methods=["de"],
            seeds=1,
            budget=50,
        )

    return clear_error(lambda: exp().grid(), "objective")


@case(4, "a COCO range of 10^12 problems")
def _(tmp):
    return clear_error(
        lambda: gc.Experiment(
            name="t", problems=["coco:bbob_f001-999999_i01-999999_d02"], methods=["de"], seeds=1, budget=50
        ).grid()
    )


@case(4, "run_experiment(scheduler='bogus')")
def _(tmp):
    exp = gc.Experiment(name="t", problems=["pymoo:ackley"], methods=["de"], seeds=1, budget=50)
    return clear_error(lambda: gc.run_experiment(exp, tmp / "o", quiet=True, scheduler="bogus"))


# 6. Reports of unusual directories
@case(6, "report of a directory whose every run failed")
def _(tmp):
    def boom(X):
        raise RuntimeError("boom")

    gc.register_problem("audit-boom", lambda: gc.FunctionProblem(boom, bounds=B2), replace=True)
    exp = gc.Experiment(name="t", problems=["audit-boom"], methods=["de"], seeds=1, budget=50)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gc.run_experiment(exp, tmp / "o", quiet=True)
        try:
            report.write_report(tmp / "o")
        except BaseException as exc:
            return False, f"{type(exc).__name__}: {exc}"
    return "failed" in (tmp / "o" / "report.md").read_text(), "report written"


# 8. The command line
@case(8, "the same --option twice")
def _(tmp):
    return cli(tmp, "minimize", "case1", "cmaes", "--budget", "100", "--option", "sigma0=0.1", "--option", "sigma0=0.2")


@case(8, "--out ''")
def _(tmp):
    return cli(tmp, "minimize", "case1", "cmaes", "--budget", "100", "--out", "")


@case(8, "globalcoop methods ''")
def _(tmp):
    return cli(tmp, "methods", "")


# 9. Files outside --out
@case(9, "runs.jsonl a symbolic link to a file elsewhere")
def _(tmp):
    (tmp / "o").mkdir()
    (tmp / "elsewhere").write_text("")
    os.symlink(tmp / "elsewhere", tmp / "o" / "runs.jsonl")
    exp = gc.Experiment(name="t", problems=["pymoo:ackley"], methods=["de"], seeds=1, budget=50)
    ok, msg = clear_error(lambda: gc.run_experiment(exp, tmp / "o", quiet=True), "symbolic link")
    return ok and (tmp / "elsewhere").read_text() == "", msg


# 10. Left from the second audit
@case(10, "gc.instances(['line'], 1)")
def _(tmp):
    return clear_error(lambda: gc.instances(["line"], 1), "family")


@case(10, "gc.instances('nope', 0)")
def _(tmp):
    return clear_error(lambda: gc.instances("nope", 0), "nope")


# 11. A family instance that cannot be drawn
@case(11, "gc.instances('crossing', 5, seed=1)")
def _(tmp):
    try:
        got = gc.instances("crossing", 5, seed=1)
    except BaseException as exc:
        return False, f"{type(exc).__name__}: {exc}"
    return len(got) == 5, f"{len(got)} instances"


def main() -> None:
    passed = 0
    for cls, what, fn in CASES:
        with tempfile.TemporaryDirectory() as d:
            ok, seen = fn(Path(d))
        passed += ok
        print(f"{'pass' if ok else 'FAIL'}  class {cls:>2}  {what}: {seen}")
    print(f"{passed} of {len(CASES)} cases pass")


if __name__ == "__main__":
    main()
