"""Several independent co-simulations stepped together: one trial of each, in lockstep.

A study often runs the same closed loop in several configurations (two learning laws, two
initial states, a sweep of gains). :class:`Lockstep` takes one :class:`~cosim.master.Master`
per configuration, all of one shape (the same components under the same names, connected
the same way, one step) and runs their trials side by side: at each communication point
every plant of every instance is stepped as it would be alone, and each block place is
updated once for all instances when its blocks offer a batched version
(:meth:`cosim.blocks.Block.batched`): inputs and outputs are then arrays of shape
(instances, size), and a numpy operation costs about the same for all as for one. Blocks
without a batched version are updated one instance after the other. What is computed is
what each master computes alone (the same operations on the same numbers, element by
element; tests compare to the last bit).

The Gauss-Seidel algorithm of :class:`~cosim.master.Master` (Jacobi is not offered here);
a plant asking to terminate early is an error (a lockstep trial is whole for every instance).

Example
-------
>>> masters = [Master(wiring_for(gain), step=1e-3, record=["arm.q"]) for gain in gains]  # doctest: +SKIP
>>> lockstep = Lockstep(masters)
>>> results = lockstep.run_trial(20.0)        # one TrialResult per master, in order
"""

from __future__ import annotations

import math
import time as clock
from typing import Callable

import numpy as np

from .blocks import BatchedBlock
from .fmi_batch import PlantBatch, batchable
from .master import (CosimulationError, Master, WiringError, _carry, trial_steps, _check_finite, _check_returned, _End,
                     _batched_step, _float_ports, _read_only, _reraise_interrupt, _step_plant, _store, _sum)
from .plant import PlantError, PlantTerminated
from .port_types import canonical_type, empty
from .results import TrialResult

__all__ = ["Lockstep"]


