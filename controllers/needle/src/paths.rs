//! Reference paths parametrized by arc length `σ` (m): the desired position `c(σ)`, unit heading
//! `c′(σ)` and curvature vector `c″(σ)`, and the [`Reference`] they give at speed `v_d`
//! (`ḣ_d = v_d c″`).

use nalgebra::Vector3;
use serde::Serialize;

use crate::{ControlError, Reference};

/// A point of a path: position, unit tangent, and `dh/dσ` (curvature vector, 1/m).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::paths::{Line, Path};
/// let line = Line::new(Vector3::zeros(), Vector3::z(), 0.05)?;
/// let pt = line.at(0.01);
/// assert!((pt.p.z - 0.01).abs() < 1e-15 && pt.curvature.norm() == 0.0);
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathPoint {
    /// Position, m.
    pub p: Vector3<f64>,
    /// Unit tangent.
    pub h: Vector3<f64>,
    /// `dh/dσ`, 1/m.
    pub curvature: Vector3<f64>,
}

/// A path parametrized by arc length on `[0, length]`.
pub trait Path: Send + Sync {
    /// Total length, m.
    fn length(&self) -> f64;
    /// The point at arc length `sigma` (clamped to `[0, length]`). A NaN `sigma` gives a NaN
    /// point, which the control laws refuse as an input error; [`Path::point`] refuses it here.
    fn at(&self, sigma: f64) -> PathPoint;

    /// [`Path::at`], checked: a non-finite `sigma` is an error, never a NaN point or a clamp.
    ///
    /// # Errors
    /// [`ControlError::Input`] for a non-finite `sigma`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_needle_steering::paths::{Path, Spline};
    /// let s = Spline::through(&[Vector3::zeros(), Vector3::new(0.0, 0.01, 0.02), Vector3::new(0.0, 0.0, 0.04)])?;
    /// assert!(s.point(f64::NAN).is_err());
    /// assert!((s.point(s.length())?.p.z - 0.04).abs() < 1e-12);
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    fn point(&self, sigma: f64) -> Result<PathPoint, ControlError> {
        if sigma.is_finite() {
            Ok(self.at(sigma))
        } else {
            Err(invalid(
                "arc length",
                format!("must be finite, got {sigma}"),
            ))
        }
    }

    /// The reference at time `t` when the path is followed from its start at speed `v_d` (m/s);
    /// after the end the target stays at the end point (`v_d = 0`).
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_needle_steering::paths::{Circle, Path};
    /// let c = Circle::new(Vector3::zeros(), 0.05, Vector3::x(), Vector3::z(), std::f64::consts::PI)?;
    /// let r = c.reference(10.0, 1e-3); // 10 mm along a 50 mm radius
    /// assert!((r.h_rate.norm() - 1e-3 / 0.05).abs() < 1e-12);
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    fn reference(&self, t: f64, v_d: f64) -> Reference {
        let sigma = v_d * t;
        let done = sigma >= self.length();
        let pt = self.at(sigma);
        let v = if done { 0.0 } else { v_d };
        Reference {
            p: pt.p,
            h: pt.h,
            h_rate: pt.curvature * v,
            v,
        }
    }
}

fn invalid(what: &'static str, why: impl Into<String>) -> ControlError {
    ControlError::Input {
        what,
        why: why.into(),
    }
}

/// A straight segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Line {
    start: Vector3<f64>,
    direction: Vector3<f64>,
    length: f64,
}

impl Line {
    /// A segment from `start` along `direction` (normalized) of `length` m.
    ///
    /// # Errors
    /// For a zero direction or a non-positive length.
    pub fn new(
        start: Vector3<f64>,
        direction: Vector3<f64>,
        length: f64,
    ) -> Result<Self, ControlError> {
        let n = direction.norm();
        if !(n.is_finite()
            && n > 0.0
            && length.is_finite()
            && length > 0.0
            && start.iter().all(|v| v.is_finite()))
        {
            return Err(invalid(
                "line",
                "needs a finite start, a nonzero direction and a positive length",
            ));
        }
        Ok(Self {
            start,
            direction: direction / n,
            length,
        })
    }
}

