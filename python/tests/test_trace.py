"""steer.trace: a function recorded once and run in Rust. The references are independent
computations: the same function evaluated by Python and numpy on floats (values), central
differences of numpy on floats (derivatives), steer's Rust CartPole with its own dual numbers
(the cart-pole's first control), and the dense least-squares MPC of test_observed_control."""

import pathlib
import sys

import numpy as np
import pytest

import steer
from steer.tracing import trace

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))
import bench_peers  # noqa: E402

F_LAYOUT = [("x", 4), ("u", 1), ("p", 0), ("t", None)]

UNARY = {
    "sin": (np.sin, 0.7), "cos": (np.cos, 0.7), "tan": (np.tan, 0.7),
    "arcsin": (np.arcsin, 0.3), "arccos": (np.arccos, 0.3), "arctan": (np.arctan, 0.7),
    "sinh": (np.sinh, 0.7), "cosh": (np.cosh, 0.7), "tanh": (np.tanh, 0.7),
    "arcsinh": (np.arcsinh, 0.7), "arccosh": (np.arccosh, 1.7), "arctanh": (np.arctanh, 0.3),
    "exp": (np.exp, 0.7), "expm1": (np.expm1, 0.7), "log": (np.log, 0.7),
    "log1p": (np.log1p, 0.7), "log2": (np.log2, 0.7), "log10": (np.log10, 0.7),
    "sqrt": (np.sqrt, 0.7), "cbrt": (np.cbrt, 0.7), "abs": (np.abs, -0.7),
    "square": (np.square, -0.7), "neg": (np.negative, 0.7),
    "power 3": (lambda v: v ** 3, 0.7), "power 2.5": (lambda v: v ** 2.5, 0.7),
    "power -1": (lambda v: v ** -1, 0.7), "constant first": (lambda v: 2.0 / v - 3.0 ** v, 0.7),
}

BINARY = {
    "add": (np.add, (0.7, -0.4)), "subtract": (np.subtract, (0.7, -0.4)),
    "multiply": (np.multiply, (0.7, -0.4)), "divide": (np.divide, (0.7, -0.4)),
    "power": (np.power, (0.7, 1.3)), "arctan2": (np.arctan2, (0.7, -0.4)),
    "hypot": (np.hypot, (0.7, -0.4)),
}


def central_differences(g, x, step=1e-6):
    x = np.asarray(x, dtype=float)
    columns = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = step
        columns.append((np.atleast_1d(g(x + e)) - np.atleast_1d(g(x - e))) / (2 * step))
    return np.array(columns).T


