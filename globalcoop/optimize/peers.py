"""The ecosystem's optimisers on the project's budgeted objective: ``nevergrad:``, ``pygmo:``, ``optuna:``, ``scipy:``.

Each library is an optional extra (``globalcoop[nevergrad]``, ``[pygmo]``,
``[optuna]``, or ``[peers]`` for all three; scipy is a dependency). Every
method here follows the project's contract:

- it starts from the shared start point (the first point every run
  evaluates); nevergrad, pygmo and optuna search the unit cube mapped
  affinely onto the problem's bounds, scipy's methods the bounds themselves,
  as a user calling scipy would (dual annealing's visiting steps and basin
  hopping's ``stepsize`` are absolute lengths: on the unit cube they would
  jump ten times farther on COCO's [-5, 5] box than scipy does);
- every evaluation goes through the run's :class:`~globalcoop.optimize.Objective`,
  so the budget is exact and never exceeded, whatever the library would do
  (it is stopped by :class:`BudgetExhausted`), and the constraints, the
  restoration and the strict feasibility test are the project's own;
- its randomness is drawn from the run's ``Generator`` into the library's own
  seed: no global state, the same seed gives the same result;
- a failure inside the library is recorded as a failed run (status 3), not raised.

Where a library's default is poor on these problems, the method's summary
says so; nothing here is tuned.
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass

import numpy as np

from .base import BudgetExhausted, MethodFailed, Objective, Options, StopRun
from .evolution import CMAOptions
from .options import option
from .registry import MethodSpec, register_method, register_prefix
from .restoration import SmoothView
from .space import LARGE, UnitCube, finite

__all__ = ["NevergradOptions", "OptunaOptions", "PygmoOptions", "ScipyGlobalOptions"]


def _seed(rng: np.random.Generator) -> int:
    """A library seed drawn from the run's generator (31 bits: every library takes it)."""
    return int(rng.integers(2**31 - 1))


def _told(f: np.ndarray) -> np.ndarray:
    """What a library is told for a batch's values: :data:`~globalcoop.optimize.space.LARGE` for a degenerate point."""
    return finite(f, LARGE)


class _Cube(UnitCube):
    """The run's objective on the unit cube, each point clipped into it first (libraries may step outside)."""

    def __init__(self, obj: Objective) -> None:
        super().__init__(obj.lower, obj.upper)
        self.obj = obj

    def to_cube(self, x: np.ndarray) -> np.ndarray:
        return np.clip(super().to_cube(x), 0.0, 1.0)

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        return self.obj(self.from_cube(np.clip(np.atleast_2d(Z), 0.0, 1.0)))


def _library_call(what: str, fn, *args, **kwargs):
    """Call into a library: budget and callback stops pass through; anything else is the library failing."""
    try:
        return fn(*args, **kwargs)
    except (BudgetExhausted, StopRun):
        raise
    except Exception as exc:  # a library's own failure, recorded as the run's
        raise MethodFailed(f"{what}: {type(exc).__name__}: {exc}") from exc


# ------------------------------------------------------------------------------------------------- nevergrad
@dataclass(frozen=True)
class NevergradOptions(Options):
    """Options of ``nevergrad:<NAME>``."""

    num_workers: int = option(
        8,
        low=1,
        doc=(
            "candidates asked before any is told, evaluated as one batch (nevergrad's own parallelism "
            "setting, which some optimizers adapt to; NGOpt chooses its algorithm from it and the "
            "budget). 8, not tuned."
        ),
    )


def _nevergrad(name: str):
    def solve(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: NevergradOptions):
        with _global_numpy_state(_seed(rng)):
            import nevergrad as ng  # its import draws from the global generator too

            return _nevergrad_run(ng, name, obj, x0, rng, opts)

    return solve


@contextlib.contextmanager
def _global_numpy_state(seed: int):
    """Some of nevergrad (NGOpt's meta-model, DE's recombination, rescaled portfolios) draws from numpy's
    global generator: seed it from the run for the run's duration, then give the caller back its own state.
    (Not thread-safe: two nevergrad runs in threads of one process would share it.)"""
    saved = np.random.get_state()  # noqa: NPY002 (saved and restored, never read for the run)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def _nevergrad_run(ng, name, obj, x0, rng, opts):
    cube = _Cube(obj)
    # nevergrad's bounded array: sampled around the start, sigma a sixth of the range (its rule)
    param = ng.p.Array(init=cube.to_cube(x0), lower=0.0, upper=1.0)
    param.random_state = np.random.RandomState(_seed(rng))
    opt = _library_call(
        f"nevergrad {name}",
        ng.optimizers.registry[name],
        parametrization=param,
        budget=max(1, obj.remaining),
        num_workers=opts.num_workers,
    )
    nit = 0
    while not obj.exhausted:
        k = min(opts.num_workers, obj.remaining)
        cands = [_library_call(f"nevergrad {name} ask", opt.ask) for _ in range(k)]
        f = _told(cube(np.array([c.value for c in cands])))
        for c, v in zip(cands, f, strict=True):
            _library_call(f"nevergrad {name} tell", opt.tell, c, float(v))
        nit += 1
    return nit, f"nevergrad {name}: {nit} batches of up to {opts.num_workers}"


