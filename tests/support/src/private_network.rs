//! Tests inside a private network namespace: the test binary runs itself again, for the one
//! test, under `unshare -n` with the loopback interface up, multicast on and `224.0.0.0/4`
//! routed to it, so that multicast discovery (DDS) works on `lo` and nothing reaches another
//! machine.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Set (to `1`) in the test process that runs inside the namespace.
pub const PRIVATE_NETWORK_ENV: &str = "STEER_PRIVATE_NETWORK";

/// What the namespace runs before the test binary: loopback up with multicast, and every
/// multicast group routed to it.
const SETUP: &str =
    "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"";

/// A namespace with no multicast at all: loopback up without it, no route to any group, and
/// the two unicast addresses of [`UNICAST_HOSTS`] on it.
const UNICAST_SETUP: &str = "ip link set lo up && ip addr add 10.77.0.1/32 dev lo && \
     ip addr add 10.77.0.2/32 dev lo && exec \"$0\" \"$@\"";

/// The two addresses of [`in_unicast_network`]'s namespace, one for each side of a test.
pub const UNICAST_HOSTS: [&str; 2] = ["10.77.0.1", "10.77.0.2"];

/// How long the test may run inside its namespace before it is stopped and failed.
const DEADLINE: Duration = Duration::from_secs(600);

/// Runs `body` in a network namespace of its own: called outside one, it runs the current test
/// binary again under `unshare -n` for the test `test_path` (its path as `cargo test` lists
/// it, e.g. `dds::a_pose_goes_both_ways`) and fails when that run fails; called inside (the
/// re-run), it checks that it runs the test it was started for and that loopback is the only
/// interface with an address, then runs `body`.
///
/// As root the namespace is a plain `unshare -n`; otherwise `unshare -rn` (a user namespace
/// that maps the user to root inside it), where the system allows user namespaces. Where
/// neither works, the test fails with the reason: it is never skipped. A run longer than ten
/// minutes is stopped and fails.
///
/// # Panics
/// When the namespace cannot be made, when the re-run fails or hangs, or when the namespace
/// has an address outside loopback.
///
/// # Example
/// ```no_run
/// #[test]
/// fn multicast_stays_on_loopback() {
///     steer_test_support::in_private_network("multicast_stays_on_loopback", || {
///         // sockets here see only 127.0.0.1 and multicast on lo
///     });
/// }
/// ```
pub fn in_private_network(test_path: &str, body: impl FnOnce()) {
    isolated(test_path, SETUP, body);
}

/// [`in_private_network`] in a namespace that carries no multicast: loopback is up without
/// it and no multicast group is routed, so peers find each other only by unicast, and each
/// side has an address of its own on loopback ([`UNICAST_HOSTS`]). For DDS peers configured
/// with a unicast peer list, as on a network that does not carry multicast.
///
/// # Panics
/// As [`in_private_network`], and when loopback has multicast on inside.
///
/// # Example
/// ```no_run
/// #[test]
/// fn found_by_unicast() {
///     steer_test_support::in_unicast_network("found_by_unicast", || {
///         // 10.77.0.1 and 10.77.0.2 on loopback, no multicast anywhere
///     });
/// }
/// ```
pub fn in_unicast_network(test_path: &str, body: impl FnOnce()) {
    isolated(test_path, UNICAST_SETUP, || {
        assert!(
            !loopback_multicasts(),
            "loopback has multicast on in the unicast namespace"
        );
        body();
    });
}

/// Whether loopback has the multicast flag (IFF_MULTICAST in `ip -o link`).
#[expect(
    clippy::expect_used,
    reason = "a test helper: without `ip` the namespace cannot be checked"
)]
fn loopback_multicasts() -> bool {
    let out = Command::new("ip")
        .args(["-o", "link", "show", "lo"])
        .output()
        .expect("running `ip -o link show lo`");
    String::from_utf8_lossy(&out.stdout).contains("MULTICAST")
}

#[expect(
    clippy::expect_used,
    clippy::panic,
    reason = "a test helper: a test that cannot run isolated must stop loudly"
)]
fn isolated(test_path: &str, setup: &str, body: impl FnOnce()) {
    if std::env::var(PRIVATE_NETWORK_ENV).as_deref() == Ok("1") {
        // libtest names each test's thread after the test: a path that names another test
        // would run that one instead
        assert_eq!(
            std::thread::current().name(),
            Some(test_path),
            "in_private_network was given another test's path"
        );
        let outside: Vec<String> = addressed_interfaces()
            .into_iter()
            .filter(|name| name != "lo")
            .collect();
        assert!(
            outside.is_empty(),
            "the private network namespace has addresses outside loopback on {outside:?}"
        );
        body();
        return;
    }
    let binary = std::env::current_exe().expect("the test binary's path");
    let mut failures = Vec::new();
    // plain, as root; else in a user namespace of its own
    for unshare in [&["-n"][..], &["-r", "-n"][..]] {
        match run_isolated(unshare, setup, &binary, test_path) {
            Ok((stdout, stderr)) => {
                print!("{stdout}");
                eprint!("{stderr}");
                return;
            }
            // the namespace was made and the test ran in it: its failure is the verdict
            Err(why) if why.contains("\nrunning 1 test") => {
                panic!("the test `{test_path}` failed in its private network namespace:\n{why}")
            }
            Err(why) => failures.push(format!("unshare {}: {why}", unshare.join(" "))),
        }
    }
    panic!(
        "the test `{test_path}` could not run in a private network namespace (it needs root, or \
         user namespaces, and `ip` from iproute2):\n{}",
        failures.join("\n")
    );
}

