"""``auto`` picks by the problem's constraints, dimension and separability; without the probes its run is the
picked method's, to the bit (the probes and what follows them: ``test_coordinate.py``, ``test_basins.py``)."""

from __future__ import annotations

import numpy as np
import pytest

import globalcoop as gc
from globalcoop.optimize.portfolio import AutoOptions, auto_choice


def sphere(X):
    return ((X - 0.3) ** 2).sum(axis=1)


def _same(a, b) -> None:
    assert (a.fun, a.nfev, a.feasible) == (b.fun, b.nfev, b.feasible)
    assert np.array_equal(a.x, b.x) and a.history == b.history


@pytest.mark.parametrize(("d", "picked"), [(2, "de"), (7, "de"), (8, "cmaes"), (12, "cmaes")])
def test_unconstrained_problems_go_to_de_up_to_seven_variables_and_to_cmaes_above(d, picked):
    box = ([-2.0] * d, [2.0] * d)
    assert auto_choice(gc.FunctionProblem(sphere, box)) == picked
    a = gc.minimize(sphere, "auto", bounds=box, budget=900, seed=5, options={"separable": "none", "basins": "none"})
    _same(a, gc.minimize(sphere, picked, bounds=box, budget=900, seed=5))
    _same(a, gc.minimize(sphere, "auto-dim", bounds=box, budget=900, seed=5))
    assert f"auto ran {picked}" in a.message
    probed = gc.minimize(sphere, "auto", bounds=box, budget=900, seed=5)  # the sphere is separable
    if picked == "de":  # the probe runs only on what goes to ``large``
        _same(probed, a)
    else:
        assert "auto ran coordinate (" in probed.message and f"then {picked}" in probed.message
        assert probed.fun < 1e-12 and probed.nfev == 900


def test_constrained_problems_go_to_mbh_trajectories_and_functions_alike():
    a = gc.minimize(gc.get_scenario("case1"), "auto", budget=1500, seed=2)
    _same(a, gc.minimize(gc.get_scenario("case1"), "mbh", budget=1500, seed=2))
    assert a.feasible
    ineq = lambda X: X.sum(axis=1, keepdims=True) - 1.0  # noqa: E731
    kw = {"bounds": ([-2.0] * 3, [2.0] * 3), "ineq": ineq, "budget": 800, "seed": 1}
    a = gc.minimize(sphere, "auto", **kw)
    _same(a, gc.minimize(sphere, "mbh", **kw))
    assert a.feasible and a.x.sum() <= 1 + 1e-8


def test_the_rules_are_options_and_bad_ones_are_refused_naming_the_field():
    box = ([-1.0] * 4, [1.0] * 4)
    assert auto_choice(gc.FunctionProblem(sphere, box), AutoOptions(small_dim=3)) == "cmaes"
    a = gc.minimize(sphere, "auto", bounds=box, budget=400, seed=0, options={"small": "sa", "separable": "none"})
    _same(a, gc.minimize(sphere, "sa", bounds=box, budget=400, seed=0))
    with pytest.raises(ValueError, match=r"small: .*unknown 'nope'"):
        gc.minimize(sphere, "auto", bounds=box, budget=50, seed=0, options={"small": "nope"})
    with pytest.raises(ValueError, match="large: auto cannot pick itself"):
        gc.minimize(sphere, "auto", bounds=box, budget=50, seed=0, options={"large": "auto"})


def test_a_schedule_spends_the_budget_exactly_and_is_the_same_whatever_n_jobs():
    """``lead``: de on a share of the budget, then cmaes from the best point de found, one budget in all."""

    def rastrigin(X):
        return 10 * X.shape[1] + (X**2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)

    box = ([-5.0] * 10, [5.0] * 10)
    options = {"lead": "de", "lead_share": 0.25, "separable": "none"}  # (rastrigin is separable)
    one = gc.minimize(rastrigin, "auto", budget=1500, seed=5, bounds=box, options=options)
    two = gc.minimize(rastrigin, "auto", budget=1500, seed=5, bounds=box, options=options, n_jobs=2)
    assert one.nfev == 1500 and (one.fun, one.x.tolist()) == (two.fun, two.x.tolist())
    assert "auto ran de (374 evaluations), then cmaes" in one.message
    assert one.fun == pytest.approx(float(rastrigin(one.x[None])[0]), rel=1e-12, abs=1e-300)
    alone = gc.minimize(rastrigin, "auto-dim", budget=1500, seed=5, bounds=box)
    assert alone.message.startswith("evaluation budget spent; auto ran cmaes:")  # no lead, no probe: cmaes alone
    with pytest.raises(ValueError, match="lead"):
        AutoOptions(lead="no-such-method")
    with pytest.raises(ValueError, match="lead_share"):
        AutoOptions(lead="de", lead_share=1.0)
