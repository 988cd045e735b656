"""COCO's suites through the harness: f_opt by COCO's own rule, logs that cocopp reads with the same runtimes as the
report's, subsets of a grid, counterparts, and the suite tables."""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import globalcoop as gc
from globalcoop._io import file_part
from globalcoop.cli import main
from globalcoop.optimize.ecosystem import bbob_fopt
from globalcoop.report import load_runs
from globalcoop.report.stats import reference_costs, runtimes
from globalcoop.report.suite import (
    BBOB_GROUPS,
    BEST_2009,
    _best_2009,
    best_2009_rows,
    best_2009_runtimes,
    counterparts_table,
    suite_markdown,
    suite_table,
)

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"


def test_bbob_fopt_is_the_value_at_each_functions_optimum(tmp_path, monkeypatch):
    pytest.importorskip("cocoex")
    monkeypatch.chdir(tmp_path)  # cocoex writes the optimum's location into the working directory
    for f in range(1, 25):
        for i in (1, 2, 3, 71):
            for d in (2, 10):
                p = gc.get_problem(f"coco:bbob_f{f:03d}_i{i:02d}_d{d:02d}").coco
                p._best_parameter("print")
                xopt = np.atleast_1d(np.loadtxt("._bbob_problem_best_parameter.txt"))
                assert p(xopt) == pytest.approx(bbob_fopt(f, i), abs=1e-8), (f, i, d)
                assert p(np.full(d, 0.5)) > bbob_fopt(f, i)  # the least value, not any value
    assert gc.get_problem("coco:bbob_f001_i01_d02").target == 79.48
    assert gc.get_problem("coco:bbob-constrained_f001_i01_d02").target is None  # no rule: the best run is used


def _quiet_cocopp():
    with warnings.catch_warnings():  # cocopp looks for its online archives on import
        warnings.simplefilter("ignore")
        import cocopp.pproc

    return cocopp.pproc


def test_cocopp_reads_the_logs_with_the_reports_runtimes(tmp_path):
    pytest.importorskip("cocoex")
    pytest.importorskip("cocopp")
    exp = gc.Experiment(
        name="log",
        problems=["coco:bbob_f001,003,008_i01-02_d02"],
        seeds=1,
        budget_per_dim=150,
        methods=["scipy:dual_annealing", "cmaes"],
        coco_log=True,
    )
    out = tmp_path / "o"
    gc.run_experiment(exp, out, quiet=True)
    df = load_runs(out)
    ref = reference_costs(df)["reference"]
    precisions = [10.0**k for k in (1, 0, -1, -2, -3, -5, -7)]
    pproc = _quiet_cocopp()
    for method, batch in (("scipy:dual_annealing", 1), ("cmaes", 4 + int(3 * np.log(2)))):
        sets = pproc.DataSetList(str(out / "coco" / file_part(method)))
        assert sorted(ds.funcId for ds in sets) == [1, 3, 8]
        for ds in sets:
            runs = df[(df.method == method) & df.scenario.str.contains(f"_f{ds.funcId:03d}_")]
            order = {f"coco:bbob_f{ds.funcId:03d}_i{i:02d}_d02": k for k, i in enumerate(ds.instancenumbers)}
            runs = runs.sort_values("scenario", key=lambda s: s.map(order))  # in cocopp's order of its runs
            ours = runtimes(runs, ref, precisions)  # (runs, targets)
            theirs = np.array(ds.detEvals(precisions)).T  # (runs, targets), NaN where not reached
            theirs = np.where(np.isnan(theirs), np.inf, theirs)
            assert np.array_equal(np.isinf(ours), np.isinf(theirs)), (method, ds.funcId)
            reached = np.isfinite(ours)
            # one evaluation a call: the same evaluation; a batch is counted when it is spent, COCO counts its rows
            assert np.all(ours[reached] >= theirs[reached]) and np.all(ours[reached] - theirs[reached] < batch)
            if batch == 1:
                assert np.array_equal(ours, theirs)
                # hence the same runtime ECDF at every budget
                for b in (10, 50, 150, 300):
                    assert np.mean(ours <= b) == np.mean(theirs <= b)


