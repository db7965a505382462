"""steer.Model(..., trace=True): f and h recorded once and run in Rust. The references are
independent computations: the numpy EKF of test_callables (written out by hand), the untraced
model with the user's exact Jacobians (the same arithmetic through Python calls), the linear
Kalman filter of steer.LinearGaussian (checked against pykalman elsewhere), and pykalman's
smoother of the model augmented by its parameter."""

import numpy as np
import pytest

import steer
from test_callables import (DT, drift_and_augmented_smoother, horizontal, horizontal_jacobian,
                            numpy_ekf, pendulum, pendulum_jacobian)

Q2, R1 = np.diag([1e-5, 1e-4]), np.array([[0.01]])
M0, P0 = np.array([0.7, 0.0]), np.eye(2) * 0.1


@pytest.fixture(scope="module")
def swinging():
    rng = np.random.default_rng(11)
    x, ys = np.array([0.8, 0.0]), []
    for _ in range(150):
        ys.append(horizontal(x, None, None, 0) + rng.normal(size=1) * 0.1)
        x = pendulum(x, None, None, 0) + rng.multivariate_normal([0, 0], Q2)
    y = np.array(ys)
    y[[7, 40]] = np.nan
    return y


def traced():
    return steer.Model(pendulum, horizontal, 2, 1, Q2, R1, M0, P0, dt=DT, trace=True)


def exact():
    return steer.Model(pendulum, horizontal, 2, 1, Q2, R1, M0, P0, dt=DT,
                       jacobian_f=pendulum_jacobian, jacobian_h=horizontal_jacobian)


def test_the_traced_ekf_is_the_numpy_ekf(swinging):
    # its Jacobians come from dual numbers, the numpy EKF's from the formulas: equal to round-off
    means = traced().filter(swinging)[0]
    np.testing.assert_allclose(means, numpy_ekf(swinging, Q2, R1, M0, P0), rtol=0, atol=1e-10)


