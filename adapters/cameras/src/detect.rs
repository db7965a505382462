//! The needle's tip in a grey frame: Otsu's threshold, 8-connected components, the most
//! elongated large component, its extreme point along the insertion direction, refined along
//! the needle's axis to where the grey level crosses halfway between needle and background.

use nalgebra::{Matrix2, Vector2};

use super::{CameraError, GreyImage};

/// Detection settings.
///
/// # Example
/// ```
/// let s = steer_cameras::DetectSettings::default();
/// assert!(s.dark_needle && s.min_area == 30);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectSettings {
    /// The needle is darker than the background (a backlit phantom); otherwise brighter.
    pub dark_needle: bool,
    /// Smallest component that can be the needle, px.
    pub min_area: usize,
    /// Roughly where the needle points in the image (the insertion direction); the tip is its
    /// extreme point this way.
    pub direction: Vector2<f64>,
    /// Open the thresholded mask (3 × 3 erosion, then dilation) before the components: specks
    /// and one-pixel bridges of noise go, the needle (wider than 3 px) stays.
    pub opening: bool,
}

impl Default for DetectSettings {
    fn default() -> Self {
        Self {
            dark_needle: true,
            min_area: 30,
            direction: Vector2::x(),
            opening: true,
        }
    }
}

/// The pixels above `threshold`, opened by a 3 × 3 square when `opening` (erosion, then
/// dilation); the work is over the foreground pixels only, which are few.
fn foreground(diff: &[u8], w: usize, h: usize, threshold: u8, opening: bool) -> Vec<bool> {
    let raw: Vec<bool> = diff.iter().map(|p| *p > threshold).collect();
    if !opening {
        return raw;
    }
    let around = |i: usize| {
        let (x, y) = (i % w, i / w);
        let (x0, x1) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let (y0, y1) = (y.saturating_sub(1), (y + 1).min(h - 1));
        (y0..=y1).flat_map(move |yy| (x0..=x1).map(move |xx| yy * w + xx))
    };
    let interior = |i: usize| {
        let (x, y) = (i % w, i / w);
        x > 0 && y > 0 && x + 1 < w && y + 1 < h
    };
    let mut opened = vec![false; raw.len()];
    for (i, _) in raw.iter().enumerate().filter(|(_, f)| **f) {
        // eroded: the whole 3 × 3 square is foreground; dilated: its square is set
        if interior(i) && around(i).all(|j| raw[j]) {
            for j in around(i) {
                opened[j] = true;
            }
        }
    }
    opened
}

/// A detected tip.
///
/// # Example
/// A rendered needle along the image's x axis: an elongated component whose axis points to the tip.
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use steer_cameras::{detect_tip, render_needle, DetectSettings, PinholeCamera, RenderSettings};
/// let cam = PinholeCamera::ideal(1000.0, 320, 240, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let needle = [Vector3::new(-0.03, 0.0, 0.0), Vector3::new(0.004, 0.0, 0.0)];
/// let (frame, _) = render_needle(&cam, &needle, &RenderSettings::default());
/// let found = detect_tip(&frame, &DetectSettings::default())?;
/// assert!((found.axis.norm() - 1.0).abs() < 1e-9 && found.axis.x > 0.99);
/// assert!(found.area > 100 && found.elongation > 5.0 && found.threshold > 0);
/// # Ok::<(), steer_cameras::CameraError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipDetection {
    /// The tip, px (sub-pixel).
    pub tip: Vector2<f64>,
    /// The needle's axis near the tip (unit, toward the tip).
    pub axis: Vector2<f64>,
    /// Otsu's threshold on the contrast to the background, grey levels.
    pub threshold: u8,
    /// The needle component's area, px.
    pub area: usize,
    /// Its elongation: the ratio of its principal standard deviations.
    pub elongation: f64,
}

/// Side of the tiles of the background model, px.
const TILE: usize = 32;

