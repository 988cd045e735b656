"""Every script in examples/ runs, with a small budget, and prints what it promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

#: script -> (extra arguments, a line fragment its output must hold)
RUNS = {
    "own_constrained_function.py": (["--budget", "800"], "feasible = True"),
    "own_scenario.py": (["--budget", "800"], "strictly feasible: True"),
    "grid_with_peer.py": (["--budget", "300"], "report.md"),
    "plugin_method.py": (["--budget", "300"], "random-search"),
    "validate_run.py": (["--budget", "1500", "--trials", "100"], "cmaes optimum"),
    "export_to_pymoo.py": (["--budget", "400"], "strictly feasible = True"),
    "own_loop.py": (["--budget", "800"], "feasible = True"),
}


def test_every_example_is_listed_here():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(RUNS)


@pytest.mark.parametrize("script", sorted(RUNS))
def test_the_example_runs(script, tmp_path):
    args, fragment = RUNS[script]
    if script == "grid_with_peer.py":
        args = [*args, "--out", str(tmp_path / "grid")]
    r = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert fragment in r.stdout, r.stdout
