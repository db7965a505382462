"""steer.UnscentedKalmanFilter against filterpy 1.4.5 itself: filterpy's documentation example
(the UnscentedKalmanFilter docstring: a 4-state constant-velocity target, MerweScaledSigmaPoints
(4, alpha=.1, beta=2., kappa=-1)), a nonlinear range-bearing sensor, and the native (matrix)
form of the model. The update forms differ (filterpy: P − K S Kᵀ; steer: the Joseph form of the
statistically linearized factor, whose innovation covariance is P_zz + R), so they agree to
rounding: 1e-9."""

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import MerweScaledSigmaPoints as PeerPoints
from filterpy.kalman import UnscentedKalmanFilter as PeerUKF

import steer

DT = 0.1
F = np.array([[1, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1]], dtype=float)


def fx(x, dt):
    f = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=float)
    return f @ x


def hx(x):
    return np.array([x[0], x[2]])


def range_bearing(x):
    return np.array([np.hypot(x[0], x[2]), np.arctan2(x[2], x[0])])


def configure(kf, R):
    kf.x = np.array([-1.0, 1.0, -1.0, 1.0])
    kf.P *= 0.2
    kf.R = R
    kf.Q = Q_discrete_white_noise(dim=2, dt=DT, var=0.01**2, block_size=2)
    return kf


def run_both(ours, peer, zs):
    for k, z in enumerate(zs):
        ours.predict()
        peer.predict()
        np.testing.assert_allclose(ours.x, peer.x, rtol=0, atol=1e-9, err_msg=f"predict {k}")
        np.testing.assert_allclose(ours.P, peer.P, rtol=0, atol=1e-9, err_msg=f"predict {k}")
        ours.update(z)
        peer.update(z)
        np.testing.assert_allclose(ours.x, peer.x, rtol=0, atol=1e-9, err_msg=f"update {k}")
        np.testing.assert_allclose(ours.P, peer.P, rtol=0, atol=1e-9, err_msg=f"update {k}")
        np.testing.assert_allclose(ours.K, peer.K, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ours.y, peer.y, rtol=0, atol=1e-9)
        assert abs(ours.log_likelihood - peer.log_likelihood) < 1e-8


def test_the_documentation_example():
    rng = np.random.default_rng(4)
    zs = [[i + rng.normal() * 0.1, i + rng.normal() * 0.1] for i in range(50)]
    R = np.diag([0.1**2, 0.1**2])
    ours = configure(steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx,
                                                 points=steer.MerweScaledSigmaPoints(4, 0.1, 2.0, -1.0)), R)
    peer = configure(PeerUKF(dim_x=4, dim_z=2, dt=DT, hx=hx, fx=fx, points=PeerPoints(4, alpha=0.1, beta=2.0, kappa=-1)), R)
    run_both(ours, peer, zs)


def range_bearing_data():
    """40 range-bearing readings of a constant-velocity target (seeded), and their noise R."""
    rng = np.random.default_rng(5)
    truth = np.array([1.0, 0.5, 2.0, -0.2])
    zs = []
    for _ in range(40):
        truth = F @ truth
        zs.append(range_bearing(truth) + rng.normal(size=2) * [0.05, 0.01])
    return zs, np.diag([0.05**2, 0.01**2])


def test_a_nonlinear_range_bearing_sensor_with_filterpys_own_points():
    zs, R = range_bearing_data()
    points = PeerPoints(4, alpha=0.5, beta=2.0, kappa=0.0)  # filterpy's object, read by steer
    ours = configure(steer.UnscentedKalmanFilter(4, 2, DT, hx=range_bearing, fx=fx, points=points), R)
    peer = configure(PeerUKF(dim_x=4, dim_z=2, dt=DT, hx=range_bearing, fx=fx, points=PeerPoints(4, 0.5, 2.0, 0.0)), R)
    ours.x = peer.x = np.array([1.1, 0.4, 2.1, -0.1])
    run_both(ours, peer, zs)


