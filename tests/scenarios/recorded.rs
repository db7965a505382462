//! Recorded data for `needle identify --data`: columns matched by name, units converted or
//! refused, every row checked, too little data refused, and the options honoured or refused.

use std::path::{Path, PathBuf};
use std::process::Command;

use steer::apps::recorded::{RecordedData, RecordedFitSettings, RecordedLimits, fit_recorded};

/// A folder of its own for each test.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("steer_recorded_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `needle simulate --trajectory t2` (the thesis's rig: camera and field, κ = 10) into
/// `file`.
pub(crate) fn simulate_into(file: &Path) {
    let sim = Command::new(env!("CARGO_BIN_EXE_needle"))
        .args(["simulate", "--trajectory", "t2", "--out"])
        .arg(file)
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
}

/// `needle simulate`'s camera-and-field file as text.
fn simulated(dir: &Path) -> String {
    let file = dir.join("needle.csv");
    simulate_into(&file);
    std::fs::read_to_string(file).unwrap()
}

/// Rewrites the columns named in `scale` (header cell → new header cell, factor).
fn rewrite(text: &str, scale: &[(&str, &str, f64)]) -> String {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let factors: Vec<f64> = header
        .iter()
        .map(|h| {
            scale
                .iter()
                .find(|(from, _, _)| h == from)
                .map_or(1.0, |(_, _, f)| *f)
        })
        .collect();
    let new_header: Vec<String> = header
        .iter()
        .map(|h| {
            scale
                .iter()
                .find(|(from, _, _)| h == from)
                .map_or(h.clone(), |(_, to, _)| (*to).to_string())
        })
        .collect();
    let mut out = new_header.join(",") + "\n";
    for line in lines {
        let cells: Vec<String> = line
            .split(',')
            .zip(&factors)
            .map(|(c, f)| {
                if c.is_empty() || f.to_bits() == 1.0f64.to_bits() {
                    c.to_string()
                } else {
                    format!("{:e}", c.parse::<f64>().unwrap() * f)
                }
            })
            .collect();
        out += &(cells.join(",") + "\n");
    }
    out
}

/// Swaps two columns everywhere.
fn swap(text: &str, a: usize, b: usize) -> String {
    text.lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.swap(a, b);
            cells.join(",") + "\n"
        })
        .collect()
}

fn fit(text: &str) -> Result<steer::apps::recorded::RecordedFit, String> {
    let data = RecordedData::read(text.as_bytes(), "run.csv", &RecordedLimits::default())
        .map_err(|e| e.to_string())?;
    fit_recorded(
        &data,
        &RecordedFitSettings {
            max_iterations: 3,
            ..RecordedFitSettings::default()
        },
    )
    .map_err(|e| e.to_string())
}

fn refused(text: &str) -> String {
    RecordedData::read(text.as_bytes(), "run.csv", &RecordedLimits::default())
        .map(|_| ())
        .unwrap_err()
        .to_string()
}

