"""FMI 2 log messages with their arguments filled in.

An FMI 2 logger is variadic (``logger(env, instance, status, category, message, ...)``, the
message a printf format); a ctypes callback sees only the format ("x = %g"). The logger
given to an FMU here is a small C function (``native/fmi_log.c``, compiled once into the
per-user cache) that formats the message and hands the text to one Python sink, which passes
it to the plant whose ``componentEnvironment`` the FMU sent along. Without a C compiler,
:func:`formatting_logger` returns None and the caller keeps its plain ctypes logger.
"""

from __future__ import annotations

import ctypes
import functools
import itertools
from typing import Callable

from .compiled import native_library

__all__ = ["formatting_logger", "release"]

_SINK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_receivers: dict[int, Callable[[bytes], None]] = {}
_ids = itertools.count(1)


def _deliver(environment, instance, status, category, message) -> None:
    receive = _receivers.get(environment or 0)
    if receive is not None:
        receive(message or b"")


_sink = _SINK(_deliver)  # (kept alive here: C holds its address)


@functools.cache
def _library():
    library = native_library("fmi_log")
    if library is None:
        return None
    library.rc_set_log_sink.argtypes = [_SINK]
    library.rc_set_log_sink(_sink)
    return library


def formatting_logger(receive: Callable[[bytes], None]) -> tuple[int, int] | None:
    """(the C logger's address, the componentEnvironment to give the FMU) that make the FMU's
    formatted messages reach ``receive``; None without a C compiler. :func:`release` the
    environment when the instance is freed."""
    library = _library()
    if library is None:
        return None
    environment = next(_ids)
    _receivers[environment] = receive
    return ctypes.cast(library.rc_log, ctypes.c_void_p).value, environment


def release(environment: int) -> None:
    _receivers.pop(environment, None)
