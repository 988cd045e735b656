"""Problem families and best-known targets: determinism, coverage, acceptance rules, shipped records."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from oracle import oracle_cost, oracle_strictly_feasible

import globalcoop as gc
from globalcoop.cli import main
from globalcoop.robots.targets import best_known_names, best_known_table, check_record
from globalcoop.robots.testbed import FAMILIES, instance, parse_instance_name

FIRST = {f: gc.instances(f, 6, split="test") + gc.instances(f, 6, split="train") for f in gc.families()}


def test_families_are_listed_and_cover_two_to_six_robots():
    assert set(gc.families()) == set(FAMILIES) and len(gc.families()) >= 4
    lo = min(FAMILIES[f].robots[0] for f in FAMILIES)
    hi = max(FAMILIES[f].robots[1] for f in FAMILIES)
    assert (lo, hi) == (2, 6)
    seen = {sc.n_robots for scs in FIRST.values() for sc in scs}
    assert seen == {2, 3, 4, 5, 6}
    assert len({sc.n_segments for scs in FIRST.values() for sc in scs}) >= 4
    assert any(len(set(sc.segment_durations)) > 1 for scs in FIRST.values() for sc in scs)  # uneven segments
    assert len({round(float(h), 6) for scs in FIRST.values() for sc in scs for h in sc.starts[:, 2]}) > 50


@pytest.mark.parametrize("family", list(FAMILIES))
def test_instances_are_deterministic_and_independent_of_count(family):
    a = gc.instances(family, 4, seed=0)
    b = gc.instances(family, 2, seed=0)
    assert [s.to_dict() for s in a[:2]] == [s.to_dict() for s in b]
    assert a[3].to_dict() == instance(family, 3).to_dict() == gc.get_scenario(f"{family}-test-3").to_dict()
    other = gc.instances(family, 2, seed=1)
    assert other[0].name == f"{family}-test-0-s1" and other[0].to_dict() != dict(a[0].to_dict(), name=other[0].name)
    train = gc.instances(family, 2, split="train")
    assert all(t.to_dict()["robots"] != s.to_dict()["robots"] for t, s in zip(train, b, strict=True))


@pytest.mark.parametrize("family", list(FAMILIES))
def test_every_instance_has_a_strictly_feasible_straight_guess(family):
    for sc in FIRST[family][:4]:
        assert "straight" in sc.guess_names()
        U = sc.initial_guess("straight")
        assert oracle_strictly_feasible(sc, U)  # lands on every goal, within limits, apart at every ranging
        assert gc.CostEvaluator(sc).cost(U) == pytest.approx(oracle_cost(sc, U), abs=1e-8)


def _crosses(p, q, a, b):
    def side(u, v, w):
        return np.sign((v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0]))

    return side(p, q, a) != side(p, q, b) and side(a, b, p) != side(a, b, q)


def test_crossing_goals_make_paths_cross():
    crossed = 0
    for sc in FIRST["crossing"]:
        s, g = sc.starts[:, :2], sc.goals
        n = sc.n_robots
        crossed += any(_crosses(s[i], g[i], s[j], g[j]) for i in range(n) for j in range(i + 1, n))
    assert crossed >= len(FIRST["crossing"]) // 2


def test_instance_names_and_ranges():
    assert parse_instance_name("line-train-2") == [("line", "train", 2, 0)]
    assert parse_instance_name("line-test-1..3-s7") == [("line", "test", i, 7) for i in (1, 2, 3)]
    assert parse_instance_name("case1") is None and parse_instance_name("nosuch-test-1") is None
    with pytest.raises(ValueError, match="range"):
        parse_instance_name("line-test-3..1")


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="family"):
        gc.instances("nosuch", 2)
    for bad in (["line"], ("nosuch", 0)):  # issue 36: a list gave a TypeError, none asked for an empty list
        with pytest.raises(ValueError, match="family: unknown"):
            gc.instances(*(bad if isinstance(bad, tuple) else (bad, 1)))
    with pytest.raises(ValueError, match="split"):
        gc.instances("line", 2, split="validation")
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="count"):
            gc.instances("line", bad)
    with pytest.raises(ValueError, match="seed"):
        gc.instances("line", 1, seed=-3)
    with pytest.raises(ValueError, match="crossing-test-0"):
        gc.get_scenario("crossing-tset-0")


def test_experiment_files_name_family_instances(tmp_path):
    from globalcoop.experiment import load_experiment

    f = tmp_path / "fam.toml"
    f.write_text(
        '[experiment]\nscenarios = ["case1", "line-test-0..2", "crossing-train-4"]\n'
        'methods = ["sa"]\nconstraints = ["repair"]\nseeds = 1\nbudget = 50\n'
    )
    exp = load_experiment(f)
    assert list(exp.scenarios) == ["case1", "line-test-0", "line-test-1", "line-test-2", "crossing-train-4"]
    assert exp.scenarios["line-test-1"].to_dict() == gc.get_scenario("line-test-1").to_dict()
    f.write_text(f.read_text().replace("line-test-0..2", "line-test-2..0"))
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------- best-known
def test_shipped_best_known_values_are_true_and_strictly_feasible():
    table = best_known_table()
    assert {"case1", "case2"} <= set(best_known_names())
    for name, rec in table.items():
        sc = gc.get_scenario(name)
        check_record(name, rec, sc)  # the record was made for this very scenario definition
        cost, U = gc.best_known(name)
        assert U.shape == (sc.dim,) and not U.flags.writeable
        assert cost == pytest.approx(oracle_cost(sc, U), abs=1e-8)
        assert oracle_strictly_feasible(sc, U)


def test_paper_best_known_targets():
    assert gc.best_known("case1")[0] <= -57.85
    assert gc.best_known("case2")[0] <= -57.72


def test_unknown_best_known_is_a_value_error():
    with pytest.raises(ValueError, match="nosuch"):
        gc.best_known("nosuch")


# ------------------------------------------------------------ committed results
RESULTS = Path(__file__).resolve().parents[2] / "results"


@pytest.mark.parametrize("experiment", ["paper", "heldout"])
def test_every_committed_record_marked_feasible_is_strictly_feasible(experiment):
    path = RESULTS / experiment / "runs.jsonl"
    if not path.exists():
        pytest.skip(f"{path} is not committed")
    recs = [json.loads(line) for line in path.read_text().splitlines()]
    feasible = [r for r in recs if r["feasible"]]
    assert len(feasible) >= 0.9 * len(recs)
    by_scenario: dict[str, list[dict]] = {}
    for r in feasible:
        by_scenario.setdefault(r["scenario"], []).append(r)
    for name, rs in by_scenario.items():
        sc = gc.get_scenario(name)
        # every record, with the compiled evaluator in one batch (itself checked against the oracle elsewhere)
        ev = gc.TrajectoryProblem(sc, "penalty").evaluate(np.array([r["x"] for r in rs], dtype=float))
        bad = [(r["method"], r["seed"]) for r, ok in zip(rs, ev.feasible, strict=True) if not ok]
        assert not bad, (name, bad[:3])
        np.testing.assert_allclose(ev.cost, [r["fun"] for r in rs], rtol=0, atol=1e-8)
        # and every fourth one with the plain step-by-step oracle of the paper's equations
        for r in rs[::4]:
            U = np.asarray(r["x"], dtype=float)
            assert oracle_strictly_feasible(sc, U), (name, r["method"], r["seed"])
            assert r["fun"] == pytest.approx(oracle_cost(sc, U), abs=1e-8)


def committed(experiment: str) -> list[dict]:
    path = RESULTS / experiment / "runs.jsonl"
    if not path.exists():
        pytest.skip(f"{path} is not committed")
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_the_paper_grid_has_fifteen_seeds_in_every_cell_every_project_method_and_the_peers():
    cells: dict[tuple, set] = {}
    for r in committed("paper"):
        cells.setdefault((r["scenario"], r["guess"], r["method"], r["constraints"]), set()).add(r["seed"])
    assert min(len(s) for s in cells.values()) >= 15
    methods = {k[2] for k in cells}
    assert {"nevergrad:NGOpt", "nevergrad:CMA", "pygmo:pso", "scipy:dual_annealing"} <= methods
    # the project's own methods: registered by its own modules (tests and plugins register others)
    specs = (gc.optimize.method_spec(m) for m in gc.methods())
    own = {s.name for s in specs if s.library == "globalcoop" and s.solve.__module__.startswith("globalcoop.")}
    assert len(own) == 22 and own <= methods
    assert {k[3] for k in cells} == {"repair", "penalty"}


def test_the_heldout_experiment_covers_ten_test_instances_with_five_seeds():
    seeds: dict[tuple, set] = {}
    for r in committed("heldout"):
        seeds.setdefault((r["scenario"], r["method"]), set()).add(r["seed"])
    instances = {k[0] for k in seeds}
    assert len(instances) >= 10 and all("-test-" in s for s in instances)
    assert min(len(s) for s in seeds.values()) >= 5


def test_every_family_draws_twenty_instances_under_every_seed_from_0_to_9():
    """Issue 36: crossing-test-3-s1 raised, blaming the noise levels, where its layout had no finite straight cost;
    such a draw is now drawn again like any other refused one (draws that were accepted are unchanged)."""
    for family in gc.families():
        for seed in range(10):
            names = [sc.name for sc in gc.instances(family, 20, seed=seed)]
            assert len(set(names)) == 20
    assert gc.instances("crossing", 5, seed=1)[3].name == "crossing-test-3-s1"
