"""The base class of every ipmcal error, and "did you mean" suggestions.

Every error carries its context (file, key, the bad name and the valid ones) in
its message, so the command line prints it as it is, without a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class IpmcalError(Exception):
    """Base class of every error ipmcal raises on bad input."""


def close_names(name: str, valid: Iterable[str], n: int = 5) -> list[str]:
    """The valid names closest to ``name`` (for "did you mean" messages)."""
    valid = list(valid)
    close = difflib.get_close_matches(name, valid, n=n, cutoff=0.4)
    return close or valid[:n]
