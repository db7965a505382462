//! Helpers the plants' test files share.

use nalgebra::Vector3;
use rand::RngExt;
use rand::rngs::StdRng;

/// A random unit vector, uniform on the sphere (rejection from the unit ball's shell
/// 0.1 < |v| < 1).
pub fn unit(rng: &mut StdRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n < 1.0 {
            return v / n;
        }
    }
}
