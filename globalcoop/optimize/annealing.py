"""Simulated annealing as a batch of parallel Metropolis chains.

Why not ``scipy.optimize.dual_annealing``: it proposes one point per call,
while the cost evaluator amortises its per-call overhead over a batch (one
row alone costs as much as ~100 rows in a batch of 256, see
``results/bench.md``). Running ``chains`` independent chains in lock-step
spends the same number of evaluations as one long chain, in a small
fraction of the wall time, and stays bit-reproducible from one Generator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import GlobalcoopError
from .base import Objective, Options
from .registry import register
from .space import UnitCube, reflect

__all__ = ["SAOptions"]


@dataclass(frozen=True)
class SAOptions(Options):
    """Options of ``sa``.

    chains : chains run in lock-step (one batch per step).
    step0, step1 : Gaussian proposal std at the start and the end, as a
        fraction of each coordinate's range (geometric in between).
    t_ratio : final temperature over the initial one (geometric schedule).
        The initial temperature accepts the median uphill move of the first
        proposals with probability 1/2, measured among the finite ones.

    None of the defaults is tuned: they are common textbook choices (a
    thousandfold cooling, steps from 2% to 0.2% of the range).
    """

    chains: int = 16
    step0: float = 0.02
    step1: float = 0.002
    t_ratio: float = 1e-3

    _ranges: ClassVar[dict] = {"chains": (1, None), "step0": (0, 1), "step1": (0, 1), "t_ratio": (0, 1)}
    _open: ClassVar[frozenset] = frozenset({"step0", "step1", "t_ratio"})

    def _check(self) -> None:
        if self.step1 > self.step0:
            raise GlobalcoopError(f"need step1 <= step0, got step0 = {self.step0!r}, step1 = {self.step1!r}")
        if self.t_ratio >= 1:
            raise GlobalcoopError(f"t_ratio must be in (0, 1), got {self.t_ratio!r}")


@register("sa", SAOptions, "simulated annealing: batched Metropolis chains, geometric cooling")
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
