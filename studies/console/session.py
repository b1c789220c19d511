"""The console's training section: one co-simulated section at a time, paced to the wall
clock in a worker thread, watched by any number of pages and steered by the therapist.

Two blocks join the section's loop (:func:`studies.wam_section._wiring`):

- :class:`Therapist` sits between the resistance controller's command and the WAM's
  resistance rendering: it passes the command on, or the therapist's resistance once one is
  set — read at every sample, so a change reaches the co-simulation at the next one, and its
  output is recorded like any other signal (``therapist.f``);
- :class:`Monitor` takes the signals the page shows (hand position and velocity, the cue,
  commanded and applied resistance, the impedance estimates) into buffers the pages read,
  and scores each reach as its window closes (:func:`studies.wam_section.reach_number`).

Every request is checked here (:meth:`Session.start`, :meth:`Session.set_resistance`) and
refused with the reason before anything changes: the page and the HTTP API share these
checks. A finished section is written whole (summary.json and traces.npz, atomically) under
``out_dir/section_NNN``; a stopped one is not written; stopping the server stops the run.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from controllers.progressive import B_BAND, K_BAND
from cosim.atomic import write_atomic, write_npz
from cosim.blocks import Block
from cosim.master import Master
from cosim.realtime import Pacer

from ..wam_patients import PATIENTS
from ..wam_section import (REACH_DIRECTION, SectionConfig, _arm, _targets, _torque_share, _wiring,
                           reach_number)

__all__ = ["Session", "ConsoleError", "CONTROLLERS"]

CONTROLLERS = {"hierarchical": "triggered", "constant": "constant", "fixed": "constant"}
"""The console's choices and the section controller each runs (fixed: the therapist's
resistance, held)."""
SIGNALS = {"p": 3, "v": 3, "cue": 3, "f_cmd": 1, "F": 3, "b_e": 1, "k_e": 1}


def claim_section_directory(out_dir: Path) -> Path:
    """A new ``out_dir/section_NNN``, one past the highest there, created here (``mkdir``
    fails if it exists: another console on the same ``out_dir`` took it, so take the next)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    numbers = [int(p.name[8:]) for p in out_dir.glob("section_*") if p.name[8:].isdigit()]
    number = max(numbers, default=0) + 1
    while True:
        directory = out_dir / f"section_{number:03d}"
        try:
            directory.mkdir()
            return directory
        except FileExistsError:
            number += 1


class ConsoleError(ValueError):
    """A request the console refuses, with the reason (nothing was changed)."""


class Therapist(Block):
    """Input ``f_in`` (the controller's command), output ``f``: the therapist's resistance
    once set, else the command."""

    def __init__(self, sample_time: float):
        super().__init__(inputs={"f_in": 1}, outputs={"f": 1}, sample_time=sample_time)
        self.override: float | None = None

    def update(self, t, inputs):
        value = self.override
        return {"f": inputs["f_in"].copy() if value is None else np.array([value])}


class Monitor(Block):
    """Copies the shown signals into the session's buffers, one row per sample."""

    def __init__(self, session: "Session", sample_time: float):
        super().__init__(inputs=dict(SIGNALS), outputs={}, sample_time=sample_time)
        self.session = session

    def update(self, t, inputs):
        self.session._record(t, inputs)
        return {}


