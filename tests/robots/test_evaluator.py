"""The fast evaluator against the step-by-step oracle and closed-form facts of the model."""

from __future__ import annotations

import math
import os
import time
import typing
from pathlib import Path

import numpy as np
import pytest
from oracle import oracle_cost, oracle_run

import globalcoop as gc
from globalcoop.model import (
    euler_poses,
    heading_sums,
    information_update,
    ranging_information,
    segment_sums,
    shear_propagate,
)

DATA = Path(__file__).parents[1] / "data"


def scenarios():
    return [
        gc.get_scenario("case1"),
        gc.get_scenario("case2"),
        gc.load_scenario(DATA / "uneven.toml"),
        gc.make_formation(4, 3, "random", seed=7),
    ]


def random_inputs(sc, rng, N):
    """Inputs within the bounds, around the straight guess so robots stay apart."""
    U0 = sc.initial_guess("straight")
    lo = -np.tile([sc.v_max, sc.turn_bound], sc.n_robots * sc.n_segments)
    return np.clip(U0 + rng.normal(0.0, 0.15, (N, sc.dim)) * -lo, lo, -lo)


@pytest.mark.parametrize("sc", scenarios(), ids=lambda s: s.name)
def test_cost_batch_matches_oracle(sc):
    rng = np.random.default_rng(11)
    X = random_inputs(sc, rng, 6)
    fast = gc.CostEvaluator(sc).cost_batch(X)
    slow = np.array([oracle_cost(sc, x) for x in X])
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)


def test_oracle_and_fast_agree_at_scale_with_uneven_segments():
    sc = gc.make_formation(10, 10, "circle").replace(
        segment_durations=(3.0, 7.5, 10.0, 1.0, 4.2, 10.0, 6.0, 2.5, 8.0, 5.0)
    )
    rng = np.random.default_rng(5)
    X = random_inputs(sc, rng, 2)
    fast = gc.CostEvaluator(sc).cost_batch(X)
    np.testing.assert_allclose(fast, [oracle_cost(sc, x) for x in X], rtol=0, atol=1e-9)


@pytest.mark.parametrize(("name", "ref"), [("case1", -54.11953189), ("case2", -52.24483250)])
def test_reference_costs(name, ref):
    sc = gc.get_scenario(name)
    assert gc.CostEvaluator(sc).cost(sc.initial_guess("straight")) == pytest.approx(ref, abs=1e-8)
    assert oracle_cost(sc, sc.initial_guess("straight")) == pytest.approx(ref, abs=1e-8)


def test_rollout_matches_oracle_states_and_covariances():
    sc = gc.get_scenario("case1")
    U = random_inputs(sc, np.random.default_rng(2), 1)[0]
    ro = gc.CostEvaluator(sc).rollout(U)
    cost, poses, covs = oracle_run(sc, U)
    np.testing.assert_allclose(ro.poses[ro.ranging_steps], poses, atol=1e-11)
    np.testing.assert_allclose(ro.covariances, covs, atol=1e-11)
    assert ro.cost == pytest.approx(cost, abs=1e-9)
    assert ro.poses.shape == (sum(sc.steps) + 1, 3, 3)
    assert ro.times[-1] == pytest.approx(sc.horizon)


def test_product_of_F_is_the_displacement_shear():
    # prod_k F_k = [[1, 0, -(y_end - y_start)], [0, 1, x_end - x_start], [0, 0, 1]] per robot
    rng = np.random.default_rng(0)
    dt, K = 0.1, 57
    start = np.array([[0.3, -1.0, 0.7]])
    V, w = np.array([[0.37]]), np.array([[rng.uniform(-0.8, 0.8)]])
    poses = euler_poses(start, V, w, (K,), dt)
    A = np.eye(3)
    for k in range(K):
        phi = poses[k, 0, 2]
        F = np.array([[1, 0, -dt * V[0, 0] * np.sin(phi)], [0, 1, dt * V[0, 0] * np.cos(phi)], [0, 0, 1]])
        A = F @ A
    dx, dy = poses[-1, 0, :2] - poses[0, 0, :2]
    np.testing.assert_allclose(A, [[1, 0, -dy], [0, 1, dx], [0, 0, 1]], atol=1e-13)
    # and shear_propagate applies exactly A P A^T
    M = rng.normal(size=(3, 3))
    P = M @ M.T
    P5 = P.copy().reshape(1, 1, 3, 1, 3)
    shear_propagate(P5, np.array([[dx]]), np.array([[dy]]))
    np.testing.assert_allclose(P5.reshape(3, 3), A @ P @ A.T, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1e-12, -3e-7, 0.004, -0.09, 0.6, 2.5])
