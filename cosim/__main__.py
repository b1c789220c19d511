"""``python -m cosim`` and the ``rehab-cosim`` command.

:func:`run` imports the command line itself, so that a Ctrl-C during the seconds that
importing takes ends with a message, not a traceback; a crash in native code (an FMU's
segfault) prints where it happened (faulthandler) before the process dies."""

import faulthandler
import sys

_INTERRUPTED = "interrupted before anything had finished: no results were written"


def run() -> int:
    faulthandler.enable()
    try:
        from .cli import main
    except KeyboardInterrupt:
        print(_INTERRUPTED, file=sys.stderr)
        return 130
    return main()


if __name__ == "__main__":
    sys.exit(run())
