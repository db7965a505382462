//! The MPEM reader and forward model against closed forms and an independent evaluation.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{Matrix3, Vector3};
use serde_json::Value;
use steer_emns::mpem::{coil_field, source_field};
use steer_emns::{Calibration, Coil, Source};

fn octomag() -> Calibration {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml");
    Calibration::load(path.as_ref()).unwrap()
}

#[test]
fn octomag_matches_an_independent_point_dipole_evaluation() {
    // reference: adapters/emns/tests/reference/octomag_reference.py (PyYAML + closed-form dipole
    // field and gradient per source, math.fsum), output committed as octomag_points.json
    let c = octomag();
    assert_eq!(c.coils.len(), 8);
    assert_eq!(c.system_name, "OctoMag_Calibration_Order_1");
    assert!(c.repairs.is_empty(), "{:?}", c.repairs); // directions within 1e-6 of unit length
    let text = include_str!("reference/octomag_points.json");
    let reference: Value = serde_json::from_str(text).unwrap();
    let points = reference["points_m"].as_array().unwrap();
    for (k, coil) in reference["coils"].as_array().unwrap().iter().enumerate() {
        for (j, at) in coil["at_points"].as_array().unwrap().iter().enumerate() {
            let p: Vec<f64> = points[j]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let p = Vector3::new(p[0], p[1], p[2]);
            let mut currents = [0.0; 8];
            currents[k] = 1.0;
            let ours = c.field_and_gradient(&currents, &p, true).unwrap();
            let f: Vec<f64> = at["field_t_per_a"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let f = Vector3::new(f[0], f[1], f[2]);
            // 1e-11 relative: coil 6's far source (24 km, B₁ = −8.4e9) contributes 1.2 mT/A that
            // the others partly cancel, so both evaluations round at a few 1e-12
            assert!(
                (ours.field - f).norm() <= 1e-11 * f.norm(),
                "coil {k} point {j}: {} vs {}",
                ours.field,
                f
            );
            let g = Matrix3::from_fn(|r, s| at["gradient_t_per_m_a"][r][s].as_f64().unwrap());
            assert!(
                (ours.gradient - g).norm() <= 1e-10 * g.norm(),
                "coil {k} point {j}: {} vs {}",
                ours.gradient,
                g
            );
            // the actuation matrix holds the same numbers
            let a = c.actuation(&p);
            assert!((a[(2, k)] - f.z).abs() <= 1e-11 * f.norm());
            assert!((a[(7, k)] - g[(1, 2)]).abs() <= 1e-10 * g.norm());
        }
    }
    assert!(c.in_workspace(&Vector3::new(0.01, -0.01, 0.0)));
    assert!(!c.in_workspace(&Vector3::new(0.0101, 0.0, 0.0)));
}

fn source(a: Vec<f64>, b: Vec<f64>, position: Vector3<f64>, direction: Vector3<f64>) -> Source {
    Source {
        name: "s".into(),
        position,
        direction: direction.normalize(),
        a,
        b,
    }
}

#[test]
fn an_order_one_source_is_a_point_dipole() {
    // m = 4π B₁ d / μ₀ gives B = μ₀/(4π) (3 (m·r̂) r̂ − m)/r³ = B₁ (3 (d·r̂) r̂ − d)/r³
    let d = Vector3::new(0.3, -0.5, 0.8).normalize();
    let s = source(vec![], vec![2.7e-6], Vector3::new(0.01, 0.02, -0.05), d);
    let mu0 = 4e-7 * std::f64::consts::PI;
    let m = d * (4.0 * std::f64::consts::PI * 2.7e-6 / mu0);
    for p in [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.03, -0.01, 0.02),
        Vector3::new(-0.2, 0.1, 0.05),
    ] {
        let r = p - s.position;
        let rh = r / r.norm();
        let expected =
            (rh * (3.0 * m.dot(&rh)) - m) * (mu0 / (4.0 * std::f64::consts::PI) / r.norm().powi(3));
        let ours = source_field(&s, &p);
        assert!(
            (ours - expected).norm() <= 1e-14 * expected.norm(),
            "{ours} vs {expected}"
        );
    }
}

