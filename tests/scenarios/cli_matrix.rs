//! The binaries on bad input, as a script would meet them: a usage error exits 2, a runtime
//! error another non-zero code with a message, never 101 (a panic) or a signal, and never 0
//! with a wrong or empty answer; a closed stdout or stderr does not panic.

use std::process::{Command, Stdio};

/// Runs `program` with `args`; its exit code (None for a signal) and stderr.
fn run(program: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_bad_input_is_a_usage_or_runtime_error() {
    let needle = env!("CARGO_BIN_EXE_needle");
    let catheter = env!("CARGO_BIN_EXE_catheter");
    let dir = std::env::temp_dir().join(format!("steer_cli_matrix_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let folder = dir.to_str().unwrap();
    let missing = dir.join("missing.csv");
    let missing = missing.to_str().unwrap();
    let sim_out = dir.join("sim.csv");
    let sim_out = sim_out.to_str().unwrap();
    // (program, arguments, expected exit code, a piece of the message)
    let cases: Vec<(&str, Vec<&str>, i32, &str)> = vec![
        // numbers: not a number, NaN, inf, negative, zero, huge
        (
            needle,
            vec!["identify", "--simulate", "--n", "abc"],
            2,
            "invalid value",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--kappa-guess", "nan"],
            1,
            "guess",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--kappa-guess", "inf"],
            1,
            "guess",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--kappa-guess", "-1"],
            1,
            "guess",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--kappa-guess", "0"],
            1,
            "guess",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--kappa-guess", "1e308"],
            1,
            "guess",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--n", "0"],
            1,
            "at least 3 samples",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--n", "10000001"],
            1,
            "at most 10000000",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--max-iterations", "0"],
            1,
            "at least 1",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--ieks-tolerance", "-1"],
            1,
            "ieks tolerance",
        ),
        (
            needle,
            vec!["montecarlo", "--trajectories", "18446744073709551615"],
            1,
            "at most",
        ),
        (
            needle,
            vec!["montecarlo", "--trajectories", "-5"],
            2,
            "invalid value",
        ),
        // work and values past any study's (each was accepted: years of work, a 10 km plan, R
        // "converged" at 1.6e299, a needle of negative κ)
        (
            needle,
            vec!["montecarlo", "--trajectories", "100000000000"],
            1,
            "at most 1000000000",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--r-guess-factor", "1e308"],
            1,
            "r_guess_factor",
        ),
        (
            needle,
            vec!["simulate", "--kappa", "-1", "--out", sim_out],
            1,
            "kappa",
        ),
        (
            needle,
            vec![
                "plan",
                "--entry",
                "0,0,0",
                "--direction",
                "0,0,1",
                "--target",
                "0,0,1e7",
                "--json",
                "-",
            ],
            1,
            "±10 m",
        ),
        (
            needle,
            vec![
                "plan",
                "--entry",
                "0,0,0",
                "--direction",
                "0,0,1",
                "--target",
                "0,0,50",
                "--max-iterations",
                "100000000",
                "--json",
                "-",
            ],
            1,
            "max_iterations",
        ),
        (
            needle,
            vec!["montecarlo", "--trajectories", "3", "--shard", "3/2"],
            1,
            "invalid",
        ),
        (
            needle,
            vec!["montecarlo", "--trajectories", "3", "--shard", "x"],
            1,
            "K/N",
        ),
        (
            needle,
            vec!["track", "--trajectory", "nope"],
            2,
            "invalid value",
        ),
        // files: missing, a folder for a file, an output that cannot be written, `-`
        (
            needle,
            vec!["identify", "--data", missing],
            1,
            "missing.csv",
        ),
        (needle, vec!["identify", "--data", folder], 1, folder),
        (
            needle,
            vec!["identify", "--data", "/dev/zero"],
            1,
            "not a recorded CSV",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--json", "/proc/steer/x.json"],
            1,
            "/proc/steer/x.json",
        ),
        (
            needle,
            vec!["identify", "--simulate", "--json", folder],
            1,
            "is a folder",
        ),
        (needle, vec!["simulate", "--out", "-"], 1, "--out -"),
        (needle, vec!["merge"], 1, "give the shard summaries"),
        (needle, vec!["merge", missing], 1, "missing.csv"),
        (needle, vec!["identify"], 1, "--simulate or --data"),
        // the catheter's shape: lengths, vectors, stiffness
        (
            catheter,
            vec!["shape", "--length", "1e-297"],
            1,
            "free length",
        ),
        (catheter, vec!["shape", "--length", "nan"], 1, "free length"),
        (
            catheter,
            vec!["shape", "--magnet-length", "-60"],
            1,
            "magnet length",
        ),
        (catheter, vec!["shape", "--base-dir", "0,0,0"], 1, "nonzero"),
        (catheter, vec!["shape", "--base-dir", "1,2"], 1, "three"),
        (
            catheter,
            vec!["shape", "--field", "inf,0,0"],
            1,
            "not finite",
        ),
        (catheter, vec!["shape", "--ei", "inf"], 1, "--ei"),
        (catheter, vec!["shape", "--ei", "1e-300"], 1, "EI"),
        (catheter, vec!["shape", "--json", folder], 1, "is a folder"),
    ];
    let mut failures = Vec::new();
    for (program, args, code, needle_text) in &cases {
        let (got, stderr) = run(program, args);
        if got != Some(*code) || !stderr.contains(needle_text) {
            failures.push(format!(
                "{} {}: exit {got:?} (want {code}), stderr: {}",
                program.rsplit('/').next().unwrap_or(program),
                args.join(" "),
                stderr.trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    // a plan without obstacles has no clearance to report (null, not an infinity written as
    // null), and `track --path` reads it back
    let plan = dir.join("plan.json");
    let (code, stderr) = run(
        needle,
        &[
            "plan",
            "--entry",
            "0,0,0",
            "--direction",
            "0,0,1",
            "--target",
            "10,0,60",
            "--json",
            plan.to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let (code, stderr) = run(
        needle,
        &[
            "track",
            "--path",
            plan.to_str().unwrap(),
            "--json",
            dir.join("t.json").to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(0), "{stderr}");
    // a long heavy rod solves: the continuation ramps its weight too
    let (code, stderr) = run(catheter, &["shape", "--length", "150"]);
    assert_eq!(code, Some(0), "{stderr}");
    // a far-apart base direction is the diagonal, not +z
    let (code, _) = run(
        catheter,
        &[
            "shape",
            "--base-dir",
            "1e300,1e300,0",
            "--json",
            dir.join("s.json").to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(0));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    let tip = &v["tip_position_mm"];
    assert!(
        tip[0].as_f64().unwrap() > 10.0 && tip[1].as_f64().unwrap() > 10.0,
        "{tip}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_stdout_or_stderr_is_not_a_panic() {
    for (stdout, stderr) in [(true, false), (false, true), (true, true)] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_catheter"))
            .args(["shape", "--json", "-"])
            .stdout(if stdout {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .stderr(if stderr {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .spawn()
            .unwrap();
        // the reader goes away before the program writes
        drop(child.stdout.take());
        drop(child.stderr.take());
        let status = child.wait().unwrap();
        assert_eq!(
            status.code(),
            Some(0),
            "stdout closed {stdout}, stderr closed {stderr}"
        );
    }
}
