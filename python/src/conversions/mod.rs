//! Conversions between Python and Rust: numpy arrays and nalgebra, whole-number arguments with
//! messages that name them, JSON reports as Python objects.

pub(crate) mod arrays;
pub(crate) mod counts;
pub(crate) mod json;
