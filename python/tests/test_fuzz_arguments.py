"""Every public entry point, each argument in turn replaced by each hostile value (wrong types,
shapes, signs, sizes, NaN, infinity, complex, huge counts), the others left valid.

The only acceptable outcomes: a result whose numbers are finite, or a ``SteerError`` /
``ValueError`` / ``TypeError`` whose message says something. Anything else (an ``OverflowError``
with Python's generic text, a Rust panic, ``SystemError``, an ``IndexError``, a NaN result) is a
failure, reported with the call that caused it. Deterministic: the substitutions are exhaustive,
not drawn.
"""

import pathlib

import numpy as np
import pytest

import steer

OCTOMAG = pathlib.Path(__file__).resolve().parents[2] / "data" / "emns" / "octomag.yaml"

HOSTILE = [
    ("-1", -1),
    ("0", 0),
    ("2**70", 2**70),
    ("2.5", 2.5),
    ("nan", float("nan")),
    ("inf", float("inf")),
    ("-1e308", -1e308),
    ("str", "x"),
    ("None", None),
    ("empty list", []),
    ("ragged", [[1.0, 2.0], [3.0]]),
    ("empty array", np.zeros((0,))),
    ("empty rows", np.zeros((0, 2))),
    ("2x2 ones", np.ones((2, 2))),
    ("3-vector", np.ones(3)),
    ("NaN 2x2", np.full((2, 2), np.nan)),
    ("complex", np.ones((2, 2)) * 1j),
    ("dict", {"a": 1}),
    ("bool", True),
    ("numpy -3", np.int64(-3)),
    ("object", object()),
    ("3-d array", np.ones((2, 2, 2))),
]

I2 = np.eye(2)
Y = np.random.default_rng(5).normal(size=(12, 1))
Y[3] = np.nan


def linear():
    return steer.LinearGaussian(I2, [[1.0, 0.0]], I2 * 0.1, [[0.5]], [0.0, 0.0], I2)


def stepwise():
    kf = steer.KalmanFilter(dim_x=2, dim_z=1)
    kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    return kf


def calibration():
    return steer.EmnsCalibration(str(OCTOMAG))


def lyapunov():
    return steer.LyapunovController(10.0, length_scale=0.03, const_v=5.0, const_b=300.0)


def tip_needle():
    m0 = np.array([0.0, 0.0, 0.0, 0.0, -1.0, 0.0])
    return steer.NeedleModel("tip", {"camera": ("position", np.eye(3) * 1e-8)}, Q=np.eye(6) * 1e-9,
                             m0=m0, P0=np.eye(6) * 1e-6, kappa=455.0, dt=0.1)


NEEDLE_Y = np.zeros((4, 3))
NEEDLE_U = np.tile([1e-3, 0.0, 0.0, 0.0], (4, 1))


def catheter():
    return steer.CatheterModel(np.eye(3) * 1e-8, np.eye(3) * 1e-8, np.zeros(3), np.eye(3) * 1e-6, dt=0.1)


CATHETER_U = np.tile([0.05, 0.0, 0.01, 0.01], (3, 1))


# (name, function, positional arguments, keyword arguments)
ENTRY_POINTS = [
    ("LinearGaussian", steer.LinearGaussian, [I2, [[1.0, 0.0]], I2 * 0.1, [[0.5]], [0.0, 0.0], I2], {}),
    ("LinearGaussian.filter", lambda X: linear().filter(X), [Y], {}),
    ("LinearGaussian.smooth", lambda X: linear().smooth(X), [Y], {}),
    ("LinearGaussian.loglikelihood", lambda X: linear().loglikelihood(X), [Y], {}),
    ("LinearGaussian.em", lambda X, n_iter, em_vars: linear().em(X, n_iter=n_iter, em_vars=em_vars), [Y, 2, None], {}),
    ("LinearGaussian.sample", lambda n, initial_state, random_state: linear().sample(n, initial_state, random_state), [5, None, 3], {}),
    ("KalmanFilter", steer.KalmanFilter, [2, 1], {}),
    ("KalmanFilter.predict", lambda u: stepwise().predict(u), [None], {}),
    ("KalmanFilter.update", lambda z, R: stepwise().update(z, R), [1.0, 0.5], {}),
    ("EmnsCalibration.field", lambda c, p: calibration().field(c, p), [np.zeros(8), [0.0, 0.0, 0.0]], {}),
    ("EmnsCalibration.field_and_gradient", lambda c, p: calibration().field_and_gradient(c, p), [np.zeros(8), [0.0, 0.0, 0.0]], {}),
    ("EmnsCalibration.currents", lambda b, p, m: calibration().currents(b, p, max_current=m), [[0.0, 0.01, 0.0], [0.0, 0.0, 0.0], 8.0], {}),
    (
        "LyapunovController.control",
        lambda p, h, v, kappa, dt: lyapunov().control(p, h, [0.0, 0.0, 0.0], [0, 0, 1.0], [0, 0, 0.0], v, kappa, dt),
        [[0.004, 0.0, 0.0], [0.0, 0.0, 1.0], 0.002, 10.0, 0.1],
        {},
    ),
    ("needle.montecarlo", steer.needle.montecarlo, [2, 1, None], {}),
    ("NeedleModel.filter", lambda y, u: tip_needle().filter(y, u), [NEEDLE_Y, NEEDLE_U], {}),
    ("NeedleModel.em", lambda y, u, n_iter: tip_needle().em(y, u, n_iter=n_iter), [NEEDLE_Y, NEEDLE_U, 2], {}),
    ("CatheterModel.measure", lambda x, u: catheter().measure(x, u), [np.zeros(3), CATHETER_U], {}),
]


def finite(value):
    """Whether every number in a result (arrays, tuples, dicts, objects with arrays) is finite."""
    if isinstance(value, (bool, str, type(None))):
        return True
    if isinstance(value, (int, float, np.number)):
        return bool(np.isfinite(value))
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "fc" or bool(np.all(np.isfinite(value)))
    if isinstance(value, dict):
        return all(finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(finite(v) for v in value)
    return True


@pytest.mark.parametrize("name, function, args, kwargs", ENTRY_POINTS, ids=[e[0] for e in ENTRY_POINTS])
def test_hostile_arguments_give_a_result_or_a_clear_error(name, function, args, kwargs):
    assert finite(function(*args, **kwargs)), f"{name}: the valid call gave a non-finite result"
    failures = []
    for position in range(len(args)):
        for label, value in HOSTILE:
            call = list(args)
            call[position] = value
            try:
                result = function(*call, **kwargs)
            except (steer.SteerError, ValueError, TypeError) as error:
                text = str(error)
                generic = "can't convert negative int to unsigned" in text or not text.strip()
                if generic:
                    failures.append(f"{name} argument {position} = {label}: {type(error).__name__}: {text!r}")
                continue
            except BaseException as error:  # noqa: BLE001 - a panic is a BaseException
                failures.append(f"{name} argument {position} = {label}: {type(error).__name__}: {error}")
                continue
            if not finite(result):
                failures.append(f"{name} argument {position} = {label}: a non-finite result")
    assert not failures, "\n".join(failures)
