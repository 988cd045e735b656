"""The ``globalcoop`` command line.

Every user error (bad file, bad field, unknown name) prints one line on
stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from .errors import GlobalcoopError

__all__ = ["main"]


def count(text: str) -> int:
    """argparse type: a positive integer."""
    return _integer(text, 1, "a positive integer")


def natural(text: str) -> int:
    """argparse type: a non-negative integer."""
    return _integer(text, 0, "a non-negative integer")


def _integer(text: str, low: int, what: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if v < low or v >= 2**63:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for every other user error
        self.exit(2, f"{self.prog}: error: {message}\n")


def _demo(args: argparse.Namespace) -> int:
    from .robots.evaluator import CostEvaluator
    from .robots.scenario import get_scenario, load_scenario
    from .robots.testbed import families  # noqa: F401  (registers the families' instance names)

    scenarios = (
        [load_scenario(p) for p in args.scenario] if args.scenario else [get_scenario(n) for n in ("case1", "case2")]
    )
    print(f"{'scenario':<10} {'guess':<18} {'C(U) = ln det P_m':>18} {'max violation':>14}")
    for sc in scenarios:
        ev = CostEvaluator(sc)
        for g in sc.guess_names():
            U = sc.initial_guess(g)
            cost, viol = ev.evaluate(U[None])
            print(f"{sc.name:<10} {g:<18} {cost[0]:>18.8f} {viol.max():>14.3g}")
    return 0


def _methods(args: argparse.Namespace) -> int:
    from .optimize import method_options, method_spec, methods

    if args.name is not None and not args.name.strip():
        raise GlobalcoopError("methods: expected a method's name, got an empty one (no name lists them all)")
    if args.name:  # one method: its options, defaults, allowed values and where each default comes from
        spec = method_spec(args.name)
        print(f"{spec.name}: {spec.summary} ({spec.library})")
        options = method_options(args.name)
        if not options:
            print("  no options")
        for o in options:
            allowed = f", {o.allowed}" if o.allowed else ""
            print(f"  {o.name} ({o.type}{allowed}) = {o.default!r}")
            if o.source:
                print(f"      {o.source}")
        return 0
    for name in methods():
        spec = method_spec(name)
        version = spec.version() if spec.available() else None
        where = f"{spec.library} {version}" if version else f"not installed: {spec.install()}"
        print(f"{name:<24} {where:<44} {spec.summary}")
    return 0


def _problems(args: argparse.Namespace) -> int:
    from .catalogue import problem_names

    names = problem_names(args.pattern)
    if not names:
        raise GlobalcoopError(f"nothing matches {args.pattern!r} (globalcoop problems lists every name)")
    for name in names:
        print(name)
    return 0


def _minimize(args: argparse.Namespace) -> int:
    import json
    import tomllib

    from ._io import atomic_write, remove_stale_temporaries
    from .catalogue import get_problem
    from .experiment.store import run_record
    from .optimize import minimize

    if args.out is not None and not args.out.strip():
        raise GlobalcoopError("--out: expected a file name, got an empty one")
    options = {}
    for item in args.option:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise GlobalcoopError(f"--option: expected KEY=VALUE, got {item!r}")
        if key.strip() in options:  # the last would win without a word
            raise GlobalcoopError(f"--option: {key.strip()!r} given twice")
        try:
            options[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            options[key.strip()] = value.strip()  # a bare word: the string itself
    problem = get_problem(args.problem, constraints=args.constraints)
    r = minimize(problem, args.method, budget=args.budget, seed=args.seed, options=options, n_jobs=args.n_jobs)
    print(
        f"{args.problem} {args.method}: fun = {r.fun:.10g}, feasible = {r.feasible}, nfev = {r.nfev}, "
        f"nit = {r.nit}, {r.wall_time:.2f} s; {r.message}"
    )
    if r.violations:
        print("largest violations: " + ", ".join(f"{k} {v:.3g}" for k, v in r.violations.items()))
    if args.out:
        rec = {
            "problem": args.problem,
            "method": args.method,
            "seed": args.seed,
            "budget": args.budget,
            "options": options,
        } | run_record(r)
        remove_stale_temporaries(Path(args.out).parent or ".")  # of a minimize --out killed while it wrote
        atomic_write(Path(args.out), json.dumps(rec) + "\n")
        print(f"wrote {args.out}")
    return 0


def _warmup(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from .robots.evaluator import CostEvaluator
    from .robots.scenario import get_scenario

    t0 = time.perf_counter()
    sc = get_scenario("case1")
    ev = CostEvaluator(sc)
    U = sc.initial_guess("straight")
    ev.cost_batch(np.stack([U, U]))  # real rows one at a time
    ev.cost_batch(np.stack([U] * 8))  # real rows in vector lanes
    ev.rollout(U)  # with every covariance kept
    for repair, x in ((False, U), (True, U[: -2 * sc.n_robots])):
        ev.forward(x[None].astype(complex), repair=repair)  # complex-step rows
        ev.gradient(x, repair=repair)  # the adjoint
        ev.smooth_constraints(x, repair=repair, jac=True)
        ev.smooth_constraints(x, repair=repair, jac=False)
    print(f"compiled kernel ready ({time.perf_counter() - t0:.1f} s); later processes load it from the cache")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .experiment import RUNS_FILE, check_scheduler_address, load_experiment, run_experiment

    exp = load_experiment(args.experiment)
    if args.scheduler is not None:
        try:
            check_scheduler_address(args.scheduler)
        except GlobalcoopError as exc:
            raise GlobalcoopError(f"--scheduler: {exc}") from None
    stats = run_experiment(
        exp,
        args.out,
        force=args.force,
        quiet=args.quiet,
        n_jobs=args.n_jobs,
        backend="dask" if args.scheduler else None,
        scheduler=args.scheduler,
        seeds=args.seeds,
    )
    subset = ""
    if args.seeds is not None and args.seeds < len(exp.seeds):
        subset = f" (its first {args.seeds} of {len(exp.seeds)} seeds; the full grid has {len(exp.grid())})"
    print(
        f"{exp.name}: {stats['ran']} run(s) done now, {stats['done_before']} already recorded, "
        f"{stats['total']} in the grid{subset} -> {Path(args.out) / RUNS_FILE}"
    )
    return 0


def _report(args: argparse.Namespace) -> int:
    from .report import write_report

    paths = write_report(args.directory, baseline=args.baseline)
    print(f"wrote {len(paths)} files to {args.directory}: " + ", ".join(p.name for p in paths))
    return 0


def _validate(args: argparse.Namespace) -> int:
    from .report import validate_runs
    from .robots.montecarlo import FILTERS

    filters = FILTERS if args.filter == "all" else (args.filter,)
    table = validate_runs(args.directory, trials=args.trials, seed=args.seed, n_jobs=args.n_jobs, filter=filters)
    print(f"validated {len(table)} trajectory/control pairs -> {args.directory}/validation.csv, validation.md")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="globalcoop", description="Optimised motion strategies for cooperative localisation.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    d = sub.add_parser("demo", help="evaluate the paper cases' initial guesses and print their costs")
    d.add_argument("scenario", nargs="*", help="scenario TOML files (default: the paper's case1 and case2)")
    d.set_defaults(func=_demo)
    sub.add_parser("warmup", help="compile the evaluator's kernel now, once per environment").set_defaults(func=_warmup)
    m = sub.add_parser("methods", help="list the registered optimisation methods, or one method's options")
    m.add_argument("name", nargs="?", help="a method: list its options, defaults and where they come from")
    m.set_defaults(func=_methods)

    pr = sub.add_parser("problems", help="list the problems gc.get_problem knows, or those matching PATTERN")
    pr.add_argument("pattern", nargs="?", help="shell wildcards ('pymoo:g*'), or a substring ('crossing')")
    pr.set_defaults(func=_problems)

    mz = sub.add_parser("minimize", help="run one method on one problem and print the result")
    mz.add_argument("problem", help="any name gc.get_problem knows: case1, crossing-test-0, coco:..., pymoo:...")
    mz.add_argument("method", help="a registered method (globalcoop methods)")
    mz.add_argument("--budget", type=count, required=True, help="evaluations")
    mz.add_argument("--seed", type=natural, default=0)
    mz.add_argument("--constraints", default=None, help="a trajectory problem's mode: repair (default) or penalty")
    mz.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a method option, its value as TOML (sigma0=0.1, restarts='none'); repeatable",
    )
    mz.add_argument("--n-jobs", type=count, default=1)
    mz.add_argument("--out", default=None, help="write the run as one JSON record to this file")
    mz.set_defaults(func=_minimize)

    r = sub.add_parser("run", help="run (or resume) an experiment file into a directory")
    r.add_argument("experiment", help="experiment TOML file")
    r.add_argument("--out", required=True, help="directory for runs.jsonl")
    r.add_argument("--force", action="store_true", help="run a changed experiment into DIR, setting old runs aside")
    r.add_argument("--quiet", action="store_true", help="plain log lines instead of a progress bar")
    r.add_argument("--n-jobs", type=count, default=None, help="parallel runs (default: the file's n_jobs)")
    r.add_argument("--scheduler", default=None, help="Dask scheduler address; implies backend dask")
    r.add_argument(
        "--seeds", type=count, default=None, help="run only the first K of the experiment's seeds (resumable subset)"
    )
    r.set_defaults(func=_run)

    rep = sub.add_parser("report", help="tables and pictures of a run directory")
    rep.add_argument("directory", help="directory holding runs.jsonl")
    rep.add_argument(
        "--baseline",
        default=None,
        help="method the others are compared with (default: slsqp where it has runs, else none)",
    )
    rep.set_defaults(func=_report)

    v = sub.add_parser("validate", help="Monte-Carlo validation of a run directory's best trajectories")
    v.add_argument("directory")
    v.add_argument("--trials", type=count, default=1000, help="Monte-Carlo trials (at least 3n + 1)")
    v.add_argument("--seed", type=natural, default=0)
    v.add_argument("--n-jobs", type=count, default=1)
    v.add_argument(
        "--filter", choices=("ekf", "iekf", "ukf", "all"), default="ekf", help="the filter simulated (default: ekf)"
    )
    v.set_defaults(func=_validate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``globalcoop`` console script."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a bad flag (one line already printed) or --help: a status, in process too
        return int(exc.code or 0)

    def one_line(message, category, filename, lineno, file=None, line=None):
        print(f"globalcoop {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line
            return int(args.func(args) or 0)
    except (GlobalcoopError, OSError) as exc:
        print(f"globalcoop {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"globalcoop {args.command}: interrupted; {_resume_hint(args)}", file=sys.stderr)
        return 130


def _resume_hint(args: argparse.Namespace) -> str:
    """What an interrupted command keeps, and for ``run`` the command that goes on from there."""
    if args.command != "run":
        return "nothing half-written is left"
    import shlex

    again = ["globalcoop", "run", args.experiment, "--out", args.out] + (
        ["--seeds", str(args.seeds)] if args.seeds else []
    )
    return f"recorded runs are kept; `{shlex.join(again)}` resumes with the runs not yet recorded"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
