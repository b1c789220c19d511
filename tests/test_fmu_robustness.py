"""Bad input never crashes the host: each returns an FMI error or discard status with a log
message, and the instance stays usable (at once, or after reset)."""

import math
import struct

import numpy as np
import pytest

from fmu_driver import Driver, FMICallException
from memory import resident_kb

N = 5
ERROR, DISCARD = 3, 2
VERSIONS = (2, 3)


@pytest.fixture(params=VERSIONS, ids=["fmi2", "fmi3"])
def exo_fmu(request, fmus):
    d = Driver(str(fmus[("Exoskeleton5DOF", request.param)].path)).instantiate()
    d.initialize(tolerance=1e-8)
    yield d
    d.free()


def u_vrs(d):
    return [d.vr[f"u[{i + 1}]"] for i in range(N)]


def assert_status(exc_info, status, d, text):
    assert exc_info.value.status == status
    assert any(s == status and text in message for s, message in d.log), d.log


def can_step(d, t=0.0, h=0.01):
    """The next valid use works: set an input, step, read finite outputs."""
    d.set_real(u_vrs(d), [0.1] * N)
    d.step(t, h)
    q = d.get([f"q[{i + 1}]" for i in range(N)])
    assert all(math.isfinite(v) for v in q)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused(exo_fmu, bad):
    d = exo_fmu
    d.set_real(u_vrs(d), [0.5] * N)
    with pytest.raises(FMICallException) as info:
        d.set_real([d.vr["u[2]"], d.vr["u[3]"]], [1.0, bad])
    assert_status(info, ERROR, d, "u[3]")
    assert d.get(["u[2]", "u[3]"]) == [0.5, 0.5]  # nothing of the refused call was applied
    can_step(d)


def test_non_finite_parameter_is_refused(exo_fmu):
    d = exo_fmu
    with pytest.raises(FMICallException) as info:
        d.set({"m_link[3]": math.nan})
    assert_status(info, ERROR, d, "m_link[3]")
    assert d.get(["m_link[3]"]) == [pytest.approx(3.477)]
    can_step(d)


@pytest.mark.parametrize("operation", ["get", "set"])
def test_unknown_value_reference(exo_fmu, operation):
    d = exo_fmu
    with pytest.raises(FMICallException) as info:
        if operation == "get":
            d.get_real([d.vr["q[1]"], 999999])
        else:
            d.set_real([999999], [1.0])
    assert_status(info, ERROR, d, "unknown value reference 999999")
    can_step(d)


@pytest.mark.parametrize("h", [0.0, -0.01, math.nan])
def test_bad_step_size(exo_fmu, h):
    d = exo_fmu
    with pytest.raises(FMICallException) as info:
        d.step(0.0, h)
    assert_status(info, ERROR, d, "step size")
    can_step(d)


def test_communication_point_must_match_fmu_time(exo_fmu):
    d = exo_fmu
    d.step(0.0, 0.01)
    with pytest.raises(FMICallException) as info:
        d.step(0.5, 0.01)
    assert_status(info, ERROR, d, "does not match the FMU time")
    can_step(d, t=0.01)


def test_solver_that_cannot_meet_tolerance_discards(fmus):
    for version in VERSIONS:
        d = Driver(str(fmus[("Exoskeleton5DOF", version)].path)).instantiate()
        d.initialize(tolerance=1e-300, values={"qd[1]": 3.0})
        with pytest.raises(FMICallException) as info:
            d.step(0.0, 0.1)
        assert_status(info, DISCARD, d, "cannot meet the tolerance")
        if version == 2:
            assert 0.0 <= d.last_successful_time() < 0.1
        d.reset()
        d.initialize(tolerance=1e-8)
        can_step(d)
        d.free()


