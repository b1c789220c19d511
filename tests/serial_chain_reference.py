"""An independent derivation of a DH serial chain's dynamics, for checking the compiler.

Written apart from cosim/models/RehabLib/SerialChain.mo and deliberately in another form: every
quantity in the base frame (homogeneous transforms, world-frame Newton-Euler with centre-of-
mass accelerations taken from the joint points) for the bias torques, and the Lagrangian
mass matrix from geometric Jacobians, M = sum m Jv'Jv + Jw' R I R' Jw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Chain:
    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    theta0: np.ndarray
    m: np.ndarray
    rc: np.ndarray  # (n, 3), centre of mass of link i in frame i
    inertia: np.ndarray  # (n, 3, 3), about the centre of mass, frame i
    b: np.ndarray
    g: np.ndarray  # gravitational acceleration in the base frame
    j_drive: np.ndarray  # reflected drive inertia, added to the mass matrix diagonal

    @classmethod
    def from_dae(cls, dae, overrides: dict[str, float] | None = None) -> "Chain":
        """Read the chain's parameter values from a loaded model (values only)."""
        overrides = overrides or {}

        def value(name):
            return overrides[name] if name in overrides else dae.parameter(name).value

        n = dae.structural["n"]
        vec = lambda name: np.array([value(f"{name}[{i + 1}]") for i in range(n)])
        rc = np.array([[value(f"rc[{i + 1},{k + 1}]") for k in range(3)] for i in range(n)])
        inertia = np.zeros((n, 3, 3))
        for i in range(n):
            xx, yy, zz = (value(f"I{c}[{i + 1}]") for c in ("xx", "yy", "zz"))
            xy, xz, yz = (value(f"I{c}[{i + 1}]") for c in ("xy", "xz", "yz"))
            inertia[i] = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
        g = np.array([value(f"g[{k + 1}]") for k in range(3)])
        return cls(vec("dh_a"), vec("dh_d"), vec("dh_alpha"), vec("dh_theta0"), vec("m"),
                   rc, inertia, vec("b"), g, vec("J_drive"))

    @property
    def n(self) -> int:
        return len(self.a)

    def transforms(self, q) -> list[np.ndarray]:
        """T_0i for i = 0..n."""
        out = [np.eye(4)]
        for i in range(self.n):
            th = q[i] + self.theta0[i]
            ct, st = np.cos(th), np.sin(th)
            ca, sa = np.cos(self.alpha[i]), np.sin(self.alpha[i])
            A = np.array([[ct, -st * ca, st * sa, self.a[i] * ct],
                          [st, ct * ca, -ct * sa, self.a[i] * st],
                          [0.0, sa, ca, self.d[i]],
                          [0.0, 0.0, 0.0, 1.0]])
            out.append(out[-1] @ A)
        return out

    def com_positions(self, q) -> np.ndarray:
        T = self.transforms(q)
        return np.array([T[i + 1][:3, :3] @ self.rc[i] + T[i + 1][:3, 3] for i in range(self.n)])

    def bias_torques(self, q, qd, qdd=None) -> np.ndarray:
        """World-frame Newton-Euler: M qdd + C qd + G (joint friction excluded)."""
        n = self.n
        qdd = np.zeros(n) if qdd is None else qdd
        T = self.transforms(q)
        z = [T[i][:3, 2] for i in range(n + 1)]
        o = [T[i][:3, 3] for i in range(n + 1)]
        com = self.com_positions(q)
        w = np.zeros(3)
        dw = np.zeros(3)
        a_prev = -self.g  # acceleration of the joint point o_{i-1}, gravity folded in
        forces, moments = [], []
        for i in range(n):
            w_new = w + qd[i] * z[i]
            dw = dw + qdd[i] * z[i] + qd[i] * np.cross(w, z[i])
            w = w_new
            rc = com[i] - o[i]
            r = o[i + 1] - o[i]
            a_c = a_prev + np.cross(dw, rc) + np.cross(w, np.cross(w, rc))
            a_prev = a_prev + np.cross(dw, r) + np.cross(w, np.cross(w, r))
            R = T[i + 1][:3, :3]
            I_w = R @ self.inertia[i] @ R.T
            forces.append(self.m[i] * a_c)
            moments.append(I_w @ dw + np.cross(w, I_w @ w))
        tau = np.zeros(n)
        f_next = np.zeros(3)
        n_next = np.zeros(3)
        for i in reversed(range(n)):
            rc = com[i] - o[i]
            r = o[i + 1] - o[i]
            f_i = f_next + forces[i]
            n_i = n_next + np.cross(rc, forces[i]) + np.cross(r, f_next) + moments[i]
            tau[i] = z[i] @ n_i
            f_next, n_next = f_i, n_i
        return tau

    def mass_matrix(self, q) -> np.ndarray:
        """Lagrangian mass matrix from the geometric Jacobians of each centre of mass."""
        n = self.n
        T = self.transforms(q)
        com = self.com_positions(q)
        M = np.zeros((n, n))
        for i in range(n):
            Jv = np.zeros((3, n))
            Jw = np.zeros((3, n))
            for j in range(i + 1):
                zj, oj = T[j][:3, 2], T[j][:3, 3]
                Jv[:, j] = np.cross(zj, com[i] - oj)
                Jw[:, j] = zj
            R = T[i + 1][:3, :3]
            M += self.m[i] * Jv.T @ Jv + Jw.T @ (R @ self.inertia[i] @ R.T) @ Jw
        return M

    def forward_dynamics(self, q, qd, u, tau_ext) -> np.ndarray:
        h = self.bias_torques(q, qd)
        inertia = self.mass_matrix(q) + np.diag(self.j_drive)
        return np.linalg.solve(inertia, u + tau_ext - self.b * qd - h)

    def tool_jacobian(self, q, tool) -> tuple[np.ndarray, np.ndarray]:
        """Position of the point ``tool`` (frame n coordinates) and its linear Jacobian, base frame."""
        T = self.transforms(q)
        point = T[-1][:3, :3] @ tool + T[-1][:3, 3]
        J = np.column_stack([np.cross(T[j][:3, 2], point - T[j][:3, 3]) for j in range(self.n)])
        return point, J

    def energy(self, q, qd) -> tuple[float, float]:
        """Kinetic and potential energy (potential zero at the base origin)."""
        kinetic = 0.5 * qd @ (self.mass_matrix(q) + np.diag(self.j_drive)) @ qd
        potential = -float(np.sum(self.m * (self.com_positions(q) @ self.g)))
        return kinetic, potential


def input_vector(ode, **ports) -> np.ndarray:
    """The model's input vector with the named ports (u=..., tau_ext=..., a scalar f_res=...)
    set, others zero."""
    values = np.zeros(len(ode.input_names))
    index = {name: k for k, name in enumerate(ode.input_names)}
    for port, array in ports.items():
        for i, value in enumerate(np.atleast_1d(array)):
            values[index[port if port in index else f"{port}[{i + 1}]"]] = value
    return values


def worst_rhs_error(ode, chain: Chain, configurations, rng, rate=3.0, torque=10.0, external=5.0) -> float:
    """Largest relative difference between the compiled x' and the reference over random
    rates and torques at the given configurations."""
    n, p = chain.n, ode.parameters()
    worst = 0.0
    for q in configurations:
        qd, u = rng.uniform(-rate, rate, n), rng.uniform(-torque, torque, n)
        tau_ext = rng.uniform(-external, external, n)
        xdot = ode.rhs(0.0, np.r_[q, qd], input_vector(ode, u=u, tau_ext=tau_ext), p)
        expected = np.r_[qd, chain.forward_dynamics(q, qd, u, tau_ext)]
        worst = max(worst, np.max(np.abs(xdot - expected)) / np.max(np.abs(expected)))
    return worst
