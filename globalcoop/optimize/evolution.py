"""Population methods on their libraries: CMA-ES (``cma``), GAs (``pymoo``), DE (``scipy``; ``de`` is in :mod:`.shade`).

The GAs and DE search the unit cube mapped affinely onto the problem's
bounds, so that one step size fits every coordinate (speeds and turn rates
have different ranges); CMA-ES gets the same steps from pycma's per-coordinate
spreads (``CMA_stds``) in the problem's own box, where pycma's bound handling
works as its authors use it (``cmaes-cube`` keeps the cube).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GlobalcoopError
from .base import BudgetExhausted, Objective, Options, Stall, flat
from .options import option
from .registry import register_method, register_variants
from .space import UnitCube, finite, reflect

__all__ = ["CMAOptions", "DEOptions", "GAOptions", "cma_popsize"]


# ------------------------------------------------------------------- CMA-ES
@dataclass(frozen=True)
class CMAOptions(Options):
    """Options of ``cmaes`` (and of ``cmaes-cube``, ``-ipop`` and ``-single``: other ``space`` and ``restarts``)."""

    popsize: int | None = option(None, low=2, doc="population of the first run (default: cma's own, ``4 + 3 ln d``).")
    sigma0: float = option(
        0.055,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "initial step, as a fraction of each coordinate's range. The default, 0.055, was tuned on "
            "training instances only (``experiments/tune.py``: 14 TPE trials on ``<family>-train-0`` of "
            "every family, 2 seeds, 5,000 evaluations, repair): the mean gain over the straight guess was "
            "5.18 nats at 0.055 against 5.09 at the former 0.05, flat from 0.01 to 0.09, and 2.9 at 0.16. "
            "Small, because the feasible region around a trajectory is narrow next to the bounds (the "
            "turning limit allows ``|w| <= |V| / r_min``)."
        ),
    )
    restarts: str = option(
        "bipop",
        choices=("bipop", "ipop", "none"),
        doc=(
            "``\"bipop\"`` (the default of ``cmaes``): Hansen's BI-population restarts (2009), as pycma's "
            "``fmin(..., bipop=True)`` schedules them: runs with a doubling large population alternate "
            "with runs of a small population and a smaller step, each regime given the same share of "
            'evaluations; ``"ipop"`` doubles the population at every restart (Auger & Hansen 2005; the '
            'default of ``cmaes-ipop``, the first ``cmaes``); ``"none"`` runs once (``cmaes-single``). '
            "Every restart starts from a uniform random point."
        ),
    )
    active: bool = option(
        True, doc="pycma's active covariance update (``CMA_active``, Jastrebski & Arnold 2006), pycma's default."
    )
    space: str = option(
        "box",
        choices=("cube", "box"),
        doc=(
            "where pycma searches. ``\"box\"`` (the default): the problem's own coordinates, each one's first "
            "spread scaled to its range (``CMA_stds``), so that the steps are those of the cube and only "
            "pycma's boundary transformation differs: its margins, ``min((ub - lb) / 2, (1 + |lb|) / 20)``, "
            "are 3% of the range on bbob's ``[-5, 5]`` (where pycma's own users and ``raw:bipop`` search) and "
            '5% on the unit cube. ``"cube"``: the unit cube mapped affinely onto the bounds (``cmaes-cube``, '
            "the default before). Chosen on training data only: on ``bbob`` instances 4 to 9, all 24 "
            "functions in 2 / 5 / 10 / 20-D at 1,000 x d and ``sigma0`` 0.2 (``experiments/tune_methods.py "
            "cmaes``, ``results/tuning/cmaes-space-i04-09.csv``), the box reached 0.799 / 0.673 / 0.592 / "
            "0.545 of the targets, the cube 0.792 / 0.655 / 0.590 / 0.517 (over the 576 problems +0.014, 95% "
            "bootstrap interval [-0.004, +0.033], Wilcoxon p = 0.04, 133 problems better and 103 worse) and "
            "pycma's BIPOP called directly 0.798 / 0.659 / 0.595 / 0.522; on the families' ``-train-1`` to "
            "``-train-4`` (20 instances, 3 seeds, 20,000 evaluations, repair; "
            "``experiments/ga_trajectories_train.py``, ``results/tuning/ga-trajectories-train-cmaes-space.csv``) "
            "the median gap to the best run was 0.040 nats against the cube's 0.068 (paired: 32 runs lower, "
            "26 higher, 2 equal; Wilcoxon p = 0.23)."
        ),
    )
    restart_sigma: float | None = option(
        0.2,
        low=0,
        high=1,
        doc=(
            "the step of a restart from a uniform random point, as a fraction of each coordinate's range "
            "(BIPOP's small regime scales it down as it scales ``sigma0``); None: ``sigma0``. A restart "
            'has no guess to stay near, so the default is 0.2, the "fifth of the range" pycma and COCO\'s '
            "BIPOP entries start from, checked on ``bbob``'s training instances only "
            "(``experiments/tune_methods.py cmaes``, ``results/tuning/cmaes-*.csv``): over instances 4 to "
            "6 in 2 / 5 / 10 / 20-D it reached 0.838 / 0.663 / 0.642 / 0.551 of the targets against 0.777 "
            "/ 0.648 / 0.609 / 0.546 with restarts at ``sigma0`` (0.3: 0.787 / 0.681 / 0.623 / 0.545), "
            "and over instances 4 to 15 in 2-D 0.811 against 0.793. ``sigma0`` itself stays the "
            "trajectories' choice: a first step of 0.2 as well reached 0.802 there."
        ),
    )


class _Box:
    """The problem's own coordinates behind :class:`~.space.UnitCube`'s interface (``cmaes`` with ``space="box"``)."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.d = len(lower)
        self.zlower, self.zupper = np.array(lower, dtype=float), np.array(upper, dtype=float)

    def to_cube(self, x: np.ndarray) -> np.ndarray:
        return np.array(x, dtype=float)

    def from_cube(self, z: np.ndarray) -> np.ndarray:
        return z


