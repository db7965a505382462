//! Rod parameters and the integration of the static rod equations.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

/// Kirchhoff (inextensible, unshearable; default) or full Cosserat.
///
/// # Example
/// ```
/// assert_eq!(steer_plants::catheter::RodModel::default(), steer_plants::catheter::RodModel::Kirchhoff);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub enum RodModel {
    /// `v ≡ e3`.
    #[default]
    Kirchhoff,
    /// `v = e3 + K_se⁻¹ Rᵀ n`.
    Cosserat,
}

/// Physical parameters of the catheter (SI units throughout).
///
/// # Example
/// ```
/// let p = steer_plants::catheter::CatheterParams::default_catheter();
/// assert!((p.ei - 2.8033e-6).abs() < 1e-10 && (p.dipole.z - 3.7312e-3).abs() < 1e-7);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CatheterParams {
    /// Bending stiffness EI, N·m².
    pub ei: f64,
    /// Torsional stiffness GJ, N·m².
    pub gj: f64,
    /// Shear stiffness GA, N (Cosserat only).
    pub ga: f64,
    /// Axial stiffness EA, N (Cosserat only).
    pub ea: f64,
    /// Weight per length `λ g`, N/m (world frame).
    pub weight_per_length: Vector3<f64>,
    /// Magnet dipole in the tip's body frame, A·m².
    pub dipole: Vector3<f64>,
    /// Magnet weight `M_mag g`, N (world frame).
    pub magnet_weight: Vector3<f64>,
    /// Magnet length ℓ_m, m (0: point magnet).
    pub magnet_length: f64,
    /// Base position, m.
    pub base_position: Vector3<f64>,
    /// Base orientation (its third column is the insertion direction).
    pub base_rotation: Rotation3<f64>,
    /// Rod model.
    pub model: RodModel,
    /// RK4 steps over the free length.
    pub steps: usize,
}

impl CatheterParams {
    /// The default catheter of docs/design/catheter-rod.md (EI ≈ 2.8033e-6 N·m², μ ≈ 3.7312e-3 A·m², derived
    /// here from the tube and magnet geometry), horizontal base (insertion along +x), gravity along
    /// −z, point magnet, Kirchhoff, N = 50.
    pub fn default_catheter() -> Self {
        use std::f64::consts::PI;
        let g = Vector3::new(0.0, 0.0, -9.81);
        // tube: E = 21 MPa, ν = 0.45, r_o = 0.665 mm, r_i = 0.400 mm, ρ = 1100 kg/m³
        let (e, nu, ro, ri, rho): (f64, f64, f64, f64, f64) =
            (21e6, 0.45, 0.665e-3, 0.400e-3, 1100.0);
        let area = PI * (ro * ro - ri * ri);
        let inertia = PI / 4.0 * (ro.powi(4) - ri.powi(4));
        let shear_modulus = e / (2.0 * (1.0 + nu));
        // magnet: ring 1.33 / 0.86 mm, 4 mm long, B_r = 1.45 T, ρ = 7500 kg/m³
        let volume = PI / 4.0 * (1.33e-3f64.powi(2) - 0.86e-3f64.powi(2)) * 4e-3;
        let mu = 1.45 * volume / (4.0 * PI * 1e-7);
        Self {
            ei: e * inertia,
            gj: shear_modulus * 2.0 * inertia,
            ga: shear_modulus * area,
            ea: e * area,
            weight_per_length: g * (rho * area),
            dipole: Vector3::new(0.0, 0.0, mu),
            magnet_weight: g * (7500.0 * volume),
            magnet_length: 0.0,
            base_position: Vector3::zeros(),
            base_rotation: Rotation3::from_axis_angle(
                &Vector3::y_axis(),
                std::f64::consts::FRAC_PI_2,
            ),
            model: RodModel::Kirchhoff,
            steps: 50,
        }
    }

    /// A unit test rod: EI = GJ = 1, no gravity, point magnet with dipole e3, base at 0 along +z,
    /// Kirchhoff, N = 100 (docs/design/catheter-rod.md).
    ///
    /// # Example
    /// ```
    /// assert_eq!(steer_plants::catheter::CatheterParams::unit_rod().steps, 100);
    /// ```
    pub fn unit_rod() -> Self {
        Self {
            ei: 1.0,
            gj: 1.0,
            ga: 1e6,
            ea: 1e6,
            weight_per_length: Vector3::zeros(),
            dipole: Vector3::z(),
            magnet_weight: Vector3::zeros(),
            magnet_length: 0.0,
            base_position: Vector3::zeros(),
            base_rotation: Rotation3::identity(),
            model: RodModel::Kirchhoff,
            steps: 100,
        }
    }
}

/// The rod state at an arc length: position, orientation, internal force and moment (world).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodState {
    /// Position, m.
    pub p: Vector3<f64>,
    /// Orientation (columns: body axes in the world).
    pub r: Matrix3<f64>,
    /// Internal force, N.
    pub n: Vector3<f64>,
    /// Internal moment, N·m.
    pub m: Vector3<f64>,
}

impl RodState {
    /// `self + w t`, component by component (RK stages, tangents).
    #[inline]
    pub(crate) fn plus(&self, t: &RodState, w: f64) -> RodState {
        RodState {
            p: self.p + t.p * w,
            r: self.r + t.r * w,
            n: self.n + t.n * w,
            m: self.m + t.m * w,
        }
    }
}

