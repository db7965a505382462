//! `rig-sim`'s connections as a well-behaved device: a bounded queue and a writer thread per
//! client (a client that does not read is dropped, never waited for), a cap on connections, a
//! small body limit on what clients send, and one commanding client (the others read only, and
//! are told so) (docs/rig-protocol.md).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use steer_igtl::{IgtlConnection, IgtlError, IgtlServer, Message, Status, Timestamp, write_frame};

/// Links (tracker, true tip, field device) served at once; one more is told it is busy.
pub(super) const MAX_LINKS: usize = 8;
/// Camera viewers served at once.
pub(super) const MAX_VIEWERS: usize = 4;
/// The largest body a client may send: commands are a few dozen bytes.
const COMMAND_BODY_LIMIT: u64 = 64 << 10;
/// Frames queued for one client before it counts as not reading and is dropped.
const LINK_QUEUE: usize = 1024;
/// Camera frames queued for one viewer (each up to a few hundred kB).
const VIEWER_QUEUE: usize = 16;
/// Messages from all clients waiting for the simulator's loop (a flood waits in TCP instead).
const INBOX: usize = 1024;
/// How long a command from another client waits for a vanished commander's link to end (a
/// commander reconnecting to deliver STOP) before it is refused as read-only.
const TAKEOVER_WAIT: Duration = Duration::from_secs(1);

/// One message a client sent: from which client, its stamp (the command's identity).
pub(super) struct Incoming {
    pub client: usize,
    pub id: Timestamp,
    pub message: Message,
}

/// One connected peer: its queue to the writer thread and whether its link is up.
struct Client {
    out: Option<SyncSender<Arc<[u8]>>>,
    alive: Arc<AtomicBool>,
    /// Whether a command of this client has already waited for the commander to go: it waits
    /// once, so a read-only client cannot stall the simulator a second at every message.
    waited: bool,
}

impl Client {
    fn is_up(&self) -> bool {
        self.out.is_some() && self.alive.load(Ordering::Relaxed)
    }

    /// Queues `frame`; a full queue (a client that does not read) or a closed link drops it.
    fn send(&mut self, frame: &Arc<[u8]>) -> Result<(), ()> {
        let Some(out) = &self.out else {
            return Err(());
        };
        match out.try_send(Arc::clone(frame)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                // dropping the sender ends the writer, which closes the socket
                self.out = None;
                Err(())
            }
        }
    }
}

/// What the connections did, for the simulator's report.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ClientCounts {
    /// Clients dropped because they did not read what they were sent.
    pub dropped_slow: usize,
    /// Connections refused past the cap.
    pub refused_connections: usize,
    /// Commands refused because another client commands the device.
    pub read_only_refusals: usize,
}

/// The simulator's clients: links (tracker, true tip, field device) and camera viewers.
pub(super) struct Clients {
    links: Vec<Client>,
    viewers: Vec<Client>,
    inbox_tx: SyncSender<Incoming>,
    inbox: Receiver<Incoming>,
    commander: Option<usize>,
    pub counts: ClientCounts,
}

/// Encodes `message` as a frame once, for every client.
pub(super) fn encode(
    device: &str,
    stamp: Timestamp,
    message: &Message,
) -> Result<Arc<[u8]>, IgtlError> {
    let mut bytes = Vec::new();
    write_frame(
        &mut bytes,
        message.kind(),
        device,
        stamp,
        &message.encode()?,
    )?;
    Ok(bytes.into())
}

/// A writer thread for `conn`: it sends what is queued, and closes the link when the queue is
/// dropped or a write fails.
fn spawn_writer(
    mut conn: IgtlConnection,
    queue: usize,
    alive: Arc<AtomicBool>,
) -> Option<SyncSender<Arc<[u8]>>> {
    let (tx, rx) = sync_channel::<Arc<[u8]>>(queue);
    let spawned = std::thread::Builder::new()
        .name("rig-sim writer".into())
        .spawn(move || {
            for frame in rx {
                if conn.send_encoded(&frame).is_err() {
                    break;
                }
            }
            alive.store(false, Ordering::Relaxed);
            conn.shutdown();
        });
    spawned.ok().map(|_| tx)
}

impl Clients {
    pub(super) fn new() -> Self {
        let (inbox_tx, inbox) = sync_channel(INBOX);
        Self {
            links: Vec::new(),
            viewers: Vec::new(),
            inbox_tx,
            inbox,
            commander: None,
            counts: ClientCounts::default(),
        }
    }

    /// Whether a client has commanded the rig and every link has left since (a client that
    /// only connected, or was dropped, does not end the simulation).
    pub(super) fn all_left(&self) -> bool {
        self.commander.is_some() && !self.links.iter().any(Client::is_up)
    }

    /// Whether any camera viewer is connected.
    pub(super) fn has_viewers(&self) -> bool {
        self.viewers.iter().any(Client::is_up)
    }

