"""A plant written in Python and packaged by pythonfmu, with no port map beside it.

A position-controlled joint: its angle follows the command through a first-order lag,
T q' = K v - q (exact over a step with the command held), and its speed is q'. Used by
tests/test_studies_doc.py for docs/studies.md's ILC example.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class ActuatedJoint(Fmi2Slave):
    author = "rehab-cosim tests"
    description = "A joint whose angle follows its command through a first-order lag"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.K, self.T = 0.8, 0.1
        self.command, self.speed, self.angle = 0.0, 0.0, 0.0
        self.register_variable(Real("command", causality=Fmi2Causality.input, start=0.0))
        self.register_variable(Real("angle", causality=Fmi2Causality.output))
        self.register_variable(Real("speed", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        target = self.K * self.command
        self.angle = target + (self.angle - target) * math.exp(-step_size / self.T)
        self.speed = (target - self.angle) / self.T
        return True
