"""steer.EmnsCalibration against independent computations: the point-dipole field written out
in numpy (an order-one exterior MPEM source is a dipole, docs/decisions/0012), its gradient by central
differences, and the OctoMag's allocation checked by the forward model."""

import pathlib

import numpy as np
import pytest

import steer

OCTOMAG = pathlib.Path(__file__).resolve().parents[2] / "data" / "emns" / "octomag.yaml"

TWO_DIPOLES = """
System_Name: two_dipoles
Workspace_Dimensions: [[-0.01, 0.01], [-0.01, 0.01], [-0.01, 0.01]]
Coil_List: [Coil_A, Coil_B]
Coil_A:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [2.0e-6]
    Source_Position: [0.0, 0.0, -0.1]
    Source_Direction: [0.0, 0.0, 1.0]
Coil_B:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [1.5e-6]
    Source_Position: [0.08, 0.0, 0.0]
    Source_Direction: [-0.6, 0.8, 0.0]
"""


def dipole(b1, s, d, p):
    """b = B1 (3 (d.r^) r^ - d) / r^3 per ampere: minus the gradient of B1 (d.r^) / r^2."""
    r = np.asarray(p) - np.asarray(s)
    n = np.linalg.norm(r)
    rh = r / n
    return b1 * (3 * (np.asarray(d) @ rh) * rh - np.asarray(d)) / n**3


def numpy_field(currents, p):
    return (currents[0] * dipole(2e-6, [0, 0, -0.1], [0, 0, 1], p)
            + currents[1] * dipole(1.5e-6, [0.08, 0, 0], [-0.6, 0.8, 0], p))


def test_the_field_and_its_gradient_are_the_dipoles_written_out():
    c = steer.EmnsCalibration.from_yaml(TWO_DIPOLES)
    assert c.coil_names == ["Coil_A", "Coil_B"] and c.system_name == "two_dipoles"
    currents, p = np.array([3.0, -2.0]), np.array([0.004, -0.003, 0.002])
    want = numpy_field(currents, p)
    np.testing.assert_allclose(c.field(currents, p), want, rtol=1e-13, atol=0)
    field, gradient = c.field_and_gradient(currents, p)
    np.testing.assert_allclose(field, want, rtol=1e-13, atol=0)
    h = 1e-6
    numeric = np.column_stack([(numpy_field(currents, p + h * e) - numpy_field(currents, p - h * e)) / (2 * h)
                               for e in np.eye(3)])
    np.testing.assert_allclose(gradient, numeric, rtol=0, atol=1e-9 * np.abs(numeric).max())
    # the actuation matrix's columns are the fields and gradients per ampere
    a = c.actuation(p)
    assert a.shape == (8, 2)
    np.testing.assert_allclose(a[:3] @ currents, want, rtol=1e-13, atol=0)
    np.testing.assert_allclose(a[3:] @ currents, [gradient[0, 0], gradient[0, 1], gradient[0, 2],
                                                  gradient[1, 1], gradient[1, 2]], rtol=1e-12, atol=0)


def test_octomag_currents_make_the_asked_field():
    c = steer.EmnsCalibration(str(OCTOMAG))
    assert len(c.coil_names) == 8
    p, b = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.01, 0.005])
    a = c.currents(b, p, max_current=8.0)
    assert a["status"] == {"status": "exact"} and a["in_workspace"] and a["asked_field_t"] == list(b)
    i = np.array(a["currents_a"])
    assert np.abs(i).max() <= 8.0 + 1e-9
    field, gradient = c.field_and_gradient(i, p, with_offset=False)
    np.testing.assert_allclose(field, b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gradient, 0.0, rtol=0, atol=1e-7)  # "zero": no force on the magnet
    # 0.5 T is out of reach at 8 A: the best fit within the limits, with its miss
    far = c.currents([0.0, 0.5, 0.0], p, gradient="free")
    assert far["status"]["status"] == "out_of_reach" and far["miss_t"] > 0.1


def test_bad_calibrations_and_requests_are_refused_by_name(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(TWO_DIPOLES.replace("B_Coeff: [2.0e-6]", "B_Coeff: [oops]"))
    with pytest.raises(steer.SteerError, match="bad.yaml"):
        steer.EmnsCalibration(str(bad))
    c = steer.EmnsCalibration.from_yaml(TWO_DIPOLES)
    with pytest.raises(steer.SteerError, match=r"currents: shape \[3\], expected \(2,\)"):
        c.field([1.0, 2.0, 3.0], [0, 0, 0])
    with pytest.raises(steer.SteerError, match="not finite"):
        c.field([1.0, np.nan], [0, 0, 0])
    with pytest.raises(steer.SteerError, match="gradient"):
        c.currents([0, 0.01, 0], [0, 0, 0], gradient="sideways")


def test_points_beyond_any_coil_array_are_refused():
    # a position of 1e300 m gave NaN fields and an allocation that never ended
    c = steer.EmnsCalibration(str(OCTOMAG))
    currents = np.zeros(len(c.coil_names))
    with pytest.raises(steer.SteerError, match="position"):
        c.field(currents, [1e300, 0.0, 0.0])