/// Orders 1–5, interior and exterior coefficients.
fn high_order() -> Source {
    source(
        vec![1e-3, -2e-2, 5e-1, 3.0, -20.0],
        vec![1e-6, 3e-8, -2e-9, 4e-11, 1e-12],
        Vector3::new(0.02, -0.01, -0.08),
        Vector3::new(0.1, 0.2, 1.0),
    )
}

#[test]
fn the_gradient_is_symmetric_trace_free_and_matches_finite_differences() {
    let coil = Coil {
        name: "c".into(),
        sources: vec![high_order()],
    };
    let c = Calibration {
        system_name: String::new(),
        workspace: None,
        coils: vec![coil.clone()],
        offset: None,
        repairs: vec![],
    };
    for p in [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.005, -0.02),
        Vector3::new(-0.03, 0.02, 0.01),
    ] {
        let at = c.field_and_gradient(&[1.0], &p, false).unwrap();
        let g = at.gradient;
        let scale = g.norm();
        // ∇×B = 0 and ∇·B = 0 for a potential field
        assert!((g - g.transpose()).norm() <= 1e-12 * scale, "{g}");
        assert!(g.trace().abs() <= 1e-12 * scale, "{g}");
        // central differences, h = 1e-6 m: truncation h²|B'''|/6 ≪ 1e-7 of the gradient here
        let h = 1e-6;
        for j in 0..3 {
            let e = Vector3::ith(j, h);
            let fd = (coil_field(&coil, &(p + e)) - coil_field(&coil, &(p - e))) / (2.0 * h);
            let col = g.column(j);
            assert!(
                (fd - col).norm() <= 1e-7 * scale,
                "column {j}: {fd} vs {col}"
            );
        }
    }
}

#[test]
fn a_high_order_source_matches_its_axial_expansion() {
    // On the axis (r̂ = d, distance z): B = Σ_n [(n+1) B_n z^-(n+2) − n A_n z^(n−1)] d.
    // Off it by ρ ≪ z, ∇·B = 0 for an axisymmetric field gives B_ρ = −(ρ/2) ∂B_z/∂z + O(ρ³).
    let s = high_order();
    let d = s.direction;
    let axial = |z: f64| -> f64 {
        (1..=5)
            .map(|n| {
                let nf = n as f64;
                (nf + 1.0) * s.b[n - 1] * z.powi(-(n as i32 + 2))
                    - nf * s.a[n - 1] * z.powi(n as i32 - 1)
            })
            .sum()
    };
    let axial_slope = |z: f64| -> f64 {
        (1..=5)
            .map(|n| {
                let nf = n as f64;
                -(nf + 1.0) * (nf + 2.0) * s.b[n - 1] * z.powi(-(n as i32 + 3))
                    - nf * (nf - 1.0) * s.a[n - 1] * z.powi(n as i32 - 2)
            })
            .sum()
    };
    for z in [0.03, 0.06, 0.1] {
        let on = source_field(&s, &(s.position + d * z));
        let expected = d * axial(z);
        assert!(
            (on - expected).norm() <= 1e-13 * expected.norm(),
            "z {z}: {on} vs {expected}"
        );
        let side = d.cross(&Vector3::x()).normalize();
        let rho = 1e-4 * z;
        let off = source_field(&s, &(s.position + d * z + side * rho));
        let radial = off.dot(&side);
        let predicted = -0.5 * rho * axial_slope(z);
        assert!(
            (radial - predicted).abs() <= 1e-6 * predicted.abs(),
            "z {z}: {radial} vs {predicted}"
        );
    }
}

fn refused(text: &str) -> String {
    Calibration::from_yaml_str(text, "test.yaml")
        .unwrap_err()
        .to_string()
}

const GOOD_SOURCE: &str =
    "{A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}";

