"""The libraries unwrapped: each called as its own documentation shows, for the fidelity check of ``bbob.toml``.

A plugin of ``experiments/bbob.toml``. Each ``raw:`` method runs one library
the way a user of that library would, on the problem's own box, with the
library's own loop, initialisation and stopping, and the same settings and
budget as its wrapped counterpart:

=====================  =====================================  ==============================
raw method             the library, called as                 wrapped counterpart
=====================  =====================================  ==============================
``raw:cma``            pycma's ask/tell loop (IPOP restarts)  ``cmaes``
``raw:de``             ``scipy.optimize.differential_evolution``  ``de``
``raw:dual_annealing`` ``scipy.optimize.dual_annealing``      ``scipy:dual_annealing``
``raw:pso``            ``pygmo.pso`` evolved once, all gens   ``pygmo:pso``
``raw:NGOpt``          nevergrad's ``NGOpt.minimize``         ``nevergrad:NGOpt``
=====================  =====================================  ==============================

The evaluations still go through the run's budgeted objective, one point at
a time as these loops ask for them, so that the count is exact and the
records are those of any method; nothing else of the harness is used
(no unit cube, no batching, no restoration). Randomness comes from the run's
generator, passed to each library as its seed (to pycma as its normal
sampler, which is what its ``seed`` option would seed).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

import globalcoop as gc
from globalcoop.optimize.evolution import DEOptions

#: wrapped method -> its raw counterpart, for the report's fidelity table
COUNTERPARTS = {
    "cmaes": "raw:cma",
    "de": "raw:de",
    "scipy:dual_annealing": "raw:dual_annealing",
    "pygmo:pso": "raw:pso",
    "nevergrad:NGOpt": "raw:NGOpt",
}


def _seed(rng: np.random.Generator) -> int:
    return int(rng.integers(2**31 - 1))


def _scalar(obj):
    """``f(x) -> float`` for a library that asks one point at a time (``inf`` as a large value)."""

    def f(x):
        v = float(obj(np.asarray(x, dtype=float)[None])[0])
        return v if np.isfinite(v) else 1e10

    return f


@dataclass(frozen=True)
class RawCMAOptions(gc.Options):
    """``raw:cma``: sigma0 in the box's own units (pycma's convention); popsize cma's default; IPOP restarts."""

    sigma0: float = 2.0
    popsize: int | None = None


@gc.register_method("raw:cma", RawCMAOptions, "pycma's own ask/tell loop on the box, IPOP restarts", replace=True,
                    library="cma", module="cma")  # fmt: skip
def raw_cma(obj, x0, rng, opts):
    import cma

    f = _scalar(obj)
    popsize = opts.popsize or 4 + int(3 * np.log(len(x0)))
    start, runs, nit = x0, 0, 0
    while not obj.exhausted:
        if runs:
            popsize *= 2
            start = rng.uniform(obj.lower, obj.upper)
        runs += 1
        es = cma.CMAEvolutionStrategy(start, opts.sigma0, {
            "bounds": [obj.lower.tolist(), obj.upper.tolist()], "popsize": popsize, "maxfevals": obj.remaining,
            "randn": lambda *shape: rng.standard_normal(shape), "seed": np.nan, "verbose": -9,
        })  # fmt: skip
        while not es.stop():
            X = es.ask()
            es.tell(X, [f(x) for x in X])
            nit += 1
    return nit, f"{runs} pycma run(s)"


@gc.register_method("raw:de", DEOptions, "scipy's differential_evolution on the box, the de settings", replace=True,
                    library="scipy", module="scipy")  # fmt: skip
def raw_de(obj, x0, rng, opts):
    from scipy.optimize import differential_evolution

    f = _scalar(obj)
    pop = opts.popsize * len(x0)
    res = differential_evolution(
        lambda X: np.array([f(x) for x in X.T]), list(zip(obj.lower, obj.upper, strict=True)),
        strategy=opts.strategy, popsize=opts.popsize, mutation=tuple(opts.mutation),
        recombination=opts.recombination, maxiter=max(0, obj.remaining // pop - 1), tol=0.0, atol=0.0,
        polish=False, init="latinhypercube", x0=x0, rng=rng, vectorized=True, updating="deferred",
    )  # fmt: skip
    return int(res.nit), str(res.message)


@dataclass(frozen=True)
class NoOptions(gc.Options):
    """No options: the library's defaults."""


@gc.register_method("raw:dual_annealing", NoOptions, "scipy's dual_annealing on the box, its defaults",
                    replace=True, library="scipy", module="scipy")  # fmt: skip
def raw_dual_annealing(obj, x0, rng, opts):
    from scipy.optimize import dual_annealing

    res = dual_annealing(_scalar(obj), list(zip(obj.lower, obj.upper, strict=True)), x0=x0,
                         maxfun=obj.remaining, rng=rng)  # fmt: skip
    return int(res.nit), str(res.message)


@dataclass(frozen=True)
class RawPsoOptions(gc.Options):
    """``raw:pso``: pop_size as ``pygmo:pso``'s."""

    pop_size: int = 20


class _Box:
    """A pygmo user-defined problem on the box, one point at a time."""

    def __init__(self, key, lower, upper):
        self.key, self.lower, self.upper = key, lower, upper

    def fitness(self, x):
        return [_PYGMO[self.key](x)]

    def get_bounds(self):
        return (self.lower, self.upper)


_PYGMO: dict[int, object] = {}  # pygmo deep-copies a problem: it holds a key to the one objective


@gc.register_method("raw:pso", RawPsoOptions, "pygmo's pso, its own population, all generations in one evolve",
                    replace=True, library="pygmo", module="pygmo")  # fmt: skip
def raw_pso(obj, x0, rng, opts):
    import pygmo as pg

    key = id(obj)
    _PYGMO[key] = _scalar(obj)
    try:
        gens = (obj.remaining - opts.pop_size) // opts.pop_size
        if gens < 1:
            return 0, "budget below two populations"
        prob = pg.problem(_Box(key, obj.lower.copy(), obj.upper.copy()))
        pop = pg.population(prob, size=opts.pop_size, seed=_seed(rng))
        pg.algorithm(pg.pso(gen=gens, seed=_seed(rng))).evolve(pop)
    finally:
        del _PYGMO[key]
    return gens, f"pygmo pso: {gens} generations of {opts.pop_size}"


@dataclass(frozen=True)
class RawNevergradOptions(gc.Options):
    """``raw:NGOpt``: num_workers as ``nevergrad:NGOpt``'s."""

    num_workers: int = 8


@contextlib.contextmanager
def _numpy_global_state(seed: int):
    """Parts of nevergrad draw from numpy's global generator: seed it for the run, then restore it."""
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(saved)  # noqa: NPY002


@gc.register_method("raw:NGOpt", RawNevergradOptions, "nevergrad's NGOpt.minimize on the box", replace=True,
                    library="nevergrad", module="nevergrad")  # fmt: skip
def raw_ngopt(obj, x0, rng, opts):
    with _numpy_global_state(_seed(rng)):
        import nevergrad as ng

        param = ng.p.Array(init=x0, lower=obj.lower, upper=obj.upper)
        param.random_state = np.random.RandomState(_seed(rng))
        opt = ng.optimizers.NGOpt(parametrization=param, budget=obj.remaining, num_workers=opts.num_workers)
        f = _scalar(obj)
        opt.minimize(lambda x: f(x), batch_mode=True)
    return opt.num_tell, f"nevergrad NGOpt: {opt.num_tell} tells"
