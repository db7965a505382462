"""filterpy's step-by-step Kalman filter on the steer core (prediction and Joseph-form update).

Example::

    import numpy as np
    from steer import KalmanFilter
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([[2.0], [0.0]])
    kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.P *= 1000.0
    kf.R = 5.0
    kf.Q = np.eye(2) * 0.1
    for z in [1.0, 2.1, 2.9]:
        kf.predict()
        kf.update(z)
"""

from __future__ import annotations

import numpy as np

from . import _native


class KalmanFilter:
    """filterpy's ``KalmanFilter(dim_x, dim_z, dim_u=0)``: set ``x, P, F, H, Q, R`` (and ``B``),
    then ``predict(u)`` and ``update(z)``. ``x`` keeps the shape it was given, ``(n,)`` or
    ``(n, 1)``; after an update ``y``, ``K``, ``S`` and ``log_likelihood`` are the
    residual, gain, innovation covariance and the measurement's log-likelihood."""

    def __init__(self, dim_x, dim_z, dim_u=0):
        if dim_x < 1 or dim_z < 1 or dim_u < 0:
            raise _native.SteerError(
                f"KalmanFilter: dim_x and dim_z must be >= 1 and dim_u >= 0, got {dim_x}, {dim_z}, {dim_u}"
            )
        self.dim_x, self.dim_z, self.dim_u = dim_x, dim_z, dim_u
        self.x = np.zeros((dim_x, 1))
        self.P = np.eye(dim_x)
        self.F = np.eye(dim_x)
        self.Q = np.eye(dim_x)
        self.H = np.zeros((dim_z, dim_x))
        self.R = np.eye(dim_z)
        self.B = None
        self.y = np.zeros((dim_z, 1))
        self.K = np.zeros((dim_x, dim_z))
        self.S = np.zeros((dim_z, dim_z))
        self.log_likelihood = 0.0

    def _check_size(self, step, name, value, expected, what):
        size = np.size(value)
        if size != expected:
            raise _native.SteerError(
                f"KalmanFilter.{step}: {name} has {size} entries (shape {np.shape(value)}), "
                f"expected {expected} ({what})"
            )

    def _shaped(self, x):
        return x.reshape(np.shape(self.x)) if np.size(self.x) == np.size(x) else x

    def predict(self, u=None, B=None, F=None, Q=None):
        """``x = F x + B u``, ``P = F P F' + Q``."""
        n = self.dim_x
        F = self.F if F is None else F
        Q = self.Q if Q is None else Q
        Q = np.eye(n) * Q if np.ndim(Q) == 0 else Q
        B = self.B if B is None else B
        self._check_size("predict", "x", self.x, n, "dim_x")
        if B is not None and u is not None:
            columns = np.shape(B)[1] if np.ndim(B) == 2 else np.size(B) // max(n, 1)
            self._check_size("predict", "u", u, columns, f"the columns of B, shape {np.shape(B)}")
        x, P = _native.kalman_predict(self.x, self.P, F, Q, B, u)
        self.x, self.P = self._shaped(x), P

    def update(self, z, R=None, H=None):
        """The Joseph-form update with ``z`` (``None``: skipped, as in filterpy)."""
        if z is None:
            return
        R = self.R if R is None else R
        R = np.eye(self.dim_z) * R if np.ndim(R) == 0 else R
        H = self.H if H is None else H
        self._check_size("update", "x", self.x, self.dim_x, "dim_x")
        rows = np.shape(H)[0] if np.ndim(H) == 2 else self.dim_z
        self._check_size("update", "z", z, rows, f"the rows of H, shape {np.shape(H)}")
        x, P, y, K, S, ll = _native.kalman_update(self.x, self.P, np.atleast_1d(z).ravel(), H, R)
        self.x, self.P = self._shaped(x), P
        self.y, self.K, self.S, self.log_likelihood = y.reshape(-1, 1), K, S, ll


class MerweScaledSigmaPoints:
    """The scaled sigma points of Van der Merwe (filterpy's class of the same name): 2n+1 points,
    ``λ = α²(n + κ) − n``. Only ``alpha``, ``beta`` and ``kappa`` are read; filterpy's own
    object works too."""

    def __init__(self, n, alpha, beta, kappa=0.0):
        self.n, self.alpha, self.beta, self.kappa = n, float(alpha), float(beta), float(kappa)

    def num_sigmas(self):
        return 2 * self.n + 1


class UnscentedKalmanFilter(_native.UnscentedKalmanFilter):
    """filterpy's ``UnscentedKalmanFilter(dim_x, dim_z, dt, hx, fx, points)``.

    ``fx(x, dt, **fx_args)`` and ``hx(x, **hx_args)`` are callables as in filterpy (each sigma
    point costs a Python call, about a microsecond), or matrices: a linear ``F`` or ``H`` runs
    natively, with no Python in the step. Set ``x, P, Q, R`` by assignment (``ukf.P *= 0.2``
    works; mutating an element in place, ``ukf.x[0] = 1``, does not: assign the whole array).
    After an update, ``y``, ``K``, ``S`` and ``log_likelihood`` hold its residual, gain,
    innovation covariance and log-likelihood.

    With ``trace=True`` the callables are traced once (``steer.trace``: ``fx(x, dt)`` and
    ``hx(x)``) and run in Rust, so ``predict``, ``update`` and ``batch_filter`` call no Python
    per sigma point. A function that branches on its values or converts them to floats raises
    :class:`steer.TraceError` with what to write instead; it still runs untraced
    (``trace=False``, the default). A traced function takes no ``fx_args``/``hx_args``."""

    def __new__(cls, dim_x, dim_z, dt, hx, fx, points, *, trace=False):
        if trace:
            from .tracing import trace as _trace

            if callable(fx) and not isinstance(fx, _native.Tape):
                fx = _trace(fx, "fx", [("x", int(dim_x)), ("dt", None)], int(dim_x))
            if callable(hx) and not isinstance(hx, _native.Tape):
                hx = _trace(hx, "hx", [("x", int(dim_x))], int(dim_z))
        return super().__new__(cls, dim_x, dim_z, dt, hx, fx, points)

    def __init__(self, *args, **kwargs):
        pass
