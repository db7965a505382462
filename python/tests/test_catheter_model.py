"""steer.CatheterModel (the magnetic catheter's disturbance seen through its tip) against
independent computations: the reference tip of docs/design/catheter-rod.md, and, for the tip-offset
disturbance, the Kalman filter and EM of the residuals (steer.LinearGaussian, itself checked
against pykalman)."""

import numpy as np
import pytest

import steer

DT = 0.1  # 10 Hz camera


def inputs(steps):
    """A 40-60 mm insertion with the field swept around 14 mT (L in m, B in T)."""
    k = np.arange(steps)
    return np.column_stack([0.04 + 0.02 * k / steps, 0.002 * np.sin(0.3 * k),
                            0.01 + 0.002 * np.cos(0.2 * k), np.full(steps, 0.01)])


def model(**options):
    return steer.CatheterModel(np.eye(3) * 1e-8, np.eye(3) * 1e-8, np.zeros(3), np.eye(3) * 1e-6,
                               dt=DT, **options)


def test_the_tip_is_the_reference_tip():
    # docs/design/catheter-rod.md, regression values: the default catheter at 50 mm in (0, 10, 10) mT, tip (46.8471, 12.7913, 7.3423) mm
    tip = model().measure(np.zeros(3), [[0.05, 0.0, 0.01, 0.01]])
    np.testing.assert_allclose(tip[0], [46.8471e-3, 12.7913e-3, 7.3423e-3], rtol=0, atol=1e-7)
    offset = model().measure([1e-3, -2e-3, 0.5e-3], [[0.05, 0.0, 0.01, 0.01]])
    np.testing.assert_allclose(offset[0] - tip[0], [1e-3, -2e-3, 0.5e-3], rtol=0, atol=1e-15)


@pytest.fixture(scope="module")
def offset_data():
    rng = np.random.default_rng(33)
    steps = 40
    u = inputs(steps)
    rod = model().measure(np.zeros(3), u)
    d = np.array([1e-3, -2e-3, 0.5e-3]) + np.cumsum(rng.normal(scale=np.sqrt(1e-8 * DT), size=(steps, 3)), axis=0)
    y = rod + d + rng.normal(scale=1e-4, size=(steps, 3))
    y[[5, 17]] = np.nan
    return u, rod, y


def residual_filter(q, r, m0, p0):
    return steer.LinearGaussian(np.eye(3), np.eye(3), q * DT, r, m0, p0)


def test_a_tip_offset_is_the_kalman_filter_of_the_residuals(offset_data):
    u, rod, y = offset_data
    m = model()
    kf = residual_filter(np.eye(3) * 1e-8, np.eye(3) * 1e-8, np.zeros(3), np.eye(3) * 1e-6)
    for method in ["ekf", "ukf"]:
        for got, want in zip(m.filter(y, u, method=method), kf.filter(y - rod)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())
    for got, want in zip(m.smooth(y, u), kf.smooth(y - rod)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())
    assert abs(m.loglikelihood(y, u) - kf.loglikelihood(y - rod)) < 1e-6


def test_em_is_the_linear_em_of_the_residuals(offset_data):
    u, rod, y = offset_data
    m = model().em(y, u, n_iter=3, em_vars=["Q", "R"])
    kf = residual_filter(np.eye(3) * 1e-8, np.eye(3) * 1e-8, np.zeros(3), np.eye(3) * 1e-6)
    kf.em(y - rod, n_iter=3, em_vars=["Q", "R"])
    np.testing.assert_allclose(m.Q * DT, kf.Q, rtol=1e-6)
    np.testing.assert_allclose(m.R, kf.R, rtol=1e-6)
    np.testing.assert_allclose(m.em_loglikelihoods, kf.em_loglikelihoods, rtol=1e-9)


def test_a_field_bias_is_found_from_the_tip():
    bias = np.array([0.0, 1e-3, -0.5e-3])  # T
    m = model(disturbance="field_bias")
    u = inputs(30)
    y = m.measure(bias, u)
    biased = steer.CatheterModel(np.eye(3) * 1e-12, np.eye(3) * 1e-10, np.zeros(3), np.eye(3) * 1e-6,
                                 dt=DT, disturbance="field_bias")
    means, covs = biased.filter(y, u)
    # noiseless readings: the bias is found to within 3 uT (the field is 14 mT; 2.9 uT along
    # the rod, which sees that component least), inside the filter's own 3 sigma
    error = np.abs(means[-1] - bias)
    assert np.all(error < 3e-6), error
    assert np.all(error < 3 * np.sqrt(np.diag(covs[-1]))), (error, np.sqrt(np.diag(covs[-1])))


def test_bad_input_is_refused_by_name(offset_data):
    u, _, y = offset_data
    with pytest.raises(steer.SteerError, match="tip_offset"):
        model(disturbance="wind")
    with pytest.raises(steer.SteerError, match="rows for 40 readings"):
        model().filter(y, np.vstack([u, u]))
    with pytest.raises(steer.SteerError, match="EI"):
        model(ei=-1.0)
