//! Tests inside a private network namespace: the test binary runs itself again, for the one
//! test, under `unshare -n` with the loopback interface up, multicast on and `224.0.0.0/4`
//! routed to it, so that multicast discovery (DDS) works on `lo` and nothing reaches another
//! machine.

use std::process::Command;

/// Set (to `1`) in the test process that runs inside the namespace.
pub const PRIVATE_NETWORK_ENV: &str = "STEER_PRIVATE_NETWORK";

/// What the namespace runs before the test binary: loopback up with multicast, and every
/// multicast group routed to it.
const SETUP: &str =
    "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"";

/// Runs `body` in a network namespace of its own: called outside one, it runs the current test
/// binary again under `unshare -n` for the test `test_path` (its path as `cargo test` lists
/// it, e.g. `dds::a_pose_goes_both_ways`) and fails when that run fails; called inside (the
/// re-run), it checks that loopback is the only interface and runs `body`.
///
/// Needs root (CI runs as root). Where the namespace cannot be made, the test fails with the
/// reason: it is never skipped.
///
/// # Panics
/// When the namespace cannot be made, when the re-run fails, or when the namespace has an
/// interface other than loopback.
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
#[expect(
    clippy::expect_used,
    clippy::panic,
    reason = "a test helper: a test that cannot run isolated must stop loudly"
)]
pub fn in_private_network(test_path: &str, body: impl FnOnce()) {
    if std::env::var(PRIVATE_NETWORK_ENV).as_deref() == Ok("1") {
        let interfaces = interfaces();
        assert_eq!(
            interfaces,
            vec!["lo".to_string()],
            "the private network namespace should hold the loopback interface only"
        );
        body();
        return;
    }
    let binary = std::env::current_exe().expect("the test binary's path");
    let out = Command::new("unshare")
        .args(["-n", "--", "sh", "-c", SETUP])
        .arg(&binary)
        .args([test_path, "--exact", "--nocapture", "--test-threads=1"])
        .env(PRIVATE_NETWORK_ENV, "1")
        .output()
        .unwrap_or_else(|e| panic!("could not run `unshare` for a private network namespace: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the test `{test_path}` failed in its private network namespace (unshare -n needs \
         root or CAP_SYS_ADMIN, and `ip` from iproute2)\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
    );
    // a filter that matched nothing is a mistyped path, not a pass
    assert!(
        stdout.contains("1 passed"),
        "`{test_path}` did not run inside the namespace (is the path right?)\n{stdout}"
    );
    print!("{stdout}");
    eprint!("{stderr}");
}

/// The network interfaces of this process's namespace, by name, sorted (from
/// `/proc/self/net/dev`, which follows the namespace; `/sys/class/net` shows the one sysfs was
/// mounted in).
#[expect(
    clippy::expect_used,
    reason = "a test helper: an unreadable /proc/self/net/dev must stop the test"
)]
fn interfaces() -> Vec<String> {
    let table = std::fs::read_to_string("/proc/self/net/dev").expect("reading /proc/self/net/dev");
    // two header lines, then `name: counters…`
    let mut names: Vec<String> = table
        .lines()
        .skip(2)
        .filter_map(|line| {
            line.split_once(':')
                .map(|(name, _)| name.trim().to_string())
        })
        .collect();
    names.sort();
    names
}

#[cfg(test)]
mod tests {
    use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
    use std::time::Duration;

    use super::{in_private_network, interfaces};

    /// Inside the namespace: a datagram sent to a multicast group comes back on loopback to a
    /// member of the group (DDS's discovery), and no address outside 127.0.0.0/8 can be reached.
    #[test]
    fn multicast_works_on_loopback_and_nothing_leaves() {
        in_private_network(
            "private_network::tests::multicast_works_on_loopback_and_nothing_leaves",
            || {
                assert_eq!(interfaces(), vec!["lo".to_string()]);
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