def cma_popsize(d: int) -> int:
    """CMA-ES's default population in ``d`` dimensions, pycma's ``4 + int(3 ln d)``."""
    return 4 + int(3 * np.log(d))


def run_cmaes(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: CMAOptions) -> tuple[int, str]:
    """CMA-ES with BIPOP or IPOP restarts (or none) until ``obj``'s budget is spent.

    The restart schedule is pycma's own ``fmin`` loop written out, because
    that loop draws the small regime's population and step from numpy's
    global random state; here they come from ``rng``. The runs themselves
    are pycma's ask/tell with its bound handling.
    """
    import cma

    integers = list(obj.problem.integers)
    # on the cube, integer coordinates stay on their lattice for pycma's handling
    cube = _Box(obj.lower, obj.upper) if opts.space == "box" else UnitCube(obj.lower, obj.upper, integers)
    d = cube.d
    z0 = cube.to_cube(x0)
    popsize0 = opts.popsize or cma_popsize(d)
    # pycma needs two coordinates: one variable searches beside a second that nothing reads
    dim, z0 = (2, np.append(z0, 0.5)) if d == 1 else (d, z0)
    zlower, zupper = np.append(cube.zlower, 0.0)[:dim], np.append(cube.zupper, 1.0)[:dim]
    # what every run of this search shares: its bounds, steps scaled to each range where the ranges differ (the
    # box, or the lattice coordinates of integers: pycma's integer handling), its integer coordinates
    if opts.space == "box" or integers:
        space = {"bounds": [zlower.tolist(), zupper.tolist()], "CMA_stds": (zupper - zlower).tolist()}
    else:
        space = {"bounds": [0.0, 1.0]}
    if integers:
        space["integer_variables"] = integers
    nit, runs, n_large = 0, 0, 0
    small_evals, large_evals = 0, 0
    maxiter0: float | None = None
    popsize, sigma, maxiter = popsize0, opts.sigma0, None
    sigma_r = opts.sigma0 if opts.restart_sigma is None else opts.restart_sigma
    while not obj.exhausted:
        regime = "small"  # the first run counts as a small one (pycma's fmin and Hansen 2009)
        if runs:
            z0 = rng.uniform(zlower, zupper)
            if opts.restarts == "ipop":
                n_large += 1
                popsize, sigma = popsize0 * 2**n_large, sigma_r
            elif small_evals < max(1, large_evals):  # bipop: an interleaved small run
                u1, u2 = rng.random(2)
                sigma = sigma_r * 0.01**u1
                popsize = max(2, int(popsize0 * (2**n_large) ** (u2**2)))
                maxiter = min(maxiter0, 0.5 * large_evals / popsize)
            else:
                regime = "large"
                n_large += 1
                popsize, sigma, maxiter = popsize0 * 2**n_large, sigma_r, maxiter0
        runs += 1
        settings = space | {
            "popsize": popsize,
            "CMA_active": opts.active,
            # our generator, not numpy's global state (seed=nan: cma seeds nothing)
            "randn": lambda *shape: rng.standard_normal(shape),
            "seed": np.nan,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "tolflatfitness": 10,
            "maxfevals": obj.remaining,
        }
        if maxiter is not None:
            settings["maxiter"] = max(1.0, maxiter)
        es = cma.CMAEvolutionStrategy(z0, sigma, settings)
        if maxiter0 is None:
            maxiter0 = float(es.opts["maxiter"])
        before = obj.nfev
        while not es.stop() and not obj.exhausted:
            Z = np.array(es.ask())
            f = obj(cube.from_cube(Z[:, :d]))
            es.tell(list(Z), finite(f).tolist())
            nit += 1
        if regime == "small":
            small_evals += obj.nfev - before
        else:
            large_evals += obj.nfev - before
        if opts.restarts == "none":
            break
    return nit, f"{runs} CMA-ES run(s), last population {popsize}"


