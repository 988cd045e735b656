"""The one place where the cost ``C(U) = ln det P_m`` is computed.

:class:`CostEvaluator` evaluates whole batches ``X (N, 2nm)`` at once. Per
segment it uses closed forms instead of stepping: the product of the ``F_k``
is a shear and the process noise needs five moment sums per robot
(:func:`globalcoop.model.segment_sums`), so the work grows with ``log K``,
not with the number of steps ``K``.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import numpy as np

from .._checks import field_error, instance
from ..errors import GlobalcoopError, ScenarioError
from ..model import (
    GOAL_TOL,
    arc_inputs,
    complex_step_rows,
    complex_step_split,
    euler_poses,
    heading_sums,
    information_update,
    ranging_information,
    segment_headings,
    segment_noise,
    segment_sums,
    shear_propagate,
)
from . import compiling
from .outputs import Forward, Gradient, Rollout, SmoothValues
from .scenario import Scenario

__all__ = [
    "BACKENDS",
    "VIOLATION_COLUMNS",
    "CostEvaluator",
    "Forward",
    "Gradient",
    "Rollout",
    "SmoothValues",
    "compiled_available",
]

#: Values of ``CostEvaluator(..., backend=)``.
BACKENDS = ("auto", "numba", "numpy")

#: Columns of :meth:`CostEvaluator.violations_batch`.
VIOLATION_COLUMNS = ("speed", "turning", "separation", "goal")


def compiled_available() -> bool:
    """Whether the compiled kernel (numba) can be used here; ``backend="auto"`` falls back to numpy without it."""
    try:
        from .. import _kernel  # noqa: F401
    except ImportError:
        return False
    return True


class CostEvaluator:
    """Batched cost, constraint violations and rollouts for one scenario.

    Parameters
    ----------
    scenario : Scenario
    backend : {"auto", "numba", "numpy"}
        ``"numba"``: the compiled kernel (:mod:`globalcoop._kernel`), one row
        at a time in scalar loops, fast from a batch of one. ``"numpy"``: the
        reference, whole batches as array operations over the functions of
        :mod:`globalcoop.model`. Both compute the same closed forms and agree
        to rounding. ``"auto"`` (default) is ``"numba"`` where numba imports.

    Notes
    -----
    Rows that are degenerate (non-finite entries, two robots on the same
    point at a ranging, a covariance that is not positive definite) get cost
    ``inf``; they never raise and never spoil the rest of the batch.

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> sc = gc.get_scenario("case1")
    >>> ev = gc.CostEvaluator(sc)
    >>> U = sc.initial_guess("straight")
    >>> round(ev.cost(U), 8)
    -54.11953189
    >>> ev.cost_batch(np.stack([U, 0.9 * U])).shape, ev.violations_batch(U[None]).tolist()
    ((2,), [[0.0, 0.0, 0.0, 0.0]])
    """

    def __new__(cls, scenario: Scenario | None = None, backend: str = "auto"):
        if scenario is not None:
            instance(scenario, "scenario", Scenario, "a Scenario")
        # the one place the backend is chosen: each backend is a subclass that overrides the computing methods
        if cls is CostEvaluator:
            if backend not in BACKENDS:
                raise GlobalcoopError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
            if backend == "auto":
                backend = "numba" if compiled_available() else "numpy"
            cls = _CompiledEvaluator if backend == "numba" else _ReferenceEvaluator
        return super().__new__(cls)

    def __init__(self, scenario: Scenario, backend: str = "auto") -> None:
        self.backend = self._BACKEND
        self.scenario = scenario
        self._check_computable()

    @property
    def dim(self) -> int:
        """Length of a decision vector, ``2 n m``."""
        return self.scenario.dim

    def cost(self, U: np.ndarray) -> float:
        """``C(U) = ln det P_m`` for one decision vector of shape (2nm,)."""
        U = np.asarray(U, dtype=float)
        if U.shape != (self.dim,):
            raise GlobalcoopError(f"U: expected shape ({self.dim},), got {U.shape}")
        return float(self.cost_batch(U[None])[0])

    def cost_batch(self, X: np.ndarray) -> np.ndarray:
        """Costs of a batch, shape (N,) for ``X`` of shape (N, 2nm)."""
        return self._forward(self._check(X))[0]

    def violations_batch(self, X: np.ndarray) -> np.ndarray:
        """Constraint violations, shape (N, 4), ``>= 0`` and 0 where satisfied.

        Columns (:data:`VIOLATION_COLUMNS`), each a sum over robots,
        segments or pairs of the positive part of the violation:

        - ``speed``: ``|V_rj| - v_max`` [m/s];
        - ``turning``: ``|w_rj| r_min - |V_rj|`` [m/s];
        - ``separation``: ``rho_min - rho_rs`` at each ranging, unordered pairs [m];
        - ``goal``: ``||p_r(T) - goal_r||`` [m].

        Rows with non-finite entries get ``inf`` in every column.
        """
        return self.evaluate(X)[1]

    def worst_violations_batch(self, X: np.ndarray) -> np.ndarray:
        """The largest single violation per kind, shape (N, 4), each in its own unit.

        The columns are those of :meth:`violations_batch`, with a maximum over
        robots, segments or pairs in place of the sum; ``goal`` is the largest
        robot's miss [m]. This is what strict feasibility tests
        (:meth:`globalcoop.TrajectoryProblem.feasible_mask`).
        """
        return self.forward(X).worst

    def forward(self, X: np.ndarray, *, repair: bool = False) -> Forward:
        """Cost, ranging positions and both forms of the violations of a batch, in one pass.

        Parameters
        ----------
        X : array_like, shape (N, 2nm), or (N, 2n(m-1)) with ``repair``
            Real, or complex for complex-step derivatives.
        repair : bool
            ``X`` holds all segments but the last, which is solved onto the
            goals (:meth:`repair`) in the same pass.

        Returns
        -------
        Forward
        """
        return self._forward_checked(X, repair)

    def repair(self, X: np.ndarray) -> np.ndarray:
        """Full decision vectors (N, 2nm) whose last segment is solved onto the goals (docs/model.md, repair).

        Parameters
        ----------
        X : array_like, shape (N, 2n(m-1))
            All segments but the last; complex input carries complex-step derivatives through.
        """
        X, n_free = self._check(X, repair=True)
        return self._repair_checked(X, n_free)

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cost and violations of a batch in one pass.

        Parameters
        ----------
        X : array_like, shape (N, 2nm)

        Returns
        -------
        cost : ndarray, shape (N,)
        violations : ndarray, shape (N, 4)
        """
        f = self.forward(X)
        return f.cost, f.violations

    def rollout(self, U: np.ndarray) -> Rollout:
        """Noise-free poses at every step and ``P`` after every ranging, for one ``U``."""
        U = self._check(np.asarray(U, dtype=float)[None])[0]
        sc = self.scenario
        V, w = sc.inputs(U)
        poses = euler_poses(np.array(sc.starts), V, w, sc.steps, sc.dt)
        cost, _, covs = self._forward(U[None], keep=True)
        times, steps = sc.dt * np.arange(poses.shape[0]), np.cumsum(sc.steps)
        return Rollout(times=times, poses=poses, ranging_steps=steps, covariances=covs[:, 0], cost=float(cost[0]))

    def cost_gradient(self, U: np.ndarray) -> tuple[float, np.ndarray]:
        """``C(U)`` and its exact gradient, shape (2nm,); see :meth:`gradient`."""
        g = self.gradient(U)
        return g.cost, g.grad

    def gradient(self, x: np.ndarray, *, repair: bool = False) -> Gradient:
        """Cost, its exact gradient and the Jacobians of positions and inputs at one point.

        ``backend="numba"``: the adjoint method in the compiled kernel, a
        forward pass that keeps each segment's state and one backward pass,
        so the work does not grow with the number of inputs.
        ``backend="numpy"``: complex step, ``Im f(x + i h e_k) / h`` for all
        ``d`` directions in one complex batch (the evaluator is analytic in
        ``x``, see :mod:`globalcoop.model`). Both are exact to rounding.

        Parameters
        ----------
        x : array_like, shape (2nm,), or (2n(m-1),) with ``repair``
        repair : bool
            ``x`` leaves out the last segment, solved onto the goals.

        Returns
        -------
        Gradient
        """
        return self._gradient_checked(self._check(np.asarray(x, dtype=float)[None], repair)[0][0], repair)

    def smooth_constraints(self, x: np.ndarray, *, repair: bool = False, jac: bool = True) -> SmoothValues:
        """Cost, the smooth inequality constraints and (if ``jac``) their exact Jacobians at one point.

        Parameters
        ----------
        x : array_like, shape (2nm,), or (2n(m-1),) with ``repair``
        repair : bool
            ``x`` leaves out the last segment, solved onto the goals.
        jac : bool
            Without it the Jacobians are empty (``(k, 0)``) and only the real pass is made.

        Returns
        -------
        SmoothValues
        """
        return self._smooth_checked(np.asarray(x, dtype=float), repair, jac)

    def smooth_values(self, X: np.ndarray, *, repair: bool = False) -> list[SmoothValues]:
        """:meth:`smooth_constraints` without Jacobians at every row of ``X`` (N, d), one :class:`SmoothValues` a row.

        The compiled backend answers from one batched pass, each row to the
        bit as ``smooth_constraints(x, jac=False)`` (a row's pass does not
        depend on its batch); the reference computes row by row.
        """
        X = self._check(X, repair)[0]
        return [self._smooth_checked(x, repair, False) for x in X]

    def _smooth_arrays(self, X: np.ndarray, repair: bool):
        """:meth:`smooth_values` as arrays: cost, violation (N,), worst (N, 4), ineq (N, k), positions (N, m, n, 2)."""
        rows = self.smooth_values(X, repair=repair)
        fields = ("cost", "violation", "worst", "ineq", "positions")
        return tuple(np.array([getattr(v, f) for v in rows]) for f in fields)

    def judge(
        self, cost: np.ndarray, violations: np.ndarray, worst: np.ndarray, tolerances: np.ndarray, weight: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """A batch's objective, violation, excess and strict feasibility in one compiled pass, or None.

        ``cost`` (N,), ``violations`` and ``worst`` (N, 4) as :class:`Forward`'s, ``tolerances`` (4,).
        The compiled backend answers with the same bits as numpy's judgement
        (``TrajectoryProblem.penalised``); the numpy backend returns None, and
        the problem judges in numpy.
        """
        return None

    # ------------------------------------------------------------- internals
    def _check_computable(self) -> None:
        """Refuse numbers that cannot give a finite cost: the straight guess must evaluate to a finite ``C``."""
        sc = self.scenario
        with np.errstate(all="ignore"):
            c = self.cost_batch(sc.initial_guess("straight")[None])[0]
        if not np.isfinite(c):
            raise field_error(ScenarioError, sc.source)(
                "sigma_v, sigma_w, sigma_range, p0_std",
                "these noise levels give no finite ln det P_m even for the straight guess "
                "(too large or too small to represent)",
            )

    def _check(self, X, repair: bool | None = None):
        """``X`` as a float or complex (N, d) array; with ``repair`` given, also the number of free segments."""
        X = np.asarray(X)
        # complex input passes through (complex-step derivatives); anything else becomes float
        X = X.astype(complex if np.iscomplexobj(X) else float, copy=False)
        sc = self.scenario
        free = sc.n_segments - (1 if repair else 0)
        if repair and (sc.n_segments < 2 or sc.steps[-1] < 2):
            raise GlobalcoopError(f"repair: needs 2 segments and 2 steps in the last; scenario '{sc.name}' has not")
        if X.ndim != 2 or X.shape[1] != 2 * sc.n_robots * free:
            raise GlobalcoopError(
                f"X: expected shape (N, {2 * sc.n_robots * free}) for scenario '{sc.name}', got {X.shape}"
            )
        return X if repair is None else (X, free)

    # ------------------------------------------------------- what a backend computes
    _BACKEND = ""

    def _forward_checked(self, X, repair: bool) -> Forward:  # pragma: no cover - each backend's own
        raise NotImplementedError

    def _repair_checked(self, X: np.ndarray, n_free: int) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _gradient_checked(self, x: np.ndarray, repair: bool) -> Gradient:  # pragma: no cover
        raise NotImplementedError

    def _smooth_checked(self, x: np.ndarray, repair: bool, jac: bool) -> SmoothValues:  # pragma: no cover
        raise NotImplementedError

    def _forward(self, X: np.ndarray, keep: bool = False):  # pragma: no cover
        """Cost (N,), ranging positions (N, m, n, 2) and, if ``keep``, all posterior covariances."""
        raise NotImplementedError


#: The kernels each kind of call needs, and whether this process has said that it compiles them (once each).
_KERNELS = {"evaluations": ("_kernel.forward_real", "_lanes.forward_lanes"), "gradients": ("_kernel.gradient_row",)}
_COMPILE_NOTICE = dict.fromkeys(_KERNELS, False)


def _cache_folder() -> Path:
    """Where numba keeps the kernels' compiled code: beside the module (``__pycache__``), or ``NUMBA_CACHE_DIR``."""
    from .. import _kernel

    return Path(os.environ.get("NUMBA_CACHE_DIR") or Path(_kernel.__file__).parent / "__pycache__")


def _cached(kind: str) -> bool:
    folder = _cache_folder()
    return all(any(folder.rglob(f"{f}-*.nbi")) for f in _KERNELS[kind])


def _notice_compilation(kind: str) -> None:
    """One line on stderr, once a process, when a kernel of ``kind`` is not in numba's on-disk cache yet.

    With an empty cache, the first evaluator starts compiling the gradient
    kernels in the background (:mod:`~globalcoop.robots.compiling`); the
    first gradient waits for it here, then finds them in the cache.
    """
    if _COMPILE_NOTICE[kind]:
        return
    _COMPILE_NOTICE[kind] = True
    if kind == "gradients":
        compiling.wait()
    elif kind == "evaluations":
        compiling.start(_cache_folder(), _cached("gradients"))
    if not _cached(kind):
        print(
            f"globalcoop: compiling the evaluator's kernels for {kind} (numba) for this environment, once: about "
            "10 s (`globalcoop warmup` does it ahead of time)",
            file=sys.stderr,
            flush=True,
        )


#: The kernel's "keep no covariances" argument, per dtype (never written: it has no element).
_NO_COVS = {np.dtype(t): np.zeros((0, 0, 0, 0), dtype=t) for t in (np.float64, np.complex128)}


@functools.cache
def kernel_modules():
    """The compiled modules, imported once (a dispatcher kept on an evaluator would be pickled to workers)."""
    from .. import _kernel, _lanes

    return _kernel, _lanes


def _writable(a: np.ndarray) -> np.ndarray:
    """``a`` contiguous and writable (a read-only array is another numba type: another compilation)."""
    flags = a.flags
    return a if flags.c_contiguous and flags.writeable else np.array(a, order="C")  # np.require takes 1.5 us


class _CompiledEvaluator(CostEvaluator):
    """The compiled kernels: rows in vector lanes (``_lanes``), or one at a time and gradients (``_kernel``)."""

    _BACKEND = "numba"

    def __init__(self, scenario: Scenario, backend: str = "auto") -> None:
        from .. import _kernel

        _notice_compilation("evaluations")
        self._arrays = _kernel.scenario_arrays(scenario)
        self._pairs = np.triu_indices(scenario.n_robots, k=1)  # unordered pairs, the order of the violations
        self._no_jac: tuple | None = None  # the values-only pass's empty Jacobians, made once
        self._cols: dict[bool, np.ndarray] = {}
        super().__init__(scenario, backend)

    def _forward_checked(self, X, repair: bool) -> Forward:
        return Forward(*self._compiled(self._check(X, repair)[0], repair=repair))

    def _repair_checked(self, X: np.ndarray, n_free: int) -> np.ndarray:
        return self._compiled(X, repair=True)[4]

    def _gradient_checked(self, x: np.ndarray, repair: bool) -> Gradient:
        _notice_compilation("gradients")
        gradient_row = kernel_modules()[0].gradient_row
        cost, grad, U, pos, dpos, dlast, total, worst = gradient_row(_writable(x), *self._arrays, repair)
        d = x.size
        jac = np.zeros((U.size, d))
        jac[np.arange(d), np.arange(d)] = 1.0
        if repair:
            jac[d:] = dlast
        return Gradient(float(cost), grad, U, pos, dpos, jac, total, worst)

    def _smooth_checked(self, x: np.ndarray, repair: bool, jac: bool) -> SmoothValues:
        kernel = kernel_modules()[0]
        gradient_row, smooth_constraints_row = kernel.gradient_row, kernel.smooth_constraints_row
        if jac:
            _notice_compilation("gradients")
            # the adjoint's forward pass is the evaluator's real pass, bit for bit (tested): cost, violation
            # and the strict test come from it, as everywhere results are reported
            cost, grad, U, pos, dpos, dlast, total, worst = gradient_row(_writable(x), *self._arrays, repair)
            g, g_jac = smooth_constraints_row(U, pos, dpos, dlast, self._columns(repair), self._arrays[3], repair)
            return SmoothValues(float(cost), float(total.sum()), worst, grad, g, g_jac, pos, dpos)
        # the values alone, from the real pass, through the same compiled algebra (and the same empty
        # Jacobians each time: gradient methods ask for values as often as for gradients)
        cost, pos, total, worst, U = self._compiled(_writable(x[None]), repair=repair)
        no_dpos, no_dlast, no_cols = self._values_only()
        g, g_jac = smooth_constraints_row(U[0], pos[0], no_dpos, no_dlast, no_cols, self._arrays[3], repair)
        return SmoothValues(float(cost[0]), float(total[0].sum()), worst[0], no_dlast[0], g, g_jac, pos[0], no_dpos)

    def _values_only(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The values-only pass's empty position and repair Jacobians and columns, made once (never written)."""
        if self._no_jac is None:
            n, m = self.scenario.n_robots, self.scenario.n_segments
            self._no_jac = (np.zeros((m, n, 2, 0)), np.zeros((2 * n, 0)), np.zeros((n, 0), np.int64))
        return self._no_jac

    def smooth_values(self, X: np.ndarray, *, repair: bool = False) -> list[SmoothValues]:
        cost, violation, worst, ineq, pos = self._smooth_arrays(X, repair)
        no_dpos, no_dlast, _ = self._values_only()
        no_jac = np.zeros((ineq.shape[1], 0))
        return [
            SmoothValues(float(cost[i]), float(violation[i]), worst[i], no_dlast[0], ineq[i], no_jac, pos[i], no_dpos)
            for i in range(len(cost))
        ]

    def _smooth_arrays(self, X: np.ndarray, repair: bool):
        # the algebra of smooth_constraints_row on the whole batch: the same operations in the same order
        # on the same doubles (no fused multiply-adds either side), so each row's bits are the row kernel's
        X = self._check(X, repair)[0]
        cost, pos, total, worst, U = self._compiled(X, repair=repair)
        params = self._arrays[3]
        v_max, r_min, rho_min = params[4], params[5], params[6]
        V, w = U[:, 0::2], U[:, 1::2]  # (N, m n), segment-major as the row kernel's
        VV = V * V
        r, s = self._pairs
        u = pos[:, :, r] - pos[:, :, s]  # (N, m, pairs, 2)
        uu = u * u
        ineq = np.concatenate(
            [
                # v_max^2 - V^2
                v_max * v_max - VV,
                # V^2 - r_min^2 w^2
                VV - r_min * r_min * w * w,
                # rho_rs^2 - rho_min^2
                (uu[..., 0] + uu[..., 1] - rho_min * rho_min).reshape(len(X), -1),
            ],
            axis=1,
        )
        return cost, total.sum(axis=1), worst, ineq, pos

    def judge(self, cost, violations, worst, tolerances, weight):
        # one call where numpy takes twenty
        return kernel_modules()[0].judge(cost, violations, worst, tolerances, float(weight))

    def _forward(self, X: np.ndarray, keep: bool = False):
        cost, pos, _, _, _, covs = self._compiled(X, keep=True) if keep else (*self._compiled(X), None)
        return cost, pos, (np.moveaxis(covs, 1, 0) if keep else None)

    def _columns(self, repair: bool) -> np.ndarray:
        """Robot k's decision variables, (n, 2 free): (V, w) of each free segment, ``x[2 (j n + k) + {0, 1}]``."""
        if repair not in self._cols:  # asked at every gradient: made once per mode
            sc = self.scenario
            self._cols[repair] = kernel_modules()[0].decision_columns(sc.n_robots, sc.n_segments - int(repair))
        return self._cols[repair]

    def _compiled(self, X: np.ndarray, keep: bool = False, repair: bool = False):
        """The kernel's (cost, positions, violation sums, maxima, full inputs[, covariances (N, m, 3n, 3n)])."""
        X = _writable(X)
        D = 3 * self.scenario.n_robots
        covs = np.zeros((X.shape[0], self.scenario.n_segments, D, D), dtype=X.dtype) if keep else _NO_COVS[X.dtype]
        kernel, lanes = kernel_modules()
        # three kernels, one set of bits: rows in vector lanes for real batches, real rows one at a time, and
        # complex-step rows sharing their real part
        if X.dtype == np.complex128:
            out = kernel.forward_rows(X, *self._arrays, covs, True, repair)
        elif not keep and len(X) >= lanes.MIN_BATCH and self.scenario.n_robots <= lanes.MAX_ROBOTS:
            out = lanes.forward_lanes(X, *self._arrays, repair)
        else:
            out = kernel.forward_real(X, *self._arrays, covs, repair)
        return (*out, covs) if keep else out


class _ReferenceEvaluator(CostEvaluator):
    """The reference: whole batches as array operations over the functions of :mod:`globalcoop.model`."""

    _BACKEND = "numpy"

    def __init__(self, scenario: Scenario, backend: str = "auto") -> None:
        self._P0 = scenario.P0
        # segments grouped by step count: one doubling pass per distinct K
        self._groups = [(K, np.flatnonzero(np.array(scenario.steps) == K)) for K in sorted(set(scenario.steps))]
        super().__init__(scenario, backend)

    def _forward_checked(self, X, repair: bool) -> Forward:
        U = self.repair(X) if repair else self._check(X)
        cost, pos, _ = self._forward(U)
        # violations are real quantities: under complex step, of the real point
        total, worst = self._violations(np.real(U), np.real(pos))
        return Forward(cost, pos, total, worst, U)

    def _repair_checked(self, X: np.ndarray, n_free: int) -> np.ndarray:
        sc = self.scenario
        n = sc.n_robots
        Vf, wf = (a.reshape((*X.shape[:-1], n_free, n)) for a in (X[..., 0::2], X[..., 1::2]))
        theta = sc.dt * wf
        c, s = heading_sums(theta, np.array(sc.steps[:-1], dtype=float)[:, None])
        # heading at each free segment's start, and where the last segment starts
        heads, phi_last = segment_headings(np.asarray(sc.starts[:, 2]), theta, sc.steps[:-1])
        ch, sh = np.cos(heads), np.sin(heads)
        # displacement of a segment = dt V sum_k (cos, sin)(phi0_j + k theta)
        dx = sc.dt * Vf * (ch * c - sh * s)
        dy = sc.dt * Vf * (sh * c + ch * s)
        pose = np.stack([sc.starts[:, 0] + dx.sum(axis=-2), sc.starts[:, 1] + dy.sum(axis=-2), phi_last], axis=-1)
        V, w = arc_inputs(pose, np.asarray(sc.goals), sc.steps[-1], sc.dt)
        last = np.stack([V, w], axis=-1).reshape((*X.shape[:-1], 2 * n))
        return np.concatenate([X, last], axis=-1)

    def _gradient_checked(self, x: np.ndarray, repair: bool) -> Gradient:
        f = self.forward(complex_step_rows(x), repair=repair)
        cost, grad = complex_step_split(f.cost)
        if not np.isfinite(cost):  # no derivative at a degenerate point (as the kernel says it)
            grad = np.full_like(grad, np.nan)
        U, jac = complex_step_split(f.inputs)
        pos, dpos = complex_step_split(f.positions)
        return Gradient(float(cost), grad, U, pos, dpos, jac, f.violations[-1], f.worst[-1])

    def _smooth_checked(self, x: np.ndarray, repair: bool, jac: bool) -> SmoothValues:
        sc = self.scenario
        # cost, violation and the strict test come from a real pass, the one that reports results everywhere
        real = self.forward(x[None], repair=repair)
        cost = float(real.cost[0])
        violation = float(real.violations[0].sum())
        worst = real.worst[0]
        if jac:
            gr = self.gradient(x, repair=repair)
            U, dU, pos, dpos, grad = gr.inputs, gr.inputs_jac, gr.positions, gr.positions_jac, gr.grad
        else:  # derivatives in no direction: the same algebra gives empty Jacobians
            U, pos, grad = real.inputs[0], real.positions[0], np.zeros(0)
            dU, dpos = np.zeros((U.size, 0)), np.zeros((*pos.shape, 0))
        d = dU.shape[1]
        r, s = np.triu_indices(sc.n_robots, k=1)  # unordered pairs, the order of the violations
        V, w = sc.inputs(U)  # (m, n)
        dU = dU.reshape(sc.n_segments, sc.n_robots, 2, d)
        dV, dw = dU[:, :, 0], dU[:, :, 1]  # (m, n, d)
        diff = pos[:, r] - pos[:, s]  # (m, pairs, 2)
        ddiff = dpos[:, r] - dpos[:, s]  # (m, pairs, 2, d)
        g = np.concatenate(
            [
                # v_max^2 - V^2
                (sc.v_max**2 - V**2).ravel(),
                # V^2 - r_min^2 w^2
                (V**2 - (sc.r_min * w) ** 2).ravel(),
                # rho_rs^2 - rho_min^2
                ((diff**2).sum(axis=-1) - sc.rho_min**2).ravel(),
            ]
        )
        g_jac = np.concatenate(
            [
                (-2 * V[..., None] * dV).reshape(V.size, d),
                (2 * V[..., None] * dV - 2 * sc.r_min**2 * w[..., None] * dw).reshape(V.size, d),
                2 * np.einsum("mpc,mpcd->mpd", diff, ddiff).reshape(diff[..., 0].size, d),
            ]
        )
        return SmoothValues(cost, violation, worst, grad, g, g_jac, pos, dpos)

    def _forward(self, X: np.ndarray, keep: bool = False):
        sc = self.scenario
        n = sc.n_robots
        N = X.shape[0]
        if N == 0:  # an empty batch: empty answers, not a reshape error deep inside
            m = sc.n_segments
            covs = np.zeros((m, 0, 3 * n, 3 * n)) if keep else None
            return np.zeros(0, dtype=X.dtype), np.zeros((0, m, n, 2), dtype=X.dtype), covs
        finite = np.all(np.isfinite(X), axis=1)
        X = np.where(finite[:, None], X, 0.0)
        V, w = sc.inputs(X)
        pos, dx, dy, S = self._positions(V, w)
        m = sc.n_segments
        # square-root information of every ranging at once: (N, m, 2n, pairs)
        R, rho2 = ranging_information(pos.reshape(N * m, n, 2), sc.sigma_range)
        bad = ~finite | np.any(np.real(rho2).reshape(N, -1) <= 0, axis=1)
        R = R.reshape(N, m, 2 * n, -1)
        if bad.any():
            R[bad] = 0.0  # coincident robots: no update, the row is marked inf below
        S = np.moveaxis(S, 2, 0)  # (n, N, m, 3, 3) to match the block-diagonal index below
        P = np.broadcast_to(self._P0, (N, 3 * n, 3 * n)).astype(X.dtype)
        covs = []
        idx = np.arange(n)
        for j in range(m):
            P5 = P.reshape(N, n, 3, n, 3)
            # P <- A P A^T with A = prod_k F_k (a shear per robot)
            shear_propagate(P5, dx[:, j], dy[:, j])
            # P <- P + sum_k Phi G Q G^T Phi^T (block diagonal over robots)
            P5[:, idx, :, idx, :] += S[:, :, j]
            # P <- (P^-1 + H^T R^-1 H)^-1
            P = information_update(P, R[:, j])
            if keep:
                covs.append(P.copy())
        sign, logdet = np.linalg.slogdet(P)
        # complex-step: ln det = ln|det| + i arg(det), and arg carries the derivative
        cost = logdet + np.log(sign) if np.iscomplexobj(P) else logdet
        bad |= ~np.isfinite(cost) | (np.real(sign) <= 0)
        cost = np.where(bad, np.inf, cost)
        return cost, pos, (np.stack(covs) if keep else None)

    def _positions(self, V, w):
        """Positions after each segment (N, m, n, 2), displacements (N, m, n) and noise (N, m, n, 3, 3)."""
        sc = self.scenario
        theta = sc.dt * w  # (N, m, n)
        phi0, _ = segment_headings(np.asarray(sc.starts[:, 2]), theta, sc.steps)
        dtype = np.result_type(V, float)  # complex under complex-step
        dx = np.empty(V.shape, dtype=dtype)
        dy = np.empty(V.shape, dtype=dtype)
        S = np.empty((*V.shape, 3, 3), dtype=dtype)
        for K, seg in self._groups:
            sums = segment_sums(theta[:, seg], K)
            dx[:, seg], dy[:, seg], S[:, seg] = segment_noise(
                sums, V[:, seg], phi0[:, seg], K, sc.dt, sc.sigma_v, sc.sigma_w
            )
        pos = np.stack([np.cumsum(dx, axis=1), np.cumsum(dy, axis=1)], axis=-1) + np.asarray(sc.starts[:, :2])
        return pos, dx, dy, S

    def _violations(self, X: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-kind sums (N, 4) and maxima (N, 4) of the positive parts of every constraint."""
        sc = self.scenario
        n = sc.n_robots
        N = X.shape[0]
        V, w = sc.inputs(X)
        aV = np.abs(V)
        r, s = np.triu_indices(n, k=1)
        rho = np.linalg.norm(pos[:, :, r] - pos[:, :, s], axis=-1)
        miss = np.linalg.norm(pos[:, -1] - sc.goals, axis=-1)
        inputs, pairs = sc.n_segments * n, sc.n_segments * len(r)  # explicit sizes: an empty batch reshapes too
        parts = (
            np.maximum(aV - sc.v_max, 0.0).reshape(N, inputs),
            np.maximum(np.abs(w) * sc.r_min - aV, 0.0).reshape(N, inputs),
            np.maximum(sc.rho_min - rho, 0.0).reshape(N, pairs),
            # a goal reached up to rounding counts as reached, so feasible inputs give exactly 0
            np.where(miss <= GOAL_TOL, 0.0, miss),
        )
        total = np.stack([p.sum(axis=1) for p in parts], axis=1)
        worst = np.stack([p.max(axis=1, initial=0.0) for p in parts], axis=1)
        bad = ~np.all(np.isfinite(X), axis=1)
        total[bad] = np.inf
        worst[bad] = np.inf
        return total, worst