#[test]
fn malformed_files_are_refused_with_the_key_path() {
    let cases: Vec<(String, &str)> = vec![
        ("System_Name: x\n".into(), "missing key Coil_List"),
        ("Coil_List: [Coil_0]\n".into(), "missing key Coil_0"),
        ("Coil_List: [Coil_0]\nCoil_0: {Src_0: 1}\n".into(), "Coil_0: missing key Source_List"),
        (
            format!("Coil_List: [Coil_0, Coil_0]\nCoil_0: {{Source_List: [Src_0], Src_0: {GOOD_SOURCE}}}\n"),
            "Coil_0 is listed twice",
        ),
        (
            "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0], Src_0: {B_Coeff: [1.0], Source_Position: [0, 0, 1], Source_Direction: [0, 0, 1]}}\n".into(),
            "Coil_0/Src_0: missing key A_Coeff",
        ),
        (
            "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0], Src_0: {A_Coeff: ~, B_Coeff: [abc], Source_Position: [0, 0, 1], Source_Direction: [0, 0, 1]}}\n".into(),
            "Coil_0/Src_0/B_Coeff[0]: expected a number",
        ),
        (
            "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0], Src_0: {A_Coeff: ~, B_Coeff: [.nan], Source_Position: [0, 0, 1], Source_Direction: [0, 0, 1]}}\n".into(),
            "Coil_0/Src_0/B_Coeff[0]: not finite",
        ),
        (
            "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0], Src_0: {A_Coeff: ~, B_Coeff: ~, Source_Position: [0, 0, 1], Source_Direction: [0, 0, 1]}}\n".into(),
            "both A_Coeff and B_Coeff are empty",
        ),
        (
            "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0], Src_0: {A_Coeff: ~, B_Coeff: [1.0], Source_Position: [0, 1], Source_Direction: [0, 0, 1]}}\n".into(),
            "Coil_0/Src_0/Source_Position: expected 3 numbers, got 2",
        ),
        (
            "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0], Src_0: {A_Coeff: ~, B_Coeff: [1.0], Source_Position: [0, 0, 1], Source_Direction: [0, 0, 0]}}\n".into(),
            "Coil_0/Src_0/Source_Direction: the direction is the zero vector",
        ),
        (
            format!("Workspace_Dimensions: [[0.01, -0.01], [0, 1], [0, 1]]\nCoil_List: [Coil_0]\nCoil_0: {{Source_List: [Src_0], Src_0: {GOOD_SOURCE}}}\n"),
            "Workspace_Dimensions[0]: expected [min, max] with min < max",
        ),
        ("Coil_List: [Coil_0\n".into(), "invalid YAML"),
        // an order of 400 gave NaN fields (and an allocation that never ended)
        (
            format!(
                "Coil_List: [Coil_0]\nCoil_0: {{Source_List: [Src_0], Src_0: {{A_Coeff: ~, B_Coeff: [{}], Source_Position: [0, 0, 1], Source_Direction: [0, 0, 1]}}}}\n",
                vec!["1.0"; 400].join(", ")
            ),
            "Coil_0/Src_0/B_Coeff: 400 coefficients: at most 64",
        ),
        // a billion laughs: refused before it is expanded
        (
            "a: &a [x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n".into(),
            "aliases are refused",
        ),
    ];
    for (text, expected) in cases {
        let message = refused(&text);
        assert!(message.starts_with("test.yaml: "), "{message}");
        assert!(
            message.contains(expected),
            "{message:?} should contain {expected:?}"
        );
    }
}

#[test]
fn columns_block_lists_any_key_order_and_the_offset_are_read() {
    let text = "
Coil_List:
  - Coil_0
Offset:
  Source_List: [Src_0]
  Src_0: {A_Coeff: ~, B_Coeff: [2.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
Coil_0:
  Src_0:
    Source_Direction:
      - [0.0]
      - [0.0]
      - [3.0]
    B_Coeff:
      - 1.0e-6
    A_Coeff: ~
    Source_Position: [[0.0], [0.0], [-0.1]]
  Source_List:
    - Src_0
";
    let c = Calibration::from_yaml_str(text, "inline").unwrap();
    assert_eq!(c.coils[0].sources[0].direction, Vector3::z());
    assert_eq!(c.repairs.len(), 1);
    // at the origin: coil 2 mT/A along z (2 B₁/r³), offset 4 mT
    let with = c.field(&[1.0], &Vector3::zeros(), true).unwrap();
    let without = c.field(&[1.0], &Vector3::zeros(), false).unwrap();
    assert!((with.z - 6e-3).abs() < 1e-15 && (without.z - 2e-3).abs() < 1e-15);
    assert!(c.field(&[1.0, 2.0], &Vector3::zeros(), true).is_err());
}
