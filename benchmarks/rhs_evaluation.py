"""Cost of the compiled Exoskeleton5DOF right-hand side, measured side by side.

Prints the time of one evaluation of the compiled CasADi ``f(t, x, u, p)`` and of the
independent numpy derivation used by the tests (world-frame Newton-Euler + Jacobian mass
matrix), and their ratio, all in one run. Also times load + causalize.

    python benchmarks/rhs_evaluation.py
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from serial_chain_reference import Chain  # noqa: E402

from cosim.causalize import causalize  # noqa: E402
from cosim.modelica import library_path, load  # noqa: E402


def best_of(fn, repeat=5, number=200):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - start) / number)
    return min(times)


def main():
    start = time.perf_counter()
    dae = load(library_path(), "Exoskeleton5DOF")
    loaded = time.perf_counter()
    ode = causalize(dae)
    compiled = time.perf_counter()
    chain = Chain.from_dae(dae)
    p = ode.parameters()
    rng = np.random.default_rng(0)
    q, qd, u = rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 10)
    x = np.r_[q, qd]
    casadi_s = best_of(lambda: ode.f(0.0, x, u, p))
    numpy_s = best_of(lambda: chain.forward_dynamics(q, qd, u[:5], u[5:]))
    print(f"load (pymoca)           {loaded - start:8.3f} s")
    print(f"causalize               {compiled - loaded:8.3f} s")
    print(f"f, compiled CasADi SX   {casadi_s * 1e6:8.1f} us per call ({ode.f.n_instructions()} instructions)")
    print(f"f, numpy reference      {numpy_s * 1e6:8.1f} us per call")
    print(f"ratio numpy / CasADi    {numpy_s / casadi_s:8.1f}")


if __name__ == "__main__":
    main()
