"""The error for bad input from the command line or the files it names (exit status 2)."""


class UsageError(ValueError):
    """An option value, or a file given on the command line, that cannot be used as asked."""
