//! Path pieces of a plan (straight segments and circular arcs in any plane), the arc-then-line
//! steering between a pose and a point, and distances from pieces to points.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::ControlError;
use crate::paths::{Circle, Line, Path};

/// One piece of a planned path (JSON: `{"kind": "line" | "arc", …fields}`).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::planner::{LinePiece, Segment};
/// let s = Segment::Line(LinePiece { start_m: [0.0; 3], direction: [0.0, 0.0, 1.0], length_m: 0.01 });
/// let (p, h) = s.end();
/// assert!((p.z - 0.01).abs() < 1e-15 && h == Vector3::z());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Segment {
    /// A straight segment.
    Line(LinePiece),
    /// A circular arc.
    Arc(ArcPiece),
}

/// A straight segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinePiece {
    /// Start, m.
    pub start_m: [f64; 3],
    /// Unit direction.
    pub direction: [f64; 3],
    /// Length, m.
    pub length_m: f64,
}

/// A circular arc: `center + R (u cos θ + w sin θ)` for `θ ∈ [0, angle]`.
///
/// # Example
/// ```
/// use steer_needle_steering::planner::{ArcPiece, Segment};
/// let quarter = Segment::Arc(ArcPiece {
///     center_m: [-0.05, 0.0, 0.0], radius_m: 0.05, start_dir: [1.0, 0.0, 0.0],
///     heading: [0.0, 0.0, 1.0], angle_rad: std::f64::consts::FRAC_PI_2,
/// });
/// let (p, h) = quarter.end();
/// assert!((p.z - 0.05).abs() < 1e-15 && (h.x + 1.0).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArcPiece {
    /// Centre, m.
    pub center_m: [f64; 3],
    /// Radius, m.
    pub radius_m: f64,
    /// Unit vector from the centre to the start (`u`).
    pub start_dir: [f64; 3],
    /// Unit heading at the start (`w`, ⊥ `u`).
    pub heading: [f64; 3],
    /// Angle turned, rad.
    pub angle_rad: f64,
}

/// How far from the origin a plan may reach, m: a needle's insertion is centimetres, and past
/// this a coordinate is a unit or typing error (1e300 m tracked as "error 0.000 mm").
pub const MAX_PLAN_REACH_M: f64 = 10.0;

impl Segment {
    /// Refuses a piece that is not one: a direction that is not a unit vector (a `[0, 0, 2]`
    /// line runs twice its length), a start or centre beyond [`MAX_PLAN_REACH_M`], a length,
    /// radius or angle that is not finite and positive.
    pub(crate) fn check(&self) -> Result<(), String> {
        let unit = |what: &str, v: &[f64; 3]| {
            let n = v3(v).norm();
            if (n - 1.0).abs() > 1e-9 {
                return Err(format!("{what} {v:?} is not a unit vector (norm {n})"));
            }
            Ok(())
        };
        let near = |what: &str, p: &[f64; 3]| {
            if p.iter()
                .any(|c| !(c.is_finite() && c.abs() <= MAX_PLAN_REACH_M))
            {
                return Err(format!(
                    "{what} {p:?} m is not within ±{MAX_PLAN_REACH_M} m"
                ));
            }
            Ok(())
        };
        let positive = |what: &str, v: f64| {
            if !(v.is_finite() && v > 0.0 && v <= MAX_PLAN_REACH_M * 10.0) {
                return Err(format!(
                    "{what} {v} must be finite and positive (and not past {} m or rad)",
                    MAX_PLAN_REACH_M * 10.0
                ));
            }
            Ok(())
        };
        match self {
            Self::Line(l) => {
                near("start", &l.start_m)?;
                unit("direction", &l.direction)?;
                positive("length", l.length_m)
            }
            Self::Arc(a) => {
                near("centre", &a.center_m)?;
                unit("start direction", &a.start_dir)?;
                unit("heading", &a.heading)?;
                positive("radius", a.radius_m)?;
                positive("angle", a.angle_rad)
            }
        }
    }
}

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

pub(crate) fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

