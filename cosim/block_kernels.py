"""Compiled kernels (cosim.kernels) of the blocks in cosim.blocks: what each ``update``
computes, in the same order. (A module of its own: importing cosim.blocks imports no numba.)"""

from __future__ import annotations

from .kernels import Kernel, compiled_kernel, port

__all__ = ["Kernel", "PD", "CONSTANT", "SUM", "TABLE"]


def _pd(t, k, ports, sizes):
    """PDController: ports r, r_dot, y, y_dot, u; kp, kd."""
    r, r_dot, y, y_dot, u = (
        port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2),
        port(ports, sizes, 3), port(ports, sizes, 4))
    kp, kd = port(ports, sizes, 5), port(ports, sizes, 6)
    for i in range(u.size):
        u[i] = kp[i] * (r[i] - y[i]) + kd[i] * (r_dot[i] - y_dot[i])
    return 0


def _constant(t, k, ports, sizes):
    """Constant: port y; the value."""
    y, value = port(ports, sizes, 0), port(ports, sizes, 1)
    y[:] = value
    return 0


def _sum(t, k, ports, sizes):
    """Sum: ports a, b, y; the signs."""
    a, b, y, signs = (
        port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2),
        port(ports, sizes, 3))
    s0, s1 = signs[0], signs[1]
    for i in range(y.size):
        if s0 == 1.0 and s1 == 1.0:
            y[i] = a[i] + b[i]
        elif s0 == 1.0 and s1 == -1.0:
            y[i] = a[i] - b[i]
        else:
            y[i] = s0 * a[i] + s1 * b[i]
    return 0


def _table(t, k, ports, sizes):
    """Table (float values): port y; times, values (rows flattened), state (row, linear)."""
    y, times, values, state = (
        port(ports, sizes, 0), port(ports, sizes, 1), port(ports, sizes, 2),
        port(ports, sizes, 3))
    row, last, n = int(state[0]), times.size - 1, y.size
    t_eps = t + 1e-12 * max(1.0, abs(t))
    if times[row] > t_eps:  # time went back (a new trial): search from the start
        row = 0
    while row < last and times[row + 1] <= t_eps:
        row += 1
    state[0] = row
    if state[1] == 0.0 or row + 1 >= times.size or t <= times[row]:
        y[:] = values[row * n:(row + 1) * n]
    else:
        w = (t - times[row]) / (times[row + 1] - times[row])
        for i in range(n):
            y[i] = (1 - w) * values[row * n + i] + w * values[(row + 1) * n + i]
    return 0


PD, CONSTANT, SUM, TABLE = (compiled_kernel(f) for f in (_pd, _constant, _sum, _table))
