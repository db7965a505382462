"""steer against its Python peers, in one process on the same data: pykalman's EM, filterpy's
Kalman filter steps, and the cart-pole's observed control against the Rust example (as Python
callables, and traced). Prints one JSON object (medians, seconds, and the ratios).

Run: python python/bench/bench_peers.py [--quick]
(--quick: T = 10^3 instead of 10^4 for EM, for a smoke run)
"""

import json
import math
import statistics
import sys
import time

import numpy as np
from filterpy.kalman import KalmanFilter as FilterpyKalmanFilter
from filterpy.kalman import MerweScaledSigmaPoints as FilterpyPoints
from filterpy.kalman import UnscentedKalmanFilter as FilterpyUKF
from pykalman import KalmanFilter as PykalmanKalmanFilter

import steer


def timed(f, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def em_data(steps):
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    truth = steer.LinearGaussian(A, H, np.diag([1e-3, 1e-4]), [[0.5]], [0.0, 0.0], np.eye(2))
    _, y = truth.sample(steps, random_state=1)
    return A, H, y


def bench_em(steps):
    A, H, y = em_data(steps)
    start = dict(Q=np.eye(2) * 1e-2, R=[[1.0]], m0=[0.0, 0.0], P0=np.eye(2))
    em_vars = ["transition_covariance", "observation_covariance"]

    def ours():
        steer.LinearGaussian(A, H, start["Q"], start["R"], start["m0"], start["P0"]).em(y, n_iter=10, em_vars=em_vars)

    def peer():
        PykalmanKalmanFilter(
            transition_matrices=A,
            observation_matrices=H,
            transition_covariance=start["Q"],
            observation_covariance=start["R"],
            initial_state_mean=start["m0"],
            initial_state_covariance=start["P0"],
        ).em(y, n_iter=10, em_vars=em_vars)

    return timed(ours, 5), timed(peer, 1)


def configure(kf):
    kf.x = np.array([[0.0], [0.0], [0.0], [0.0]])
    kf.F = np.array([[1, 0, 0.1, 0], [0, 1, 0, 0.1], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    kf.Q = np.eye(4) * 1e-3
    kf.R = np.eye(2) * 0.1
    return kf


def bench_kalman_step(steps=5000):
    zs = np.random.default_rng(2).normal(size=(steps, 2))

    def run(kf):
        def go():
            for z in zs:
                kf.predict()
                kf.update(z)
        return go

    ours = timed(run(configure(steer.KalmanFilter(4, 2))), 3) / steps
    peer = timed(run(configure(FilterpyKalmanFilter(4, 2))), 3) / steps
    return ours, peer


DT = 0.1
F_CV = np.array([[1, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1]], dtype=float)
H_CV = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])


def fx(x, dt):
    return F_CV @ x


def hx(x):
    return np.array([x[0], x[2]])


def bench_ukf_step(steps=2000):
    """filterpy's documentation model (4-state constant velocity, position sensor)."""
    zs = np.random.default_rng(3).normal(size=(steps, 2))

    def configure_ukf(kf):
        kf.x = np.array([-1.0, 1.0, -1.0, 1.0])
        kf.P *= 0.2
        kf.R = np.eye(2) * 0.01
        kf.Q = np.eye(4) * 1e-4
        return kf

    def run(kf):
        def go():
            for z in zs:
                kf.predict()
                kf.update(z)
        return go

    points = steer.MerweScaledSigmaPoints(4, 0.1, 2.0, -1.0)
    callables = configure_ukf(steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx, points=points))
    matrices = configure_ukf(steer.UnscentedKalmanFilter(4, 2, DT, hx=H_CV, fx=F_CV, points=points))
    peer = configure_ukf(FilterpyUKF(4, 2, DT, hx=hx, fx=fx, points=FilterpyPoints(4, 0.1, 2.0, -1.0)))
    batch = configure_ukf(steer.UnscentedKalmanFilter(4, 2, DT, hx=H_CV, fx=F_CV, points=points))
    traced = configure_ukf(steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx, points=points, trace=True))
    traced_batch = configure_ukf(steer.UnscentedKalmanFilter(4, 2, DT, hx=hx, fx=fx, points=points,
                                                             trace=True))
    return (
        timed(run(callables), 3) / steps,
        timed(run(matrices), 3) / steps,
        timed(lambda: batch.batch_filter(zs), 3) / steps,
        timed(run(peer), 3) / steps,
        timed(run(traced), 3) / steps,
        timed(lambda: traced_batch.batch_filter(zs), 3) / steps,
    )


