"""pycma's own BIPOP, called as its documentation shows: the counterpart of ``cmaes`` in ``bbob.toml``.

A plugin of ``experiments/bbob.toml``, beside ``raw_libraries.py`` (whose
``raw:cma`` is pycma's IPOP ask/tell loop, now the counterpart of
``cmaes-ipop``, the former ``cmaes``). It lives in a file of its own because
a plugin's code is part of every cell it ran: editing ``raw_libraries.py``
would set aside and rerun all of that study's records.

``raw:bipop`` runs ``cma.fmin2(f, x0, sigma0, options, restarts=..., bipop=True)``
on the problem's own box, one point at a time through the run's budgeted
objective, every restart from a uniform point of the box (``x0`` as a
callable, which ``fmin2`` calls at every start). Its normal sampler is the
run's generator; ``fmin2`` draws the small regime's population and step
from numpy's global generator, which is seeded from the run's generator for
the run and restored after it.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

import globalcoop as gc


@contextlib.contextmanager
def _numpy_global_state(seed: int):
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(saved)  # noqa: NPY002


@dataclass(frozen=True)
class RawBipopOptions(gc.Options):
    """``raw:bipop``: sigma0 in the box's own units (pycma's convention); popsize cma's default."""

    sigma0: float = 2.0
    popsize: int | None = None


@gc.register_method("raw:bipop", RawBipopOptions, "pycma's own BIPOP: cma.fmin2 with bipop=True on the box",
                    replace=True, library="cma", module="cma")  # fmt: skip
def raw_bipop(obj, x0, rng, opts):
    import cma

    starts = []

    def start():
        starts.append(None)
        return x0.copy() if len(starts) == 1 else rng.uniform(obj.lower, obj.upper)

    def f(x):
        v = float(obj(np.asarray(x, dtype=float)[None])[0])
        return v if np.isfinite(v) else 1e10

    options = {"bounds": [obj.lower.tolist(), obj.upper.tolist()], "maxfevals": obj.remaining,
               "randn": lambda *shape: rng.standard_normal(shape), "seed": np.nan, "verbose": -9}  # fmt: skip
    if opts.popsize:
        options["popsize"] = opts.popsize
    with _numpy_global_state(int(rng.integers(2**31 - 1))):
        cma.fmin2(f, start, opts.sigma0, options, restarts=10**6, bipop=True)
    return len(starts), f"pycma fmin2 BIPOP: {len(starts)} run(s)"