def test_matrices_for_fx_and_hx_give_the_callables_result():
    points = steer.MerweScaledSigmaPoints(4, 0.1, 2.0, -1.0)
    R = np.eye(2) * 0.01
    native = configure(steer.UnscentedKalmanFilter(4, 2, DT, hx=np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]]), fx=F, points=points), R)
    called = configure(steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx, points=points), R)
    for i in range(20):
        for kf in (native, called):
            kf.predict()
            kf.update([0.1 * i, -0.05 * i])
    np.testing.assert_allclose(native.x, called.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(native.P, called.P, rtol=0, atol=1e-12)


def test_bad_callables_and_points_are_refused():
    import pytest

    points = steer.MerweScaledSigmaPoints(4, 0.1, 2.0, -1.0)
    kf = steer.UnscentedKalmanFilter(4, 2, DT, hx=lambda x: np.array([x[0]]), fx=fx, points=points)
    kf.predict()
    with pytest.raises(steer.SteerError, match="hx's result"):
        kf.update([0.0, 0.0])
    with pytest.raises(steer.SteerError, match="alpha"):
        steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx, points=object())


def test_batch_filter_equals_filterpys_with_missing_rows():
    rng = np.random.default_rng(6)
    zs = np.array([[i + rng.normal() * 0.1, i + rng.normal() * 0.1] for i in range(30)])
    R = np.diag([0.1**2, 0.1**2])
    points = steer.MerweScaledSigmaPoints(4, 0.1, 2.0, -1.0)
    ours = configure(steer.UnscentedKalmanFilter(4, 2, DT, hx=np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]]), fx=F, points=points), R)
    peer = configure(PeerUKF(dim_x=4, dim_z=2, dt=DT, hx=hx, fx=fx, points=PeerPoints(4, alpha=0.1, beta=2.0, kappa=-1)), R)
    ours_zs = zs.copy()
    ours_zs[7] = np.nan  # a missing row, filterpy's None
    means, covs = ours.batch_filter(ours_zs)
    # filterpy's batch_filter cannot take a None row (it stacks zs first): its own loop
    want_means, want_covs = [], []
    for k, z in enumerate(zs):
        peer.predict()
        peer.update(None if k == 7 else z)
        want_means.append(peer.x.copy())
        want_covs.append(peer.P.copy())
    np.testing.assert_allclose(means, want_means, rtol=0, atol=1e-9)
    np.testing.assert_allclose(covs, want_covs, rtol=0, atol=1e-9)


def fx_traceable(x, dt):
    # fx builds its matrix with dtype=float, a conversion tracing refuses: the same step written
    # on the values
    return np.array([x[0] + dt * x[1], x[1], x[2] + dt * x[3], x[3]])


def test_traced_callables_give_filterpys_result_without_python_per_point():
    """trace=True: fx and hx recorded once and run in Rust, against filterpy calling them."""
    zs, R = range_bearing_data()
    points = steer.MerweScaledSigmaPoints(4, 0.5, 2.0, 0.0)
    ours = configure(steer.UnscentedKalmanFilter(4, 2, DT, hx=range_bearing, fx=fx_traceable,
                                                 points=points, trace=True), R)
    peer = configure(PeerUKF(dim_x=4, dim_z=2, dt=DT, hx=range_bearing, fx=fx_traceable,
                             points=PeerPoints(4, 0.5, 2.0, 0.0)), R)
    ours.x = peer.x = np.array([1.1, 0.4, 2.1, -0.1])
    run_both(ours, peer, zs[:20])
    # the batch loop over the rest, against filterpy's own steps
    means, _ = ours.batch_filter(np.array(zs[20:]))
    want = []
    for z in zs[20:]:
        peer.predict()
        peer.update(z)
        want.append(peer.x.copy())
    np.testing.assert_allclose(means, want, rtol=0, atol=1e-9)


def test_what_cannot_be_traced_is_refused_and_runs_untraced():
    import pytest

    def clipped(x):
        return np.array([x[0] if x[0] > 0 else 0.0, x[2]])

    points = steer.MerweScaledSigmaPoints(4, 0.1, 2.0, -1.0)
    with pytest.raises(steer.TraceError, match="trace=False"):
        steer.UnscentedKalmanFilter(4, 2, DT, hx=clipped, fx=fx_traceable, points=points, trace=True)
    with pytest.raises(steer.TraceError, match="converts a traced value to a float"):
        steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx, points=points, trace=True)
    kf = steer.UnscentedKalmanFilter(4, 2, DT, hx=clipped, fx=fx, points=points)
    kf.predict()
    kf.update([0.1, 0.2])
    assert np.all(np.isfinite(kf.x))
    traced = steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx_traceable, points=points, trace=True)
    traced.predict()
    with pytest.raises(steer.SteerError, match="no keyword arguments"):
        traced.update([0.1, 0.2], scale=2.0)
    with pytest.raises(steer.SteerError, match="expected 5"):
        steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, points=points,
                                    fx=steer.trace(hx, "fx", [("x", 4)], 4 - 2))
