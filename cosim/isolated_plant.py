"""A plant whose FMU runs in a process of its own: an untrusted FMU cannot take the master down.

``IsolatedPlant(fmu, ports, step_timeout=60)`` is a :class:`~cosim.plant.Plant` (same
arguments, same ports; the master runs it as any plant) whose parent side reads the
model description and keeps the port buffers, as any plant does; a child process (forked
when the plant opens) loads the FMU's binary into a plain :class:`~cosim.plant.Plant` and
answers the requests (reset, read outputs, step) over a pipe. Inputs written go with the
next request, and a step's answer brings the outputs after it, which the master reads next
(unless it writes inputs first): a step of a plant without feedthrough is one round trip.
The parent waits for each answer with a watchdog:

- the FMU crashes (a segfault, ``abort``, ``_exit`` inside an FMI call): the pipe closes and
  the call raises :class:`~cosim.plant.PlantError` naming the call, the time and how the
  process ended (its signal or exit code); the child's faulthandler has printed where;
- the FMU hangs: after ``step_timeout`` seconds the child is killed and the call raises;
- Ctrl-C or SIGTERM reach the parent while it waits, as in any run (the child ignores
  them and is killed when the plant closes, or dies with its parent).

The master treats the error like any plant's: the trial fails, the finished trials are
kept. The round trips cost (``benchmarks/isolated_plant.py``); an isolated plant is stepped
in Python, never batched.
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
        self._events, self._inputs, self._outputs = [], None, None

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
        self._events, self._inputs, self._outputs = [], None, None
        self._ask("reset", 0.0, duration)

    # -------------------------------------------------------------------- stepping
    def write_inputs(self, t: float) -> None:
        """Kept here and sent with the next request (a read or a step)."""
        if self.inputs:
            self._inputs = (t, {p: a.copy() for p, a in self.input_ports.items()})
            self._outputs = None  # (they may depend on the inputs)

    def read_outputs(self, t: float) -> None:
        """The outputs the last step sent along, if no input was written since; else asked for."""
        values = self._outputs if self._outputs is not None else self._ask("read outputs", t, self._take_inputs())
        self._outputs = None
        for port, array in self.output_ports.items():
            array[:] = values[port]

    def do_step(self, t: float, h: float) -> None:
        self._events, self._outputs = self._ask("do step", t, self._take_inputs(), h)

    def _take_inputs(self):
        inputs, self._inputs = self._inputs, None
        return inputs

    @property
    def events(self) -> list[tuple[float, str]]:
        return list(self._events)

    @property
    def fmi_calls(self):
        return None  # (the FMU is in another process: nothing to call from C here)

    @property
    def instance(self):
        return None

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
    server = _Server(path, settings)
    try:
        while (request := connection.recv())[0] != "close":
            try:
                connection.send(("ok", server.answer(*request)))
            except Exception as exc:  # noqa: BLE001 - the parent raises it, named
                if not isinstance(exc, PlantError):
                    exc = PlantError(f"plant {settings['name']!r}: {request[0]}: {exc}", settings["name"], "",
                                     request[1])
                connection.send(("error", exc))
    except (EOFError, OSError):
        return  # the parent has gone
    finally:
        server.close()


class _Server:
    """The child's plant and what each request does to it."""

    def __init__(self, path: str, settings: dict):
        self.path, self.settings, self.plant = path, dict(settings), None

    def answer(self, call: str, t: float, *args):
        if call == "open":
            start = self.settings.pop("start_time")
            self.plant = Plant(self.path, **self.settings)
            self.plant.start_time = start
            self.plant.open()
            return None
        if call == "reset":
            self.plant.reset(args[0])
            return None
        inputs = args[0]
        if inputs is not None:  # written before this request: (time, {port: values})
            for port, values in inputs[1].items():
                self.plant.input_ports[port][:] = values
            self.plant.write_inputs(inputs[0])
        if call == "read outputs":
            self.plant.read_outputs(t)
            return self._outputs()
        self.plant.do_step(t, args[1])
        try:  # the outputs at t + h, sent along: the master reads them next, unless it writes first
            self.plant.read_outputs(t + args[1])
            outputs = self._outputs()
        except PlantError:
            outputs = None  # (asked for again, so that the error comes from the read)
        return self.plant.events, outputs

    def _outputs(self) -> dict:
        return {port: np.array(values) for port, values in self.plant.output_ports.items()}

    def close(self) -> None:
        if self.plant is not None:
            self.plant.close()
