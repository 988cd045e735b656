"""The compiled kernel against the numpy reference: same closed forms, same numbers to rounding."""

from __future__ import annotations

import numpy as np
import pytest

import globalcoop as gc
from globalcoop.model import complex_step_rows

pytestmark = pytest.mark.skipif(not gc.compiled_available(), reason="numba is not installed")


def uneven(n: int, seed: int) -> gc.Scenario:
    """``n`` robots at random starts over segments of 1, 99, 203 and 157 steps (K = 1 and odd K included)."""
    return gc.make_formation(n, 4, "random", seed=seed, segment_durations=(0.1, 9.9, 20.3, 15.7))


def inputs(sc: gc.Scenario, rng: np.random.Generator, N: int) -> np.ndarray:
    lo = -np.tile([sc.v_max, sc.turn_bound], sc.n_robots * sc.n_segments)
    return np.clip(sc.initial_guess() + rng.normal(0, 0.3, (N, sc.dim)) * -lo, lo, -lo)


def both(sc: gc.Scenario) -> tuple[gc.CostEvaluator, gc.CostEvaluator]:
    return gc.CostEvaluator(sc, backend="numpy"), gc.CostEvaluator(sc, backend="numba")


# n = 6 is the first size where the pairs outnumber the positions (the push-through branch)
@pytest.mark.parametrize("n", [2, 3, 5, 6, 9, 14, 20])
def test_forward_agrees(n):
    sc = uneven(n, seed=n)
    ref, fast = both(sc)
    X = inputs(sc, np.random.default_rng(n), 9)
    a, b = ref.forward(X), fast.forward(X)
    np.testing.assert_allclose(b.cost, a.cost, rtol=0, atol=1e-10 * (1 + np.abs(a.cost).max()))
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.violations, a.violations, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.worst, a.worst, rtol=0, atol=1e-10)


@pytest.mark.parametrize("n", [2, 3, 6, 11])
def test_gradients_agree_and_match_central_differences(n):
    sc = uneven(n, seed=100 + n)
    ref, fast = both(sc)
    U = inputs(sc, np.random.default_rng(n), 1)[0]
    (fa, ga), (fb, gb) = ref.cost_gradient(U), fast.cost_gradient(U)
    assert fb == pytest.approx(fa, abs=1e-10)
    np.testing.assert_allclose(gb, ga, rtol=1e-8, atol=1e-8)
    h = 1e-6
    E = np.eye(sc.dim) * h
    central = (fast.cost_batch(U + E) - fast.cost_batch(U - E)) / (2 * h)
    np.testing.assert_allclose(gb, central, rtol=1e-5, atol=1e-4 * (1 + np.abs(gb).max()))


def test_constraint_jacobians_agree_in_both_modes():
    sc = uneven(4, seed=3)
    U = inputs(sc, np.random.default_rng(5), 1)[0]
    for mode in ("penalty", "repair"):
        a = gc.TrajectoryProblem(sc, mode, backend="numpy")
        b = gc.TrajectoryProblem(sc, mode, backend="numba")
        x = U if mode == "penalty" else U[: a.n_var]
        sa, sb = a.smooth_constraints(x), b.smooth_constraints(x)
        for field in ("grad", "ineq", "ineq_jac", "eq", "eq_jac"):
            np.testing.assert_allclose(getattr(sb, field), getattr(sa, field), rtol=1e-8, atol=1e-8, err_msg=field)
        assert sb.feasible == sa.feasible


def test_rollouts_agree():
    sc = uneven(5, seed=1)
    ref, fast = both(sc)
    U = inputs(sc, np.random.default_rng(2), 1)[0]
    a, b = ref.rollout(U), fast.rollout(U)
    np.testing.assert_allclose(b.covariances, a.covariances, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.poses, a.poses, rtol=0, atol=1e-12)
    assert b.cost == pytest.approx(a.cost, abs=1e-10)


def test_complex_step_shortcut_equals_running_every_row_whole():
    # the kernel starts each perturbed row at its first perturbed segment; a batch whose rows do not share
    # a real part runs every row whole, so shifting one row's real part by nothing-at-all must not matter
    sc = uneven(4, seed=9)
    fast = gc.CostEvaluator(sc, backend="numba")
    Z = complex_step_rows(inputs(sc, np.random.default_rng(1), 1)[0])
    whole = np.concatenate([fast.cost_batch(Z[i : i + 1]) for i in range(len(Z))])
    np.testing.assert_array_equal(fast.cost_batch(Z), whole)


def test_degenerate_rows_agree():
    sc = gc.get_scenario("case1")
    ref, fast = both(sc)
    X = inputs(sc, np.random.default_rng(0), 4)
    X[1, 3] = np.nan
    X[2, 0] = np.inf
    a, b = ref.forward(X), fast.forward(X)
    np.testing.assert_array_equal(np.isinf(a.cost), [False, True, True, False])
    np.testing.assert_array_equal(np.isinf(b.cost), np.isinf(a.cost))
    np.testing.assert_allclose(b.violations, a.violations, rtol=0, atol=1e-10)


