"""A user's own module registers a method, a scenario and a guess, and they work everywhere.

In process, in loky workers, on a Dask cluster; and a run directory keeps what
it needs to be reported and validated after the files it came from are gone.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from scenario_files import two_robots

from globalcoop.cli import main
from globalcoop.experiment import read_runs

PLUGIN = '''
"""A user's plugin: a method, a scenario and a guess."""
from dataclasses import dataclass

import numpy as np

import globalcoop as gc

__version__ = "1.2.3"


@dataclass(frozen=True)
class RandomSearchOptions(gc.Options):
    batch: int = gc.option(16, low=1, doc="points a batch; not tuned")


@gc.register_method("random-search", RandomSearchOptions, "uniform random search (a user's plugin)", replace=True)
def random_search(obj, x0, rng, opts):
    n = 0
    while obj.remaining > 0:
        obj(rng.uniform(obj.lower, obj.upper, (opts.batch, len(x0))))
        n += 1
    return n, "budget spent"


gc.register_scenario("plug-pair", lambda: gc.get_scenario("case1").replace(name="plug-pair"), replace=True)
gc.register_guess("slow-straight", lambda sc: 0.5 * np.asarray(sc.initial_guess("straight")) + 0.0, replace=True,
                  applies=lambda sc: sc.name == "plug-pair")