@dataclass(frozen=True)
class CMACubeOptions(CMAOptions):
    """Options of ``cmaes-cube``: those of :class:`CMAOptions`, on the unit cube (``cmaes`` before ``space``)."""

    space: str = "cube"


@dataclass(frozen=True)
class CMAIPOPOptions(CMACubeOptions):
    """Options of ``cmaes-ipop``: IPOP restarts at ``sigma0`` on the unit cube (the first ``cmaes``)."""

    restarts: str = "ipop"
    restart_sigma: float | None = None


@dataclass(frozen=True)
class CMASingleOptions(CMACubeOptions):
    """Options of ``cmaes-single``: one run on the unit cube by default."""

    restarts: str = "none"


# one solver, four names: the options class sets the restart rule and the space (former defaults keep their bits)
register_variants(
    run_cmaes,
    ("cmaes", CMAOptions, "CMA-ES (cma, ask/tell, active update, cma's bound handling in the box) with BIPOP restarts"),
    ("cmaes-cube", CMACubeOptions, "CMA-ES (cma) with BIPOP restarts on the unit cube: the second default cmaes"),
    ("cmaes-ipop", CMAIPOPOptions, "CMA-ES (cma) with IPOP restarts: the first default cmaes"),
    ("cmaes-single", CMASingleOptions, "CMA-ES (cma), one run without restarts, on the unit cube"),
)


# ---------------------------------------------------------------------- GA
#: The text of ``GAOptions``'s ``pop_size``, ``eta_crossover``, ``eta_mutation``.
_GAOPTIONS_POP_SIZE = (
    "pymoo's parameters; the defaults are pymoo's SBX/PM defaults (15, 20) and a population of 64, not tuned."
)


@dataclass(frozen=True)
class GAOptions(Options):
    """Options of ``ga-sbx``, the former ``ga`` (pymoo's GA with SBX crossover and polynomial mutation)."""

    pop_size: int = option(64, low=4, doc=_GAOPTIONS_POP_SIZE)
    eta_crossover: float = option(15.0, low=0, open_low=True, doc=_GAOPTIONS_POP_SIZE)
    eta_mutation: float = option(20.0, low=0, open_low=True, doc=_GAOPTIONS_POP_SIZE)
    native_constraints: bool | None = option(
        None,
        doc=(
            "pass the violation to pymoo as a constraint (feasibility-first selection) instead of using "
            "the penalised objective; default: only when the problem is not in penalty mode."
        ),
    )


