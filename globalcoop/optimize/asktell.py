"""``Optimizer``: any registered method driven from the caller's own loop, ``ask()`` then ``tell(X, F, G, H)``.

A method here is a function that calls its objective. The optimizer runs
:func:`~globalcoop.minimize` in a thread on a problem whose every batch is
handed to the caller as an ask and waits for its tell, so the method, its
budget, its seed and the restoration are those of :func:`~globalcoop.minimize`
and the hand-driven loop gives its result bit for bit. Only one of the two
threads runs at a time: the caller's between a tell and the next ask, the
method's inside a tell.

A run's state is what was told: :meth:`Optimizer.state` keeps the
arguments and every tell, and :meth:`Optimizer.resume` replays them (the
methods are reproducible from their seed, so the replay asks the same
batches again, and the caller's function is not called again).
"""

from __future__ import annotations

import math
import queue
import threading
from typing import Any

import numpy as np

from .._checks import integer
from ..errors import GlobalcoopError
from .minimize import minimize
from .problem import BatchProblem
from .registry import method_spec, parse_options
from .rows import as_bounds, as_rows, integer_indices, violations_by_name

__all__ = ["Optimizer"]

STATE_VERSION = 1


class _Closed(BaseException):
    """Raised inside the method's thread when its optimizer is closed: ends the thread, never caught by a method."""


_CLOSE = object()


class _Asked(BatchProblem):
    """The problem an :class:`Optimizer`'s method sees: each batch it evaluates is an ask, answered by a tell."""

    name = "ask-tell"

    def __init__(self, lower, upper, n_ieq: int, n_eq: int, ineq_tol, eq_tol) -> None:
        super().__init__()
        self.lower, self.upper = lower, upper
        self.n_ieq, self.n_eq = n_ieq, n_eq
        if ineq_tol is not None:  # else the generic rule, the class's
            self.ineq_tol = ineq_tol
        if eq_tol is not None:
            self.eq_tol = eq_tol
        self.requests: queue.Queue = queue.Queue(maxsize=1)
        self.replies: queue.Queue = queue.Queue(maxsize=1)
        # the told constraint values of points that may become the result's x, so its violations are read, not asked
        self._kept: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._best_cost, self._least_violation = math.inf, math.inf

    def functions(self, X: np.ndarray):
        X = np.array(X, dtype=float)  # the caller's copy: nothing the method holds can be written through it
        X.flags.writeable = False
        self.requests.put(("ask", X))
        reply = self.replies.get()
        if reply is _CLOSE:
            raise _Closed
        F, G, H = reply
        if self.n_constraints:
            self._keep(X, F, G, H)
        return F, G, H

    def _keep(self, X, F, G, H) -> None:
        ev = self.evaluation(F, G, H)
        feasible = np.all(ev.excess <= 0.0, axis=1) & np.isfinite(ev.cost)
        for i in range(len(X)):
            best = feasible[i] and ev.cost[i] <= self._best_cost
            least = ev.violation[i] <= self._least_violation
            if best or least:
                self._kept[X[i].tobytes()] = (G[i].copy(), H[i].copy())
                if best:
                    self._best_cost = float(ev.cost[i])
                if least:
                    self._least_violation = float(ev.violation[i])

    def violation_report(self, x: np.ndarray) -> dict[str, float]:
        kept = self._kept.get(np.asarray(x, dtype=float).tobytes())
        if kept is None:  # not a point that could be the result's: asked like any other
            return super().violation_report(x)
        return violations_by_name(*kept)


