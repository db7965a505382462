//! The runner against every injected fault: outcome, counts and log. The plant is `ẋ = u` with
//! proportional control toward 1 (gain 2 /s, 10 Hz, readings at 50 Hz), whose exact sampled
//! solution is `x_k = 1 − 0.8^k` at the control instants (ZOH, the reading at the step's own
//! instant).
#![expect(
    clippy::unwrap_used,
    clippy::panic,
    reason = "helpers outside #[test]: a failed set-up fails the test; the panics are the faults under test"
)]

use std::cell::RefCell;

use nalgebra::SVector;
use steer_framework::{IoError, ModelError, Plant, Scalar, Sensor, Signal, Stamped};
use steer_plants::FullState;
use steer_runner::{
    ActuatorFaults, BoxError, ClosedLoop, FaultyActuator, FaultySensor, JsonLinesLog, LatePolicy,
    LogEntry, Pacing, Rejection, RunError, RunSettings, RunSummary, Runner, Safety, SensorFaults,
    Shared, SimulatedPlant,
};

#[derive(Debug, Clone, Copy)]
struct Integrator;

impl Plant<1, 1, 0> for Integrator {
    fn states(&self) -> [Signal; 1] {
        [Signal::new("x", "m")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("u", "m/s")]
    }
    fn derivative<D: Scalar>(
        &self,
        _x: &SVector<D, 1>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(*u)
    }
}

type Sim = SimulatedPlant<Integrator, FullState<1>, 1, 1, 0, 1>;

fn sim() -> Sim {
    SimulatedPlant::new(
        Integrator,
        FullState::new(Integrator.states()),
        SVector::zeros(),
        SVector::zeros(),
        50.0,
        0,
    )
    .unwrap()
}

/// Proportional control toward 1, with optional misbehaviour at a given step.
#[derive(Default)]
struct Toward1 {
    x: f64,
    steps: usize,
    panic_control_at: Option<usize>,
    panic_measure_at: Option<usize>,
    fail_control_at: Option<usize>,
    sleep_at: Option<(usize, f64)>,
    measured: usize,
}

impl ClosedLoop<1> for Toward1 {
    type Record = f64;
    fn measure(&mut self, _sensor: usize, r: &Stamped<&[f64]>) -> Result<(), BoxError> {
        self.measured += 1;
        if self.panic_measure_at == Some(self.measured) {
            panic!("estimator bug at reading {}", self.measured);
        }
        self.x = r.value[0];
        Ok(())
    }
    fn control(&mut self, _t: f64) -> Result<(SVector<f64, 1>, f64), BoxError> {
        self.steps += 1;
        if self.panic_control_at == Some(self.steps) {
            panic!("controller bug at step {}", self.steps);
        }
        if self.fail_control_at == Some(self.steps) {
            return Err("controller diverged".into());
        }
        if let Some((k, s)) = self.sleep_at
            && k == self.steps
        {
            std::thread::sleep(std::time::Duration::from_secs_f64(s));
        }
        Ok((SVector::from([2.0 * (1.0 - self.x)]), self.x))
    }
}

/// What a run left behind.
struct Outcome {
    result: Result<RunSummary, RunError>,
    steps: Vec<(f64, f64)>,
    rejected: Vec<Rejection>,
    missed: usize,
    ended: bool,
    stopped: bool,
    x: f64,
}

fn run(
    faults: SensorFaults,
    actuator: ActuatorFaults,
    app: &mut Toward1,
    settings: RunSettings,
) -> Outcome {
    let device = Shared::new("integrator", sim());
    let sensor = FaultySensor::<_, 1>::new(device.clone(), faults, 11).unwrap();
    let actuator = FaultyActuator::new(device.clone(), actuator);
    let log = RefCell::new((Vec::new(), Vec::new(), 0, false));
    let result = Runner::<1>::new(settings)
        .unwrap()
        .with_sensor(sensor)
        .with_actuator::<_, 1>(actuator)
        .run(app, &mut |e: &LogEntry<'_, f64>| {
            let mut l = log.borrow_mut();
            match e {
                LogEntry::Step { t, command, .. } => l.0.push((*t, command[0])),
                LogEntry::Rejected { reason, .. } => l.1.push(*reason),
                LogEntry::Missed { .. } => l.2 += 1,
                LogEntry::End { .. } => l.3 = true,
                _ => {}
            }
            Ok(())
        });
    let (steps, rejected, missed, ended) = log.into_inner();
    Outcome {
        result,
        steps,
        rejected,
        missed,
        ended,
        stopped: device.with(|d| d.is_stopped()).unwrap(),
        x: device.with(|d| d.state()[0]).unwrap(),
    }
}

