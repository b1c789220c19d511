"""linearize_fmu: any ME FMU's (A, B, C, D), against the CasADi linearisation of the same
model (our exoskeleton) and a hand case (Dahlquist: x' = -k x)."""

from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.fmu_linearize import LinearizationError, fmu_jacobians, linearize_fmu
from cosim.analysis.linearize import Linearizer, discretize

REFERENCE = Path(__file__).parent / "data" / "reference-fmus"
N = 5


def relative(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("method", ["directional", "differences"])
def test_our_arm_matches_its_casadi_linearisation(fmus, exo, version, method):
    """Every entry of the discrete-time system at the 1 ms communication step, <= 1e-4
    relative (measured: round-off for AD, ~1e-9 for differences)."""
    rng = np.random.default_rng(7)
    x = np.r_[rng.uniform(-0.5, 0.5, N), rng.uniform(-1, 1, N)]
    u = rng.uniform(-3, 3, 2 * N)
    inputs = [f"u[{i + 1}]" for i in range(N)] + [f"tau_ext[{i + 1}]" for i in range(N)]
    ours = linearize_fmu(fmus[("Exoskeleton5DOF", version)].path, inputs, exo.output_names,
                         x=x, u=u, method=method)
    assert ours.linearization["method"] == ("directional derivatives" if method == "directional"
                                            else "central differences")
    theirs = Linearizer(exo).linearize(x, u)
    d_ours, d_theirs = discretize(ours, 1e-3), discretize(theirs, 1e-3)
    for name in "ABCD":
        assert relative(getattr(d_ours, name), getattr(d_theirs, name)) <= 1e-4, name


def test_a_foreign_fmu_without_directional_derivatives_by_differences():
    for version in (2, 3):
        A, B, C, D, info = fmu_jacobians(REFERENCE / f"fmi{version}" / "Dahlquist.fmu", [], ["x"])
        assert info["method"] == "central differences" and B.shape == (1, 0)
        np.testing.assert_allclose(A, [[-1.0]], rtol=1e-9)  # x' = -k x, k = 1
        np.testing.assert_allclose(C, [[1.0]], rtol=1e-9)
    with pytest.raises(LinearizationError, match="cannot represent a system without inputs"):
        linearize_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", [], ["x"])
    with pytest.raises(LinearizationError, match="does not provide directional derivatives"):
        linearize_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", [], ["x"], method="directional")
    with pytest.raises(LinearizationError, match="has no variable 'y'"):
        linearize_fmu(REFERENCE / "fmi2" / "Dahlquist.fmu", [], ["y"])
