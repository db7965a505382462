//! The MPEM forward model (docs/decisions/0012-emns-actuation.md): each source's scalar potential
//! `Φ = Σ_n (A_n rⁿ + B_n r^-(n+1)) P_n(cos θ)` and field `b = −∇Φ`, generic over
//! [`Scalar`] so that the spatial gradient comes from automatic differentiation.
//!
//! With `r = p − s`, `r̂ = r/|r|`, `c = d·r̂` and `∇c = (d − c r̂)/r`:
//! `∇(r^k P_n(c)) = r^(k−1) [k P_n(c) r̂ + P′_n(c) (d − c r̂)]`, with `k = n` (interior) or
//! `k = −(n+1)` (exterior). `P_n` and `P′_n` come from the recurrences
//! `(n+1) P_{n+1} = (2n+1) c P_n − n P_{n−1}` and `P′_{n+1} = P′_{n−1} + (2n+1) P_n`, which stay
//! regular on the axis (`c = ±1`).

use nalgebra::{Dyn, Matrix3, OMatrix, SVector, U8, Vector3};
use num_dual::{DualSVec64, jacobian};
use steer_framework::Scalar;

use super::EmnsError;
use super::calibration::{Calibration, Coil, Source};

/// The field of one source per unit current at `p` (T/A; positions in m).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_emns::{mpem::source_field, Source};
/// // an order-one exterior source is a dipole: on its axis b = 2 B₁ / r³
/// let s = Source { name: "s".into(), position: Vector3::zeros(), direction: Vector3::z(),
///                  a: vec![], b: vec![1e-6] };
/// let b = source_field(&s, &Vector3::new(0.0, 0.0, 0.1));
/// let b: Vector3<f64> = b;
/// assert!((b.z - 2e-6 / 1e-3).abs() < 1e-15 && b.x.abs() < 1e-18);
/// ```
pub fn source_field<D: Scalar>(source: &Source, p: &Vector3<D>) -> Vector3<D> {
    let rel = p - source.position.map(D::from);
    let r2 = rel.norm_squared();
    let r = r2.sqrt();
    let rhat = rel / r;
    let d = source.direction.map(D::from);
    let c = d.dot(&rhat);
    let tangential = d - rhat * c; // r ∇c
    let orders = source.a.len().max(source.b.len());
    // P_{n−1}, P_n and P′_{n−1}, P′_n, starting at n = 1
    let (mut p_prev, mut p_n) = (D::one(), c);
    let (mut dp_prev, mut dp_n) = (D::zero(), D::one());
    let inv_r = r.recip();
    let mut r_pow_n_minus_1 = D::one(); // r^(n−1)
    let mut r_pow_minus_n_minus_2 = inv_r * inv_r * inv_r; // r^-(n+2)
    let mut grad = Vector3::<D>::zeros();
    for n in 1..=orders {
        let nf = D::from(n as f64);
        if let Some(&a) = source.a.get(n - 1)
            && a != 0.0
        {
            grad += (rhat * (nf * p_n) + tangential * dp_n) * (r_pow_n_minus_1 * D::from(a));
        }
        if let Some(&b) = source.b.get(n - 1)
            && b != 0.0
        {
            grad += (rhat * (-(nf + D::one()) * p_n) + tangential * dp_n)
                * (r_pow_minus_n_minus_2 * D::from(b));
        }
        // advance to n + 1
        let p_next = (c * p_n * D::from((2 * n + 1) as f64) - p_prev * nf) / (nf + D::one());
        let dp_next = dp_prev + p_n * D::from((2 * n + 1) as f64);
        (p_prev, p_n, dp_prev, dp_n) = (p_n, p_next, dp_n, dp_next);
        r_pow_n_minus_1 *= r;
        r_pow_minus_n_minus_2 *= inv_r;
    }
    -grad
}