fn settings() -> RunSettings {
    RunSettings::simulated(0.1, 5.0)
}

fn clean(app: &mut Toward1) -> Outcome {
    run(
        SensorFaults::default(),
        ActuatorFaults::default(),
        app,
        settings(),
    )
}

/// The clean controller under sensor faults.
fn with_faults(faults: SensorFaults) -> Outcome {
    run(
        faults,
        ActuatorFaults::default(),
        &mut Toward1::default(),
        settings(),
    )
}

#[test]
fn without_faults_the_loop_matches_the_sampled_solution() {
    let o = clean(&mut Toward1::default());
    let s = o.result.unwrap();
    assert_eq!(s.control_steps, 51);
    assert_eq!(s.sensors[0].accepted, 250);
    assert_eq!(s.sensors[0].rejected(), 0);
    // x(5 s) = 1 − 0.8^50 (DOP853 truth at 1e-10)
    assert!((o.x - (1.0 - 0.8f64.powi(50))).abs() < 1e-9, "{}", o.x);
    // every commanded step is on the 10 Hz grid
    assert!(
        o.steps
            .iter()
            .enumerate()
            .all(|(k, (t, _))| (t - 0.1 * k as f64).abs() < 1e-9)
    );
    assert!(o.stopped && o.ended);
}

