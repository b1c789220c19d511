"""Integrating a Model Exchange FMU across communication steps, with SUNDIALS CVODE and events.

A Model Exchange FMU computes derivatives; the importer integrates. :class:`MEIntegrator`
does that for one plant between two communication points, the way FMPy's own ME simulation
does (CVODE BDF with a dense Newton solver, the FMU's state nominals as absolute tolerance
scale), plus what a co-simulation master needs:

- **time events** (``nextEventTime``) end an integration piece exactly at the event;
- **state events**: CVODE's root finding on the FMU's event indicators stops at the crossing;
- **step events**: ``completedIntegratorStep`` after every piece, when the FMU needs it;
- at each event: Event Mode, event iteration (``newDiscreteStates`` / ``updateDiscreteStates``
  until no more are needed), back to Continuous-Time Mode, CVODE re-initialised there;
- **inputs changed** at a communication point: the inputs are held over the step (zero-order
  hold), so their jump is a discontinuity of the right-hand side and CVODE is re-initialised
  there (BDF history from before the jump would be wrong); discrete inputs are set in
  Event Mode with an event iteration, as FMI requires.

A requested termination raises :class:`METerminated` with the time it was asked at.
:attr:`MEIntegrator.events` lists ``(time, kind)`` of the events handled since the trial
started (kind: "time", "state", "step" or "input").
"""

from __future__ import annotations

__all__ = ["MEIntegrator", "METerminated"]


MAX_STEPS = 100_000
"""CVODE's limit of internal steps within one communication step (FMPy's is 500 per output
interval; a communication step of a slow, stiff model can need more)."""


class METerminated(Exception):
    """The FMU set terminateSimulation; ``time`` is when."""

    def __init__(self, time: float):
        super().__init__(f"terminate requested at t = {time:.9g}")
        self.time = time


class _HeldInputs:
    """FMPy's solver re-applies inputs in its root function; the master's are held, already set."""

    @staticmethod
    def apply(*args, **kwargs):
        pass


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


class MEIntegrator:
    """CVODE and the event handling for one initialised Model Exchange FMU (fmpy FMU2Model or
    FMU3Model). Call :meth:`start` after ``exitInitializationMode``, then :meth:`advance`."""

    def __init__(self, fmu, model_description, tolerance: float | None = None):
        self.fmu, self.md = fmu, model_description
        self.version = int(model_description.fmiVersion[0])
        if tolerance is None:  # as FMPy: the FMU's default experiment, else 1e-5
            de = model_description.defaultExperiment
            tolerance = de.tolerance if de is not None and de.tolerance is not None else 1e-5
        self.tolerance = float(tolerance)
        self.max_step = float("inf")
        self.next_event: float | None = None
        self.events: list[tuple[float, str]] = []
        self.solver = None
        self._needs_step_report = bool(model_description.modelExchange.needsCompletedIntegratorStep)
        self._update = fmu.newDiscreteStates if self.version == 2 else fmu.updateDiscreteStates

    # ------------------------------------------------------------------ events
    def _iterate_events(self, t: float) -> None:
        """Event iteration at ``t`` (the FMU is in Event Mode or has just left initialisation)."""
        while True:
            needed, terminate, _, _, defined, next_time = self._update()
            if terminate:
                raise METerminated(t)
            if not needed:
                break
        self.next_event = float(next_time) if defined else None

    def event(self, t: float) -> None:
        """Handle an event at ``t`` from Continuous-Time Mode, and restart CVODE there."""
        self.fmu.enterEventMode()
        self.finish_event(t)

    def finish_event(self, t: float) -> None:
        """In Event Mode at ``t`` (e.g. discrete inputs just set): iterate, back to
        Continuous-Time Mode, restart CVODE."""
        self._iterate_events(t)
        self.fmu.enterContinuousTimeMode()
        self.restart(t)

    # ------------------------------------------------------------------ life cycle
    def start(self, t: float) -> None:
        """After ``exitInitializationMode``: the initial event iteration, Continuous-Time Mode,
        and a solver at ``t``."""
        self.events = []
        self._iterate_events(t)
        self.fmu.enterContinuousTimeMode()
        if self.solver is None:
            self._create_solver(t)
        else:
            self.restart(t)

    def _create_solver(self, t: float) -> None:
        from fmpy.sundials import CVodeSolver

        fmu = self.fmu
        self.solver = CVodeSolver(
            nx=self.md.numberOfContinuousStates, nz=self.md.numberOfEventIndicators,
            get_x=fmu.getContinuousStates, set_x=fmu.setContinuousStates,
            get_dx=fmu.getDerivatives if self.version == 2 else fmu.getContinuousStateDerivatives,
            get_z=fmu.getEventIndicators, get_nominals=fmu.getNominalsOfContinuousStates,
            set_time=fmu.setTime, input=_HeldInputs(), startTime=t,
            maxStep=self.max_step, relativeTolerance=self.tolerance, maxNumSteps=MAX_STEPS)

    def set_max_step(self, max_step: float) -> None:
        """Largest internal CVODE step (FMPy uses a fiftieth of the run: a step that long
        could otherwise jump over an event indicator crossing and back)."""
        from fmpy.sundials import CVodeSetMaxStep

        self.max_step = float(max_step)
        if self.solver is not None:
            CVodeSetMaxStep(self.solver.cvode_mem, self.max_step)

    def restart(self, t: float) -> None:
        """Re-initialise CVODE from the FMU's current states at ``t`` (after an event, an input
        jump or a restored FMU state)."""
        self.fmu.setTime(t)
        self.solver.reset(t)

    # ------------------------------------------------------------------ integration
    def advance(self, t: float, t_end: float) -> None:
        """Integrate from ``t`` to ``t_end``, handling every event on the way; the FMU is left
        at ``t_end`` in Continuous-Time Mode."""
        time = t
        while not _close(time, t_end) and time < t_end:
            target = t_end
            if self.next_event is not None and self.next_event < t_end and not _close(self.next_event, t_end):
                target = max(self.next_event, time)
            time_event = self.next_event is not None and _close(target, self.next_event)
            if _close(target, time):
                state_event = False  # a time event right here: no integration needed
            else:
                state_event, _, time = self.solver.step(time, target)
            if time_event and _close(time, target):
                time = target
            else:
                time_event = False
            self.fmu.setTime(time)
            step_event = False
            if self._needs_step_report:
                step_event, terminate = self.fmu.completedIntegratorStep()
                if terminate:
                    raise METerminated(time)
            if state_event or time_event or step_event:
                kind = "state" if state_event else "time" if time_event else "step"
                self.events.append((time, kind))
                self.event(time)
        self.fmu.setTime(t_end)

