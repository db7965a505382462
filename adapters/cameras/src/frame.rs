//! An 8-bit grey frame, from a PNG file, an image folder or an OpenIGTLink IMAGE.

use std::path::Path;

use super::CameraError;
#[cfg(feature = "igtl")]
use steer_igtl::Image;

/// A `width × height` 8-bit grey frame, row by row.
///
/// # Example
/// ```
/// let f = steer_cameras::GreyImage::new(3, 2, vec![0, 10, 20, 30, 40, 50])?;
/// assert_eq!(f.at(2, 1), 50);
/// assert!((f.bilinear(0.5, 0.5) - 20.0).abs() < 1e-12);
/// # Ok::<(), steer_cameras::CameraError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GreyImage {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Pixels, row by row.
    pub data: Vec<u8>,
}

impl GreyImage {
    /// A frame of these pixels.
    ///
    /// # Errors
    /// [`CameraError::Frame`] when `data` does not hold `width × height` pixels.
    pub fn new(width: usize, height: usize, data: Vec<u8>) -> Result<Self, CameraError> {
        if width.checked_mul(height) != Some(data.len()) || width == 0 || height == 0 {
            return Err(CameraError::Frame {
                name: "(pixels)".into(),
                why: format!("{} bytes for {width} × {height}", data.len()),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// The pixel at column `x`, row `y` (0 outside the frame).
    pub fn at(&self, x: usize, y: usize) -> u8 {
        if x < self.width && y < self.height {
            self.data[y * self.width + x]
        } else {
            0
        }
    }

    /// Bilinear interpolation at `(x, y)` (pixel centres at integers; clamped at the border).
    pub fn bilinear(&self, x: f64, y: f64) -> f64 {
        let xm = (self.width - 1) as f64;
        let ym = (self.height - 1) as f64;
        let (x, y) = (x.clamp(0.0, xm), y.clamp(0.0, ym));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let p = |x: usize, y: usize| f64::from(self.data[y * self.width + x]);
        (p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy)
            + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy
    }

    /// Reads a PNG (converted to grey).
    ///
    /// # Errors
    /// [`CameraError::Frame`] naming the file.
    ///
    /// # Example
    /// ```no_run
    /// let f = steer_cameras::GreyImage::load("frames/0001.png".as_ref())?;
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn load(path: &Path) -> Result<Self, CameraError> {
        let img = image::open(path).map_err(|e| CameraError::Frame {
            name: path.display().to_string(),
            why: e.to_string(),
        })?;
        let grey = img.to_luma8();
        let (w, h) = grey.dimensions();
        Self::new(w as usize, h as usize, grey.into_raw())
    }

    /// The PNG frames of a folder, in file-name order.
    ///
    /// # Errors
    /// [`CameraError::Frame`] for an unreadable folder or frame.
    ///
    /// # Example
    /// ```no_run
    /// let frames = steer_cameras::GreyImage::folder("frames".as_ref())?;
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn folder(dir: &Path) -> Result<Vec<Self>, CameraError> {
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .map_err(|e| CameraError::Frame {
                name: dir.display().to_string(),
                why: e.to_string(),
            })?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        files.sort();
        files.iter().map(|p| Self::load(p)).collect()
    }

    /// An OpenIGTLink IMAGE of one 8-bit component (a camera node's frame).
    ///
    /// # Errors
    /// [`CameraError::Frame`] for another scalar type, several components or a 3D volume.
    ///
    /// # Example
    /// ```
    /// let img = steer_igtl::Image::grey8(2, 1, vec![5, 6]);
    /// assert_eq!(steer_cameras::GreyImage::from_igtl(&img)?.at(1, 0), 6);
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    #[cfg(feature = "igtl")]
    pub fn from_igtl(img: &Image) -> Result<Self, CameraError> {
        if img.scalar_type != 3 || img.components != 1 || img.sub_size[2] != 1 {
            return Err(CameraError::Frame {
                name: "IMAGE".into(),
                why: format!(
                    "scalar type {}, {} components, depth {}: a camera frame is one 8-bit plane",
                    img.scalar_type, img.components, img.sub_size[2]
                ),
            });
        }
        Self::new(
            usize::from(img.sub_size[0]),
            usize::from(img.sub_size[1]),
            img.data.clone(),
        )
    }
}