@register_method("ga-sbx", GAOptions, "real-coded GA (pymoo: SBX crossover, polynomial mutation): the former ga")
def _ga_sbx(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: GAOptions):
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.optimize import minimize as pymoo_minimize

    native = opts.native_constraints
    if native is None:
        native = not obj.problem.penalty_mode
    native = native and obj.problem.n_constraints > 0
    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d

    class _Wrapped(Problem):
        def __init__(self):
            k = obj.problem.n_constraints if native else 0
            super().__init__(n_var=d, n_obj=1, n_ieq_constr=k, xl=0.0, xu=1.0)

        def _evaluate(self, Z, out, *args, **kwargs):
            if obj.exhausted:
                raise BudgetExhausted
            ev = obj.evaluate(cube.from_cube(Z))
            if native:
                out["F"] = finite(ev.cost)
                # per kind, the worst violation over its strict tolerance: pymoo's G <= 0 is feasible
                out["G"] = np.where(np.isfinite(ev.excess), ev.excess, 1e12)
            else:
                out["F"] = finite(ev.objective)

    start = np.vstack([cube.to_cube(x0), rng.uniform(0.0, 1.0, (opts.pop_size - 1, d))])
    algo = GA(
        pop_size=opts.pop_size,
        sampling=start,
        crossover=SBX(eta=opts.eta_crossover, prob=0.9),
        mutation=PM(eta=opts.eta_mutation),
        eliminate_duplicates=True,
    )
    res = pymoo_minimize(_Wrapped(), algo, ("n_eval", obj.remaining), seed=int(rng.integers(2**31 - 1)), verbose=False)
    return int(res.algorithm.n_gen or 0), "pymoo GA finished"


#: The text of ``G3PCXOptions``'s ``eta``, ``zeta``.
_G3PCXOPTIONS_ETA = (
    "PCX's spreads across and along the parents' centroid direction (Deb et al.'s 0.1 both; 0.03, "
    "0.05 and 0.3 did worse on the trajectories' training instances, "
    "``results/tuning/ga-trajectories-train-2.csv``, ``-3``)."
)