def test_subsets_counterparts_and_a_shrunk_grid(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(
        '[experiment]\nname = "s"\nproblems = ["coco:bbob_f001-002_i01_d02", "pymoo:ackley"]\n'
        'methods = ["sa", "de", "cmaes"]\nseeds = 2\nbudget = 120\nbaseline = "de"\n'
        '[experiment.subsets]\ncmaes = ["coco:bbob_f002_i01_d02"]\n'
        '[experiment.counterparts]\nsa = "de"\n'
    )
    exp = gc.load_experiment(f)
    grid = exp.grid()
    assert {(s.scenario, s.seed) for s in grid if s.method == "cmaes"} == {
        ("coco:bbob_f002_i01_d02", s) for s in exp.seeds
    }
    assert len(grid) == 2 * 3 * 2 + 2
    out = tmp_path / "o"
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    assert main(["report", str(out)]) == 0  # the experiment's baseline, without --baseline
    md = (out / "report.md").read_text()
    assert "Baseline: `de`" in md and "## Counterparts" in md and "## Suites" in md
    cp = pd.read_csv(out / "counterparts.csv")
    assert set(cp["method"]) == {"sa"} and cp["pairs"].sum() == 3 * 2
    # the grid shrinks: cmaes leaves; its records are set aside, not lost, and nothing else runs
    f.write_text(
        f.read_text().replace('"sa", "de", "cmaes"', '"sa", "de"').replace('cmaes = ["coco:bbob_f002_i01_d02"]', "")
    )
    capsys.readouterr()
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    said = capsys.readouterr()
    assert "2 recorded run(s) whose cell changed or left the experiment set aside" in said.err
    assert "0 run(s) done now" in said.out
    assert "cmaes" not in set(load_runs(out)["method"])
    aside = next(out.glob("runs.jsonl.changed-*"))
    assert aside.read_text().count('"cmaes"') == 2


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('baseline = "slsqp"', "baseline"),  # not a method of the experiment
        ("baseline = 3", "baseline"),
        ('[experiment.counterparts]\nsa = "nope"', "counterparts"),
        ('[experiment.counterparts]\nsa = "sa"', "counterparts"),
        ('counterparts = ["sa"]', "counterparts"),
        ('[experiment.subsets]\ncmaes = ["pymoo:ackley"]', "subsets"),  # cmaes is no method here
        ('[experiment.subsets]\nsa = ["pymoo:rastrigin"]', "subsets"),  # not a problem of the experiment
        ('[experiment.subsets]\nsa = ["coco:bbob_f001-030_i01_d02"]', "subsets"),  # a range past bbob's 24
        ("[experiment.subsets]\nsa = []", "subsets"),
        ('coco_log = "yes"', "coco_log"),
    ],
)
def test_bad_new_fields_are_one_line_before_anything_runs(tmp_path, capsys, text, field):
    f = tmp_path / "bad.toml"
    body = '[experiment]\nname = "bad"\nproblems = ["pymoo:ackley"]\nmethods = ["sa", "de"]\nseeds = 1\nbudget = 10\n'
    f.write_text(body + text + "\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"field '{field}" in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def _records(method: str, precisions: list[float], budget: int = 100) -> list[dict]:
    """Runs of ``method`` on bbob f1 (f_opt 79.48), one a seed, ending at ``79.48 + precision``."""
    out = []
    for seed, p in enumerate(precisions):
        fun = 79.48 + p
        out.append(
            {
                "experiment": "x",
                "scenario": "coco:bbob_f001_i01_d02",
                "guess": "start",
                "method": method,
                "constraints": "own",
                "seed": seed,
                "fun": fun,
                "feasible": True,
                "nfev": budget,
                "budget": budget,
                "history": [[1, 79.48 + 100.0], [budget // 2, fun]],
                "error": None,
                "target": 79.48,
                "wall_time": 0.1,
                "initial_cost": 179.48,
            }
        )
    return out


def test_suite_and_counterparts_tables_on_known_runs():
    df = gc.report.runs_frame(
        _records("a", [1e-9, 1e-4, 10.0]) + _records("b", [1e-9, 1e-4, 10.0]) + _records("c", [1.0, 1.0, 1e3])
    )
    t = suite_table(df).set_index(["group", "method"])
    # a: one run reaches all 51 targets, one the 31 down to 1e-4 (10^2 ... 10^-4), one the 6 down to 10
    assert t.loc[("1 separable", "a"), "solved"] == pytest.approx((51 + 31 + 6) / (3 * 51))
    # by a tenth of the budget each run has only its first point, 100 above f_opt: the first of the 51 targets
    assert t.loc[("1 separable", "a"), "solved_early"] == pytest.approx(1 / 51)
    assert t.loc[("1 separable", "a"), "median_log10_precision"] == pytest.approx(-4.0)
    assert "all" not in t.index.get_level_values("group")  # one group: no total beside it
    cp = counterparts_table(df, {"a": "b", "c": "a"}).set_index("method")
    assert cp.loc["a", "ties"] == 3 and cp.loc["a", "p_value"] == 1.0 and cp.loc["a", "verdict"] == "indistinguishable"
    assert cp.loc["c", "higher"] == 3 and cp.loc["c", "lower"] == 0  # c ends farther from f_opt on every pair
    assert BBOB_GROUPS[1] == cp.loc["a", "group"]


def test_best_2009_is_cocos_published_ceiling():
    """COCO's own ECDFs of its best-2009 virtual best at 1,000 x d: 0.95 / 0.77 / 0.73 / 0.68 of the pairs."""
    pytest.importorskip("cocopp")
    art = best_2009_runtimes([2, 5, 10, 20])
    assert art.groupby("dimension").function.nunique().tolist() == [24] * 4
    # targets are nested: a smaller precision never takes fewer evaluations
    for _, g in art.groupby(["function", "dimension"]):
        a = g.sort_values("precision", ascending=False)["art"].to_numpy()
        assert np.all(np.diff(a[np.isfinite(a)]) >= 0) and np.all(np.isinf(a[np.argmax(np.isinf(a)) :])) | (
            not np.isinf(a).any()
        )
    rows = best_2009_rows(art, {d: 1000 * d for d in (2, 5, 10, 20)}).set_index(["dimension", "group"])
    assert [round(rows.loc[(d, "all"), "solved"], 2) for d in (2, 5, 10, 20)] == [0.95, 0.77, 0.73, 0.68]
    assert all(rows.loc[(d, "all"), "solved_early"] < rows.loc[(d, "all"), "solved"] for d in (2, 5, 10, 20))
    assert (rows.runs == 0).all() and set(rows.method) == {BEST_2009}


def test_the_reference_row_comes_first_and_without_cocopp_there_is_none(monkeypatch):
    pytest.importorskip("cocopp")
    df = gc.report.runs_frame(_records("a", [1e-9, 1e-9, 1e-9]))
    ref = best_2009_rows(best_2009_runtimes([2]), {2: 100}, functions={2: {1}})
    assert list(ref.group) == ["1 separable"]  # the functions run, and no total of one group
    t = pd.concat([suite_table(df), ref], ignore_index=True)
    table = suite_markdown(t)
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("| method")]
    assert rows[0].startswith(f"| *{BEST_2009}* |") and rows[1].startswith("| a |")  # first, though a is ahead
    monkeypatch.setitem(sys.modules, "cocopp", None)  # as if the optional extra were not installed
    _best_2009.cache_clear()
    try:
        assert best_2009_runtimes([2]) is None
    finally:
        _best_2009.cache_clear()


def test_the_committed_study_loads_with_its_plugin():
    exp = gc.load_experiment(EXPERIMENTS / "bbob.toml")
    assert set(exp.counterparts.values()) <= set(exp.methods) and exp.coco_log
    ng = {s.scenario for s in exp.grid() if s.method == "nevergrad:NGOpt"}
    assert len(ng) == 24 and all("_i01_d05" in p for p in ng)
    assert exp.budget_of(next(s for s in exp.grid() if s.scenario.endswith("_d20"))) == 20_000


def test_dual_annealing_through_the_harness_is_scipys_own_run():
    pytest.importorskip("cocoex")
    import sys

    sys.path.insert(0, str(EXPERIMENTS))
    try:
        import raw_libraries  # noqa: F401  (registers raw:*)
    finally:
        sys.path.remove(str(EXPERIMENTS))
    for pid in ("coco:bbob_f003_i01_d05", "coco:bbob_f015_i02_d02"):
        a = gc.minimize(gc.get_problem(pid), "scipy:dual_annealing", budget=1500, seed=4)
        b = gc.minimize(gc.get_problem(pid), "raw:dual_annealing", budget=1500, seed=4)
        assert a.fun == b.fun and np.array_equal(a.x, b.x) and a.nfev == b.nfev and a.history == b.history
        assert math.isfinite(a.fun)
