"""Experiments over any catalogue: problems of every kind in one file, the same experiment from Python, the report
without the trajectory baseline."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import globalcoop as gc
from globalcoop._io import file_part
from globalcoop.catalogue import expand_problem_names
from globalcoop.cli import main
from globalcoop.experiment import read_runs

ANY = """
[experiment]
name = "any"
problems = ["case1", "crossing-test-0", "coco:bbob_f008_i01_d05", "pymoo:ackley"]
methods = ["cmaes", "de"]
seeds = 2
budget = 300
"""
FIELDS = ("scenario", "guess", "method", "constraints", "seed", "fun", "x", "nfev", "history", "feasible")


def same(records):
    return sorted(tuple(json.dumps(r[k]) for k in FIELDS) for r in records)


def test_one_file_runs_resumes_and_reports_problems_of_every_kind(tmp_path, capsys):
    pytest.importorskip("cocoex")
    f = tmp_path / "any.toml"
    f.write_text(ANY)
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    recs = read_runs(out / "runs.jsonl")
    assert len(recs) == 16
    kinds = {r["scenario"]: (r["guess"], r["constraints"]) for r in recs}
    assert kinds["case1"] == ("straight", "repair") and kinds["pymoo:ackley"] == ("start", "own")
    assert all(r["error"] is None and r["feasible"] for r in recs)
    ackley = [r for r in recs if r["scenario"] == "pymoo:ackley"]
    assert all(r["target"] == 0.0 for r in ackley)  # pymoo's known optimum travels with the record
    capsys.readouterr()
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0  # resume: nothing left to run
    assert "0 run(s) done now, 16 already recorded" in capsys.readouterr().out
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "trajectories_case1.png" in md and "trajectories_pymoo" not in md  # paths only for trajectories
    assert (out / f"convergence_{file_part('pymoo:ackley')}.png").exists()  # a file name without the colon
    # the same experiment built in Python gives the same records
    exp = gc.Experiment(
        name="any",
        problems=["case1", "crossing-test-0", "coco:bbob_f008_i01_d05", "pymoo:ackley"],
        methods=["cmaes", "de"],
        seeds=2,
        budget=300,
    )
    assert exp.fingerprint == gc.load_experiment(f).fingerprint
    gc.run_experiment(exp, tmp_path / "py", quiet=True)
    assert same(read_runs(tmp_path / "py" / "runs.jsonl")) == same(recs)


def test_scenarios_alone_keep_their_fingerprint(tmp_path):
    a = tmp_path / "a.toml"
    a.write_text(
        '[experiment]\nname = "x"\nscenarios = ["case1"]\nmethods = ["sa"]\nconstraints = ["repair"]\n'
        "seeds = 2\nbudget = 50\n"
    )
    b = tmp_path / "b.toml"
    b.write_text('[experiment]\nname = "x"\nproblems = ["case1"]\nmethods = ["sa"]\nseeds = 2\nbudget = 50\n')
    assert gc.load_experiment(a).fingerprint == gc.load_experiment(b).fingerprint  # constraints default: repair


def test_coco_ranges_expand_in_coco_order():
    names = expand_problem_names("coco:bbob_f001-003_i01-02_d02,05")
    assert len(names) == 12 and names[0] == "coco:bbob_f001_i01_d02" and names[-1] == "coco:bbob_f003_i02_d05"
    assert names[1] == "coco:bbob_f001_i02_d02"
    with pytest.raises(gc.GlobalcoopError, match="range"):
        expand_problem_names("coco:bbob_f003-001_i01_d02")


def run_and_report(tmp_path: Path, name: str, body: str) -> Path:
    """Run the experiment ``[experiment] name = ...`` + ``body`` from the command line and report it; its folder."""
    f = tmp_path / f"{name}.toml"
    f.write_text(f'[experiment]\nname = "{name}"\n{body}')
    out = tmp_path / "o"
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    assert main(["report", str(out)]) == 0
    return out


def test_a_report_without_slsqp_and_with_another_baseline_names_it_everywhere(tmp_path):
    # no slsqp: no baseline, and nothing said of one
    out = run_and_report(tmp_path, "e", 'problems = ["case1"]\nmethods = ["cmaes", "sa"]\nseeds = 2\nbudget = 200\n')
    md = (out / "report.md").read_text()
    assert "slsqp" not in md and "No baseline" in md and "penalty" not in md
    assert main(["report", str(out), "--baseline", "cmaes"]) == 0
    md = (out / "report.md").read_text()
    assert "slsqp" not in md and "vs cmaes" in md and "Baseline: `cmaes`" in md
    head = next(line for line in (out / "summary.md").read_text().splitlines() if line.startswith("| scenario"))
    table = (out / "summary.md").read_text().splitlines()[2:]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in table]
    for i, name in enumerate(c.strip() for c in head.strip("|").split("|")):
        assert any(row[i] for row in cells), f"column {name!r} is empty in every row"


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('problems = ["coco:bbob_f001-003_i01_d07"]', "problems"),  # no dimension 7 in bbob
        ('problems = ["pymoo:no-such-problem"]', "problems"),
        ('problems = ["nothing-by-this-name"]', "problems"),
        ("problems = []", "problems"),
        ('problems = ["pymoo:ackley"]\n[experiment.objective]\nkind = "monte-carlo"', "objective"),
    ],
)
def test_bad_problems_are_one_line_before_anything_runs(tmp_path, capsys, text, field):
    f = tmp_path / "bad.toml"
    body = '[experiment]\nname = "bad"\nmethods = ["sa"]\nseeds = 1\nbudget = 10\n'
    head, _, tail = text.partition("\n[")
    f.write_text(body + head + "\n" + (("[" + tail) if tail else ""))
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"field '{field}'" in err and "Traceback" not in err
    assert not Path(tmp_path / "o").exists()


def test_budgets_may_scale_with_the_dimension(tmp_path):
    pytest.importorskip("cocoex")
    exp = gc.Experiment(
        name="perdim", problems=["coco:bbob_f001_i01_d02,05", "case1"], methods=["sa"], seeds=1, budget_per_dim=10
    )
    assert {s.scenario: exp.budget_of(s) for s in exp.grid()} == {
        "case1": 10 * 18,
        "coco:bbob_f001_i01_d02": 20,
        "coco:bbob_f001_i01_d05": 50,
    }
    gc.run_experiment(exp, tmp_path / "o", quiet=True)
    recs = {r["scenario"]: r for r in read_runs(tmp_path / "o" / "runs.jsonl")}
    assert {k: r["budget"] for k, r in recs.items()} == {
        "case1": 180,
        "coco:bbob_f001_i01_d02": 20,
        "coco:bbob_f001_i01_d05": 50,
    }
    assert all(r["nfev"] <= r["budget"] for r in recs.values())
    with pytest.raises(gc.ExperimentError, match="budget"):
        gc.Experiment(name="x", problems=["case1"], methods=["sa"], seeds=1, budget=10, budget_per_dim=2)


def test_a_report_of_functions_alone_speaks_of_functions_not_robots(tmp_path):
    """Issue 35: no nats, orders of magnitude of det P_m or ln det P_m where no problem is a trajectory's."""
    out = run_and_report(
        tmp_path, "f", 'problems = ["pymoo:ackley", "pymoo:g6"]\nmethods = ["de", "sa"]\nseeds = 2\nbudget = 300\n'
    )
    md = (out / "report.md").read_text()
    assert "nats" not in md and "OoM" not in md and "ln det" not in md and "the cost's own units" in md
    assert "gain [OoM]" not in (out / "summary.md").read_text() or all(
        not cell.strip() for cell in _column(out / "summary.md", "gain [OoM]")
    )