impl Path for Line {
    fn length(&self) -> f64 {
        self.length
    }
    fn at(&self, sigma: f64) -> PathPoint {
        let s = sigma.clamp(0.0, self.length);
        PathPoint {
            p: self.start + self.direction * s,
            h: self.direction,
            curvature: Vector3::zeros(),
        }
    }
}

/// A circular arc starting at `center + R·u` heading along `w` (u ⊥ w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Circle {
    center: Vector3<f64>,
    radius: f64,
    u: Vector3<f64>,
    w: Vector3<f64>,
    angle: f64,
}

impl Circle {
    /// An arc of `angle` radians and radius `radius` (m); `start_dir` points from the centre to the
    /// start, `heading` is the initial tangent (made orthogonal to `start_dir`).
    ///
    /// # Errors
    /// For a non-positive radius or angle, or parallel directions.
    pub fn new(
        center: Vector3<f64>,
        radius: f64,
        start_dir: Vector3<f64>,
        heading: Vector3<f64>,
        angle: f64,
    ) -> Result<Self, ControlError> {
        let u = start_dir
            .try_normalize(1e-12)
            .ok_or_else(|| invalid("circle", "zero start direction"))?;
        let w = (heading - u * u.dot(&heading))
            .try_normalize(1e-12)
            .ok_or_else(|| invalid("circle", "heading parallel to the start direction"))?;
        if !(radius.is_finite() && radius > 0.0 && angle.is_finite() && angle > 0.0) {
            return Err(invalid("circle", "radius and angle must be positive"));
        }
        Ok(Self {
            center,
            radius,
            u,
            w,
            angle,
        })
    }
}

impl Path for Circle {
    fn length(&self) -> f64 {
        self.radius * self.angle
    }
    fn at(&self, sigma: f64) -> PathPoint {
        let th = sigma.clamp(0.0, self.length()) / self.radius;
        let (s, c) = th.sin_cos();
        let radial = self.u * c + self.w * s;
        PathPoint {
            p: self.center + radial * self.radius,
            h: self.w * c - self.u * s,
            curvature: -radial / self.radius,
        }
    }
}

/// A natural cubic spline through points (chord-length parametrization), re-parametrized by arc
/// length through a table (Gauss–Legendre quadrature) and Newton refinement.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::paths::{Path, Spline};
/// // collinear points: the spline is the straight segment
/// let s = Spline::through(&[Vector3::zeros(), Vector3::new(0.0, 0.0, 0.01), Vector3::new(0.0, 0.0, 0.03)])?;
/// assert!((s.length() - 0.03).abs() < 1e-12);
/// assert!((s.at(0.02).p.z - 0.02).abs() < 1e-9);
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spline {
    knots: Vec<f64>,
    points: Vec<Vector3<f64>>,
    second: Vec<Vector3<f64>>,
    table_u: Vec<f64>,
    table_s: Vec<f64>,
    /// Per segment, `|c′|²` as a quartic in `b = (u − u0)/h` (coefficients of `b⁰ … b⁴`): a
    /// cache of the points and second derivatives, not part of the spline's JSON.
    #[serde(skip)]
    speed_squared: Vec<[f64; 5]>,
}

/// One spline segment at a parameter: width `h`, local coordinates `a = (u1 − u)/h` and
/// `b = (u − u0)/h`, end points and end second derivatives.
struct Local {
    h: f64,
    a: f64,
    b: f64,
    p0: Vector3<f64>,
    p1: Vector3<f64>,
    m0: Vector3<f64>,
    m1: Vector3<f64>,
}

impl Local {
    /// `c′(u)`.
    #[inline]
    fn tangent(&self) -> Vector3<f64> {
        (self.p1 - self.p0) / self.h
            + (self.m1 * (3.0 * self.b * self.b - 1.0) - self.m0 * (3.0 * self.a * self.a - 1.0))
                * (self.h / 6.0)
    }
}

/// One segment's speed `|c′(u)| = √q(b)`, `q` the quartic `|c′|²` in `b = (u − start)/width`.
struct SegmentSpeed {
    start: f64,
    inverse_width: f64,
    squared: [f64; 5],
}