#[test]
fn columns_are_matched_by_name_and_units_converted_to_si() {
    let dir = folder("units");
    let si = simulated(&dir);
    let reference = fit(&si).unwrap();
    // the same data in mm, mm/s and deg/s fits to the same numbers (an equivalence: only the
    // units of the text differ; 1e-9 relative for the decimal rewrite)
    let converted = rewrite(
        &si,
        &[
            ("camera.px [m]", "camera.px [mm]", 1e3),
            ("camera.py [m]", "camera.py [mm]", 1e3),
            ("input.v [m/s]", "input.v [mm/s]", 1e3),
            (
                "input.wx [rad/s]",
                "input.wx [deg/s]",
                180.0 / std::f64::consts::PI,
            ),
        ],
    );
    let again = fit(&converted).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs());
    assert!(
        close(reference.parameter, again.parameter),
        "{} vs {}",
        reference.parameter,
        again.parameter
    );
    for (a, b) in reference.q_block_traces.iter().zip(&again.q_block_traces) {
        assert!(close(*a, *b), "{a} vs {b}");
    }
    assert_eq!(again.units_converted.len(), 4);
    // swapped columns are read by their names: the same fit
    let header: Vec<&str> = si.lines().next().unwrap().split(',').collect();
    let (px, py) = (
        header.iter().position(|h| *h == "camera.px [m]").unwrap(),
        header.iter().position(|h| *h == "camera.py [m]").unwrap(),
    );
    let swapped = fit(&swap(&si, px, py)).unwrap();
    assert!(close(reference.parameter, swapped.parameter));
    // κ stays near the true 10 (3 EM iterations from 15); the old reader gave 272 on mm data
    assert!(
        (5.0..16.0).contains(&again.parameter),
        "{}",
        again.parameter
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wrong_columns_and_units_are_refused_naming_the_column() {
    let head = "t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s]";
    let rows = |extra: &str, cells: &str| {
        let mut s = format!("{head}{extra}\n");
        for k in 0..12 {
            s += &format!("{},0.002,0,0,0{cells}\n", f64::from(k) * 0.1);
        }
        s
    };
    for (text, needle) in [
        (
            rows(",camera.px [mm/s],camera.py [m]", ",1,1"),
            "run.csv:1:6: `camera.px [mm/s]`: the unit [mm/s]",
        ),
        (
            rows("", "").replace("input.v [m/s]", "input.v [furlongs/fortnight]"),
            "give [m/s] (or cm/s, mm/s)",
        ),
        (
            rows("", "").replace("input.v", "input.a"),
            "`input` has no output `a`: its outputs are v, wx, wy, wz",
        ),
        (
            rows(",camera.px [m],camera.px [m]", ",1,1"),
            "`camera.px` appears twice (columns 6 and 7)",
        ),
        (rows(",camera.px [m]", ",1"), "`camera.py` is missing"),
        (rows(",lidar.x [m]", ",1"), "unknown sensor `lidar`"),
        (
            rows(",field.Bx [mT],field.By,field.Bz", ",1,0,0"),
            "run.csv:1:7: `field.By`: write all of `field`'s columns as a direction or all as a field",
        ),
        (
            rows(",camera.px [m],camera.py [m]", ",1,"),
            "run.csv:2:7: sensor `camera` is only partly filled",
        ),
        (
            rows(",camera.px [m],camera.py [m]", ",1,inf"),
            "`inf` is not finite",
        ),
        (
            "t [ns],input.v [m/s]\n".into(),
            "the time is in [s] (or ms)",
        ),
    ] {
        let err = refused(&text);
        assert!(err.contains(needle), "{needle}\n  got: {err}");
    }
}

#[test]
fn rows_are_checked_and_too_little_data_is_refused() {
    let head = "t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n";
    let row = |t: f64, camera: bool| {
        if camera {
            format!("{t},0.002,0,0,0,0.001,0.002\n")
        } else {
            format!("{t},0.002,0,0,0,,\n")
        }
    };
    let good: String = head.to_string()
        + &(0..20)
            .map(|k| row(f64::from(k) * 0.1, k > 0))
            .collect::<String>();
    assert!(RecordedData::read(good.as_bytes(), "run.csv", &RecordedLimits::default()).is_ok());
    // inputs only: nothing to fit
    let inputs_only: String = head.to_string()
        + &(0..20)
            .map(|k| row(f64::from(k) * 0.1, false))
            .collect::<String>();
    assert!(refused(&inputs_only).contains("0 measurement rows; a fit needs at least 10"));
    // a header alone
    assert!(refused(head).contains("0 input rows; at least 2"));
    // stamps 1 ns apart
    let tight: String = head.to_string()
        + &(0..20)
            .map(|k| row(f64::from(k) * 1e-9, true))
            .collect::<String>();
    assert!(
        refused(&tight).contains("closer than 0.000001 s"),
        "{}",
        refused(&tight)
    );
    // a repeated time, a row out of order, a measurement before the first control: each with
    // its line
    let repeated = good.replacen("0.2,", "0.1,", 1);
    assert!(
        refused(&repeated).contains("run.csv:4:1: `input` has a second row at t = 0.1 s (line 3)"),
        "{}",
        refused(&repeated)
    );
    let backwards = good.replacen("0.5,", "0.05,", 1);
    assert!(
        refused(&backwards).contains("run.csv:7:1: t = 0.05 s is before"),
        "{}",
        refused(&backwards)
    );
    let early =
        format!("{head}0,,,,,0.001,0.002\n") + &good[head.len()..].replacen("0,", "0.01,", 1);
    assert!(
        refused(&early).contains("run.csv:2: `camera` at t = 0 s comes before the first input row"),
        "{}",
        refused(&early)
    );
    // a file over the size limit fails fast
    let small = RecordedLimits {
        max_bytes: 100,
        ..RecordedLimits::default()
    };
    let err = RecordedData::read(good.as_bytes(), "run.csv", &small)
        .unwrap_err()
        .to_string();
    assert!(err.contains("larger than 100 bytes"), "{err}");
    // and /dev/zero (no line ends, never ending) too, within the byte limit
    let zeros = std::io::repeat(0).take(1 << 20);
    let tiny = RecordedLimits {
        max_bytes: 1 << 16,
        ..RecordedLimits::default()
    };
    assert!(RecordedData::read(zeros, "/dev/zero", &tiny).is_err());
}

use std::io::Read as _;

#[test]
fn identify_data_honours_its_options_and_refuses_the_simulations() {
    let dir = folder("options");
    let file = dir.join("needle.csv");
    std::fs::write(&file, simulated(&dir)).unwrap();
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_needle"))
            .args(["identify", "--data"])
            .arg(&file)
            .args(extra)
            .output()
            .unwrap()
    };
    // the simulation's options are usage errors with --data
    for option in [
        ["--n", "50"],
        ["--seed", "3"],
        ["--kappa-true", "5"],
        ["--q-true", "1e-6"],
    ] {
        let out = run(&option);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{option:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // a guess or a tolerance that cannot work is refused before any work
    for (option, value) in [
        ("--kappa-guess", "0"),
        ("--kappa-guess", "1e-300"),
        ("--ieks-tolerance", "NaN"),
        ("--ieks-tolerance", "inf"),
        ("--tolerance", "-1"),
        ("--ieks-passes", "0"),
    ] {
        let out = run(&[option, value]);
        assert_eq!(out.status.code(), Some(1), "{option} {value}");
        assert!(!String::from_utf8_lossy(&out.stderr).is_empty());
    }
    // --tolerance is honoured: a loose one stops EM before the iteration limit
    let out = run(&[
        "--tolerance",
        "0.5",
        "--max-iterations",
        "50",
        "--json",
        "-",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["iterations"].as_u64().unwrap() < 50,
        "{}",
        v["iterations"]
    );
    assert_eq!(v["status"]["status"], "converged");
    let _ = std::fs::remove_dir_all(&dir);
}
