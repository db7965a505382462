//! Test matrices for the nalgebra-against-faer benchmark (`benches/dense.rs`): the same
//! well-conditioned symmetric positive definite matrix and right-hand sides for both libraries.

/// Entry `(i, j)` of an `n × n` symmetric positive definite matrix: `n` on the diagonal and a
/// smooth, bounded off-diagonal part (diagonally dominant, so its Cholesky factor exists).
///
/// # Example
/// ```
/// let a = steer_dense_bench::spd_entry(3, 1, 1);
/// assert_eq!(a, 3.0 + 0.5);
/// ```
#[must_use]
pub fn spd_entry(n: usize, i: usize, j: usize) -> f64 {
    let d = i.abs_diff(j) as f64;
    let base = 0.5 / (1.0 + d);
    if i == j { n as f64 + base } else { base }
}

/// Entry `(i, j)` of a general `n × m` matrix with entries in `[-1, 1]`.
///
/// # Example
/// ```
/// assert!(steer_dense_bench::general_entry(2, 3).abs() <= 1.0);
/// ```
#[must_use]
pub fn general_entry(i: usize, j: usize) -> f64 {
    ((i * 7 + j * 13) as f64 * 0.37).sin()
}