impl LinePiece {
    fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        (
            v3(&self.start_m) + v3(&self.direction) * s,
            v3(&self.direction),
        )
    }

    fn distance_to(&self, q: &Vector3<f64>) -> f64 {
        let (a, d) = (v3(&self.start_m), v3(&self.direction));
        let s = (q - a).dot(&d).clamp(0.0, self.length_m);
        (a + d * s - q).norm()
    }

    fn min_ahead(&self, origin: &Vector3<f64>, normal: &Vector3<f64>) -> f64 {
        let (a, b) = (self.at(0.0).0, self.at(self.length_m).0);
        (a - origin).dot(normal).min((b - origin).dot(normal))
    }
}

impl ArcPiece {
    fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (u, w) = (v3(&self.start_dir), v3(&self.heading));
        let (sn, cs) = (s / self.radius_m).sin_cos();
        (
            v3(&self.center_m) + (u * cs + w * sn) * self.radius_m,
            w * cs - u * sn,
        )
    }

    /// Closest point of the full circle if it lies on the arc, else the nearer end.
    fn distance_to(&self, q: &Vector3<f64>) -> f64 {
        let (u, w) = (v3(&self.start_dir), v3(&self.heading));
        let r = q - v3(&self.center_m);
        let (a, b) = (r.dot(&u), r.dot(&w));
        let off_plane2 = (r - u * a - w * b).norm_squared();
        let phi = b.atan2(a).rem_euclid(std::f64::consts::TAU);
        if phi <= self.angle_rad {
            ((a.hypot(b) - self.radius_m).powi(2) + off_plane2).sqrt()
        } else {
            let start = (self.at(0.0).0 - q).norm();
            let end = (self.at(self.radius_m * self.angle_rad).0 - q).norm();
            start.min(end)
        }
    }

    /// `(x − o)·n = c + R (α cos θ + β sin θ)`: the minimum is at an end or where the
    /// derivative vanishes with a positive second derivative.
    fn min_ahead(&self, origin: &Vector3<f64>, normal: &Vector3<f64>) -> f64 {
        let (u, w) = (v3(&self.start_dir), v3(&self.heading));
        let c = (v3(&self.center_m) - origin).dot(normal);
        let (al, be) = (u.dot(normal) * self.radius_m, w.dot(normal) * self.radius_m);
        let value = |th: f64| c + al * th.cos() + be * th.sin();
        let mut best = value(0.0).min(value(self.angle_rad));
        let th = (-be).atan2(-al).rem_euclid(std::f64::consts::TAU);
        if th <= self.angle_rad {
            best = best.min(value(th));
        }
        best
    }
}

impl Segment {
    /// Length, m.
    ///
    /// # Example
    /// A quarter circle of 20 mm radius is `π/2 · 20 mm` long:
    /// ```
    /// use steer_needle_steering::planner::{ArcPiece, LinePiece, Segment};
    /// let arc = Segment::Arc(ArcPiece { center_m: [0.02, 0.0, 0.0], radius_m: 0.02, start_dir: [-1.0, 0.0, 0.0],
    ///     heading: [0.0, 0.0, 1.0], angle_rad: std::f64::consts::FRAC_PI_2 });
    /// assert!((arc.length() - 0.01 * std::f64::consts::PI).abs() < 1e-15);
    /// let line = Segment::Line(LinePiece { start_m: [0.0; 3], direction: [0.0, 0.0, 1.0], length_m: 0.03 });
    /// assert_eq!(line.length(), 0.03);
    /// ```
    pub fn length(&self) -> f64 {
        match self {
            Self::Line(l) => l.length_m,
            Self::Arc(a) => a.radius_m * a.angle_rad,
        }
    }

    /// Curvature, 1/m.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::planner::{ArcPiece, LinePiece, Segment};
    /// let arc = Segment::Arc(ArcPiece { center_m: [0.02, 0.0, 0.0], radius_m: 0.02, start_dir: [-1.0, 0.0, 0.0],
    ///     heading: [0.0, 0.0, 1.0], angle_rad: 1.0 });
    /// assert!((arc.curvature() - 50.0).abs() < 1e-12); // 1 / 20 mm
    /// let line = Segment::Line(LinePiece { start_m: [0.0; 3], direction: [0.0, 0.0, 1.0], length_m: 0.03 });
    /// assert_eq!(line.curvature(), 0.0);
    /// ```
    pub fn curvature(&self) -> f64 {
        match self {
            Self::Line(_) => 0.0,
            Self::Arc(a) => 1.0 / a.radius_m,
        }
    }

