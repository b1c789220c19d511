"""SpasmTorque, BoundedDisturbance, PatientLimb5 and the composed ExoPatient plant."""

import numpy as np
import pytest

from cosim.causalize import causalize
from cosim.modelica import library_path, load

N = 5


@pytest.fixture(scope="module")
def spasm():
    return causalize(load(library_path(), "SpasmTorque"))


@pytest.fixture(scope="module")
def patient():
    return causalize(load(library_path(), "PatientLimb5"))


def spasm_torque(ode, t, p):
    return np.asarray(ode.g(t, [], [], p), dtype=float).ravel()


@pytest.mark.parametrize("sigma", [0.1, 50.0], ids=["slow", "sudden"])
def test_spasm_matches_closed_form(spasm, sigma):
    T0 = 10.0
    p = spasm.parameters(**{"sigma[1]": sigma, "sigma[2]": 2 * sigma,
                            "amplitude[2]": 3.0, "T0": T0})
    # Zero before the onset, continuous at it.
    for t in (0.0, 5.0, T0 - 1e-9):
        np.testing.assert_array_equal(spasm_torque(spasm, t, p), np.zeros(N))
    np.testing.assert_array_equal(spasm_torque(spasm, T0, p), np.zeros(N))
    eps = 1e-8
    assert spasm_torque(spasm, T0 + eps, p)[0] == pytest.approx(sigma * eps, rel=1e-6)
    # The closed form b_i = amplitude_i (1 - exp(-sigma_i (t - T0))) after it.
    for t in np.linspace(T0, T0 + 40 / sigma, 57):
        b = spasm_torque(spasm, t, p)
        assert b[0] == pytest.approx(1 - np.exp(-sigma * (t - T0)), rel=1e-12, abs=1e-15)
        assert b[1] == pytest.approx(3.0 * (1 - np.exp(-2 * sigma * (t - T0))), rel=1e-12, abs=1e-15)
        np.testing.assert_array_equal(b[2:], 0.0)
    # Amplitude-1 joint tends to 1.
    assert spasm_torque(spasm, T0 + 40 / sigma, p)[0] == pytest.approx(1.0, abs=1e-15)


def test_spasm_default_is_the_papers_b1(spasm):
    p = spasm.parameters()
    t = 17.0
    b = spasm_torque(spasm, t, p)
    assert b[0] == pytest.approx(1 - np.exp(-(t - 10) / 10), rel=1e-14)
    np.testing.assert_array_equal(b[1:], 0.0)


def test_patient_torque_is_minus_spasm_disturbance_and_impedance(patient):
    p = patient.parameters(**{"disturbance.amplitude[3]": 0.5, "disturbance.omega[3]": 2.0,
                              "k_passive[2]": 4.0, "c_passive[2]": 0.3, "q_rest[2]": 0.1})
    t, q, qd = 12.0, np.full(N, 0.4), np.full(N, -1.0)
    tau = np.asarray(patient.g(t, [], np.r_[q, qd], p), dtype=float).ravel()
    spasm = 1 - np.exp(-0.1 * (t - 10))
    expected = np.zeros(N)
    expected[0] = -spasm
    expected[1] = -4.0 * (0.4 - 0.1) - 0.3 * (-1.0)
    expected[2] = -0.5 * np.sin(2.0 * t)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-15)


def test_default_patient_gives_eq1_exactly(patient):
    """Zero impedance and disturbance: the patient's torque is -B (eq. 1)."""
    p = patient.parameters()
    tau = np.asarray(patient.g(15.0, [], np.r_[np.ones(N), np.ones(N)], p)).ravel()
    np.testing.assert_allclose(tau, [-(1 - np.exp(-0.5)), 0, 0, 0, 0], rtol=1e-14)


def test_exo_patient_equals_exoskeleton_driven_by_patient(exo, patient):
    plant = causalize(load(library_path(), "ExoPatient"))
    assert plant.input_names == [f"u[{i + 1}]" for i in range(N)]
    assert plant.output_names == [f"q[{i + 1}]" for i in range(N)] + [f"qd[{i + 1}]" for i in range(N)]
    rng = np.random.default_rng(5)
    p_plant = plant.parameters(**{"patient.k_passive[1]": 2.0, "patient.c_passive[4]": 0.2})
    p_patient = patient.parameters(**{"k_passive[1]": 2.0, "c_passive[4]": 0.2})
    p_exo = exo.parameters()
    for t in (3.0, 12.0, 19.5):
        x = np.r_[rng.uniform(-0.5, 0.5, N), rng.uniform(-2, 2, N)]
        u = rng.uniform(-5, 5, N)
        tau = np.asarray(patient.g(t, [], x, p_patient)).ravel()
        expected = exo.rhs(t, x, np.r_[u, tau], p_exo)
        np.testing.assert_allclose(plant.rhs(t, x, u, p_plant), expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(plant.g(t, x, u, p_plant)).ravel(), x)