/// The reciprocal stiffnesses, formed once per integration so the inner loop multiplies.
#[derive(Clone, Copy)]
struct Compliance {
    bend: f64,
    twist: f64,
    shear: f64,
    stretch: f64,
}

/// The rates `(p', R', m')` of the rod at one point; `n' = −λg` is constant and handled by the
/// caller.
#[derive(Clone, Copy)]
struct Rates {
    p: Vector3<f64>,
    r: Matrix3<f64>,
    m: Vector3<f64>,
}

impl CatheterParams {
    fn compliance(&self) -> Compliance {
        Compliance {
            bend: 1.0 / self.ei,
            twist: 1.0 / self.gj,
            shear: 1.0 / self.ga,
            stretch: 1.0 / self.ea,
        }
    }

    /// `p' = R v`, `R' = R û` with `u = K_bt⁻¹ Rᵀ m`, `m' = −p' × n`; `R û` is formed column by
    /// column (`R û e_j = R (u × e_j)`), and the Kirchhoff `p'` is the third column of `R`.
    #[inline(always)]
    fn rates(&self, c: &Compliance, r: &Matrix3<f64>, n: &Vector3<f64>, m: &Vector3<f64>) -> Rates {
        let m_body = r.tr_mul(m);
        let u = [m_body[0] * c.bend, m_body[1] * c.bend, m_body[2] * c.twist];
        let (r0, r1, r2) = (r.column(0), r.column(1), r.column(2));
        let pdot: Vector3<f64> = match self.model {
            RodModel::Kirchhoff => r2.into_owned(),
            RodModel::Cosserat => {
                let n_body = r.tr_mul(n);
                r * Vector3::new(
                    n_body[0] * c.shear,
                    n_body[1] * c.shear,
                    1.0 + n_body[2] * c.stretch,
                )
            }
        };
        let rdot = Matrix3::from_columns(&[
            r1 * u[2] - r2 * u[1],
            r2 * u[0] - r0 * u[2],
            r0 * u[1] - r1 * u[0],
        ]);
        Rates {
            p: pdot,
            r: rdot,
            m: n.cross(&pdot),
        }
    }

    /// The right-hand side of the static rod equations at `y`.
    pub(crate) fn derivative(&self, y: &RodState) -> RodState {
        let k = self.rates(&self.compliance(), &y.r, &y.n, &y.m);
        RodState {
            p: k.p,
            r: k.r,
            n: -self.weight_per_length,
            m: k.m,
        }
    }

    /// Integrates from the base with base force `n0` and moment `m0` over length `length`,
    /// optionally recording the positions at every step.
    pub(crate) fn integrate(
        &self,
        n0: &Vector3<f64>,
        m0: &Vector3<f64>,
        length: f64,
        mut shape: Option<&mut Vec<Vector3<f64>>>,
    ) -> RodState {
        let base = RodState {
            p: self.base_position,
            r: *self.base_rotation.matrix(),
            n: *n0,
            m: *m0,
        };
        self.integrate_from(base, length, |y| {
            if let Some(s) = shape.as_deref_mut() {
                s.push(y.p);
            }
        })
    }

    /// RK4 from `start` over the signed arc length `span` (negative: from the tip toward the
    /// base) in `steps` steps, calling `visit` at every node (the start included); the end
    /// rotation is re-orthonormalised.
    pub(crate) fn integrate_from(
        &self,
        start: RodState,
        span: f64,
        mut visit: impl FnMut(&RodState),
    ) -> RodState {
        let steps = self.steps.max(1);
        let h = span / steps as f64;
        let c = self.compliance();
        // n' = −λg does not depend on the state: the stages' n are exact, and only (R, m) couple
        let dn_half = self.weight_per_length * (-h / 2.0);
        let (half, sixth) = (h / 2.0, h / 6.0);
        let mut y = start;
        visit(&y);
        for _ in 0..steps {
            let n_mid = y.n + dn_half;
            let n_end = n_mid + dn_half;
            let k1 = self.rates(&c, &y.r, &y.n, &y.m);
            let k2 = self.rates(&c, &(y.r + k1.r * half), &n_mid, &(y.m + k1.m * half));
            let k3 = self.rates(&c, &(y.r + k2.r * half), &n_mid, &(y.m + k2.m * half));
            let k4 = self.rates(&c, &(y.r + k3.r * h), &n_end, &(y.m + k3.m * h));
            y = RodState {
                p: y.p + (k1.p + (k2.p + k3.p) * 2.0 + k4.p) * sixth,
                r: y.r + (k1.r + (k2.r + k3.r) * 2.0 + k4.r) * sixth,
                n: n_end,
                m: y.m + (k1.m + (k2.m + k3.m) * 2.0 + k4.m) * sixth,
            };
            visit(&y);
        }
        // re-orthonormalise R(L) to its polar factor (the nearest rotation) by three Newton–Schulz
        // steps R ← R (3I − RᵀR)/2, quadratically convergent from the nearly orthonormal RK4
        // result; a bounded loop, so a non-finite state comes back as is and surfaces as a
        // non-finite residual (nalgebra's `from_matrix` never stops on NaN)
        for _ in 0..3 {
            y.r = y.r * (Matrix3::identity() * 3.0 - y.r.tr_mul(&y.r)) * 0.5;
        }
        y
    }
}
