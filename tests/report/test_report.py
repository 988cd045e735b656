"""The report: numbers recomputed by hand from a hand-made runs file, statistics with known answers."""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

import globalcoop as gc
from globalcoop import report
from globalcoop.cli import main

C0 = -54.11953189052775  # case1 straight


def rec(method, seed, fun, *, mode="repair", feasible=True, error=None, nfev=1000, wall=2.0, scenario="case1"):
    sc = gc.get_scenario(scenario)
    return {
        "scenario": scenario,
        "guess": "straight",
        "method": method,
        "constraints": mode,
        "seed": seed,
        "fun": fun,
        "feasible": feasible,
        "nfev": nfev,
        "njev": 0,
        "wall_time": wall,
        "x": list(sc.initial_guess("straight")),
        "history": [[1, C0], [nfev, fun]] if fun is not None and feasible else [],
        "error": error,
        "options": {},
        "versions": {},
        "initial_cost": C0,
    }


def hand_made():
    recs = [rec("slsqp", s, -55.0) for s in (1, 2, 3, 4, 5)]
    recs += [rec("cmaes", s, f) for s, f in zip((1, 2, 3, 4, 5), (-56.0, -55.5, -57.0, -55.2, -56.5), strict=True)]
    recs += [rec("ga", 1, -54.5), rec("ga", 2, -58.0, feasible=False), rec("ga", 3, None, feasible=False, error="X: y")]
    return recs


def write_runs(tmp_path, recs):
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    return tmp_path


