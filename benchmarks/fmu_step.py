"""Cost of one doStep of the exoskeleton FMU at 1 ms, next to a plain C loop, in one run.

    python benchmarks/fmu_step.py [--steps 20000]

1. The Exoskeleton5DOF FMU (FMI 2.0) stepped by fmpy at 1 ms: RK4 with one sub-step, and
   Dormand-Prince 5(4) at tolerance 1e-6; inputs set before every step, as a master does.
   Joint friction 0.5 N.m.s/rad keeps the unactuated arm from chaotic spinning (without it,
   fixed-step RK4 at 1 ms goes unstable after about 11 s of free fall).
2. A plain C program that integrates the same generated CasADi function with RK4 at 1 ms
   (no FMI layer, no Python).
The ratio of 1 (RK4) to 2 is the cost of the FMI interface plus fmpy's Python calls.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from cosim.causalize import causalize
from cosim.export import build
from cosim.modelica import library_path, load

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from fmu_driver import Driver  # noqa: E402

C_LOOP = r"""
#include <stdio.h>
#include <time.h>
#include "model_casadi.h"
#include "model_config.h"

extern const double model_parameter_defaults[];

static double p[MODEL_NP + 1];

static void rhs(double t, const double* x, const double* u, double* dx, double* w, long long* iw) {
    const double* arg[MODEL_SZ_ARG] = {&t, x, u, p};
    double* res[MODEL_SZ_RES] = {dx};
    cg_f(arg, res, iw, w, 0);
}

int main(int argc, char** argv) {
    long steps = atol(argv[1]);
    double x[MODEL_NX] = {0}, xs[MODEL_NX], k1[MODEL_NX], k2[MODEL_NX], k3[MODEL_NX], k4[MODEL_NX];
    double u[MODEL_NU] = {0}, w[MODEL_SZ_W + 1], h = 1e-3, t = 0;
    long long iw[MODEL_SZ_IW + 1];
    struct timespec a, b;
    for (int i = 0; i < MODEL_NP; ++i) p[i] = model_parameter_defaults[i];
    for (int i = 0; i < 5; ++i) p[FRICTION_INDEX + i] = FRICTION;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long n = 0; n < steps; ++n, t += h) {
        for (int i = 0; i < MODEL_NU; ++i) u[i] = 0.1;
        rhs(t, x, u, k1, w, iw);
        for (int i = 0; i < MODEL_NX; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
        rhs(t + 0.5 * h, xs, u, k2, w, iw);
        for (int i = 0; i < MODEL_NX; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
        rhs(t + 0.5 * h, xs, u, k3, w, iw);
        for (int i = 0; i < MODEL_NX; ++i) xs[i] = x[i] + h * k3[i];
        rhs(t + h, xs, u, k4, w, iw);
        for (int i = 0; i < MODEL_NX; ++i) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f %.17g\n", ((b.tv_sec - a.tv_sec) * 1e6 + (b.tv_nsec - a.tv_nsec) * 1e-3) / steps, x[2]);
    return 0;
}
"""


FRICTION = 0.5


def fmu_us_per_step(path: Path, solver: dict, steps: int) -> float:
    values = {**solver, **{f"b_joint[{i + 1}]": FRICTION for i in range(5)}}
    d = Driver(str(path)).instantiate().initialize(tolerance=1e-6, values=values)
    u = [d.vr[f"u[{i + 1}]"] for i in range(5)]
    values = [0.1] * 5
    h = 1e-3
    start = time.perf_counter()
    for n in range(steps):
        d.set_real(u, values)
        d.step(n * h, h)
    elapsed = time.perf_counter() - start
    d.free()
    return elapsed / steps * 1e6


def c_loop_us_per_step(path: Path, steps: int, friction_index: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
        src = Path(tmp) / "sources"
        (src / "loop.c").write_text("#include <stdlib.h>\n" + C_LOOP)
        exe = Path(tmp) / "loop"
        subprocess.run(["gcc", "-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", f"-I{src}",
                        f"-DFRICTION_INDEX={friction_index}", f"-DFRICTION={FRICTION}",
                        str(src / "loop.c"), str(src / "model_casadi.c"), str(src / "model.c"),
                        "-o", str(exe), "-lm"], check=True)
        out = subprocess.run([str(exe), str(steps)], capture_output=True, text=True, check=True)
        return float(out.stdout.split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    result = build("Exoskeleton5DOF", 2)
    print(f"FMU: {result.path} ({'built' if result.rebuilt else 'up to date'}, {result.seconds:.1f} s)")
    rk4 = np.median([fmu_us_per_step(result.path, {"solver.method": 2}, args.steps) for _ in range(3)])
    dopri = np.median([fmu_us_per_step(result.path, {"solver.method": 1}, args.steps) for _ in range(3)])
    friction_index = causalize(load(library_path(), "Exoskeleton5DOF")).parameter_names.index("b_joint[1]")
    c_loop = np.median([c_loop_us_per_step(result.path, args.steps * 10, friction_index)
                        for _ in range(3)])
    print(f"doStep 1 ms via fmpy, RK4 (1 sub-step)       {rk4:8.2f} us")
    print(f"doStep 1 ms via fmpy, Dormand-Prince (1e-6)  {dopri:8.2f} us")
    print(f"plain C loop, RK4 1 ms step                  {c_loop:8.2f} us")
    print(f"ratio FMU (RK4, fmpy) / plain C loop         {rk4 / c_loop:8.1f}")


if __name__ == "__main__":
    main()
