"""Type stubs of steer's compiled module (steer._native); the public names are re-exported by
``steer`` and documented there."""

from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

MAX_STATES: int

class SteerError(ValueError):
    """An invalid input or a failed computation in steer (the Rust error's message)."""

class LinearGaussian:
    """x[k+1] = A x[k] + B u[k] + b[k] + w, y[k] = H x[k] + d[k] + v; x[0] ~ N(m0, P0)."""

    def __init__(
        self,
        A: ArrayLike,
        H: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        m0: ArrayLike,
        P0: ArrayLike,
        B: Optional[ArrayLike] = None,
        offsets: Optional[Tuple[Optional[ArrayLike], Optional[ArrayLike]]] = None,
        em_vars: Optional[Sequence[str]] = None,
    ) -> None: ...
    def filter(
        self, X: ArrayLike, *, u: Optional[ArrayLike] = None
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def smooth(
        self, X: ArrayLike, *, u: Optional[ArrayLike] = None, lag_one: bool = False
    ) -> Union[
        Tuple[NDArray[np.float64], NDArray[np.float64]],
        Tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    ]: ...
    def loglikelihood(self, X: ArrayLike, *, u: Optional[ArrayLike] = None) -> float: ...
    def em(
        self,
        X: ArrayLike,
        y: Any = None,
        n_iter: int = 10,
        em_vars: Optional[Sequence[str]] = None,
        *,
        u: Optional[ArrayLike] = None,
    ) -> "LinearGaussian": ...
    def sample(
        self,
        n_timesteps: int,
        initial_state: Optional[ArrayLike] = None,
        random_state: Optional[int] = None,
        *,
        u: Optional[ArrayLike] = None,
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    transition_matrices: NDArray[np.float64]
    observation_matrices: NDArray[np.float64]
    transition_covariance: NDArray[np.float64]
    observation_covariance: NDArray[np.float64]
    initial_state_mean: NDArray[np.float64]
    initial_state_covariance: NDArray[np.float64]
    control_matrix: Optional[NDArray[np.float64]]
    transition_offsets: NDArray[np.float64]
    observation_offsets: NDArray[np.float64]
    em_loglikelihoods: list[float]
    em_outcome: Optional[dict[str, Any]]
    dims: Tuple[int, int]

def kalman_predict(
    x: ArrayLike,
    P: ArrayLike,
    F: ArrayLike,
    Q: ArrayLike,
    B: Optional[ArrayLike] = None,
    u: Optional[ArrayLike] = None,
) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def kalman_update(
    x: ArrayLike, P: ArrayLike, z: ArrayLike, H: ArrayLike, R: ArrayLike
) -> Tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    float,
]: ...
def montecarlo(
    trajectories: int, seed: int = 1, shard: Optional[Tuple[int, int]] = None
) -> dict[str, Any]: ...
def montecarlo_merge(summaries: Sequence[str]) -> dict[str, Any]: ...
