"""Real-time pacing of a study B training section (the therapist console's loop).

    python benchmarks/realtime_lag.py [--cycles 2]

Runs the section's co-simulation (WAM and patient FMUs, every block, 2 ms step) three ways
in one process: unpaced (how fast it can go: its real-time capability, simulated seconds
per wall second), paced at factor 1 (real time) and at factor 10. Prints the mean and worst
lag of the communication points behind the wall clock and whether it kept up (worst lag at
most 50 ms). Target (issue 18): at factor 1, mean lag <= 5 ms and worst <= 50 ms; at factor
10, keep up or say that it cannot.
"""

from __future__ import annotations

import argparse
import time

from cosim.master import Master
from studies.wam_section import SectionConfig, _arm, _wiring


def run(config, arm, realtime):
    wiring, _, setup = _wiring(config, arm)
    duration = round(config.cycles * setup["cycle"] / config.step) * config.step
    master = Master(wiring, config.step, progress=False, realtime=realtime)
    try:
        master.run_trial(config.step * 10)  # warm up: first calls, caches
        tic = time.perf_counter()
        result = master.run_trial(duration)
        return duration, time.perf_counter() - tic, result.metadata.get("realtime")
    finally:
        master.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=2)
    args = parser.parse_args()
    config, arm = SectionConfig(patient="R1", controller="triggered", cycles=args.cycles), _arm()
    simulated, wall, _ = run(config, arm, None)
    print(f"unpaced: {simulated:.2f} s simulated in {wall:.2f} s: {simulated / wall:.1f} x real time")
    for factor in (1.0, 10.0):
        simulated, wall, lag = run(config, arm, factor)
        verdict = "kept up" if lag["kept_up"] else "could NOT keep up (ran as fast as it could)"
        print(f"factor {factor:4.0f}: {simulated:.2f} s simulated in {wall:.2f} s; lag mean "
              f"{1e3 * lag['mean_lag_s']:.2f} ms, worst {1e3 * lag['max_lag_s']:.1f} ms over "
              f"{lag['points']} points: {verdict}")


if __name__ == "__main__":
    main()