def test_holm_known_answers():
    np.testing.assert_allclose(report.holm(np.array([0.01, 0.04, 0.03])), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(report.holm(np.array([0.2, np.nan, 0.9])), [0.4, np.nan, 0.9])
    assert report.holm(np.array([0.5, 0.6]))[1] <= 1.0


def test_tests_with_known_answers():
    seeds = [1, 2, 3, 4, 5]
    better = pd.DataFrame({"seed": seeds, "cost": [-2.0, -3.0, -4.0, -5.0, -6.0]})
    base = pd.DataFrame({"seed": seeds, "cost": [-1.0] * 5})
    diff, p, test = report.compare_to_baseline(better, base)
    # all five paired differences negative: exact two-sided Wilcoxon p = 2 / 2^5
    assert test == "wilcoxon" and p == pytest.approx(2 / 32) and diff == -3.0
    # unpaired, complete separation of 3 vs 3: exact two-sided Mann-Whitney p = 2 / C(6, 3)
    a = pd.DataFrame({"seed": [1, 2, 3], "cost": [-3.0, -4.0, -5.0]})
    b = pd.DataFrame({"seed": [7, 8, 9], "cost": [1.0, 2.0, 3.0]})
    diff, p, test = report.compare_to_baseline(a, b)
    assert test == "mannwhitney" and p == pytest.approx(2 / 20) and diff == -6.0
    same = report.compare_to_baseline(base, base)
    assert same[1] == 1.0 and same[0] == 0.0
    exact = report.compare_to_baseline(better, base, exact=True)  # two deterministic methods: exact, untested
    assert exact[0] == -3.0 and math.isnan(exact[1]) and exact[2] == "exact"
    assert report.deterministic("slsqp") and not report.deterministic("cmaes") and not report.deterministic("nope")
    # rounding-level differences are ties, not 5 signed ranks
    noisy = pd.DataFrame({"seed": seeds, "cost": [-2.0, -3.0, -4.0, -5.0, -6.0]})
    tiny = noisy.assign(cost=noisy["cost"] - 1e-13)
    assert report.compare_to_baseline(tiny, noisy)[1] == 1.0


def test_median_difference_interval_by_hand():
    seeds = list(range(15))
    rng = np.random.default_rng(3)
    base = pd.DataFrame({"seed": seeds, "cost": rng.normal(-55.0, 0.1, 15)})
    shift = pd.DataFrame({"seed": seeds, "cost": base["cost"] - 2.0 + rng.normal(0, 0.05, 15)})
    lo, hi = report.median_difference_interval(shift, base)
    d = shift["cost"].to_numpy() - base["cost"].to_numpy()
    assert lo <= np.median(d) <= hi and d.min() <= lo and hi <= d.max() and hi < 0
    assert (lo, hi) == report.median_difference_interval(shift, base)  # deterministic for its seed
    # a constant difference: the interval collapses onto it
    same = pd.DataFrame({"seed": seeds, "cost": base["cost"] + 0.5})
    assert report.median_difference_interval(same, base) == pytest.approx((0.5, 0.5))
    # infeasible runs count as +inf: more than half of them leave the upper end unbounded
    bad = shift.assign(cost=np.where(np.arange(15) < 10, np.inf, shift["cost"]))
    assert report.median_difference_interval(bad, base)[1] == math.inf


def test_instances_table_by_hand(tmp_path, monkeypatch):
    monkeypatch.setattr("globalcoop.robots.targets._table", dict)  # references: the best run of each scenario
    recs = [rec("a", s, f) for s, f in zip((1, 2, 3), (-56.0, -55.0, -54.0), strict=True)]
    recs += [rec("b", s, f) for s, f in zip((1, 2, 3), (-55.9, -55.8, -55.7), strict=True)]
    recs += [rec("a", s, f, scenario="case2") for s, f in zip((1, 2, 3), (-50.0, -50.0, -50.0), strict=True)]
    recs += [rec("b", 1, -51.0, scenario="case2"), rec("b", 2, None, feasible=False, scenario="case2")]
    t = report.instances_table(report.load_runs(write_runs(tmp_path, recs))).set_index("method")
    # case1 reference -56.0: gaps a (0, 1, 2), b (0.1, 0.2, 0.3); case2 reference -51.0: a (1, 1, 1), b (0, inf)
    a, b = t.loc["a"], t.loc["b"]
    assert a.instances == 2 and a.runs == 6 and b.runs == 5 and b.feasible_rate == pytest.approx(4 / 5)
    assert a.median_gap == pytest.approx(1.0) and b.median_gap == pytest.approx(0.2)
    assert a.median_instance_gap == pytest.approx(1.0)  # median of (1, 1)
    assert b.median_instance_gap == math.inf  # case2: median of (0, inf) is inf
    assert a.within == pytest.approx(1 / 6) and b.within == pytest.approx(1 / 5)  # gaps 0 only
    assert a.best_on == 1 and b.best_on == 1  # a on case2 (1 < inf), b on case1 (0.2 < 1)
    assert list(t.index) == ["b", "a"]  # sorted by median gap
    assert a.lower_than_baseline == 0 and math.isnan(a.p_instances)  # no slsqp runs: nothing to compare with
    vs_b = report.instances_table(report.load_runs(tmp_path), baseline="b").set_index("method")
    # median costs, a vs b: case1 -55.0 vs -55.8 (higher), case2 -50.0 vs inf (lower): 2 instances, exact p = 1
    assert vs_b.loc["a"].lower_than_baseline == 1 and vs_b.loc["a"].p_instances == 1.0
    assert math.isnan(vs_b.loc["b"].p_instances)


def test_summary_recomputed_by_hand(tmp_path, monkeypatch):
    monkeypatch.setattr("globalcoop.robots.targets._table", dict)  # no best-known shipped: the best run is reference
    df = report.load_runs(write_runs(tmp_path, hand_made()))
    t = report.summary_table(df).set_index("method")
    cm = np.array([-56.0, -55.5, -57.0, -55.2, -56.5])
    r = t.loc["cmaes"]
    assert r.runs == 5 and r.feasible_rate == 1.0 and r.best == -57.0 and r["median"] == np.median(cm)
    assert r.iqr == pytest.approx(np.quantile(cm, 0.75) - np.quantile(cm, 0.25))
    assert r.improvement_om == pytest.approx((C0 - np.median(cm)) / math.log(10))
    # best any feasible run found: -57.0 (the infeasible -58 does not count); within 0.05: one run
    assert r.success_rate == pytest.approx(1 / 5)
    assert r.vs_baseline_median_diff == pytest.approx(np.median(cm + 55.0))
    assert r.p_value == pytest.approx(2 / 32) and r.test == "wilcoxon"
    g = t.loc["ga"]
    assert g.runs == 3 and g.feasible_rate == pytest.approx(1 / 3) and g.best == -54.5
    assert math.isinf(g["median"]) and g.test == "mannwhitney"  # failed and infeasible runs rank last
    assert t.loc["slsqp"].improvement_om == pytest.approx((C0 + 55.0) / math.log(10))
    assert bool(r.best_in_scenario) and not bool(g.best_in_scenario)
    np.testing.assert_allclose(t["p_holm"].dropna(), report.holm(t["p_value"].dropna().to_numpy()))
    assert r.gap_to_reference == pytest.approx(np.median(cm) + 57.0)
    # with a shipped best-known of -57.06 the reference is it, not the best run: no run within 0.05 of it
    monkeypatch.setattr(
        "globalcoop.report.stats.best_known_for",
        lambda name, definition=None: (-57.06, np.zeros(24)) if name == "case1" else None,
    )
    t2 = report.summary_table(df).set_index("method")
    assert t2.loc["cmaes"].success_rate == 0.0
    assert t2.loc["cmaes"].gap_to_reference == pytest.approx(np.median(cm) + 57.06)


def test_report_files_pictures_and_marks(tmp_path):
    recs = hand_made() + [rec("slsqp", s, -54.0, mode="penalty") for s in (1, 2)]
    write_runs(tmp_path, recs)
    assert main(["report", str(tmp_path)]) == 0
    csv = pd.read_csv(tmp_path / "summary.csv")
    assert len(csv) == 4 and csv["median"].dtype == float
    assert set(csv["method"]) == {"slsqp", "cmaes", "ga"}
    md = (tmp_path / "summary.md").read_text()
    assert "**cmaes** (best)" in md and "infeasible" in md
    assert r"\begin{tabular}" in (tmp_path / "summary.tex").read_text()
    rep = (tmp_path / "report.md").read_text()
    assert rep.index("## Headline") < rep.index("## Summary") and "2 failed or infeasible (ga/repair)" in rep
    for name in ("convergence_case1.png", "ecdf.png", "trajectories_case1.png"):
        img = mpimg.imread(tmp_path / name)
        assert img.shape[0] > 200 and img.shape[1] > 200 and img.std() > 0.01  # drawn, not blank
        assert f"]({name})" in rep


@pytest.mark.parametrize("content", [None, "", '{"scenario": "case1", "meth'])
def test_missing_or_empty_runs_file_exit_2(tmp_path, capsys, content):
    if content is not None:
        (tmp_path / "runs.jsonl").write_text(content)
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "runs.jsonl" in err


def test_best_so_far_is_a_step_function():
    h = [[1, -50.0], [10, -52.0], [100, -53.0]]
    np.testing.assert_array_equal(
        report.best_so_far(h, np.array([1, 5, 10, 99, 100, 1000])), [-50, -50, -52, -52, -53, -53]
    )
    assert np.isnan(report.best_so_far([[5, -1.0]], np.array([1, 4]))).all()


def test_fixed_target_aRT_and_records_by_hand(monkeypatch):
    # one scenario without a shipped best-known value: the reference is the best run, -58.0
    def r(seed, hist, nfev, method="m"):
        return {
            "scenario": "toy",
            "guess": "straight",
            "method": method,
            "constraints": "repair",
            "seed": seed,
            "fun": hist[-1][1],
            "feasible": True,
            "nfev": nfev,
            "njev": 0,
            "wall_time": 1.0,
            "x": [0.0],
            "history": hist,
            "error": None,
            "options": {},
            "versions": {},
            "initial_cost": -50.0,
        }

    recs = [
        r(1, [[1, -50.0], [100, -57.5], [400, -58.0]], 1000),
        r(2, [[1, -50.0], [300, -57.2]], 800),
        r(3, [[1, -50.0]], 500),
    ]
    df = report.runs_frame(recs)
    refs = report.reference_costs(df)
    assert refs.loc["toy", "reference"] == -58.0 and not refs.loc["toy", "record"]
    t = report.fixed_target_table(df, deltas=(1.0, 0.3, 0.01))
    row = t.iloc[0]
    # +1 (<= -57.0): runs 1 and 2 succeed at 100 and 300 evaluations, run 3 spends its 500 in vain
    assert row["succ_1"] == 2 and row["aRT_1"] == pytest.approx((100 + 300 + 500) / 2)
    # +0.3 (<= -57.7): only run 1, at 400; runs 2 and 3 spend 800 and 500
    assert row["succ_0.3"] == 1 and row["aRT_0.3"] == pytest.approx(400 + 800 + 500)
    assert row["succ_0.01"] == 1
    assert report.evaluations_to_target([[1, -50.0]], -51.0) == math.inf
    # a shipped best-known above the best run is a record, and the reference stays the shipped value
    monkeypatch.setattr(
        "globalcoop.report.stats.best_known_for",
        lambda name, definition=None: (-57.9, np.zeros(1)) if name == "toy" else None,
    )
    refs = report.reference_costs(df)
    assert refs.loc["toy", "reference"] == -57.9 and refs.loc["toy", "record"]
    assert "new record" in "\n".join(report.records_markdown(refs))


def _damaged(monkeypatch, **change):
    """The shipped case1 record, changed by ``change`` (None deletes a field), as the only shipped record."""
    from globalcoop import targets

    rec = json.loads(json.dumps(targets._table()["case1"]))
    for k, v in change.items():
        if v is None:
            del rec[k]
        else:
            rec[k] = v
    monkeypatch.setattr(targets, "_table", lambda: {"case1": rec})
    targets._checked.cache_clear()
    return targets


@pytest.mark.parametrize(
    ("change", "said"),
    [
        ({"cost": -60.0}, "recomputed"),  # a lowered cost is no target
        ({"U": [0.1] * 10}, "U has 10 numbers"),
        ({"cost": float("nan")}, "finite"),
        ({"U": None}, "expected the fields cost, U and scenario"),
    ],
)
def test_a_damaged_best_known_record_raises_and_is_never_a_target(monkeypatch, change, said):
    targets = _damaged(monkeypatch, **change)
    try:
        with pytest.raises(ValueError, match=said):
            gc.best_known("case1")
        with pytest.raises(ValueError, match=said):  # the report measures against nothing it cannot check
            report.reference_costs(report.runs_frame(hand_made()))
    finally:
        targets._checked.cache_clear()


def test_a_truncated_best_known_file_is_an_error_not_an_absence(monkeypatch, tmp_path):
    from globalcoop import targets

    monkeypatch.setattr(targets, "_table", targets._table.__wrapped__)
    bad = tmp_path / "globalcoop" / "data"
    bad.mkdir(parents=True)
    (bad / targets.BEST_KNOWN_FILE).write_text('{"case1": {"cost": -57.8')
    monkeypatch.setattr(targets.resources, "files", lambda pkg: tmp_path / "globalcoop")
    with pytest.raises(ValueError, match="unreadable best-known file"):
        report.reference_costs(report.runs_frame(hand_made()))


def test_best_known_is_only_for_its_own_definition_and_the_planned_objective():
    df = report.runs_frame(hand_made())
    assert report.reference_costs(df).loc["case1", "source"] == "best-known"
    noisier = gc.get_scenario("case1").replace(sigma_range=0.5).to_dict()
    refs = report.reference_costs(df, scenarios={"case1": noisier})  # a file scenario named like the built-in
    assert refs.loc["case1", "source"] == "best run" and not refs.loc["case1", "record"]
    mc = report.runs_frame([r | {"objective": "monte-carlo"} for r in hand_made()])
    assert report.reference_costs(mc).loc["case1", "source"] == "best run"


def test_ties_are_shown_as_ties_with_the_digits_that_separate_the_rest(tmp_path):
    """Issue 35: three medians printed 4.0844 and one of them marked best on digits nobody saw."""
    from globalcoop.report.tables import separating_digits

    assert separating_digits(np.array([4.08441, 4.08442, 5.0]), np.array([True, False, False])) == 5
    assert separating_digits(np.array([1.0, 1.0, 2.0]), np.array([True, True, False])) == 4  # a tie may print alike
    assert separating_digits(np.array([1.0, 1.0 + 1e-15]), np.array([True, False]), most=12) == 12  # capped
    recs = [rec("de", s, -55.123458) for s in (1, 2, 3)] + [rec("sa", s, -55.123458) for s in (1, 2, 3)]
    recs += [rec("cmaes", s, -55.123456) for s in (1, 2, 3)]  # -55.1235 and -55.12346 as the tie prints
    write_runs(tmp_path, recs)
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "summary.md").read_text()
    assert "**de** (best)" in md and "**sa** (best)" in md and "**cmaes**" not in md  # the tie, both marked
    assert "-55.123458" in md and "-55.123456" in md  # six decimals tell the tie from cmaes
    tex = (tmp_path / "summary.tex").read_text()
    assert r"\toprule" in tex and r"\bottomrule" in tex and r"\hline" not in tex and r"\textbf{de}" in tex
    assert tex.splitlines()[2].count("&") == 10  # the paper's eleven columns