/// The field of a coil per ampere (or of the offset block) at `p`: the sum of its sources.
///
/// # Example
/// A dipole source 0.1 m below the point: `2 B₁ / r³ = 2 mT` per ampere on its axis:
/// ```
/// use nalgebra::Vector3;
/// use steer_emns::{mpem::coil_field, Calibration};
/// let c = Calibration::from_yaml_str("
/// Coil_List: [Coil_0]
/// Coil_0:
///   Source_List: [Src_0]
///   Src_0: {A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
/// ", "inline")?;
/// let b = coil_field(&c.coils[0], &Vector3::<f64>::zeros());
/// assert!((b.z - 2e-3).abs() < 1e-15 && b.x.abs() < 1e-18);
/// # Ok::<(), steer_emns::CalibrationError>(())
/// ```
pub fn coil_field<D: Scalar>(coil: &Coil, p: &Vector3<D>) -> Vector3<D> {
    coil.sources
        .iter()
        .fold(Vector3::zeros(), |acc, s| acc + source_field(s, p))
}

/// The five independent entries of a symmetric trace-free gradient, in mag_manip's order
/// `[dBx/dx, dBx/dy, dBx/dz, dBy/dy, dBy/dz]`.
///
/// # Example
/// ```
/// let g = nalgebra::Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, -5.0);
/// assert_eq!(steer_emns::mpem::gradient5(&g), [1.0, 2.0, 3.0, 4.0, 5.0]);
/// ```
pub fn gradient5(g: &Matrix3<f64>) -> [f64; 5] {
    [g[(0, 0)], g[(0, 1)], g[(0, 2)], g[(1, 1)], g[(1, 2)]]
}

/// The field and its spatial gradient `G_ij = ∂B_i/∂p_j` at one point.
///
/// # Example
/// On a dipole's axis `B ∝ r⁻³`, so `∂B_z/∂z = −3 B_z / r`; the torque is `m × B`:
/// ```
/// use nalgebra::Vector3;
/// use steer_emns::Calibration;
/// let c = Calibration::from_yaml_str("
/// Coil_List: [Coil_0]
/// Coil_0:
///   Source_List: [Src_0]
///   Src_0: {A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
/// ", "inline")?;
/// let at = c.field_and_gradient(&[2.0], &Vector3::zeros(), true)?;
/// assert!((at.gradient[(2, 2)] + 3.0 * at.field.z / 0.1).abs() < 1e-12);
/// let m = Vector3::new(1e-3, 0.0, 0.0);
/// assert!((at.torque(&m).y + 1e-3 * at.field.z).abs() < 1e-18 && (at.force(&m) - at.gradient * m).norm() == 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldAt {
    /// Field, T.
    pub field: Vector3<f64>,
    /// Gradient, T/m (symmetric and trace-free for a source-free field).
    pub gradient: Matrix3<f64>,
}

impl FieldAt {
    /// The force on a dipole of moment `m` (A·m²): `(m·∇)B = G m`, N.
    pub fn force(&self, m: &Vector3<f64>) -> Vector3<f64> {
        self.gradient * m
    }

    /// The torque on a dipole of moment `m`: `m × B`, N·m.
    pub fn torque(&self, m: &Vector3<f64>) -> Vector3<f64> {
        m.cross(&self.field)
    }
}

fn with_gradient(
    f: impl Fn(&Vector3<DualSVec64<3>>) -> Vector3<DualSVec64<3>>,
    p: &Vector3<f64>,
) -> FieldAt {
    let (field, gradient) = jacobian(|q: SVector<DualSVec64<3>, 3>| f(&q), p);
    FieldAt { field, gradient }
}

