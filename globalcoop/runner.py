"""Batch experiments: scenario x method x constraint mode x seed (filled in by the runner issue)."""

from __future__ import annotations


def add_commands(sub) -> None:
    """Register the runner's sub-commands on the CLI."""