#: pymoo's g6 optimum, which its records carry as their target
G6_OPTIMUM = -6961.81387558015


def g6(method, seed, fun):
    """A feasible record of ``pymoo:g6`` (a problem of its own, with a known optimum) ending at ``fun``."""
    return rec(method, seed, fun) | {
        "scenario": "pymoo:g6",
        "guess": "start",
        "constraints": "own",
        "target": G6_OPTIMUM,
        "initial_cost": 0.0,
        "x": [14.095, 0.84296],
        "history": [[1, 0.0], [1000, fun]],
    }


def test_a_median_below_the_known_optimum_is_flagged_not_best(tmp_path):
    """Issue 35: on pymoo's g6 a tolerance-used result (-6961.813883 < -6961.813876) was ranked first."""
    recs = [g6("slsqp-multistart", s, -6961.813883) for s in (1, 2, 3)] + [g6("de", s, -6961.8138) for s in (1, 2, 3)]
    df = report.load_runs(write_runs(tmp_path, recs))
    t = report.summary_table(df, baseline=None).set_index("method")
    assert t.loc["slsqp-multistart"].below_optimum == 3 and bool(t.loc["slsqp-multistart"].median_below_optimum)
    assert bool(t.loc["de"].best_in_scenario) and not bool(t.loc["slsqp-multistart"].best_in_scenario)
    md = report.to_markdown(report.summary_table(df, baseline=None))
    assert "slsqp-multistart (below the optimum: uses the tolerance)" in md and "**de** (best)" in md


