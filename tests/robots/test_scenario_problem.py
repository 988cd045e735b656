"""Scenarios (built-in, TOML, formations), initial guesses, and the penalty / repair problems."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from oracle import oracle_run

import globalcoop as gc
from globalcoop.optimize import FunctionProblem
from globalcoop.robots.problem import TrajectoryProblem

DATA = Path(__file__).parents[1] / "data"
GOOD = (DATA / "uneven.toml").read_text()


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_builtins_hold_model_numbers():
    sc = gc.get_scenario("case1")
    assert (sc.n_robots, sc.n_segments, sc.steps, sc.dim) == (3, 4, (100,) * 4, 24)
    np.testing.assert_allclose(np.diag(sc.P0)[:3], [0.01, 0.01, (math.pi / 180) ** 2])
    np.testing.assert_allclose(sc.starts[2], [0, math.sqrt(3), math.pi / 2])
    np.testing.assert_allclose(sc.goals - sc.starts[:, :2], [[0, 10]] * 3)
    assert gc.get_scenario("case2").starts[:, 0].tolist() == [-2, 0, 2]
    with pytest.raises(ValueError, match="case1"):
        gc.get_scenario("case3")


def test_scenario_is_immutable():
    sc = gc.get_scenario("case1")
    with pytest.raises(AttributeError):
        sc.dt = 0.2
    with pytest.raises(ValueError):
        sc.starts[0, 0] = 5.0
    with pytest.raises(ValueError):
        sc.initial_guess()[0] = 1.0


def test_load_scenario_round_trip():
    sc = gc.load_scenario(DATA / "uneven.toml")
    assert sc.name == "uneven" and sc.steps == (50, 125, 73) and sc.n_robots == 4
    assert sc.source.endswith("uneven.toml")


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda t: t.replace("dt = 0.1\n", ""), "dt"),
        (lambda t: t + "\ncolour = 3\n", "colour"),
        (lambda t: t.replace("sigma_v = 0.03", "sigma_v = -0.03"), "sigma_v"),
        (lambda t: t.replace("sigma_w = 0.02", "sigma_w = nan"), "sigma_w"),
        (lambda t: t.replace("v_max = 0.6", "v_max = 0"), "v_max"),
        (lambda t: t.replace("r_min = 0.4", 'r_min = "big"'), "r_min"),
        (lambda t: t.replace("[5.0, 12.5, 7.3]", "[5.0, 12.55, 7.3]"), "segment_duration"),
        (lambda t: t.replace("[5.0, 12.5, 7.3]", "[5.0, 12.5]"), "segment_duration"),
        (lambda t: t.replace("segments = 3", "segments = 0"), "segments"),
        (lambda t: t.replace("start = [0.0, 0.0, 1.5707963267948966]", "start = [0.0, 0.0]"), "robots"),
        (lambda t: t.replace("goal = [1.0, 9.0]", "goal = [1.0, 9.0, 3.0]"), "robots"),
        (lambda t: t.replace("p0_std = [0.1, 0.2, 0.017453292519943295]", "p0_std = [0.1, 0.2]"), "p0_std"),
        (lambda t: t.replace("start = [2.0, 0.5, 1.2]", "start = [0.1, 0.2, 1.2]"), "robots"),
        (lambda t: t[: t.index("[[robots]]", t.index("[[robots]]") + 1)], "robots"),
        (lambda t: t.replace('name = "uneven"', "name = 4"), "name"),
    ],
)
def test_bad_scenario_files_name_field_and_file(tmp_path, edit, field):
    text = edit(GOOD)
    if field == "robots" and text.count("[[robots]]") == 1:
        pass  # one robot only
    p = write(tmp_path, text)
    with pytest.raises(gc.ScenarioError) as err:
        gc.load_scenario(p)
    msg = str(err.value)
    assert str(p) in msg and f"'{field}'" in msg
    assert isinstance(err.value, ValueError)


def test_malformed_and_missing_files(tmp_path):
    p = write(tmp_path, "dt = = 3")
    with pytest.raises(gc.ScenarioError, match="malformed TOML"):
        gc.load_scenario(p)
    with pytest.raises(gc.ScenarioError, match="no such"):
        gc.load_scenario(tmp_path / "absent.toml")


def test_uniform_segment_duration_and_optional_name(tmp_path):
    text = GOOD.replace("segment_duration = [5.0, 12.5, 7.3]", "segment_duration = 6.0").replace(
        'name = "uneven"\n', ""
    )
    sc = gc.load_scenario(write(tmp_path, text, "convoy.toml"))
    assert sc.steps == (60, 60, 60) and sc.name == "convoy"


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_initial_guesses_are_feasible_and_land(name):
    sc = gc.get_scenario(name)
    ev = gc.CostEvaluator(sc)
    for g in sc.guess_names():
        U = sc.initial_guess(g)
        assert U.shape == (sc.dim,)
        np.testing.assert_array_equal(ev.violations_batch(U[None]), 0.0)
        _, poses, _ = oracle_run(sc, U)
        np.testing.assert_allclose(poses[-1, :, :2], sc.goals, atol=1e-9)
    V, w = sc.inputs(sc.initial_guess("straight"))
    np.testing.assert_allclose(V, 0.25)
    np.testing.assert_array_equal(w, 0.0)


def test_case2_guesses_match_the_paper():
    sc = gc.get_scenario("case2")
    assert set(sc.guess_names()) == {"straight", "arc", "drive-then-range", "triangle-detour"}
    V, w = sc.inputs(sc.initial_guess("drive-then-range"))
    np.testing.assert_allclose(V, [[0.5] * 3, [0.5] * 3, [0] * 3, [0] * 3])
    np.testing.assert_array_equal(w, 0.0)
    ro = gc.CostEvaluator(sc).rollout(sc.initial_guess("triangle-detour"))
    at = ro.poses[ro.ranging_steps[:-1]]
    # the robots' line runs along x: at the inner rangings the middle robot is off it, in y
    assert np.all(np.abs(at[:, 1, 1] - at[:, 0, 1]) > 0.5)
    np.testing.assert_allclose(at[:, 0, 1], at[:, 2, 1])
    with pytest.raises(ValueError, match="straight"):
        gc.get_scenario("case1").initial_guess("triangle-detour")


def test_arc_guess_lands_for_general_goals():
    sc = gc.load_scenario(DATA / "uneven.toml")
    _, poses, _ = oracle_run(sc, sc.initial_guess("arc"))
    np.testing.assert_allclose(poses[-1, :, :2], sc.goals, atol=1e-9)
    V, w = sc.inputs(sc.initial_guess("arc"))
    assert np.ptp(V, axis=0).max() == 0 and np.ptp(w, axis=0).max() == 0


@pytest.mark.parametrize("shape", ["circle", "line", "grid", "random"])
def test_formations_are_validated_scenarios(shape):
    sc = gc.make_formation(12, 5, shape, seed=1, sigma_range=0.1)
    assert sc.n_robots == 12 and sc.n_segments == 5 and sc.sigma_range == 0.1
    np.testing.assert_allclose(sc.goals - sc.starts[:, :2], [[0, 10]] * 12)
    assert gc.CostEvaluator(sc).violations_batch(sc.initial_guess()[None]).sum() == 0
    with pytest.raises(ValueError, match="'n'"):
        gc.make_formation(21, 3)
    with pytest.raises(ValueError, match="'shape'"):
        gc.make_formation(3, 3, "blob")
    with pytest.raises(gc.ScenarioError, match="rho_min"):
        gc.make_formation(3, 3, "line", rho_min=3.0)


# ------------------------------------------------------------------ problems
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_repair_lands_every_robot_on_its_goal(name):
    sc = gc.get_scenario(name)
    pr = TrajectoryProblem(sc, "repair")
    assert pr.n_var == 2 * sc.n_robots * (sc.n_segments - 1)
    rng = np.random.default_rng(0)
    X = rng.uniform(pr.lower, pr.upper, (8, pr.n_var)) * 0.6
    for U in pr.to_full(X):
        _, poses, _ = oracle_run(sc, U)
        np.testing.assert_allclose(poses[-1, :, :2], sc.goals, atol=1e-9)
    np.testing.assert_array_equal(pr.violations(X)[:, 3], 0.0)


def test_penalty_and_repair_objectives_and_counting():
    sc = gc.get_scenario("case1")
    ev = gc.CostEvaluator(sc)
    for mode in ("penalty", "repair"):
        pr = TrajectoryProblem(sc, mode, penalty_weight=10.0)
        x0 = pr.initial_guess()
        rng = np.random.default_rng(1)
        X = np.vstack([x0, rng.uniform(pr.lower, pr.upper, (5, pr.n_var))])
        e = pr.evaluate(X)
        obj, viol = e.objective, e.violation
        U = pr.to_full(X)
        cost, v4 = ev.evaluate(U)
        np.testing.assert_allclose(viol, v4.sum(axis=1))
        np.testing.assert_allclose(obj, cost + 10.0 * v4.sum(axis=1))
        assert viol[0] == 0 and obj[0] == pytest.approx(-54.11953189, abs=1e-8)
        assert pr.nfev == 6
        pr.evaluate(X[:2])
        assert pr.nfev == 8
        np.testing.assert_array_equal(pr.from_full(pr.to_full(X)), X)
    np.testing.assert_allclose(pr.upper[:2], [0.5, 1.0])


def test_violations_are_zero_exactly_when_feasible():
    sc = gc.get_scenario("case1")
    ev = gc.CostEvaluator(sc)
    U = sc.initial_guess("straight")
    assert ev.violations_batch(U[None]).tolist() == [[0.0, 0.0, 0.0, 0.0]]

    def with_seg(j, r, V, w):
        u = U.copy().reshape(sc.n_segments, sc.n_robots, 2)
        u[j, r] = [V, w]
        return u.reshape(-1)

    cases = {
        0: with_seg(0, 0, 0.6, 0.0),  # too fast
        1: with_seg(1, 1, 0.25, 0.6),  # turns tighter than r_min
    }
    for col, Ub in cases.items():
        v = ev.violations_batch(Ub[None])[0]
        assert v[col] > 0
    # boundary cases are feasible: |V| = v_max, |w| r_min = |V|
    edge = with_seg(0, 0, 0.5, 1.0)
    assert ev.violations_batch(edge[None])[0, :3].tolist() == [0.0, 0.0, 0.0]
    # separation: robots 1 and 2 of case1 drive towards each other in segment 1
    u = U.copy().reshape(sc.n_segments, sc.n_robots, 2)
    u[0, 0] = [0.095, -0.0]
    close = sc.initial_guess("straight").reshape(sc.n_segments, sc.n_robots, 2).copy()
    sc2 = sc.replace(starts=[(-1, 0, 0.0), (1, 0, math.pi), (0, math.sqrt(3), math.pi / 2)])
    close[0, 0] = [0.09, 0.0]
    close[0, 1] = [0.09, 0.0]
    v = gc.CostEvaluator(sc2).violations_batch(close.reshape(1, -1))[0]
    assert v[2] > 0
    # goal
    v = ev.violations_batch(with_seg(3, 2, 0.2, 0.0)[None])[0]
    assert v[3] == pytest.approx(0.5, abs=1e-9) and v[:3].tolist() == [0, 0, 0]


def test_repair_needs_two_segments_and_known_mode():
    sc = gc.make_formation(3, 1, segment_duration=25.0)
    with pytest.raises(ValueError, match="repair"):
        TrajectoryProblem(sc, "repair")
    with pytest.raises(ValueError, match="constraints"):
        TrajectoryProblem(gc.get_scenario("case1"), "lagrange")


@pytest.mark.parametrize("mode", ["repair", "penalty"])
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_smooth_constraint_jacobians_match_central_differences(mode, name):
    pr = TrajectoryProblem(gc.get_scenario(name), mode)
    rng = np.random.default_rng(2)
    x = pr.initial_guess() + rng.normal(0, 0.05, pr.n_var)
    sm = pr.smooth_constraints(x)
    h = 1e-5

    def values(z):
        s = pr.smooth_constraints(z)
        return np.concatenate([[s.cost], s.ineq, s.eq])

    J = np.array([(values(x + h * e) - values(x - h * e)) / (2 * h) for e in np.eye(pr.n_var)]).T
    exact = np.vstack([sm.grad[None], sm.ineq_jac, sm.eq_jac])
    np.testing.assert_allclose(exact, J, rtol=0, atol=1e-6 * np.abs(J).max())
    assert sm.eq.shape == ((6,) if mode == "penalty" else (0,))


def test_function_problem_contract():
    pr = FunctionProblem(lambda X: (X**2).sum(axis=1), (np.full(3, -1.0), np.ones(3)))
    e = pr.evaluate(np.zeros((4, 3)))
    assert e.objective.shape == e.violation.shape == (4,) and pr.nfev == 4
    with pytest.raises(ValueError, match="bounds"):
        FunctionProblem(lambda X: X[:, 0], ([0, 0], [1]))
    with pytest.raises(ValueError, match="X"):
        pr.evaluate(np.zeros((2, 4)))


@pytest.mark.parametrize("mode", ["repair", "penalty"])
def test_gradient_path_and_batch_path_agree_on_cost_and_feasibility(mode):
    # a robot that is a few nanometres from its goal before the last segment: the repaired turn rate of such a
    # displacement is noise, and the two paths must judge the same point the same way
    sc = gc.get_scenario("case1")
    pr = TrajectoryProblem(sc, mode)
    rep = TrajectoryProblem(sc, "repair")
    rng = np.random.default_rng(5)
    for k in range(12):
        x = rep.random_starts(rng, 1)[0]
        U = rep.to_full(x[None])[0].reshape(sc.n_segments, sc.n_robots, 2)
        # robot 1 covers its last segment's distance early, minus a few nanometres
        U[-2, 0, 0] += U[-1, 0, 0] * (sc.steps[-1] / sc.steps[-2]) * (1 - 10.0 ** -(7 + k % 3))
        U[-2, 0, 1] = 0.0
        xd = pr.from_full(U.reshape(-1)) if mode == "penalty" else rep.from_full(U.reshape(-1))
        xd = np.clip(xd, pr.lower, pr.upper)
        ev = pr.evaluate(xd[None])
        sm = pr.smooth_constraints(xd)
        assert sm.feasible == bool(ev.feasible[0])
        assert sm.cost == ev.cost[0] or (np.isinf(sm.cost) and np.isinf(ev.cost[0]))
        assert sm.violation == pytest.approx(ev.violation[0], abs=1e-15)


def test_a_problem_says_whether_its_constraints_are_met_by_the_penalty():
    """Issue 38: the GA asks the problem (``penalty_mode``) instead of reading the domain's mode string."""
    sc = gc.get_scenario("case1")
    assert TrajectoryProblem(sc, "penalty").penalty_mode and not TrajectoryProblem(sc, "repair").penalty_mode
    assert FunctionProblem(lambda X: X.sum(1), ([0.0], [1.0])).penalty_mode