def bench_callable_model(steps=2000):
    """What Python callables cost: the EKF of a 2-state linear model given as callables
    (with Jacobians, and by central differences) against the same model in LinearGaussian."""
    A = np.array([[1.0, 0.1], [-0.05, 0.98]])
    H = np.array([[1.0, 0.0]])
    Q, R = np.eye(2) * 1e-3, np.array([[0.04]])
    kf = steer.LinearGaussian(A, H, Q, R, [1.0, 0.0], np.eye(2))
    _, y = kf.sample(steps, random_state=1)
    with_jacobians = steer.Model(lambda x, u, p, t: A @ x, lambda x, u, p, t: H @ x, 2, 1, Q, R, [1.0, 0.0], np.eye(2),
                                 jacobian_f=lambda x, u, p, t: A, jacobian_h=lambda x, u, p, t: H)
    differenced = steer.Model(lambda x, u, p, t: A @ x, lambda x, u, p, t: H @ x, 2, 1, Q, R, [1.0, 0.0], np.eye(2))
    traced = steer.Model(lambda x, u, p, t: A @ x, lambda x, u, p, t: H @ x, 2, 1, Q, R, [1.0, 0.0], np.eye(2),
                         trace=True)
    return (
        timed(lambda: with_jacobians.filter(y), 3) / steps,
        timed(lambda: differenced.filter(y), 3) / steps,
        timed(lambda: kf.filter(y), 5) / steps,
        timed(lambda: traced.filter(y), 5) / steps,
    )


# The paper's cart-pole (steer::apps::observed::CartPole): m_c = 0.25 kg, m_p = 0.2 kg, l = 0.45 m,
# d_v = 0.05 N·s/m, d_ω = 0.015 N·m·s/rad; RK4 in 5 substeps over Δt = 0.05 s, the force
# reparametrized smoothly into ±10 N; cost diag(1000, 1, 300, 25) on (x, v, θ wrapped, ω) in
# the gradient mode (α = 1e3), rate weight 20: the Rust example's problem (benches/observed.rs).
MC, MP, LP, DV, DW, GRAV = 0.25, 0.2, 0.45, 0.05, 0.015, 9.81


def cartpole_derivative(v, th, w, force, sin=math.sin, cos=math.cos):
    """Plain floats and math: scalar numpy arithmetic would cost about 10× more. Tracing
    passes numpy's sin and cos, which it records."""
    sn, cs = sin(th), cos(th)
    den = (sn * sn * MP + MC) * LP
    acc = (force * LP - v * DV * LP - w * w * sn * MP * LP * LP + sn * cs * MP * GRAV * LP - w * cs * DW) / den
    alpha = (cs * acc * MP * LP + sn * MP * GRAV * LP - w * DW) / (MP * LP * LP)
    return v, acc, w, alpha


