"""Runs an SSP with another master, in a process where rehab-cosim cannot be imported.

``python tests/other_masters.py libcosim|fmpy SYSTEM.ssp STEP STOP COMPONENT VAR...`` prints
JSON rows of the named variables after each step (libcosimpy's fixed-step master, or
``fmpy.ssp.simulation.simulate_ssp``). Used by tests/test_ssp.py to show that an exported SSP
runs without rehab-cosim; run as a script so that the import blocker comes first.
"""

import importlib.abc
import json
import sys
import zipfile

OURS = ("cosim", "controllers", "studies")


class _NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in OURS:
            raise ImportError(f"rehab-cosim is not installed here (import of {name!r})")


def libcosim(ssp, step, stop, component, names):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    try:
        execution = CosimExecution.from_ssp_file(ssp, step_size=int(round(step * 1e9)))  # ns
    except AssertionError:
        from libcosimpy.CosimExecution import get_last_error_message
        raise SystemExit(f"libcosim cannot load {ssp}: {get_last_error_message()}") from None
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = execution.slave_index_from_instance_name(component)
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    rows = []
    for _ in range(int(round(stop / step))):
        execution.step(1)
        rows.append(observer.last_real_values(index, [refs[n] for n in names]))
    return rows


def fmpy(ssp, step, stop, component, names):
    """fmpy's master takes parameter values as an argument only (it does not apply the SSD's
    bindings): every .ssv in the archive is passed, prefixed with its component's name."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import ParameterSet, read_ssv

    values = ParameterSet(name="all")
    with zipfile.ZipFile(ssp) as z:
        sets = [n for n in z.namelist() if n.endswith(".ssv")]
    for name in sets:
        owner = name.rsplit("/", 1)[-1][:-4]
        for p in read_ssv(ssp, resource=name).parameters:
            p.name = f"{owner}.{p.name}"
            values.parameters.append(p)
    result = simulate_ssp(ssp, stop_time=stop, step_size=step, parameter_set=values)
    return [[float(row[f"{component}.{n}"]) for n in names] for row in result]


if __name__ == "__main__":
    sys.meta_path.insert(0, _NotInstalled())
    master, ssp, step, stop, component, *names = sys.argv[1:]
    run = {"libcosim": libcosim, "fmpy": fmpy}[master]
    print(json.dumps(run(ssp, float(step), float(stop), component, names)), flush=True)
