"""The project's one base class for user errors."""

from __future__ import annotations

__all__ = ["GlobalcoopError"]


class GlobalcoopError(ValueError):
    """Bad input from a user: a file, a field, an argument or a name; the message says which.

    The command line turns it (and ``OSError``) into one line on stderr and
    exit status 2. Any other exception is a bug and shows as one. It is a
    ``ValueError``, so ``except ValueError`` keeps working.
    """
