"""steer.LinearGaussian against pykalman 0.11.2 itself, on data drawn here (seeded).

Tolerance: 1e-10 absolute on the moments (values of order 1–100) and relative on the
log-likelihood and EM's Q and R: the two implementations differ only in rounding.
"""

import numpy as np
import pytest
from pykalman import KalmanFilter
from pykalman.standard import _smooth_pair, _smooth, _filter

import steer


def peer(m):
    return KalmanFilter(
        transition_matrices=m["A"],
        observation_matrices=m["H"],
        transition_covariance=m["Q"],
        observation_covariance=m["R"],
        initial_state_mean=m["m0"],
        initial_state_covariance=m["P0"],
    )


def ours(m):
    return steer.LinearGaussian(m["A"], m["H"], m["Q"], m["R"], m["m0"], m["P0"])


def test_filter_smoother_and_log_likelihood_agree(cv2):
    m, y = cv2
    masked = np.ma.masked_invalid(y)
    kf, pk = ours(m), peer(m)
    for got, want in zip(kf.filter(y), pk.filter(masked)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    means, covs, lag_one = kf.smooth(y, lag_one=True)
    want_means, want_covs = pk.smooth(masked)
    np.testing.assert_allclose(means, want_means, rtol=0, atol=1e-10)
    np.testing.assert_allclose(covs, want_covs, rtol=0, atol=1e-10)
    # pykalman's pairwise covariances Cov(x_t, x_{t-1}) from its own smoother gains
    (_, _, _, fm, fc) = _filter(m["A"], m["H"], m["Q"], m["R"], np.zeros(2), np.zeros(1), m["m0"], m["P0"], masked)
    pred_means, pred_covs = _filter(m["A"], m["H"], m["Q"], m["R"], np.zeros(2), np.zeros(1), m["m0"], m["P0"], masked)[:2]
    _, _, gains = _smooth(m["A"], fm, fc, pred_means, pred_covs)
    pairs = _smooth_pair(want_covs, gains)
    np.testing.assert_allclose(lag_one[1:], pairs[1:], rtol=0, atol=1e-10)
    assert np.all(lag_one[0] == 0.0)
    ll, want_ll = kf.loglikelihood(y), pk.loglikelihood(masked)
    assert abs(ll - want_ll) <= 1e-10 * abs(want_ll)


def test_masked_arrays_and_nan_rows_are_the_same_missing_observations(cv2):
    m, y = cv2
    kf = ours(m)
    a = kf.filter(y)[0]
    b = kf.filter(np.ma.masked_invalid(y))[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "em_vars",
    [
        ["transition_covariance", "observation_covariance"],
        ["transition_covariance", "observation_covariance", "initial_state_mean", "initial_state_covariance"],
    ],
)
def test_every_em_iteration_agrees(cv2, em_vars):
    m, y = cv2
    masked = np.ma.masked_invalid(y)
    start = dict(m, Q=m["Q"] * 3.0, R=m["R"] * 0.3)
    kf, pk = ours(start), peer(start)
    for iteration in range(10):
        kf.em(y, n_iter=1, em_vars=em_vars)
        pk.em(masked, n_iter=1, em_vars=em_vars)
        for got, want in [
            (kf.Q, pk.transition_covariance),
            (kf.R, pk.observation_covariance),
            (kf.m0, pk.initial_state_mean),
            (kf.P0, pk.initial_state_covariance),
        ]:
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-14, err_msg=f"iteration {iteration + 1}")
    # one call of 10 iterations is the same as 10 calls of one
    whole = ours(start).em(y, n_iter=10, em_vars=em_vars)
    np.testing.assert_allclose(whole.Q, kf.Q, rtol=1e-12)
    assert len(whole.em_loglikelihoods) == 10
    assert whole.em_outcome == {"status": "iteration_limit"}


def test_zero_em_iterations_leave_the_model_as_pykalman_does(cv2):
    m, y = cv2
    kf, pk = ours(m), peer(m)
    assert kf.em(y, n_iter=0) is kf
    pk.em(np.ma.masked_invalid(y), n_iter=0)
    for got, want in [(kf.Q, pk.transition_covariance), (kf.R, pk.observation_covariance),
                      (kf.m0, pk.initial_state_mean), (kf.P0, pk.initial_state_covariance)]:
        np.testing.assert_array_equal(got, want)
    assert kf.em_loglikelihoods == [] and kf.em_outcome == {"status": "iteration_limit"}
    with pytest.raises(steer.SteerError, match="observations"):
        kf.em(np.full_like(y[:3], np.inf), n_iter=0)


