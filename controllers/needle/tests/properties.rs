//! Path and control-law inputs on random values (proptest, seeded): a spline through any finite
//! points is either refused or finite everywhere along its length, and the Lyapunov law gives a
//! finite command or a typed error, never a panic or a NaN command.

use nalgebra::Vector3;
use proptest::prelude::*;
use steer_needle_steering::paths::{Path, Spline};
use steer_needle_steering::{LyapunovController, LyapunovSettings, Reference};

fn vec3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 400,
        // seeded: the same cases every run
        rng_seed: proptest::test_runner::RngSeed::Fixed(1),
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_spline_is_refused_or_finite_along_its_length(
        points in prop::collection::vec(prop::collection::vec(-1e3f64..1e3, 3), 2..8),
        exponent in -3i32..300,
        sigmas in prop::collection::vec(0.0f64..1.0, 8),
    ) {
        let scale = 10f64.powi(exponent);
        let pts: Vec<Vector3<f64>> = points.iter().map(|p| vec3(p) * scale).collect();
        if let Ok(s) = Spline::through(&pts) {
            prop_assert!(s.length().is_finite() && s.length() > 0.0);
            for f in sigmas {
                let pt = s.at(f * s.length());
                prop_assert!(pt.p.iter().chain(pt.h.iter()).chain(pt.curvature.iter()).all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn the_lyapunov_law_gives_a_finite_command_or_a_typed_error(
        p in prop::collection::vec(-0.1f64..0.1, 3),
        h in prop::collection::vec(-1.0f64..1.0, 3),
        rp in prop::collection::vec(-0.1f64..0.1, 3),
        rh in prop::collection::vec(-1.0f64..1.0, 3),
        rate in prop::collection::vec(-0.1f64..0.1, 3),
        v in 0.0f64..0.01,
        kappa in 1e-3f64..1e3,
        dt in 1e-3f64..1.0,
    ) {
        let law = LyapunovController::new(LyapunovSettings::for_duration(100.0)).unwrap();
        let reference = Reference { p: vec3(&rp), h: vec3(&rh), h_rate: vec3(&rate), v };
        if let Ok(c) = law.control(&vec3(&p), &vec3(&h), &reference, kappa, dt) {
            prop_assert!(c.v.is_finite() && c.field.iter().all(|b| b.is_finite()), "{c:?}");
        }
    }
}
