"""The built-in initial guesses: ``straight``, ``arc``, ``drive-then-range`` and ``triangle-detour``.

Each fills a scenario's inputs ``U`` (2nm,) before any search; importing
:mod:`globalcoop.robots` registers them (:func:`~globalcoop.register_guess`
adds others). :meth:`Scenario.guess_names` lists those that apply to a
scenario and :meth:`Scenario.initial_guess` builds one.
"""

from __future__ import annotations

import numpy as np

from ..model import arc_inputs
from .scenario import Scenario, register_guess

__all__: list[str] = []


def _guess_straight(sc: Scenario) -> np.ndarray:
    dist = np.linalg.norm(sc.goals - sc.starts[:, :2], axis=1)
    V = np.broadcast_to(dist / sc.horizon, (sc.n_segments, sc.n_robots))
    return sc.pack(V, np.zeros_like(V))


def _guess_arc(sc: Scenario) -> np.ndarray:
    V, w = arc_inputs(sc.starts, sc.goals, sum(sc.steps), sc.dt)
    return sc.pack(np.broadcast_to(V, (sc.n_segments, sc.n_robots)), np.broadcast_to(w, (sc.n_segments, sc.n_robots)))


def _guess_drive_then_range(sc: Scenario) -> np.ndarray:
    drive = max(1, sc.n_segments // 2)
    dist = np.linalg.norm(sc.goals - sc.starts[:, :2], axis=1)
    V = np.zeros((sc.n_segments, sc.n_robots))
    V[:drive] = dist / sum(sc.segment_durations[:drive])
    return sc.pack(V, np.zeros_like(V))


def _is_colinear(sc: Scenario) -> bool:
    p = sc.starts[:, :2] - sc.starts[0, :2]
    span = np.linalg.norm(p, axis=1).max()
    return sc.n_robots >= 3 and np.linalg.matrix_rank(p, tol=1e-9 * max(span, 1.0)) <= 1


def _guess_triangle_detour(sc: Scenario) -> np.ndarray:
    """Inner robots step off the line by ``offset`` and come back in the last segment.

    Waypoints are the straight-line positions at each ranging, shifted
    sideways for the inner robots; each segment's constant ``(V, w)`` is the
    closed-form arc from the pose reached so far to the next waypoint.
    """
    order = np.argsort(sc.starts[:, 0] + 1e-9 * sc.starts[:, 1])
    inner = order[1:-1]
    direction = sc.starts[order[-1], :2] - sc.starts[order[0], :2]
    normal = np.array([-direction[1], direction[0]]) / np.linalg.norm(direction)
    spacing = np.linalg.norm(direction) / (sc.n_robots - 1)
    offset = 0.5 * spacing
    frac = np.cumsum(sc.segment_durations) / sc.horizon
    pose = sc.starts.copy()
    V = np.zeros((sc.n_segments, sc.n_robots))
    w = np.zeros_like(V)
    for j, (K, f) in enumerate(zip(sc.steps, frac, strict=True)):
        target = sc.starts[:, :2] + f * (sc.goals - sc.starts[:, :2])
        if j < sc.n_segments - 1:
            side = normal if np.dot(normal, sc.goals[0] - sc.starts[0, :2]) <= 0 else -normal
            target[inner] += offset * side
        V[j], w[j] = arc_inputs(pose, target, K, sc.dt)
        theta = sc.dt * w[j]
        pose[:, :2] = target
        pose[:, 2] = pose[:, 2] + K * theta
    return sc.pack(V, w)


register_guess("straight", _guess_straight)
register_guess("arc", _guess_arc)
register_guess("drive-then-range", _guess_drive_then_range)
register_guess("triangle-detour", _guess_triangle_detour, applies=lambda sc: _is_colinear(sc))
