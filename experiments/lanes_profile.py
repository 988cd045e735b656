"""Where a row of a large-fleet batch goes in the lane kernel: each stage left out in turn, timed in one run.

The lane kernel (:mod:`globalcoop._lanes`) is one compiled function; its stages have no entry points of their
own. So this script writes copies of the module with one stage removed (the results are then wrong; only the
time is read), compiles each, and times every copy against the whole kernel on the same batch, alternating
them round after round (the machine is shared and noisy: read the best of each). A stage's share is the whole
kernel's time minus the time without it.

Usage::

    python experiments/lanes_profile.py                 # 10 robots, 10 segments, batch 256
    python experiments/lanes_profile.py --robots 6 --rounds 5
"""

from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import globalcoop as gc
from globalcoop import _kernel

SOURCE = Path(_kernel.__file__).with_name("_lanes.py")

#: stage -> (text to find in the module, what replaces it): removing the stage's call or loop
STAGES = {
    "ranging update (all of it)": (
        "            _range_update(P, st, sigma_range, pairs, ws, bad)\n",
        "            pass\n",
    ),
    "P -= W^T W (the downdates)": ("        _downdate(P, B, g)\n", "        pass\n"),
    "ln det": ("        _logdet(P, A, out, bad)\n", ""),
    "propagation (motion, shear, process noise)": (
        "            _propagate(u, j, steps, dt, sigma_v, sigma_w, P, st, bpos, ws)\n",
        "            pass\n",
    ),
}


def variant(folder: Path, name: str, find: str, replace: str) -> str:
    """A copy of the lane module with ``find`` replaced, importable as ``name`` from ``folder``."""
    text = SOURCE.read_text().replace("from ._kernel import", "from globalcoop._kernel import")
    text = text.replace("cache=True", "cache=False")
    if find:
        if find not in text:
            raise SystemExit(f"{SOURCE}: the stage's text is not there any more: {find.strip()!r}")
        text = text.replace(find, replace)
    (folder / f"{name}.py").write_text(text)
    return name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    sc = gc.make_formation(args.robots, args.segments)
    arrays = _kernel.scenario_arrays(sc)
    X = sc.initial_guess() + np.random.default_rng(0).normal(0, 0.02, (args.batch, sc.dim))
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        folder = Path(tmp)
        sys.path.insert(0, tmp)
        names = {"whole kernel": variant(folder, "lanes_whole", "", "")}
        for i, (stage, (find, replace)) in enumerate(STAGES.items()):
            names[stage] = variant(folder, f"lanes_without_{i}", find, replace)
        kernels = {label: importlib.import_module(n).forward_lanes for label, n in names.items()}
        for f in kernels.values():  # compile outside the timing
            f(X[:8], *arrays, False)
        best = dict.fromkeys(kernels, np.inf)
        for _ in range(args.rounds):
            for label, f in kernels.items():
                for _ in range(3):
                    t0 = time.perf_counter()
                    f(X, *arrays, False)
                    best[label] = min(best[label], (time.perf_counter() - t0) / len(X))
    whole = best["whole kernel"]
    print(f"{args.robots} robots, {args.segments} segments, batch {args.batch}: best of {3 * args.rounds}")
    print("| stage | us a row | share |")
    print("|---|---:|---:|")
    print(f"| whole kernel | {1e6 * whole:.1f} | 100% |")
    for stage in STAGES:
        part = whole - best[stage]
        print(f"| {stage} | {1e6 * part:.1f} | {part / whole:.0%} |")
    # what no stage above holds: the inputs, the repair, the outputs and the constraints' sums
    rest = whole - sum(whole - best[s] for s in STAGES if s != "P -= W^T W (the downdates)")
    print(f"| the rest (inputs, outputs, constraint sums) | {1e6 * rest:.1f} | {rest / whole:.0%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
