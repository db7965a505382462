//! A recorded tracking run replayed offline: the same law reproduces every recorded command to
//! the last bit (same readings, same stamps, same EKF), another law's differences are reported,
//! and a recording replays in real time on the wall clock.

use nalgebra::SVector;
use steer::adapters::{
    BoxError, ClosedLoop, JsonLinesLog, LogEntry, Recording, ReplayActuator, RunEnd, RunSettings,
    Runner,
};
use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track_recorded};
use steer::apps::replay::run_track_replay;
use steer::controllers::LyapunovLaw;
use steer::framework::Stamped;

#[test]
fn replaying_a_recorded_run_with_its_law_reproduces_every_command() {
    let cfg = TrackSettings {
        noise: true,
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::StraightOffset)
    };
    let path = cfg.trajectory.path().unwrap();
    let x0 = cfg.trajectory.start_state(path.as_ref());
    let mut log = JsonLinesLog::new(Vec::new());
    let live = run_track_recorded(&cfg, path.as_ref(), x0, &mut log).unwrap();
    let text = String::from_utf8(log.into_inner()).unwrap();
    let recording = Recording::parse(&text, "straight.jsonl").unwrap();
    assert_eq!(recording.steps().len(), live.control_steps);
    let same = run_track_replay(&cfg, path.as_ref(), x0, &recording).unwrap();
    assert_eq!(same.steps, live.control_steps);
    assert_eq!(same.identical_steps, live.control_steps);
    let literal = TrackSettings {
        law: LyapunovLaw::Literal,
        ..cfg
    };
    let other = run_track_replay(&literal, path.as_ref(), x0, &recording).unwrap();
    assert_eq!(other.matched_steps, live.control_steps);
    assert!(other.identical_steps < other.matched_steps);
    assert!(other.max_field_difference_t > 0.0);
}

struct Count(usize);

impl ClosedLoop<1> for Count {
    type Record = ();
    fn measure(&mut self, _: usize, _: &Stamped<&[f64]>) -> Result<(), BoxError> {
        self.0 += 1;
        Ok(())
    }
    fn control(&mut self, _: f64) -> Result<(SVector<f64, 1>, ()), BoxError> {
        Ok((SVector::zeros(), ()))
    }
}

#[test]
fn a_recording_replays_in_real_time_on_the_wall_clock() {
    let mut text = String::new();
    for k in 0..=4 {
        let t = 0.1 * f64::from(k);
        text += &format!(
            "{{\"kind\":\"step\",\"t\":{t},\"scheduled_t\":{t},\"command\":[0.0],\"record\":null}}\n"
        );
        text += &format!(
            "{{\"kind\":\"reading\",\"t\":{},\"sensor\":\"cam\",\"values\":[{k}]}}\n",
            t + 0.05
        );
    }
    let recording = Recording::parse(&text, "short.jsonl").unwrap();
    let settings = RunSettings::wall_clock(0.1, 1.0);
    let start = std::time::Instant::now();
    let mut app = Count(0);
    let s = Runner::<1>::new(settings)
        .unwrap()
        .with_sensor(recording.sensor::<1>("cam").unwrap())
        .with_actuator(ReplayActuator::<1>::new(&recording))
        .run(&mut app, &mut |_: &LogEntry<'_, ()>| Ok(()))
        .unwrap();
    // the last reading is stamped 0.45 s: the run ends with the recording, in real time
    assert_eq!(app.0, 5);
    assert_eq!(
        s.end,
        RunEnd::EndOfData {
            sensor: "cam".into()
        }
    );
    let wall = start.elapsed().as_secs_f64();
    assert!((0.45..0.8).contains(&wall), "{wall} s");
}
