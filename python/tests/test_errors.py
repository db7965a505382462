"""Bad input is a SteerError (a ValueError) naming what is wrong, never a crash or a NaN result."""

import numpy as np
import pytest

import steer


def model(**change):
    m = dict(A=np.eye(2), H=[[1.0, 0.0]], Q=np.eye(2) * 0.1, R=[[1.0]], m0=[0.0, 0.0], P0=np.eye(2))
    m.update(change)
    return m


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(Q=-np.eye(2)), "process noise Q is not positive"),
        (dict(R=[[np.nan]]), "not finite"),
        (dict(A=np.ones((2, 3))), "expected a square matrix"),
        (dict(H=[[1.0, 0.0, 0.0]]), "expected (1, 2)"),
        (dict(m0=[0.0]), "expected (2,)"),
        (dict(P0=[[1.0, 2.0], [2.0, 1.0]]), "P0"),
        (dict(A=np.eye(steer.MAX_STATES + 1), Q=np.eye(steer.MAX_STATES + 1)), "1 to 12 states"),
        (dict(A="not a matrix"), "not an array of numbers"),
    ],
)
def test_bad_models_are_refused_with_the_reason(change, words):
    with pytest.raises(steer.SteerError, match=None) as info:
        steer.LinearGaussian(**model(**change))
    assert words in str(info.value), str(info.value)
    assert isinstance(info.value, ValueError)


def test_bad_data_and_options_are_refused():
    kf = steer.LinearGaussian(**model())
    with pytest.raises(steer.SteerError, match="infinite"):
        kf.filter(np.array([[1.0], [np.inf]]))
    with pytest.raises(steer.SteerError, match=r"expected \(T, 1\)"):
        kf.filter(np.ones((3, 2)))
    with pytest.raises(steer.SteerError, match="no control matrix B"):
        kf.filter(np.ones((3, 1)), u=np.ones((2, 1)))
    with pytest.raises(steer.SteerError, match="not estimated by steer"):
        kf.em(np.ones((3, 1)), em_vars=["transition_matrices"])
    with pytest.raises(steer.SteerError, match="unknown"):
        kf.em(np.ones((3, 1)), em_vars=["Qq"])
    controlled = steer.LinearGaussian(**model(), B=[[1.0], [0.0]])
    with pytest.raises(steer.SteerError, match="pass u"):
        controlled.filter(np.ones((3, 1)))
    with pytest.raises(steer.SteerError, match="1 rows, at least 3 needed"):
        controlled.filter(np.ones((4, 1)), u=np.ones((1, 1)))
    with pytest.raises(steer.SteerError, match="invalid"):
        steer.needle.montecarlo(10, shard=(3, 3))
    with pytest.raises(steer.SteerError, match="twice"):
        part = steer.needle.montecarlo(4, shard=(0, 2))
        steer.needle.merge([part, part])


def test_complex_values_are_refused_not_cut_to_their_real_part():
    # numpy casts complex to real with the imaginary part dropped; steer refuses them
    with pytest.raises(steer.SteerError, match="complex values"):
        steer.LinearGaussian(**model(A=np.eye(2) * (1 + 1j)))
    kf = steer.LinearGaussian(**model())
    with pytest.raises(steer.SteerError, match="complex values"):
        kf.filter(np.ones((3, 1)) * 1j)


def test_a_sample_larger_than_memory_is_refused_with_its_limit():
    # sample(10**9) aborted the interpreter allocating it
    kf = steer.LinearGaussian(**model())
    with pytest.raises(steer.SteerError, match="n_timesteps") as info:
        kf.sample(10**9, random_state=0)
    assert "100000000 values" in str(info.value)
    states, observations = kf.sample(10, random_state=0)
    assert states.shape == (10, 2) and observations.shape == (10, 1)


def test_em_vars_as_one_string_is_read_as_one_name():
    # pykalman's em_vars="all" gave "Can't extract `str` to `Vec`"; steer names what it does
    kf = steer.LinearGaussian(**model())
    y = np.zeros((5, 1))
    with pytest.raises(steer.SteerError, match="pykalman.s `all` also estimates the transition and observation matrices"):
        kf.em(y, em_vars="all")
    kf.em(y, n_iter=2, em_vars="Q")


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda kf: kf.sample(-1), "n_timesteps"),
        (lambda kf: kf.sample(3, random_state=-1), "random_state"),
        (lambda kf: kf.em(np.ones((3, 1)), n_iter=-2), "n_iter"),
        (lambda kf: steer.needle.montecarlo(-1), "trajectories"),
        (lambda kf: steer.needle.montecarlo(4, seed=-1), "seed"),
        (lambda kf: steer.needle.montecarlo(4, shard=(-1, 2)), "shard[0]"),
        (lambda kf: steer.needle.montecarlo(2**70), "trajectories"),
    ],
)
def test_negative_or_huge_counts_name_their_argument(call, name):
    # Python's own conversion says only "can't convert negative int to unsigned"
    with pytest.raises(steer.SteerError) as info:
        call(steer.LinearGaussian(**model()))
    assert f"{name} " in str(info.value) and ("non-negative" in str(info.value) or "too large" in str(info.value)), str(info.value)


def test_a_count_that_is_not_an_integer_is_a_type_error_naming_it():
    kf = steer.LinearGaussian(**model())
    with pytest.raises(TypeError, match="n_iter must be an integer, got float"):
        kf.em(np.ones((3, 1)), n_iter=2.5)
    assert kf.sample(np.int64(3))[0].shape == (3, 2)  # numpy's integers are integers


@pytest.mark.parametrize(
    "step, words",
    [
        ("x", "KalmanFilter.predict: x has 3 entries (shape (3,)), expected 2 (dim_x)"),
        ("u", "KalmanFilter.predict: u has 2 entries (shape (2,)), expected 1 (the columns of B, shape (2, 1))"),
        ("z", "KalmanFilter.update: z has 2 entries (shape (2,)), expected 1 (the rows of H, shape (1, 2))"),
    ],
)
def test_stepwise_filter_blames_the_vector_of_the_wrong_size(step, words):
    kf = steer.KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.B = np.array([[0.5], [1.0]])
    with pytest.raises(steer.SteerError) as info:
        if step == "x":
            kf.x = np.zeros(3)
            kf.predict()
        elif step == "u":
            kf.predict(u=np.ones(2))
        else:
            kf.update(np.ones(2))
    assert str(info.value) == words
