//! Small helpers to slice 3-vectors out of state vectors and write them back.

use nalgebra::{SVector, Vector3};
use steer_framework::{ModelError, Scalar};

/// The 3-vector starting at index `start` (caller guarantees `start + 3 <= N`).
pub(crate) fn get3<D: Scalar, const N: usize>(v: &SVector<D, N>, start: usize) -> Vector3<D> {
    Vector3::new(v[start], v[start + 1], v[start + 2])
}

/// Writes a 3-vector at index `start` (caller guarantees `start + 3 <= N`).
pub(crate) fn set3<D: Scalar, const N: usize>(v: &mut SVector<D, N>, start: usize, w: &Vector3<D>) {
    v[start] = w[0];
    v[start + 1] = w[1];
    v[start + 2] = w[2];
}

/// Fails unless a state of size `nx` has at least `needed` components.
pub(crate) fn require_states(
    what: &'static str,
    nx: usize,
    needed: usize,
) -> Result<(), ModelError> {
    if nx < needed {
        Err(ModelError::Dimension {
            what,
            expected: needed,
            got: nx,
        })
    } else {
        Ok(())
    }
}

/// `(h × B) × h`: the component of `B` perpendicular to `h`, scaled by `|h|²`. Exactly
/// orthogonal to `h`, so it never changes `|h|` (see docs/decisions/0002-needle-normalization.md).
pub(crate) fn perpendicular_part<D: Scalar>(h: &Vector3<D>, b: &Vector3<D>) -> Vector3<D> {
    h.cross(b).cross(h)
}

/// The unit-norm stabilizing term `λ h (1 − |h|²)`.
pub(crate) fn normalization<D: Scalar>(h: &Vector3<D>, gain: f64) -> Vector3<D> {
    h * ((D::one() - h.dot(h)) * gain)
}
