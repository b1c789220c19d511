"""A plant whose FMU runs in a process of its own: an untrusted FMU cannot take the master down.

``IsolatedPlant(fmu, ports, step_timeout=60)`` is a :class:`~cosim.plant.Plant` (same
arguments, same ports; the master runs it as any plant) whose parent side reads the
model description and keeps the port buffers, as any plant does; a child process (forked
when the plant opens) loads the FMU's binary into a plain :class:`~cosim.plant.Plant` and
answers the requests (reset, write inputs, read outputs, step) over a pipe: writing the
inputs is sent without waiting (an error in it is the answer to the next request), the
others are answered. The parent waits for each answer with a watchdog:

- the FMU crashes (a segfault, ``abort``, ``_exit`` inside an FMI call): the pipe closes and
  the call raises :class:`~cosim.plant.PlantError` naming the call, the time and how the
  process ended (its signal or exit code); the child's faulthandler has printed where;
- the FMU hangs: after ``step_timeout`` seconds the child is killed and the call raises;
- Ctrl-C or SIGTERM reach the parent while it waits, as in any run (the child ignores
  them and is killed when the plant closes, or dies with its parent).

The master treats the error like any plant's: the trial fails, the finished trials are
kept. Each call costs a round trip between processes (measured in
``benchmarks/isolated_plant.py``); an isolated plant is stepped in Python, never batched.
"""

from __future__ import annotations

import faulthandler
import multiprocessing
import os
import signal

import numpy as np

from .plant import Plant, PlantError
from .port_types import empty
from .processes import die_with_parent, how_it_ended

__all__ = ["IsolatedPlant"]

DEFAULT_STEP_TIMEOUT = 60.0


class IsolatedPlant(Plant):
    """A :class:`Plant` whose FMU runs in a child process; ``step_timeout``: the longest, in
    seconds, one request (an FMI call, or a step of an ME plant's solver) may take."""

    def __init__(self, *args, step_timeout: float = DEFAULT_STEP_TIMEOUT, **kwargs):
        super().__init__(*args, **kwargs)
        if not step_timeout > 0:
            raise PlantError(f"plant {self.name!r}: step_timeout must be positive, not {step_timeout}", self.name)
        self.step_timeout = float(step_timeout)
        self._process = self._connection = None
        self._events: list = []

    # ------------------------------------------------------------------ life cycle
    def open(self) -> None:
        if self._process is not None:
            return
        context = multiprocessing.get_context("fork")
        ours, theirs = context.Pipe()
        settings = {"ports": self.ports, "name": self.name, "tolerance": self.tolerance,
                    "interface": self.interface, "max_step": self.max_step,
                    "max_extract_bytes": self.max_extract_bytes, "start_time": self.start_time}
        self._process = context.Process(target=_serve, args=(theirs, ours, os.getpid(), str(self.path), settings),
                                        daemon=True, name=f"fmu-{self.name}")
        self._process.start()
        theirs.close()
        self._connection = ours
        self.input_ports = {p: empty(size, self.input_types[p]) for p, size in self.inputs.items()}
        self.output_ports = {p: empty(size, self.output_types[p]) for p, size in self.outputs.items()}
        try:
            self._ask("open", 0.0)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        process, connection = getattr(self, "_process", None), getattr(self, "_connection", None)
        self._process = self._connection = None
        if process is None:
            return
        try:
            connection.send(("close",))
            process.join(5.0)
        except (OSError, ValueError):
            pass
        if process.is_alive():
            process.kill()
            process.join()
        connection.close()

    def reset(self, duration: float | None = None) -> None:
        if self._process is None:
            self.open()
        self._events = []
        self._ask("reset", 0.0, duration)

    # -------------------------------------------------------------------- stepping
    def write_inputs(self, t: float) -> None:
        """Sent without waiting: an error in it is the answer to the next request."""
        if self.inputs:
            self._tell("write inputs", t, {p: a.copy() for p, a in self.input_ports.items()})

    def read_outputs(self, t: float) -> None:
        values = self._ask("read outputs", t)
        for port, array in self.output_ports.items():
            array[:] = values[port]

    def do_step(self, t: float, h: float) -> None:
        self._events = self._ask("do step", t, h)

    @property
    def events(self) -> list[tuple[float, str]]:
        return list(self._events)

    @property
    def fmi_calls(self):
        return None  # (the FMU is in another process: nothing to call from C here)

    @property
    def instance(self):
        return None

    def _tell(self, call: str, t: float, *args) -> None:
        """Send a request whose answer is not awaited."""
        try:
            self._connection.send((call, t, *args))
        except (OSError, AttributeError):
            raise self._died(call, t) from None

    def _ask(self, call: str, t: float, *args):
        """Send one request, wait for its answer within ``step_timeout``: its value, or the
        child's error raised here."""
        if self._connection is None:
            raise PlantError(f"plant {self.name!r}: {call} at t = {t:.9g}: the FMU's process is not running",
                             self.name, "", t)
        try:
            self._connection.send((call, t, *args))
            answered = self._connection.poll(self.step_timeout)
            reply = self._connection.recv() if answered else None
        except (EOFError, OSError):
            raise self._died(call, t) from None
        except BaseException:  # an interrupt while the child works: its answer would come late
            self.close()
            raise
        if reply is None:
            self.close()
            raise PlantError(f"plant {self.name!r}: {call} at t = {t:.9g} did not return within "
                             f"{self.step_timeout:g} s (step_timeout); the FMU's process was stopped",
                             self.name, "", t)
        kind, value = reply
        if kind == "error":
            raise value
        return value

    def _died(self, call: str, t: float) -> PlantError:
        process = self._process
        process.join(5.0)
        how = how_it_ended(process.exitcode)
        self.close()
        return PlantError(f"plant {self.name!r}: the FMU's process died in {call} at t = {t:.9g} ({how}); "
                          "the trials finished before it are kept", self.name, "", t, "crashed")