def _nevergrad_spec(name: str) -> MethodSpec | None:
    try:
        with _global_numpy_state(0):
            import nevergrad as ng
    except ImportError:  # listed names stay usable for the listing and its install hint
        known = name in NEVERGRAD
    else:
        known = name in ng.optimizers.registry
    if not known:
        return None
    summary = NEVERGRAD.get(name, f"nevergrad's {name} (ask/tell in batches)")
    return MethodSpec(
        f"nevergrad:{name}", _nevergrad(name), NevergradOptions, summary, "nevergrad", "nevergrad", "nevergrad"
    )


NEVERGRAD = {
    "NGOpt": "nevergrad's NGOpt: its own algorithm selection from dimension, budget and num_workers",
    "CMA": "nevergrad's CMA-ES",
    "TwoPointsDE": "nevergrad's differential evolution with two-points crossover",
    "PSO": "nevergrad's particle swarm",
    "OnePlusOne": "nevergrad's (1+1) evolution strategy with one-fifth rule",
}

# ----------------------------------------------------------------------------------------------------- pygmo


@dataclass(frozen=True)
class PygmoOptions(Options):
    """Options of ``pygmo:<NAME>``."""

    pop_size: int = option(
        20,
        low=5,
        doc=(
            "individuals; pygmo has no default, 20 is its tutorials' size (not tuned). The start point is one of them."
        ),
    )


#: The runs pygmo is evaluating, by key: pygmo deep-copies its user-defined problems, and a copy of the
#: objective would count evaluations on a copy of the budget, so a problem holds only its key.
_PYGMO_RUNS: dict[int, list] = {}


class _PygmoProblem:
    """A pygmo user-defined problem on the unit cube whose ``batch_fitness`` is one call to the objective."""

    def __init__(self, key: int, d: int) -> None:
        self.key, self.d = key, d

    def get_bounds(self):
        return (np.zeros(self.d), np.ones(self.d))

    def fitness(self, z):
        return self.batch_fitness(np.asarray(z, dtype=float))

    def batch_fitness(self, dvs):
        run = _PYGMO_RUNS[self.key]  # [cube, the exception the objective raised]
        try:
            return _told(run[0](np.asarray(dvs, dtype=float).reshape(-1, self.d)))
        except BaseException as exc:  # pygmo may wrap it: keep ours, to re-raise outside
            run[1] = exc
            raise

    def get_name(self):
        return "globalcoop"


PYGMO = {
    "sade": ("sade", "pygmo's self-adaptive DE (jDE), memory across generations"),
    "de1220": ("de1220", "pygmo's self-adaptive DE with adaptive variants (pDE)"),
    "pso": ("pso", "pygmo's particle swarm (canonical, constriction factor)"),
    "cmaes": ("cmaes", "pygmo's CMA-ES at its defaults (sigma0 = 0.5 of the cube): often never leaves the guess here"),
    "xnes": (
        "xnes",
        "pygmo's exponential NES at its defaults (sigma0 = the whole range): often never leaves the guess",
    ),
    "sga": ("sga", "pygmo's simple genetic algorithm"),
}


def _pygmo(name: str):
    def solve(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: PygmoOptions):
        import pygmo as pg

        cube = _Cube(obj)
        key = id(obj)
        _PYGMO_RUNS[key] = run = [cube, None]
        try:
            return _pygmo_run(pg, name, _PygmoProblem(key, cube.d), run, cube, obj, x0, rng, opts)
        finally:
            del _PYGMO_RUNS[key]

    return solve


