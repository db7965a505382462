//! Camera tip tracking against the renderer's ground truth: the tip in 2D to ≤ 0.3 px RMS at
//! σ = 5 grey levels, two views to ≤ 0.1 mm RMS in 3D at the stated geometry, the distortion
//! model's inverse, and the calibration readers.
#![expect(
    clippy::float_cmp,
    reason = "values read from a calibration file must come back exactly"
)]

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use steer_cameras::{
    DetectSettings, PinholeCamera, RenderSettings, detect_tip, render_needle, triangulate,
};

/// Two 640 × 480 cameras with 16 mm lenses (f = 1200 px), 250 mm from the phantom, 30°
/// apart about the vertical: a typical two-camera needle rig (the thesis's camera noise is
/// 0.052 mm per axis).
fn rig() -> (PinholeCamera, PinholeCamera) {
    let view = |angle: f64| {
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), angle).into_inner();
        PinholeCamera {
            distortion: [-0.12, 0.05, 0.0005, -0.0003, 0.0],
            ..PinholeCamera::ideal(1200.0, 640, 480, r, Vector3::new(0.0, 0.0, 0.25))
        }
    };
    let half = std::f64::consts::FRAC_PI_6 / 2.0;
    (view(-half), view(half))
}

/// A needle of 30 mm ending at `tip`, heading mostly along +x with some tilt.
fn needle(tip: Vector3<f64>, heading: Vector3<f64>) -> Vec<Vector3<f64>> {
    let h = heading.normalize();
    (0..=10)
        .map(|k| tip - h * (0.03 * f64::from(10 - k) / 10.0))
        .collect()
}

fn random_pose(rng: &mut StdRng) -> (Vector3<f64>, Vector3<f64>) {
    let tip = Vector3::new(
        rng.random_range(-0.01..0.02),
        rng.random_range(-0.015..0.015),
        rng.random_range(-0.01..0.01),
    );
    let heading = Vector3::new(
        1.0,
        rng.random_range(-0.4..0.4),
        rng.random_range(-0.3..0.3),
    );
    (tip, heading)
}

#[test]
fn the_tip_is_found_to_a_third_of_a_pixel_at_five_grey_levels_of_noise() {
    let (cam, _) = rig();
    let mut rng = StdRng::seed_from_u64(3);
    let mut sq = 0.0;
    let frames = 60;
    for k in 0..frames {
        let (tip, heading) = random_pose(&mut rng);
        let settings = RenderSettings {
            seed: k,
            ..RenderSettings::default()
        };
        let (frame, truth) = render_needle(&cam, &needle(tip, heading), &settings);
        let found = detect_tip(&frame, &DetectSettings::default()).unwrap();
        sq += (found.tip - truth.unwrap()).norm_squared();
    }
    let rms = (sq / frames as f64).sqrt();
    eprintln!("2D tip error {rms:.3} px RMS over {frames} frames");
    assert!(rms <= 0.3, "{rms} px RMS");
}

/// Dark specks and a 2-pixel hair from the tip (dust on the phantom): the opening removes them
/// from the mask, so the tip is not moved to the hair's end (the hair's grey levels still bias
/// the sub-pixel refinement where it joins: the opening cleans the mask, not the image).
#[test]
fn the_opening_keeps_specks_and_a_hair_off_the_tip() {
    let (cam, _) = rig();
    let (tip, heading) = (Vector3::new(0.004, 0.002, 0.0), Vector3::new(1.0, 0.1, 0.0));
    let (mut frame, truth) = render_needle(&cam, &needle(tip, heading), &RenderSettings::default());
    let truth = truth.unwrap();
    let w = frame.width;
    let (tx, ty) = (truth.x.round() as usize, truth.y.round() as usize);
    // a hair 2 px wide leaving the tip forward at 45°, 20 px long
    for k in 0..22 {
        for t in 0..2 {
            frame.data[(ty + k + t) * w + tx + k] = 40;
        }
    }
    // specks of 2 × 2 px scattered over the frame
    let mut rng = StdRng::seed_from_u64(9);
    for _ in 0..200 {
        let (x, y) = (
            rng.random_range(1..w - 3),
            rng.random_range(1..frame.height - 3),
        );
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            frame.data[(y + dy) * w + x + dx] = 40;
        }
    }
    let opened = detect_tip(&frame, &DetectSettings::default()).unwrap();
    let raw = detect_tip(
        &frame,
        &DetectSettings {
            opening: false,
            ..DetectSettings::default()
        },
    );
    let raw_error = raw.map_or(f64::NAN, |d| (d.tip - truth).norm());
    eprintln!(
        "tip error with the opening {:.3} px, without {raw_error:.3} px",
        (opened.tip - truth).norm()
    );
    // without it the hair is the needle's tip (26.5 px off); with it the mask is the needle's,
    // and the hair's grey levels where it joins cost about a pixel (1.04 px measured)
    assert!((opened.tip - truth).norm() < 1.5);
    assert!(raw_error > 10.0, "{raw_error}");
}

