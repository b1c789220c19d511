"""Hand-planted mutants of the C sources, each a realistic single bug (a dropped term, an
off-by-one, a dropped check, a wrong constant), and whether the tests that cover that file
catch it: ``python tests/c_mutants.py [--only N,...]``.

Each mutant is planted in the source (the snippet must occur exactly once), the named tests
run in a fresh process (FMUs whose C changed are rebuilt: the build cache is keyed by the
sources), and the file is restored whatever happens. Prints a table and the score; the
results are in docs/reliability.md. Not part of the suite (it takes about an hour).
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ["tests/test_native_loop.py", "tests/test_fmi_batch.py"]
FMU = ["tests/test_fmu_export.py", "tests/test_fmu_model_exchange.py", "tests/test_exoskeleton_dynamics.py"]
EVENTS = ["tests/test_modelica_events.py", "tests/test_modelica_corpus.py"]
LOOPS = ["tests/test_modelica_loops.py", "tests/test_modelica_initialization.py"]

MUTANTS = [  # (file, original, mutant, tests)
    ("cosim/native/trial_loop.c", "x->source[i] * x->factor + x->offset", "x->source[i] * x->factor", NATIVE),
    ("cosim/native/trial_loop.c", "if (*k % a->ratio) continue;", "if (*k % a->ratio == 0) continue;", NATIVE),
    ("cosim/native/trial_loop.c", "for (long i = 0; i < n; i++) sum += values[i];",
     "for (long i = 0; i < n; i++) sum = values[i];", NATIVE),
    ("cosim/native/trial_loop.c", "return isfinite(sum);", "return !isnan(sum);", NATIVE),
    ("cosim/native/trial_loop.c", "for (long r = 0; r < L->n_records; r++) {",
     "for (long r = 0; r + 1 < L->n_records; r++) {", NATIVE),
    ("cosim/native/trial_loop.c", "if (*k < L->steps) {", "if (*k + 1 < L->steps) {", NATIVE),
    ("cosim/native/trial_loop.c", "if (L->failed >= 0) return STOP_STEP_FAILED;",
     "if (L->failed > 0) return STOP_STEP_FAILED;", NATIVE),
    ("cosim/native/trial_loop.c", "carry(L->copies, L->n_copies);\n            L->failed",
     "L->failed", NATIVE),
    ("cosim/native/fmi_batch.c", "if (p->n_in == 0) return 0;", "if (p->n_in <= 1) return 0;", NATIVE),
    ("cosim/native/fmi_batch.c", "if (s > 1 || (p->version == 3 && *p->terminate))", "if (s > 1)", NATIVE),
    ("cosim/native/fmi_batch.c", "if (!isfinite(p->out_values[k]))", "if (0 && !isfinite(p->out_values[k]))", NATIVE),
    ("cosim/native/fmi_batch.c", "for (size_t k = 0; k < p->v_out; k++) {",
     "for (size_t k = 0; k + 1 < p->v_out; k++) {", NATIVE),
    ("cosim/fmi_c/integrators.c", "xs[i] = s->x[i] + 0.5 * h * k[1][i];", "xs[i] = s->x[i] + h * k[1][i];", FMU),
    ("cosim/fmi_c/integrators.c", "2.0 * k[1][i] + 2.0 * k[2][i]", "2.0 * k[1][i] + k[2][i]", FMU),
    ("cosim/fmi_c/integrators.c", "fmax(0.2, 0.9 * pow(norm, -0.2))", "fmax(0.2, 0.9 * pow(norm, 0.2))", FMU),
    ("cosim/fmi_c/integrators.c", "if (norm <= 1.0) {", "if (norm <= 100.0) {", FMU),
    ("cosim/fmi_c/integrators.c", "double scale = tol + tol * fmax(fabs(x[i]), fabs(xn[i]));",
     "double scale = tol * fmax(fabs(x[i]), fabs(xn[i]));", FMU),
    ("cosim/fmi_c/integrators.c", "{0.0, 1.0 / 5, 3.0 / 10,", "{0.0, 1.0 / 5, 3.0 / 11,", FMU),
    ("cosim/fmi_c/integrators.c", "k[0][i] = k[6][i];", "k[0][i] = k[5][i];", FMU),
    ("cosim/fmi_c/fmu_core.c", "if (!isfinite(t) || fabs(t - s->time) > 1e-9 * fmax(1.0, fabs(s->time)))",
     "if (!isfinite(t))", FMU),
    ("cosim/fmi_c/fmu_core.c", "if (status == CORE_OK) s->time = t_end;", "s->time = t_end;", FMU),
    ("cosim/fmi_c/fmu_core.c", "if (!(h > 0.0) || !isfinite(h))", "if (!isfinite(h))", FMU),
    # events, loops and initial equations (the hybrid-model code of this round)
    ("cosim/fmi_c/integrators.c", "if (crossed) hi = mid;", "if (crossed) lo = mid;", EVENTS),
    ("cosim/fmi_c/integrators.c", "core->dense[4][i] = h * acc;", "core->dense[4][i] = 0.0;", EVENTS),
    ("cosim/fmi_c/integrators.c", "r[3][i] = r[1][i] - h * f1[i] - r[2][i];",
     "r[3][i] = r[1][i] - h * f0[i] - r[2][i];", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "case 0: return z < 0.0;", "case 0: return z <= 0.0;", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "for (int pass = 0; pass < (ticking ? 2 : 1); ++pass) {",
     "for (int pass = 0; pass < 1; ++pass) {", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "return s->next_sample[k] <= s->time + 1e-12 * fmax(1.0, fabs(s->time));",
     "return s->next_sample[k] < s->time;", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "tick <= t_end + 1e-12 * fmax(1.0, fabs(t_end));", "tick < t_end;", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "z[k] = core->ind[k] + (holds == greater ? shift : -shift);",
     "z[k] = core->ind[k] + (holds == greater ? -shift : shift);", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "if (core->hold[k] == 0.0)", "if (core->hold[k] == 0.0 && 0)", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "s->sample_count[k] = fmax(ceil((s->time - start[k]) / interval - 1e-9), 0.0);",
     "s->sample_count[k] = fmax(ceil((s->time - start[k]) / interval - 1e-9), 0.0) + 1.0;", EVENTS),
    ("cosim/fmi_c/fmu_core.c", "changed = *x_changed = 1;", "*x_changed = 1;", EVENTS),
    ("cosim/export.py", "return (loop_error <= {LOOP_TOLERANCE!r}) ? 0 : MODEL_LOOP_FAILED;", "return 0;", LOOPS),
    ("cosim/fmi_c/fmu_core.c", "memcpy(s->x, x0, sizeof(s->x));\n    }", "}", LOOPS),
]


def run(index: int, path: str, original: str, mutant: str, tests: list[str], timeout: float) -> str:
    source = ROOT / path
    text = source.read_text()
    if text.count(original) != 1:
        return f"snippet found {text.count(original)} times"
    try:
        source.write_text(text.replace(original, mutant))
        try:
            done = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-n", "2", "-p", "no:cacheprovider",
                                   *tests], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return "caught (the tests hung: a timeout)"
        if done.returncode == 0:
            return "SURVIVED"
        failed = [line.split(" ")[1] for line in done.stdout.splitlines() if line.startswith("FAILED")]
        return "caught by " + (failed[0] if failed else f"exit status {done.returncode}")
    finally:
        source.write_text(text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated mutant numbers (1-based)")
    parser.add_argument("--timeout", type=float, default=900)
    args = parser.parse_args()
    chosen = {int(n) for n in args.only.split(",") if n} or set(range(1, len(MUTANTS) + 1))
    caught = total = 0
    for k, (path, original, mutant, tests) in enumerate(MUTANTS, start=1):
        if k not in chosen:
            continue
        start = time.monotonic()
        verdict = run(k, path, original, mutant, tests, args.timeout)
        total += 1
        caught += verdict.startswith("caught")
        print(f"{k:2d} {path}: {original.splitlines()[0][:50]!r} -> {mutant.splitlines()[0][:40]!r}: "
              f"{verdict} ({time.monotonic() - start:.0f} s)", flush=True)
    print(f"caught {caught} of {total}")
    return 0 if caught == total else 1


if __name__ == "__main__":
    sys.exit(main())
