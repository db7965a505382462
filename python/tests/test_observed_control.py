"""steer.ObservedControl (a model given by a Python callable) against an independent
computation: the dense least-squares MPC of the same finite horizon, written out in numpy (as
controllers/observed/tests/observed.rs does in Rust). Observed control with quadratic tracking solves
that least-squares problem exactly; its first control agrees within 1e-8."""

import numpy as np
import pytest
from scipy.linalg import expm

import steer

DT = 0.1
M = np.array([[0.0, 1.0, 0.0], [-2.0, -1.0, 1.0], [0.0, 0.0, 0.0]])
E = expm(M * DT)
A, B = E[:2, :2], E[:2, 2:]  # the mass-spring-damper under zero-order hold
W = np.diag([10.0, 1.0, 0.1])
RATE = 0.1


def step_reference(k):
    return np.array([1.0, 0.0, 0.0]) if k >= 5 else np.zeros(3)


def dense_mpc(x0, u_last, n):
    """Least squares over u_0 … u_N of Σ_k ‖z_k − [x_k; u_k]‖²_W + Σ_k ‖u_k − u_{k−1}‖²_R̃."""
    nu = n + 1
    normal, rhs = np.zeros((nu, nu)), np.zeros(nu)
    c = np.array([x0[0], x0[1], 0.0])
    m = np.zeros((3, nu))
    m[2, 0] = 1.0
    for k in range(n + 1):
        normal += m.T @ W @ m
        rhs += m.T @ W @ (step_reference(k) - c)
        if k < n:
            mn = np.zeros((3, nu))
            mn[:2] = A @ m[:2] + B @ m[2:3]
            mn[2, k + 1] = 1.0
            c = np.concatenate([A @ c[:2], [0.0]])
            m = mn
    for k in range(nu):
        normal[k, k] += RATE
        if k == 0:
            rhs[0] += RATE * u_last
        else:
            normal[k - 1, k - 1] += RATE
            normal[k, k - 1] -= RATE
            normal[k - 1, k] -= RATE
    return np.linalg.solve(normal, rhs)[0]


def controller(**extra):
    reference = np.array([step_reference(k) for k in range(200)])
    return steer.ObservedControl(lambda x, u, p, t: A @ x + B @ u, 2, 1, DT, [[RATE]],
                                 weight=W, reference=reference, **extra)


@pytest.mark.parametrize("n", [1, 5, 20, 60])
def test_the_first_control_is_the_dense_least_squares_mpc(n):
    x0, u_last = np.array([0.3, -0.2]), 0.25
    want = dense_mpc(x0, u_last, n)
    exact = controller(jacobian_f=lambda x, u, p, t: (A, B)).solve(x0, [u_last], horizon=n)
    assert abs(exact["u"][0] - want) < 1e-8 * max(abs(want), 1.0)
    assert exact["steps"] == n and exact["plan"].shape == (n + 1, 1)
    differenced = controller().solve(x0, [u_last], horizon=n)
    assert abs(differenced["u"][0] - want) < 1e-6 * max(abs(want), 1.0)
    for algorithm in ["naive", "forward_only"]:
        other = controller(jacobian_f=lambda x, u, p, t: (A, B), algorithm=algorithm).solve(x0, [u_last], horizon=n)
        assert abs(other["u"][0] - want) < 1e-8 * max(abs(want), 1.0), algorithm


def test_bad_problems_are_refused():
    with pytest.raises(steer.SteerError, match="give weight"):
        steer.ObservedControl(lambda x, u, p, t: x, 2, 1, DT, [[RATE]])
    with pytest.raises(steer.SteerError, match="naive, forward_only or efficient"):
        controller(algorithm="fast")
    with pytest.raises(steer.SteerError, match="1 to 8 states"):
        steer.ObservedControl(lambda x, u, p, t: x, 9, 1, DT, [[RATE]], weight=np.eye(10), reference=np.zeros(10))
    with pytest.raises(steer.SteerError, match="expected"):
        controller().solve([0.0, 0.0, 0.0], [0.0])


def test_the_cart_pole_as_callables_is_the_rust_example():
    """The paper's cart-pole written in plain Python (python/bench) against steer's Rust
    CartPole (dual numbers): the first control at N = 100 agrees to the central differences'
    error."""
    import pathlib
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))
    import bench_peers

    oc = steer.ObservedControl(bench_peers.cartpole_step, 4, 1, 0.05, [[20.0]],
                               cost_derivatives=bench_peers.cartpole_cost_derivatives, alpha=1e3)
    python_u = oc.solve(np.array([0.1, 0.5, 2.5, 3.0]), [1.0], horizon=100)["u"][0]
    seconds, rust_u = steer._native.cartpole_rust_solve(100, 1)
    assert abs(python_u - rust_u) < 1e-7 and seconds > 0


def test_a_horizon_past_any_memory_is_refused():
    # solve(horizon=10**8) ran without bound
    with pytest.raises(steer.SteerError, match="horizon"):
        controller().solve([0.3, -0.2], 0.25, horizon=10**8)
