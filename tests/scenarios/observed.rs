//! Observed control on the paper's cart-pole (§IV-D): the model conserves energy, and the
//! swing-up from hanging at rest reaches and holds the upright within the force bound.

use nalgebra::SVector;
use steer::apps::observed::{CartPole, CartPoleSettings, run_cartpole};
use steer_controllers::observed::Backend;
use steer_framework::{DiscretePlant, Discretized, Rk4, Substeps};

#[test]
fn undamped_cart_pole_conserves_its_lagrangian_energy() {
    // an independent check of the hand-derived equations of motion: with d_v = d_ω = 0 and
    // F = 0 the energy of the Lagrangian is constant (RK4 at 0.1 ms, 2 s)
    let plant = CartPole {
        cart_damping: 0.0,
        joint_damping: 0.0,
        ..CartPole::default()
    };
    let step = Discretized::new(plant, Substeps::new(Rk4, 100).unwrap());
    let mut s = SVector::from([0.0, 0.3, 2.0, -1.0]);
    let e0 = plant.energy(&s);
    for k in 0..200 {
        s = step
            .transition(
                &s,
                &SVector::zeros(),
                &SVector::zeros(),
                k as f64 * 0.01,
                0.01,
            )
            .unwrap();
    }
    assert!(
        (plant.energy(&s) - e0).abs() < 1e-9 * e0.abs(),
        "{} vs {e0}",
        plant.energy(&s)
    );
}

#[test]
fn cart_pole_swings_up_and_balances_within_the_force_bound() {
    // measured: EKF upright after 1.65 s, UKF after 2.05 s (docs/decisions/0010)
    for (backend, within) in [(Backend::Ekf, 3.0), (Backend::unscented(), 3.0)] {
        let config = CartPoleSettings {
            duration: 8.0,
            backend,
            ..CartPoleSettings::default()
        };
        let r = run_cartpole(&config).unwrap();
        let up = r.upright_after_s.unwrap_or(f64::INFINITY);
        assert!(up < within, "{backend:?}: upright after {up} s");
        assert!(
            r.final_max_angle_rad < 1e-2 && r.final_max_position_m < 1e-2,
            "{backend:?}: last 2 s |θ| ≤ {} rad, |x| ≤ {} m",
            r.final_max_angle_rad,
            r.final_max_position_m
        );
        // the bound shapes the swing-up: the force comes close to it (|F| ≤ max holds by
        // construction of the tanh reparametrization, so that alone could not fail)
        assert!(
            r.max_force_n > 0.6 * config.max_force,
            "{backend:?}: max |F| {} N never approaches the {} N bound",
            r.max_force_n,
            config.max_force
        );
        eprintln!(
            "cart-pole ({backend:?}): upright after {up:.2} s, final |θ| ≤ {:.1e} rad, max |F| {:.2} N, mean horizon {:.1}, {:.3} ms/update",
            r.final_max_angle_rad, r.max_force_n, r.mean_horizon, r.mean_update_ms
        );
    }
}

#[test]
fn catheter_cube_closed_loop_beats_the_thesis_and_respects_the_limits() {
    use steer::apps::catheter::{CatheterTrackSettings, run_catheter_track};
    let mut means = Vec::new();
    for closed in [false, true] {
        let config = CatheterTrackSettings {
            closed_loop: closed,
            ..CatheterTrackSettings::default()
        };
        let r = run_catheter_track(&config).unwrap();
        for s in &r.samples {
            let [l, bx, by, bz] = s.controls;
            assert!(l >= config.length_limits[0] && l <= config.length_limits[1]);
            assert!([bx, by, bz].iter().all(|b| b.abs() <= config.field_limit));
        }
        // the rate limits between consecutive frames (ZOH: a change happens at a control tick)
        for w in r.samples.windows(2) {
            let dl = (w[1].controls[0] - w[0].controls[0]).abs();
            assert!(dl <= config.length_rate * config.control_dt * (1.0 + 1e-9));
        }
        means.push(r.mean_error_mm);
    }
    // thesis: 3.3 mm open loop, 0.33 mm closed loop (its truth mismatch is unpublished; ours is
    // EI +20 %, μ −10 %, gravity in the truth only)
    assert!(means[0] > 2.0, "open loop {} mm", means[0]);
    assert!(means[1] < 0.33, "closed loop {} mm", means[1]);
}
