//! Current allocation on the OctoMag: exact where reachable, the pseudo-inverse when no limit is
//! active, every limit kept and the miss reported when out of reach.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, DVector, Vector3};
use steer_emns::{
    AllocationSettings, AllocationStatus, Calibration, CoilLimits, FieldFit, GradientRequest,
    allocate, minimum_norm,
};

fn octomag() -> Calibration {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml");
    Calibration::load(path.as_ref()).unwrap()
}

fn exact(limits: CoilLimits) -> AllocationSettings {
    AllocationSettings {
        limits,
        fit: FieldFit::Exact,
    }
}

#[test]
fn a_reachable_request_is_met_and_equals_the_pseudo_inverse_without_active_limits() {
    let c = octomag();
    let p = Vector3::new(0.002, -0.001, 0.003);
    for (field, gradient) in [
        (Vector3::new(0.01, -0.005, 0.02), GradientRequest::Zero),
        (Vector3::new(-0.02, 0.0, 0.005), GradientRequest::Free),
        (
            Vector3::new(0.0, 0.015, 0.0),
            GradientRequest::Specified([0.1, -0.05, 0.02, 0.03, -0.1]),
        ),
    ] {
        let a = allocate(
            &c,
            &field,
            &gradient,
            &p,
            &exact(CoilLimits::uniform(8, 50.0)),
        )
        .unwrap();
        assert_eq!(a.status, AllocationStatus::Exact, "{a:?}");
        let achieved = Vector3::from(a.achieved_field_t);
        assert!(
            (achieved - field).norm() <= 1e-9 * field.norm(),
            "{achieved} vs {field}"
        );
        if let GradientRequest::Specified(g) = gradient {
            let miss: f64 = g
                .iter()
                .zip(&a.achieved_gradient5_t_per_m)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(miss <= 1e-9 * 0.16, "{miss}");
        }
        // independent: the pseudo-inverse through nalgebra's own SVD of the actuation rows
        let act = c.actuation(&p);
        let rows = if matches!(gradient, GradientRequest::Free) {
            3
        } else {
            8
        };
        let m = DMatrix::from_fn(rows, 8, |i, j| act[(i, j)]);
        let mut b = DVector::zeros(rows);
        b.rows_mut(0, 3).copy_from(&field);
        if let GradientRequest::Specified(g) = gradient {
            for (i, v) in g.iter().enumerate() {
                b[3 + i] = *v;
            }
        }
        let pinv = m.clone().pseudo_inverse(1e-15).unwrap() * &b;
        let ours = DVector::from_column_slice(&a.currents_a);
        assert!(
            (ours - &pinv).norm() <= 1e-9 * pinv.norm(),
            "{a:?} vs {pinv}"
        );
        let mn = minimum_norm(&c, &field, &gradient, &p).unwrap();
        assert!(
            (DVector::from_column_slice(&mn.currents_a) - pinv).norm()
                <= 1e-9 * mn.currents_a.iter().map(|v| v * v).sum::<f64>().sqrt()
        );
        assert_eq!(mn.rank, rows);
    }
}

#[test]
fn out_of_reach_requests_keep_every_limit_and_report_the_miss() {
    let c = octomag();
    let p = Vector3::zeros();
    let field = Vector3::new(0.0, 0.0, 0.2); // 200 mT: far beyond the OctoMag at 5 A
    let limits = CoilLimits::uniform(8, 5.0);
    let a = allocate(&c, &field, &GradientRequest::Zero, &p, &exact(limits)).unwrap();
    assert_eq!(a.status, AllocationStatus::OutOfReach);
    assert!(
        a.currents_a.iter().all(|i| i.abs() <= 5.0 * (1.0 + 1e-9)),
        "{:?}",
        a.currents_a
    );
    assert!(a.miss_t > 0.1 && a.solver.contains("out of reach"), "{a:?}");
    // the miss is what the currents achieve: recomputed from the forward model
    let b = c.field(&a.currents_a, &p, false).unwrap();
    assert!(((b - field).norm() - a.miss_t).abs() < 1e-12);
    // a power limit: Σ R I² ≤ 50 W with 2 Ω coils
    let limits = CoilLimits {
        max_current_a: vec![20.0; 8],
        max_power: Some((50.0, vec![2.0; 8])),
    };
    let a = allocate(
        &c,
        &Vector3::new(0.03, 0.0, 0.0),
        &GradientRequest::Free,
        &p,
        &exact(limits),
    )
    .unwrap();
    let power: f64 = a.currents_a.iter().map(|i| 2.0 * i * i).sum();
    assert!(power <= 50.0 * (1.0 + 1e-6), "{power} W");
    assert_eq!(a.power_w.map(|w| (w - power).abs() < 1e-9), Some(true));
    // a weighted fit stays within the limits too
    let fit = AllocationSettings {
        limits: CoilLimits::uniform(8, 5.0),
        fit: FieldFit::WeightedLeastSquares { weight: 1e4 },
    };
    let a = allocate(&c, &field, &GradientRequest::Free, &p, &fit).unwrap();
    assert!(a.currents_a.iter().all(|i| i.abs() <= 5.0 * (1.0 + 1e-9)));
}

#[test]
fn bad_requests_are_refused() {
    let c = octomag();
    let p = Vector3::zeros();
    let bad_limits = exact(CoilLimits::uniform(3, 5.0));
    assert!(allocate(&c, &Vector3::x(), &GradientRequest::Free, &p, &bad_limits).is_err());
    let ok = exact(CoilLimits::uniform(8, 5.0));
    assert!(
        allocate(
            &c,
            &Vector3::new(f64::NAN, 0.0, 0.0),
            &GradientRequest::Free,
            &p,
            &ok
        )
        .is_err()
    );
    assert!(GradientRequest::parse("0,0,0,0,x").is_err());
}