impl SegmentSpeed {
    /// `|c′(u)|`: five multiply-adds and a square root.
    #[inline]
    fn at(&self, u: f64) -> f64 {
        let [q0, q1, q2, q3, q4] = self.squared;
        let b = (u - self.start) * self.inverse_width;
        // rounding can take the expanded square just below zero where the speed vanishes (the
        // coefficients are finite: `through` checks them)
        ((((q4 * b + q3) * b + q2) * b + q1) * b + q0)
            .max(0.0)
            .sqrt()
    }
}

/// Arc-length table entries per spline segment.
const TABLE_PER_SEGMENT: usize = 16;

const GAUSS5: [(f64, f64); 5] = [
    (0.0, 0.568_888_888_888_888_9),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

impl Spline {
    /// The natural cubic spline through `points` (at least 2, consecutive points distinct).
    ///
    /// # Errors
    /// For fewer than 2 points, repeated consecutive points or non-finite coordinates.
    pub fn through(points: &[Vector3<f64>]) -> Result<Self, ControlError> {
        if points.len() < 2 || points.iter().any(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(invalid("spline", "needs at least 2 finite points"));
        }
        let mut knots = vec![0.0];
        for w in points.windows(2) {
            let d = (w[1] - w[0]).norm();
            if d <= 1e-12 {
                return Err(invalid("spline", "two consecutive points coincide"));
            }
            let next = knots[knots.len() - 1] + d;
            if !next.is_finite() {
                return Err(invalid(
                    "spline",
                    "the points are so far apart that the length overflows",
                ));
            }
            knots.push(next);
        }
        let n = points.len();
        // natural spline: solve the tridiagonal system for the second derivatives (Thomas)
        let mut second = vec![Vector3::zeros(); n];
        if n > 2 {
            let m = n - 2;
            let h: Vec<f64> = knots.windows(2).map(|w| w[1] - w[0]).collect();
            let mut diag = vec![0.0; m];
            let mut upper = vec![0.0; m];
            let mut rhs = vec![Vector3::zeros(); m];
            for i in 0..m {
                diag[i] = 2.0 * (h[i] + h[i + 1]);
                upper[i] = h[i + 1];
                rhs[i] = ((points[i + 2] - points[i + 1]) / h[i + 1]
                    - (points[i + 1] - points[i]) / h[i])
                    * 6.0;
            }
            for i in 1..m {
                let f = h[i] / diag[i - 1];
                diag[i] -= f * upper[i - 1];
                let prev = rhs[i - 1];
                rhs[i] -= prev * f;
            }
            let mut x = vec![Vector3::zeros(); m];
            x[m - 1] = rhs[m - 1] / diag[m - 1];
            for i in (0..m - 1).rev() {
                x[i] = (rhs[i] - x[i + 1] * upper[i]) / diag[i];
            }
            second[1..(m + 1)].copy_from_slice(&x);
        }
        let mut spline = Self {
            knots,
            points: points.to_vec(),
            second,
            table_u: Vec::new(),
            table_s: Vec::new(),
            speed_squared: Vec::new(),
        };
        spline.speed_squared = (0..spline.knots.len() - 1)
            .map(|i| spline.speed_squared_of(i))
            .collect();
        spline.build_table();
        if spline
            .table_s
            .iter()
            .chain(spline.second.iter().flat_map(|v| v.iter()))
            .chain(spline.speed_squared.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(invalid(
                "spline",
                "the points are too far apart or too close for a finite spline",
            ));
        }
        Ok(spline)
    }

    fn segment(&self, u: f64) -> usize {
        let last = self.knots.len() - 2;
        self.knots
            .partition_point(|&k| k <= u)
            .saturating_sub(1)
            .min(last)
    }

    /// Position, first and second derivative with respect to the spline parameter `u`.
    fn eval(&self, u: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let c = self.local(self.segment(u), u);
        let p = c.p0 * c.a
            + c.p1 * c.b
            + (c.m0 * (c.a * c.a * c.a - c.a) + c.m1 * (c.b * c.b * c.b - c.b)) * (c.h * c.h / 6.0);
        let dd = c.m0 * c.a + c.m1 * c.b;
        (p, c.tangent(), dd)
    }

    /// Segment `i`'s knots, points and second derivatives with the local coordinates of `u`.
    fn local(&self, i: usize, u: f64) -> Local {
        let (u0, u1) = (self.knots[i], self.knots[i + 1]);
        let h = u1 - u0;
        Local {
            h,
            a: (u1 - u) / h,
            b: (u - u0) / h,
            p0: self.points[i],
            p1: self.points[i + 1],
            m0: self.second[i],
            m1: self.second[i + 1],
        }
    }

    /// `|c′|²` on segment `i` as a quartic in `b`: with `d = (p1 − p0)/h`,
    /// `c′ = α + β b + γ b²`, `α = d − h (m1 + 2 m0)/6`, `β = h m0`, `γ = h (m1 − m0)/2`.
    fn speed_squared_of(&self, i: usize) -> [f64; 5] {
        let h = self.knots[i + 1] - self.knots[i];
        let (m0, m1) = (self.second[i], self.second[i + 1]);
        let alpha = (self.points[i + 1] - self.points[i]) / h - (m1 + m0 * 2.0) * (h / 6.0);
        let beta = m0 * h;
        let gamma = (m1 - m0) * (0.5 * h);
        [
            alpha.dot(&alpha),
            2.0 * alpha.dot(&beta),
            beta.dot(&beta) + 2.0 * alpha.dot(&gamma),
            2.0 * beta.dot(&gamma),
            gamma.dot(&gamma),
        ]
    }

    /// Segment `i`'s speed `|c′|` as a function of `u` (the arc-length quadrature knows its
    /// segment: no search).
    fn segment_speed(&self, i: usize) -> SegmentSpeed {
        let (u0, u1) = (self.knots[i], self.knots[i + 1]);
        SegmentSpeed {
            start: u0,
            inverse_width: 1.0 / (u1 - u0),
            squared: self.speed_squared[i],
        }
    }

    fn build_table(&mut self) {
        let per_segment = TABLE_PER_SEGMENT;
        let mut us = vec![0.0];
        let mut ss = vec![0.0];
        for (segment, w) in self.knots.windows(2).enumerate() {
            let step = (w[1] - w[0]) / per_segment as f64;
            let speed = self.segment_speed(segment);
            for k in 0..per_segment {
                let (a, b) = (w[0] + k as f64 * step, w[0] + (k + 1) as f64 * step);
                let mid = 0.5 * (a + b);
                let half = 0.5 * (b - a);
                let len: f64 = GAUSS5
                    .iter()
                    .map(|(x, wt)| wt * speed.at(mid + half * x))
                    .sum::<f64>()
                    * half;
                us.push(b);
                ss.push(ss[ss.len() - 1] + len);
            }
        }
        self.table_u = us;
        self.table_s = ss;
    }

    /// The spline parameter at arc length `sigma`.
    fn parameter(&self, sigma: f64) -> f64 {
        let total = self.length();
        let s = sigma.clamp(0.0, total);
        let k = self
            .table_s
            .partition_point(|&v| v <= s)
            .saturating_sub(1)
            .min(self.table_s.len() - 2);
        let (s0, s1, u0, u1) = (
            self.table_s[k],
            self.table_s[k + 1],
            self.table_u[k],
            self.table_u[k + 1],
        );
        let mut u = u0 + (u1 - u0) * (s - s0) / (s1 - s0).max(f64::MIN_POSITIVE);
        // the table's interval k lies in the spline's segment k / TABLE_PER_SEGMENT
        let speed = self.segment_speed((k / TABLE_PER_SEGMENT).min(self.knots.len() - 2));
        // Newton on σ(u) − s with σ(u) = s0 + ∫_{u0}^{u} |c′|
        for _ in 0..3 {
            let mid = 0.5 * (u0 + u);
            let half = 0.5 * (u - u0);
            let len: f64 = GAUSS5
                .iter()
                .map(|(x, wt)| wt * speed.at(mid + half * x))
                .sum::<f64>()
                * half;
            let f = s0 + len - s;
            u -= f / speed.at(u).max(1e-12);
            u = u.clamp(u0, u1);
        }
        u
    }
}

impl Path for Spline {
    fn length(&self) -> f64 {
        self.table_s.last().copied().unwrap_or(0.0)
    }
    fn at(&self, sigma: f64) -> PathPoint {
        let u = self.parameter(sigma);
        let (p, d, dd) = self.eval(u);
        let speed = d.norm().max(1e-12);
        let h = d / speed;
        PathPoint {
            p,
            h,
            curvature: (dd - h * h.dot(&dd)) / (speed * speed),
        }
    }
}

/// Paths joined end to end (each piece should start where the previous one ends).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::paths::{Line, Path, Piecewise};
/// let a = Line::new(Vector3::zeros(), Vector3::z(), 0.01)?;
/// let b = Line::new(Vector3::new(0.0, 0.0, 0.01), Vector3::x(), 0.02)?;
/// let p = Piecewise::new(vec![Box::new(a), Box::new(b)])?;
/// assert!((p.length() - 0.03).abs() < 1e-15);
/// assert!((p.at(0.02).p.x - 0.01).abs() < 1e-15);
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
pub struct Piecewise {
    pieces: Vec<Box<dyn Path>>,
    starts: Vec<f64>,
    length: f64,
}

impl std::fmt::Debug for Piecewise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Piecewise")
            .field("pieces", &self.pieces.len())
            .field("length", &self.length)
            .finish()
    }
}