def _column(path: Path, name: str) -> list[str]:
    lines = [line for line in path.read_text().splitlines() if line.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    return [row.strip("|").split("|")[head.index(name)] for row in lines[2:]]


def test_median_curves_only_fall_and_start_where_half_the_runs_are_feasible():
    import numpy as np

    from globalcoop.report.plots import _bands

    rng = np.random.default_rng(0)
    for _ in range(50):  # runs that turn feasible late at a poor value, as a multistart's do
        starts = rng.integers(0, 30, size=7)
        curves = np.array(
            [np.where(np.arange(40) < s, np.nan, np.minimum.accumulate(rng.uniform(0, 100, 40))) for s in starts]
        )
        med, lo, hi = _bands(curves)
        both = np.isfinite(lo) & np.isfinite(med) & np.isfinite(hi)
        assert np.all(lo[both] <= med[both]) and np.all(med[both] <= hi[both])
        ok = np.isfinite(med)
        assert np.all(np.diff(med[ok]) <= 0) and np.all(ok[np.argmax(ok) :])  # falls, once drawn always drawn
        assert ok.sum() == (np.sort(starts)[3] <= np.arange(40)).sum()  # drawn once 4 of 7 runs are feasible


def test_a_misspelt_key_of_an_experiment_file_gets_a_did_you_mean(tmp_path, capsys):
    f = tmp_path / "typo.toml"
    f.write_text('[experiment]\nname = "t"\nproblems = ["case1"]\nmethods = ["sa"]\nseeds = 1\nbuget = 10\n')
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "field 'buget': unknown key (did you mean 'budget'?)" in err
    with pytest.raises(gc.GlobalcoopError, match="did you mean 'methods'"):
        gc.Experiment(name="t", problems=["case1"], method=["sa"], seeds=1, budget=10)


def test_a_coco_range_is_counted_before_it_is_expanded():
    """Issue 36: a range of 10^12 functions was expanded first and exhausted memory."""
    with pytest.raises(gc.GlobalcoopError, match="999,999,999,999 problems, more than 100,000"):
        expand_problem_names("coco:bbob_f1-999999999999_i01_d02")
    with pytest.raises(gc.GlobalcoopError, match="more than 100,000 numbers"):
        expand_problem_names("coco:bbob_f1-5,1-999999999999_i01_d02")
    assert len(expand_problem_names("coco:bbob_f001-024_i01-15_d02,03,05,10,20,40")) == 2160


def test_problems_and_budgets_that_cannot_run_are_refused_when_the_experiment_is_made(tmp_path):
    """Issue 36: a two-objective or mixed-integer COCO problem was accepted and failed (or ran as continuous);
    budget_per_dim reached past the budget cap; a scheduler address was ignored without a backend."""
    pytest.importorskip("cocoex")
    with pytest.raises(gc.GlobalcoopError, match="2 objectives"):
        gc.Experiment(name="x", problems=["coco:bbob-biobj_f01_i01_d02"], methods=["de"], seeds=1, budget=50)
    with pytest.raises(gc.GlobalcoopError, match=r"budget_per_dim.*more than 1e\+09 evaluations a run"):
        gc.Experiment(name="x", problems=["pymoo:ackley"], methods=["de"], seeds=1, budget_per_dim=10**9)
    exp = gc.Experiment(name="x", problems=["pymoo:ackley"], methods=["de"], seeds=1, budget=50)
    with pytest.raises(gc.GlobalcoopError, match="expected an address like"):
        gc.run_experiment(exp, tmp_path / "o", quiet=True, scheduler="bogus")
    assert not (tmp_path / "o").exists()


def test_a_cell_runs_under_its_problems_own_rule_and_its_identity_says_which():
    """Issue 35: each kind keeps its rule; the cells of problems without constraints keep their identity."""
    from globalcoop.experiment.cell import cell_tolerances
    from globalcoop.experiment.spec import RunSpec

    exp = gc.Experiment(name="t", problems=["case1", "pymoo:g6", "pymoo:ackley"], methods=["de"], seeds=1, budget=50)
    tol = {s.scenario: cell_tolerances(exp, s) for s in exp.grid()}
    assert tol["case1"] == {"ineq_tol": 1e-8, "eq_tol": 1e-4}  # the trajectory model's
    assert tol["pymoo:g6"] == {"ineq_tol": 0.0, "eq_tol": 1e-4}  # pymoo's
    assert tol["pymoo:ackley"] == {"ineq_tol": 1e-8, "eq_tol": 1e-4}  # no constraints: the identity it had
    set_all = gc.Experiment(name="t", problems=["pymoo:g6"], methods=["de"], seeds=1, budget=50, ineq_tol=1e-6)
    assert cell_tolerances(set_all, RunSpec("pymoo:g6", "start", "de", "own", set_all.seeds[0])) == {
        "ineq_tol": 1e-6,
        "eq_tol": 1e-4,
    }


def test_a_report_says_the_feasibility_rule_of_each_problem(tmp_path):
    out = run_and_report(tmp_path, "r", 'problems = ["pymoo:g6", "case1"]\nmethods = ["de"]\nseeds = 1\nbudget = 300\n')
    recs = read_runs(out / "runs.jsonl")
    g6 = [r for r in recs if r["scenario"] == "pymoo:g6"]
    assert g6 and all(r["tolerance_rule"] == "G <= 0 (pymoo's rule)" for r in g6)
    assert all(max(r["violations"].values()) <= 0.0 for r in g6 if r["feasible"])
    md = (out / "report.md").read_text()
    assert "Strictly feasible: " in md and "G <= 0 (pymoo's rule) on `pymoo:g6`" in md
    assert "G <= 1e-8, |H| <= 1e-4 (the trajectory model's rule: own units, goals in m) on `case1`" in md


def test_records_made_before_records_stated_their_rule_are_read_by_the_rule_they_were_held_to():
    from globalcoop.report.tables import runs_frame
    from globalcoop.report.write import feasibility_rules

    base = {
        "guess": "start",
        "method": "de",
        "constraints": "own",
        "seed": 1,
        "fun": 1.0,
        "feasible": True,
        "error": None,
    }
    df = runs_frame(
        [
            {**base, "scenario": "coco:bbob_f001_i01_d02", "violations": {}},
            {**base, "scenario": "pymoo:g6", "violations": {"ineq": 0.0}},
            {**base, "scenario": "case1", "violations": {"goal": 0.0}},
        ]
    )
    text = feasibility_rules(df)
    assert "bbob_f001" not in text  # no constraints, no rule
    assert "G <= 1e-8, |H| <= 1e-4 (every problem's rule when the run was recorded) on `pymoo:g6`" in text
    assert "(the trajectory model's rule: own units, goals in m) on `case1`" in text