def test_traced_filters_smoothers_and_likelihood_equal_the_untraced_model(swinging):
    t, e = traced(), exact()
    for method in ("ekf", "ukf"):
        for got, want in zip(t.filter(swinging, method=method), e.filter(swinging, method=method)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
        for got, want in zip(t.smooth(swinging, method=method, lag_one=True),
                             e.smooth(swinging, method=method, lag_one=True)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
        assert abs(t.loglikelihood(swinging, method=method)
                   - e.loglikelihood(swinging, method=method)) < 1e-8


def test_traced_em_equals_the_untraced_em(swinging):
    t, e = traced(), exact()
    t.em(swinging, n_iter=5, em_vars=["Q", "R", "m0", "P0"])
    e.em(swinging, n_iter=5, em_vars=["Q", "R", "m0", "P0"])
    np.testing.assert_allclose(t.em_loglikelihoods, e.em_loglikelihoods, rtol=1e-12, atol=0)
    for name in ("Q", "R", "m0", "P0"):
        np.testing.assert_allclose(getattr(t, name), getattr(e, name), rtol=1e-9, atol=1e-15)


def test_a_traced_parameter_em_step_is_the_augmented_kalman_smoother():
    """x[k+1] = x[k] + p + w, y = x + v: EM's parameter after one iteration is the smoothed mean
    of p in the model augmented by p, computed by pykalman; the traced model's derivative in p
    is exact (the untraced one differences it)."""
    y, (q, r, m0, p0, guess, variance), want = drift_and_augmented_smoother()
    model = steer.Model(lambda x, u, p, t: x + p[0], lambda x, u, p, t: x, 1, 1, [[q]], [[r]],
                        [m0], [[p0]], params=[guess], trace=True)
    model.em(y, n_iter=1, em_vars=["params"], params_cov=[[variance]])
    assert abs(model.params[0] - want) < 1e-9


def test_traced_inputs_and_parameters_reach_f_and_h():
    A = np.array([[1.0, 0.1], [-0.05, 0.98]])
    B = np.array([[0.0], [0.1]])
    H = np.array([[1.0, 0.0]])
    Q = np.array([[1e-3, 2e-4], [2e-4, 5e-3]])
    rng = np.random.default_rng(2)
    u = rng.normal(size=(99, 1))
    kf = steer.LinearGaussian(A, H, Q, [[0.04]], [1.0, 0.0], np.eye(2) * 0.5, B=B)
    _, y = kf.sample(100, random_state=3, u=u)
    model = steer.Model(lambda x, u, p, t: A @ x + B @ u * p[0], lambda x, u, p, t: H @ x,
                        2, 1, Q, [[0.04]], [1.0, 0.0], np.eye(2) * 0.5, params=[1.0],
                        trace=True, n_inputs=1)
    np.testing.assert_allclose(model.filter(y, u=u)[0], kf.filter(y, u=u)[0], rtol=0, atol=1e-10)
    with pytest.raises(steer.SteerError, match=r"traced for 1 inputs \(n_inputs\), got 0"):
        model.filter(y)


def test_what_cannot_be_traced_is_refused_and_runs_untraced(swinging):
    def branching(x, u, p, t):
        return np.array([x[0] + DT * x[1], x[1] - DT * (G_OVER_L if x[0] > 0 else 0.0)])

    with pytest.raises(steer.TraceError, match="trace=False"):
        steer.Model(branching, horizontal, 2, 1, Q2, R1, M0, P0, dt=DT, trace=True)
    untraced = steer.Model(branching, horizontal, 2, 1, Q2, R1, M0, P0, dt=DT)
    assert np.all(np.isfinite(untraced.filter(swinging)[0]))


G_OVER_L = 9.81


def test_traced_options_are_checked():
    with pytest.raises(steer.SteerError, match="exact Jacobians"):
        steer.Model(pendulum, horizontal, 2, 1, Q2, R1, M0, P0, trace=True,
                    jacobian_f=pendulum_jacobian)
    with pytest.raises(steer.SteerError, match="input width of traced f and h"):
        steer.Model(pendulum, horizontal, 2, 1, Q2, R1, M0, P0, n_inputs=1)
    tape_f = steer.trace(pendulum, "f", [("x", 2), ("u", 0), ("p", 0), ("t", None)], 2)
    with pytest.raises(steer.SteerError, match="trace both or neither"):
        steer.Model(tape_f, horizontal, 2, 1, Q2, R1, M0, P0)
    wrong_h = steer.trace(horizontal, "h", [("x", 2), ("u", 1), ("p", 0), ("t", None)], 1)
    with pytest.raises(steer.SteerError, match="expected 3 .x: 2, u: 0"):
        steer.Model(tape_f, wrong_h, 2, 1, Q2, R1, M0, P0)


def test_tapes_given_directly_are_checked_against_the_layout():
    # traced for one input and no parameter: with params=[0.5] and no n_inputs the tape would
    # read p as u; the layout check refuses it instead
    tape_f = steer.trace(lambda x, u, p, t: x + u[0], "f", [("x", 1), ("u", 1), ("p", 0), ("t", None)], 1)
    tape_h = steer.trace(lambda x, u, p, t: x, "h", [("x", 1), ("u", 1), ("p", 0), ("t", None)], 1)
    with pytest.raises(steer.SteerError, match=r"traced with \(x: 1, u: 1, p: 0, t: scalar\); this model needs \(x: 1, u \(n_inputs\): 0, p \(params\): 1, t: scalar\)"):
        steer.Model(tape_f, tape_h, 1, 1, [[0.1]], [[0.1]], [0.0], [[1.0]], params=[0.5])
    ok = steer.Model(tape_f, tape_h, 1, 1, [[0.1]], [[0.1]], [0.0], [[1.0]], n_inputs=1)
    assert ok.filter([[0.0], [1.0]], u=[[1.0]])[0].shape == (2, 1)
    for bad in (-1, 1.5, None, True):
        with pytest.raises(steer.SteerError, match="n_inputs must be a non-negative integer"):
            steer.Model(pendulum, horizontal, 2, 1, Q2, R1, M0, P0, trace=True, n_inputs=bad)


def test_traced_parameter_em_with_inputs_and_a_parameter_in_h_equals_the_untraced_one():
    """y = p x + v, x[k+1] = 0.9 x + u + w: the traced model's exact ∂h/∂p against the untraced
    model's central differences (agreeing to the differences' accuracy, 1e-6 relative)."""
    rng = np.random.default_rng(8)
    u = rng.normal(size=(119, 1))
    x, ys = 0.5, []
    for k in range(120):
        ys.append([1.7 * x + rng.normal() * 0.1])
        if k < 119:
            x = 0.9 * x + u[k, 0] + rng.normal() * 0.05
    y = np.array(ys)

    def f(x, u, p, t):
        return 0.9 * x + u[0]

    def h(x, u, p, t):
        return p[0] * x

    def build(**extra):
        return steer.Model(f, h, 1, 1, [[0.0025]], [[0.01]], [0.5], [[0.1]], params=[1.2], **extra)

    traced, untraced = build(trace=True, n_inputs=1), build()
    for m in (traced, untraced):
        m.em(y, n_iter=3, em_vars=["params"], u=u, params_cov=[[0.5]])
    assert abs(traced.params[0] - 1.2) > 0.1  # the parameter moved toward the truth, 1.7
    np.testing.assert_allclose(traced.params, untraced.params, rtol=1e-6)
    np.testing.assert_allclose(traced.em_loglikelihoods, untraced.em_loglikelihoods, rtol=1e-6)