def _pygmo_run(pg, name, udp, run, cube, obj, x0, rng, opts):
    kwargs = {"gen": 1, "seed": _seed(rng)}
    if name != "sga":  # keep adaptation (F, CR, velocities, covariance) across the one-generation calls
        kwargs["memory"] = True
    uda = getattr(pg, name)(**kwargs)
    if hasattr(uda, "set_bfe"):  # generations as one batch where pygmo can (cmaes, pso_gen, ...)
        uda.set_bfe(pg.bfe())
    algo = pg.algorithm(uda)
    prob = pg.problem(udp)
    if obj.remaining < opts.pop_size:
        return 0, "budget below one population"
    seed = _seed(rng)
    pop = _run_pygmo(run, lambda: pg.population(prob, size=opts.pop_size - 1, b=pg.bfe(), seed=seed), name)
    # the shared start point joins the population with the value minimize already counted for it
    pop.push_back(cube.to_cube(x0), [float(_told(np.array([obj.start_value]))[0])])
    nit = 0
    # one generation per call, while a whole one fits in the budget
    while obj.remaining >= opts.pop_size:
        pop = _run_pygmo(run, lambda pop=pop: algo.evolve(pop), name)
        nit += 1
    return nit, f"pygmo {name}: {nit} generations of {opts.pop_size}"


def _run_pygmo(run: list, fn, name: str):
    run[1] = None
    try:
        return fn()
    except Exception as exc:
        if run[1] is not None:  # the objective's own exception (budget, callback, a bug): pass it on
            raise run[1] from None
        raise MethodFailed(f"pygmo {name}: {type(exc).__name__}: {exc}") from exc


# ---------------------------------------------------------------------------------------------------- optuna
@dataclass(frozen=True)
class OptunaOptions(Options):
    """Options of ``optuna:<SAMPLER>``."""

    batch: int = option(
        1, low=1, doc="trials asked before any is told, evaluated as one batch; 1 (optuna's sequential default)."
    )
    sigma0: float = option(
        CMAOptions.sigma0,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "``optuna:cmaes`` only: the initial step on the unit cube. The project's own ``cmaes`` step "
            "(tuned on training instances only), not optuna's default of a sixth of the range, which "
            "leaves the guess unimproved in 500 evaluations on case1."
        ),
    )


OPTUNA = {
    "tpe": (
        "TPESampler",
        "optuna's TPE sampler (milliseconds a trial); rarely leaves the guess here: its "
        "per-coordinate sampling misses the narrow feasible region",
    ),
    "cmaes": ("CmaEsSampler", "optuna's CMA-ES sampler (cmaes library) from the start point, the project's cmaes step"),
    "qmc": ("QMCSampler", "optuna's quasi-Monte-Carlo sampler: Sobol, unscrambled by default, so the seed is unused"),
    "random": ("RandomSampler", "optuna's uniform random sampler"),
}


def _optuna(name: str):
    def solve(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: OptunaOptions):
        import optuna

        cube = _Cube(obj)
        cls = getattr(optuna.samplers, OPTUNA[name][0])
        kwargs = {"seed": _seed(rng)}
        z0 = cube.to_cube(x0)
        keys = [f"z{i}" for i in range(cube.d)]
        if name == "cmaes":
            kwargs.update(x0=dict(zip(keys, z0.tolist(), strict=True)), sigma0=opts.sigma0)
        with warnings.catch_warnings():  # x0 and sigma0 are deprecated since optuna 4.9 (gone in 6: pinned < 6)
            warnings.simplefilter("ignore", FutureWarning)
            sampler = _library_call(f"optuna {name}", cls, **kwargs)
        nit = 0
        with _quiet_optuna(optuna):
            study = optuna.create_study(sampler=sampler, direction="minimize")
            study.enqueue_trial(dict(zip(keys, z0.tolist(), strict=True)))
            while not obj.exhausted:
                k = min(opts.batch, obj.remaining)
                trials = [_library_call(f"optuna {name} ask", study.ask) for _ in range(k)]
                Z = np.array(
                    [[_library_call(f"optuna {name}", t.suggest_float, key, 0.0, 1.0) for key in keys] for t in trials]
                )
                f = _told(cube(Z))
                for t, v in zip(trials, f, strict=True):
                    _library_call(f"optuna {name} tell", study.tell, t, float(v))
                nit += 1
        return nit, f"optuna {name}: {len(study.trials)} trials"

    return solve


class _quiet_optuna:
    """Optuna logs every trial at INFO; silence it for the run and restore the caller's level."""

    def __init__(self, optuna) -> None:
        self.logging = optuna.logging

    def __enter__(self):
        self.level = self.logging.get_verbosity()
        self.logging.set_verbosity(self.logging.WARNING)

    def __exit__(self, *exc):
        self.logging.set_verbosity(self.level)


