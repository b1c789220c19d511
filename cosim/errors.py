"""The error for bad input from the command line or the files it names (exit status 2), and
the close matches its messages offer."""

import difflib

__all__ = ["UsageError", "close_matches"]


class UsageError(ValueError):
    """An option value, or a file given on the command line, that cannot be used as asked."""


def close_matches(name: str, known, n: int = 5, cutoff: float = 0.6) -> list[str]:
    """Names in ``known`` like ``name``: the same but for case first (``X1`` for ``x1``),
    then difflib's close matches, compared without case."""
    by_lower: dict[str, list[str]] = {}
    for k in known:
        by_lower.setdefault(k.lower(), []).append(k)
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=n, cutoff=cutoff)
    return [k for c in close for k in by_lower[c] if k != name][:n]