def test_backend_is_checked():
    with pytest.raises(ValueError, match="backend"):
        gc.CostEvaluator(gc.get_scenario("case1"), backend="gpu")


@pytest.mark.parametrize("n", [3, 7])
def test_repair_in_the_kernel_agrees_with_the_closed_form(n):
    sc = uneven(n, seed=20 + n)
    a = gc.TrajectoryProblem(sc, "repair", backend="numpy")
    b = gc.TrajectoryProblem(sc, "repair", backend="numba")
    X = inputs(sc, np.random.default_rng(n), 6)[:, : a.n_var]
    np.testing.assert_allclose(b.to_full(X), a.to_full(X), rtol=0, atol=1e-10)
    ea, eb = a.evaluate(X), b.evaluate(X)
    # random free segments can ask the solved one for hundreds of m/s, where the cost is steep in the inputs
    np.testing.assert_allclose(eb.cost, ea.cost, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(eb.violation, ea.violation, rtol=0, atol=1e-10)
    fa, fb = a.evaluator.forward(X, repair=True), b.evaluator.forward(X, repair=True)
    np.testing.assert_allclose(fb.worst, fa.worst, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fb.inputs, fa.inputs, rtol=0, atol=1e-10)


@pytest.mark.parametrize(("n", "mode"), [(3, "repair"), (8, "repair"), (15, "penalty"), (20, "repair")])
def test_adjoint_gradient_and_jacobians_equal_complex_step(n, mode):
    # near the straight guess, where the solved segment is well conditioned
    sc = uneven(n, seed=40 + n)
    ref, fast = both(sc)
    rep = mode == "repair"
    U = sc.initial_guess() + np.random.default_rng(n).normal(0, 0.01, sc.dim)
    x = U[: 2 * n * (sc.n_segments - 1)] if rep else U
    a, b = ref.gradient(x, repair=rep), fast.gradient(x, repair=rep)
    assert b.cost == pytest.approx(a.cost, abs=1e-10)
    scale = 1 + np.abs(a.grad).max()
    np.testing.assert_allclose(b.grad, a.grad, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(b.positions_jac, a.positions_jac, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.inputs_jac, a.inputs_jac, rtol=0, atol=1e-9)


def test_gradient_of_a_degenerate_point_is_nan_not_an_error():
    sc = gc.get_scenario("case1")
    U = sc.initial_guess().copy()
    U[2] = np.nan
    for ev in both(sc):
        g = ev.gradient(U)
        assert np.isinf(g.cost) and np.isnan(g.grad).all()


@pytest.mark.parametrize("mode", ["repair", "penalty"])
def test_gradient_pass_reports_the_evaluators_numbers_bit_for_bit(mode):
    # smooth_constraints takes cost, violation and the strict test from the adjoint's forward pass
    sc = uneven(5, seed=2)
    fast = gc.CostEvaluator(sc, backend="numba")
    rep = mode == "repair"
    X = inputs(sc, np.random.default_rng(4), 5)[:, : 2 * 5 * (sc.n_segments - 1) if rep else None]
    f = fast.forward(X, repair=rep)
    for i, x in enumerate(X):
        g = fast.gradient(x, repair=rep)
        assert g.cost == f.cost[i]
        np.testing.assert_array_equal(g.violations, f.violations[i])
        np.testing.assert_array_equal(g.worst, f.worst[i])
        np.testing.assert_array_equal(g.inputs, f.inputs[i])


def fleet(n: int, m: int = 2) -> gc.Scenario:
    """``n`` robots in a line 2 m apart (past make_formation's 20), ``m`` short uneven segments, goals ahead."""
    import dataclasses

    base = gc.make_formation(2, m, "line")
    starts = np.array([(2.0 * i, 0.1 * (i % 3), np.pi / 2 + 0.05 * (i % 5)) for i in range(n)])
    durations = tuple(2.0 + 0.3 * j for j in range(m))
    return dataclasses.replace(
        base, name=f"line-{n}", starts=starts, goals=starts[:, :2] + [0.0, 2.0], segment_durations=durations
    )


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 8, 10])
@pytest.mark.parametrize("repair", [False, True])
def test_the_lane_kernel_gives_the_row_kernels_bits(n, repair):
    """Rows in vector lanes: the same operations in the same order as one row at a time, so the same bits,
    for every batch size (one block, several blocks, a padded last block), a non-finite row and a still one."""
    from globalcoop import _kernel, _lanes

    sc = uneven(n, seed=7 * n)
    arrays = _kernel.scenario_arrays(sc)
    d = sc.dim - (2 * sc.n_robots if repair else 0)
    rng = np.random.default_rng(n + 10 * repair)
    for N in (8, 13, 64, 130):
        X = inputs(sc, rng, N)[:, :d]
        X[3, 1] = np.nan
        X[5] = 0.0
        rows = _kernel.forward_real(X, *arrays, np.zeros((0, 0, 0, 0)), repair)
        lanes = _lanes.forward_lanes(X, *arrays, repair)
        for name, a, b in zip(("cost", "positions", "total", "worst", "U"), rows, lanes, strict=True):
            assert a.view(np.uint8).tobytes() == b.view(np.uint8).tobytes(), (N, name)
        assert np.isinf(rows[0][3]) and np.isfinite(rows[0][:3]).all()