def test_state_that_becomes_nan_is_an_error_and_reset_recovers(fmus):
    for version in VERSIONS:
        d = Driver(str(fmus[("Exoskeleton5DOF", version)].path)).instantiate()
        # A massless, inertia-free hand makes the mass matrix singular: accelerations are not finite.
        values = {"m_link[5]": 0.0, "r_link[5]": 0.0, "l[5]": 0.0, "d_c[5]": 0.0}
        d.initialize(values=values)
        with pytest.raises(FMICallException) as info:
            d.step(0.0, 0.01)
        assert_status(info, ERROR, d, "not finite")
        with pytest.raises(FMICallException):  # the instance is in its error state ...
            d.step(0.0, 0.01)
        d.reset()  # ... until reset
        d.initialize()
        can_step(d)
        d.free()


def test_wrong_call_sequence_is_an_error(fmus):
    d = Driver(str(fmus[("Exoskeleton5DOF", 2)].path)).instantiate()
    with pytest.raises(FMICallException) as info:
        d.step(0.0, 0.01)  # before initialisation
    assert_status(info, ERROR, d, "not allowed in instantiated")
    d.initialize()
    with pytest.raises(FMICallException) as info:
        d.set({"q_start[1]": 0.2})  # a fixed parameter after initialisation
    assert_status(info, ERROR, d, "cannot be set in step mode")
    with pytest.raises(FMICallException):
        d.set({"solver.method": 7})
    can_step(d)
    d.free()


def test_reset_and_state_restore_reproduce_a_trial(fmus):
    for version in VERSIONS:
        d = Driver(str(fmus[("Exoskeleton5DOF", version)].path)).instantiate()
        d.initialize(tolerance=1e-9)
        names = [f"q[{i + 1}]" for i in range(N)]

        def trial(t0=0.0, steps=50):
            for k in range(steps):
                d.set_real(u_vrs(d), [np.sin(0.1 * k)] * N)
                d.step(t0 + 0.01 * k, 0.01)
            return d.get(names)

        start = d.state()
        first = trial()
        d.restore(start)
        assert trial() == first  # rollback to the saved state repeats the trial bit for bit
        data = d.serialize(start)
        d.free_state(start)
        d.reset()
        d.initialize(tolerance=1e-9)
        assert trial() == first  # so does reset
        d.restore(d.deserialize(data))
        assert trial() == first  # and a deserialized state
        d.free()


def test_two_instances_keep_independent_state(fmus):
    for version in VERSIONS:
        path = str(fmus[("Exoskeleton5DOF", version)].path)
        a = Driver(path, name="a").instantiate().initialize(values={"q[1]": 0.5})
        b = Driver(path, unzip_dir=a.unzip_dir, name="b").instantiate().initialize()
        for k in range(20):
            a.set_real(u_vrs(a), [1.0] * N)
            b.set_real(u_vrs(b), [-1.0] * N)
            a.step(0.01 * k, 0.01)
            b.step(0.01 * k, 0.01)
        alone = Driver(path, name="alone").instantiate().initialize(values={"q[1]": 0.5})
        for k in range(20):
            alone.set_real(u_vrs(alone), [1.0] * N)
            alone.step(0.01 * k, 0.01)
        names = [f"q[{i + 1}]" for i in range(N)]
        assert a.get(names) == alone.get(names)
        assert a.get(names) != b.get(names)
        for d in (a, b, alone):
            d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_no_leak_over_many_resets_and_instances(fmus, version):
    path = str(fmus[("Exoskeleton5DOF", version)].path)
    d = Driver(path).instantiate()
    u = u_vrs(d)

    def cycle():
        d.reset()
        d.initialize()
        d.set_real(u, [0.2] * N)
        d.step(0.0, 0.001)
        d.step(0.001, 0.001)

    for _ in range(200):  # warm up allocator and caches before measuring
        cycle()
    before = resident_kb()
    for _ in range(10_000):
        cycle()
    for _ in range(1_000):
        d.free_state(d.state())
    after_resets = resident_kb()
    d.free()
    fmu = Driver(path, name="cycle")  # one loaded library, many instances
    free_instance = fmu.fmu.fmi2FreeInstance if version == 2 else fmu.fmu.fmi3FreeInstance
    for _ in range(1_000):
        fmu.instantiate().initialize()
        fmu.step(0.0, 0.001)
        free_instance(fmu.fmu.component)
    after_instances = resident_kb()
    print(f"FMI {version}: resident memory +{after_resets - before} kB over 10,000 resets, "
          f"+{after_instances - after_resets} kB over 1,000 instantiations")
    assert after_resets - before < 5 * 1024
    assert after_instances - before < 5 * 1024


