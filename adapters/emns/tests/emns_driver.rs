//! The simulated coil driver against closed forms: the L/R step response, voltage saturation,
//! slew, the safe stop's ramp and the thermal trip.

use steer_emns::{CoilModel, CurrentDriver, DriverError, SimulatedDriver};

fn fast() -> CoilModel {
    CoilModel {
        slew_a_per_s: 1e12,
        max_voltage_v: 1e6,
        ..CoilModel::default()
    }
}

#[test]
fn the_step_response_follows_the_l_over_r_time_constant() {
    // I(t) = I∞ (1 − e^(−t R/L)), τ = 50 mH / 1 Ω = 50 ms
    let mut d = SimulatedDriver::new(vec![fast()], 0.5);
    d.enable();
    d.set_currents(&[2.0]).unwrap();
    let mut t = 0.0;
    for dt in [0.01, 0.04, 0.05, 0.1] {
        d.advance(dt);
        t += dt;
        let expected = 2.0 * (1.0 - (-t / 0.05f64).exp());
        let i = d.measured_currents()[0];
        // the setpoint slews at 1e12 A/s: it lags by 2 ps, i.e. 4e-11 A of current
        assert!((i - expected).abs() < 1e-9, "t {t}: {i} vs {expected}");
    }
}

#[test]
fn voltage_saturation_and_slew_slow_the_rise() {
    // 48 V into 1 Ω and 50 mH: a 20 A step needs 20 V at the end but the amplifier gives
    // R·I_set: clamp the set voltage at 10 V, so the current heads for 10 A
    let coil = CoilModel {
        max_voltage_v: 10.0,
        slew_a_per_s: 1e12,
        ..CoilModel::default()
    };
    let mut d = SimulatedDriver::new(vec![coil], 0.5);
    d.enable();
    d.set_currents(&[20.0]).unwrap();
    d.advance(1.0);
    assert!((d.measured_currents()[0] - 10.0).abs() < 1e-6);
    // slew 100 A/s: after 10 ms the setpoint is 1 A; the current then lags it
    let coil = CoilModel {
        slew_a_per_s: 100.0,
        ..CoilModel::default()
    };
    let mut d = SimulatedDriver::new(vec![coil], 0.5);
    d.enable();
    d.set_currents(&[5.0]).unwrap();
    d.advance(0.01);
    let i = d.measured_currents()[0];
    // ramp input r(t) = 100 t through 1/(τ s + 1): I = 100 (t − τ (1 − e^(−t/τ)))
    let expected = 100.0 * (0.01 - 0.05 * (1.0 - (-0.2f64).exp()));
    assert!((i - expected).abs() < 1e-3, "{i} vs {expected}");
}

#[test]
fn a_safe_stop_ramps_to_zero_and_disables() {
    let mut d = SimulatedDriver::new(vec![fast(); 3], 0.2);
    d.enable();
    d.set_currents(&[3.0, -4.0, 1.0]).unwrap();
    d.advance(1.0);
    d.safe_stop();
    d.advance(0.2 + 1e-6);
    assert!(!d.is_enabled());
    // after the ramp the current decays from at most a ramp-lag of τ·(4 A / 0.2 s) = 1 A
    d.advance(0.5);
    assert!(
        d.measured_currents().iter().all(|i| i.abs() < 1e-3),
        "{:?}",
        d.measured_currents()
    );
    assert_eq!(d.set_currents(&[1.0, 0.0, 0.0]), Err(DriverError::Disabled));
}

#[test]
fn beyond_the_current_limit_is_refused_not_clipped() {
    let mut d = SimulatedDriver::new(vec![CoilModel::default(); 2], 0.5);
    d.enable();
    assert!(matches!(
        d.set_currents(&[25.0, 0.0]),
        Err(DriverError::Refused(_))
    ));
    assert!(matches!(
        d.set_currents(&[1.0]),
        Err(DriverError::Refused(_))
    ));
    assert_eq!(d.measured_currents(), vec![0.0, 0.0]);
}

#[test]
fn heating_follows_the_first_order_thermal_model() {
    // constant 10 A in 1 Ω: 100 W, C = 2 kJ/K, R_th = 0.2 K/W → T = 25 + 20 (1 − e^(−t/400 s))
    let mut d = SimulatedDriver::new(vec![fast()], 0.5);
    d.enable();
    d.set_currents(&[10.0]).unwrap();
    d.advance(200.0);
    let t = d.temperatures_c()[0];
    // the current's 50 ms rise removes ≈ 100 W · 1.5 τ = 7.5 J: 3.75 mK
    let expected = 25.0 + 20.0 * (1.0 - (-0.5f64).exp());
    assert!((t - expected).abs() < 0.01, "{t} vs {expected}");
}