    /// Position and unit heading at arc length `s` from the piece's start (`0 ≤ s ≤ length`).
    ///
    /// # Example
    /// Half-way round a quarter circle from the origin (heading z, turning toward +x):
    /// ```
    /// use steer_needle_steering::planner::{ArcPiece, Segment};
    /// let r = 0.02;
    /// let arc = Segment::Arc(ArcPiece { center_m: [r, 0.0, 0.0], radius_m: r, start_dir: [-1.0, 0.0, 0.0],
    ///     heading: [0.0, 0.0, 1.0], angle_rad: std::f64::consts::FRAC_PI_2 });
    /// let (p, h) = arc.at(r * std::f64::consts::FRAC_PI_4);
    /// let c = std::f64::consts::FRAC_1_SQRT_2;
    /// assert!((p.x - r * (1.0 - c)).abs() < 1e-15 && (p.z - r * c).abs() < 1e-15);
    /// assert!((h.x - c).abs() < 1e-15 && (h.z - c).abs() < 1e-15);
    /// ```
    pub fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Self::Line(l) => l.at(s),
            Self::Arc(a) => a.at(s),
        }
    }

    /// Position and heading at the end.
    pub fn end(&self) -> (Vector3<f64>, Vector3<f64>) {
        self.at(self.length())
    }

    /// The first `s` metres of this piece.
    pub(crate) fn truncated(&self, s: f64) -> Self {
        match *self {
            Self::Line(l) => Self::Line(LinePiece { length_m: s, ..l }),
            Self::Arc(a) => Self::Arc(ArcPiece {
                angle_rad: s / a.radius_m,
                ..a
            }),
        }
    }

    /// Distance from `q` to the piece, m (closed form for both kinds).
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_needle_steering::planner::{LinePiece, Segment};
    /// let s = Segment::Line(LinePiece { start_m: [0.0; 3], direction: [0.0, 0.0, 1.0], length_m: 0.01 });
    /// assert!((s.distance_to(&Vector3::new(0.003, 0.0, 0.005)) - 0.003).abs() < 1e-15);
    /// ```
    pub fn distance_to(&self, q: &Vector3<f64>) -> f64 {
        match self {
            Self::Line(l) => l.distance_to(q),
            Self::Arc(a) => a.distance_to(q),
        }
    }

    /// The smallest value of `(x − origin)·normal` along the piece, m (how far it stays ahead of a
    /// plane).
    pub(crate) fn min_ahead(&self, origin: &Vector3<f64>, normal: &Vector3<f64>) -> f64 {
        match self {
            Self::Line(l) => l.min_ahead(origin, normal),
            Self::Arc(a) => a.min_ahead(origin, normal),
        }
    }

    /// The same piece as a [`Path`], validated.
    ///
    /// # Errors
    /// For a non-positive length or radius, or degenerate directions.
    pub(crate) fn to_path(self) -> Result<Box<dyn Path>, ControlError> {
        Ok(match self {
            Self::Line(l) => Box::new(Line::new(v3(&l.start_m), v3(&l.direction), l.length_m)?),
            Self::Arc(a) => Box::new(Circle::new(
                v3(&a.center_m),
                a.radius_m,
                v3(&a.start_dir),
                v3(&a.heading),
                a.angle_rad,
            )?),
        })
    }
}

/// Pieces shorter than this are dropped from a steering result, m.
const NEGLIGIBLE: f64 = 1e-9;

/// A goal seen from a pose `(p, h)`: straight ahead (or behind), or in the turning plane with
/// lateral distance `l` along the unit `n` and forward distance `f`.
enum Seen {
    /// On the heading's line: the line to it when ahead.
    OnAxis(Option<Segment>),
    /// Off it.
    Aside {
        n: Vector3<f64>,
        lateral: f64,
        forward: f64,
    },
}

