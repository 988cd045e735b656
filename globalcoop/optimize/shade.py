"""Success-history adaptive differential evolution: L-SHADE and jSO, written from their papers.

The method ``de``. One generation is one batch, so it runs at the batched
evaluator's speed. The references, whose equations each step follows:

- R. Tanabe and A. Fukunaga, "Improving the search performance of SHADE
  using linear population size reduction", IEEE CEC 2014 (L-SHADE);
- J. Brest, M. S. Maučec and B. Bošković, "Single objective real-parameter
  optimization: algorithm jSO", IEEE CEC 2017 (jSO).

Both search the unit cube mapped onto the problem's bounds, as every
population method here does. A run restarts with a fresh population, its
population-size plan stretched over the budget that is left, when its
population has collapsed (the spread of its values or of its points is
below rounding): at 1,000 x d evaluations on easy functions, L-SHADE
converges long before its budget, and the restart spends the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GlobalcoopError
from .base import Objective, Options, Stall, flat
from .options import option
from .registry import register_variants
from .space import UnitCube, finite

__all__ = ["SHADEOptions"]


@dataclass(frozen=True)
class SHADEOptions(Options):
    """Options of ``de`` (L-SHADE by default, jSO on request).

    Where the defaults come from: ``min_size``, ``memory`` and ``p_best`` are
    the papers'; ``archive_rate`` as above. ``variant``, ``init_size = 5`` and
    ``init_floor = 25`` were chosen on COCO's ``bbob`` training instances
    only (4 to 10, all 24 functions, d = 2, 5, 10, 20, 1,000 x d evaluations;
    ``experiments/tune_methods.py de``, ``results/tuning/``): the papers'
    populations (18 d, 25 ln(d) sqrt(d)) are sized for 10,000 x d evaluations
    and converge too late at 1,000 x d (L-SHADE's 18 d: 0.52 of the targets
    on instances 4-6, 5 d with a floor of 25: 0.61; on 7-10, L-SHADE 0.62
    against jSO's 0.61 at the same sizes, jSO better in 2-D, 0.91 against 0.88).
    """

    variant: str = option(
        "lshade",
        choices=("lshade", "jso"),
        doc=(
            '``"lshade"`` (Tanabe & Fukunaga 2014) or ``"jso"`` (Brest et al. 2017); the default chosen '
            "on COCO's ``bbob`` training instances 4 to 10 (below)."
        ),
    )
    init_size: float | None = option(
        5.0,
        low=0,
        open_low=True,
        doc=(
            "initial population as a multiple of the dimension, or None for the variant's own (L-SHADE: "
            "18 d; jSO: 25 ln(d) sqrt(d)); the default, 5, chosen on ``bbob``'s training instances 4 to "
            "10 (below)."
        ),
    )
    init_floor: int = option(
        25,
        low=0,
        doc=(
            "the initial population is at least this many points; the default, 25, chosen on ``bbob``'s "
            "training instances 4 to 10 (below)."
        ),
    )
    min_size: int = option(4, low=4, doc="final population of the linear size reduction (both papers': 4).")
    memory: int | None = option(
        None, low=1, doc="success-history size H (None: the variant's own, 6 for L-SHADE, 5 for jSO)."
    )
    archive_rate: float | None = option(
        1.0,
        low=0,
        doc=(
            "external archive size over the population size (None: the variant's own, 2.6 for L-SHADE, "
            "1.0 for jSO). The default, 1.0 (jSO's), chosen on ``bbob``'s training instances: in 2-D over "
            "instances 4 to 15 it reached 0.905 of the targets against 0.873 with L-SHADE's 2.6; in 5 / "
            "10 / 20-D over instances 4 to 6, 0.717 / 0.523 / 0.363 against 0.707 / 0.527 / 0.349 "
            "(``results/tuning/de-i04-15-d2.csv``, ``de-i04-06-archive.csv``)."
        ),
    )
    p_best: float | None = option(
        None,
        low=0,
        high=1,
        open_low=True,
        doc=(
            "share of the population the ``pbest`` is drawn from (L-SHADE 0.11; jSO decreases it linearly "
            "from this value to half of it; None: 0.11 or 0.25)."
        ),
    )
    cr_floor: bool | None = option(
        None,
        doc=(
            "jSO's floors on CR (at least 0.7 in the first quarter of the budget, 0.6 in the second); "
            "None: the variant's own (jSO yes, L-SHADE no)."
        ),
    )
    restarts: bool = option(
        True,
        doc=(
            "start again from a fresh population when the current one has collapsed (values or points "
            "equal to 1e-12), while budget remains (not in the papers, which stop at their budget; not "
            "tuned); rarely fires, as the population shrinks over the whole budget."
        ),
    )
    patience: int | None = option(
        None,
        low=1,
        doc=(
            "also restart when the best has not improved (by more than 1e-12 relative) for this many "
            "generations; None (the default): only on collapse. Tried on ``bbob``'s training instances 4 "
            "to 10 in 2-D, where L-SHADE is weakest: 60 and 120 generations changed nothing (0.874 of the "
            "targets), 30 lost (0.842)."
        ),
    )

    def _check(self) -> None:
        if self.init_size is not None and self.init_size < 1:
            raise GlobalcoopError(f"init_size must be at least 1 (a multiple of the dimension), got {self.init_size!r}")


class _Setting:
    """A variant's parameters, with the option values filled in."""

    def __init__(self, opts: SHADEOptions, d: int) -> None:
        self.jso = opts.variant == "jso"
        size = opts.init_size
        if size is None:  # L-SHADE: r^Ninit = 18; jSO: 25 ln(D) sqrt(D)
            n = 25 * np.log(max(d, 2)) * np.sqrt(d) if self.jso else 18 * d
        else:
            n = size * d
        self.min_size = opts.min_size
        self.init_size = max(round(n), opts.init_floor, self.min_size + 1)
        self.memory = opts.memory or (5 if self.jso else 6)
        self.archive_rate = opts.archive_rate if opts.archive_rate is not None else (1.0 if self.jso else 2.6)
        self.p_best = opts.p_best if opts.p_best is not None else (0.25 if self.jso else 0.11)
        self.cr_floor = opts.cr_floor if opts.cr_floor is not None else self.jso


def _lehmer(s: np.ndarray, w: np.ndarray) -> float:
    """The weighted Lehmer mean ``sum w s^2 / sum w s`` (L-SHADE, eq. 7-9)."""
    den = float(np.dot(w, s))
    return float(np.dot(w, s * s) / den) if den > 0 else 0.0


class _Run:
    """One L-SHADE / jSO run from a population in the unit cube, over ``budget`` evaluations."""

    def __init__(
        self, obj: Objective, cube: UnitCube, rng: np.random.Generator, st: _Setting, Z: np.ndarray, budget: int
    ) -> None:
        self.obj, self.cube, self.rng, self.st = obj, cube, rng, st
        self.Z = Z
        self.start_nfev = obj.nfev
        self.budget = max(budget, 1)
        h = st.memory
        # jSO: M_F = 0.3, M_CR = 0.8, and the last slot fixed at 0.9 for both; L-SHADE: 0.5 for both
        self.MF = np.full(h, 0.3 if st.jso else 0.5)
        self.MCR = np.full(h, 0.8 if st.jso else 0.5)
        if st.jso:
            self.MF[-1] = self.MCR[-1] = 0.9
        self.k = 0
        self.archive = np.empty((0, cube.d))
        self.f = finite(obj(cube.from_cube(Z)))

    def spent(self) -> float:
        """Share of this run's budget spent: the clock of every schedule."""
        return min(1.0, (self.obj.nfev - self.start_nfev) / self.budget)

    def collapsed(self) -> bool:
        return flat(self.f) or float(np.ptp(self.Z, axis=0).max()) <= 1e-12

    def generation(self) -> None:
        st, rng, Z, f = self.st, self.rng, self.Z, self.f
        n, d = Z.shape
        t = self.spent()
        h = st.memory
        r = rng.integers(0, h, n)
        # CR ~ N(M_CR, 0.1) in [0, 1]; a terminal memory (M_CR < 0, L-SHADE's "bottom") gives CR = 0
        cr = np.clip(self.MCR[r] + 0.1 * rng.standard_normal(n), 0.0, 1.0)
        cr = np.where(self.MCR[r] < 0, 0.0, cr)
        # F ~ Cauchy(M_F, 0.1), drawn again while <= 0, truncated to 1
        F = self.MF[r] + 0.1 * rng.standard_cauchy(n)
        while (bad := F <= 0).any():
            F[bad] = self.MF[r[bad]] + 0.1 * rng.standard_cauchy(int(bad.sum()))
        F = np.minimum(F, 1.0)
        if st.cr_floor:
            cr = np.maximum(cr, 0.7) if t < 0.25 else np.maximum(cr, 0.6) if t < 0.5 else cr
        if st.jso:
            F = np.where((t < 0.6) & (F > 0.7), 0.7, F)
            p = st.p_best * (1 - 0.5 * t)  # linear from p_max to p_max / 2
            Fw = F * (0.7 if t < 0.2 else 0.8 if t < 0.4 else 1.2)
        else:
            p, Fw = st.p_best, F
        # current-to-pbest/1 (jSO: current-to-pBest-w/1) with the archive: r1 from P, r2 from P u A
        order = np.argsort(f, kind="stable")
        top = min(n, max(2, round(p * n)))
        pbest = Z[order[rng.integers(0, top, n)]]
        idx = np.arange(n)
        r1 = _distinct(rng, n, n, [idx])
        pool = np.vstack([Z, self.archive]) if len(self.archive) else Z
        r2 = _distinct(rng, len(pool), n, [idx, r1])
        V = Z + Fw[:, None] * (pbest - Z) + F[:, None] * (Z[r1] - pool[r2])
        # the papers' bound handling: halfway between the parent and the bound it crossed
        V = np.where(V < 0.0, 0.5 * Z, V)
        V = np.where(V > 1.0, 0.5 * (1.0 + Z), V)
        # binomial crossover, one coordinate from the mutant at least
        take = rng.random((n, d)) < cr[:, None]
        take[idx, rng.integers(0, d, n)] = True
        U = np.where(take, V, Z)
        fu = finite(self.obj(self.cube.from_cube(U)))
        better = fu < f
        keep = fu <= f
        if better.any():
            delta = f[better] - fu[better]
            w = delta / delta.sum() if delta.sum() > 0 else np.full(delta.size, 1.0 / delta.size)
            s_cr, s_f = cr[better], F[better]
            slot = self.k
            if not (st.jso and slot == h - 1):  # jSO keeps its last slot at 0.9
                new_cr = -1.0 if self.MCR[slot] < 0 or s_cr.max() == 0 else _lehmer(s_cr, w)
                new_f = _lehmer(s_f, w)
                if st.jso:  # jSO: the mean of the new value and the old
                    new_cr = new_cr if new_cr < 0 else 0.5 * (new_cr + self.MCR[slot])
                    new_f = 0.5 * (new_f + self.MF[slot])
                self.MCR[slot], self.MF[slot] = new_cr, new_f
            self.k = (slot + 1) % (h - 1 if st.jso else h)
            self.archive = np.vstack([self.archive, Z[better]])
        Z = np.where(keep[:, None], U, Z)
        f = np.where(keep, fu, f)
        # linear population size reduction over this run's budget: drop the worst
        size = round(st.init_size + (st.min_size - st.init_size) * self.spent())
        if size < n:
            survive = np.argsort(f, kind="stable")[: max(size, st.min_size)]
            Z, f = Z[survive], f[survive]
        cap = round(st.archive_rate * len(Z))
        if len(self.archive) > cap:
            self.archive = self.archive[rng.choice(len(self.archive), cap, replace=False)]
        self.Z, self.f = Z, f


def _distinct(rng: np.random.Generator, high: int, n: int, avoid: list[np.ndarray]) -> np.ndarray:
    """``n`` indices in ``[0, high)``, each different from the same row of every array in ``avoid``."""
    out = rng.integers(0, high, n)
    for _ in range(100):
        clash = np.zeros(n, bool)
        for a in avoid:
            clash |= out == a
        if not clash.any():
            break
        out[clash] = rng.integers(0, high, int(clash.sum()))
    return out


@dataclass(frozen=True)
class LSHADEOptions(SHADEOptions):
    """Options of ``de-lshade``: those of :class:`SHADEOptions`, the variant's own archive (2.6 for L-SHADE).

    The ``de`` of issue 33 before its archive was set to 1.0: it made the committed ``de`` records of that
    issue, which are now this method's.
    """

    archive_rate: float | None = None


def _shade(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SHADEOptions):
    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d
    st = _Setting(opts, d)
    nit, runs = 0, 0
    while not obj.exhausted:
        n = min(st.init_size, max(obj.remaining, 1))
        Z = rng.uniform(0.0, 1.0, (n, d))
        if runs == 0:
            Z[0] = cube.to_cube(x0)
        runs += 1
        run = _Run(obj, cube, rng, st, Z, obj.remaining)
        stall = Stall(run.f.min(), nit)
        while not obj.exhausted:
            run.generation()
            nit += 1
            stalled = stall.update(run.f.min(), nit)
            if opts.restarts and (run.collapsed() or (opts.patience is not None and stalled >= opts.patience)):
                break
        if not opts.restarts:
            break
    return nit, f"{runs} {opts.variant} run(s), {nit} generations"


register_variants(
    _shade,
    (
        "de",
        SHADEOptions,
        "success-history adaptive DE (L-SHADE, or jSO): current-to-pbest/1, archive, "
        "linear population reduction, restarts",
    ),
    (
        "de-lshade",
        LSHADEOptions,
        "success-history adaptive DE (L-SHADE with its own archive rate 2.6): the de of issue 33",
    ),
)
