"""The co-simulation master: plant FMUs and Python controller blocks, trial after trial.

Build a :class:`Wiring` (components and port-to-port connections; sizes are checked as you
connect), then a :class:`Master` with a base communication step. The master checks the
wiring once: every input connected, sample times multiples of the step, and an evaluation
order from direct feedthrough — an algebraic loop is an error naming the loop.

Each communication step from ``t`` to ``t + h``:

1. outputs at ``t``, in order: plants without feedthrough and blocks without feedthrough
   first (their outputs depend on their state only), then the feedthrough components in
   topological order (a feedthrough plant gets its inputs before its outputs are read; a
   block due for a sample updates, the others hold their outputs);
2. every plant gets its inputs and steps to ``t + h`` (Gauss–Seidel coupling, inputs held
   constant over the step).

``Master(..., algorithm="jacobi")`` instead evaluates every component from the values all
the others had at the previous communication point, as most SSP masters do with FMUs
stepped in parallel: a block's sample at ``t`` sees its inputs at ``t - h`` (its first
output is its initial output), and a plant's outputs are read with the inputs it stepped
with. This is how the same wiring runs when its blocks are exported as FMUs
(:mod:`cosim.block_fmu`) and stepped by another master.

A connection may scale and shift what it carries (``connect(a, b, factor=, offset=)``:
``b = factor * a + offset``, as an SSP linear transformation or unit conversion).

A trial resets every plant (restoring the FMU state saved after initialisation, no
re-extraction) and every block, runs, and returns a :class:`~cosim.results.TrialResult`
with the recorded signals.

Example
-------
>>> wiring = Wiring()                                        # doctest: +SKIP
>>> arm = wiring.add("arm", Plant("fmus/fmi2/Exoskeleton5DOF.fmu", ports))
>>> pd = wiring.add("pd", PDController(kp=50, kd=5, sample_time=0.001, n=5))
>>> wiring.connect("arm.q", "pd.y"); wiring.connect("pd.u", "arm.u")  # ...
>>> master = Master(wiring, step=0.001, record=["arm.q", "pd.u"])
>>> result = master.run_trial(20.0)
"""

from __future__ import annotations

import math
import time as clock
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Callable, Iterable, Union

import numpy as np

from .blocks import Block
from . import native_loop
from .fmi_batch import PlantBatch, batchable
from .native_loop import NativeLoop, Stop
from .port_types import can_connect, canonical_type, dtype_of, empty, kind_of
from .plant import Plant, PlantError, PlantTerminated
from .realtime import Pacer, RunStopped
from .results import Results, TrialResult

__all__ = ["WiringError", "CosimulationError", "Wiring", "Master"]

Component = Union[Plant, Block]
ALGORITHMS = ("gauss-seidel", "jacobi")
_sum = np.add.reduce  # (ndarray.sum goes through a Python wrapper: this is the hot loop)


class WiringError(ValueError):
    """The wiring is inconsistent: unknown port, size mismatch, unconnected input, loop."""


MAX_TRIAL_STEPS = 10 ** 8
"""The most steps a trial may take (a recorded float signal of that length is 800 MB)."""


def trial_steps(duration: float, step: float) -> int:
    """The number of steps of a trial: WiringError unless ``duration`` is a positive whole
    multiple of ``step`` of at most :data:`MAX_TRIAL_STEPS`."""
    if not (math.isfinite(duration) and math.isfinite(step) and step > 0):
        raise WiringError(f"duration {duration} and step {step} must be finite, the step positive")
    steps = duration / step
    if steps > MAX_TRIAL_STEPS:
        raise WiringError(f"a trial of {duration:g} s in steps of {step:g} s would take {steps:.3g} steps; "
                          f"at most {MAX_TRIAL_STEPS:.0e} are run (a shorter trial or a larger step)")
    n = int(round(steps))
    if n < 1 or abs(n * step - duration) > 1e-9 * max(1.0, duration):
        raise WiringError(f"duration {duration} is not a positive multiple of the step {step}")
    return n


