"""Every shipped block's compiled kernel against its own ``update``, sample by sample as the
native loop calls it: 2.6 s at 1 ms (from t = 2.001 s on, int(t / h) and round(t / h) of
the master's times differ), random inputs, and every hand-back to Python (the velocity
estimator's first sample, the supervisor's limit-switch trips) done as the master does it:
``update`` for that sample, then the kernel fetched again."""

import copy

import numpy as np
import pytest

from controllers.ilc import NILC, PIDILC
from controllers.safety import SafetySupervisor
from controllers.velocity import VelocityEstimator
from cosim.blocks import Constant, PDController, Sum, Table
from test_native_loop import kernel_update

H = 1e-3
STEPS = 2600
TIMES = (H * np.arange(STEPS)).tolist()  # as the master computes them
N = 3


def _ilc(kind):
    law = (NILC if kind == "nilc" else PIDILC)([40.0, 30.0, 20.0], [5.0, 4.0, 3.0], [2.0, 1.5, 1.0],
                                               H, STEPS * H)
    law.feedforward[:] = np.random.default_rng(3).normal(0, 1, law.feedforward.shape)  # as learnt
    return law


BLOCKS = {
    "pd": lambda: PDController([3.0, 2.0, 1.0], [0.3, 0.2, 0.1], H, N),
    "sum": lambda: Sum(N, H, signs=(1.0, -1.0)),
    "table": lambda: Table(np.sort(np.random.default_rng(4).uniform(0, 3, 40)),
                           np.random.default_rng(5).normal(0, 1, (40, N)), H),
    "table-linear": lambda: Table(np.linspace(0, 3, 40), np.random.default_rng(5).normal(0, 1, (40, N)), H,
                                  interpolation="linear"),
    "constant": lambda: Constant([1.0, -2.0, 0.5], H),
    "pid-ilc": lambda: _ilc("pid"),
    "nilc": lambda: _ilc("nilc"),
    "supervisor": lambda: SafetySupervisor([-1.0] * N, [1.0] * N, 5.0, H),
    "velocity": lambda: VelocityEstimator(N, H, 30.0),
}


def _inputs(block, k, rng):
    """Random inputs; the supervisor's angles wander out of [-1, 1] now and then (trips)."""
    out = {name: rng.normal(0, 1, size) for name, size in block.inputs.items()}
    if isinstance(block, SafetySupervisor):
        out["q"] = 1.05 * np.sin(0.004 * k + np.arange(N)) + rng.normal(0, 0.01, N)
    return out


@pytest.mark.parametrize("name", list(BLOCKS))
def test_every_kernel_is_its_update_sample_by_sample(name):
    ours = BLOCKS[name]()
    twin = copy.deepcopy(ours)
    ours.reset()
    twin.reset()
    rng = np.random.default_rng(6)
    handed_back = 0
    for k, t in enumerate(TIMES):
        inputs = _inputs(ours, k, rng)
        status, outputs = kernel_update(ours, t, inputs, k)
        if status == 1:  # the master runs update for this sample, then fetches the kernel again
            handed_back += 1
            outputs = ours.update(t, inputs)
        expected = twin.update(t, inputs)
        for port, value in expected.items():
            assert np.array_equal(np.asarray(outputs[port], float), np.asarray(value, float)), (name, port, k, t)
    if name == "velocity":
        assert handed_back == 1  # its first sample only
    if name == "supervisor":
        assert handed_back > 10 and ours.events == twin.events and len(ours.events) > 5