def test_offsets_and_control_agree_with_pykalman_time_varying_offsets():
    # pykalman has no control input: B u_k enters as its time-varying transition offset
    rng = np.random.default_rng(7)
    A = np.array([[0.9, 0.1, 0.0], [0.0, 0.95, 0.1], [0.0, 0.0, 0.8]])
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    Q, R = np.eye(3) * 0.05, np.diag([0.2, 0.4])
    B = np.array([[0.0], [0.5], [1.0]])
    b, d = np.array([0.1, 0.0, -0.05]), np.array([1.0, -2.0])
    u = rng.normal(size=(149, 1))
    kf = steer.LinearGaussian(A, H, Q, R, np.zeros(3), np.eye(3), B=B, offsets=(b, d))
    _, y = kf.sample(150, random_state=11, u=u)
    pk = KalmanFilter(
        transition_matrices=A,
        observation_matrices=H,
        transition_covariance=Q,
        observation_covariance=R,
        transition_offsets=u @ B.T + b,
        observation_offsets=d,
        initial_state_mean=np.zeros(3),
        initial_state_covariance=np.eye(3),
    )
    np.testing.assert_allclose(kf.filter(y, u=u)[0], pk.filter(y)[0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(kf.smooth(y, u=u)[1], pk.smooth(y)[1], rtol=0, atol=1e-10)
    assert abs(kf.loglikelihood(y, u=u) - pk.loglikelihood(y)) < 1e-10 * abs(pk.loglikelihood(y))
    kf.em(y, n_iter=3, em_vars=["Q", "R"], u=u)
    pk.em(y, n_iter=3, em_vars=["transition_covariance", "observation_covariance"])
    np.testing.assert_allclose(kf.Q, pk.transition_covariance, rtol=1e-10)
    np.testing.assert_allclose(kf.R, pk.observation_covariance, rtol=1e-10)


def test_sample_is_seeded_and_has_the_model_statistics():
    A, H = np.array([[0.5]]), np.array([[2.0]])
    kf = steer.LinearGaussian(A, H, [[1.0]], [[0.25]], [0.0], [[4.0 / 3.0]])
    x1, y1 = kf.sample(20000, random_state=5)
    x2, _ = kf.sample(20000, random_state=5)
    np.testing.assert_array_equal(x1, x2)
    # stationary AR(1): Var x = Q / (1 − a²) = 4/3; Var y = 4 Var x + R; 20000 draws: ±5 %
    assert abs(np.var(x1) - 4.0 / 3.0) < 0.05 * 4.0 / 3.0
    assert abs(np.var(y1) - (16.0 / 3.0 + 0.25)) < 0.05 * (16.0 / 3.0 + 0.25)
    assert x1.shape == (20000, 1) and y1.shape == (20000, 1)


def test_pykalmans_keywords_build_the_same_model(cv2):
    m, y = cv2
    by_keywords = steer.LinearGaussian(
        transition_matrices=m["A"],
        observation_matrices=m["H"],
        transition_covariance=m["Q"],
        observation_covariance=m["R"],
        initial_state_mean=m["m0"],
        initial_state_covariance=m["P0"],
        transition_offsets=np.zeros(2),
        observation_offsets=np.zeros(1),
    )
    np.testing.assert_array_equal(by_keywords.filter(y)[0], ours(m).filter(y)[0])
    with pytest.raises(steer.SteerError, match="the same matrix"):
        steer.LinearGaussian(m["A"], m["H"], m["Q"], m["R"], m["m0"], m["P0"], transition_matrices=m["A"])
    with pytest.raises(steer.SteerError, match=r"give P0 \(initial_state_covariance\)"):
        steer.LinearGaussian(m["A"], m["H"], m["Q"], m["R"], m["m0"])



@pytest.mark.parametrize("missing", ["first_rows", "last_rows", "every_row"])
def test_missing_rows_at_either_end_or_everywhere_agree(cv2, missing):
    # pykalman predicts through missing observations wherever they are; steer did not run past
    # the last observed row, and refused a series with none
    m, y = cv2
    y = y.copy()
    rows = {"first_rows": slice(0, 5), "last_rows": slice(-7, None), "every_row": slice(None)}
    y[rows[missing]] = np.nan
    masked = np.ma.masked_invalid(y)
    kf, pk = ours(m), peer(m)
    for got, want in zip(kf.filter(y), pk.filter(masked)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    for got, want in zip(kf.smooth(y), pk.smooth(masked)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    ll, want_ll = kf.loglikelihood(y), pk.loglikelihood(masked)
    assert abs(ll - want_ll) <= 1e-10 * max(abs(want_ll), 1.0)
    em_vars = ["transition_covariance", "initial_state_mean"]
    if missing != "every_row":
        em_vars.append("observation_covariance")
    kf.em(y, n_iter=3, em_vars=em_vars)
    pk.em(masked, n_iter=3, em_vars=em_vars)
    # with no observation at all, the smoothed covariances grow to ~1e5 over the 300 steps and Q
    # is a difference of such terms: both implementations round at ~1e-16 of them per step
    atol = 1e-9 if missing == "every_row" else 1e-14
    for got, want in [(kf.Q, pk.transition_covariance), (kf.R, pk.observation_covariance), (kf.m0, pk.initial_state_mean)]:
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=atol)