@dataclass(frozen=True)
class G3PCXOptions(Options):
    """Options of ``ga``: a G3 GA (Deb, Anand & Joshi 2002) with PCX and SBX offspring, one family a batch, restarts.

    Each generation breeds one family from the best point and two others
    chosen at random: one offspring by Deb et al.'s parent-centric crossover
    (PCX, rotation invariant), one by simulated binary crossover of the best
    and the second parent followed by polynomial mutation (SBX + PM, the
    coordinate-wise operators of ``ga-sbx``); both are pymoo's. The two
    offspring and two random members compete for those members' places (G3).
    ``sbx=False`` breeds two PCX offspring: Deb et al.'s G3PCX.

    Defaults compared on COCO's ``bbob`` instances 4 to 15 and the families'
    ``-train-0`` instances only (``experiments/tune_methods.py ga``,
    ``experiments/ga_trajectories_train.py``), never on those reported.
    """

    pop_size: int = option(
        150,
        low=4,
        doc=(
            "the population. Deb et al. use 100; the default, 150, chosen with ``sbx`` on training data only. "
            "On the families' training instances (``experiments/ga_trajectories_train.py``) 100 / 150 / 200 "
            "had median gaps of 0.14 / 0.05 / 0.12 nats on ``-train-0`` (2 seeds, ``results/tuning/"
            "ga-trajectories-train-5.csv``) and 0.21 / 0.07 / 0.20 on ``-train-1`` to ``-train-4`` (20 "
            "instances, 3 seeds, ``-6.csv``; ``ga-sbx`` 0.15): over those 60 runs, 150 against 200 -0.060 "
            "nats (Wilcoxon p = 0.026), against ``ga-sbx`` -0.022 (p = 0.56). On ``bbob``'s instances 4 and "
            "5 (``experiments/tune_methods.py ga``, ``results/tuning/ga-i04-05-pop150.csv``) 150 and 200 "
            "reached 0.791 / 0.568 / 0.406 / 0.364 and 0.799 / 0.536 / 0.411 / 0.360 of the targets in 2 / 5 "
            "/ 10 / 20-D (150 - 200 over the 192 problems: +0.006, 95% bootstrap interval [-0.022, +0.035]); "
            "earlier, 100 / 200 / 300 0.48 / 0.53 / 0.53 over all four (``ga-i04-05-pop*.csv``). G3PCX alone "
            "(``sbx=False``) at 100 / 200 / 300 / 400 reached 0.64 / 0.37 / 0.35 / 0.32, 0.73 / 0.44 / "
            "0.35 / 0.33, 0.72 / 0.43 / 0.36 / 0.36 and 0.69 / 0.41 / 0.36 / 0.35 in 2 / 5 / 10 / 20-D; "
            "below 100 it stalls (30: 0.16 in all)."
        ),
    )
    families: int = option(
        1,
        low=1,
        doc=(
            "G3 families bred from the same population and evaluated as one batch, then replaced one "
            "after the other. Deb et al. breed one family at a time, and so does the default: on "
            "``bbob``'s training instances 4-5, two families a batch reached 0.32 of the targets against "
            "0.42 for one (G3PCX, ``results/tuning/ga-i04-05.csv``), as the best point, every family's "
            "centre, then moves half as often."
        ),
    )
    eta: float = option(0.1, low=0, open_low=True, doc=_G3PCXOPTIONS_ETA)
    zeta: float = option(0.1, low=0, open_low=True, doc=_G3PCXOPTIONS_ETA)
    restarts: bool = option(
        True,
        doc=(
            "start again from a fresh random population when the current one has stagnated (``patience x "
            "pop_size`` evaluations without an improvement of its best by more than 1e-12 relative, or "
            "values equal to rounding), while budget remains (not in the paper, which runs once). On "
            "``bbob``'s training instances 4 and 5 they add a little to G3PCX (0.466 of the targets "
            "against 0.460 without); on the trajectories' training instances they change nothing "
            "(``results/tuning/``)."
        ),
    )
    patience: int = option(10, low=1, doc="as above (not tuned: 10).")
    pop_growth: float = option(
        1.0,
        low=1,
        doc=(
            "the population of each restart over the previous one (default 1: as large again; doubling it "
            "from 100, as IPOP-CMA-ES does, reached 0.415 of the targets on instances 4 and 5, against "
            "0.421 without)."
        ),
    )
    init_spread: float | None = option(
        None,
        low=0,
        doc=(
            "None (the default): the first population uniform in the box, as Deb et al. and every "
            "restart; a number: Gaussian around the start point with this std as a fraction of each "
            "coordinate's range (reflected into the box). 0.055 (``cmaes``'s step) narrows G3PCX's gap on "
            "the families' training instances from 0.50 to 0.24 nats (``ga-sbx``: 0.17; "
            "``experiments/ga_trajectories_train.py``) but costs ``bbob`` instances 4 and 5 in 2-D (0.51 "
            "of the targets against 0.72), so it is not the default."
        ),
    )
    init_share: float = option(
        1.0,
        low=0,
        high=1,
        doc=(
            "with ``init_spread``, the share of the first population drawn around the start point (the "
            "rest uniform in the box; 0.25 and 0.5 did not help G3PCX on the trajectories' training "
            "instances)."
        ),
    )
    sbx: bool = option(
        True,
        doc=(
            "the second offspring from SBX + PM (eta 15 and 20, pymoo's SBX/PM probabilities) rather than "
            "PCX. Chosen on training data only: on ``bbob``'s instances 4 and 5 "
            "(``experiments/tune_methods.py ga``, ``results/tuning/ga-i04-05-sbx.csv``) G3 with PCX + SBX "
            "at a population of 200 reached 0.80 / 0.54 / 0.41 / 0.36 of the targets in 2 / 5 / 10 / 20-D "
            "against G3PCX's 0.72 / 0.43 / 0.36 / 0.36; on the families' training instances "
            "(``experiments/ga_trajectories_train.py``, ``results/tuning/ga-trajectories-train-5.csv``) "
            "its median gap was 0.12 nats against 0.20 for ``ga-sbx`` and 0.46-0.57 for G3PCX (``-4``, "
            "``-3``), which no population, spread or start of G3PCX's own closed (``-2``, ``-3``: 0.22 at "
            "best)."
        ),
    )


