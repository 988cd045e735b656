"""Simulated annealing: generalised simulated annealing (``sa``) and textbook Metropolis chains (``sa-metropolis``).

``sa`` is the generalised simulated annealing of Tsallis & Stariolo (1996)
with the acceptance rule, the re-annealing and the local phase of Xiang et
al. (1997, 2013), as ``scipy.optimize.dual_annealing`` implements them, its
constants and its decisions written out step by step (``VisitingDistribution``,
``StrategyChain``, ``dual_annealing`` in scipy's ``_dual_annealing.py``),
with two changes that keep it fast on a batched evaluator:

- ``chains`` independent chains run in lock-step, each visit of the
  strategy chain one batch of ``chains`` points;
- the local phase is L-BFGS-B (scipy's, as dual annealing's) with forward
  differences, the point and its ``d`` neighbours evaluated as one batch;
  on a problem with smooth constraints (a trajectory), it is the project's
  SLSQP with forward differences, the constraints as constraints, where
  L-BFGS-B would crawl along the penalty's kinks.

Why not scipy's own: it proposes one point per call, while the cost
evaluator amortises its per-call overhead over a batch (one row alone costs
as much as ~100 rows in a batch of 256, see ``results/bench.md``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import GlobalcoopError
from .base import Objective, Options
from .options import option
from .registry import register_method
from .space import LARGE, UnitCube, finite, reflect

__all__ = ["GSAOptions", "SAOptions"]


#: The text of ``SAOptions``'s ``step0``, ``step1``.
_SAOPTIONS_STEP0 = (
    "Gaussian proposal std at the start and the end, as a fraction of each coordinate's range (geometric in between)."
)


@dataclass(frozen=True)
class SAOptions(Options):
    """Options of ``sa-metropolis``, the former ``sa``.

    None of the defaults is tuned: they are common textbook choices (a
    thousandfold cooling, steps from 2% to 0.2% of the range).
    """

    chains: int = option(16, low=1, doc="chains run in lock-step (one batch per step).")
    step0: float = option(0.02, low=0, high=1, open_low=True, doc=_SAOPTIONS_STEP0)
    step1: float = option(0.002, low=0, high=1, open_low=True, doc=_SAOPTIONS_STEP0)
    t_ratio: float = option(
        1e-3,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "final temperature over the initial one (geometric schedule). The initial temperature accepts "
            "the median uphill move of the first proposals with probability 1/2, measured among the "
            "finite ones."
        ),
    )

    def _check(self) -> None:
        if self.step1 > self.step0:
            raise GlobalcoopError(f"need step1 <= step0, got step0 = {self.step0!r}, step1 = {self.step1!r}")
        if self.t_ratio >= 1:
            raise GlobalcoopError(f"t_ratio must be in (0, 1), got {self.t_ratio!r}")


@register_method(
    "sa-metropolis", SAOptions, "simulated annealing: batched Metropolis chains, geometric cooling (the former sa)"
)
def _sa(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SAOptions):
    cube = UnitCube(obj.lower, obj.upper)
    steps = max(1, obj.remaining // opts.chains - 1)
    z = np.tile(cube.to_cube(x0), (opts.chains, 1))
    f = np.repeat(obj(cube.from_cube(cube.to_cube(x0[None])))[0], opts.chains)
    # probe moves from the start to set the temperature scale
    probe = reflect(z + opts.step0 * rng.standard_normal(z.shape))
    fp = obj(cube.from_cube(probe))
    up = (fp - f)[np.isfinite(fp) & (fp > f)]
    t0 = float(np.median(up)) / np.log(2.0) if up.size else 1.0
    better = np.isfinite(fp) & (fp < f)
    z = np.where(better[:, None], probe, z)
    f = np.where(better, fp, f)
    nit = 0
    for k in range(steps):
        if obj.exhausted:
            break
        frac = k / max(1, steps - 1)
        temp = t0 * opts.t_ratio**frac
        step = opts.step0 * (opts.step1 / opts.step0) ** frac
        prop = reflect(z + step * rng.standard_normal(z.shape))
        fp = obj(cube.from_cube(prop))
        u = rng.random(opts.chains)
        with np.errstate(over="ignore", invalid="ignore"):
            accept = (fp <= f) | (u < np.exp(-(fp - f) / temp))
        accept &= np.isfinite(fp)
        z = np.where(accept[:, None], prop, z)
        f = np.where(accept, fp, f)
        nit += 1
    return nit, f"{nit} annealing steps of {opts.chains} chains"


# ------------------------------------------------------------- generalised SA
@dataclass(frozen=True)
class GSAOptions(Options):
    """Options of ``sa`` (generalised simulated annealing, dual annealing's rules, batched)."""

    chains: int = option(
        8,
        low=1,
        doc=(
            "chains run in lock-step (one batch a visit). Chosen on training data only, never on what is "
            "reported. On COCO's ``bbob`` instances 4 to 9 (``experiments/tune_methods.py sa``, "
            "``results/tuning/sa-*.csv``) 4 chains reached 0.73 / 0.54 / 0.40 / 0.35 of the targets in 2 "
            "/ 5 / 10 / 20-D, one chain (dual annealing's own algorithm) 0.69 / 0.53 / 0.38 / 0.36, and "
            "scipy's ``dual_annealing`` 0.71 / 0.52 / 0.41 / 0.35, in a third of one chain's time; 4 was "
            "the default. Over instances 4 to 15 (``sa-i04-09-more.csv``, ``sa-i10-15-chains.csv``) 8 "
            "chains reached 0.732 / 0.542 / 0.404 / 0.358 against 4 chains' 0.729 / 0.547 / 0.399 / 0.355 "
            "(over the 1,152 problems +0.002, 95% bootstrap interval [-0.008, +0.011]) in 40% less time; "
            "on the families' ``-train-5`` to ``-train-8`` instances (20 instances, 3 seeds, 20,000 "
            "evaluations, repair; ``experiments/ga_trajectories_train.py``, "
            "``results/tuning/ga-trajectories-train-i05-08-b.csv``) 8 chains ended lower in 30 runs and "
            "higher in 12 (Wilcoxon p = 0.022), the instances' medians 0.018 nats lower at the median: "
            "so 8 is the default."
        ),
    )
    visit: float = option(2.62, low=1, high=3, open_low=True, doc="the visiting parameter q_v: scipy's default.")
    accept: float = option(-5.0, low=-1e4, high=-5, doc="the acceptance parameter q_a: scipy's default.")
    initial_temp: float = option(5230.0, low=0, open_low=True, doc="the initial temperature: scipy's default.")
    restart_temp_ratio: float = option(
        2e-5, low=0, high=1, open_low=True, doc="the temperature ratio that triggers re-annealing: scipy's default."
    )
    scale: float = option(
        10.0,
        low=0,
        open_low=True,
        doc=(
            "the side of the cube the search runs in: each coordinate's range mapped onto ``[0, scale]``. "
            "10, the side of ``bbob``'s box, on which dual annealing's constants were set; the visiting "
            "distribution's step at a given temperature is absolute, so the side fixes its scale."
        ),
    )
    local_search: bool = option(
        True,
        doc=(
            "run the local phase (L-BFGS-B, forward differences in batches; SLSQP with forward "
            "differences on smoothly constrained problems) when the chain finds a new best or stops "
            "improving, as dual annealing does; false: annealing alone."
        ),
    )


class _Visiting:
    """Tsallis & Stariolo's visiting distribution, as scipy's ``VisitingDistribution``, for a batch of chains."""

    TAIL_LIMIT = 1.0e8
    MIN_VISIT_BOUND = 1.0e-10

    def __init__(self, qv: float, span: float, rng: np.random.Generator) -> None:
        from scipy.special import gammaln

        self.qv, self.span, self.rng = qv, span, rng
        f2 = np.exp((4.0 - qv) * np.log(qv - 1.0))
        f3 = np.exp((2.0 - qv) * np.log(2.0) / (qv - 1.0))
        self.f4p = np.sqrt(np.pi) * f2 / (f3 * (3.0 - qv))
        f5 = 1.0 / (qv - 1.0) - 0.5
        self.f6 = np.pi * (1.0 - f5) / np.sin(np.pi * (1.0 - f5)) / np.exp(gammaln(2.0 - f5))

    def draw(self, temperature: float, shape: tuple[int, ...]) -> np.ndarray:
        """Steps of the distorted Cauchy-Lorentz law at ``temperature`` (Tsallis & Stariolo, p. 405)."""
        qv = self.qv
        g = self.rng.normal(size=(*shape, 2))  # scipy's draw order: (x, y) pairs, one a coordinate
        x, y = g[..., 0], g[..., 1]
        factor4 = self.f4p * np.exp(np.log(temperature) / (qv - 1.0))
        x = x * np.exp(-(qv - 1.0) * np.log(self.f6 / factor4) / (3.0 - qv))
        den = np.exp((qv - 1.0) * np.log(np.fabs(y)) / (3.0 - qv))
        return x / den

    def wrap(self, z: np.ndarray) -> np.ndarray:
        z = np.fmod(np.fmod(z, self.span) + self.span, self.span)
        return np.where(np.fabs(z) < self.MIN_VISIT_BOUND, z + self.MIN_VISIT_BOUND, z)

    def visit(self, Z: np.ndarray, step: int, temperature: float) -> np.ndarray:
        """Each chain's next candidate: every coordinate moved (``step < d``) or coordinate ``step - d`` alone."""
        k, d = Z.shape
        if step < d:
            v = self.draw(temperature, (k, d))
            hi, lo = self.rng.uniform(size=(2, k, 1))
            v = np.where(v > self.TAIL_LIMIT, self.TAIL_LIMIT * hi, v)
            v = np.where(v < -self.TAIL_LIMIT, -self.TAIL_LIMIT * lo, v)
            return self.wrap(Z + v)
        v = self.draw(temperature, (k,))
        tail = np.fabs(v) > self.TAIL_LIMIT
        if tail.any():  # drawn only where needed, as scipy does
            v[tail] = np.sign(v[tail]) * self.TAIL_LIMIT * self.rng.uniform(size=int(tail.sum()))
        out = Z.copy()
        j = step - d
        out[:, j] = self.wrap(Z[:, j] + v)
        return out


class _GSARun:
    """The chains' states (scipy's ``EnergyState`` and ``StrategyChain``, one row a chain) and their steps."""

    def __init__(
        self, obj: Objective, cube: UnitCube, rng: np.random.Generator, opts: GSAOptions, x0: np.ndarray
    ) -> None:
        self.obj, self.cube, self.rng, self.opts = obj, cube, rng, opts
        self.S = opts.scale
        self.d = d = cube.d
        k = opts.chains
        self.visiting = _Visiting(opts.visit, self.S, rng)
        # the first chain from x0, the others from uniform points (scipy draws nothing for a given x0)
        Z = np.vstack([cube.to_cube(x0)[None] * self.S, rng.uniform(0.0, self.S, (k - 1, d))])
        self.cur, self.ecur = Z, self._f(Z)
        self.xbest, self.ebest = self.cur.copy(), self.ecur.copy()
        self.xmin, self.emin = self.cur.copy(), self.ecur.copy()
        self.not_improved = np.zeros(k, int)
        self.not_improved_max = np.full(k, 1000)
        self.improved = np.zeros(k, bool)
        self.local_steps = 0

    def _f(self, Z: np.ndarray) -> np.ndarray:
        return finite(self.obj(self.cube.from_cube(Z / self.S)), LARGE)

    def reset(self) -> None:
        """Re-annealing: every chain from a random point (its best so far kept)."""
        k = len(self.cur)
        self.cur = self.rng.uniform(0.0, self.S, (k, self.d))
        self.ecur = self._f(self.cur)
        self.xbest = np.where((self.ecur < self.ebest)[:, None], self.cur, self.xbest)
        self.ebest = np.minimum(self.ecur, self.ebest)

    def chain(self, i: int, temperature: float) -> None:
        """One strategy chain of ``2 d`` visits (scipy's ``StrategyChain.run``)."""
        qa = self.opts.accept
        t_step = temperature / float(i + 1)
        self.not_improved += 1
        self.improved[:] = i == 0
        for j in range(2 * self.d):
            X = self.visiting.visit(self.cur, j, temperature)
            e = self._f(X)
            down = e < self.ecur
            best = down & (e < self.ebest)
            # uphill: accepted with the generalised Metropolis probability (one uniform draw an uphill chain)
            r = np.full(len(e), np.inf)
            r[~down] = self.rng.uniform(size=int((~down).sum()))
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                pqv_temp = 1.0 - (1.0 - qa) * (e - self.ecur) / t_step
                pqv = np.where(pqv_temp > 0, np.exp(np.log(np.maximum(pqv_temp, 1e-300)) / (1.0 - qa)), 0.0)
            up = ~down & (r <= pqv)
            move = down | up
            self.cur = np.where(move[:, None], X, self.cur)
            self.ecur = np.where(move, e, self.ecur)
            self.xbest = np.where(best[:, None], X, self.xbest)
            self.ebest = np.where(best, e, self.ebest)
            self.improved |= best
            self.not_improved[best] = 0
            self.xmin = np.where(up[:, None], self.cur, self.xmin)
            stuck = ~down & (self.not_improved >= self.not_improved_max) & ((j == 0) | (self.ecur < self.emin))
            self.emin = np.where(stuck, self.ecur, self.emin)
            self.xmin = np.where(stuck[:, None], self.cur, self.xmin)

    def local_phase(self) -> None:
        """scipy's ``StrategyChain.local_search``, chain by chain."""
        if not self.opts.local_search:
            return
        for c in range(len(self.cur)):
            if self.improved[c]:
                e, x = self._local(self.xbest[c], self.ebest[c])
                if e < self.ebest[c]:
                    self.not_improved[c] = 0
                    self.xbest[c], self.ebest[c] = x, e
                    self.cur[c], self.ecur[c] = x, e
            if self.not_improved[c] >= self.not_improved_max[c]:
                e, x = self._local(self.xmin[c], self.emin[c])
                self.xmin[c], self.emin[c] = x, e
                self.not_improved[c] = 0
                self.not_improved_max[c] = self.d
                if e < self.ebest[c]:
                    self.xbest[c], self.ebest[c] = x, e
                    self.cur[c], self.ecur[c] = x, e

    def _local(self, z: np.ndarray, e: float) -> tuple[float, np.ndarray]:
        """The local phase from ``z``: its end point and value if better than ``e``, else ``(e, z)``.

        For a problem with smooth constraints (a trajectory), the project's
        SLSQP with forward differences and the constraints as constraints;
        otherwise L-BFGS-B (dual annealing's iteration limit) with forward
        differences, the point and its ``d`` neighbours one batch.
        """
        self.local_steps += 1
        if self.obj.problem.has_smooth_constraints:
            return self._slsqp(z, e)
        return self._lbfgsb(z, e)

    def _slsqp(self, z: np.ndarray, e: float) -> tuple[float, np.ndarray]:
        from .gradient import slsqp_local

        best, _ = slsqp_local(self.obj, self.cube.from_cube(z / self.S), exact=False)
        if best is None or not best[1] < e:
            return float(e), z.copy()
        return float(best[1]), np.clip(self.cube.to_cube(best[0]) * self.S, 0.0, self.S)

    def _lbfgsb(self, z: np.ndarray, e: float) -> tuple[float, np.ndarray]:
        from scipy.optimize import minimize as scipy_minimize

        d, S = self.d, self.S

        def fun_grad(x):
            X = _forward_points(x, S)
            h = np.diag(X[1:] - x)
            f = self._f(X)
            return float(f[0]), (f[1:] - f[0]) / h

        res = scipy_minimize(
            fun_grad,
            z,
            jac=True,
            method="L-BFGS-B",
            bounds=[(0.0, S)] * d,
            options={"maxiter": min(max(6 * d, 100), 1000)},
        )
        ok = np.all(np.isfinite(res.x)) and np.isfinite(res.fun) and np.all((res.x >= 0) & (res.x <= S))
        return (float(res.fun), res.x) if ok and res.fun < e else (float(e), z.copy())


def _forward_points(x: np.ndarray, upper: float) -> np.ndarray:
    """``x`` and its ``d`` forward-difference neighbours (d + 1, d), scipy's 2-point steps in the box [0, upper].

    The step is scipy's (``approx_derivative``): ``sqrt(eps) max(1, |x|)``
    signed as ``x``, made exactly representable, and reversed where it
    would leave the box.
    """
    sign = np.where(x >= 0, 1.0, -1.0)
    h = np.sqrt(np.finfo(float).eps) * sign * np.maximum(1.0, np.abs(x))
    h = (x + h) - x
    out = (x + h < 0.0) | (x + h > upper)
    h = np.where(out, -h, h)
    X = np.tile(x, (len(x) + 1, 1))
    X[1:][np.diag_indices(len(x))] += h
    return X


@register_method(
    "sa", GSAOptions, "generalised simulated annealing (dual annealing's rules), chains and local phase in batches"
)
def _gsa(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: GSAOptions):
    cube = UnitCube(obj.lower, obj.upper)
    run = _GSARun(obj, cube, rng, opts, x0)
    t_restart = opts.initial_temp * opts.restart_temp_ratio
    t1 = np.exp((opts.visit - 1) * np.log(2.0)) - 1.0
    nit, reannealings = 0, 0
    while not obj.exhausted:
        for i in itertools.count():
            t2 = np.exp((opts.visit - 1) * np.log(i + 2.0)) - 1.0
            temperature = opts.initial_temp * t1 / t2
            if temperature < t_restart:
                run.reset()
                reannealings += 1
                break
            run.chain(i, temperature)
            run.local_phase()
            nit += 1
    return (
        nit,
        f"{nit} strategy chains of {opts.chains} chain(s), {reannealings} re-annealing(s), "
        f"{run.local_steps} local searches",
    )