#[test]
fn a_panicking_controller_still_stops_the_device() {
    let mut app = Toward1 {
        panic_control_at: Some(5),
        ..Default::default()
    };
    let o = clean(&mut app);
    match o.result {
        Err(RunError::Panicked { stage, t, message }) => {
            assert_eq!(stage, "controller");
            assert!((t - 0.4).abs() < 1e-9, "{t}");
            assert!(message.contains("step 5"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    assert!(o.stopped && o.ended);
    assert_eq!(o.steps.len(), 4);
}

#[test]
fn a_panicking_estimator_still_stops_the_device() {
    let mut app = Toward1 {
        panic_measure_at: Some(30),
        ..Default::default()
    };
    let o = clean(&mut app);
    assert!(
        matches!(
            o.result,
            Err(RunError::Panicked {
                stage: "estimator",
                ..
            })
        ),
        "{:?}",
        o.result
    );
    assert!(o.stopped);
}

#[test]
fn a_controller_error_stops_the_device_and_the_json_log_is_intact() {
    let device = Shared::new("integrator", sim());
    let mut log = JsonLinesLog::new(Vec::new());
    let mut app = Toward1 {
        fail_control_at: Some(4),
        ..Default::default()
    };
    let err = Runner::<1>::new(settings())
        .unwrap()
        .with_sensor::<_, 1>(device.clone())
        .with_actuator::<_, 1>(device.clone())
        .run(&mut app, &mut log)
        .unwrap_err();
    assert!(matches!(err, RunError::Controller { .. }), "{err}");
    assert_eq!(device.with(|d| d.is_stopped()), Some(true));
    let text = String::from_utf8(log.into_inner()).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4);
    assert!(lines[..3].iter().all(|l| l["kind"] == "step"));
    assert_eq!(lines[3]["kind"], "end");
    assert!(lines[3]["outcome"].as_str().unwrap().contains("diverged"));
}

#[test]
fn lost_readings_are_tolerated() {
    let faults = SensorFaults {
        dropout: 0.3,
        ..Default::default()
    };
    let o = with_faults(faults);
    let s = o.result.unwrap();
    let accepted = s.sensors[0].accepted;
    assert!((140..210).contains(&accepted), "{accepted}");
    assert!((o.x - 1.0).abs() < 1e-3, "{}", o.x);
}

#[test]
fn late_and_jittered_readings_are_used_and_reordered_ones_rejected() {
    let faults = SensorFaults {
        delay_s: 0.05,
        jitter_s: 0.03,
        reorder: 0.2,
        ..Default::default()
    };
    let o = with_faults(faults);
    let s = o.result.unwrap();
    let c = &s.sensors[0];
    assert!(c.not_advancing > 10, "{c:?}");
    assert_eq!(c.not_advancing, o.rejected.len());
    // every reading stamped before 4.92 s has arrived by 5 s; the rest may be in flight
    assert!(c.accepted + c.not_advancing >= 246, "{c:?}");
    assert!((o.x - 1.0).abs() < 1e-2, "{}", o.x);
}

#[test]
fn a_stuck_clock_ends_the_run_after_the_timeout() {
    let faults = SensorFaults {
        stuck_clock_from: Some(2.0),
        ..Default::default()
    };
    let o = with_faults(faults);
    match o.result {
        Err(RunError::SensorSilent { t, timeout_s, .. }) => {
            assert_eq!(timeout_s.to_bits(), 1f64.to_bits());
            // the last accepted reading is at 1.98 s: stopped within one control period of
            // the timeout
            assert!(t > 2.98 && t <= 3.08 + 1e-9, "{t}");
        }
        other => panic!("{other:?}"),
    }
    // the stuck sensor is read once per clock advance, not 200 000 times
    assert!(
        (40..=60).contains(&o.rejected.len()),
        "{}",
        o.rejected.len()
    );
    assert!(o.rejected.iter().all(|r| *r == Rejection::NotAdvancing));
    assert!(o.stopped && o.ended);
}

#[test]
fn stamps_that_jump_back_are_rejected_until_they_catch_up() {
    let faults = SensorFaults {
        stamp_jump: Some((2.0, -0.51)),
        ..Default::default()
    };
    let o = with_faults(faults);
    let s = o.result.unwrap();
    // the readings of 2.00 … 2.48 s, stamped 1.49 … 1.97 s, repeat the past (the last good
    // stamp is 1.98 s): 25 rejected; 2.50 s, stamped 1.99 s, is accepted again
    assert_eq!(s.sensors[0].not_advancing, 25);
    assert_eq!(s.sensors[0].accepted, 225);
}

#[test]
fn stamps_far_in_the_past_are_rejected_and_the_sensor_times_out() {
    // a clock that jumps 1.5 s back at 1 s: its stamps repeat the past until 2.48 s, then lag
    // the run's clock by more than the 1 s allowed (Safety::max_lag_s): taken, they would be
    // 1.5 s out of date. With a 3 s timeout the silence ends the run at 3.98 s.
    let faults = SensorFaults {
        stamp_jump: Some((1.0, -1.5)),
        ..Default::default()
    };
    let mut patient = settings();
    patient.safety.sensor_timeout_s = 3.0;
    let o = run(
        faults,
        ActuatorFaults::default(),
        &mut Toward1::default(),
        patient,
    );
    assert!(
        matches!(o.result, Err(RunError::SensorSilent { .. })),
        "{:?}",
        o.result
    );
    assert!(o.rejected.contains(&Rejection::TooOld));
    assert!(
        o.rejected
            .iter()
            .all(|r| matches!(r, Rejection::TooOld | Rejection::NotAdvancing))
    );
    assert!(o.stopped);
}

#[test]
fn stamps_far_in_the_future_are_rejected_and_the_sensor_times_out() {
    let faults = SensorFaults {
        stamp_jump: Some((2.0, 100.0)),
        ..Default::default()
    };
    let o = with_faults(faults);
    assert!(
        matches!(o.result, Err(RunError::SensorSilent { .. })),
        "{:?}",
        o.result
    );
    assert!(!o.rejected.is_empty());
    assert!(o.rejected.iter().all(|r| *r == Rejection::FromTheFuture));
    assert!(o.stopped);
}

#[test]
fn nan_readings_are_rejected_and_counted() {
    let faults = SensorFaults {
        nan: 0.2,
        ..Default::default()
    };
    let o = with_faults(faults);
    let s = o.result.unwrap();
    let c = &s.sensors[0];
    assert_eq!(c.accepted + c.non_finite, 250);
    assert!((30..75).contains(&c.non_finite), "{c:?}");
    assert!((o.x - 1.0).abs() < 1e-3);
}

#[test]
fn a_disconnected_sensor_ends_the_run_after_the_timeout() {
    let faults = SensorFaults {
        disconnect_at: Some(2.0),
        ..Default::default()
    };
    let o = with_faults(faults);
    match o.result {
        Err(RunError::SensorSilent { t, .. }) => assert!(t > 2.98 && t <= 3.08 + 1e-9, "{t}"),
        other => panic!("{other:?}"),
    }
    assert!(o.missed > 0);
    assert!(o.stopped);
}

#[test]
fn a_stuck_value_is_not_detectable_and_freezes_the_command() {
    let faults = SensorFaults {
        stuck_value_from: Some(2.0),
        ..Default::default()
    };
    let o = with_faults(faults);
    assert!(o.result.is_ok());
    let after: Vec<f64> = o
        .steps
        .iter()
        .filter(|(t, _)| *t > 2.05)
        .map(|(_, u)| *u)
        .collect();
    assert!(after.windows(2).all(|w| w[0].to_bits() == w[1].to_bits()));
    // the frozen reading is x(1.98 s) = 1 − 0.8^19 · (1 − 0.02·2·…): the run overshoots 1
    assert!(o.x > 1.0);
}

#[test]
fn a_failing_actuator_ends_the_run_at_once_and_is_stopped() {
    let o = run(
        SensorFaults::default(),
        ActuatorFaults {
            fail_at_command: Some(5),
            ..Default::default()
        },
        &mut Toward1::default(),
        settings(),
    );
    match o.result {
        Err(RunError::Io { stage, t, .. }) => {
            assert_eq!(stage, "command");
            assert!((t - 0.4).abs() < 1e-9);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(o.steps.len(), 4);
    assert!(o.stopped);
}

#[test]
fn a_failing_safe_stop_is_reported_with_its_cause() {
    let failing = ActuatorFaults {
        failing_safe_stop: true,
        ..Default::default()
    };
    let o = run(
        SensorFaults::default(),
        failing,
        &mut Toward1 {
            fail_control_at: Some(3),
            ..Default::default()
        },
        settings(),
    );
    match o.result {
        Err(RunError::SafeStop { failures, cause }) => {
            assert_eq!(failures.len(), 1);
            assert!(matches!(
                cause.as_deref(),
                Some(RunError::Controller { .. })
            ));
        }
        other => panic!("{other:?}"),
    }
    let o = run(
        SensorFaults::default(),
        failing,
        &mut Toward1::default(),
        settings(),
    );
    assert!(matches!(
        o.result,
        Err(RunError::SafeStop { cause: None, .. })
    ));
}

/// A sensor with fixed stamps every `period`, from `first`.
struct Scripted {
    name: &'static str,
    next: f64,
    period: f64,
}

impl Sensor<1> for Scripted {
    fn read(&mut self) -> Result<Stamped<SVector<f64, 1>>, IoError> {
        let t = self.next;
        self.next += self.period;
        Ok(Stamped {
            t,
            value: SVector::from([0.0]),
        })
    }
    fn name(&self) -> &str {
        self.name
    }
    fn next_stamp(&self) -> Option<f64> {
        Some(self.next)
    }
}

#[test]
fn readings_older_than_the_estimate_are_dropped_as_stale() {
    let device = Shared::new("integrator", sim());
    // a slow sensor whose readings arrive 0.15 s late, after newer camera readings
    let slow = FaultySensor::new(
        Scripted {
            name: "slow",
            next: 0.1,
            period: 0.1,
        },
        SensorFaults {
            delay_s: 0.15,
            ..Default::default()
        },
        3,
    )
    .unwrap();
    // all its readings are stale, so it never counts as heard from: a long timeout
    let patient = RunSettings {
        safety: Safety {
            sensor_timeout_s: 10.0,
            ..Safety::default()
        },
        ..settings()
    };
    let s = Runner::<1>::new(patient)
        .unwrap()
        .with_sensor::<_, 1>(device.clone())
        .with_sensor(slow)
        .with_actuator::<_, 1>(device.clone())
        .run(&mut Toward1::default(), &mut |_: &LogEntry<'_, f64>| Ok(()))
        .unwrap();
    assert_eq!(s.sensors[1].name, "slow");
    assert_eq!(s.sensors[1].accepted, 0);
    // stamps 0.1 … 4.8 arrive by 4.95 s (48), each older than the 50 Hz camera's last reading
    assert_eq!(s.sensors[1].stale, 48);
    assert_eq!(s.sensors[0].accepted, 250);
}

#[test]
fn mismatched_actuators_and_bad_settings_are_refused() {
    let device = Shared::new("integrator", sim());
    let err = Runner::<2>::new(settings())
        .unwrap()
        .with_actuator::<_, 1>(device)
        .run(&mut Dummy2, &mut |_: &LogEntry<'_, ()>| Ok(()))
        .unwrap_err();
    assert!(err.to_string().contains("1 command components"), "{err}");
    assert!(Runner::<1>::new(RunSettings::simulated(0.0, 1.0)).is_err());
    assert!(
        Runner::<1>::new(RunSettings {
            safety: Safety {
                sensor_timeout_s: f64::NAN,
                ..Safety::default()
            },
            ..settings()
        })
        .is_err()
    );
}

struct Dummy2;

impl ClosedLoop<2> for Dummy2 {
    type Record = ();
    fn measure(&mut self, _: usize, _: &Stamped<&[f64]>) -> Result<(), BoxError> {
        Ok(())
    }
    fn control(&mut self, _: f64) -> Result<(SVector<f64, 2>, ()), BoxError> {
        Ok((SVector::zeros(), ()))
    }
}

fn wall(policy: LatePolicy) -> RunSettings {
    RunSettings {
        control_period: 0.05,
        duration: 0.4,
        pacing: Pacing::WallClock {
            late_policy: policy,
            late_tolerance_s: 0.02,
            poll_interval_s: 1e-3,
            speed_up: 1.0,
        },
        safety: Safety::default(),
        slot_order: steer_runner::SlotOrder::ReadingsFirst,
    }
}

#[test]
fn the_wall_clock_paces_the_steps() {
    let start = std::time::Instant::now();
    let o = run(
        SensorFaults::default(),
        ActuatorFaults::default(),
        &mut Toward1::default(),
        wall(LatePolicy::Hold),
    );
    let elapsed = start.elapsed().as_secs_f64();
    let s = o.result.unwrap();
    assert!(elapsed >= 0.4, "{elapsed}");
    assert_eq!(s.control_steps, 9);
    // readings at 50 Hz in real time: 20 by 0.4 s, give or take the poll interval
    assert!(
        (18..=20).contains(&s.sensors[0].accepted),
        "{:?}",
        s.sensors[0]
    );
    assert!(o.stopped);
}

#[test]
fn late_steps_follow_the_policy() {
    let slow = || Toward1 {
        sleep_at: Some((3, 0.12)),
        ..Default::default()
    };
    let o = run(
        SensorFaults::default(),
        ActuatorFaults::default(),
        &mut slow(),
        wall(LatePolicy::Stop),
    );
    assert!(
        matches!(o.result, Err(RunError::LateStep { .. })),
        "{:?}",
        o.result
    );
    assert!(o.stopped);
    let o = run(
        SensorFaults::default(),
        ActuatorFaults::default(),
        &mut slow(),
        wall(LatePolicy::Skip),
    );
    let s = o.result.unwrap();
    assert!(
        s.late_steps >= 1 && s.skipped_steps == s.late_steps,
        "{s:?}"
    );
    let o = run(
        SensorFaults::default(),
        ActuatorFaults::default(),
        &mut slow(),
        wall(LatePolicy::Hold),
    );
    let s = o.result.unwrap();
    assert!(s.late_steps >= 1 && s.skipped_steps == 0, "{s:?}");
}

#[test]
fn too_many_late_steps_stop_the_run_safely() {
    // the step that sleeps 120 ms is late by more than the 20 ms tolerance on any machine; with
    // none allowed, the run stops (a loaded machine may add late steps, never remove that one)
    let mut settings = wall(LatePolicy::Hold);
    settings.safety.max_late_steps = Some(0);
    let o = run(
        SensorFaults::default(),
        ActuatorFaults::default(),
        &mut Toward1 {
            sleep_at: Some((3, 0.12)),
            ..Default::default()
        },
        settings,
    );
    assert!(
        matches!(
            o.result,
            Err(RunError::TooManyLateSteps {
                allowed: 0,
                late_steps: 1,
                ..
            })
        ),
        "{:?}",
        o.result
    );
    assert!(o.stopped);
}

#[test]
fn a_flood_of_readings_is_coalesced_past_the_cap() {
    // a 100 kHz sensor: 10 000 readings per 0.1 s period, of which the estimator takes 12; the
    // rest of each period are dropped as coalesced, and every step still runs
    let device = Shared::new(
        "integrator",
        SimulatedPlant::<_, _, 1, 1, 0, 1>::new(
            Integrator,
            FullState::new(Integrator.states()),
            SVector::zeros(),
            SVector::zeros(),
            1e5,
            0,
        )
        .unwrap(),
    );
    let mut settings = RunSettings::simulated(0.1, 1.0);
    settings.safety.max_readings_per_period = Some(12);
    let mut app = Toward1::default();
    let s = Runner::<1>::new(settings)
        .unwrap()
        .with_sensor(device.clone())
        .with_actuator::<_, 1>(device.clone())
        .run(&mut app, &mut |_: &LogEntry<'_, f64>| Ok(()))
        .unwrap();
    assert_eq!(s.control_steps, 11);
    let c = &s.sensors[0];
    // 11 periods (the last one at 1 s takes the readings of its instant only)
    assert!(c.accepted <= 12 * 11 && c.accepted >= 12 * 10, "{c:?}");
    assert_eq!(c.accepted, app.measured);
    assert!(c.coalesced >= 10 * (10_000 - 12), "{c:?}");
}

/// Refuses every reading above 0.5 as implausible (an innovation gate).
struct GatedToward1(Toward1);

impl ClosedLoop<1> for GatedToward1 {
    type Record = f64;
    fn measure(&mut self, sensor: usize, r: &Stamped<&[f64]>) -> Result<(), BoxError> {
        if r.value[0] > 0.5 {
            return Err(steer_runner::Implausible {
                why: format!("{} over 0.5", r.value[0]),
            }
            .into());
        }
        self.0.measure(sensor, r)
    }
    fn control(&mut self, t: f64) -> Result<(SVector<f64, 1>, f64), BoxError> {
        self.0.control(t)
    }
}

#[test]
fn readings_the_estimator_refuses_are_counted_and_their_silence_stops_the_run() {
    let device = Shared::new("integrator", sim());
    let result = Runner::<1>::new(RunSettings::simulated(0.1, 10.0))
        .unwrap()
        .with_sensor(device.clone())
        .with_actuator::<_, 1>(device.clone())
        .run(
            &mut GatedToward1(Toward1::default()),
            &mut |_: &LogEntry<'_, f64>| Ok(()),
        );
    // x = 1 − 0.8^k passes 0.5 at the 4th step (0.59); from then on every reading is refused,
    // the estimate freezes, the command keeps x rising, and a second later the sensor is silent
    match result {
        Err(RunError::SensorSilent {
            last_rejection, t, ..
        }) => {
            assert_eq!(last_rejection, Some(Rejection::Implausible));
            assert!((1.3..1.5).contains(&t), "{t}");
        }
        other => panic!("{other:?}"),
    }
    assert!(device.with(|d| d.is_stopped()).unwrap());
}
