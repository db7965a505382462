//! Whole-number arguments (counts, sizes, seeds) read with messages that name the argument.
//!
//! Python's own conversion of `-1` to an unsigned integer says only "can't convert negative int
//! to unsigned", and pyo3 puts the argument's name in a note that `str(error)` leaves out. Each
//! argument here gets a reader of its own name, used as `#[pyo3(from_py_with = counts::n_iter)]`.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use crate::errors::SteerError;

/// `obj` as a whole number of type `T`, or an error naming `name`: a `TypeError` for a value that
/// is not an integer (numpy's integers are), a `SteerError` (a `ValueError`) for a negative one
/// or one beyond `T`.
pub(crate) fn whole<T: TryFrom<u64>>(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<T> {
    let type_name = || {
        obj.get_type()
            .name()
            .map_or_else(|_| String::from("?"), |n| n.to_string())
    };
    // `__index__` is Python's test for "an integer": float 2.0 is refused, numpy.int64 is not
    let index = obj.call_method0("__index__").map_err(|_| {
        PyTypeError::new_err(format!("{name} must be an integer, got {}", type_name()))
    })?;
    match index.extract::<u64>() {
        Ok(v) => T::try_from(v).map_err(|_| {
            SteerError::new_err(format!("{name} = {v} is too large for this argument"))
        }),
        Err(_) if index.lt(0_i64)? => Err(SteerError::new_err(format!(
            "{name} must be a non-negative integer, got {index}"
        ))),
        Err(_) => Err(SteerError::new_err(format!(
            "{name} = {index} is too large (at most {})",
            u64::MAX
        ))),
    }
}

/// Readers for required whole-number arguments, one per argument name.
macro_rules! required {
    ($($name:ident: $ty:ty),* $(,)?) => {$(
        #[doc = concat!("The argument `", stringify!($name), "`, named in its errors.")]
        pub(crate) fn $name(obj: &Bound<'_, PyAny>) -> PyResult<$ty> {
            whole(stringify!($name), obj)
        }
    )*};
}

/// Readers for whole-number arguments that may be `None`.
macro_rules! optional {
    ($($reader:ident($name:literal): $ty:ty),* $(,)?) => {$(
        #[doc = concat!("The argument `", $name, "` or `None`, named in its errors.")]
        pub(crate) fn $reader(obj: &Bound<'_, PyAny>) -> PyResult<Option<$ty>> {
            if obj.is_none() {
                return Ok(None);
            }
            whole($name, obj).map(Some)
        }
    )*};
}

required!(
    horizon: usize,
    repeats: usize,
    steps: usize,
    n_iter: usize,
    n_timesteps: usize,
    n_states: usize,
    n_outputs: usize,
    n_inputs: usize,
    max_iterations: usize,
    ieks_passes: usize,
    dim_x: usize,
    dim_z: usize,
    trajectories: u64,
    seed: u64,
);

optional!(random_state("random_state"): u64, n("n"): usize, seed_or_none("seed"): u64);

/// `shard = (k, n)` or `None`: the shard's index and the number of shards.
pub(crate) fn shard(obj: &Bound<'_, PyAny>) -> PyResult<Option<(u64, u64)>> {
    if obj.is_none() {
        return Ok(None);
    }
    let (k, n): (Bound<'_, PyAny>, Bound<'_, PyAny>) = obj.extract().map_err(|_| {
        PyTypeError::new_err("shard must be a pair (k, n): shard k of n, counted from 0")
    })?;
    Ok(Some((whole("shard[0]", &k)?, whole("shard[1]", &n)?)))
}