class CosimulationError(RuntimeError):
    """A trial stopped: names the component, the variable and the simulation time.

    ``results`` holds the trials that finished before it.
    """

    def __init__(self, message: str, component: str, variable: str = "", time: float | None = None):
        super().__init__(message)
        self.component, self.variable, self.time = component, variable, time
        self.results = Results()

    def __reduce__(self):  # (to cross from a worker process)
        return type(self), (str(self), self.component, self.variable, self.time)


@dataclass(frozen=True)
class _End:
    component: str
    port: str

    def __str__(self) -> str:
        return f"{self.component}.{self.port}"


class Wiring:
    """Components (plants and blocks) and connections from output ports to input ports."""

    def __init__(self):
        self.components: dict[str, Component] = {}
        self.sources: dict[_End, _End] = {}  # input end -> output end
        self.transforms: dict[_End, tuple[float, float]] = {}  # input end -> (factor, offset)

    def add(self, name: str, component: Component) -> Component:
        if not name.isidentifier():
            raise WiringError(f"component name {name!r} must be an identifier")
        if name in self.components:
            raise WiringError(f"a component named {name!r} exists already")
        if not isinstance(component, (Plant, Block)):
            raise WiringError(f"{name!r} is a {type(component).__name__}, not a Plant or Block")
        self.components[name] = component
        return component

    def _end(self, spec: str, kind: str) -> _End:
        name, _, port = spec.partition(".")
        if name not in self.components:
            raise WiringError(f"{spec}: no component {name!r} (have: {', '.join(self.components)})")
        ports = getattr(self.components[name], kind)
        if port not in ports:
            raise WiringError(f"{spec}: {name!r} has no {kind[:-1]} port {port!r} "
                              f"({kind}: {', '.join(ports) or 'none'})")
        return _End(name, port)

    def size(self, end: _End, kind: str) -> int:
        return getattr(self.components[end.component], kind)[end.port]

    def connect(self, source: str, destination: str, factor: float = 1.0, offset: float = 0.0) -> None:
        """Connect output port ``source`` ("comp.port") to input port ``destination``; the
        destination receives ``factor * source + offset`` (float ports only unless 1, 0)."""
        src, dst = self._end(source, "outputs"), self._end(destination, "inputs")
        if dst in self.sources:
            raise WiringError(f"{dst} is connected already (from {self.sources[dst]})")
        if self.size(src, "outputs") != self.size(dst, "inputs"):
            raise WiringError(f"{src} has size {self.size(src, 'outputs')} but {dst} has size "
                              f"{self.size(dst, 'inputs')}")
        source_type = self.components[src.component].output_types[src.port]
        destination_type = self.components[dst.component].input_types[dst.port]
        if not can_connect(kind_of(source_type), kind_of(destination_type)):
            raise WiringError(f"{src} carries {source_type} but {dst} takes {destination_type}: "
                              f"a {kind_of(source_type)} cannot drive a {kind_of(destination_type)} "
                              "port (int and bool widen to float, bool to int; convert in a block)")
        if (factor, offset) != (1.0, 0.0):
            if kind_of(destination_type) != "float" or not (math.isfinite(factor) and math.isfinite(offset)):
                raise WiringError(f"{src} -> {dst}: a scaled connection (factor {factor}, offset "
                                  f"{offset}) needs finite numbers and a float destination")
            self.transforms[dst] = (float(factor), float(offset))
        self.sources[dst] = src

    def unconnected_inputs(self) -> list[str]:
        return [f"{name}.{port}" for name, c in self.components.items() for port in c.inputs
                if _End(name, port) not in self.sources]

    def feedthrough(self, name: str) -> bool:
        return bool(self.components[name].feedthrough)

    def evaluation_order(self) -> list[str]:
        """Components in output-evaluation order; an algebraic loop raises WiringError."""
        first = [n for n in self.components if not self.feedthrough(n)]
        rest = [n for n in self.components if self.feedthrough(n)]
        needs = {n: {self.sources[e].component for e in self.sources
                     if e.component == n and self.feedthrough(self.sources[e].component)}
                 for n in rest}
        order, done = [], set()
        while len(order) < len(rest):
            ready = [n for n in rest if n not in done and needs[n] <= done]
            if not ready:
                raise WiringError("algebraic loop between direct-feedthrough components: "
                                  + " -> ".join(_cycle(needs, [n for n in rest if n not in done]))
                                  + " (a plant whose outputs do not depend on its inputs at the "
                                  "same instant can say so with feedthrough = false in its port map)")
            order += ready
            done |= set(ready)
        return first + order