#[test]
fn two_views_give_the_tip_to_a_tenth_of_a_millimetre() {
    let (left, right) = rig();
    let mut rng = StdRng::seed_from_u64(9);
    let (mut sq, mut nees) = (0.0, 0.0);
    let frames = 40;
    for k in 0..frames {
        let (tip, heading) = random_pose(&mut rng);
        let line = needle(tip, heading);
        let see = |cam: &PinholeCamera, seed: u64| {
            let s = RenderSettings {
                seed,
                ..RenderSettings::default()
            };
            let (frame, _) = render_needle(cam, &line, &s);
            detect_tip(&frame, &DetectSettings::default()).unwrap().tip
        };
        let (a, b) = (see(&left, 2 * k), see(&right, 2 * k + 1));
        // 0.1 px: the detector's error at σ = 5 grey levels (the 2D test measures 0.06 px)
        let t = triangulate(&left, &a, &right, &b, 0.1).unwrap();
        let e = t.position - tip;
        sq += e.norm_squared();
        nees += e.dot(&(t.covariance.try_inverse().unwrap() * e));
    }
    let rms = (sq / frames as f64).sqrt();
    let nees = nees / frames as f64;
    eprintln!(
        "3D tip error {:.4} mm RMS over {frames} frame pairs; mean NEES {nees:.2}",
        rms * 1e3
    );
    assert!(rms <= 1e-4, "{} mm RMS", rms * 1e3);
    // the covariance from 0.1 px of pixel noise is of the right size: NEES within 0.3–10
    assert!((0.3..10.0).contains(&nees), "NEES {nees}");
}

#[test]
fn the_distortion_model_inverts_and_matches_opencvs_formula() {
    let (cam, _) = rig();
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..200 {
        let p = Vector3::new(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.04..0.04),
            rng.random_range(-0.05..0.05),
        );
        let px = cam.project(&p).unwrap();
        let (o, d) = cam.ray(&px);
        // the point lies on its own pixel's ray
        let off = (p - o) - d * (p - o).dot(&d);
        assert!(off.norm() < 1e-9, "{}", off.norm());
    }
    // OpenCV's plumb-bob at one point, by hand: x' = 0.1, y' = −0.05
    let c = PinholeCamera {
        distortion: [-0.2, 0.1, 0.001, 0.002, 0.01],
        ..PinholeCamera::ideal(1000.0, 640, 480, Matrix3::identity(), Vector3::zeros())
    };
    let (x, y) = (0.1, -0.05);
    let r2: f64 = x * x + y * y;
    let radial = 1.0 - 0.2 * r2 + 0.1 * r2 * r2 + 0.01 * r2 * r2 * r2;
    let xd = x * radial + 2.0 * 0.001 * x * y + 0.002 * (r2 + 2.0 * x * x);
    let yd = y * radial + 0.001 * (r2 + 2.0 * y * y) + 2.0 * 0.002 * x * y;
    let px = c.project(&Vector3::new(x, y, 1.0)).unwrap();
    let want = Vector2::new(1000.0 * xd + 319.5, 1000.0 * yd + 239.5);
    assert!((px - want).norm() < 1e-9);
}