def _g3_generation(
    obj: Objective, cube: UnitCube, rng: np.random.Generator, Z: np.ndarray, f: np.ndarray, k: int, opts: G3PCXOptions
) -> None:
    """``k`` G3 families from ``(Z, f)``, evaluated as one batch, replaced in place one family after another."""
    from pymoo.operators.crossover.pcx import pcx

    n, d = Z.shape
    best = int(np.argmin(f))
    # parents of each family: the best (PCX's index parent) and two distinct others at random
    others = np.stack([rng.choice(n - 1, 2, replace=False) for _ in range(k)])
    others = others + (others >= best)
    P = np.stack([np.broadcast_to(Z[best], (k, d)), Z[others[:, 0]], Z[others[:, 1]]])  # (3, k, d)
    eta, zeta = np.full((k, 1), opts.eta), opts.zeta
    if opts.sbx:  # one PCX child, one SBX + PM child a family
        from pymoo.operators.crossover.sbx import cross_sbx
        from pymoo.operators.mutation.pm import mut_pm

        lo, hi = np.zeros(d), np.ones(d)
        child = cross_sbx(
            P[:2], lo, hi, np.full((k, 1), 15.0), np.full((k, 1), 0.5), np.full((k, 1), 0.5), random_state=rng
        )[0]
        child = mut_pm(child, lo, hi, np.full(k, 20.0), np.full(k, min(0.5, 1.0 / d)), False, random_state=rng)
        kids = np.vstack([reflect(pcx(P, eta, zeta, index=0, random_state=rng)), child])
    else:
        kids = np.vstack([pcx(P, eta, zeta, index=0, random_state=rng) for _ in range(2)])  # two offspring a family
        kids = reflect(kids)
    fk = finite(obj(cube.from_cube(kids)))
    for j in range(k):  # the best two of two random members and the family's two offspring replace those members
        r = rng.choice(n, 2, replace=False)
        pool_Z = np.vstack([Z[r], kids[[j, k + j]]])
        pool_f = np.concatenate([f[r], fk[[j, k + j]]])
        keep = np.argsort(pool_f, kind="stable")[:2]
        Z[r], f[r] = pool_Z[keep], pool_f[keep]


@dataclass(frozen=True)
class G3PCXPureOptions(G3PCXOptions):
    """Options of ``ga-g3pcx``: those of :class:`G3PCXOptions`, two PCX offspring a family, a population of 300.

    Deb et al.'s G3PCX (with restarts), the ``ga`` of issue 33 before the SBX offspring joined it: it made
    the committed ``ga`` records of that issue, which are now this method's.
    """

    pop_size: int = 300
    sbx: bool = False


def _g3(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: G3PCXOptions):
    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d
    runs, nit = 0, 0
    while not obj.exhausted:
        n = min(round(opts.pop_size * opts.pop_growth**runs), max(obj.remaining, 4))
        Z = rng.uniform(0.0, 1.0, (n, d))
        if runs == 0:
            if opts.init_spread is not None:  # the first population (or a share of it) around the start point
                m = round(opts.init_share * n)
                Z[:m] = reflect(cube.to_cube(x0) + opts.init_spread * rng.standard_normal((m, d)))
            Z[0] = cube.to_cube(x0)
        runs += 1
        f = finite(obj(cube.from_cube(Z)))
        k = opts.families
        stall = Stall(f.min(), obj.nfev)
        while not obj.exhausted:
            _g3_generation(obj, cube, rng, Z, f, k, opts)
            nit += 1
            stalled = stall.update(f.min(), obj.nfev)
            if opts.restarts and (stalled >= opts.patience * n or flat(f)):
                break
        if not opts.restarts:
            break
    return nit, f"{runs} G3 run(s), {nit} batches of families"


