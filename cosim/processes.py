"""What the project's child processes (cosim.parallel's workers, cosim.isolated_plant's FMU
servers) share: dying with their parent, and saying how one ended."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

__all__ = ["die_with_parent", "how_it_ended"]

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """SIGKILL this (forked) process when its parent dies (Linux's parent-death signal), and
    at once if the parent has died already. Elsewhere a child sees its pipe close instead.
    Also stops writing its signals to the parent's wakeup pipe, inherited with the fork (the
    parent's stuck-call watcher reads it: cosim.interrupt)."""
    try:
        signal.set_wakeup_fd(-1)
    except ValueError:  # (not the main thread)
        pass
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def how_it_ended(exit_code: int | None) -> str:
    """A process's exit code in words: "killed by SIGSEGV", "exit code 0"."""
    if exit_code is not None and exit_code < 0:
        return f"killed by {signal.Signals(-exit_code).name}"
    return f"exit code {exit_code}"