#[test]
fn opencv_and_ros_calibration_files_are_read_and_bad_ones_refused() {
    let opencv = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n\
        camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1.2e+03, 0., 3.2e+02, 0., 1.21e+03, 2.4e+02, 0., 0., 1. ]\n\
        distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.12, 0.05, 5.e-04, -3.e-04, 0. ]\n";
    let cam = PinholeCamera::from_yaml(opencv, "cam0.yml", Matrix3::identity(), Vector3::zeros())
        .unwrap();
    assert_eq!(
        (cam.fx, cam.fy, cam.cx, cam.cy),
        (1200.0, 1210.0, 320.0, 240.0)
    );
    assert_eq!(cam.distortion, [-0.12, 0.05, 5e-4, -3e-4, 0.0]);
    for (text, needle) in [
        ("image_width: 640\nimage_height: 480\n", "camera_matrix"),
        (
            &opencv.replace("1.2e+03, 0., 3.2e+02,", "1.2e+03, 0.,"),
            "expected 9",
        ),
        (&opencv.replace("image_width: 640\n", ""), "image_width"),
        (
            &opencv.replace(
                "-0.12, 0.05, 5.e-04, -3.e-04, 0.",
                "-0.12, 0.05, 5.e-04, -3.e-04, 0., 0.3",
            ),
            "higher terms",
        ),
        (
            "image_width: 640\nimage_height: 480\ndistortion_model: equidistant\ncamera_matrix:\n  data: [1,0,0,0,1,0,0,0,1]\ndistortion_coefficients:\n  data: [0,0,0,0]\n",
            "equidistant",
        ),
    ] {
        let err = PinholeCamera::from_yaml(text, "cam1.yml", Matrix3::identity(), Vector3::zeros())
            .unwrap_err()
            .to_string();
        assert!(err.contains("cam1.yml") && err.contains(needle), "{err}");
    }
}

/// Collects the tip positions the runner passes on.
struct Collect(Vec<(f64, Vector3<f64>)>);

impl steer_runner::ClosedLoop<1> for Collect {
    type Record = ();
    fn measure(
        &mut self,
        _: usize,
        r: &steer_framework::Stamped<&[f64]>,
    ) -> Result<(), steer_runner::BoxError> {
        self.0
            .push((r.t, Vector3::new(r.value[0], r.value[1], r.value[2])));
        Ok(())
    }
    fn control(
        &mut self,
        _: f64,
    ) -> Result<(nalgebra::SVector<f64, 1>, ()), steer_runner::BoxError> {
        Ok((nalgebra::SVector::zeros(), ()))
    }
}

#[test]
fn the_stereo_camera_feeds_the_runner_and_a_lost_frame_is_only_missed() {
    use steer_cameras::{GreyImage, StereoTipSensor};
    use steer_runner::{LogEntry, RunSettings, Runner};
    let (left, right) = rig();
    // the needle advances 10 mm along +x at 30 Hz; frame 7 is blank in the left view
    let tips: Vec<Vector3<f64>> = (0..30)
        .map(|k| Vector3::new(-0.005 + 1e-2 * f64::from(k) / 30.0, 0.002, 0.001))
        .collect();
    let heading = Vector3::new(1.0, 0.1, -0.05);
    let frames = tips
        .iter()
        .enumerate()
        .map(|(k, tip)| {
            let draw = |cam: &PinholeCamera, seed: u64| {
                let s = RenderSettings {
                    seed,
                    ..RenderSettings::default()
                };
                render_needle(cam, &needle(*tip, heading), &s).0
            };
            let l = if k == 7 {
                GreyImage::new(640, 480, vec![200; 640 * 480]).unwrap()
            } else {
                draw(&left, 2 * k as u64)
            };
            (l, draw(&right, 2 * k as u64 + 1))
        })
        .collect();
    let camera =
        StereoTipSensor::new(left, right, frames, 30.0, DetectSettings::default(), 0.1).unwrap();
    let mut app = Collect(Vec::new());
    let summary = Runner::<1>::new(RunSettings::simulated(0.2, 1.0))
        .unwrap()
        .with_sensor(camera)
        .with_actuator(steer_runner::ReplayActuator::<1>::new(
            &steer_runner::Recording::parse("", "none").unwrap(),
        ))
        .run(&mut app, &mut |_: &LogEntry<'_, ()>| Ok(()))
        .unwrap();
    assert_eq!(summary.sensors[0].missed, 1);
    assert_eq!(app.0.len(), 29);
    let sq: f64 = app
        .0
        .iter()
        .map(|(t, p)| {
            let k = (t * 30.0).round() as usize;
            (p - tips[k]).norm_squared()
        })
        .sum();
    let rms = (sq / app.0.len() as f64).sqrt();
    assert!(rms <= 1e-4, "{} mm RMS", rms * 1e3);
}
