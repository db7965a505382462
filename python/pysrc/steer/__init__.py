"""steer from Python: estimation and control on the steer core (Rust).

``LinearGaussian`` is a drop-in for pykalman's ``KalmanFilter`` (filter, smooth, loglikelihood,
em, sample, with pykalman's conventions: ``y[0]`` updates the prior; a row with a NaN, or a
masked row, is a missing observation). ``KalmanFilter`` and ``UnscentedKalmanFilter`` are
filterpy's step-by-step interfaces. ``Model`` is a nonlinear model given by Python callables;
``NeedleModel`` is a bundled needle plant and its sensors, by name, run without Python calls;
``CatheterModel`` is the magnetic catheter's disturbance seen through its tip, and
``EmnsCalibration`` an eMNS coil array from its calibration file (field, gradient, currents).
``needle`` and ``catheter`` run the studies with the CLI's JSON keys.

Errors are :class:`SteerError` (a ``ValueError``) with the Rust error's message.

Example::

    import numpy as np
    import steer
    kf = steer.LinearGaussian(A=[[1, 1], [0, 1]], H=[[1, 0]], Q=np.eye(2) * 0.01, R=[[0.5]],
                              m0=[0, 0], P0=np.eye(2))
    states, y = kf.sample(100, random_state=1)
    means, covs = kf.smooth(y)
    kf.em(y, n_iter=10, em_vars=["transition_covariance", "observation_covariance"])
"""

from __future__ import annotations

import numpy as np

from . import _native
from ._native import (MAX_STATES, CatheterModel, EmnsCalibration, LyapunovController,
                      SteerError)
from .stepwise import KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from . import catheter, needle
from .tracing import TraceError, trace

__all__ = [
    "LinearGaussian",
    "Model",
    "NeedleModel",
    "EmnsCalibration",
    "CatheterModel",
    "ObservedControl",
    "LyapunovController",
    "KalmanFilter",
    "UnscentedKalmanFilter",
    "MerweScaledSigmaPoints",
    "SteerError", "TraceError", "trace", "MAX_STATES", "needle", "catheter"]


def _observations(X):
    """Masked entries become NaN (a missing row), as pykalman reads masked arrays."""
    if isinstance(X, np.ma.MaskedArray):
        return np.ma.filled(X.astype(float), np.nan)
    return X