    /// Takes every client waiting on `server` (links) and `cameras` (viewers); past the caps a
    /// client is told the rig is busy and closed.
    ///
    /// # Errors
    /// The listening socket's error (not a client's).
    pub(super) fn accept(
        &mut self,
        server: &IgtlServer,
        cameras: Option<&IgtlServer>,
        device: &str,
    ) -> Result<(), IgtlError> {
        loop {
            match server.accept() {
                Ok(conn) => self.add_link(conn, device),
                Err(e) if e.is_timeout() => break,
                Err(e) => return Err(e),
            }
        }
        if let Some(cameras) = cameras {
            loop {
                match cameras.accept() {
                    Ok(conn) => self.add_viewer(conn, device),
                    Err(e) if e.is_timeout() => break,
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(())
    }

    fn refuse(&mut self, mut conn: IgtlConnection, device: &str, what: &str) {
        self.counts.refused_connections += 1;
        let busy = Status {
            code: 6,
            subcode: 0,
            error_name: "Busy".into(),
            message: format!("the rig serves at most {what}"),
        };
        let _ = conn.send(device, Timestamp::default(), &Message::Status(busy));
        conn.shutdown();
    }

    fn add_link(&mut self, mut conn: IgtlConnection, device: &str) {
        if self.links.iter().filter(|c| c.is_up()).count() >= MAX_LINKS {
            self.refuse(conn, device, &format!("{MAX_LINKS} links"));
            return;
        }
        let client = self.links.len();
        let alive = Arc::new(AtomicBool::new(true));
        let (Ok(()), Ok(reader)) = (conn.set_body_limit(COMMAND_BODY_LIMIT), conn.try_clone())
        else {
            conn.shutdown();
            return;
        };
        let out = spawn_writer(conn, LINK_QUEUE, Arc::clone(&alive));
        spawn_reader(reader, client, self.inbox_tx.clone(), Arc::clone(&alive));
        self.links.push(Client {
            out,
            alive,
            waited: false,
        });
    }

    fn add_viewer(&mut self, conn: IgtlConnection, device: &str) {
        if self.viewers.iter().filter(|c| c.is_up()).count() >= MAX_VIEWERS {
            self.refuse(conn, device, &format!("{MAX_VIEWERS} camera viewers"));
            return;
        }
        let alive = Arc::new(AtomicBool::new(true));
        let out = spawn_writer(conn, VIEWER_QUEUE, Arc::clone(&alive));
        self.viewers.push(Client {
            out,
            alive,
            waited: false,
        });
    }

    /// Sends `frame` to every link client; one that does not read is dropped.
    pub(super) fn publish(&mut self, frame: &Arc<[u8]>) {
        for c in &mut self.links {
            if c.is_up() && c.send(frame).is_err() {
                self.counts.dropped_slow += 1;
            }
        }
    }

    /// Sends `frame` to every camera viewer; one that does not read is dropped.
    pub(super) fn publish_to_viewers(&mut self, frame: &Arc<[u8]>) {
        for c in &mut self.viewers {
            if c.is_up() && c.send(frame).is_err() {
                self.counts.dropped_slow += 1;
            }
        }
    }

    /// Sends `frame` to one link client.
    pub(super) fn send_to(&mut self, client: usize, frame: &Arc<[u8]>) {
        if let Some(c) = self.links.get_mut(client)
            && c.is_up()
            && c.send(frame).is_err()
        {
            self.counts.dropped_slow += 1;
        }
    }

    /// The next message any client sent, if one is waiting.
    pub(super) fn next_message(&mut self) -> Option<Incoming> {
        self.inbox.try_recv().ok()
    }

    /// Whether `client` may command the device: the first client to command does; another may
    /// only once the commander's link has ended (it waits a little for a commander that is
    /// reconnecting to deliver its STOP). `Err` is the read-only status to answer with.
    pub(super) fn authorize(&mut self, client: usize) -> Result<(), Status> {
        match self.commander {
            Some(c) if c == client => return Ok(()),
            Some(c) => {
                let first_try = self.links.get(client).is_some_and(|l| !l.waited);
                if let Some(l) = self.links.get_mut(client) {
                    l.waited = true;
                }
                let deadline = Instant::now()
                    + if first_try {
                        TAKEOVER_WAIT
                    } else {
                        Duration::ZERO
                    };
                while self.links.get(c).is_some_and(Client::is_up) && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(1));
                }
                if self.links.get(c).is_some_and(Client::is_up) {
                    self.counts.read_only_refusals += 1;
                    return Err(Status {
                        code: 5,
                        subcode: 0,
                        error_name: "ReadOnly".into(),
                        message: format!(
                            "another client (link {c}) commands this rig; this link is read-only"
                        ),
                    });
                }
            }
            None => {}
        }
        self.commander = Some(client);
        Ok(())
    }

    /// The commanding client, if any has commanded.
    pub(super) fn commander(&self) -> Option<usize> {
        self.commander
    }
}

/// A client's receiving half: every message goes to the simulator's loop with its stamp (the
/// command's identity, which the reply echoes); a closed or broken link ends the thread and
/// marks the client gone.
fn spawn_reader(
    mut conn: IgtlConnection,
    client: usize,
    inbox: SyncSender<Incoming>,
    alive: Arc<AtomicBool>,
) {
    let gone = Arc::clone(&alive);
    let spawned = std::thread::Builder::new()
        .name("rig-sim reader".into())
        .spawn(move || {
            loop {
                match conn.receive() {
                    Ok(r) => {
                        let incoming = Incoming {
                            client,
                            id: r.header.timestamp,
                            message: r.message,
                        };
                        if inbox.send(incoming).is_err() {
                            break;
                        }
                    }
                    Err(e) if e.is_refused_frame() => {}
                    Err(_) => break,
                }
            }
            alive.store(false, Ordering::Relaxed);
            conn.shutdown();
        });
    if spawned.is_err() {
        // no thread: the client cannot be heard, so it is not served
        gone.store(false, Ordering::Relaxed);
    }
}
