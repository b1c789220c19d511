"""A plant written in Python and packaged by pythonfmu (another exporter than ours).

Five decoupled joints, each an inertia J with viscous damping c driven by a torque held over
the step: J w' = tau - c w, q' = w, integrated exactly. Its variables are named unlike
ours (torque_i, angle_i, rate_i), so that only a port map connects it to a study wiring.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

N = 5


class DecoupledArm(Fmi2Slave):
    author = "rehab-cosim tests"
    description = "Five decoupled damped inertias"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.inertia = 0.05
        self.damping = 0.5
        self.nan_after = 1e30
        self.register_variable(Real("inertia", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("damping", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("nan_after", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.time = 0.0
        for i in range(1, N + 1):
            for name, causality in ((f"torque_{i}", Fmi2Causality.input),
                                    (f"angle_{i}", Fmi2Causality.output),
                                    (f"rate_{i}", Fmi2Causality.output)):
                setattr(self, name, 0.0)
                self.register_variable(Real(name, causality=causality))

    def do_step(self, current_time, step_size):
        J, c, h = self.inertia, self.damping, step_size
        decay = math.exp(-c * h / J)
        for i in range(1, N + 1):
            tau, w = getattr(self, f"torque_{i}"), getattr(self, f"rate_{i}")
            w_inf = tau / c
            angle = getattr(self, f"angle_{i}") + w_inf * h + (w - w_inf) * J / c * (1 - decay)
            setattr(self, f"angle_{i}", angle)
            setattr(self, f"rate_{i}", w_inf + (w - w_inf) * decay)
        self.time = current_time + step_size
        if self.time > self.nan_after:
            self.angle_3 = float("nan")
        return True