/// Background subtraction: the background is each 32 × 32 tile's upper quartile (lower for a
/// bright needle), robust to the needle's few pixels, interpolated bilinearly between tile
/// centres; the result is how much darker (brighter) than the background each pixel is.
fn contrast(img: &GreyImage, dark: bool) -> Vec<u8> {
    let (w, h) = (img.width, img.height);
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let mut tiles = vec![0.0f64; tw * th];
    for ty in 0..th {
        for tx in 0..tw {
            let mut hist = [0u32; 256];
            let mut n = 0u32;
            for y in ty * TILE..((ty + 1) * TILE).min(h) {
                for x in tx * TILE..((tx + 1) * TILE).min(w) {
                    hist[usize::from(img.data[y * w + x])] += 1;
                    n += 1;
                }
            }
            let target = if dark { n * 3 / 4 } else { n / 4 };
            let mut seen = 0;
            let mut level = 0;
            for (v, &c) in hist.iter().enumerate() {
                seen += c;
                if seen > target {
                    level = v;
                    break;
                }
            }
            tiles[ty * tw + tx] = level as f64;
        }
    }
    let tile = |tx: isize, ty: isize| {
        let tx = tx.clamp(0, tw as isize - 1) as usize;
        let ty = ty.clamp(0, th as isize - 1) as usize;
        tiles[ty * tw + tx]
    };
    let half = TILE as f64 / 2.0;
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        let fy = (y as f64 - half + 0.5) / TILE as f64;
        let ty = fy.floor();
        let ay = fy - ty;
        for x in 0..w {
            let fx = (x as f64 - half + 0.5) / TILE as f64;
            let tx = fx.floor();
            let ax = fx - tx;
            let (tx, ty) = (tx as isize, ty as isize);
            let bg = (tile(tx, ty) * (1.0 - ax) + tile(tx + 1, ty) * ax) * (1.0 - ay)
                + (tile(tx, ty + 1) * (1.0 - ax) + tile(tx + 1, ty + 1) * ax) * ay;
            let p = f64::from(img.data[y * w + x]);
            let d = if dark { bg - p } else { p - bg };
            out[y * w + x] = d.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// Otsu's threshold: the level that maximises the between-class variance.
fn otsu(data: &[u8]) -> u8 {
    let mut hist = [0u64; 256];
    for &p in data {
        hist[usize::from(p)] += 1;
    }
    let total = data.len() as f64;
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &n)| i as f64 * n as f64)
        .sum();
    let (mut w0, mut sum0, mut best, mut best_t) = (0.0, 0.0, -1.0, 0u8);
    for (t, &n) in hist.iter().enumerate() {
        w0 += n as f64;
        sum0 += t as f64 * n as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_t = t as u8;
        }
    }
    best_t
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Finds the needle's tip in `img`.
///
/// # Errors
/// [`CameraError::NoNeedle`] for a frame without a component of `min_area` pixels, or one
/// whose tip region leaves the frame.
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use steer_cameras::{detect_tip, render_needle, DetectSettings, PinholeCamera, RenderSettings};
/// let cam = PinholeCamera::ideal(1000.0, 320, 240, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let needle = [Vector3::new(-0.03, 0.001, 0.0), Vector3::new(0.004, -0.002, 0.0)];
/// let (frame, truth) = render_needle(&cam, &needle, &RenderSettings::default());
/// let found = detect_tip(&frame, &DetectSettings::default())?;
/// assert!((found.tip - truth.unwrap()).norm() < 0.5);
/// # Ok::<(), steer_cameras::CameraError>(())
/// ```
pub fn detect_tip(img: &GreyImage, s: &DetectSettings) -> Result<TipDetection, CameraError> {
    let (w, h) = (img.width, img.height);
    let diff = contrast(img, s.dark_needle);
    let threshold = otsu(&diff);
    let mask = foreground(&diff, w, h, threshold, s.opening);
    let fg = |i: usize| mask[i];
    // two-pass labelling with union-find, 8-connected
    let mut labels = vec![0u32; w * h];
    let mut parent: Vec<u32> = vec![0];
    for y in 0..h {
        for x in 0..w {
            if !fg(y * w + x) {
                continue;
            }
            let mut neighbours = [0u32; 4];
            let mut n = 0;
            let mut look = |xx: isize, yy: isize| {
                if xx >= 0 && yy >= 0 && (xx as usize) < w {
                    let l = labels[yy as usize * w + xx as usize];
                    if l != 0 {
                        neighbours[n] = l;
                        n += 1;
                    }
                }
            };
            let (xi, yi) = (x as isize, y as isize);
            look(xi - 1, yi);
            look(xi - 1, yi - 1);
            look(xi, yi - 1);
            look(xi + 1, yi - 1);
            let label = if n == 0 {
                let l = parent.len() as u32;
                parent.push(l);
                l
            } else {
                let root = (0..n)
                    .map(|k| find(&mut parent, neighbours[k]))
                    .min()
                    .unwrap_or(0);
                for &l in &neighbours[..n] {
                    let r = find(&mut parent, l);
                    parent[r as usize] = root;
                }
                root
            };
            labels[y * w + x] = label;
        }
    }
    // moments per root
    let mut stats = vec![[0.0f64; 6]; parent.len()];
    for y in 0..h {
        for x in 0..w {
            let l = labels[y * w + x];
            if l == 0 {
                continue;
            }
            let r = find(&mut parent, l) as usize;
            labels[y * w + x] = r as u32;
            let (xf, yf) = (x as f64, y as f64);
            let m = &mut stats[r];
            m[0] += 1.0;
            m[1] += xf;
            m[2] += yf;
            m[3] += xf * xf;
            m[4] += yf * yf;
            m[5] += xf * yf;
        }
    }
    let shape = |m: &[f64; 6]| {
        let n = m[0];
        let (cx, cy) = (m[1] / n, m[2] / n);
        let cov = Matrix2::new(
            m[3] / n - cx * cx,
            m[5] / n - cx * cy,
            m[5] / n - cx * cy,
            m[4] / n - cy * cy,
        );
        let e = cov.symmetric_eigen();
        let (i, j) = if e.eigenvalues[0] >= e.eigenvalues[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        let elong = (e.eigenvalues[i].max(0.0) / e.eigenvalues[j].max(1e-6)).sqrt();
        (
            Vector2::new(cx, cy),
            e.eigenvectors.column(i).into_owned(),
            elong,
        )
    };
    let best = stats
        .iter()
        .enumerate()
        .filter(|(_, m)| m[0] >= s.min_area as f64)
        .map(|(l, m)| (l, m[0] * shape(m).2))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(l, _)| l)
        .ok_or_else(|| CameraError::NoNeedle {
            why: format!(
                "no component of {} px or more (threshold {threshold})",
                s.min_area
            ),
        })?;
    let (centroid, mut axis, elongation) = shape(&stats[best]);
    if axis.dot(&s.direction) < 0.0 {
        axis = -axis;
    }
    // the coarse tip: the component's extreme pixel along the axis
    let (mut far, mut tip) = (f64::NEG_INFINITY, centroid);
    for y in 0..h {
        for x in 0..w {
            if labels[y * w + x] as usize == best {
                let p = Vector2::new(x as f64, y as f64);
                let a = (p - centroid).dot(&axis);
                if a > far {
                    far = a;
                    tip = p;
                }
            }
        }
    }
    // the centre line near the tip: the mean of the component's pixels within 15 px behind it
    let (mut sum, mut n) = (Vector2::zeros(), 0.0);
    let normal = Vector2::new(-axis.y, axis.x);
    let (x0, x1) = (tip.x - 20.0, tip.x + 20.0);
    let (y0, y1) = (tip.y - 20.0, tip.y + 20.0);
    for y in (y0.max(0.0) as usize)..=(y1.max(0.0) as usize).min(h - 1) {
        for x in (x0.max(0.0) as usize)..=(x1.max(0.0) as usize).min(w - 1) {
            if labels[y * w + x] as usize == best {
                let p = Vector2::new(x as f64, y as f64);
                let back = (tip - p).dot(&axis);
                if (2.0..15.0).contains(&back) {
                    sum += p;
                    n += 1.0;
                }
            }
        }
    }
    let line = if n > 0.0 { sum / n } else { tip };
    let base = tip + normal * (line - tip).dot(&normal);
    // the grey level along the centre line: needle behind, background ahead, the tip halfway
    // three lines across the needle's middle, averaged against the noise
    let sample = |t: f64| {
        let p = base + axis * t;
        (-1..=1)
            .map(|k| {
                let q = p + normal * f64::from(k);
                img.bilinear(q.x, q.y)
            })
            .sum::<f64>()
            / 3.0
    };
    let inside = (0..8).map(|k| sample(-4.0 - f64::from(k))).sum::<f64>() / 8.0;
    let outside = (0..4).map(|k| sample(3.0 + f64::from(k))).sum::<f64>() / 4.0;
    let half = (inside + outside) / 2.0;
    let step = 0.05;
    let mut t = -3.0;
    let mut prev = sample(t);
    let mut crossing = None;
    while t < 3.0 {
        let next = sample(t + step);
        if (prev - half) * (next - half) <= 0.0 && (prev - next).abs() > 1e-12 {
            // the crossing nearest the coarse tip (noise can add far ones)
            let c = t + step * (half - prev) / (next - prev);
            if crossing.is_none_or(|best: f64| c.abs() < best.abs()) {
                crossing = Some(c);
            }
        }
        prev = next;
        t += step;
    }
    let refined = crossing.map_or(base, |c| base + axis * c);
    if !(refined.x >= 0.0 && refined.y >= 0.0 && refined.x < w as f64 && refined.y < h as f64) {
        return Err(CameraError::NoNeedle {
            why: "the tip leaves the frame".into(),
        });
    }
    Ok(TipDetection {
        tip: refined,
        axis,
        threshold,
        area: stats[best][0] as usize,
        elongation,
    })
}