def _serve(connection, parent_end, parent_pid: int, path: str, settings: dict) -> None:
    """The child: a plain Plant answering the parent's requests until told to close."""
    die_with_parent(parent_pid)
    parent_end.close()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)  # (the parent decides; it kills this process)
    faulthandler.enable()  # a crash in the FMU prints its native stack on stderr
    plant, failed = None, None  # (the error of a request not waited for, answered next)
    try:
        while True:
            request = connection.recv()
            call = request[0]
            if call == "close":
                return
            if failed is not None:
                if call != "write inputs":
                    connection.send(("error", failed))
                    failed = None
                continue
            try:
                if call == "open":
                    start = settings.pop("start_time")
                    plant = Plant(path, **settings)
                    plant.start_time = start
                    plant.open()
                    value = None
                elif call == "reset":
                    plant.reset(request[2])
                    value = None
                elif call == "write inputs":
                    for port, array in request[2].items():
                        plant.input_ports[port][:] = array
                    plant.write_inputs(request[1])
                    value = None
                elif call == "read outputs":
                    plant.read_outputs(request[1])
                    value = {p: np.array(a) for p, a in plant.output_ports.items()}
                else:  # do step
                    plant.do_step(request[1], request[2])
                    value = plant.events
                if call != "write inputs":
                    connection.send(("ok", value))
            except Exception as exc:  # noqa: BLE001 - the parent raises it, named
                if not isinstance(exc, PlantError):
                    exc = PlantError(f"plant {settings['name']!r}: {call}: {exc}", settings["name"], "",
                                     request[1] if len(request) > 1 else None)
                if call == "write inputs":
                    failed = exc
                else:
                    connection.send(("error", exc))
    except (EOFError, OSError):
        return  # the parent has gone
    finally:
        if plant is not None:
            plant.close()