@pytest.mark.parametrize("K", [1, 2, 7, 100, 256])
def test_segment_sums_against_brute_force(theta, K):
    E = np.exp(1j * theta * np.arange(K + 1))
    g = np.concatenate([[0], np.cumsum(E[:K])])  # g(k) = sum_{i<k} E^i, k = 0..K
    D = g[K] - g[1 : K + 1]  # D_k = g(K) - g(k+1), k = 0..K-1
    s = segment_sums(np.array([theta]), K)
    scale = max(1.0, K**3)
    assert complex(s.g[0][0], s.g[1][0]) == pytest.approx(g[K], abs=1e-12 * K)
    assert complex(s.d1[0][0], s.d1[1][0]) == pytest.approx(D.sum(), abs=1e-12 * K * K)
    assert s.d2[0] == pytest.approx(np.sum(np.abs(D) ** 2), abs=1e-12 * scale)
    assert complex(s.dd[0][0], s.dd[1][0]) == pytest.approx(np.sum(D**2), abs=1e-12 * scale)
    assert complex(s.h[0][0], s.h[1][0]) == pytest.approx(np.sum(E[:K] ** 2), abs=1e-12 * K)
    # the closed form used by repair agrees with the doubling
    c, si = heading_sums(np.array([theta]), K)
    assert complex(c[0], si[0]) == pytest.approx(g[K], abs=1e-12 * K)


def test_ranging_keeps_information_along_unobservable_directions():
    # relative ranges see neither a common translation nor a common rotation about the origin
    sc = gc.get_scenario("case1")
    rng = np.random.default_rng(4)
    pos = np.array(sc.starts[:, :2]) + rng.normal(0, 0.3, (3, 2))
    M = rng.normal(size=(9, 9))
    P = M @ M.T + 0.1 * np.eye(9)
    L, _ = ranging_information(pos[None], sc.sigma_range)
    Pn = information_update(P[None], L)[0]
    tx = np.tile([1.0, 0.0, 0.0], 3)
    ty = np.tile([0.0, 1.0, 0.0], 3)
    rot = np.concatenate([[-y, x, 1.0] for x, y in pos])
    for v in (tx, ty, rot):
        assert v @ np.linalg.solve(Pn, v) == pytest.approx(v @ np.linalg.solve(P, v), rel=1e-9)
    # while the observable directions gain information
    spread = np.concatenate([[x, y, 0.0] for x, y in pos - pos.mean(axis=0)])
    assert spread @ np.linalg.solve(Pn, spread) > 1.5 * spread @ np.linalg.solve(P, spread)


def test_two_landmark_information_follows_the_subtended_angle():
    # paper Fig. 1: det(H^T H) is proportional to sin^2 of the angle the two landmarks subtend
    sigma = 0.05
    l1, l2 = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    rng = np.random.default_rng(8)
    pts = rng.uniform(-3, 3, (20, 2))
    for p in pts:
        L, _ = ranging_information(np.array([[p, l1, l2]]), sigma)
        J = (L[0] @ L[0].T)[:2, :2]  # information on robot 1's position
        a, b = l1 - p, l2 - p
        sin2 = (a[0] * b[1] - a[1] * b[0]) ** 2 / (a @ a) / (b @ b)
        assert np.linalg.det(J) == pytest.approx((2 / sigma**2) ** 2 * sin2, rel=1e-9, abs=1e-6)
    # on the circle through both landmarks (diameter l1-l2) the angle is 90 degrees: the maximum
    on_circle = np.array([[math.cos(t), math.sin(t)] for t in (0.4, 1.3, 2.2)])
    for p in on_circle:
        L, _ = ranging_information(np.array([[p, l1, l2]]), sigma)
        assert np.linalg.det((L[0] @ L[0].T)[:2, :2]) == pytest.approx((2 / sigma**2) ** 2, rel=1e-9)


