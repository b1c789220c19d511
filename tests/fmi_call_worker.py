"""Runs FMI call sequences on a fresh instance each, in its own process (a crash of the FMU
is then a dead worker, seen by the test, not a dead test runner).

Protocol: argv[1] is the FMU; each stdin line is a JSON list of calls [name, *args]; the
worker answers each line with a JSON list of the outcome of each call ("ok", "error: ...")
and, last, whether the instance could be reset and stepped afterwards.
"""

import json
import math
import sys

from fmu_driver import Driver, FMICallException

SPECIAL = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def number(value):
    return SPECIAL.get(value, value) if isinstance(value, str) else value


def run(d: Driver, calls: list) -> list[str]:
    reals = sorted(vr for name, vr in d.vr.items() if d.type[name] in ("Real", "Float64"))
    saved, outcomes = [], []
    for name, *args in calls:
        try:
            if name == "initialize":
                d.initialize(tolerance=number(args[0]), start=number(args[1]))
            elif name == "step":
                d.step(number(args[0]), number(args[1]))
            elif name == "set":
                d.set_real([reals[args[0] % len(reals)] if args[0] >= 0 else 10 ** 6], [number(args[1])])
            elif name == "get":
                d.get_real([reals[args[0] % len(reals)] if args[0] >= 0 else 10 ** 6])
            elif name == "reset":
                d.reset()
            elif name == "terminate":
                d.fmu.terminate()
            elif name == "get_state":
                saved.append(d.state())
            elif name == "set_state" and saved:
                d.restore(saved[-1])
            elif name == "serialize" and saved:
                d.restore(d.deserialize(d.serialize(saved[-1])))
            elif name == "deserialize":
                d.deserialize(bytes(args[0]))
            outcomes.append("ok")
        except FMICallException as exc:
            outcomes.append(f"error: {exc}")
    for state in saved:
        try:
            d.free_state(state)
        except FMICallException:
            pass
    return outcomes


def usable_after(d: Driver) -> str:
    try:
        d.reset()
        d.initialize(tolerance=1e-6)
        d.step(0.0, 0.01)
        return "usable"
    except FMICallException as exc:
        return f"error state: {exc}"


def main() -> None:
    path = sys.argv[1]
    first = Driver(path)  # extracted once; every sequence gets a new instance of it
    for line in sys.stdin:
        d = Driver(path, unzip_dir=first.unzip_dir).instantiate()
        outcomes = run(d, json.loads(line))
        outcomes.append(usable_after(d))
        d.free()
        print(json.dumps(outcomes), flush=True)


if __name__ == "__main__":
    main()