/// For a program (an example, a benchmark) that opens DDS sockets: outside a private network
/// namespace, runs the program again inside one (as [`in_private_network`] makes it) with the
/// same arguments and returns its exit status; inside, returns `None` and the program goes on.
///
/// # Errors
/// Why the namespace could not be made or the program not run.
///
/// # Example
/// ```no_run
/// if let Some(status) = steer_test_support::rerun_in_private_network()? {
///     std::process::exit(status.code().unwrap_or(1));
/// }
/// // here only loopback exists
/// # Ok::<(), String>(())
/// ```
pub fn rerun_in_private_network() -> Result<Option<std::process::ExitStatus>, String> {
    if std::env::var(PRIVATE_NETWORK_ENV).as_deref() == Ok("1") {
        return Ok(None);
    }
    let binary = std::env::current_exe().map_err(|e| format!("the program's path: {e}"))?;
    // as root a plain namespace; else one inside a user namespace, where the system allows it
    let plain = Command::new("unshare")
        .args(["-n", "true"])
        .status()
        .is_ok_and(|s| s.success());
    let unshare: &[&str] = if plain { &["-n"] } else { &["-r", "-n"] };
    Command::new("unshare")
        .args(unshare)
        .args(["--", "sh", "-c", SETUP])
        .arg(&binary)
        .args(std::env::args_os().skip(1))
        .env(PRIVATE_NETWORK_ENV, "1")
        .status()
        .map(Some)
        .map_err(|e| {
            format!(
                "could not run in a private network namespace (`unshare {}`: {e}; root or user namespaces, and `ip`, are needed)",
                unshare.join(" ")
            )
        })
}

/// One run of `test_path` in a new namespace made by `unshare UNSHARE`; its stdout and stderr
/// when the test passed.
fn run_isolated(
    unshare: &[&str],
    setup: &str,
    binary: &std::path::Path,
    test_path: &str,
) -> Result<(String, String), String> {
    let mut child = Command::new("unshare")
        .args(unshare)
        .args(["--", "sh", "-c", setup])
        .arg(binary)
        .args([
            test_path,
            "--exact",
            "--include-ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(PRIVATE_NETWORK_ENV, "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("could not start: {e}"))?;
    let started = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if started.elapsed() > DEADLINE => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!(
                    "still running after {} s: stopped",
                    DEADLINE.as_secs()
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(format!("could not wait for it: {e}")),
        }
    }
    let out = child
        .wait_with_output()
        .map_err(|e| format!("could not read its output: {e}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        return Err(format!(
            "failed\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
        ));
    }
    // a filter that matched nothing is a mistyped path, not a pass
    if !stdout.contains("test result: ok. 1 passed;") {
        return Err(format!(
            "did not run the test (is the path right?)\n{stdout}"
        ));
    }
    Ok((stdout, stderr.into_owned()))
}

/// The interfaces of this process's namespace that hold an address (`ip -o addr`, which follows
/// the namespace; `/sys/class/net` shows the one sysfs was mounted in). A new namespace may
/// also list tunnel devices the host's modules create, without addresses.
#[expect(
    clippy::expect_used,
    reason = "a test helper: without `ip` the namespace cannot be checked"
)]
fn addressed_interfaces() -> Vec<String> {
    let out = Command::new("ip")
        .args(["-o", "addr"])
        .output()
        .expect("running `ip -o addr`");
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| line.split_whitespace().nth(1).map(str::to_string))
        .collect();
    names.sort();
    names.dedup();
    names
}

#[cfg(test)]
mod tests {
    use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
    use std::time::Duration;

    use super::{addressed_interfaces, in_private_network};

    /// Inside the namespace: a datagram sent to a multicast group comes back on loopback to a
    /// member of the group (DDS's discovery), and no address outside 127.0.0.0/8 can be reached.
    #[test]
    fn multicast_works_on_loopback_and_nothing_leaves() {
        in_private_network(
            "private_network::tests::multicast_works_on_loopback_and_nothing_leaves",
            || {
                assert_eq!(addressed_interfaces(), vec!["lo".to_string()]);
                let group = Ipv4Addr::new(239, 255, 0, 1);
                let member = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0)).unwrap();
                member
                    .join_multicast_v4(&group, &Ipv4Addr::LOCALHOST)
                    .unwrap();
                member
                    .set_read_timeout(Some(Duration::from_secs(5)))
                    .unwrap();
                let port = member.local_addr().unwrap().port();
                let sender = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0)).unwrap();
                sender.set_multicast_loop_v4(true).unwrap();
                sender
                    .send_to(b"spdp", SocketAddrV4::new(group, port))
                    .unwrap();
                let mut buffer = [0_u8; 16];
                let (n, from) = member.recv_from(&mut buffer).unwrap();
                assert_eq!(
                    (&buffer[..n], from.ip().is_loopback()),
                    (&b"spdp"[..], true)
                );
                // a public address has no route here
                let outside = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0)).unwrap();
                let sent = outside.send_to(b"x", SocketAddrV4::new(Ipv4Addr::new(192, 0, 2, 1), 9));
                assert!(
                    sent.is_err(),
                    "a datagram to 192.0.2.1 was accepted: {sent:?}"
                );
            },
        );
    }
}