@pytest.mark.parametrize("sc", scenarios(), ids=lambda s: s.name)
def test_covariances_stay_symmetric_positive_definite(sc):
    ev = gc.CostEvaluator(sc)
    for U in random_inputs(sc, np.random.default_rng(9), 3):
        for P in ev.rollout(U).covariances:
            np.testing.assert_array_equal(P, P.T)
            assert np.linalg.eigvalsh(P).min() > 0


def test_relabelling_robots_leaves_cost_unchanged():
    sc = gc.load_scenario(DATA / "uneven.toml")
    perm = np.array([2, 0, 3, 1])
    sp = sc.replace(starts=sc.starts[perm], goals=sc.goals[perm])
    X = random_inputs(sc, np.random.default_rng(1), 4)
    Xp = X.reshape(4, sc.n_segments, sc.n_robots, 2)[:, :, perm].reshape(4, -1)
    np.testing.assert_allclose(gc.CostEvaluator(sp).cost_batch(Xp), gc.CostEvaluator(sc).cost_batch(X), atol=1e-10)


@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_degenerate_rows_are_inf_and_do_not_spoil_the_batch(backend):
    # binary-exact numbers: robot 1 drives 4 steps of 0.25 m exactly onto robot 2
    sc = gc.Scenario(
        dt=0.5,
        segment_durations=(2.0, 2.0),
        sigma_v=0.025,
        sigma_w=0.035,
        sigma_range=0.05,
        p0_std=(0.1, 0.1, 0.02),
        v_max=0.5,
        r_min=0.5,
        rho_min=0.5,
        starts=[(-1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 3.0, 0.0)],
        goals=[(-0.5, 0.0), (0.0, 0.0), (0.0, 3.0)],
    )
    ev = gc.CostEvaluator(sc, backend=backend)
    good = sc.initial_guess("straight")
    V, w = np.zeros((2, 3)), np.zeros((2, 3))
    V[0, 0] = 0.5
    clash = sc.pack(V, w)
    nan_row = good.copy()
    nan_row[3] = np.nan
    inf_row = good.copy()
    inf_row[0] = np.inf
    X = np.stack([good, nan_row, clash, inf_row, good])
    cost, viol = ev.evaluate(X)
    assert np.isfinite(cost[0]) and cost[0] == cost[4] == ev.cost(good)
    assert np.isinf(cost[1]) and np.isinf(cost[2]) and np.isinf(cost[3])
    assert not np.any(np.isnan(cost)) and not np.any(np.isnan(viol))
    assert np.all(viol[1] > 0) and np.all(viol[3] > 0)
    assert viol[2, 2] > 0  # separation: the two robots coincide
    np.testing.assert_array_equal(viol[0], 0.0)


def test_wrong_shapes_raise_value_error():
    ev = gc.CostEvaluator(gc.get_scenario("case1"))
    with pytest.raises(ValueError, match="X"):
        ev.cost_batch(np.zeros((3, 23)))
    with pytest.raises(ValueError, match="X"):
        ev.cost_batch(np.zeros(24))
    with pytest.raises(ValueError, match="U"):
        ev.cost(np.zeros(25))


