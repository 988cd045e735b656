"""The committed experiments reproduce bit for bit from their files: fingerprints, and a sample of cells.

The oracle is the committed record itself (``results/<name>/runs.jsonl``),
written by an earlier version of the code: a refactoring that changed a bit
of any result, or an experiment's identity, fails here.

The sample holds the cells whose arithmetic is the same on every x86-64
machine: the evaluator and methods whose own work is elementwise (SA, DE, the
GA, pygmo's PSO). Methods that call LAPACK or BLAS (CMA-ES's eigendecomposition,
SLSQP's least squares) run kernels that OpenBLAS picks by CPU (AVX-512 or
AVX2), which round differently; on another CPU their runs agree to about 1e-11
at first and then part ways, so their records reproduce only on the CPU that
made them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from globalcoop.experiment import RunSpec, load_experiment, run_one
from globalcoop.experiment.spec import fingerprint

ROOT = Path(__file__).resolve().parent.parent

#: (experiment, scenario, guess, method, constraints, seed index): cheap cells covering each method family
CELLS = [
    ("paper", "case2", "drive-then-range", "sa", "penalty", 1),
    ("paper", "case1", "straight", "sa", "repair", 4),
    ("paper", "case1", "straight", "de", "penalty", 2),
    ("paper", "case2", "straight", "de", "repair", 7),
    ("paper", "case1", "straight", "ga", "penalty", 0),
    ("paper", "case2", "straight", "pygmo:pso", "repair", 5),
    ("heldout", "line-test-0", "straight", "pygmo:pso", "repair", 2),
    ("heldout", "rendezvous-test-1", "straight", "pygmo:pso", "repair", 0),
]


def _records(name: str) -> list[dict]:
    with open(ROOT / "results" / name / "runs.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


def test_the_paper_experiment_is_the_committed_one():
    exp = load_experiment(ROOT / "experiments" / "paper.toml")
    manifest = json.loads((ROOT / "results" / "paper" / "experiment.json").read_text())
    assert exp.fingerprint == manifest["fingerprint"]
    assert {r["fingerprint"] for r in _records("paper")} == {exp.fingerprint}


def test_the_heldout_experiment_is_the_committed_one_but_one_heading():
    """The committed held-out runs were made on a CPU whose ``np.arctan2`` (SIMD code) put one robot's heading
    of ``crossing-test-0`` one ulp off the correctly rounded value that the families now use everywhere.
    Everything else of the experiment, and its fingerprint with the committed definitions, is the same."""
    exp = load_experiment(ROOT / "experiments" / "heldout.toml")
    manifest = json.loads((ROOT / "results" / "heldout" / "experiment.json").read_text())
    committed = manifest["scenarios"]
    assert fingerprint(exp.identity(committed)) == manifest["fingerprint"]
    assert {r["fingerprint"] for r in _records("heldout")} == {manifest["fingerprint"]}
    ours = {k: v.to_dict() for k, v in exp.scenarios.items()}
    assert list(ours) == list(committed)
    differ = [k for k in ours if ours[k] != committed[k]]
    assert differ in ([], ["crossing-test-0"])
    for k in differ:
        a = [r["start"][2] for r in ours[k]["robots"]]
        b = [r["start"][2] for r in committed[k]["robots"]]
        assert np.max(np.abs(np.subtract(a, b)) / np.spacing(np.abs(b))) <= 1
        assert [r["goal"] for r in ours[k]["robots"]] == [r["goal"] for r in committed[k]["robots"]]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "scenario", "guess", "method", "mode", "k"), CELLS)
def test_committed_cell_reproduces(name, scenario, guess, method, mode, k):
    pytest.importorskip("pygmo") if method.startswith("pygmo:") else None
    exp = load_experiment(ROOT / "experiments" / f"{name}.toml")
    spec = RunSpec(scenario, guess, method, mode, exp.seeds[k])
    (old,) = [r for r in _records(name) if tuple(r[f] for f in ("scenario", "guess", "method", "constraints", "seed"))
              == spec.key]  # fmt: skip
    tols = {"ineq_tol": exp.ineq_tol, "eq_tol": exp.eq_tol}
    new = run_one(exp.name, exp.scenarios[scenario], spec, exp.budget, exp.methods[method], tols, exp.fingerprint)
    assert new["error"] is None
    assert (new["fun"], new["nfev"], new["feasible"]) == (old["fun"], old["nfev"], old["feasible"])
    assert new["x"] == old["x"]
    assert new["history"] == old["history"]