class LinearGaussian(_native.LinearGaussian):
    """A linear-Gaussian state-space model (pykalman's ``KalmanFilter``)::

        x[k+1] = A x[k] + B u[k] + b[k] + w[k],   w ~ N(0, Q)
        y[k]   = H x[k] + d[k] + v[k],            v ~ N(0, R)
        x[0]   ~ N(m0, P0)   (before y[0])

    ``offsets=(b, d)``: each constant or one row per step. Up to ``MAX_STATES`` states, any
    number of outputs. pykalman's keywords and attribute names (``transition_matrices``,
    ``transition_covariance``, ``initial_state_mean``, ``transition_offsets``, ...) and the short
    ones (``A``, ``Q``, ``m0``, ...) both work, so ``KalmanFilter(transition_matrices=A, ...)``
    becomes ``LinearGaussian(transition_matrices=A, ...)``.
    """

    _PYKALMAN = {
        "transition_matrices": "A",
        "observation_matrices": "H",
        "transition_covariance": "Q",
        "observation_covariance": "R",
        "initial_state_mean": "m0",
        "initial_state_covariance": "P0",
    }

    def __new__(cls, A=None, H=None, Q=None, R=None, m0=None, P0=None, B=None, offsets=None,
                em_vars=None, **pykalman):
        short = dict(A=A, H=H, Q=Q, R=R, m0=m0, P0=P0)
        b, d = pykalman.pop("transition_offsets", None), pykalman.pop("observation_offsets", None)
        for name, value in pykalman.items():
            if name not in cls._PYKALMAN:
                raise SteerError(f"LinearGaussian: unknown argument `{name}`")
            if short[cls._PYKALMAN[name]] is not None:
                raise SteerError(f"LinearGaussian: `{name}` and `{cls._PYKALMAN[name]}` are the same matrix: give one")
            short[cls._PYKALMAN[name]] = value
        missing = [k for k, v in short.items() if v is None]
        if missing:
            names = {v: k for k, v in cls._PYKALMAN.items()}
            raise SteerError(
                "LinearGaussian: give " + ", ".join(f"{m} ({names[m]})" for m in missing)
            )
        if b is not None or d is not None:
            if offsets is not None:
                raise SteerError("LinearGaussian: give offsets=(b, d) or transition_offsets/observation_offsets, not both")
            offsets = (b, d)
        return super().__new__(cls, short["A"], short["H"], short["Q"], short["R"], short["m0"], short["P0"],
                               B, offsets, em_vars)

    def __init__(self, *args, **kwargs):
        pass

    def filter(self, X, *, u=None):
        """Filtered means ``(T, n)`` and covariances ``(T, n, n)``."""
        return super().filter(_observations(X), u=u)

    def smooth(self, X, *, u=None, lag_one=False):
        """Smoothed means and covariances; ``lag_one=True`` adds ``Cov(x[k], x[k-1] | all)``."""
        return super().smooth(_observations(X), u=u, lag_one=lag_one)

    def loglikelihood(self, X, *, u=None):
        """The log-likelihood of the observations."""
        return super().loglikelihood(_observations(X), u=u)

    def em(self, X, y=None, n_iter=10, em_vars=None, *, u=None):
        """``n_iter`` EM iterations; updates the model in place and returns it."""
        if isinstance(em_vars, str):
            em_vars = [em_vars]
        return super().em(_observations(X), y, n_iter, em_vars, u=u)

    A = property(lambda self: self.transition_matrices, doc="A (transition_matrices)")
    H = property(lambda self: self.observation_matrices, doc="H (observation_matrices)")
    B = property(lambda self: self.control_matrix, doc="B (control), or None")
    Q = property(
        lambda self: self.transition_covariance,
        lambda self, v: setattr(self, "transition_covariance", v),
        doc="Q (transition_covariance)",
    )
    R = property(
        lambda self: self.observation_covariance,
        lambda self, v: setattr(self, "observation_covariance", v),
        doc="R (observation_covariance)",
    )
    m0 = property(
        lambda self: self.initial_state_mean,
        lambda self, v: setattr(self, "initial_state_mean", v),
        doc="m0 (initial_state_mean)",
    )
    P0 = property(
        lambda self: self.initial_state_covariance,
        lambda self, v: setattr(self, "initial_state_covariance", v),
        doc="P0 (initial_state_covariance)",
    )


