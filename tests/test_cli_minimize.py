"""One run from the shell (``globalcoop minimize``), a method's options (``globalcoop methods NAME``), did-you-mean."""

from __future__ import annotations

import json

import pytest
from oracle import oracle_cost, oracle_strictly_feasible

import globalcoop as gc
from globalcoop.cli import main


def test_minimize_prints_a_strictly_feasible_result_and_writes_its_record(tmp_path, capsys):
    out = tmp_path / "one.json"
    stale = tmp_path / ".one.json.999999999.abc.tmp"  # what a minimize --out killed while writing leaves (issue 36)
    stale.write_text("{")
    assert main(["minimize", "case1", "cmaes", "--budget", "2000", "--seed", "1", "--out", str(out)]) == 0
    assert not stale.exists()  # swept: no process 999999999 is alive
    text = capsys.readouterr().out
    assert "feasible = True" in text and "nfev = " in text
    rec = json.loads(out.read_text())
    sc = gc.get_scenario("case1")
    assert rec["feasible"] and oracle_strictly_feasible(sc, rec["x"])  # the oracle's own per-constraint test
    assert rec["fun"] == pytest.approx(oracle_cost(sc, rec["x"]), abs=1e-8) and rec["nfev"] <= 2000


def test_minimize_takes_options_as_toml_values(capsys):
    assert (
        main(
            [
                "minimize",
                "pymoo:g6",
                "de-best1bin",
                "--budget",
                "600",
                "--option",
                "popsize=8",
                "--option",
                "strategy='rand1bin'",
            ]
        )
        == 0
    )
    assert "feasible = True" in capsys.readouterr().out
    assert (
        main(
            ["minimize", "pymoo:g6", "de", "--budget", "1500", "--option", "variant='jso'", "--option", "init_size=3.5"]
        )
        == 0
    )
    assert "feasible = True" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["minimize", "case1", "CMAES", "--budget", "10"], "did you mean 'cmaes'"),
        (["minimize", "case1", "cmaes", "--budget", "10", "--option", "sigma0"], "--option"),
        (["minimize", "case1", "cmaes", "--budget", "10", "--option", "sigmaa=0.1"], "sigmaa"),
        (["minimize", "nothing-here", "cmaes", "--budget", "10"], "unknown"),
        (["methods", "cmaez"], "did you mean 'cmaes'"),
        (["methods", ""], "expected a method's name"),  # issue 36: an empty name listed every method
        (
            ["minimize", "case1", "cmaes", "--budget", "10", "--option", "sigma0=0.1", "--option", "sigma0=0.2"],
            "'sigma0' given twice",
        ),
        (["minimize", "case1", "cmaes", "--budget", "10", "--out", ""], "--out: expected a file name"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err


def test_methods_name_lists_options_defaults_and_their_sources(capsys):
    assert main(["methods", "cmaes"]) == 0
    text = capsys.readouterr().out
    for name, default in (("popsize", "None"), ("sigma0", "0.055"), ("restarts", "'bipop'"), ("active", "True")):
        assert f"  {name} (" in text and f"= {default}" in text
    assert "tuned on training instances" in text  # where sigma0's default comes from
    info = {o.name: o for o in gc.method_options("cmaes")}
    assert info["sigma0"].default == 0.055 and info["sigma0"].allowed == "(0, 1]"
    assert info["restarts"].allowed == "one of 'bipop', 'ipop', 'none'"
    assert gc.method_options("cmaes-ipop")[2].default == "ipop"  # the former cmaes, by name
    for name in ("de", "ga", "sa"):  # the defaults chosen on data say on which: bbob's training instances
        assert main(["methods", name]) == 0
        assert "bbob" in capsys.readouterr().out


def test_every_method_has_its_options_listed():
    for name in gc.methods():
        for o in gc.method_options(name):
            assert o.name and o.type


def test_de_says_in_its_own_words_that_the_budget_stopped_it():
    r = gc.minimize(gc.get_scenario("case1"), "de", budget=500, seed=0)
    assert "callback" not in r.message and "budget" in r.message


@pytest.mark.parametrize("method", [m for m in gc.methods() if gc.optimize.method_spec(m).available()])
def test_every_method_says_in_the_projects_words_when_the_budget_stopped_it(method):
    r = gc.minimize(lambda X: (X**2).sum(axis=1), method, bounds=([-1.0] * 3, [2.0] * 3), budget=40, seed=0)
    if r.status == gc.Status.BUDGET_EXHAUSTED:
        assert "budget" in r.message, r.message
