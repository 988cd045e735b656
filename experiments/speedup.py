"""Throughput of the runner with n_jobs=2 against n_jobs=1 on the paper experiment's grid, in one run.

    python experiments/speedup.py [--seeds 1] [--budget 20000]

Runs the grid of ``experiments/paper.toml`` (fewer seeds by default, to keep
it short) into two temporary directories, serially and on two workers,
prints runs per minute, the ratio, and checks that the records agree.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from globalcoop.experiment import load_experiment, read_runs, record_key, run_experiment  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--budget", type=int, default=20000)
    args = ap.parse_args(argv)
    text = (ROOT / "experiments" / "paper.toml").read_text()
    text = re.sub(r"(?m)^seeds = .*$", f"seeds = {args.seeds}", text)
    text = re.sub(r"(?m)^budget = .*$", f"budget = {args.budget}", text)
    with tempfile.TemporaryDirectory() as tmp:
        exp_path = Path(tmp) / "paper.toml"
        exp_path.write_text(text)
        exp = load_experiment(exp_path)
        times, recs = {}, {}
        for jobs in (1, 2):
            out = Path(tmp) / f"jobs{jobs}"
            t = time.perf_counter()
            run_experiment(exp, out, quiet=True, n_jobs=jobs)
            times[jobs] = time.perf_counter() - t
            recs[jobs] = {record_key(r): (r["fun"], r["x"]) for r in read_runs(out / "runs.jsonl")}
    runs = len(exp.grid())
    print(f"grid: {runs} runs (paper.toml with seeds={args.seeds}, budget={args.budget})")
    for jobs, t in times.items():
        print(f"n_jobs={jobs}: {t:.1f} s, {60 * runs / t:.1f} runs/min")
    print(f"speed-up n_jobs=2 / n_jobs=1: {times[1] / times[2]:.2f}x; records identical: {recs[1] == recs[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