class Session:
    """The console's state: idle, preparing, running, paused, finished, stopped or failed."""

    def __init__(self, out_dir: str | Path, realtime: float = 1.0, fmu_dir: str | None = None):
        self.out_dir, self.realtime, self.fmu_dir = Path(out_dir), float(realtime), fmu_dir
        self.lock = threading.Lock()
        self.state, self.message = "idle", "pick a patient and a controller, then start"
        self.config: SectionConfig | None = None
        self.pacer: Pacer | None = None
        self.therapist: Therapist | None = None
        self.thread: threading.Thread | None = None
        self.sections_saved: list[str] = []
        self.section_id = 0
        """Counts the sections started: a page that sees it change starts its plots anew."""
        self._arm = None
        self._clear()

    def _clear(self) -> None:
        self.count, self.time, self.buffers = 0, np.zeros(0), {k: np.zeros((0, n)) for k, n in SIGNALS.items()}
        self.reaches, self.changes, self.setup, self.safety, self.trigger = [], [], None, None, None
        self.cycle = self.robot_limit = None

    # ------------------------------------------------------------------ requests
    def start(self, patient, controller, resistance=None, cycles=15) -> dict:
        """Start a section (refused while one runs)."""
        with self.lock:
            if self.state in ("preparing", "running", "paused"):
                raise ConsoleError(f"a section is already {self.state}: stop it first")
            if not isinstance(patient, str) or patient not in PATIENTS:
                raise ConsoleError(f"unknown patient {patient!r}: choose one of {', '.join(PATIENTS)}")
            if not isinstance(controller, str) or controller not in CONTROLLERS:
                raise ConsoleError(f"unknown controller {controller!r}: choose one of {', '.join(CONTROLLERS)}")
            if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 15:
                raise ConsoleError(f"cycles must be a whole number from 1 to 15, not {cycles!r}")
            if controller == "fixed" and resistance is None:
                raise ConsoleError("a fixed resistance needs its value in N")
            value = None if resistance is None else self._checked(resistance, patient)
            config = SectionConfig(patient=patient, controller=CONTROLLERS[controller], cycles=cycles,
                                   resistance=value, fmu_dir=self.fmu_dir)
            self._clear()
            self.section_id += 1
            self.config, self.controller = config, controller
            self.state, self.message = "preparing", f"building {patient}'s section"
            self.pacer = Pacer(self.realtime)
            self.therapist = Therapist(config.step)
            self.thread = threading.Thread(target=self._run, name="console-section", daemon=True)
            self.thread.start()
            return self.status()

    def set_resistance(self, value) -> dict:
        """The therapist's resistance, from the next sample on."""
        with self.lock:
            if self.state not in ("running", "paused"):
                raise ConsoleError(f"no section is running (it is {self.state})")
            checked = self._checked(value, self.config.patient)
            self.therapist.override = checked
            self.changes.append({"requested_at_s": float(self.time[self.count - 1]) if self.count else 0.0,
                                 "value_N": checked})
            self.message = f"resistance set to {checked:g} N"
            return self.status()

    def pause(self) -> dict:
        with self.lock:
            if self.state != "running":
                raise ConsoleError(f"cannot pause: the section is {self.state}")
            self.pacer.pause()
            self.state, self.message = "paused", "paused"
            return self.status()

    def resume(self) -> dict:
        with self.lock:
            if self.state != "paused":
                raise ConsoleError(f"cannot resume: the section is {self.state}")
            self.pacer.resume()
            self.state, self.message = "running", "resumed"
            return self.status()

    def stop(self) -> dict:
        """Ask the section to stop at its next sample (does not wait: :meth:`wait`)."""
        with self.lock:
            if self.state not in ("preparing", "running", "paused"):
                raise ConsoleError(f"cannot stop: the section is {self.state}")
            self.pacer.stop()
            self.message = "stopping"
            return self.status()

    def wait(self, timeout: float | None = None) -> None:
        thread = self.thread
        if thread is not None:
            thread.join(timeout)

    def _checked(self, value, patient: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConsoleError(f"the resistance must be a number of newtons, not {str(value)[:40]!r}")
        try:
            value = float(value)
        except OverflowError:  # (a JSON integer of hundreds of digits)
            raise ConsoleError("the resistance is far above what the WAM can render") from None
        if not math.isfinite(value):
            raise ConsoleError(f"the resistance must be finite, not {value}")
        if value < 0:
            raise ConsoleError(f"the resistance cannot be negative ({value:g} N)")
        limit = self._limit(patient)
        if value > limit:
            raise ConsoleError(f"{value:g} N is above what the WAM can render at this reach ({limit:.1f} N)")
        return value

    def _limit(self, patient: str) -> float:
        """The largest hand force along the reach the WAM's torque share allows at its start."""
        arm = self._arm = self._arm or _arm()
        config = SectionConfig(patient=patient)
        q_a = _targets(arm, config.distance)[2]
        per_unit = np.abs(arm.jacobian_transpose(q_a) @ REACH_DIRECTION)
        share = _torque_share(arm, config, q_a)
        return float(np.min(share[per_unit > 0] / per_unit[per_unit > 0]))

    # ------------------------------------------------------------------ the run
    def _run(self) -> None:
        config = self.config
        try:
            self.robot_limit = self._limit(config.patient)
            rig = _wiring(config, self._arm, self.therapist)
            wiring, self.safety, self.setup, self.cycle = rig.wiring, rig.safety, rig.setup, rig.setup.cycle
            wiring.add("monitor", Monitor(self, config.step))
            for port, source in (("p", "wam.p"), ("v", "wam.v"), ("cue", "cue.x"), ("f_cmd", "therapist.f"),
                                 ("F", "resistance.F"), ("b_e", "rls.b_e"), ("k_e", "rls.k_e")):
                wiring.connect(source, f"monitor.{port}")
            self.trigger = rig.trigger
            duration = round(config.cycles * self.cycle / config.step) * config.step
            samples = int(round(duration / config.step)) + 1
            self.time = np.zeros(samples)
            self.buffers = {k: np.zeros((samples, n)) for k, n in SIGNALS.items()}
            master = Master(wiring, config.step, record=["therapist.f", "resistance.F", "wam.p", "wam.v"],
                            progress=False, realtime=self.pacer)
            with self.lock:
                if self.pacer.stopped:
                    self.state, self.message = "stopped", "stopped before it began"
                    return
                self.state, self.message = "running", f"{config.patient}: section running"
            started = time.time()
            try:
                result = master.run_trial(duration)
            finally:
                master.close()
            with self.lock:
                if "stopped" in result.metadata:
                    self.state = "stopped"
                    self.message = (f"stopped at t = {result.metadata['stopped']:.2f} s: the section was "
                                    "not finished and is not saved")
                    return
            name = self._save(result, started)
            with self.lock:
                self.state, self.message = "finished", f"finished: saved {name}"
        except Exception as exc:  # shown on the page; the server stays up
            with self.lock:
                self.state, self.message = "failed", f"the section failed: {exc}"

    def _record(self, t: float, inputs) -> None:
        k = self.count
        if k >= len(self.time):
            return
        self.time[k] = t
        for name, buffer in self.buffers.items():
            buffer[k] = inputs[name]
        self.count = k + 1
        if self.count > 1 and int((t + 1e-9) // (self.cycle / 2)) > len(self.reaches):
            self._score(len(self.reaches))

    def _score(self, index: int) -> None:
        n = self.count
        r = reach_number(index, self.time[:n], self.buffers["p"][:n], self.buffers["v"][:n],
                         self.buffers["F"][:n], self.setup)
        self.reaches.append({"reach": index + 1, "cycle": index // 2 + 1, "completed": r["completed"],
                             "S_m": r["S_m"], "speed_cm_s": 100 * r["mean_speed_m_s"],
                             "force_N": r["mean_resistance_N"]})

    def _save(self, result, started: float) -> str:
        directory = claim_section_directory(self.out_dir)
        summary = {"config": asdict(self.config), "controller": self.controller,
                   "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started)),
                   "reaches": self.reaches, "resistance_changes": self.changes,
                   "limit_events": self.safety.events, "saturated_samples": self.safety.saturated,
                   "trigger_events": self.trigger.events if self.trigger else [],
                   "realtime": result.metadata.get("realtime")}
        traces = {"time": result.time, **{k: result[k] for k in result.signals}}
        write_npz(directory / "traces.npz", traces)
        write_atomic(directory / "summary.json", json.dumps(summary, indent=1, default=float))
        self.sections_saved.append(directory.name)
        return directory.name

    # ------------------------------------------------------------------ what pages read
    def status(self) -> dict:
        """What every page shows besides the traces (JSON-ready)."""
        config, pacer = self.config, self.pacer
        cycles = config.cycles if config else 15
        done = [r for r in self.reaches if r["completed"]]
        t = float(self.time[self.count - 1]) if self.count else 0.0
        return {"state": self.state, "message": self.message,
                "patient": config.patient if config else None,
                "controller": getattr(self, "controller", None),
                "time_s": t, "cycle": min(int(t // self.cycle) + 1, cycles) if self.cycle else 0,
                "cycles": cycles, "reaches": list(self.reaches), "completed_reaches": len(done),
                "resistance_N": None if config is None else config.resistance,
                "therapist_resistance_N": self.therapist.override if self.therapist else None,
                "resistance_changes": list(self.changes), "robot_limit_N": self.robot_limit,
                "safety": self.safety_text(), "trigger_events": list(self.trigger.events) if self.trigger else [],
                "trigger_bands": {"b": list(B_BAND), "k": list(K_BAND)},
                "realtime": pacer.report() if pacer else None, "sections_saved": list(self.sections_saved),
                "samples": self.count}

    def safety_text(self) -> str:
        s = self.safety
        if s is None:
            return "no section yet"
        parts = []
        if s.events:
            e = s.events[-1]
            parts.append(f"limit switch: joint {e['joint']} passed its {e['limit']} limit at "
                         f"t = {e['time']:.2f} s, its motor was cut ({len(s.events)} trips)")
        else:
            parts.append("no limit switch tripped")
        parts.append(f"torques clipped to their limits in {s.saturated} samples" if s.saturated
                     else "all torques within their limits")
        return "; ".join(parts)

    def traces(self, since: int = 0, every: int = 1) -> dict:
        """The shown signals from sample ``since`` on (every ``every``-th): lists for JSON."""
        n = self.count
        rows = slice(since, n, max(int(every), 1))
        out = {"until": n, "t": self.time[rows].tolist()}
        for name, buffer in self.buffers.items():
            out[name] = buffer[rows].tolist()
        return out
