//! Two views of the tip to one 3D point, with the covariance its pixel noise gives.

use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};

use super::{CameraError, PinholeCamera};

/// A triangulated tip: position (m), its covariance (m²) from the pixel noise, and the rays'
/// closest distance (m: a large one means the detections disagree).
///
/// # Example
/// Exact projections meet; one view a pixel off leaves a gap between the rays:
/// ```
/// use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
/// use steer_cameras::{PinholeCamera, triangulate};
/// let left = PinholeCamera::ideal(1000.0, 640, 480, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), -0.5).into_inner();
/// let right = PinholeCamera::ideal(1000.0, 640, 480, turn, Vector3::new(0.0, 0.0, 0.25));
/// let p = Vector3::new(0.004, -0.002, 0.01);
/// let (pl, pr) = (left.project(&p).unwrap(), right.project(&p).unwrap());
/// let exact = triangulate(&left, &pl, &right, &pr, 0.2)?;
/// assert!(exact.ray_gap < 1e-12 && exact.covariance.determinant() > 0.0);
/// let off = triangulate(&left, &pl, &right, &(pr + Vector2::new(0.0, 1.0)), 0.2)?;
/// assert!(off.ray_gap > 1e-4); // a pixel at 1000 px and 0.25 m is 0.25 mm
/// # Ok::<(), steer_cameras::CameraError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulatedTip {
    /// Position, m.
    pub position: Vector3<f64>,
    /// Covariance, m².
    pub covariance: Matrix3<f64>,
    /// Distance between the two rays at their closest, m.
    pub ray_gap: f64,
}

fn midpoint(
    a: &PinholeCamera,
    pa: &Vector2<f64>,
    b: &PinholeCamera,
    pb: &Vector2<f64>,
) -> Result<(Vector3<f64>, f64), CameraError> {
    let (o1, d1) = a.ray(pa);
    let (o2, d2) = b.ray(pb);
    let w = o1 - o2;
    let (aa, bb, cc, dd, ee) = (
        d1.dot(&d1),
        d1.dot(&d2),
        d2.dot(&d2),
        d1.dot(&w),
        d2.dot(&w),
    );
    let den = aa * cc - bb * bb;
    if den.is_nan() || den.abs() <= 1e-12 {
        return Err(CameraError::Geometry("the two views are parallel".into()));
    }
    let s = (bb * ee - cc * dd) / den;
    let t = (aa * ee - bb * dd) / den;
    let (q1, q2) = (o1 + d1 * s, o2 + d2 * t);
    Ok(((q1 + q2) / 2.0, (q1 - q2).norm()))
}

/// The tip seen at `pa` by camera `a` and at `pb` by camera `b`: the midpoint of the rays'
/// closest approach, and its covariance `J diag(σ²) Jᵀ` for independent pixel noise of
/// `pixel_std` px (J by central differences of the midpoint in the four pixel coordinates).
///
/// # Errors
/// [`CameraError::Geometry`] for parallel views.
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Rotation3, Vector3};
/// use steer_cameras::{PinholeCamera, triangulate};
/// let left = PinholeCamera::ideal(1000.0, 640, 480, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), -0.5).into_inner();
/// let right = PinholeCamera::ideal(1000.0, 640, 480, turn, Vector3::new(0.0, 0.0, 0.25));
/// let p = Vector3::new(0.004, -0.002, 0.01);
/// let tip = triangulate(&left, &left.project(&p).unwrap(), &right, &right.project(&p).unwrap(), 0.2)?;
/// assert!((tip.position - p).norm() < 1e-9);
/// // 0.2 px at 1000 px and 0.25 m is 0.05 mm across each view, more in depth at a 29° angle
/// assert!(tip.covariance.trace().sqrt() < 3e-4);
/// # Ok::<(), steer_cameras::CameraError>(())
/// ```
pub fn triangulate(
    a: &PinholeCamera,
    pa: &Vector2<f64>,
    b: &PinholeCamera,
    pb: &Vector2<f64>,
    pixel_std: f64,
) -> Result<TriangulatedTip, CameraError> {
    let (position, ray_gap) = midpoint(a, pa, b, pb)?;
    let h = 1e-3;
    let mut j = Matrix3x4::zeros();
    for k in 0..4 {
        let shift = |sign: f64| {
            let mut q = [*pa, *pb];
            q[k / 2][k % 2] += sign * h;
            midpoint(a, &q[0], b, &q[1]).map(|m| m.0)
        };
        j.set_column(k, &((shift(1.0)? - shift(-1.0)?) / (2.0 * h)));
    }
    Ok(TriangulatedTip {
        position,
        covariance: j * j.transpose() * (pixel_std * pixel_std),
        ray_gap,
    })
}