class Optimizer:
    """A registered method driven by the caller: ``X = opt.ask()``, evaluate, ``opt.tell(X, F, G, H)``, until ``done``.

    Parameters
    ----------
    method : str
        Any of :func:`~globalcoop.methods`, project method or peer.
    bounds : (lower, upper)
        Arrays of shape (d,), finite, ``lower < upper``.
    budget : int
        Evaluations, as in :func:`~globalcoop.minimize` (the restoration's included).
    seed : int or None
        The run's seed; an int makes the run reproducible (and its :meth:`state` resumable).
    n_ineq, n_eq : int
        How many inequalities ``G`` (feasible where ``<= 0``) and equalities
        ``H`` (``= 0``) each tell carries.
    integers : sequence of int, optional
        Indices of the coordinates that take whole values (see :func:`~globalcoop.minimize`).
    options : mapping, optional
        The method's options.
    x0 : array_like of shape (d,), "centre" or "random", optional
        The start point, as in :func:`~globalcoop.minimize`.
    ineq_tol, eq_tol : float, optional
        Strict-feasibility tolerances; by default the generic rule (``G <= 0``, ``|H| <= 1e-8``).

    Notes
    -----
    :meth:`ask` returns the batch the method wants evaluated, ``X (N, d)``
    (one row for a method that evaluates one point at a time). :meth:`tell`
    takes that batch back with ``F (N,)``, ``G (N, n_ieq)`` and
    ``H (N, n_eq)``; ``inf`` marks a failed evaluation, and NaN is refused.
    Asking again before telling returns the same batch. A refused tell
    changes nothing, so it can be told again correctly. The loop gives
    :func:`~globalcoop.minimize`'s result bit for bit (``x``, ``fun``,
    ``nfev``) for the same function, method, budget and seed.

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> opt = gc.Optimizer("de", bounds=([-2.0] * 3, [2.0] * 3), budget=3000, seed=0, n_ineq=1)
    >>> while not opt.done:
    ...     X = opt.ask()
    ...     opt.tell(X, ((X - 1) ** 2).sum(axis=1), X.sum(axis=1, keepdims=True) - 1)
    >>> r = opt.result()
    >>> r.feasible, round(r.fun, 3)
    (True, 1.333)
    """

    def __init__(
        self,
        method: str,
        *,
        bounds,
        budget: int,
        seed: int | None,
        n_ineq: int = 0,
        n_eq: int = 0,
        integers=None,
        options: dict[str, Any] | None = None,
        x0=None,
        ineq_tol: float | None = None,
        eq_tol: float | None = None,
    ) -> None:
        method_spec(method)  # an unknown name raises here, not at the first ask
        parse_options(method, options)
        lower, upper = as_bounds(bounds)
        budget = integer(budget, "budget", 1)
        n_ieq, n_eq = integer(n_ineq, "n_ineq", 0), integer(n_eq, "n_eq", 0)
        if (seed is not None and not isinstance(seed, (int, np.integer))) or isinstance(seed, bool):
            raise GlobalcoopError(f"seed: expected an int or None, got {seed!r}")
        self._problem = _Asked(lower, upper, n_ieq, n_eq, ineq_tol, eq_tol)
        if integers is not None:
            self._problem.integers = integer_indices(integers, self._problem)
        self._problem.check()
        self._args = {
            "method": method,
            "bounds": (lower.tolist(), upper.tolist()),
            "budget": budget,
            "seed": None if seed is None else int(seed),
            "n_ineq": n_ineq,
            "n_eq": n_eq,
            "integers": None if integers is None else list(self._problem.integers),
            "options": dict(options or {}),
            "x0": x0 if x0 is None or isinstance(x0, str) else np.asarray(x0, dtype=float).tolist(),
            "ineq_tol": ineq_tol,
            "eq_tol": eq_tol,
        }
        self._told: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._pending: np.ndarray | None = None
        self._result = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def __repr__(self) -> str:
        state = "done" if self._result is not None else f"{len(self._told)} tell(s)"
        return (
            f"Optimizer({self._args['method']!r}, n_var={self._problem.n_var}, budget={self._args['budget']}, {state})"
        )

    # ------------------------------------------------------------------ the loop
    @property
    def done(self) -> bool:
        """Whether the run has ended (its budget spent, or the method stopped): :meth:`result` is ready."""
        self._advance_if_idle()
        return self._result is not None

    @property
    def n_var(self) -> int:
        return self._problem.n_var

    def ask(self) -> np.ndarray:
        """The batch ``X (N, d)`` the method wants evaluated next (the same one again until it is told)."""
        self._advance_if_idle()
        if self._result is not None:
            raise GlobalcoopError("ask: the run is done (its budget is spent or its method stopped); see result()")
        return self._pending.copy()

    def tell(self, X, F, G=None, H=None) -> None:
        """Hand back the values of the batch :meth:`ask` gave: ``F (N,)``, ``G (N, n_ieq)``, ``H (N, n_eq)``.

        Raises
        ------
        GlobalcoopError
            Told after the run ended, before an ask, with another batch,
            with values of the wrong shape or type, or with NaN. Nothing
            changes then, and the batch can be told again.
        """
        self._raise_if_failed()
        if self._result is not None:
            raise GlobalcoopError("tell: the run is done (its budget is spent or its method stopped); see result()")
        if self._pending is None:
            raise GlobalcoopError("tell: nothing was asked; call ask() first")
        asked = self._pending
        try:
            Xt = np.asarray(X, dtype=float)
        except (TypeError, ValueError):
            raise GlobalcoopError("tell: X must be the array ask() returned") from None
        if Xt.shape != asked.shape or not np.array_equal(Xt, asked):
            raise GlobalcoopError(
                f"tell: X is not the batch ask() gave (shape {asked.shape}, got {Xt.shape}); "
                "tell the values of the rows that were asked, in their order"
            )
        N, who = len(asked), "tell"
        F = as_rows(F, (N,), "F", who).copy()
        G = as_rows(G, (N, self._problem.n_ieq), "G (inequalities)", who).copy()
        H = as_rows(H, (N, self._problem.n_eq), "H (equalities)", who).copy()
        for what, v in (("F", F), ("G", G), ("H", H)):
            if np.isnan(v).any():
                rows = sorted({int(i) for i in np.argwhere(np.isnan(v))[:, 0]})
                raise GlobalcoopError(
                    f"tell: {what} holds NaN at row(s) {rows[:5]}; tell inf where an evaluation failed"
                )
        self._told.append((asked, F, G, H))
        self._pending = None
        self._problem.replies.put((F, G, H))
        self._advance()

    def result(self):
        """The run's :class:`~globalcoop.Result`, once :attr:`done`: the same as :func:`~globalcoop.minimize` gives."""
        self._raise_if_failed()
        if not self.done:
            raise GlobalcoopError(
                f"result: the run is not done ({len(self._told)} tell(s) so far); ask and tell until done"
            )
        return self._result

    def close(self) -> None:
        """End the method's thread now (a run abandoned before it is done); the optimizer cannot go on after it."""
        if self._thread is not None and self._thread.is_alive() and self._pending is not None:
            self._pending = None
            self._problem.replies.put(_CLOSE)
            self._thread.join()
        if self._result is None and self._error is None:
            self._error = GlobalcoopError("the optimizer was closed before its run was done")

    def __enter__(self) -> Optimizer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ state
    def state(self) -> dict[str, Any]:
        """The run so far as plain data (lists, numbers, strings): the arguments and every tell.

        :meth:`resume` replays it. A run with ``seed=None`` cannot be
        replayed, so its state is refused.
        """
        if self._args["seed"] is None:
            raise GlobalcoopError(
                "state: a run with seed=None draws anew each time and cannot be replayed; give an int seed"
            )
        told = [[a.tolist() for a in t] for t in self._told]
        return {"version": STATE_VERSION, "args": dict(self._args), "told": told}

    @classmethod
    def resume(cls, state: dict[str, Any]) -> Optimizer:
        """An optimizer where :meth:`state` was taken: its tells replayed, the caller's function not called again.

        Raises
        ------
        GlobalcoopError
            If ``state`` is not an optimizer's state, or the method asks
            another batch on the replay (a library whose runs are not
            reproducible from the seed): such a method cannot be resumed.
        """
        if (
            not isinstance(state, dict)
            or state.get("version") != STATE_VERSION
            or not isinstance(state.get("args"), dict)
            or not isinstance(state.get("told"), list)
        ):
            raise GlobalcoopError("resume: expected the dict Optimizer.state() returned")
        args = dict(state["args"])
        args["bounds"] = tuple(args["bounds"])
        opt = cls(**args)
        for k, (X, F, G, H) in enumerate(state["told"]):
            if opt.done:
                raise GlobalcoopError(f"resume: the run ended after {k} of {len(state['told'])} tell(s) on replay")
            asked, X = opt.ask(), np.asarray(X, dtype=float)
            if X.shape != asked.shape or not np.array_equal(X, asked):
                opt.close()
                raise GlobalcoopError(
                    f"resume: method {args['method']!r} asked another batch at tell {k + 1} on "
                    "replay: its runs are not reproducible from the seed, so it cannot be resumed"
                )
            opt.tell(X, F, G, H)  # nested lists, as state() wrote them: tell checks their shapes
        return opt

    # ------------------------------------------------------------------ the method's thread
    def _advance_if_idle(self) -> None:
        self._raise_if_failed()
        if self._pending is None and self._result is None:
            self._advance()

    def _advance(self) -> None:
        """Let the method run until it asks for a batch or ends."""
        if self._thread is None:
            # the thread holds the problem, not the optimizer: an optimizer dropped unfinished is collected, and
            # its __del__ ends the thread
            self._thread = threading.Thread(
                target=_run, args=(self._problem, self._args), name="globalcoop-optimizer", daemon=True
            )
            self._thread.start()
        kind, payload = self._problem.requests.get()
        if kind == "ask":
            self._pending = payload
        elif kind == "done":
            self._result = payload
            self._thread.join()
        else:
            self._thread.join()
            self._error = payload
            self._raise_if_failed()

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise self._error

    def __del__(self) -> None:
        thread = getattr(self, "_thread", None)
        if thread is not None and thread.is_alive() and self._pending is not None:
            self._problem.replies.put(_CLOSE)


def _run(problem: _Asked, a: dict[str, Any]) -> None:
    """The method's thread: :func:`minimize` on the asking problem; its end (result or error) is the last request."""
    x0 = a["x0"] if a["x0"] is None or isinstance(a["x0"], str) else np.asarray(a["x0"], dtype=float)
    try:
        r = minimize(problem, a["method"], budget=a["budget"], seed=a["seed"], options=a["options"], x0=x0)
    except _Closed:
        return
    except BaseException as exc:  # the caller's thread raises it at its ask or tell
        problem.requests.put(("error", exc))
        return
    problem.requests.put(("done", r))