@pytest.mark.parametrize("sc", scenarios(), ids=lambda s: s.name)
def test_exact_gradient_matches_central_differences(sc):
    ev = gc.CostEvaluator(sc)
    U = random_inputs(sc, np.random.default_rng(3), 1)[0]
    f, g = ev.cost_gradient(U)
    assert f == pytest.approx(ev.cost(U))
    h = 1e-5
    # fourth-order central differences, to resolve 1e-6 relative
    E = np.eye(sc.dim) * h
    X = np.concatenate([U + 2 * E, U + E, U - E, U - 2 * E])
    c = ev.cost_batch(X).reshape(4, sc.dim)
    fd = (-c[0] + 8 * c[1] - 8 * c[2] + c[3]) / (12 * h)
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_the_compile_notice_is_said_only_for_kernels_not_yet_compiled(tmp_path, monkeypatch, capsys):
    """Issue 35: the notice printed in every process, compiled or not (it asked for the gradient kernel too)."""
    from globalcoop import evaluator

    gc.CostEvaluator(gc.get_scenario("case1")).cost_batch(np.zeros((1, 24)))  # its evaluation kernels are cached
    monkeypatch.setattr(evaluator, "_COMPILE_NOTICE", dict.fromkeys(evaluator._KERNELS, False))
    evaluator._notice_compilation("evaluations")
    assert capsys.readouterr().err == ""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # an empty cache: each kind said once
    monkeypatch.setattr(evaluator, "_COMPILE_NOTICE", dict.fromkeys(evaluator._KERNELS, False))
    for kind in ("evaluations", "evaluations", "gradients"):
        evaluator._notice_compilation(kind)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "for evaluations" in err[0] and "for gradients" in err[1]


class _FakeChild:
    """A stand-in for the background interpreter: records its command, finishes at once."""

    started: typing.ClassVar[list] = []

    def __init__(self, args, **kwargs) -> None:
        _FakeChild.started.append((args, kwargs["env"]))

    def poll(self):
        return 0

    def wait(self, timeout=None):
        return 0


def test_an_empty_cache_starts_one_background_compilation_of_the_gradient_kernels(tmp_path, monkeypatch):
    from globalcoop.robots import compiling

    monkeypatch.setenv(compiling.SWITCH, "1")
    monkeypatch.setattr(compiling.subprocess, "Popen", _FakeChild)
    monkeypatch.setattr(_FakeChild, "started", [])
    monkeypatch.setattr(compiling, "_child", None)
    assert not compiling.start(tmp_path, cached=True)  # nothing to compile
    assert compiling.start(tmp_path, cached=False)
    ((args, env),) = _FakeChild.started
    assert "compile_gradient_kernels" in args[-1] and env[compiling.SWITCH] == "0"  # the child starts none
    assert (tmp_path / compiling.LOCK_NAME).exists()
    assert not compiling.start(tmp_path, cached=False)  # once a process
    monkeypatch.setattr(compiling, "_child", None)  # another process: the lock says it is under way
    assert not compiling.start(tmp_path, cached=False)
    old = time.time() - 2 * compiling.STALE_S  # a crashed compilation's lock is taken over
    os.utime(tmp_path / compiling.LOCK_NAME, (old, old))
    assert compiling.start(tmp_path, cached=False) and len(_FakeChild.started) == 2
    compiling.wait()
    monkeypatch.setattr(compiling, "_child", None)
    monkeypatch.setenv(compiling.SWITCH, "0")
    (tmp_path / compiling.LOCK_NAME).unlink()
    assert not compiling.start(tmp_path, cached=False)  # switched off


def test_the_background_compilation_compiles_the_signatures_the_evaluator_calls(tmp_path):
    # the child's kernels are of use only if the parent's gradients ask for the same types: then each kernel
    # has one signature however the two were called (another would be compiled again, not loaded)
    from globalcoop import _kernel
    from globalcoop.robots import compiling

    lock = tmp_path / compiling.LOCK_NAME
    lock.touch()
    compiling.compile_gradient_kernels(str(lock))
    assert not lock.exists()
    for name in ("case1", "case2"):
        for mode in ("repair", "penalty"):
            pr = gc.TrajectoryProblem(gc.get_scenario(name), mode)
            x = pr.initial_guess()
            pr.smooth_constraints(x, jac=True), pr.smooth_constraints(x, jac=False)
            pr.evaluator.gradient(pr.to_full(x[None])[0] if mode == "penalty" else x, repair=mode == "repair")
    sigs = [str(s) for s in _kernel.gradient_row.signatures]
    assert len(sigs) == 1 and len(_kernel.smooth_constraints_row.signatures) == 1, sigs