# ---------------------------------------------------------------- FMU state and step limits

HEADER = 72  # magic, size, 64-byte token (fmu_core.c SerialHeader)
MODE_STEP, MODE_ERROR = 4, 16


def tampered(data, offset, fmt, value):
    out = bytearray(data)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


def test_a_tampered_or_foreign_state_is_refused_and_the_instance_stays_usable(exo_fmu, fmus):
    d = exo_fmu
    data = d.serialize(d.state())
    # The mode is the state's last field, before 4 bytes of padding: check the layout first.
    assert struct.unpack_from("<i", data, len(data) - 8)[0] == MODE_STEP
    assert struct.unpack_from("<d", data, HEADER)[0] == 0.0  # the time, its first field
    for bad, field in ((tampered(data, len(data) - 8, "<i", MODE_ERROR), "mode"),
                       (tampered(data, len(data) - 8, "<i", 99), "mode"),
                       (tampered(data, HEADER, "<d", math.nan), "time")):
        with pytest.raises(FMICallException) as info:
            d.deserialize(bad)
        assert_status(info, ERROR, d, f"the bytes carry an invalid {field}")
    other = Driver(str(fmus[("PatientLimb5", d.version)].path)).instantiate()
    other.initialize()
    foreign = other.serialize(other.state())
    other.free()
    with pytest.raises(FMICallException) as info:
        d.deserialize(foreign)
    assert_status(info, ERROR, d, "deserialize FMU state")
    d.restore(d.deserialize(data))  # the genuine state still restores
    can_step(d)


@pytest.mark.parametrize("substeps", [0, -3, 2 ** 31 - 1])
def test_rk4_substeps_outside_the_work_limit_are_refused(fmus, substeps):
    for version in VERSIONS:
        d = Driver(str(fmus[("Exoskeleton5DOF", version)].path)).instantiate()
        with pytest.raises(FMICallException) as info:
            d.initialize(values={"solver.method": 2, "solver.rk4_substeps": substeps})
        assert_status(info, ERROR, d, f"rk4_substeps must be between 1 and 1000000, not {substeps}")
        d.free()


def test_a_tiny_first_step_does_not_poison_the_later_ones(fmus):
    """doStep(0, 1e-15) then 1 ms steps: the same result as 1 ms steps from the start (the
    tiny step moves the state by ~1e-15), not a discard or a crawl at 1e-15 s steps."""
    results = []
    for first in (None, 1e-15):
        d = Driver(str(fmus[("Exoskeleton5DOF", 2)].path)).instantiate()
        d.initialize(tolerance=1e-8)
        t = 0.0
        d.set_real(u_vrs(d), [0.1] * N)
        if first:
            d.step(t, first)
            t += first
        for _ in range(100):
            d.step(t, 1e-3)
            t += 1e-3
        results.append(d.get([f"q[{i + 1}]" for i in range(N)]))
        d.free()
    np.testing.assert_allclose(results[1], results[0], rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("start, h, message", [
    (1e300, 1.0, "is below the resolution of the time"),
    (1.7e308, 1e308, "overflows"),
])
def test_a_step_that_cannot_advance_time_is_an_error(fmus, start, h, message):
    for version in VERSIONS:
        d = Driver(str(fmus[("Exoskeleton5DOF", version)].path)).instantiate()
        d.initialize(tolerance=1e-8, start=start)
        with pytest.raises(FMICallException) as info:
            d.step(start, h)
        assert_status(info, ERROR, d, message)
        d.free()
