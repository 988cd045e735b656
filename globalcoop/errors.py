"""Every user-facing error class of the project: one base, one subclass per kind of input."""

from __future__ import annotations

__all__ = ["ExperimentError", "GlobalcoopError", "ScenarioError"]


class GlobalcoopError(ValueError):
    """Bad input from a user: a file, a field, an argument or a name; the message says which.

    The command line turns it (and ``OSError``) into one line on stderr and
    exit status 2. Any other exception is a bug and shows as one. It is a
    ``ValueError``, so ``except ValueError`` keeps working.
    """


class ScenarioError(GlobalcoopError):
    """A scenario that cannot be used; the message names the source and the field."""


class ExperimentError(GlobalcoopError):
    """An experiment file that cannot be run; names the file and the field."""