class Model(_native.Model):
    """A nonlinear model given by Python callables::

        x[k+1] = f(x[k], u[k], p, t[k]) + w[k],   w ~ N(0, Q)
        y[k]   = h(x[k], u[k], p, t[k]) + v[k],   v ~ N(0, R)
        x[0]   ~ N(m0, P0)   (before y[0]),       t[k] = k dt

    ``f`` and ``h`` take 1-D arrays ``x``, ``u`` (empty without inputs), ``p`` (``params``) and
    the time, and return 1-D arrays. ``jacobian_f`` and ``jacobian_h`` (same arguments) return
    the Jacobians in x; without them steer takes central differences (2 n extra calls each).
    ``filter``, ``smooth`` and ``loglikelihood`` take ``method="ekf"`` or ``"ukf"``; ``em``
    estimates Q, R, m0, P0 and, with ``em_vars=[..., "params"]``, the parameters p, with the
    extended smoother (derivatives in p by central differences). Every call of ``f`` or ``h`` is a
    Python call: see docs/guides/python.md for what it costs.

    With ``trace=True`` steer calls ``f`` and ``h`` once, with symbolic arguments, records their
    operations (``steer.trace``) and runs them in Rust: filtering, smoothing and EM then run
    without Python, with exact Jacobians (in x, and in p for ``em_vars=[..., "params"]``) from
    dual numbers. ``n_inputs`` is the width of ``u`` they are traced for. A function that
    branches on its values or converts them to floats raises :class:`TraceError` with what to
    write instead; it still runs untraced (``trace=False``, the default).

    Example::

        import numpy as np, steer
        m = steer.Model(lambda x, u, p, t: np.array([x[0] + 0.1 * x[1], 0.98 * x[1]]),
                        lambda x, u, p, t: np.array([np.hypot(x[0], 1.0)]),
                        2, 1, 1e-3 * np.eye(2), [[0.01]], [0.0, 1.0], np.eye(2), trace=True)
        means, covs = m.filter([[1.0], [1.01], [1.02]])
    """

    def __new__(cls, f, h, n_states, n_outputs, Q, R, m0, P0, *, params=None, trace=False,
                n_inputs=0, **kwargs):
        if trace:
            counts = {"n_states": n_states, "n_outputs": n_outputs, "n_inputs": n_inputs}
            for name, value in counts.items():
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                    raise SteerError(f"Model: {name} must be a non-negative integer, got {value!r}")
            n_params = 0 if params is None else int(np.size(params))
            layout = [("x", int(n_states)), ("u", int(n_inputs)), ("p", n_params), ("t", None)]
            f = _trace_function(f, "f", layout, int(n_states))
            h = _trace_function(h, "h", layout, int(n_outputs))
        return super().__new__(cls, f, h, n_states, n_outputs, Q, R, m0, P0, params=params,
                               n_inputs=n_inputs, **kwargs)

    def __init__(self, *args, **kwargs):
        pass

    def filter(self, X, *, u=None, method="ekf", alpha=1.0, beta=2.0, kappa=0.0):
        """Filtered means ``(T, n)`` and covariances ``(T, n, n)``."""
        return super().filter(_observations(X), u=u, method=method, alpha=alpha, beta=beta, kappa=kappa)

    def smooth(self, X, *, u=None, method="ekf", lag_one=False, alpha=1.0, beta=2.0, kappa=0.0):
        """Smoothed means and covariances (extended or unscented RTS)."""
        return super().smooth(_observations(X), u=u, method=method, lag_one=lag_one, alpha=alpha, beta=beta, kappa=kappa)

    def loglikelihood(self, X, *, u=None, method="ekf"):
        """The log-likelihood of the observations."""
        return super().loglikelihood(_observations(X), u=u, method=method)

    def em(self, X, n_iter=10, em_vars=None, *, u=None, params_cov=None):
        """``n_iter`` EM iterations of ``em_vars`` (Q, R, m0, P0, and ``"params"`` for p, whose
        prior covariance is ``params_cov``, default diag(p**2)); updates the model in place and
        returns it."""
        return super().em(_observations(X), n_iter, em_vars, u=u, params_cov=params_cov)



class ObservedControl(_native.ObservedControl):
    """Observed control of ``x[k+1] = f(x[k], u[k], p, t)``: model-predictive control solved by
    a Kalman filter that treats the targets as measurements.

    ``f(x, u, p, t)`` returns the next state. With ``trace=True`` steer calls ``f`` once, with
    symbolic arguments, records its operations (``steer.trace``) and runs them in Rust, with
    exact Jacobians from dual numbers: no Python runs during a solve. ``f`` must then be
    written with arithmetic and numpy's functions, without branching on the values (see
    ``steer.trace``). Without it, ``f`` is called at each step, with ``jacobian_f(x, u, p, t)
    -> (A, B)`` or central differences.

    The cost is quadratic tracking (``selection``, ``weight``, ``reference``), or a stage cost
    in the gradient mode (variance ``alpha``): ``stage_cost(x, u, k, t)``, a number, always
    traced (its gradient and Hessian by hyper-dual numbers), or
    ``cost_derivatives(x, u, k, t) -> (gradient, Hessian)`` in ``[x; u]``, called at each step.
    ``rate_weight`` weighs ``u[k] - u[k-1]``.

    Example::

        import numpy as np, steer
        oc = steer.ObservedControl(lambda x, u, p, t: x + 0.1 * u, 1, 1, 0.1, [[1e-3]],
                                   stage_cost=lambda x, u, k, t: (x[0] - 1.0) ** 2,
                                   trace=True)
        oc.solve([0.0], [0.0], horizon=20)["u"]
    """

    def __new__(cls, f, n_states, n_inputs, dt, rate_weight, *, params=None, trace=False,
                stage_cost=None, **kwargs):
        n_params = 0 if params is None else int(np.size(params))
        if trace:
            f = _trace_function(f, "f", [("x", n_states), ("u", n_inputs), ("p", n_params),
                                         ("t", None)], n_states)
        if stage_cost is not None:
            stage_cost = _trace_function(stage_cost, "stage_cost",
                                         [("x", n_states), ("u", n_inputs), ("k", None),
                                          ("t", None)], None)
        return super().__new__(cls, f, n_states, n_inputs, dt, rate_weight, params=params,
                               stage_cost=stage_cost, **kwargs)

    def __init__(self, *args, **kwargs):
        pass