@pytest.mark.parametrize("n", [6, 7, 10, 11, 30, 50])
def test_large_fleets_agree_with_the_reference_and_the_oracle(n):
    """Up to 50 robots (1,225 pairs ranging), each form of the ranging update (pairs in blocks from 6 to 10
    robots, the push-through form from 11): the row kernel against numpy, and its cost against the
    step-by-step oracle on one row."""
    from oracle import oracle_cost

    sc = fleet(n)
    ref, fast = both(sc)
    X = inputs(sc, np.random.default_rng(n), 2)
    a, b = ref.forward(X), fast.forward(X)
    np.testing.assert_allclose(b.cost, a.cost, rtol=0, atol=1e-9 * (1 + np.abs(a.cost).max()))
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-10)
    assert b.cost[0] == pytest.approx(oracle_cost(sc, X[0]), abs=1e-6 * abs(b.cost[0]))


def test_the_kernel_choice_never_changes_a_number():
    """The evaluator picks lanes, rows or complex-step rows by batch size and type; a row's result is the
    same in every batch it is part of (what makes runs reproducible across ``n_jobs`` chunkings)."""
    sc = uneven(3, seed=2)
    ev = gc.CostEvaluator(sc)
    X = inputs(sc, np.random.default_rng(0), 40)
    whole = ev.forward(X)
    one_by_one = [ev.forward(X[i : i + 1]) for i in range(len(X))]
    halves = [ev.forward(X[:20]), ev.forward(X[20:])]
    assert (np.concatenate([f.cost for f in one_by_one]) == whole.cost).all()
    assert (np.concatenate([f.cost for f in halves]) == whole.cost).all()
    assert (np.concatenate([f.inputs for f in one_by_one]) == whole.inputs).all()


def test_the_compiled_judge_gives_numpys_bits():
    """What the optimiser sees of a batch (objective, violation, excess, feasibility), compiled in one pass
    for the harness's sake, against the numpy code it replaces, NaN and infinities included."""
    from globalcoop import _kernel

    pr = gc.TrajectoryProblem(gc.get_scenario("case1"), "penalty", backend="numpy")
    rng = np.random.default_rng(3)
    cost = rng.normal(-50, 5, 500)
    total = rng.lognormal(-3, 4, (500, 4)) * rng.choice([0.0, 1.0], (500, 4))
    worst = total * rng.uniform(0, 1, (500, 4))
    cost[:5], total[5:10, 1], worst[10:15, 2], total[15:20], worst[20:25, 3] = np.nan, np.nan, np.nan, -0.0, np.inf
    worst[25:30] = 1e-9  # just inside the tolerances
    ref = pr.penalised(cost, total.sum(axis=1), worst)
    objective, violation, excess, feasible = _kernel.judge(cost, total, worst, pr.tolerances, pr.penalty_weight)
    for a, b in ((ref.objective, objective), (ref.violation, violation), (ref.excess, excess)):
        assert a.tobytes() == b.tobytes()
    assert (ref.feasible == feasible).all() and feasible[25:30].any()


@pytest.mark.parametrize("mode", ["repair", "penalty"])
def test_a_thirty_robot_gradient_matches_central_differences(mode):
    """The adjoint (its products reordered along rows for speed, the same bits) at 30 robots, where the
    push-through ranging update is used, against central differences of the evaluation."""
    sc = fleet(30, 3)
    pr = gc.TrajectoryProblem(sc, mode)
    x = pr.initial_guess() + np.random.default_rng(4).normal(0, 0.02, pr.n_var)
    ev = pr.evaluator
    g = ev.gradient(x, repair=mode == "repair")
    h = 1e-6
    E = np.eye(pr.n_var) * h
    f = (lambda Z: ev.forward(Z, repair=True).cost) if mode == "repair" else ev.cost_batch
    central = (f(x + E) - f(x - E)) / (2 * h)
    np.testing.assert_allclose(g.grad, central, rtol=1e-5, atol=1e-4 * (1 + np.abs(g.grad).max()))
