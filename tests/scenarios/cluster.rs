//! The cluster scripts of `docs/cluster/` run as a job array would run them: one process per
//! task, with the scheduler's index in the environment (`SLURM_ARRAY_TASK_ID`,
//! `JOB_COMPLETION_INDEX`), then the merge. The merged result must equal the single process's
//! exactly, but for wall-clock timings.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;

const SHARDS: usize = 3;

/// A folder of this test's, with `needle` on a PATH of its own.
fn workspace(name: &str) -> (PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("steer_cluster_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_needle"), bin.join("needle")).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    (dir, path)
}

fn script(name: &str) -> PathBuf {
    Path::new(crate::WORKSPACE).join("docs/cluster").join(name)
}

/// Runs `make(k)` for every shard at once, as the array's tasks run, and waits for all.
fn array(make: impl Fn(usize) -> Command) {
    let children: Vec<_> = (0..SHARDS)
        .map(|k| {
            make(k)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (k, child) in children.into_iter().enumerate() {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "task {k}: {out:?}");
    }
}

fn needle(path: &str, args: &[&str]) {
    let out = Command::new("needle")
        .env("PATH", path)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "needle {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn without(mut v: Value, keys: &[&str]) -> Value {
    match &mut v {
        Value::Object(map) => {
            for k in keys {
                map.remove(*k);
            }
            for x in map.values_mut() {
                *x = without(x.take(), keys);
            }
        }
        Value::Array(items) => {
            for x in items.iter_mut() {
                *x = without(x.take(), keys);
            }
        }
        _ => {}
    }
    v
}

const TIMING: [&str; 3] = ["wall_seconds", "trajectories_per_second", "em_wall_seconds"];

fn montecarlo_single(dir: &Path, path: &str) -> Value {
    let single = dir.join("single.json");
    needle(
        path,
        &[
            "montecarlo",
            "--trajectories",
            "60",
            "--seed",
            "1",
            "--json",
            single.to_str().unwrap(),
        ],
    );
    without(json(&single), &TIMING)
}

fn merged(dir: &Path, path: &str, pattern: &str) -> Value {
    let mut parts: Vec<PathBuf> = std::fs::read_dir(dir.join("shards"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.to_string_lossy().contains(pattern) && p.extension().is_some_and(|e| e == "json")
        })
        .collect();
    parts.sort();
    assert_eq!(parts.len(), SHARDS, "{parts:?}");
    let out = dir.join("merged.json");
    let mut args = vec!["merge".to_string()];
    args.extend(parts.iter().map(|p| p.display().to_string()));
    args.extend(["--json".into(), out.display().to_string()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    needle(path, &args);
    without(json(&out), &TIMING)
}

#[test]
fn the_slurm_array_script_sharded_and_merged_equals_one_process() {
    let (dir, path) = workspace("slurm");
    array(|k| {
        let mut c = Command::new("bash");
        c.arg(script("montecarlo.sbatch"))
            .current_dir(&dir)
            .env("PATH", &path)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SHARDS", SHARDS.to_string())
            .env("TRAJECTORIES", "60")
            .env("SEED", "1")
            .env("OUT", dir.join("shards"));
        c
    });
    let mut single = montecarlo_single(&dir, &path);
    single["shards_merged"] = Value::from(SHARDS);
    assert_eq!(merged(&dir, &path, "montecarlo-"), single);
}

#[test]
fn the_kubernetes_indexed_job_command_sharded_and_merged_equals_one_process() {
    let (dir, path) = workspace("k8s");
    // the container's shell command, as the manifest gives it (the block under `args: - |`)
    let manifest = std::fs::read_to_string(script("montecarlo-job.yaml")).unwrap();
    let lines: Vec<&str> = manifest.lines().collect();
    let start = lines.iter().position(|l| l.trim() == "- |").unwrap() + 1;
    let indent = lines[start].len() - lines[start].trim_start().len();
    let command: String = lines[start..]
        .iter()
        .take_while(|l| l.len() - l.trim_start().len() >= indent && !l.trim().is_empty())
        .map(|l| format!("{}\n", &l[indent..]))
        .collect();
    assert!(command.contains("JOB_COMPLETION_INDEX"), "{command}");
    std::fs::create_dir_all(dir.join("shards")).unwrap();
    array(|k| {
        let mut c = Command::new("sh");
        c.args(["-c", &command])
            .current_dir(&dir)
            .env("PATH", &path)
            .env("JOB_COMPLETION_INDEX", k.to_string())
            .env("SHARDS", SHARDS.to_string())
            .env("TRAJECTORIES", "60")
            .env("SEED", "1")
            .env("RESULTS", dir.join("shards"));
        c
    });
    let mut single = montecarlo_single(&dir, &path);
    single["shards_merged"] = Value::from(SHARDS);
    assert_eq!(merged(&dir, &path, "montecarlo-"), single);
}

#[test]
fn the_sweep_array_script_sharded_and_merged_writes_what_one_process_writes() {
    let (dir, path) = workspace("sweep");
    array(|k| {
        let mut c = Command::new("bash");
        c.arg(script("sweep.sbatch"))
            .current_dir(&dir)
            .env("PATH", &path)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SHARDS", SHARDS.to_string())
            .env("PARAM", "q-true")
            .env("OUT", dir.join("shards"));
        c
    });
    let single = dir.join("single");
    let out = dir.join("merged");
    needle(
        &path,
        &[
            "sweep",
            "--param",
            "q-true",
            "--out",
            single.to_str().unwrap(),
        ],
    );
    let mut args = vec![
        "sweep".to_string(),
        "--param".into(),
        "q-true".into(),
        "--out".into(),
        out.display().to_string(),
        "--merge".into(),
    ];
    for k in 0..SHARDS {
        args.push(
            dir.join(format!("shards/sweep_qtrue.shard-{k}-of-{SHARDS}.json"))
                .display()
                .to_string(),
        );
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    needle(&path, &args);
    assert_eq!(
        without(json(&out.join("sweep_qtrue.json")), &TIMING),
        without(json(&single.join("sweep_qtrue.json")), &TIMING)
    );
    // the CSV too, but for its last column (the EM's wall time)
    let csv = |p: PathBuf| -> Vec<String> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(
        csv(out.join("sweep_qtrue.csv")),
        csv(single.join("sweep_qtrue.csv"))
    );
    // a shard left out is named
    let refused = Command::new("needle")
        .env("PATH", &path)
        .args(["sweep", "--param", "q-true", "--out"])
        .arg(dir.join("partial"))
        .arg("--merge")
        .arg(dir.join("shards/sweep_qtrue.shard-0-of-3.json"))
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("shards missing: 1/3, 2/3"),
        "{refused:?}"
    );
}
