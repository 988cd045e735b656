"""Scenario files the tests write: two robots side by side, driving 5 m ahead."""

from __future__ import annotations


def two_robots(segments: int, segment_duration: float, name: str | None = None) -> str:
    """The TOML text of a two-robot scenario with the paper's noise and limits."""
    head = f'name = "{name}"\n' if name else ""
    return (
        head
        + f"""dt = 0.1
segments = {segments}
segment_duration = {segment_duration}
sigma_v = 0.025
sigma_w = 0.035
sigma_range = 0.05
p0_std = [0.1, 0.1, 0.0174]
v_max = 0.5
r_min = 0.5
rho_min = 0.5

[[robots]]
start = [0.0, 0.0, 1.5707963267948966]
goal = [0.0, 5.0]

[[robots]]
start = [2.0, 0.0, 1.5707963267948966]
goal = [2.0, 5.0]
"""
    )
