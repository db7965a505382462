//! The Kalman step of a chain of integrators (`x_{i}' = x_i + 0.1 x_{i+1}`, the first `M` states
//! measured), at steady state, with the core's plain functions or with the reusing ones and
//! their memos: the figures behind `inference::MEMO_MIN_STATES`. Run it under valgrind's
//! callgrind and divide the instructions by the steps:
//!
//! `valgrind --tool=callgrind target/release/examples/memo_sizes 4x2 reusing`
//!
//! Sizes: `2x1`, `3x1`, `3x2`, `4x2`, `6x3`, `10x9` (states × outputs); `plain` or `reusing`;
//! 2 × 10⁴ steps. Prints a JSON line with the final mean's first component, the same for both.
//!
//! `memo_sizes periods` prints instead the period that the 2-state constant-velocity model's
//! covariance settles to, over 20 × 20 combinations of `Q` and `R` (the figures behind
//! `inference::MEMO_UPDATES`).

use nalgebra::{SMatrix, SVector};
use steer_observers::inference::{
    CorrectionMemo, Factor, InferenceError, PredictionMemo, correct, correct_reusing,
    predict_covariance_and_cross, predict_covariance_and_cross_reusing,
};

const STEPS: usize = 20_000;

fn run<const D: usize, const M: usize>(reusing: bool) -> Result<f64, InferenceError> {
    let mut a = SMatrix::<f64, D, D>::identity();
    for i in 0..D - 1 {
        a[(i, i + 1)] = 0.1;
    }
    let q = SMatrix::<f64, D, D>::identity() * 0.01;
    let mut h = SMatrix::<f64, M, D>::zeros();
    for i in 0..M {
        h[(i, i)] = 1.0;
    }
    let r = SMatrix::<f64, M, M>::identity() * 0.1;
    let (mut x, mut p) = (SVector::<f64, D>::zeros(), SMatrix::<f64, D, D>::identity());
    let (mut predictions, mut corrections) = (PredictionMemo::default(), CorrectionMemo::default());
    for k in 0..STEPS {
        x = a * x;
        p = if reusing {
            predict_covariance_and_cross_reusing(&p, &a, &q, &mut predictions)?.cov
        } else {
            predict_covariance_and_cross(&p, &a, &q)?.cov
        };
        let y = SVector::<f64, M>::from_element(0.01 * k as f64);
        let factor = Factor::new(y - h * x, h, r)?;
        if reusing {
            correct_reusing(&mut x, &mut p, &factor, None, &mut corrections)?;
        } else {
            correct(&mut x, &mut p, &factor, None)?;
        }
    }
    Ok(x[0])
}

/// How many of 20 × 20 noise combinations settle to each period (none: not within 5000 steps).
fn periods() -> Result<std::collections::BTreeMap<Option<usize>, usize>, InferenceError> {
    let a = SMatrix::<f64, 2, 2>::new(1.0, 1.0, 0.0, 1.0);
    let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
    let mut counts = std::collections::BTreeMap::new();
    for qi in 0..20 {
        for ri in 0..20 {
            let q = SMatrix::<f64, 2, 2>::new(
                0.02 * (1.0 + qi as f64 * 0.37),
                0.005,
                0.005,
                0.01 * (1.0 + qi as f64 * 0.11),
            );
            let r = SMatrix::<f64, 1, 1>::new(0.05 + ri as f64 * 0.17);
            let (mut x, mut p) = (SVector::<f64, 2>::zeros(), SMatrix::<f64, 2, 2>::identity());
            let mut seen: Vec<SMatrix<f64, 2, 2>> = Vec::new();
            let mut period = None;
            for _ in 0..5000 {
                p = predict_covariance_and_cross(&p, &a, &q)?.cov;
                correct(&mut x, &mut p, &Factor::new(SVector::zeros(), h, r)?, None)?;
                if let Some(j) = seen.iter().rposition(|m| *m == p) {
                    period = Some(seen.len() - j);
                    break;
                }
                seen.push(p);
            }
            *counts.entry(period).or_insert(0) += 1;
        }
    }
    Ok(counts)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let size = std::env::args().nth(1).unwrap_or_else(|| "4x2".into());
    if size == "periods" {
        let counts = periods()?;
        let fields: Vec<String> = counts
            .iter()
            .map(|(p, n)| format!("\"{}\":{n}", p.map_or("none".into(), |p| p.to_string())))
            .collect();
        println!("{{{}}}", fields.join(","));
        return Ok(());
    }
    let reusing = match std::env::args().nth(2).as_deref() {
        None | Some("reusing") => true,
        Some("plain") => false,
        Some(other) => return Err(format!("`plain` or `reusing`, got `{other}`").into()),
    };
    let first = match size.as_str() {
        "2x1" => run::<2, 1>(reusing)?,
        "3x1" => run::<3, 1>(reusing)?,
        "3x2" => run::<3, 2>(reusing)?,
        "4x2" => run::<4, 2>(reusing)?,
        "6x3" => run::<6, 3>(reusing)?,
        "10x9" => run::<10, 9>(reusing)?,
        other => {
            return Err(format!("unknown size `{other}` (2x1, 3x1, 3x2, 4x2, 6x3, 10x9)").into());
        }
    };
    println!("{{\"size\":\"{size}\",\"reusing\":{reusing},\"steps\":{STEPS},\"x0\":{first:e}}}");
    Ok(())
}
