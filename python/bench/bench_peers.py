"""steer against its Python peers, in one process on the same data: pykalman's EM and
filterpy's Kalman filter step. Prints one JSON object (medians, seconds, and the ratios).

Run: python python/bench/bench_peers.py [--quick]
(--quick: T = 10^3 instead of 10^4 for EM, for a smoke run)
"""

import json
import statistics
import sys
import time

import numpy as np
from filterpy.kalman import KalmanFilter as FilterpyKalmanFilter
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


def main():
    steps = 1000 if "--quick" in sys.argv else 10_000
    em_ours, em_peer = bench_em(steps)
    kf_ours, kf_peer = bench_kalman_step()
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
