"""steer.LyapunovController in a closed loop written here: the tip-heading needle model
p' = v h, h' = κ v (B − (h·B) h) (thesis Chapter 3, κ = 455 1/(m·T)), integrated by RK4 with the
heading renormalized, the law applied every 0.2 s. From a 4 mm offset to a straight line, the
law's own guarantee is checked (V̇ ≤ 0 at every step: thesis Eq 3.4, the guard on), and the
error must fall below 0.5 mm (the thesis's noise-free runs converge to well under 1 mm)."""

import numpy as np
import pytest

import steer

KAPPA, DT, SPEED, T = 455.0, 0.2, 1e-3, 60.0


def heading_rate(h, v, b):
    return KAPPA * v * (b - np.dot(h, b) * h)


def test_the_law_brings_the_needle_onto_a_straight_line():
    # the track study's gains (docs/decisions/0007)
    law = steer.LyapunovController(T, length_scale=0.03, const_v=5.0, const_b=300.0)
    p, h = np.array([0.004, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    errors = []
    for k in range(int(T / DT)):
        t = k * DT
        p_ref = np.array([0.0, 0.0, SPEED * t])
        out = law.control(p, h, p_ref, [0, 0, 1.0], [0, 0, 0.0], SPEED, KAPPA, DT)
        assert out["lyapunov_rate"] <= 1e-12 * max(1.0, out["lyapunov"]), out
        v, b = out["v"], out["field"]
        sub = DT / 20
        for _ in range(20):
            k1 = (v * h, heading_rate(h, v, b))
            k2 = (v * (h + 0.5 * sub * k1[1]), heading_rate(h + 0.5 * sub * k1[1], v, b))
            k3 = (v * (h + 0.5 * sub * k2[1]), heading_rate(h + 0.5 * sub * k2[1], v, b))
            k4 = (v * (h + sub * k3[1]), heading_rate(h + sub * k3[1], v, b))
            p = p + sub / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            h = h + sub / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            h = h / np.linalg.norm(h)
        errors.append(np.linalg.norm(p - np.array([0.0, 0.0, SPEED * (t + DT)])))
    assert errors[0] > 3e-3 and errors[-1] < 0.5e-3, (errors[0], errors[-1])


def test_bad_settings_and_inputs_are_refused():
    with pytest.raises(steer.SteerError, match="alpha"):
        steer.LyapunovController(10.0, alpha=0.5)
    law = steer.LyapunovController(10.0)
    with pytest.raises(steer.SteerError, match="kappa"):
        law.control([0, 0, 0], [0, 0, 1], [0, 0, 0], [0, 0, 1], [0, 0, 0], 1e-3, -1.0, 0.2)
    with pytest.raises(steer.SteerError, match="blended or literal"):
        steer.LyapunovController(10.0, law="pid")
