"""Cost of the norm-optimal ILC design at study A's size, against one co-simulated trial.

    python benchmarks/norm_optimal_design.py [--samples 20000]

A: the five SISO designs (one per joint, mean-posture closed loop), N samples.
B: the 5 x 5 MIMO design (mean-posture closed loop, 20 states), N samples.
C: the MIMO design along the trajectory (LTV: the linearisation and discretisation of every
   sample included), N samples.
D: one trial update of the MIMO design (the costate and forward passes).
E: the contraction (largest eigenvalue of the error operator) of joint 1's SISO design, over
   frequency (the long-trial value).
F: the lifted sigma_max of the paper's two laws (PID-type ILC, NILC) on the arm linearised
   along the trajectory (LTV, MIMO; the linearisation itself not included: it is in C).
R: one 20 s trial of study A co-simulated through the FMUs (the reference: what a design
   costs in trials). Each time is the best of two; printed with its ratio to R. Target
   (issue 16): A, B, C, E and F each within 10 s here.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import control
import numpy as np

from cosim.analysis import ltv
from cosim.analysis.norm_optimal import design
from studies import exo_nilc as ex
from studies.exo_linear import (closed_loop, closed_loop_along, joint_plants, learning_operator,
                                learning_operators)


def best(f, repeat=2):
    times = []
    for _ in range(repeat):
        tic = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - tic)
    return min(times), out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    args = parser.parse_args()
    config = replace(ex.StudyConfig(), duration=(args.samples - 1) * 1e-3)
    law, estimator = ex.learning_law(config, "ilc"), ex.velocity_estimator(config)
    posture = ex.mean_posture(config)
    G = closed_loop(config, law, estimator, posture)
    n = args.samples
    rows = {}
    plants = joint_plants(config, posture)
    siso = [control.feedback(P, learning_operator(law, estimator, j)) for j, P in enumerate(plants)]
    rows["A  5 SISO designs"], _ = best(lambda: [design(g, n, S=1e-4) for g in siso])
    rows["B  MIMO design"], mimo = best(lambda: design(G, n, S=np.diag(config.norm_optimal_s)))
    rows["C  MIMO LTV design (with linearisation)"], _ = best(
        lambda: ex.norm_optimal_design(replace(config, duration=(n - 1) * config.step)))
    e = np.random.default_rng(0).standard_normal((n, 5)) * 1e-2
    rows["D  one MIMO trial update"], _ = best(lambda: mimo.update(e))
    first = design(siso[0], n, S=1e-4)
    rows["E  contraction of joint 1 (long trial)"], rho = best(first.contraction, repeat=1)
    q, qd = ex.desired_trajectory(config.step * np.arange(n), config.omega)
    sigmas = {}
    for kind in ("ilc", "nilc"):
        paper_law = ex.learning_law(config, kind)
        G_ltv = closed_loop_along(config, paper_law, estimator, q, qd)
        L = learning_operators(paper_law, estimator)
        rows[f"F  LTV lifted sigma_max, {kind}"], sigmas[kind] = best(
            lambda: ltv.error_operator_sigma_max(G_ltv, L, n), repeat=1)
    trial_config = replace(ex.StudyConfig(), iterations=1, controllers=["ilc"])
    reference, _ = best(lambda: ex.run_controller(trial_config, "ilc"), repeat=1)
    print(f"N = {n} samples; R (one co-simulated 20 s trial of study A) = {reference:.2f} s")
    for name, seconds in rows.items():
        print(f"{name:42s} {seconds:7.2f} s   {seconds / reference:6.2f} x R")
    print(f"joint 1 contraction per trial on the model: {rho:.9f} (at the Nyquist frequency, where |G| is least)")
    print("LTV lifted sigma_max along the trajectory: " + ", ".join(f"{k} {v:.5g}" for k, v in sigmas.items()))


if __name__ == "__main__":
    main()
