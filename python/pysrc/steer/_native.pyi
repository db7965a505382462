"""Type stubs of steer's compiled module (steer._native); the public names are re-exported by
``steer`` and documented there."""

from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, Union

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

class Model:
    """x[k+1] = f(x, u, p, t) + w, y[k] = h(x, u, p, t) + v, with Python callables."""

    def __init__(
        self,
        f: Union[Callable[..., ArrayLike], "Tape"],
        h: Union[Callable[..., ArrayLike], "Tape"],
        n_states: int,
        n_outputs: int,
        Q: ArrayLike,
        R: ArrayLike,
        m0: ArrayLike,
        P0: ArrayLike,
        *,
        params: Optional[ArrayLike] = None,
        dt: float = 1.0,
        jacobian_f: Optional[Callable[..., ArrayLike]] = None,
        jacobian_h: Optional[Callable[..., ArrayLike]] = None,
        n_inputs: int = 0,
    ) -> None: ...
    def filter(
        self, X: ArrayLike, *, u: Optional[ArrayLike] = None, method: str = "ekf",
        alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0,
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def smooth(
        self, X: ArrayLike, *, u: Optional[ArrayLike] = None, method: str = "ekf", lag_one: bool = False,
        alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0,
    ) -> Tuple[NDArray[np.float64], ...]: ...
    def loglikelihood(self, X: ArrayLike, *, u: Optional[ArrayLike] = None, method: str = "ekf") -> float: ...
    def em(
        self, X: ArrayLike, n_iter: int = 10, em_vars: Optional[Sequence[str]] = None, *, u: Optional[ArrayLike] = None,
        params_cov: Optional[ArrayLike] = None,
    ) -> "Model": ...
    params: list[float]
    em_params: list[list[float]]
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    m0: NDArray[np.float64]
    P0: NDArray[np.float64]
    em_loglikelihoods: list[float]
    em_outcome: Optional[dict[str, Any]]

class NeedleModel:
    """A bundled needle plant ("magnetic", "bicycle", "tip") and its named sensors."""

    def __init__(
        self,
        plant: str,
        sensors: Mapping[str, Tuple[str, ArrayLike]],
        Q: ArrayLike,
        m0: ArrayLike,
        P0: ArrayLike,
        *,
        kappa: float,
        dt: float,
        process_noise: str = "per_second",
        normalization_gain: float = 1.0,
    ) -> None: ...
    def filter(
        self, observations: Union[ArrayLike, Mapping[str, ArrayLike]], u: ArrayLike, *, method: str = "ekf",
        alpha: float = 1.0, beta: float = 2.0, kappa_sigma: float = 0.0,
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def smooth(
        self, observations: Union[ArrayLike, Mapping[str, ArrayLike]], u: ArrayLike, *, method: str = "ekf",
        lag_one: bool = False, alpha: float = 1.0, beta: float = 2.0, kappa_sigma: float = 0.0,
    ) -> Tuple[NDArray[np.float64], ...]: ...
    def loglikelihood(
        self, observations: Union[ArrayLike, Mapping[str, ArrayLike]], u: ArrayLike, *, method: str = "ekf"
    ) -> float: ...
    def em(
        self, observations: Union[ArrayLike, Mapping[str, ArrayLike]], u: ArrayLike, n_iter: int = 100,
        em_vars: Optional[Sequence[str]] = None, *, tolerance: float = 1e-3,
        kappa_variance: Optional[float] = None, q_structure: str = "full", r_structure: str = "full",
    ) -> "NeedleModel": ...
    def simulate(self, x0: ArrayLike, u: ArrayLike) -> NDArray[np.float64]: ...
    def measure(self, states: ArrayLike) -> dict[str, NDArray[np.float64]]: ...
    def set_r(self, sensor: str, r: ArrayLike) -> None: ...
    plant: str
    state_names: list[str]
    input_names: list[str]
    parameter_name: str
    sensor_names: list[str]
    dt: float
    kappa: float
    Q: NDArray[np.float64]
    R: dict[str, NDArray[np.float64]]
    m0: NDArray[np.float64]
    P0: NDArray[np.float64]
    em_loglikelihoods: list[float]
    em_kappa: list[float]
    em_outcome: Optional[dict[str, Any]]

class CatheterModel:
    """The magnetic catheter's disturbance (a random walk) seen through its tip position."""

    def __init__(
        self,
        Q: ArrayLike,
        R: ArrayLike,
        m0: ArrayLike,
        P0: ArrayLike,
        *,
        dt: float,
        disturbance: str = "tip_offset",
        ei: Optional[float] = None,
        dipole: Optional[float] = None,
        magnet_length_mm: float = 0.0,
        gravity: bool = True,
        model: str = "kirchhoff",
        base_dir: Tuple[float, float, float] = (1.0, 0.0, 0.0),
        steps: int = 50,
    ) -> None: ...
    def filter(self, y: ArrayLike, u: ArrayLike, *, method: str = "ekf") -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def smooth(self, y: ArrayLike, u: ArrayLike, *, method: str = "ekf") -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def loglikelihood(self, y: ArrayLike, u: ArrayLike) -> float: ...
    def em(self, y: ArrayLike, u: ArrayLike, n_iter: int = 10, em_vars: Optional[Sequence[str]] = None) -> "CatheterModel": ...
    def measure(self, d: ArrayLike, u: ArrayLike) -> NDArray[np.float64]: ...
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    m0: NDArray[np.float64]
    P0: NDArray[np.float64]
    em_loglikelihoods: list[float]
    em_outcome: Optional[dict[str, Any]]

class EmnsCalibration:
    """An eMNS coil array from its calibration file (MPEM; m, T, A)."""

    def __init__(self, path: str) -> None: ...
    @staticmethod
    def from_yaml(text: str, origin: str = "inline") -> "EmnsCalibration": ...
    system_name: str
    coil_names: list[str]
    workspace: Optional[list[list[float]]]
    repairs: list[str]
    def field(self, currents: ArrayLike, position: ArrayLike, with_offset: bool = True) -> NDArray[np.float64]: ...
    def field_and_gradient(
        self, currents: ArrayLike, position: ArrayLike, with_offset: bool = True
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def actuation(self, position: ArrayLike) -> NDArray[np.float64]: ...
    def currents(
        self, field: ArrayLike, position: ArrayLike, *, gradient: Union[None, str, ArrayLike] = None,
        max_current: float = 8.0, fit: Optional[float] = None,
    ) -> dict[str, Any]: ...

class Tape:
    """A function traced by steer.trace: its operations, run in Rust on floats or dual numbers."""

    def __init__(
        self, name: str, inputs: int, nodes: list[Tuple[str, int, int, float]], outputs: list[int],
        layout: Optional[list[Tuple[str, Optional[int]]]] = None,
    ) -> None: ...
    def __len__(self) -> int: ...
    def __call__(self, inputs: list[float]) -> list[float]: ...
    def jacobian(self, inputs: list[float]) -> list[list[float]]: ...

class ObservedControl:
    """Observed control of x[k+1] = f(x, u, p, t): quadratic tracking or a stage cost."""

    def __init__(
        self,
        f: Union[Callable[..., ArrayLike], Tape],
        n_states: int,
        n_inputs: int,
        dt: float,
        rate_weight: ArrayLike,
        *,
        params: Optional[ArrayLike] = None,
        jacobian_f: Optional[Callable[..., Tuple[ArrayLike, ArrayLike]]] = None,
        selection: Optional[ArrayLike] = None,
        weight: Optional[ArrayLike] = None,
        reference: Optional[ArrayLike] = None,
        cost_derivatives: Optional[Callable[..., Tuple[ArrayLike, ArrayLike]]] = None,
        stage_cost: Optional[Tape] = None,
        alpha: float = 1e3,
        algorithm: str = "efficient",
        backend: str = "ekf",
    ) -> None: ...
    def solve(self, x0: ArrayLike, u_last: ArrayLike, horizon: int = 100, t0: float = 0.0) -> dict[str, Any]: ...

class LyapunovController:
    """The thesis's Lyapunov-redesign needle law."""

    def __init__(
        self, total_time: float, *, alpha: float = 3.0, beta_tilde: float = 4.0, length_scale: float = 0.01,
        const_v: float = 0.5, const_b: float = 1.0, gamma_p: float = 1.0, law: str = "blended",
        guard: bool = True, saturation: Optional[Tuple[float, float, float]] = None,
    ) -> None: ...
    def control(
        self, p: ArrayLike, h: ArrayLike, p_ref: ArrayLike, h_ref: ArrayLike, h_rate_ref: ArrayLike,
        v_ref: float, kappa: float, dt: float,
    ) -> dict[str, Any]: ...

class UnscentedKalmanFilter:
    """filterpy's UnscentedKalmanFilter; fx(x, dt) and hx(x) callables or matrices."""

    def __init__(
        self,
        dim_x: int,
        dim_z: int,
        dt: float,
        hx: Union[Callable[..., ArrayLike], ArrayLike, "Tape"],
        fx: Union[Callable[..., ArrayLike], ArrayLike, "Tape"],
        points: Any,
    ) -> None: ...
    def predict(self, dt: Optional[float] = None, fx: Any = None, **fx_args: Any) -> None: ...
    def update(self, z: Optional[ArrayLike], R: Optional[ArrayLike] = None, hx: Any = None, **hx_args: Any) -> None: ...
    def batch_filter(
        self, zs: ArrayLike, Rs: None = None, dts: Optional[ArrayLike] = None
    ) -> Tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    x: NDArray[np.float64]
    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    y: NDArray[np.float64]
    K: NDArray[np.float64]
    S: NDArray[np.float64]
    log_likelihood: float
    dt: float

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
def needle_identify(data: Optional[str] = None, **options: Any) -> dict[str, Any]: ...
def needle_track(trajectory: str = "cube", **options: Any) -> dict[str, Any]: ...
def catheter_shape(
    length_mm: float = 50.0, field_mt: Tuple[float, float, float] = (0.0, 10.0, 10.0), **options: Any
) -> dict[str, Any]: ...
def catheter_track(**options: Any) -> dict[str, Any]: ...

def cartpole_rust_solve(horizon: int = 100, repeats: int = 21) -> Tuple[float, float]:
    """(median seconds, first control) of the Rust cart-pole example, timed in this process."""
    ...