class Lockstep:
    """Trials of several masters of one shape, stepped together (module docstring)."""

    def __init__(self, masters: list[Master]):
        if not masters:
            raise WiringError("a lockstep run needs at least one master")
        self.masters = list(masters)
        first = masters[0]
        for i, m in enumerate(masters[1:], 1):
            if m.algorithm != "gauss-seidel" or first.algorithm != "gauss-seidel":
                raise WiringError("a lockstep run steps Gauss-Seidel masters only")
            if m.step != first.step or m.start_time != first.start_time:
                raise WiringError(f"master {i} has step {m.step} from {m.start_time}; master 0 "
                                  f"has {first.step} from {first.start_time}: lockstep needs one")
            if m.order != first.order or m.wiring.sources != first.wiring.sources:
                raise WiringError(f"master {i}'s wiring differs from master 0's (components, order "
                                  "or connections): lockstep needs one shape")
            if [spec for spec, _ in m.record] != [spec for spec, _ in first.record]:
                raise WiringError(f"master {i} records other signals than master 0")
            for name in first.order:
                a, b = first.wiring.components[name], m.wiring.components[name]
                if (a.inputs, a.outputs) != (b.inputs, b.outputs) or first._ratio.get(name) != m._ratio.get(name):
                    raise WiringError(f"component {name!r} of master {i} has other ports or "
                                      "another sample time than in master 0")
        components = [id(c) for m in masters for c in m.wiring.components.values()]
        if len(set(components)) != len(components):
            raise WiringError("the masters share a plant or block: each instance needs its own "
                              "(a plant is one FMU instance; a block keeps its own state)")
        self.batches: dict[str, BatchedBlock] = {}
        for name in first.blocks:
            blocks = [m.blocks[name] for m in masters]
            batch = blocks[0].batched(blocks) if len(blocks) > 1 else None
            if batch is not None:
                self.batches[name] = batch
        self._opened = False

    @property
    def batched(self) -> list[str]:
        """The block places updated once for all instances."""
        return list(self.batches)

    # ----------------------------------------------------------------------- set-up
    def _open(self) -> None:
        """Open every master's plants; lay out the block outputs: a batched place's port is
        one (instances, size) array whose rows each instance reads, and every float block
        output is a view into one array, checked finite once a step."""
        first, n = self.masters[0], len(self.masters)
        for m in self.masters:
            for plant in m.plants.values():
                plant.start_time = m.start_time
                plant.open()
        layout = _float_ports(first.order, first.blocks)
        self._floats = np.zeros(n * sum(size for *_, size in layout))
        self._float_views, self._batch_outputs, at = [], {}, 0
        buffers = [{} for _ in self.masters]
        for name, port, size in layout:
            stacked = self._floats[at:at + n * size].reshape(n, size)
            at += n * size
            self._float_views.append((name, port, stacked))
            self._batch_outputs[_End(name, port)] = stacked
        for name in self.batches:  # a batched place's other outputs: stacked of their own type
            block = first.blocks[name]
            for port, size in block.outputs.items():
                if _End(name, port) not in self._batch_outputs:
                    self._batch_outputs[_End(name, port)] = np.stack(
                        [empty(size, canonical_type(block.output_types[port]))] * n)
        for end, stacked in self._batch_outputs.items():
            for i in range(n):
                buffers[i][end] = stacked[i]
        for i, m in enumerate(self.masters):
            for name, c in m.wiring.components.items():
                for port, size in c.outputs.items():
                    if _End(name, port) not in buffers[i]:
                        buffers[i][_End(name, port)] = (
                            c.output_ports[port] if name in m.plants
                            else empty(size, canonical_type(c.output_types[port])))
        self._buffers = buffers
        self._opened = True

    def close(self) -> None:
        for m in self.masters:
            m.close()
        self._opened = False

    # ------------------------------------------------------------------------ trials
    def run_trial(self, duration: float, progress: Callable[[float], None] | None = None) -> list[TrialResult]:
        """Reset every instance, run one trial of ``duration`` of each together, return their
        results (in the masters' order). ``progress(t)`` as for :meth:`Master.run_trial`."""
        first = self.masters[0]
        h, t0 = first.step, first.start_time
        steps = trial_steps(duration, h)
        if not self._opened:
            self._open()
        wall = clock.perf_counter()
        for i, m in enumerate(self.masters):
            for plant in m.plants.values():
                plant.reset(duration)
            for name, block in m.blocks.items():
                block.reset()
                for port, value in block.initial_outputs().items():
                    _store(self._buffers[i][_End(name, port)], value, name, port, t0)
        for batch in self.batches.values():
            batch.begin()
        times = t0 + h * np.arange(steps + 1)
        at = times.tolist()
        records = [{spec: np.empty((steps + 1, len(self._buffers[i][end])), self._buffers[i][end].dtype)
                    for spec, end in m.record} for i, m in enumerate(self.masters)]
        pairs = [(records[i][spec], self._buffers[i][end])
                 for i, m in enumerate(self.masters) for spec, end in m.record]
        actions, step_plants = self._compile()
        every = max(1, steps // 50)
        try:
            for k in range(steps + 1):
                t = at[k]
                for action in actions:
                    action(t, k)
                if not math.isfinite(_sum(self._floats)):
                    self._check_outputs(t)
                for rec, buf in pairs:
                    rec[k] = buf
                if k < steps:
                    step_plants(t)
                    if progress is not None and k % every == 0:
                        progress(t - t0)
        finally:
            for batch in self.batches.values():
                batch.end()
        meta = {"duration": float(duration), "step": h, "steps": steps, "lockstep": len(self.masters),
                "wall_time_s": clock.perf_counter() - wall}
        results = []
        for i, m in enumerate(self.masters):
            result = TrialResult(times, records[i], {"trial": m._trials_run, **meta})
            for block in m.blocks.values():
                block.end_trial(m._trials_run)
            m._trials_run += 1
            if m.keep_trials:
                m.results.trials.append(result)
            results.append(result)
        return results

    # ----------------------------------------------------------------- the hot loop
    def _compile(self):
        """The actions of one step's evaluation (in order) and the plants' step."""
        first = self.masters[0]
        self._plant_stacks = self._stacks_of_plant_outputs()
        actions = []
        for name in first.order:
            if name in first.plants:
                actions.append(self._plants_outputs(name))
            elif name in self.batches:
                actions.append(self._batch_update(name))
            else:
                actions += [self._block_update(i, name) for i in range(len(self.masters))]
        feeds = [(i, name, plant, not plant.feedthrough, self._links(i, name, plant.input_ports))
                 for i, m in enumerate(self.masters) for name, plant in m.plants.items()]
        h = first.step

        plants = [plant for _, _, plant, _, _ in feeds]
        if batchable(plants):
            batch = PlantBatch(plants, [write for *_, write, _ in feeds])
            copies = [link for *_, write, links in feeds if write for link in links]
            return actions, _batched_step(batch, copies, h,
                                          lambda i, exc, t: self._plant_error(*feeds[i][:2], exc, t))

        def step_plants(t):
            for i, name, plant, write, links in feeds:
                try:
                    _step_plant(plant, write, links, t, h)
                except PlantError as exc:
                    raise self._plant_error(i, name, exc, t) from None

        return actions, step_plants

    def _plant_error(self, i: int, name: str, exc: PlantError, t: float):
        message = str(exc)
        if isinstance(exc, PlantTerminated):
            message += "; a lockstep trial is whole for every instance (run this one alone with its Master)"
        return self._error(i, name, message, exc.variable, t)

    def _links(self, i: int, name: str, destinations: dict[str, np.ndarray]):
        """(destination, source buffer, scale) for each input port of instance ``i``'s ``name``."""
        w = self.masters[i].wiring
        return [(dst, self._buffers[i][w.sources[_End(name, port)]], w.transforms.get(_End(name, port)))
                for port, dst in destinations.items()]

    def _stacks_of_plant_outputs(self) -> dict:
        """A plant output that batched places read unscaled is stacked (instances, size) once
        a step, when the plants' outputs are read, for all of them."""
        first, stacks = self.masters[0], {}
        for name in self.batches:
            for port in first.blocks[name].inputs:
                end = _End(name, port)
                source = first.wiring.sources[end]
                if source.component in first.plants and not any(m.wiring.transforms.get(end) for m in self.masters):
                    stacks.setdefault(source, np.empty((len(self.masters), len(self._buffers[0][source]))))
        return stacks

    def _plants_outputs(self, name: str):
        plants = [(i, m.plants[name], self._links(i, name, m.plants[name].input_ports))
                  for i, m in enumerate(self.masters)]
        write = plants[0][1].feedthrough
        stacks = [list(zip(stacked, (self._buffers[i][end] for i in range(len(self.masters)))))
                  for end, stacked in self._plant_stacks.items() if end.component == name]
        members = [plant for _, plant, _ in plants]
        batch = PlantBatch(members, [False] * len(members)) if batchable(members) else None

        def action(t, k):
            if write:
                self._check_outputs(t)  # (a NaN must not reach an FMU)
                for _, _, links in plants:
                    for dst, src, scale in links:
                        _carry(dst, src, scale)
            i = None
            try:
                if batch is not None:
                    batch.read(t, write)
                else:
                    for i, plant, _ in plants:
                        if write:
                            plant.write_inputs(t)
                        plant.read_outputs(t)
            except PlantError as exc:
                raise self._plant_error(i if batch is None else batch.failed, name, exc, t) from None
            for rows in stacks:
                for row, values in rows:
                    row[:] = values

        return action

    def _batch_update(self, name: str):
        """One update for all instances: inputs stacked (a batched source's array as it is,
        others gathered row by row), outputs written to the place's arrays."""
        first, batch = self.masters[0], self.batches[name]
        ratio = first._ratio[name]
        inputs, gathers = {}, []
        for port, size in first.blocks[name].inputs.items():
            source = first.wiring.sources[_End(name, port)]
            scaled = any(m.wiring.transforms.get(_End(name, port)) for m in self.masters)
            if source in self._batch_outputs and not scaled:
                stacked = self._batch_outputs[source]
            elif source in self._plant_stacks and not scaled:
                stacked = self._plant_stacks[source]
            else:
                stacked = np.empty((len(self.masters), size))
                for i in range(len(self.masters)):
                    ((_, src, scale),) = self._links(i, name, {port: None})
                    gathers.append((stacked[i], src, scale))
            inputs[port] = _read_only(stacked)
        outputs = [(port, self._batch_outputs[_End(name, port)]) for port in first.blocks[name].outputs]

        def action(t, k):
            if k % ratio:
                return
            for dst, src, scale in gathers:
                if scale is None:
                    dst[:] = src
                else:
                    _carry(dst, src, scale)
            try:
                values = batch.update(t, inputs)
                for port, array in outputs:
                    value = values[port]
                    if getattr(value, "shape", None) != array.shape:
                        raise ValueError(f"output {port!r} has shape {getattr(value, 'shape', None)}, "
                                         f"not {array.shape} (instances, size)")
                    array[:] = value
            except Exception as exc:
                _reraise_interrupt(exc)
                self._check_outputs(t)  # a NaN upstream is the cause to name
                raise self._error(None, name, f"batched block {name!r} raised {type(exc).__name__} at "
                                              f"t = {t:.9g}: {exc}", "", t) from exc

        return action

    def _block_update(self, i: int, name: str):
        """Instance ``i``'s block at ``name``, updated alone (as the master does)."""
        m = self.masters[i]
        block, ratio = m.blocks[name], m._ratio[name]
        links = self._links(i, name, {port: None for port in block.inputs})
        inputs, copies = {}, []
        for port, (_, src, scale) in zip(block.inputs, links):
            if scale is not None:
                copies.append((np.empty(len(src)), src, scale))
                src = copies[-1][0]
            inputs[port] = _read_only(src)
        outputs = [(port, self._buffers[i][_End(name, port)]) for port in block.outputs]

        def action(t, k):
            if k % ratio:
                return
            for dst, src, scale in copies:
                _carry(dst, src, scale)
            try:
                values = block.update(t, inputs)
            except Exception as exc:
                _reraise_interrupt(exc)
                self._check_outputs(t)
                raise self._error(i, name, f"block {name!r} raised {type(exc).__name__} at t = {t:.9g}: {exc}",
                                  "", t) from exc
            try:
                try:
                    for port, buf in outputs:
                        _store(buf, values[port], name, port, t)
                except (KeyError, TypeError, IndexError):
                    _check_returned(values, [port for port, _ in outputs], name, t)
                    raise
            except CosimulationError as exc:
                raise self._error(i, name, str(exc), exc.variable, t) from None

        return action

    def _check_outputs(self, t: float) -> None:
        """The first non-finite block output (in evaluation order, then instance), named."""
        if math.isfinite(_sum(self._floats)):
            return
        for name, port, stacked in self._float_views:
            for i, row in enumerate(stacked):
                try:
                    _check_finite(row, name, port, t)
                except CosimulationError as exc:
                    raise self._error(i, name, str(exc), exc.variable, t) from None

    def _error(self, instance: int | None, component: str, message: str, variable: str, t: float):
        where = "all instances" if instance is None else f"instance {instance}"
        error = CosimulationError(f"lockstep, {where}: {message}", component, variable, t)
        error.instance = instance
        return error