impl Piecewise {
    /// Joins `pieces` in order.
    ///
    /// # Errors
    /// For no pieces.
    pub fn new(pieces: Vec<Box<dyn Path>>) -> Result<Self, ControlError> {
        if pieces.is_empty() {
            return Err(invalid("piecewise path", "needs at least one piece"));
        }
        let mut starts = Vec::with_capacity(pieces.len());
        let mut length = 0.0;
        for p in &pieces {
            starts.push(length);
            length += p.length();
        }
        Ok(Self {
            pieces,
            starts,
            length,
        })
    }
}

impl Path for Piecewise {
    fn length(&self) -> f64 {
        self.length
    }
    fn at(&self, sigma: f64) -> PathPoint {
        let s = sigma.clamp(0.0, self.length);
        let k = self
            .starts
            .partition_point(|&v| v <= s)
            .saturating_sub(1)
            .min(self.pieces.len() - 1);
        self.pieces[k].at(s - self.starts[k])
    }
}

/// The cube tour of [`cube`] with its corners replaced by quarter circles of `radius` (m), so
/// that the path's curvature never exceeds `1/radius` (choose `radius ≥ 1/(κ B_max)` for a path
/// the saturated needle can follow; straight parts are `edge − 2·radius`).
///
/// # Errors
/// For `radius ≤ 0` or `2·radius > edge`.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::paths::{rounded_cube, Path};
/// let c = rounded_cube(Vector3::zeros(), 0.1, 0.04)?;
/// let expected = 8.0 * 0.1 - 7.0 * 2.0 * 0.04 + 7.0 * std::f64::consts::FRAC_PI_2 * 0.04;
/// assert!((c.length() - expected).abs() < 1e-12);
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
pub fn rounded_cube(
    origin: Vector3<f64>,
    edge: f64,
    radius: f64,
) -> Result<Piecewise, ControlError> {
    if !(edge.is_finite() && radius.is_finite() && radius > 0.0 && 2.0 * radius <= edge) {
        return Err(invalid("rounded cube", "needs 0 < 2·radius ≤ edge"));
    }
    let v: Vec<Vector3<f64>> = CUBE_TOUR
        .iter()
        .map(|c| Vector3::from(*c) * edge + origin)
        .collect();
    let mut pieces: Vec<Box<dyn Path>> = Vec::new();
    let edges = v.len() - 1;
    for k in 0..edges {
        let d = (v[k + 1] - v[k]) / edge;
        // the first edge starts at the vertex; later ones after the previous corner's arc; the last
        // ends at the start vertex without a final arc
        let start = if k == 0 { v[k] } else { v[k] + d * radius };
        let end = if k + 1 == edges {
            v[k + 1]
        } else {
            v[k + 1] - d * radius
        };
        pieces.push(Box::new(Line::new(start, d, (end - start).norm())?));
        if k + 1 < edges {
            let d2 = (v[k + 2] - v[k + 1]) / edge;
            let center = v[k + 1] - d * radius + d2 * radius;
            pieces.push(Box::new(Circle::new(
                center,
                radius,
                -d2,
                d,
                std::f64::consts::FRAC_PI_2,
            )?));
        }
    }
    Piecewise::new(pieces)
}