def test_within_is_relative_for_a_problem_of_its_own_and_in_nats_for_trajectories(tmp_path):
    """Issue 35: "within 0.05" was an absolute 0.05 on costs near 1,157 and -6,962."""
    from globalcoop.report.stats import within

    assert within(-6961.8138, -6961.81387558, True).item()  # 7.6e-5 below 1e-6 x 6961.8
    assert not within(-6961.80, -6961.81387558, True).item()  # 0.014 above it
    assert within(-57.80, -57.84, False).item() and not within(-57.70, -57.84, False).item()  # 0.05 nats
    assert not within(np.inf, 0.0, True).item()
    recs = [g6(method, s, fun) for method, fun in (("de", -6961.8138), ("sa", -6961.80)) for s in (1, 2)]
    df = report.load_runs(write_runs(tmp_path, recs))
    t = report.summary_table(df, baseline=None)
    assert dict(zip(t["method"], t["success_rate"], strict=True)) == {"de": 1.0, "sa": 0.0}
    assert "| within 1e-06 (relative) |" in report.to_markdown(t)


def test_reports_of_a_directory_whose_runs_all_failed_or_whose_baseline_has_no_runs_yet(tmp_path, capsys):
    """Issue 36: a TypeError traceback when every run failed, and an error blaming a --baseline never given."""
    bad = [rec("de", s, None, feasible=False, error="RuntimeError: boom") | {"initial_cost": None} for s in (1, 2)]
    failed = tmp_path / "failed"
    failed.mkdir()
    write_runs(failed, bad)
    assert main(["report", str(failed)]) == 0
    assert "2 failed or infeasible" in (failed / "report.md").read_text()
    f = tmp_path / "bl.toml"
    f.write_text(
        '[experiment]\nname = "bl"\nproblems = ["pymoo:ackley"]\nmethods = ["de", "slsqp"]\nseeds = 1\n'
        'budget = 60\nbaseline = "slsqp"\n'
    )
    out = tmp_path / "bl"
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    runs = out / "runs.jsonl"
    runs.write_text("".join(line + "\n" for line in runs.read_text().splitlines() if '"slsqp"' not in line))
    capsys.readouterr()
    assert main(["report", str(out)]) == 0  # the file's baseline has no runs yet: a warning, and no baseline
    assert "baseline 'slsqp' has no runs" in capsys.readouterr().err
