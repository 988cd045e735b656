"""The committed experiments reproduce bit for bit from their files: fingerprints, and a sample of cells.

The oracle is the committed record itself (``results/<name>/runs.jsonl``),
written by an earlier version of the code: a refactoring that changed a bit
of any result, or an experiment's identity, fails here.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from globalcoop.experiment import RunSpec, load_experiment, run_one

ROOT = Path(__file__).resolve().parent.parent

#: (experiment, scenario, guess, method, constraints, seed index): cheap cells covering each method family
CELLS = [
    ("paper", "case1", "straight", "cmaes", "repair", 0),
    ("paper", "case2", "drive-then-range", "sa", "penalty", 1),
    ("paper", "case1", "straight", "de", "penalty", 2),
    ("paper", "case2", "straight", "ga", "repair", 0),
    ("paper", "case1", "straight", "slsqp", "penalty", 0),
    ("paper", "case2", "straight", "mbh", "repair", 3),
    ("paper", "case1", "straight", "cmaes+slsqp", "penalty", 1),
    ("heldout", "crossing-test-1", "straight", "slsqp-multistart", "repair", 0),
    ("heldout", "line-test-0", "straight", "pygmo:pso", "repair", 2),
]


def _records(name: str) -> list[dict]:
    with open(ROOT / "results" / name / "runs.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


@pytest.mark.parametrize("name", ["paper", "heldout"])
def test_fingerprint_is_the_committed_one(name):
    exp = load_experiment(ROOT / "experiments" / f"{name}.toml")
    manifest = json.loads((ROOT / "results" / name / "experiment.json").read_text())
    assert exp.fingerprint == manifest["fingerprint"]
    assert {r["fingerprint"] for r in _records(name)} == {exp.fingerprint}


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
