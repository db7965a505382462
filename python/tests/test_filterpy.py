"""steer.KalmanFilter against filterpy 1.4.5 itself, on filterpy's documentation example (the
KalmanFilter docstring: a constant-velocity target, P *= 1000, R = 5, Q from
Q_discrete_white_noise(dim=2, dt=0.1, var=0.13)) and with a control input. Both use the Joseph
form, so they agree to rounding (1e-10)."""

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter as PeerKalmanFilter

import steer


def configure(kf, with_control=False):
    kf.x = np.array([[2.0], [0.0]])
    kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.P *= 1000.0
    kf.R = 5
    kf.Q = Q_discrete_white_noise(dim=2, dt=0.1, var=0.13)
    if with_control:
        kf.B = np.array([[0.5], [1.0]])
    return kf


def test_the_documentation_example_step_by_step():
    rng = np.random.default_rng(3)
    zs = np.cumsum(rng.normal(1.0, 2.0, size=50))
    ours = configure(steer.KalmanFilter(dim_x=2, dim_z=1))
    peer = configure(PeerKalmanFilter(dim_x=2, dim_z=1))
    for k, z in enumerate(zs):
        ours.predict()
        peer.predict()
        np.testing.assert_allclose(ours.x, peer.x, rtol=0, atol=1e-10, err_msg=f"predict {k}")
        ours.update(z)
        peer.update(z)
        np.testing.assert_allclose(ours.x, peer.x, rtol=0, atol=1e-10, err_msg=f"update {k}")
        np.testing.assert_allclose(ours.P, peer.P, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ours.K, peer.K, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.y, peer.y, rtol=0, atol=1e-10)
        assert abs(ours.log_likelihood - peer.log_likelihood) < 1e-10
    assert ours.x.shape == (2, 1)


def test_control_input_and_skipped_updates():
    ours = configure(steer.KalmanFilter(dim_x=2, dim_z=1, dim_u=1), with_control=True)
    peer = configure(PeerKalmanFilter(dim_x=2, dim_z=1, dim_u=1), with_control=True)
    for k in range(20):
        u = np.array([[np.sin(k / 3.0)]])
        ours.predict(u=u)
        peer.predict(u=u)
        z = None if k % 4 == 3 else float(k)
        ours.update(z)
        peer.update(z)
        np.testing.assert_allclose(ours.x, peer.x, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ours.P, peer.P, rtol=0, atol=1e-10)