# ----------------------------------------------------------------------------------------------------- scipy
@dataclass(frozen=True)
class ScipyGlobalOptions(Options):
    """Options of ``scipy:<NAME>``: none; each runs at scipy's defaults until the budget is spent."""


def _scipy(name: str):
    def solve(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: ScipyGlobalOptions):
        import scipy.optimize as so

        # scipy's own box, not the unit cube: dual annealing's visiting steps and basin hopping's stepsize are
        # absolute lengths, so the cube would change how far they jump (see the module's docstring)
        lo, hi = obj.lower, obj.upper
        box = list(zip(lo.tolist(), hi.tolist(), strict=True))

        def f(x):
            return float(_told(obj(np.clip(x, lo, hi)[None]))[0])

        budget = max(1, obj.remaining)
        if name == "dual_annealing":
            res = _library_call(name, so.dual_annealing, f, box, x0=x0, maxfun=budget, rng=rng)
        elif name == "direct":
            res = _library_call(name, so.direct, f, box, maxfun=budget)
        elif name == "shgo":
            if len(x0) > SHGO_MAX_DIM:  # its triangulations grow exponentially with d: a hang, not a result
                raise MethodFailed(
                    f"scipy shgo: {len(x0)} variables; its triangulation is practical up to {SHGO_MAX_DIM}"
                )
            res = _library_call(name, so.shgo, f, box, sampling_method="sobol", options={"maxfev": budget})
        else:  # basinhopping with SLSQP as the local step: exact gradients where the problem has them
            view = SmoothView(obj) if obj.problem.has_smooth_constraints else None
            local = {"method": "SLSQP", "bounds": box}
            if view is not None:

                def fun(x):
                    sm = view.at(np.clip(x, lo, hi), True)
                    return float(_told(np.array([sm.cost]))[0]), sm.grad

                cons = [
                    {
                        "type": "ineq",
                        "fun": lambda x: view.at(x, False).ineq,
                        "jac": lambda x: view.at(x, True).ineq_jac,
                    }
                ]
                if view.at(x0, False).eq.size:
                    cons.append(
                        {"type": "eq", "fun": lambda x: view.at(x, False).eq, "jac": lambda x: view.at(x, True).eq_jac}
                    )
                local.update(jac=True, constraints=cons)
                res = _library_call(name, so.basinhopping, fun, x0, niter=10**9, minimizer_kwargs=local, rng=rng)
            else:
                res = _library_call(name, so.basinhopping, f, x0, niter=10**9, minimizer_kwargs=local, rng=rng)
        return int(getattr(res, "nit", 0)), f"scipy {name}: {getattr(res, 'message', '')}"

    return solve


#: Beyond this many variables ``scipy:shgo`` is recorded as failed instead of run: its triangulation grows
#: exponentially with the dimension (600 evaluations of a sphere: 0.5 s at 4 variables, 18 s at 6; 8 and 18
#: did not finish in minutes).
SHGO_MAX_DIM = 5

SCIPY = {
    "dual_annealing": "scipy's dual annealing (generalised simulated annealing with L-BFGS-B local search)",
    "direct": "scipy's DIRECT (Lipschitz rectangles; deterministic, the seed is unused)",
    "shgo": f"scipy's SHGO, Sobol sampling (deterministic); up to {SHGO_MAX_DIM} variables, recorded as failed beyond",
    "basinhopping": "scipy's basin hopping with SLSQP local steps (exact gradients and constraint Jacobians)",
}


def _register_all() -> None:
    for name, summary in NEVERGRAD.items():
        register_method(
            f"nevergrad:{name}", NevergradOptions, summary, library="nevergrad", module="nevergrad", extra="nevergrad"
        )(_nevergrad(name))
    register_prefix("nevergrad", _nevergrad_spec)
    for name, (_, summary) in PYGMO.items():
        register_method(f"pygmo:{name}", PygmoOptions, summary, library="pygmo", module="pygmo", extra="pygmo")(
            _pygmo(name)
        )
    for name, (_, summary) in OPTUNA.items():
        ignores = () if name == "cmaes" else ("sigma0",)
        register_method(
            f"optuna:{name}",
            OptunaOptions,
            summary,
            library="optuna",
            module="optuna",
            extra="optuna",
            deterministic=name == "qmc",
            ignores=ignores,
        )(_optuna(name))
    for name, summary in SCIPY.items():
        register_method(
            f"scipy:{name}",
            ScipyGlobalOptions,
            summary,
            library="scipy",
            module="scipy",
            deterministic=name in ("direct", "shgo"),
        )(_scipy(name))


_register_all()
