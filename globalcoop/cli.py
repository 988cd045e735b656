"""The ``globalcoop`` command line.

Every user error (bad file, bad field, unknown name) prints one line on
stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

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
    from .evaluator import CostEvaluator
    from .scenario import get_scenario, load_scenario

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
    from .optimize import method_summary, methods

    for name in methods():
        print(f"{name:<18} {method_summary(name)}")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="globalcoop", description="Optimised motion strategies for cooperative localisation.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    d = sub.add_parser("demo", help="evaluate the paper cases' initial guesses and print their costs")
    d.add_argument("scenario", nargs="*", help="scenario TOML files (default: the paper's case1 and case2)")
    d.set_defaults(func=_demo)
    sub.add_parser("methods", help="list the registered optimisation methods").set_defaults(func=_methods)

    from . import montecarlo, report, runner

    runner.add_commands(sub)
    report.add_commands(sub)
    montecarlo.add_commands(sub)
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
        print(f"globalcoop {args.command}: interrupted; recorded runs are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