register_variants(
    _g3,
    (
        "ga",
        G3PCXOptions,
        "real-coded GA: generalised generation gap (G3) with pymoo's parent-centric and simulated "
        "binary crossovers, one family a batch, restarts",
    ),
    (
        "ga-g3pcx",
        G3PCXPureOptions,
        "real-coded GA: G3PCX (Deb et al. 2002, pymoo's PCX), one family a batch, restarts: the ga of issue 33",
    ),
)


# ---------------------------------------------------------------------- DE
#: The text of ``DEOptions``'s ``strategy``, ``mutation``, ``recombination``.
_DEOPTIONS_STRATEGY = "scipy's parameters, at scipy's defaults."


@dataclass(frozen=True)
class DEOptions(Options):
    """Options of ``de-best1bin``, the former ``de`` (scipy's ``differential_evolution``, vectorised)."""

    popsize: int = option(
        5,
        low=1,
        doc=(
            "population = ``popsize * d`` (scipy's convention); 5 rather than scipy's 15 so that a "
            "20,000-evaluation budget allows about 50 generations on the paper cases (chosen by that "
            "arithmetic, not tuned)."
        ),
    )
    strategy: str = option(
        "best1bin",
        choices=(
            "best1bin",
            "best1exp",
            "rand1bin",
            "rand1exp",
            "rand2bin",
            "rand2exp",
            "randtobest1bin",
            "randtobest1exp",
            "currenttobest1bin",
            "currenttobest1exp",
            "best2exp",
            "best2bin",
        ),
        doc=_DEOPTIONS_STRATEGY,
    )
    mutation: tuple[float, float] = option((0.5, 1.0), low=0, high=2, doc=_DEOPTIONS_STRATEGY)
    recombination: float = option(0.7, low=0, high=1, doc=_DEOPTIONS_STRATEGY)

    def _check(self) -> None:
        if self.mutation[0] > self.mutation[1] or self.mutation[1] >= 2:
            raise GlobalcoopError(f"mutation must be (low, high) with 0 <= low <= high < 2, got {self.mutation!r}")


@dataclass(frozen=True)
class DERand1Options(DEOptions):
    """Options of ``de-rand1bin``: those of ``de-best1bin``, with Storn & Price's classic DE/rand/1/bin."""

    strategy: str = "rand1bin"


def _scipy_de(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: DEOptions):
    from scipy.optimize import differential_evolution

    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d

    def f(ZT):  # scipy passes (d, S) when vectorized
        return finite(obj(cube.from_cube(ZT.T)))

    res = differential_evolution(
        f,
        [(0.0, 1.0)] * d,
        strategy=opts.strategy,
        popsize=opts.popsize,
        mutation=tuple(opts.mutation),
        recombination=opts.recombination,
        maxiter=10**9,
        tol=0.0,
        atol=0.0,
        polish=False,
        init="latinhypercube",
        x0=cube.to_cube(x0),
        rng=rng,
        vectorized=True,
        updating="deferred",
        callback=lambda intermediate_result: obj.exhausted,
    )
    # scipy says "callback function requested stop early" when the budget stops it: say it in the project's words
    return int(res.nit), "evaluation budget spent" if obj.exhausted else str(res.message)


register_variants(
    _scipy_de,
    ("de-best1bin", DEOptions, "differential evolution (scipy, best1bin, vectorized, deferred): the former de"),
    ("de-rand1bin", DERand1Options, "differential evolution (scipy, the classic rand1bin, vectorized, deferred)"),
)