fn seen(p: &Vector3<f64>, h: &Vector3<f64>, goal: &Vector3<f64>) -> Seen {
    let d = goal - p;
    let forward = d.dot(h);
    let lateral_vec = d - h * forward;
    let lateral = lateral_vec.norm();
    if lateral <= 1e-12 * d.norm().max(1e-12) {
        return Seen::OnAxis((forward > NEGLIGIBLE).then(|| {
            Segment::Line(LinePiece {
                start_m: arr(p),
                direction: arr(h),
                length_m: forward,
            })
        }));
    }
    Seen::Aside {
        n: lateral_vec / lateral,
        lateral,
        forward,
    }
}

/// The arc from `(p, h)` turning toward `n` at `radius` through `theta`.
fn arc_from(
    p: &Vector3<f64>,
    h: &Vector3<f64>,
    n: &Vector3<f64>,
    radius: f64,
    theta: f64,
) -> Segment {
    Segment::Arc(ArcPiece {
        center_m: arr(&(p + n * radius)),
        radius_m: radius,
        start_dir: arr(&-n),
        heading: arr(h),
        angle_rad: theta.rem_euclid(std::f64::consts::TAU),
    })
}

/// The arc of radius `radius` from pose `(p, h)` turning toward `goal`, then the straight line to
/// it; `None` when `goal` lies inside the turning circle (or straight behind). A goal straight
/// ahead gives the line alone.
///
/// In the plane of `h` and `goal − p`, with the lateral distance `l` and forward distance `f`,
/// the turning centre lies at `(R, 0)` and the tangent from the goal touches the circle after
/// `θ = atan2(t, −R) − atan2(f, l − R)` (mod 2π), `t = √(D² − R²)` the line's length.
pub(crate) fn arc_then_line(
    p: &Vector3<f64>,
    h: &Vector3<f64>,
    goal: &Vector3<f64>,
    radius: f64,
) -> Option<Vec<Segment>> {
    let (n, lateral, forward) = match seen(p, h, goal) {
        Seen::OnAxis(line) => return line.map(|l| vec![l]),
        Seen::Aside {
            n,
            lateral,
            forward,
        } => (n, lateral, forward),
    };
    let (qx, qy) = (lateral - radius, forward);
    let dist2 = qx * qx + qy * qy;
    let r2 = radius * radius;
    if dist2 < r2 * (1.0 - 1e-12) {
        return None;
    }
    let t = (dist2 - r2).max(0.0).sqrt();
    let arc = arc_from(p, h, &n, radius, t.atan2(-radius) - qy.atan2(qx));
    let mut out = Vec::with_capacity(2);
    let (q, hq) = arc.end();
    if arc.length() > NEGLIGIBLE {
        out.push(arc);
    }
    if t > NEGLIGIBLE {
        out.push(Segment::Line(LinePiece {
            start_m: arr(&q),
            direction: arr(&hq),
            length_m: t,
        }));
    }
    (!out.is_empty()).then_some(out)
}

/// The single arc from `(p, h)` through `goal`, of radius `(l² + f²)/(2 l)` (the gentlest turn
/// that reaches it: lateral distance `l`, forward `f`), with that radius; the line alone for a
/// goal straight ahead, `None` straight behind.
pub(crate) fn single_arc(
    p: &Vector3<f64>,
    h: &Vector3<f64>,
    goal: &Vector3<f64>,
) -> Option<(Segment, f64)> {
    match seen(p, h, goal) {
        Seen::OnAxis(line) => line.map(|l| (l, f64::INFINITY)),
        Seen::Aside {
            n,
            lateral,
            forward,
        } => {
            let radius = (lateral * lateral + forward * forward) / (2.0 * lateral);
            // the point at angle θ is p + R (1 − cos θ) n + R sin θ h
            let theta = (forward / radius).atan2(1.0 - lateral / radius);
            Some((arc_from(p, h, &n, radius, theta), radius))
        }
    }
}