impl Calibration {
    /// The field for `currents` (A, one per coil in `Coil_List` order) at `p` (m), plus the
    /// offset field when `with_offset` and the file has one, T.
    ///
    /// # Errors
    /// [`EmnsError::Currents`] when the number of currents differs from the number of coils,
    /// [`EmnsError::NonFinite`] for a non-finite current.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_emns::Calibration;
    /// let c = Calibration::from_yaml_str("
    /// Coil_List: [Coil_0]
    /// Coil_0:
    ///   Source_List: [Src_0]
    ///   Src_0: {A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
    /// ", "inline")?;
    /// let at = c.field_and_gradient(&[2.0], &Vector3::zeros(), true)?;
    /// assert!((at.field.z - 2.0 * 2e-6 / 1e-3).abs() < 1e-15);       // 4 mT on the axis
    /// assert!(at.gradient.trace().abs() < 1e-12);                      // ∇·B = 0
    /// let m = Vector3::new(0.0, 0.0, 1e-3);
    /// assert!(at.torque(&m).norm() < 1e-18 && at.force(&m).z < 0.0);  // pulled toward the coil
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn field_and_gradient(
        &self,
        currents: &[f64],
        p: &Vector3<f64>,
        with_offset: bool,
    ) -> Result<FieldAt, EmnsError> {
        self.check_currents(currents)?;
        let offset = self.offset.as_ref().filter(|_| with_offset);
        Ok(with_gradient(
            |q| {
                let mut b = offset.map_or_else(Vector3::zeros, |o| coil_field(o, q));
                for (coil, &i) in self.coils.iter().zip(currents) {
                    if i != 0.0 {
                        b += coil_field(coil, q) * DualSVec64::from(i);
                    }
                }
                b
            },
            p,
        ))
    }

    /// The field only (cheaper than [`Self::field_and_gradient`]).
    ///
    /// # Errors
    /// As [`Self::field_and_gradient`].
    pub fn field(
        &self,
        currents: &[f64],
        p: &Vector3<f64>,
        with_offset: bool,
    ) -> Result<Vector3<f64>, EmnsError> {
        self.check_currents(currents)?;
        let mut b = match self.offset.as_ref().filter(|_| with_offset) {
            Some(o) => coil_field(o, p),
            None => Vector3::zeros(),
        };
        for (coil, &i) in self.coils.iter().zip(currents) {
            b += coil_field(coil, p) * i;
        }
        Ok(b)
    }

    fn check_currents(&self, currents: &[f64]) -> Result<(), EmnsError> {
        if currents.len() != self.coils.len() {
            return Err(EmnsError::Currents {
                coils: self.coils.len(),
                given: currents.len(),
            });
        }
        if let Some(&value) = currents.iter().find(|i| !i.is_finite()) {
            return Err(EmnsError::NonFinite {
                what: "current",
                value,
            });
        }
        Ok(())
    }

    /// The actuation matrix at `p`: column `k` is coil `k`'s field per ampere (rows 0–2, T/A)
    /// and its five gradient entries (rows 3–7, T/(m·A), [`gradient5`] order).
    ///
    /// # Example
    /// ```
    /// # use nalgebra::Vector3;
    /// # let c = steer_emns::Calibration::from_yaml_str("
    /// # Coil_List: [Coil_0]
    /// # Coil_0:
    /// #   Source_List: [Src_0]
    /// #   Src_0: {A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
    /// # ", "inline").unwrap();
    /// let a = c.actuation(&Vector3::zeros());
    /// assert_eq!(a.shape(), (8, 1));
    /// assert!((a[(2, 0)] - 2e-3).abs() < 1e-15); // T/A on the axis
    /// ```
    pub fn actuation(&self, p: &Vector3<f64>) -> OMatrix<f64, U8, Dyn> {
        let mut a = OMatrix::<f64, U8, Dyn>::zeros(self.coils.len());
        for (k, coil) in self.coils.iter().enumerate() {
            let at = with_gradient(|q| coil_field(coil, q), p);
            let g = gradient5(&at.gradient);
            for i in 0..3 {
                a[(i, k)] = at.field[i];
            }
            for (i, v) in g.iter().enumerate() {
                a[(3 + i, k)] = *v;
            }
        }
        a
    }
}