def _trace_function(function, name, layout, n_outputs):
    """A callable traced to a tape; a tape is kept as it is."""
    if isinstance(function, _native.Tape):
        return function
    return trace(function, name, layout, n_outputs)


def _by_sensor(observations):
    """Masked entries become NaN in every sensor's array."""
    if isinstance(observations, dict):
        return {name: _observations(y) for name, y in observations.items()}
    return _observations(observations)


class NeedleModel(_native.NeedleModel):
    """A bundled needle plant and its sensors, by name, on steer's EKF, UKF, smoothers and EM::

        x[k+1] = RK4 step of the plant over dt from x[k] under u[k] (+ w, w ~ N(0, Q dt))
        y_j[k] = sensor j at x[k] + v_j,   v_j ~ N(0, R_j)
        x[0]   ~ N(m0, P0)   (before y[0])

    ``plant``: ``"magnetic"`` (the Chapter 2 magnetic needle: x = [p (m), h, B], u = [v (m/s),
    omega (rad/s)], kappa in 1/m), ``"bicycle"`` (the bicycle needle, the same states, 1/l in
    1/m) or ``"tip"`` (the Chapter 3 tip-heading needle: x = [p (m), h], u = [v (m/s), B (T)],
    kappa in 1/(m T)). ``sensors``: ``{name: (kind, R)}`` with kind ``"position"`` (p, m),
    ``"position_xy"`` (p_x, p_y), ``"field"`` (B, the 9-state plants), ``"tip_camera"``
    (p_x, p_y, h_x, h_y) or ``"full_state"``. Observations are a dict ``{name: (T, n_y)}``,
    one row per step with NaN where a sensor has no sample (multi-rate sensors), or an array
    for a model with one sensor. ``u`` has T - 1 or T rows. The Jacobians come from the
    plant's automatic differentiation: nothing calls Python inside a step.

    Example::

        import numpy as np, steer
        model = steer.NeedleModel("magnetic", {"camera": ("position_xy", np.eye(2) * 1e-8)},
                                  Q=np.eye(9) * 1e-7, m0=[0, 0, 0, 0, -1, 0, 1, 0, 0],
                                  P0=np.eye(9) * 1e-6, kappa=10.0, dt=1 / 18)
        u = np.tile([0.002, 0, 0, 0], (100, 1))
        x = model.simulate(model.m0, u)
        means, covs = model.filter(model.measure(x)["camera"], u)
    """

    def filter(self, observations, u, *, method="ekf", alpha=1.0, beta=2.0, kappa_sigma=0.0):
        """Filtered means ``(T, n)`` and covariances ``(T, n, n)``."""
        return super().filter(_by_sensor(observations), u, method=method, alpha=alpha, beta=beta,
                              kappa_sigma=kappa_sigma)

    def smooth(self, observations, u, *, method="ekf", lag_one=False, alpha=1.0, beta=2.0,
               kappa_sigma=0.0):
        """Smoothed means and covariances (extended or unscented RTS)."""
        return super().smooth(_by_sensor(observations), u, method=method, lag_one=lag_one,
                              alpha=alpha, beta=beta, kappa_sigma=kappa_sigma)

    def loglikelihood(self, observations, u, *, method="ekf"):
        """The log-likelihood of the observations."""
        return super().loglikelihood(_by_sensor(observations), u, method=method)

    def em(self, observations, u, n_iter=100, em_vars=None, **options):
        """EM of ``em_vars`` (default Q, R, kappa, m0); updates the model and returns it."""
        return super().em(_by_sensor(observations), u, n_iter, em_vars, **options)
