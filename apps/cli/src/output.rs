//! What the binaries write: stdout that survives a closed pipe, JSON files, checked output
//! paths, the exit code, and a rig run's failure report.

use std::io::Write as _;
use std::path::Path;

/// Writes `text` and a newline to stdout; a closed pipe is an error ([`is_broken_pipe`]), not a
/// panic.
pub fn print_stdout(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{text}")?;
    out.flush()?;
    Ok(())
}

/// Whether `e` is a write to a pipe whose reader has gone (`| head`): a Unix tool then exits
/// quietly.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// The exit of a binary: success, a quiet exit when stdout's reader has gone, or the error on
/// stderr (each cause once) and exit code 1.
pub fn exit(program: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            crate::note!("{program}: error: {}", chain(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each once: a cause whose text the previous message already holds
/// is left out.
pub fn chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// Writes `value` as pretty JSON to `target` (`-` = stdout), creating its folder.
pub fn write_json(target: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    if target.as_os_str() == "-" {
        print_stdout(&text)?;
    } else {
        if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
        }
        std::fs::write(target, text + "\n")
            .map_err(|e| anyhow::anyhow!("{}: {e}", target.display()))?;
    }
    Ok(())
}

/// Checks, before any work, that every output can be written: `-` (stdout) where `stdout_ok`,
/// otherwise a file whose folder exists or can be made, that is not a folder, is writable, and
/// is none of the `inputs` (an output never overwrites the data it was computed from). Creates
/// the folders; leaves existing files as they are until the results are written.
pub fn check_outputs(
    outputs: &[(&str, Option<&Path>, bool)],
    inputs: &[&Path],
) -> anyhow::Result<()> {
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    };
    for (option, path, stdout_ok) in outputs {
        let Some(path) = path else { continue };
        if path.as_os_str() == "-" {
            if *stdout_ok {
                continue;
            }
            anyhow::bail!("{option} -: this output is a file (stdout takes only the JSON)");
        }
        if let Some(input) = inputs.iter().find(|i| same(path, i)) {
            anyhow::bail!(
                "{option} {}: that is the input {}; write the output elsewhere",
                path.display(),
                input.display()
            );
        }
        if path.is_dir() {
            anyhow::bail!("{option} {}: is a folder, not a file", path.display());
        }
        let dir = match path.parent().filter(|d| !d.as_os_str().is_empty()) {
            Some(d) => d.to_path_buf(),
            None => std::path::PathBuf::from("."),
        };
        std::fs::create_dir_all(&dir)
            .map_err(|e| anyhow::anyhow!("{option} {}: {}: {e}", path.display(), dir.display()))?;
        if path.exists() {
            std::fs::OpenOptions::new()
                .append(true)
                .open(path)
                .map_err(|e| anyhow::anyhow!("{option} {}: {e}", path.display()))?;
        } else {
            // a probe next to it, removed again: the folder takes new files
            let probe = dir.join(format!(".steer-probe-{}", std::process::id()));
            std::fs::File::create(&probe)
                .map_err(|e| anyhow::anyhow!("{option} {}: {e}", path.display()))?;
            let _ = std::fs::remove_file(&probe);
        }
    }
    Ok(())
}

/// A run on a rig: its report, or, when it failed or its STOP was not acknowledged, the
/// failure's JSON (`completed: false`, the error, `stop_acknowledged`, the link's counts)
/// written to `json` first and the error returned, so the binary exits non-zero.
pub fn rig_run<R>(
    result: Result<R, steer::apps::StudyError>,
    json: Option<&Path>,
) -> anyhow::Result<R> {
    match result {
        Ok(r) => Ok(r),
        Err(steer::apps::StudyError::RigRun(failure)) => {
            if let Some(target) = json {
                write_json(target, &failure.to_json())?;
            }
            Err(steer::apps::StudyError::RigRun(failure).into())
        }
        Err(e) => Err(e.into()),
    }
}
