"""Your own loop: a method driven by ask and tell, against a simulator that takes jobs and returns them later.

The simulator is a stand-in for a cluster queue or a lab instrument: jobs
are submitted, and their results are collected when they are done, in any
order. ``gc.Optimizer`` asks for a batch, the loop submits one job a row,
collects them, and tells the values back in the rows' order. Halfway, the
run's state is saved to a JSON file and the run is resumed from it, as a
job killed and restarted would. The second part gives two coordinates whole
values (``integers=[0, 1]``).

Usage::

    python examples/own_loop.py [--budget 1500] [--method cmaes]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import globalcoop as gc


class QueuedSimulator:
    """Jobs in, results out later and in any order: ``submit(x) -> job id``, ``collect() -> {id: (f, g)}``."""

    def __init__(self, seed: int) -> None:
        self.jobs: dict[int, np.ndarray] = {}
        self.next_id = 0
        self.rng = np.random.default_rng(seed)  # the order jobs finish in: the queue's, not the optimiser's

    def submit(self, x: np.ndarray) -> int:
        self.jobs[self.next_id] = np.array(x)
        self.next_id += 1
        return self.next_id - 1

    def collect(self) -> dict[int, tuple[float, float]]:
        done = {}
        for job in self.rng.permutation(list(self.jobs)):
            x = self.jobs.pop(int(job))
            drag = float(np.sum((x - [0.6, 0.3, 0.2]) ** 2) + 0.1 * np.sin(5 * x[0]))  # what is minimised
            load = float(x[0] + x[1] - 0.5)  # a limit it must respect: load <= 0
            done[int(job)] = (drag, load)
        return done


def run_batch(sim: QueuedSimulator, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One job a row; the values put back in the rows' order, whatever order the jobs finished in."""
    ids = [sim.submit(x) for x in X]
    results = sim.collect()
    F = np.array([results[i][0] for i in ids])
    G = np.array([[results[i][1]] for i in ids])
    return F, G


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=1500)
    ap.add_argument("--method", default="cmaes")
    args = ap.parse_args()

    sim = QueuedSimulator(seed=7)
    bounds = ([-1.0] * 3, [1.0] * 3)
    opt = gc.Optimizer(args.method, bounds=bounds, budget=args.budget, seed=1, n_ineq=1)
    saved = Path(tempfile.mkdtemp()) / "state.json"
    while not opt.done:
        X = opt.ask()
        F, G = run_batch(sim, X)
        opt.tell(X, F, G)
        if len(opt.state()["told"]) == 10 and not saved.exists():  # the job stops here; a new one resumes
            saved.write_text(json.dumps(opt.state()))
            opt.close()
            opt = gc.Optimizer.resume(json.loads(saved.read_text()))
    r = opt.result()
    print(
        f"{args.method}: f = {r.fun:.6f} at x = {np.round(r.x, 4)}, {r.nfev} evaluations, "
        f"feasible = {r.feasible} (load {r.x[0] + r.x[1] - 0.5:+.2e})"
    )

    # integers: x0 and x1 take whole values in [-5, 5], x2 is continuous
    def f(X):
        return (X[:, 0] - 1.3) ** 2 + (X[:, 1] + 2.6) ** 2 + (X[:, 2] - 0.5) ** 2

    r = gc.minimize(f, args.method, bounds=([-5.0] * 3, [5.0] * 3), budget=args.budget, seed=0, integers=[0, 1])
    print(f"integers: x = {r.x}, f = {r.fun:.6f} (the integer optimum: x = [1, -3, 0.5], f = 0.25)")


if __name__ == "__main__":
    main()
