//! Synthetic frames of a needle seen by a camera: a thick polyline with a flat tip, blur,
//! noise and uneven light; the tests' ground truth.

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

use super::{GreyImage, PinholeCamera};

/// How a synthetic frame looks.
///
/// # Example
/// ```
/// let s = steer_cameras::RenderSettings::default();
/// assert_eq!((s.background, s.needle), (200.0, 40.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSettings {
    /// Needle width in the image, px.
    pub width_px: f64,
    /// Background grey level at the image centre.
    pub background: f64,
    /// Needle grey level.
    pub needle: f64,
    /// Change of the background's brightness from the left to the right edge (uneven light).
    pub light_gradient: f64,
    /// Standard deviation of the pixel noise, grey levels.
    pub noise_std: f64,
    /// Blur with a 3 × 3 box before the noise.
    pub blur: bool,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width_px: 6.0,
            background: 200.0,
            needle: 40.0,
            light_gradient: 40.0,
            noise_std: 5.0,
            blur: true,
            seed: 1,
        }
    }
}

/// Renders the needle along `polyline` (world points, m, the last one the tip) as `camera`
/// sees it, and returns the frame with the tip's true pixel. Joints are round and the tip is
/// flat, its edge through the tip point, so the tip is where the needle's level falls halfway
/// to the background.
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use steer_cameras::{PinholeCamera, RenderSettings, render_needle};
/// let cam = PinholeCamera::ideal(800.0, 64, 48, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.3));
/// let line = [Vector3::new(-0.01, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.0)];
/// let (frame, tip) = render_needle(&cam, &line, &RenderSettings::default());
/// assert_eq!((frame.width, frame.height), (64, 48));
/// assert!((tip.unwrap().x - 31.5).abs() < 1e-12);
/// ```
pub fn render_needle(
    camera: &PinholeCamera,
    polyline: &[Vector3<f64>],
    s: &RenderSettings,
) -> (GreyImage, Option<Vector2<f64>>) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let pts: Vec<Vector2<f64>> = polyline.iter().filter_map(|p| camera.project(p)).collect();
    let mut cover = vec![0.0f64; w * h];
    let r = s.width_px / 2.0;
    for (k, seg) in pts.windows(2).enumerate() {
        let last = k + 2 == pts.len();
        let (a, b) = (seg[0], seg[1]);
        let d = b - a;
        let len = d.norm();
        if len.is_nan() || len <= 0.0 {
            continue;
        }
        let dir = d / len;
        let lo = a.inf(&b).add_scalar(-r - 2.0);
        let hi = a.sup(&b).add_scalar(r + 2.0);
        let x0 = lo.x.floor().max(0.0) as usize;
        let y0 = lo.y.floor().max(0.0) as usize;
        let x1 = (hi.x.ceil().max(0.0) as usize).min(w.saturating_sub(1));
        let y1 = (hi.y.ceil().max(0.0) as usize).min(h.saturating_sub(1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let p = Vector2::new(x as f64, y as f64) - a;
                let along = p.dot(&dir);
                let c = if last && along >= len - 1.0 {
                    // flat tip: antialiased across the edge through the tip
                    let perp = (p - dir * along).norm();
                    (0.5 + r - perp).clamp(0.0, 1.0) * (0.5 - (along - len)).clamp(0.0, 1.0)
                } else {
                    let t = along.clamp(0.0, len);
                    (0.5 + r - (p - dir * t).norm()).clamp(0.0, 1.0)
                };
                let i = y * w + x;
                cover[i] = cover[i].max(c);
            }
        }
    }
    let mut level: Vec<f64> = (0..w * h)
        .map(|i| {
            let x = (i % w) as f64 / (w.max(2) - 1) as f64 - 0.5;
            let bg = s.background + s.light_gradient * x;
            bg + (s.needle - bg) * cover[i]
        })
        .collect();
    if s.blur {
        let src = level.clone();
        for y in 0..h {
            for x in 0..w {
                let (mut sum, mut n) = (0.0, 0.0);
                for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                    for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                        sum += src[yy * w + xx];
                        n += 1.0;
                    }
                }
                level[y * w + x] = sum / n;
            }
        }
    }
    let mut rng = StdRng::seed_from_u64(s.seed);
    let noise = Normal::new(0.0, s.noise_std.max(0.0)).ok();
    let data = level
        .iter()
        .map(|v| {
            let n = noise.as_ref().map_or(0.0, |d| d.sample(&mut rng));
            (v + n).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    let frame = GreyImage {
        width: w,
        height: h,
        data,
    };
    (frame, pts.last().copied())
}