def _fleet(name: str) -> gc.Scenario:
    if name == "case1":
        return gc.get_scenario("case1")
    if name == "10x10":
        return gc.make_formation(10, 10)
    if name == "30x3":  # formations stop at 20 robots: a line of 30, as experiments/bench.py builds it
        base = gc.make_formation(20, 3, "line")
        starts = np.array([(2.0 * i, 0.0, np.pi / 2) for i in range(30)])
        return dataclasses.replace(base, name="line-30", starts=starts, goals=starts[:, :2] + [0.0, 10.0])
    # limits that are not powers of two, so that the order of each product shows in the last bit
    return gc.make_formation(3, 7, v_max=0.7, r_min=0.3, rho_min=0.9)


@pytest.mark.parametrize("mode", ["repair", "penalty"])
@pytest.mark.parametrize("name", ["case1", "10x10", "30x3", "3x7"])
def test_smooth_values_of_a_batch_are_each_points_own_to_the_bit(mode, name):
    # the batched values (forward differences ask for them) against the one-point path, row by row
    pr = TrajectoryProblem(_fleet(name), mode)
    rng = np.random.default_rng(5)
    X = pr.random_starts(rng, 12)
    X[3] *= 40.0  # far past the speed limit
    X[5, 1] = np.nan  # refused: no finite cost
    X[7] = X[6]  # two equal rows
    rows = pr.smooth_values(X)
    assert len(rows) == len(X)
    for x, got in zip(X, rows, strict=True):
        want = pr.smooth_constraints(x, jac=False)
        assert (got.violation, got.feasible) == (want.violation, want.feasible)
        assert got.cost == want.cost or (math.isnan(got.cost) and math.isnan(want.cost))
        for field in ("grad", "G", "G_jac", "H", "H_jac", "ineq", "ineq_jac", "eq", "eq_jac"):
            a, b = getattr(got, field), getattr(want, field)
            assert a.shape == b.shape and a.tobytes() == b.tobytes(), field
    assert not rows[3].feasible and rows[3].violation > 0 and math.isinf(rows[5].violation)