/// Vertices of the edge tour of the unit cube used by [`cube`] and [`rounded_cube`].
const CUBE_TOUR: [[f64; 3]; 9] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
];

/// The thesis's cube test path (§3.5.7): a tour along 8 edges of a cube of side `edge` (m)
/// starting at `origin`, splined through each edge's end and third points so that edges stay
/// nearly straight and corners are rounded.
///
/// # Errors
/// For a non-positive edge.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::paths::{cube, Path};
/// let c = cube(Vector3::zeros(), 0.08)?;
/// assert!(c.length() > 8.0 * 0.08 && c.length() < 8.3 * 0.08); // rounded corners overshoot slightly
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
pub fn cube(origin: Vector3<f64>, edge: f64) -> Result<Spline, ControlError> {
    if !(edge.is_finite() && edge > 0.0) {
        return Err(invalid("cube", "edge must be positive"));
    }
    let mut pts = Vec::new();
    for w in CUBE_TOUR.windows(2) {
        let (a, b) = (
            Vector3::from(w[0]) * edge + origin,
            Vector3::from(w[1]) * edge + origin,
        );
        pts.push(a);
        pts.push(a + (b - a) / 3.0);
        pts.push(a + (b - a) * (2.0 / 3.0));
    }
    pts.push(origin);
    Spline::through(&pts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// `σ(u)` by composite 5-point Gauss over 400 pieces per segment, with the speed from the
    /// segment's tangent (`Local::tangent`, not the quartic the inversion uses).
    fn arc_length_to(spline: &Spline, u: f64) -> f64 {
        let mut total = 0.0;
        for i in 0..spline.knots.len() - 1 {
            let (a, b) = (spline.knots[i], spline.knots[i + 1].min(u));
            if b <= a {
                break;
            }
            let pieces = 400;
            let width = (b - a) / pieces as f64;
            for k in 0..pieces {
                let mid = a + (k as f64 + 0.5) * width;
                total += GAUSS5
                    .iter()
                    .map(|(x, w)| w * spline.local(i, mid + 0.5 * width * x).tangent().norm())
                    .sum::<f64>()
                    * 0.5
                    * width;
            }
        }
        total
    }

    /// On 300 random splines of the Monte Carlo study's kind (4 … 10 points in a 200 mm box),
    /// the parameter found for σ has the arc length σ to 1e-5 m by an independent quadrature
    /// (measured: 6.9e-6 m at worst, where the speed changes fast within a table interval and
    /// its 5-point rule is least accurate; Newton to convergence gives the same).
    #[test]
    fn the_arc_length_inversion_converges_on_random_splines() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut worst = 0.0f64;
        for _ in 0..300 {
            let n = rng.random_range(4..=10);
            let points: Vec<Vector3<f64>> = (0..n)
                .map(|_| {
                    Vector3::new(
                        rng.random_range(0.0..0.2),
                        rng.random_range(0.0..0.2),
                        rng.random_range(0.0..0.2),
                    )
                })
                .collect();
            let spline = Spline::through(&points).expect("distinct random points");
            for k in 0..40 {
                let sigma = spline.length() * k as f64 / 39.0;
                let u = spline.parameter(sigma);
                worst = worst.max((arc_length_to(&spline, u) - sigma).abs());
            }
        }
        eprintln!("worst arc-length error {worst:e} m");
        assert!(worst < 1e-5, "{worst:e}");
    }
}