def cartpole_step(x, u, p, t):
    force = 10.0 * math.tanh(float(u[0]) / 10.0)
    h = 0.05 / 5
    s = [float(v) for v in x]
    for _ in range(5):
        k1 = cartpole_derivative(s[1], s[2], s[3], force)
        m = [s[i] + 0.5 * h * k1[i] for i in range(4)]
        k2 = cartpole_derivative(m[1], m[2], m[3], force)
        m = [s[i] + 0.5 * h * k2[i] for i in range(4)]
        k3 = cartpole_derivative(m[1], m[2], m[3], force)
        m = [s[i] + h * k3[i] for i in range(4)]
        k4 = cartpole_derivative(m[1], m[2], m[3], force)
        s = [s[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]
    return s


CARTPOLE_W = np.array([1000.0, 1.0, 300.0, 25.0])


def cartpole_cost_derivatives(x, u, k, t):
    chi = x.copy()
    chi[2] -= np.round(chi[2] / (2 * np.pi)) * 2 * np.pi
    gradient = np.concatenate([2 * CARTPOLE_W * chi, [0.0]])
    hessian = np.diag(np.concatenate([2 * CARTPOLE_W, [0.0]]))
    return gradient, hessian


def bench_cartpole():
    oc = steer.ObservedControl(cartpole_step, 4, 1, 0.05, [[20.0]],
                               cost_derivatives=cartpole_cost_derivatives, alpha=1e3)
    x = np.array([0.1, 0.5, 2.5, 3.0])
    u = oc.solve(x, [1.0], horizon=100)["u"][0]
    return timed(lambda: oc.solve(x, [1.0], horizon=100), 5), u


def traceable_cartpole_derivative(s, force):
    """The same dynamics in numpy's functions, so that steer.trace can record them."""
    return np.array(cartpole_derivative(s[1], s[2], s[3], force, np.sin, np.cos))


def traceable_cartpole_step(x, u, p, t):
    """cartpole_step written for tracing: numpy's functions, no float()."""
    force = 10.0 * np.tanh(u[0] / 10.0)
    h = 0.05 / 5
    s = x
    for _ in range(5):
        k1 = traceable_cartpole_derivative(s, force)
        k2 = traceable_cartpole_derivative(s + 0.5 * h * k1, force)
        k3 = traceable_cartpole_derivative(s + 0.5 * h * k2, force)
        k4 = traceable_cartpole_derivative(s + h * k3, force)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def cartpole_stage_cost(x, u, k, t):
    """The cost whose derivatives cartpole_cost_derivatives gives, as one number."""
    chi = np.array([x[0], x[1], x[2] - np.round(x[2] / (2 * np.pi)) * 2 * np.pi, x[3]])
    return np.sum(CARTPOLE_W * chi * chi)


def traced_cartpole():
    return steer.ObservedControl(traceable_cartpole_step, 4, 1, 0.05, [[20.0]],
                                 stage_cost=cartpole_stage_cost, alpha=1e3, trace=True)


def bench_cartpole_traced():
    start = time.perf_counter()
    oc = traced_cartpole()
    traced_in = time.perf_counter() - start
    x = np.array([0.1, 0.5, 2.5, 3.0])
    u = oc.solve(x, [1.0], horizon=100)["u"][0]
    return timed(lambda: oc.solve(x, [1.0], horizon=100), 21), u, traced_in


def bench_cartpole_rust():
    """The Rust example's solve, timed in this process (median of 21; steer._native)."""
    seconds, _ = steer._native.cartpole_rust_solve(100, 21)
    return seconds


def main():
    steps = 1000 if "--quick" in sys.argv else 10_000
    em_ours, em_peer = bench_em(steps)
    kf_ours, kf_peer = bench_kalman_step()
    ukf_callables, ukf_matrices, ukf_batch, ukf_peer, ukf_traced, ukf_traced_batch = bench_ukf_step()
    model_jac, model_fd, model_native, model_traced = bench_callable_model()
    cartpole_s, cartpole_u = bench_cartpole()
    traced_s, traced_u, tracing_s = bench_cartpole_traced()
    cartpole_rust_s = bench_cartpole_rust()
    print(
        json.dumps(
            {
                "em_q_r_10_iterations": {
                    "T": steps,
                    "steer_s": em_ours,
                    "pykalman_s": em_peer,
                    "ratio": em_peer / em_ours,
                    "target_ratio": 300,
                },
                "ukf_predict_update_4_states_2_outputs": {
                    "steer_callables_s": ukf_callables,
                    "steer_matrices_s": ukf_matrices,
                    "steer_matrices_batch_filter_s": ukf_batch,
                    "filterpy_s": ukf_peer,
                    "ratio_callables": ukf_peer / ukf_callables,
                    "ratio_matrices": ukf_peer / ukf_matrices,
                    "ratio_matrices_batch_filter": ukf_peer / ukf_batch,
                    "steer_traced_s": ukf_traced,
                    "steer_traced_batch_filter_s": ukf_traced_batch,
                    "ratio_traced": ukf_peer / ukf_traced,
                    "ratio_traced_batch_filter": ukf_peer / ukf_traced_batch,
                    "target_ratio": 100,
                },
                "ekf_step_of_a_callable_model_2_states": {
                    "with_jacobians_s": model_jac,
                    "central_differences_s": model_fd,
                    "same_model_in_rust_s": model_native,
                    "traced_s": model_traced,
                },
                "observed_control_cartpole_n100_callables": {
                    "steer_s": cartpole_s,
                    "first_control_n": cartpole_u,
                    "rust_example_s": cartpole_rust_s,
                    "labs_python_s": 72e-3,
                    "ratio_to_rust": cartpole_s / cartpole_rust_s,
                    "target_ratio_to_rust": 10,
                },
                "observed_control_cartpole_n100_traced": {
                    "steer_s": traced_s,
                    "first_control_n": traced_u,
                    "tracing_once_s": tracing_s,
                    "rust_example_s": cartpole_rust_s,
                    "labs_python_s": 72e-3,
                    "ratio_to_rust": traced_s / cartpole_rust_s,
                    "target_ratio_to_rust": 10,
                },
                "kalman_predict_update_4_states_2_outputs": {
                    "steer_s": kf_ours,
                    "filterpy_s": kf_peer,
                    "ratio": kf_peer / kf_ours,
                },
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