def _cycle(needs: dict[str, set[str]], remaining: list[str]) -> list[str]:
    """One cycle in the dependency graph restricted to ``remaining``, for the error message."""
    path, node = [], remaining[0]
    while node not in path:
        path.append(node)
        node = next(iter(needs[node] & set(remaining)))
    return path[path.index(node):] + [node]


class Master:
    """Runs a wiring with a fixed base communication step, one trial at a time."""

    def __init__(self, wiring: Wiring, step: float, record: Iterable[str] = (),
                 start_time: float = 0.0, progress: bool | None = None, keep_trials: bool = True,
                 algorithm: str = "gauss-seidel", realtime: "float | Pacer | None" = None,
                 native: bool = True):
        """``keep_trials=False``: :meth:`run_trial` returns each trial's result without keeping
        it in :attr:`results` (a long study then holds one trial at a time).
        ``algorithm``: "gauss-seidel" (the default) or "jacobi" (module docstring).
        ``realtime``: None runs as fast as it can; a factor (1.0: real time) or a
        :class:`cosim.realtime.Pacer` paces every communication point to the wall clock
        (the lag is in each trial's ``metadata["realtime"]``; a stopped pacer ends the trial
        there, ``metadata["stopped"]``).
        ``native``: run a trial in the native loop (:mod:`cosim.native_loop`) when it can
        (Gauss-Seidel, not paced, plants batchable, blocks with compiled kernels); the same
        results. False: always the Python loop."""
        if not step > 0:
            raise WiringError(f"the base step must be positive, not {step}")
        if algorithm not in ALGORITHMS:
            raise WiringError(f"algorithm must be one of {', '.join(ALGORITHMS)}, not {algorithm!r}")
        self.algorithm = algorithm
        self.pacer = realtime if isinstance(realtime, Pacer) or realtime is None else Pacer(realtime)
        self.wiring, self.step, self.start_time = wiring, float(step), float(start_time)
        self.progress, self.keep_trials, self.native = progress, keep_trials, native
        missing = wiring.unconnected_inputs()
        if missing:
            raise WiringError(f"unconnected input port(s): {', '.join(missing)}")
        self.order = wiring.evaluation_order()
        self.plants = {n: c for n, c in wiring.components.items() if isinstance(c, Plant)}
        self.blocks = {n: c for n, c in wiring.components.items() if isinstance(c, Block)}
        self._ratio = {}
        for name, block in self.blocks.items():
            ratio = block.sample_time / self.step
            if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
                raise WiringError(f"block {name!r}: sample time {block.sample_time} is not a "
                                  f"multiple of the base step {self.step}")
            self._ratio[name] = int(round(ratio))
        self.record = [self._recorded(spec) for spec in record]
        self.results = Results(metadata={"step": self.step, "order": self.order,
                                         "algorithm": algorithm})
        self._trials_run = 0
        self._opened = False

    def _recorded(self, spec: str) -> tuple[str, _End]:
        name, _, port = spec.partition(".")
        component = self.wiring.components.get(name)
        if component is not None and port in component.outputs:
            return spec, _End(name, port)
        if component is not None and port in component.inputs:
            return spec, self.wiring.sources[_End(name, port)]
        raise WiringError(f"cannot record {spec!r}: not an output or input port of a component")

    # -------------------------------------------------------------------------- trials
    def open(self) -> None:
        for plant in self.plants.values():
            plant.start_time = self.start_time
            plant.open()
        self._buffers = {}
        # The blocks' float outputs are views into one array, checked finite once a step.
        floats = _float_ports(self.order, self.blocks)
        self._block_floats = np.zeros(sum(size for *_, size in floats))
        self._float_outputs, at = [], 0  # (block, port, view), in evaluation order
        for name, port, size in floats:
            view = self._block_floats[at:at + size]
            self._buffers[_End(name, port)] = view
            self._float_outputs.append((name, port, view))
            at += size
        for name, c in self.wiring.components.items():
            for port, size in c.outputs.items():
                if _End(name, port) not in self._buffers:
                    self._buffers[_End(name, port)] = (
                        c.output_ports[port] if isinstance(c, Plant)
                        else empty(size, canonical_type(c.output_types[port])))
        self._previous = {end: buf.copy() for end, buf in self._buffers.items()}  # Jacobi
        self._opened = True

    def close(self) -> None:
        for plant in self.plants.values():
            plant.close()
        self._opened = False

    def run_trial(self, duration: float, progress: Callable[[float], None] | None = None) -> TrialResult:
        """Reset every plant and block, run for ``duration``, return the recorded result.

        ``progress(t)`` is called about 50 times per trial (more in a long native one) with
        the simulated time. A plant that asks to terminate ends the trial early: the result
        stops at its last successful time and ``metadata["terminated"]`` says which plant,
        when and why."""
        n = trial_steps(duration, self.step)
        if not self._opened:
            self.open()
        wall = clock.perf_counter()
        for name, plant in self.plants.items():
            plant.reset(duration)
        for name, block in self.blocks.items():
            block.reset()
            for port, value in block.initial_outputs().items():
                _store(self._buffers[_End(name, port)], value, name, port, self.start_time)
        records = {spec: np.empty((n + 1, len(self._buffers[end])), dtype=self._buffers[end].dtype)
                   for spec, end in self.record}
        times = self.start_time + self.step * np.arange(n + 1)
        evaluate, step_plants = self._compile_step()
        pairs = [(records[spec], self._buffers[end]) for spec, end in self.record]
        every = max(1, n // 50)

        at = times.tolist()  # the same times as Python floats: cheaper for blocks to compute with

        def sample(k):  # every output at times[k], recorded
            evaluate(at[k], k)
            for rec, buf in pairs:
                rec[k] = buf

        native = self._native_loop(pairs, times)
        if native is not None:
            (terminated, rows), stopped = self._run_native(native, times, at, sample, progress, every), None
        else:
            terminated, stopped, rows = self._run_python(times, at, sample, step_plants, progress, every)
        meta = {"trial": self._trials_run, "duration": float(duration), "step": self.step,
                "steps": rows - 1, "wall_time_s": clock.perf_counter() - wall}
        if terminated:
            meta["terminated"] = terminated
        if self.pacer is not None:
            meta["realtime"] = self.pacer.report()
        if stopped is not None:
            meta["stopped"] = stopped
        events = {name: plant.events for name, plant in self.plants.items() if plant.events}
        if events:
            meta["events"] = events  # ME plants' time, state, step and input events
        result = TrialResult(times[:rows], {spec: r[:rows] for spec, r in records.items()}, meta)
        for block in self.blocks.values():
            block.end_trial(self._trials_run)
        self._trials_run += 1
        if self.keep_trials:
            self.results.trials.append(result)
        return result

    def _run_python(self, times, at, sample, step_plants, progress, every: int):
        """Run the trial point by point in Python (``at``: ``times`` as floats); (terminated,
        stopped, rows)."""
        n, pacer = len(times) - 1, self.pacer
        if pacer is not None:
            pacer.start(self.start_time)
        for k in range(n + 1):
            t = at[k]
            if pacer is not None:
                try:
                    pacer.wait(t)
                except RunStopped:
                    return None, float(t), k
            sample(k)
            if k < n:
                try:
                    step_plants(t)
                except PlantTerminated as stop:
                    terminated, rows = self._terminate(stop, times, k, sample)
                    return terminated, None, rows
                if progress is not None and k % every == 0:
                    progress(t - self.start_time)
        return None, None, n + 1

    def _terminate(self, stop: PlantTerminated, times, k, sample):
        """A plant asked to end the trial during the step from times[k]: keep the rows up to
        its last successful time (times[k + 1] if it finished that step)."""
        rows = k + 1
        if stop.time is not None and stop.time >= times[k + 1] - 1e-9 * max(1.0, abs(times[k + 1])):
            try:
                sample(k + 1)
                rows = k + 2
            except CosimulationError:
                pass  # the outputs there are not to be had: end at times[k]
        return {"plant": stop.plant, "time": float(times[rows - 1]), "reason": str(stop)}, rows

    @property
    def runs_natively(self) -> bool:
        """Whether the trials run in the native loop (cosim.native_loop): ``native``,
        Gauss-Seidel, not paced, every plant batchable and some block with a compiled kernel
        (and each connection into a plant a float64 one). Opens the plants."""
        if not (self.native and self.algorithm == "gauss-seidel" and self.pacer is None
                and any(b.kernel() is not None for b in self.blocks.values()) and native_loop.available()):
            return False
        if not self._opened:
            self.open()
        if not batchable(list(self.plants.values())):
            return False
        links = (self._link(name, port, self._buffers)
                 for name, plant in self.plants.items() for port in plant.inputs)
        return all(src.dtype == np.float64 for src, _ in links)

    def _native_loop(self, records, times) -> NativeLoop | None:
        """This trial's native loop (cosim.native_loop), or None if it cannot run there."""
        if not self.runs_natively or any(buf.dtype.hasobject for _, buf in records):
            return None  # (a string or binary port is recorded in Python)
        float64 = np.dtype(np.float64)
        actions = []
        for name, action, ratio, links in self._actions:
            component = self.wiring.components[name]
            if isinstance(component, Plant):
                write = component.feedthrough
                copies = [(component.input_ports[p], src, scale)
                          for p, (src, scale) in links.items()] if write else []
                actions.append({"kind": "read", "ratio": 1, "copies": copies, "write": write,
                                "batch": PlantBatch([component], [False])})
                continue
            outputs = [self._buffers[_End(name, p)] for p in component.outputs]
            if (any(src.dtype != float64 for src, _ in links.values())
                    or any(buf.dtype != float64 for buf in outputs)):
                actions.append({"kind": "python", "ratio": ratio, "copies": []})
                continue
            scaled = [(np.empty(len(src)), src, scale) for src, scale in links.values() if scale is not None]
            private = iter(dst for dst, _, _ in scaled)
            inputs = [src if scale is None else next(private) for src, scale in links.values()]
            actions.append({"kind": "kernel", "ratio": ratio, "copies": scaled, "block": component,
                            "ports": inputs + outputs})  # (NativeLoop runs one without a kernel in Python)
        return NativeLoop(actions, times, self.step, self._block_floats, records, self._step_copies,
                          self._step_batch)

    def _run_native(self, loop: NativeLoop, times, at, sample, progress, every: int):
        """Run the trial in ``loop``, doing in Python what it hands back; (terminated, rows)
        as the Python loop leaves them."""
        n, last = len(times) - 1, len(loop.actions)
        chunk = min(every, 5000)  # (back in Python between chunks: progress, and Ctrl-C is seen)
        k, a = 0, 0
        while k <= n:
            why, k, a = loop.run(k, a, min(n + 1, (k // chunk + 1) * chunk))
            if why is Stop.DONE:
                if progress is not None and k <= n:
                    progress(at[k - 1] - self.start_time)
                continue
            t = at[k]
            name, action, _, _ = self._actions[min(a, last - 1)]
            if why is Stop.NOT_FINITE and a == last:
                self._check_block_outputs(t)  # (finite values whose sum overflowed: go on)
                a += 1
            elif why is Stop.READ_FAILED:
                try:
                    loop.actions[a]["batch"].raise_failure(0, t)
                except PlantError as exc:
                    raise CosimulationError(str(exc), name, exc.variable, t) from None
            elif why is Stop.STEP_FAILED:
                i = loop.failed_plant
                try:
                    loop.plants.raise_failure(i, t)
                except PlantError as exc:
                    error = _plant_error(list(self.plants)[i], exc, t)
                    if not isinstance(error, PlantTerminated):
                        raise error from None
                    return self._terminate(error, times, k, sample)
            else:  # a block in Python, or a NaN before a feedthrough plant: as the Python loop
                action(t, k)
                if loop.actions[a]["kind"] == "kernel":
                    loop.fetch_kernel(a)
                a += 1
        return None, n + 1

    def run(self, trials: int, duration: float,
            after_trial: Callable[[int, TrialResult], None] | None = None) -> Results:
        """Run ``trials`` trials; Ctrl-C stops after keeping the finished ones (``interrupted``)."""
        from tqdm import tqdm

        bar = tqdm(total=trials, unit="trial", disable=self._progress_disabled(trials, duration),
                   desc="trials")
        try:
            def tick(t):
                bar.set_postfix_str(f"t = {t:.2f} / {duration:g} s")

            for k in range(trials):
                try:
                    result = self.run_trial(duration, None if bar.disable else tick)
                except CosimulationError as exc:
                    exc.results = self.results
                    raise
                if after_trial is not None:
                    after_trial(k, result)
                bar.update(1)
        except KeyboardInterrupt:
            self.results.metadata["interrupted"] = True
        finally:
            bar.close()
        return self.results

    def _progress_disabled(self, trials: int, duration: float) -> bool | None:
        """tqdm's disable: None shows the bar on a terminal only, for runs of over 1e5 steps."""
        if self.progress is not None:
            return not self.progress
        return None if trials * duration / self.step > 1e5 else True

    # ----------------------------------------------------------------- the hot loop
    def _compile_step(self):
        """Closures for one step, with every lookup done once."""
        w, jacobi = self.wiring, self.algorithm == "jacobi"
        seen = self._previous if jacobi else self._buffers  # what components read at t
        self._actions = []  # (name, action, ratio, links): the action runs at the steps k with k % ratio == 0
        for name in self.order:
            component = w.components[name]
            links = {port: self._link(name, port, seen) for port in component.inputs}
            if isinstance(component, Plant):
                action, ratio = self._plant_outputs(name, component, links, write=not jacobi), 1
            else:
                action, ratio = self._block_update(name, component, links, skip_first=jacobi), self._ratio[name]
            self._actions.append((name, action, ratio, links))
        actions = [(action, ratio) for _, action, ratio, _ in self._actions]
        # Gauss-Seidel: a feedthrough plant got its inputs at t when its outputs were read.
        feeds = [(name, plant, jacobi or not plant.feedthrough,
                  [(plant.input_ports[port], *self._link(name, port, self._buffers)) for port in plant.inputs])
                 for name, plant in self.plants.items()]
        snapshot = [(self._previous[end], buf) for end, buf in self._buffers.items()] if jacobi else []
        h = self.step

        floats = self._block_floats

        def evaluate(t, k):
            for action, ratio in actions:
                if not k % ratio:  # (checked here: a call that returns at once costs more)
                    action(t, k)
            if not math.isfinite(_sum(floats)):  # NaN or Inf in some block's output (or overflow)
                self._check_block_outputs(t)
            for previous, buf in snapshot:
                previous[:] = buf

        plants = list(self.plants.values())
        self._step_batch = None
        if batchable(plants):
            batch = PlantBatch(plants, [write for _, _, write, _ in feeds])
            copies = [link for _, _, write, links in feeds if write for link in links]
            self._step_batch, self._step_copies = batch, copies
            return evaluate, _batched_step(batch, copies, h, lambda i, exc, t: _plant_error(feeds[i][0], exc, t))

        def step_plants(t):
            for name, plant, write, links in feeds:
                try:
                    _step_plant(plant, write, links, t, h)
                except PlantError as exc:
                    raise _plant_error(name, exc, t) from None

        return evaluate, step_plants

    def _link(self, name: str, port: str, buffers) -> tuple[np.ndarray, tuple[float, float] | None]:
        """Where input ``name.port`` reads from, and the connection's (factor, offset) if any."""
        end = _End(name, port)
        return buffers[self.wiring.sources[end]], self.wiring.transforms.get(end)

    def _plant_outputs(self, name, plant: Plant, links, write: bool):
        feed = [(plant.input_ports[p], src, scale) for p, (src, scale) in links.items()]
        write = write and plant.feedthrough
        batch = PlantBatch([plant], [False]) if batchable([plant]) else None

        def action(t, k):
            try:
                if write:
                    self._check_block_outputs(t)  # (a NaN must not reach the FMU)
                    for dst, src, scale in feed:
                        _carry(dst, src, scale)
                if batch is not None:
                    batch.read(t, write)
                else:
                    if write:
                        plant.write_inputs(t)
                    plant.read_outputs(t)
            except PlantError as exc:
                raise CosimulationError(str(exc), name, exc.variable, t) from None

        return action

    def _block_update(self, name, block: Block, links, skip_first: bool):
        inputs, scaled = {}, []  # a scaled connection gives the block its own buffer
        for port, (src, scale) in links.items():
            if scale is not None:
                scaled.append((np.empty(len(src)), src, scale))
                src = scaled[-1][0]
            inputs[port] = _read_only(src)
        outputs = [(port, buf, buf.dtype == np.float64)
                   for port, buf in ((p, self._buffers[_End(name, p)]) for p in block.outputs)]
        ndarray, float64 = np.ndarray, np.float64

        def action(t, k):  # at the block's samples
            if skip_first and k == 0:
                return
            for dst, src, scale in scaled:
                _carry(dst, src, scale)
            try:
                values = block.update(t, inputs)
            except Exception as exc:
                _reraise_interrupt(exc)
                self._check_block_outputs(t)  # a NaN upstream is the cause to name
                hint = " (block inputs are read-only: copy one to change it)" \
                    if "read-only" in str(exc) else ""
                raise CosimulationError(f"block {name!r} raised {type(exc).__name__} at t = {t:.9g}: "
                                        f"{exc}{hint}", name, "", t) from exc
            try:
                for port, buf, fast in outputs:
                    value = values[port]
                    if fast and type(value) is ndarray and value.dtype == float64 and value.shape == buf.shape:
                        buf[:] = value  # the usual case, cheaply (finite: checked once a step)
                    else:
                        _store(buf, value, name, port, t)
            except (KeyError, TypeError, IndexError):
                _check_returned(values, [port for port, *_ in outputs], name, t)
                raise

        return action

    def _check_block_outputs(self, t: float) -> None:
        """CosimulationError naming the first block output (in evaluation order) that is not
        finite, if any."""
        if not math.isfinite(_sum(self._block_floats)):
            for name, port, buf in self._float_outputs:
                _check_finite(buf, name, port, t)


def _check_returned(values, outputs, name: str, t: float) -> None:
    """A block's update must return a mapping with a value for every output."""
    if type(values) is not dict and not isinstance(values, Mapping):
        raise CosimulationError(f"block {name!r}: update returned {type(values).__name__}, "
                                f"not a mapping of its outputs, at t = {t:.9g}", name, "", t)
    for port in outputs:
        if port not in values:
            raise CosimulationError(f"block {name!r} returned no value for output {port!r} "
                                    f"at t = {t:.9g}", name, port, t)


def _float_ports(order: list[str], blocks: dict) -> list[tuple[str, str, int]]:
    """(block, port, size) of every float64 block output, in evaluation order."""
    return [(name, port, size) for name in order if name in blocks
            for port, size in blocks[name].outputs.items() if _is_float64(blocks[name].output_types[port])]


def _is_float64(port_type: str) -> bool:
    return kind_of(port_type) == "float" and dtype_of(canonical_type(port_type)) == np.float64


def _step_plant(plant: Plant, write: bool, links, t: float, h: float) -> None:
    """Hand a plant its inputs (``write``: unless it has them already) and step it to t + h."""
    if write:
        for dst, src, scale in links:
            if scale is None:  # (inline: the hot loop)
                dst[:] = src
            else:
                _carry(dst, src, scale)
        plant.write_inputs(t)
    plant.do_step(t, h)


def _batched_step(batch: PlantBatch, copies, h: float, error: Callable[[int, PlantError, float], Exception]):
    """``step_plants`` (of a master or a lockstep): the connections ``copies`` (destination,
    source, scale) carried to the plants' inputs, then every plant of ``batch`` set and stepped
    in one call; when plant i fails, ``error(i, exc, t)`` is raised."""

    def step_plants(t):
        for dst, src, scale in copies:
            if scale is None:  # (inline: the hot loop)
                dst[:] = src
            else:
                _carry(dst, src, scale)
        try:
            batch.step(t, h)
        except PlantError as exc:
            raise error(batch.failed, exc, t) from None

    return step_plants


def _plant_error(name: str, exc: PlantError, t: float) -> Exception:
    """What a master raises for plant ``name``'s error: a request to terminate as it is (the
    trial ends early), any other as a CosimulationError."""
    return exc if isinstance(exc, PlantTerminated) else CosimulationError(str(exc), name, exc.variable, t)


def _reraise_interrupt(exc: Exception) -> None:
    """Raise the Ctrl-C (or SIGTERM, cosim.interrupt) behind ``exc``, if there is one: when
    it arrives while a block calls a numba-compiled function, Python's signal handler runs
    inside numba's call machinery and it surfaces as a SystemError whose context it is."""
    cause = exc
    while cause is not None:
        if isinstance(cause, KeyboardInterrupt):
            raise cause.with_traceback(None) from None
        cause = cause.__cause__ or cause.__context__


def _carry(destination: np.ndarray, source: np.ndarray, scale: tuple[float, float] | None) -> None:
    """Pass a connection's values on: as they are, or ``factor * source + offset``."""
    if scale is None:
        destination[:] = source
    else:
        np.multiply(source, scale[0], out=destination)
        destination += scale[1]


def _read_only(buffer: np.ndarray) -> np.ndarray:
    """A view that follows ``buffer`` but cannot write to it: a block cannot change what
    other components and the recorder see."""
    view = buffer.view()
    view.flags.writeable = False
    return view


def _store(buffer: np.ndarray, value, name: str, port: str, t: float) -> None:
    """Copy a block's output into its buffer: exactly its size (no broadcasting), finite
    (floats), of the port's type (an int or bool port takes integers only, within range)."""
    if (type(value) is np.ndarray and value.dtype == buffer.dtype == np.float64
            and value.shape == buffer.shape):  # the usual case, checked cheaply
        buffer[:] = value
        if math.isfinite(_sum(buffer)):  # NaN or Inf make the sum non-finite
            return
    try:
        array = np.asarray(value, dtype=buffer.dtype if buffer.dtype.kind in "fO" else None)
        if buffer.dtype.kind in "iub":
            if array.dtype.kind not in "iub":
                raise TypeError(f"a {buffer.dtype} port takes integers, not {array.dtype}")
            if buffer.dtype.kind in "iu" and array.size and (
                    array.min() < np.iinfo(buffer.dtype).min or array.max() > np.iinfo(buffer.dtype).max):
                raise OverflowError(f"out of the {buffer.dtype} range")
    except (TypeError, ValueError, OverflowError) as exc:
        array, reason = None, f" ({exc})"
    else:
        reason = ""
    if array is None or array.ndim > 1 or array.size != buffer.size:
        got = f"shape {array.shape}" if array is not None else type(value).__name__
        raise CosimulationError(f"block {name!r}: output {port!r} at t = {t:.9g} must be "
                                f"{buffer.size} value(s) of its type ({buffer.dtype}), got {got}: "
                                f"{value!r:.80}{reason}", name, port, t)
    buffer[:] = array
    if buffer.dtype.kind == "f":
        _check_finite(buffer, name, port, t)


def _check_finite(buffer: np.ndarray, name: str, port: str, t: float) -> None:
    """CosimulationError naming the first element of a block output that is NaN or Inf."""
    bad = np.flatnonzero(~np.isfinite(buffer))
    if len(bad):
        i = int(bad[0])
        raise CosimulationError(f"block {name!r}: output {port}[{i + 1}] is {buffer[i]} "
                                f"at t = {t:.9g}", name, f"{port}[{i + 1}]", t)