@pytest.mark.parametrize("name", sorted(UNARY))
def test_each_unary_operation_matches_numpy_and_its_differences(name):
    g, at = UNARY[name]
    tape = trace(lambda v: np.array([g(v[0])]), name, [("v", 1)], 1)
    assert tape([at])[0] == pytest.approx(float(g(at)), rel=1e-15, abs=1e-15)
    want = central_differences(lambda v: g(v[0]), [at])
    assert np.allclose(tape.jacobian([at]), want, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("name", sorted(BINARY))
def test_each_binary_operation_matches_numpy_and_its_differences(name):
    g, at = BINARY[name]
    tape = trace(lambda v: np.array([g(v[0], v[1])]), name, [("v", 2)], 1)
    assert tape(list(at))[0] == pytest.approx(float(g(*at)), rel=1e-15, abs=1e-15)
    want = central_differences(lambda v: g(v[0], v[1]), at)
    assert np.allclose(tape.jacobian(list(at)), want, rtol=1e-8, atol=1e-9)


def test_rounding_is_piecewise_constant():
    tape = trace(lambda v: np.array([np.round(v[0]), np.floor(v[0]), np.ceil(v[0]), round(v[0])]),
                 "rounding", [("v", 1)], 4)
    assert tape([2.5]) == [2.0, 2.0, 3.0, 2.0]  # numpy and Python round half to even
    assert tape([-1.2]) == [-1.0, -2.0, -1.0, -1.0]
    assert tape.jacobian([2.3]) == [[0.0], [0.0], [0.0], [0.0]]


def test_the_traced_cart_pole_step_is_the_python_one():
    """The traced numpy step against the plain-float Python step of the bench, and its
    Jacobian against central differences of that plain-float step."""
    tape = trace(bench_peers.traceable_cartpole_step, "f", F_LAYOUT, 4)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x, u = rng.normal(size=4), rng.normal(size=1) * 5
        want = bench_peers.cartpole_step(x, u, [], 0.0)
        assert np.allclose(tape([*x, *u, 0.0]), want, rtol=1e-14, atol=1e-14)
        jac = np.array(tape.jacobian([*x, *u, 0.0]))
        numeric = central_differences(lambda v: np.array(bench_peers.cartpole_step(v[:4], v[4:], [], 0.0)),
                                      [*x, *u])
        assert np.allclose(jac[:, :5], numeric, rtol=1e-6, atol=1e-7)


def test_the_traced_cart_pole_is_the_rust_example():
    """Traced f and stage cost against steer's Rust CartPole and CartPoleCost (compiled, their
    own dual numbers): the same first control at N = 100, to rounding."""
    u = bench_peers.traced_cartpole().solve(np.array([0.1, 0.5, 2.5, 3.0]), [1.0], horizon=100)["u"][0]
    _, rust_u = steer._native.cartpole_rust_solve(100, 1)
    assert abs(u - rust_u) < 1e-10


def test_a_traced_linear_model_is_the_dense_least_squares_mpc():
    import test_observed_control as linear

    reference = np.array([linear.step_reference(k) for k in range(200)])
    oc = steer.ObservedControl(lambda x, u, p, t: linear.A @ x + linear.B @ u, 2, 1, linear.DT,
                               [[linear.RATE]], weight=linear.W, reference=reference, trace=True)
    x0, u_last = np.array([0.3, -0.2]), 0.25
    for n in [1, 20]:
        want = linear.dense_mpc(x0, u_last, n)
        assert abs(oc.solve(x0, [u_last], horizon=n)["u"][0] - want) < 1e-8 * max(abs(want), 1.0)


def test_parameters_and_time_are_traced_arguments():
    tape = trace(lambda x, u, p, t: x * p[0] + u[0] * t, "f", [("x", 1), ("u", 1), ("p", 1), ("t", None)], 1)
    assert tape([2.0, 3.0, 0.5, 4.0]) == [2.0 * 0.5 + 3.0 * 4.0]
    oc = steer.ObservedControl(lambda x, u, p, t: x * p[0] + 0.1 * u, 1, 1, 0.1, [[1e-3]], params=[1.0],
                               stage_cost=lambda x, u, k, t: (x[0] - 1.0) ** 2, trace=True)
    assert oc.solve([0.0], [0.0], horizon=20)["u"][0] > 0


def test_what_cannot_be_traced_is_refused_with_a_reason():
    def branches(x, u, p, t):
        return x if x[0] > 0 else -x

    def converts(x, u, p, t):
        import math
        return np.array([math.sin(x[0]), x[1], x[2], x[3]])

    def indexes(x, u, p, t):
        table = [1.0, 2.0]
        return np.array([table[x[0]], x[1], x[2], x[3]])

    for f, match in [(branches, "compares"), (converts, "converts a traced value to a float"),
                     (indexes, "indexes with a traced value")]:
        with pytest.raises(steer.TraceError, match=match):
            trace(f, "f", F_LAYOUT, 4)
    with pytest.raises(steer.TraceError, match="returned 3 values, expected 4"):
        trace(lambda x, u, p, t: x[:3], "f", F_LAYOUT, 4)
    with pytest.raises(steer.TraceError, match="expected one number"):
        steer.ObservedControl(lambda x, u, p, t: x, 1, 1, 0.1, [[1.0]],
                              stage_cost=lambda x, u, k, t: np.array([x[0], u[0]]))
    assert issubclass(steer.TraceError, steer.SteerError)


def test_traced_options_are_checked():
    with pytest.raises(steer.SteerError, match="leave jacobian_f out"):
        steer.ObservedControl(lambda x, u, p, t: x, 1, 1, 0.1, [[1.0]], trace=True,
                              jacobian_f=lambda x, u, p, t: (np.eye(1), np.zeros((1, 1))),
                              stage_cost=lambda x, u, k, t: x[0] ** 2)
    with pytest.raises(steer.SteerError, match="one of weight"):
        steer.ObservedControl(lambda x, u, p, t: x, 1, 1, 0.1, [[1.0]], weight=np.eye(2),
                              reference=np.zeros(2), stage_cost=lambda x, u, k, t: x[0] ** 2)
    wrong = trace(lambda x, u, p, t: x, "f", [("x", 2), ("u", 1), ("p", 0), ("t", None)], 2)
    with pytest.raises(steer.SteerError, match="expected 3 .x, u, p, t. and 1"):
        steer.ObservedControl(wrong, 1, 1, 0.1, [[1.0]], stage_cost=lambda x, u, k, t: x[0] ** 2)
    with pytest.raises(steer.SteerError, match="not earlier"):
        steer._native.Tape("f", 1, [("add", 0, 1, 0.0)], [0])
    with pytest.raises(steer.SteerError, match="unknown operation `erf`"):
        steer._native.Tape("f", 1, [("input", 0, 0, 0.0), ("erf", 0, 0, 0.0)], [1])


def test_a_non_finite_result_names_the_function_and_output():
    oc = steer.ObservedControl(lambda x, u, p, t: np.array([np.log(x[0]) + u[0]]), 1, 1, 0.1, [[1.0]],
                               stage_cost=lambda x, u, k, t: x[0] ** 2, trace=True)
    with pytest.raises(steer.SteerError, match="f's output 0 is NaN"):
        oc.solve([-1.0], [0.0], horizon=5)


def test_products_with_zeros_and_ones_of_a_constant_matrix_are_dropped():
    """F @ x with a constant F records every entry's product; the tape keeps only the entries
    that change a value. The reference: numpy on floats and central differences."""
    dt = 0.1
    F = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=float)
    tape = trace(lambda x, t: F @ x + 0.0 * t, "fx", [("x", 4), ("t", None)], 4)
    assert len(tape) <= 10, repr(tape)  # 4 inputs, the constant dt, 2 products, 2 sums: not 36
    x = [0.3, -1.2, 2.0, 0.7, 5.0]
    np.testing.assert_allclose(tape(x), F @ np.array(x[:4]), rtol=1e-15, atol=0)
    jac = np.array(tape.jacobian(x))
    np.testing.assert_allclose(jac[:, :4], F, rtol=0, atol=0)
    np.testing.assert_allclose(jac[:, 4], 0.0, rtol=0, atol=0)
    # x·0 + 0.5 folds to the constant 0.5, its sine to a constant: input, constant, product
    folded = trace(lambda x, t: np.sin(x[0] * 0 + 0.5) * x[0], "g", [("x", 1), ("t", None)], 1)
    assert len(folded) == 3, repr(folded)
    assert abs(folded([2.0, 0.0])[0] - 2.0 * np.sin(0.5)) < 1e-15
    assert abs(folded.jacobian([2.0, 0.0])[0][0] - np.sin(0.5)) < 1e-15
    # an output that is an input, and two outputs that are one node
    same = trace(lambda x, t: np.array([x[0] * 1.0, x[0] + 0.0, x[1] / 1.0 - 0.0]), "g",
                 [("x", 2), ("t", None)], 3)
    assert len(same) == 2 and same([3.0, 4.0, 0.0]) == [3.0, 3.0, 4.0]