'''

SCENARIO = two_robots(3, 6.0, name="filed")

EXPERIMENT = """
[experiment]
name = "plugged"
plugins = ["myplug"]
scenarios = ["plug-pair", "filed.toml"]
methods = ["random-search", "sa"]
constraints = ["repair"]
seeds = 2
budget = 120
n_jobs = {n_jobs}

[experiment.guesses]
plug-pair = ["straight", "slow-straight"]
"""


@pytest.fixture(autouse=True)
def fresh_plugin_modules():
    """Each test's plugin is its own file: forget the module a test before imported (a new command would)."""
    for name in ("myplug", "strictplug"):
        sys.modules.pop(name, None)
    yield


def setup(tmp_path: Path, n_jobs: int) -> Path:
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "myplug.py").write_text(textwrap.dedent(PLUGIN))
    (folder / "filed.toml").write_text(SCENARIO)
    exp = folder / "plugged.toml"
    exp.write_text(EXPERIMENT.format(n_jobs=n_jobs))
    return exp


def check(out: Path) -> list[dict]:
    recs = read_runs(out / "runs.jsonl")
    assert len(recs) == 2 * 2 * (2 + 1)  # methods x seeds x (plug-pair: two guesses + filed: one)
    assert all(r["error"] is None for r in recs), [r["error"] for r in recs if r["error"]]
    assert {r["method"] for r in recs} == {"random-search", "sa"}
    assert {(r["scenario"], r["guess"]) for r in recs} == {
        ("plug-pair", "straight"),
        ("plug-pair", "slow-straight"),
        ("filed", "straight"),
    }
    return recs


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_a_plugin_method_runs_in_process_and_in_loky_workers(tmp_path, n_jobs):
    exp = setup(tmp_path, n_jobs)
    assert main(["run", str(exp), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    check(tmp_path / "out")
    manifest = json.loads((tmp_path / "out" / "experiment.json").read_text())
    assert manifest["plugins"][0]["name"] == "myplug" and manifest["plugins"][0]["version"] == "1.2.3"
    assert set(manifest["scenarios"]) == {"plug-pair", "filed"}


GUIDE_EXPERIMENT = """
[experiment]
name = "guide-plugin"
plugins = ["myplug"]
scenarios = ["my-pair"]
methods = ["random-search"]
constraints = ["repair"]
seeds = 2
budget = 48
n_jobs = 2

[experiment.guesses]
my-pair = ["straight", "half-speed"]
"""


def guide_plugin() -> str:
    """The plugin example of docs/guide.md, as a user would copy it (its registrations without ``replace``)."""
    guide = (Path(__file__).parents[2] / "docs" / "guide.md").read_text()
    block = next(b for b in guide.split("```python\n")[1:] if b.startswith("# myplug.py"))
    return block.split("```")[0]


def test_the_guides_plugin_example_runs_on_a_dask_cluster_as_in_loky_workers(tmp_path):
    """A fresh coordinator process and a real scheduler with two worker processes: Dask's upload imports the
    module and then reloads it, which registers everything twice; the records equal loky's."""
    distributed = pytest.importorskip("distributed")
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "myplug.py").write_text(guide_plugin())
    exp = folder / "guide.toml"
    exp.write_text(GUIDE_EXPERIMENT)
    code = "import sys; from globalcoop.cli import main; sys.exit(main(sys.argv[1:]))"

    def run(out, *extra):
        proc = subprocess.run(
            [sys.executable, "-c", code, "run", str(exp), "--out", str(out), "--quiet", *extra],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        recs = read_runs(out / "runs.jsonl")
        assert len(recs) == 4 and all(r["error"] is None for r in recs), recs
        return {(r["guess"], r["seed"]): (r["fun"], r["nfev"], r["x"]) for r in recs}

    from globalcoop.optimize.registry import REGISTRY
    from globalcoop.robots.scenario import _GUESSES, _SCENARIOS

    before = [(r, dict(r._items)) for r in (REGISTRY, _SCENARIOS, _GUESSES)]
    try:
        with distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster:
            on_dask = run(tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    finally:  # the scheduler runs in this process, and Dask's upload imports the plugin there too
        for registry, items in before:
            registry._items = items
    assert on_dask == run(tmp_path / "loky")


def test_a_run_directory_is_self_contained(tmp_path):
    exp = setup(tmp_path, 1)
    out = tmp_path / "out"
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    # the experiment's folder is gone; a fresh interpreter that never imported the plugin reports and validates
    moved = tmp_path / "elsewhere"
    (tmp_path / "exp").rename(moved)
    (moved / "filed.toml").unlink()
    code = (
        "import sys; from globalcoop.cli import main; "
        f"sys.exit(main(['report', {str(out)!r}]) or main(['validate', {str(out)!r}, '--trials', '20']))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    # the plugin's file moved: its guess cannot be imported again, which is a warning, not a failure
    assert proc.returncode == 0, proc.stderr
    assert (out / "trajectories_filed.png").exists() and (out / "trajectories_plug-pair.png").exists()
    table = (out / "validation.csv").read_text()
    assert "filed," in table and "plug-pair," in table


def test_a_missing_or_broken_plugin_is_one_line(tmp_path, capsys):
    exp = setup(tmp_path, 1)
    exp.write_text(exp.read_text().replace('plugins = ["myplug"]', 'plugins = ["nosuchplug"]'))
    assert main(["run", str(exp), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nosuchplug" in err[0] and "plugins" in err[0]
    (tmp_path / "exp" / "broken.py").write_text("raise RuntimeError('plugin bug')\n")
    exp.write_text(exp.read_text().replace('plugins = ["nosuchplug"]', 'plugins = ["broken"]'))
    assert main(["run", str(exp), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plugin bug" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("plugin", "code", "said"),
    [
        ("quits", "import sys\nsys.exit(0)\n", "called sys.exit(0)"),  # not a silent success
        ("..", None, "not a module name"),  # never the folder above
        ("json", "X = 1\n", "would be shadowed"),  # a file beside the experiment named like the standard library
        (
            "badpair",
            "import globalcoop as gc\ngc.register_scenario('none-pair', lambda: None, replace=True)\n",
            "returned NoneType, not a Scenario",
        ),
        (
            "raisepair",
            "import globalcoop as gc\ngc.register_scenario('raise-pair', lambda: 1 / 0, replace=True)\n",
            "factory raised ZeroDivisionError",
        ),
    ],
)
def test_a_plugin_that_exits_shadows_or_returns_nonsense_is_one_line(tmp_path, capsys, plugin, code, said):
    folder = tmp_path / "exp"
    folder.mkdir()
    if code is not None:
        (folder / f"{plugin}.py").write_text(code)
    scenario = {"badpair": "none-pair", "raisepair": "raise-pair"}.get(plugin, "case1")
    exp = folder / "e.toml"
    exp.write_text(
        f'[experiment]\nname = "e"\nplugins = ["{plugin}"]\nscenarios = ["{scenario}"]\nmethods = ["sa"]\n'
        "seeds = 1\nbudget = 20\n"
    )
    assert main(["run", str(exp), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0] and "Traceback" not in err[0], err
    assert not (tmp_path / "o").exists()


def test_a_changed_plugin_sets_its_old_records_aside(tmp_path, capsys):
    exp = setup(tmp_path, 1)
    out = tmp_path / "o"
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    plug = tmp_path / "exp" / "myplug.py"
    plug.write_text(plug.read_text().replace('__version__ = "1.2.3"', '__version__ = "1.2.4"'))
    sys.modules.pop("myplug")  # as a new command would: a fresh interpreter imports the edited file
    capsys.readouterr()
    assert main(["run", str(exp), "--out", str(out), "--quiet"]) == 0
    said = capsys.readouterr()
    assert "12 recorded run(s)" in said.err and "plugin 'myplug' changed: version 1.2.3 -> 1.2.4" in said.err
    assert "12 run(s) done now" in said.out
    assert {r["versions"]["plugin:myplug"] for r in check(out)} == {"1.2.4"}  # each record names its version


def test_a_plugin_imported_again_registers_again_as_daskss_upload_does(tmp_path, monkeypatch):
    import importlib

    strict = textwrap.dedent(PLUGIN).replace(", replace=True", "")
    for a, b in (("random-search", "strict-search"), ("plug-pair", "strict-pair"), ("slow-straight", "strict-guess")):
        strict = strict.replace(f'"{a}"', f'"{b}"')
    (tmp_path / "strictplug.py").write_text(strict)
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("strictplug")  # registers without replace=True
    try:
        importlib.reload(mod)  # what distributed's upload_file does after importing: no "already registered"
    finally:
        from globalcoop.optimize.registry import REGISTRY
        from globalcoop.robots.scenario import _GUESSES, _SCENARIOS

        REGISTRY.remove("strict-search")
        _SCENARIOS.remove("strict-pair")
        _GUESSES.remove("strict-guess")
        sys.modules.pop("strictplug", None)
