"""Seeded data shared by the tests."""

import numpy as np
import pytest


@pytest.fixture
def cv2():
    """A 2-state constant-velocity model observed in position, and 300 steps drawn from it
    with 10 % of the rows missing (seeded)."""
    rng = np.random.default_rng(20261215)
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = np.array([[0.02, 0.005], [0.005, 0.01]])
    R = np.array([[0.5]])
    m0, P0 = np.array([0.0, 1.0]), np.eye(2)
    x = rng.multivariate_normal(m0, P0)
    ys = []
    for _ in range(300):
        ys.append(H @ x + rng.multivariate_normal([0.0], R))
        x = A @ x + rng.multivariate_normal([0.0, 0.0], Q)
    y = np.array(ys)
    y[rng.random(300) < 0.1] = np.nan
    return dict(A=A, H=H, Q=Q, R=R, m0=m0, P0=P0), y
