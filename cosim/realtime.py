"""Real-time pacing of a co-simulation: the master waits for the wall clock at every
communication point (``Master(..., realtime=factor)``), so a section runs at the pace a
patient would do it (and the same serves hardware in the loop).

``factor`` 1.0 is real time, 10 ten times faster. The lag of a point is how late the master
reaches it: wall time at the point less its due time, start + (t - t0) / factor (the wait
itself overshoots by the scheduler's wake-up latency). A point less than ``min_sleep``
(1 ms) early is not waited for: a sleep that short overshoots by about its own length, and
at a fast factor those overshoots would add up to a lag the simulation itself does not
have; no point is ever reached more than ``min_sleep`` early. A master that falls behind does not
wait: it runs as fast as it can, and :attr:`Pacer.kept_up` (in the trial's metadata) says
whether it is keeping up — its lag at the latest point within ``tolerance`` s. A stall it has
caught up from (a start-up's first steps, a page being drawn) is counted in ``stalls`` (each
time the lag rose above the tolerance), with the worst lag and when, but does not make the
run one that cannot keep up.

A pacer can also be paused (the due times move on by the pause: no lag is counted for it)
and stopped (:class:`RunStopped` from :meth:`Pacer.wait`; the master ends the trial there),
from another thread — the console's buttons.
"""

from __future__ import annotations

import threading
import time

__all__ = ["Pacer", "RunStopped"]


class RunStopped(Exception):
    """The pacer was stopped: the trial ends at the current communication point."""


class Pacer:
    """Waits until each communication point is due on the wall clock."""

    def __init__(self, factor: float = 1.0, tolerance: float = 0.05, min_sleep: float = 1e-3):
        if not factor > 0:
            raise ValueError(f"the real-time factor must be positive, not {factor}")
        self.factor, self.tolerance, self.min_sleep = float(factor), float(tolerance), float(min_sleep)
        self._resume = threading.Event()
        self._resume.set()
        self._stopped = threading.Event()
        self.start(0.0)

    def start(self, t0: float) -> None:
        """Begin a trial at simulated time ``t0`` now."""
        self._t0, self._wall0 = float(t0), time.perf_counter()
        self.points, self.total_lag, self.max_lag, self.lag, self.stalls = 0, 0.0, 0.0, 0.0, 0
        self.worst_at = None
        """The simulated time of the worst lag."""

    # --------------------------------------------------------------- from other threads
    def pause(self) -> None:
        self._resume.clear()

    def resume(self) -> None:
        self._resume.set()

    def stop(self) -> None:
        self._stopped.set()
        self._resume.set()

    @property
    def paused(self) -> bool:
        return not self._resume.is_set()

    @property
    def stopped(self) -> bool:
        return self._stopped.is_set()

    # ----------------------------------------------------------------- from the master
    def wait(self, t: float) -> None:
        """Return when simulated time ``t`` is due (at once if it is past)."""
        if not self._resume.is_set():
            paused_at = time.perf_counter()
            self._resume.wait()
            self._wall0 += time.perf_counter() - paused_at
        if self._stopped.is_set():
            raise RunStopped(f"stopped at t = {t:.6g} s")
        due = self._wall0 + (float(t) - self._t0) / self.factor
        ahead = due - time.perf_counter()
        if ahead > self.min_sleep:
            time.sleep(ahead)
        lag = max(time.perf_counter() - due, 0.0)
        if lag > self.tolerance >= self.lag:
            self.stalls += 1
        self.lag = lag
        self.points += 1
        self.total_lag += self.lag
        if self.lag > self.max_lag:
            self.max_lag, self.worst_at = self.lag, float(t)

    @property
    def mean_lag(self) -> float:
        return self.total_lag / self.points if self.points else 0.0

    @property
    def kept_up(self) -> bool:
        """The latest point was reached within the tolerance (a stall caught up from is one of
        ``stalls``, not a failure to keep up)."""
        return self.lag <= self.tolerance

    def report(self) -> dict:
        return {"factor": self.factor, "mean_lag_s": self.mean_lag, "max_lag_s": self.max_lag,
                "kept_up": self.kept_up, "stalls": self.stalls, "tolerance_s": self.tolerance,
                "points": self.points, "worst_at_s": self.worst_at}
