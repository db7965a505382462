//! TCP client and server: frames in and out, a body limit, and reconnection with back-off.

use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use std::io::Read;

use super::error::IgtlError;
use super::messages::Message;
use super::wire::{
    DEFAULT_BODY_LIMIT, HEADER_SIZE, Header, MAX_BODY_LIMIT, SKIP_FACTOR, Timestamp, be_u64,
    read_frame, write_frame,
};

/// The protocol's default port, on the loopback interface: steer never listens on other
/// interfaces unless told to.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:18944";

/// A received message with its header (device name, time stamp) and version-2 metadata.
///
/// # Example
/// The header carries the device and stamp; a version-1 frame has no metadata:
/// ```
/// use steer_igtl::{connect, Backoff, IgtlServer, Message, Status, Timestamp};
/// let server = IgtlServer::bind("127.0.0.1:0")?;
/// let mut c = connect(server.local_addr()?, &Backoff::default())?;
/// let mut peer = server.accept()?;
/// c.send("Stage", Timestamp::from_seconds(1.5), &Message::Status(Status::ok("ready")))?;
/// let got = peer.receive()?;
/// assert_eq!((got.header.device.as_str(), got.header.kind.as_str()), ("Stage", "STATUS"));
/// assert!((got.header.timestamp.to_seconds() - 1.5).abs() < 1e-9 && got.metadata.is_empty());
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    /// The frame's header.
    pub header: Header,
    /// The decoded message.
    pub message: Message,
    /// Version-2 metadata.
    pub metadata: Vec<(String, String)>,
}

/// One OpenIGTLink connection (either side).
///
/// # Example
/// Both sides of one connection send and receive:
/// ```
/// use steer_igtl::{connect, Backoff, IgtlServer, Message, Status, Timestamp};
/// let server = IgtlServer::bind("127.0.0.1:0")?;
/// let mut client = connect(server.local_addr()?, &Backoff::default())?;
/// let mut device = server.accept()?;
/// client.send("Field", Timestamp::default(), &Message::Status(Status::ok("go")))?;
/// assert_eq!(device.receive()?.message, Message::Status(Status::ok("go")));
/// device.send("Field", Timestamp::default(), &Message::Status(Status::ok("done")))?;
/// assert_eq!(client.receive()?.message, Message::Status(Status::ok("done")));
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug)]
pub struct IgtlConnection {
    stream: TcpStream,
    limit: u64,
    /// Bytes received but not yet a whole frame (a read timeout never loses a partial frame).
    pending: Vec<u8>,
    /// Bytes of a refused oversized body still to be read past.
    skip: u64,
    /// How long [`IgtlConnection::receive`] waits for a whole frame (`None`: for ever).
    read_timeout: Option<Duration>,
    /// The socket's read buffer, reused.
    chunk: Vec<u8>,
}

/// Bytes read from the socket at a time.
const CHUNK: usize = 64 * 1024;

impl IgtlConnection {
    fn new(stream: TcpStream, limit: u64) -> Result<Self, IgtlError> {
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            limit,
            pending: Vec::new(),
            skip: 0,
            read_timeout: None,
            chunk: Vec::new(),
        })
    }

    /// A second handle on the same socket (to send from one thread while another receives).
    ///
    /// # Errors
    /// [`IgtlError::Io`].
    ///
    /// # Example
    /// One handle sends while the other receives:
    /// ```
    /// use steer_igtl::{connect, Backoff, IgtlServer, Message, Status, Timestamp};
    /// let server = IgtlServer::bind("127.0.0.1:0")?;
    /// let client = connect(server.local_addr()?, &Backoff::default())?;
    /// let mut device = server.accept()?;
    /// let mut sender = client.try_clone()?;
    /// let t = std::thread::spawn(move || sender.send("Stage", Timestamp::default(), &Message::Status(Status::ok("a"))));
    /// assert_eq!(device.receive()?.header.device, "Stage");
    /// t.join().expect("the sending thread")?;
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn try_clone(&self) -> Result<Self, IgtlError> {
        Self::new(self.stream.try_clone()?, self.limit)
    }

    /// Reads what the socket has into `pending` (at most one chunk), waiting no later than
    /// `deadline` (`None`: for ever). Past the deadline it is a timeout, whatever arrived
    /// before: a peer that dribbles a frame byte by byte cannot stretch one wait.
    fn fill(&mut self, deadline: Option<Instant>) -> Result<(), IgtlError> {
        if self.chunk.len() != CHUNK {
            self.chunk = vec![0u8; CHUNK];
        }
        loop {
            let wait = match deadline {
                Some(d) => {
                    let left = d.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Err(IgtlError::Io(std::io::ErrorKind::TimedOut.into()));
                    }
                    Some(left)
                }
                None => None,
            };
            self.stream.set_read_timeout(wait)?;
            match self.stream.read(&mut self.chunk) {
                Ok(0) if self.pending.is_empty() && self.skip == 0 => {
                    return Err(IgtlError::Closed);
                }
                Ok(0) => {
                    return Err(IgtlError::Io(std::io::Error::new(
                        std::io::ErrorKind::UnexpectedEof,
                        "the peer closed the connection inside a frame",
                    )));
                }
                Ok(n) => {
                    self.pending.extend_from_slice(&self.chunk[..n]);
                    return Ok(());
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(IgtlError::Io(e)),
            }
        }
    }

    /// The next whole frame's bytes, reading as needed; an oversized body is refused at once
    /// and read past on the following calls.
    fn next_frame(&mut self, deadline: Option<Instant>) -> Result<Vec<u8>, IgtlError> {
        loop {
            if self.skip > 0 {
                let n = self.skip.min(self.pending.len() as u64) as usize;
                self.pending.drain(..n);
                self.skip -= n as u64;
                if self.skip > 0 {
                    self.pending.clear();
                    self.fill(deadline)?;
                    continue;
                }
            }
            if self.pending.len() >= HEADER_SIZE {
                let body = be_u64(&self.pending, 42);
                if body > self.limit {
                    let device = String::from_utf8_lossy(&self.pending[14..34])
                        .trim_end_matches('\0')
                        .to_string();
                    let skipped = body <= self.limit.saturating_mul(SKIP_FACTOR);
                    if skipped {
                        self.pending.drain(..HEADER_SIZE);
                        self.skip = body;
                    } else {
                        // not drained: the stream is out of step, close it cleanly
                        let _ = self.stream.shutdown(std::net::Shutdown::Both);
                        self.pending.clear();
                    }
                    return Err(IgtlError::TooLarge {
                        device,
                        size: body,
                        limit: self.limit,
                        skipped,
                    });
                }
                let total = HEADER_SIZE + body as usize;
                if self.pending.len() >= total {
                    return Ok(self.pending.drain(..total).collect());
                }
            }
            self.fill(deadline)?;
        }
    }

    /// Sends `message` as `device`, stamped `timestamp`.
    ///
    /// # Errors
    /// As [`Message::encode`] and [`write_frame`].
    pub fn send(
        &mut self,
        device: &str,
        timestamp: Timestamp,
        message: &Message,
    ) -> Result<(), IgtlError> {
        let content = message.encode()?;
        write_frame(
            &mut self.stream,
            message.kind(),
            device,
            timestamp,
            &content,
        )
    }

    /// Sends a frame already encoded (by [`write_frame`] into a buffer): one encoding for many
    /// peers, or bytes a test wants on the wire as they are.
    ///
    /// # Errors
    /// [`IgtlError::Io`].
    ///
    /// # Example
    /// ```
    /// use steer_igtl::{connect, write_frame, IgtlServer, Message, Status, Timestamp};
    /// let server = IgtlServer::bind("127.0.0.1:0")?;
    /// let mut c = connect(server.local_addr()?, &Default::default())?;
    /// let mut peer = server.accept()?;
    /// let m = Message::Status(Status::ok("ready"));
    /// let mut bytes = Vec::new();
    /// write_frame(&mut bytes, m.kind(), "Stage", Timestamp::default(), &m.encode()?)?;
    /// c.send_encoded(&bytes)?;
    /// assert_eq!(peer.receive()?.message, m);
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn send_encoded(&mut self, frame: &[u8]) -> Result<(), IgtlError> {
        use std::io::Write as _;
        self.stream.write_all(frame)?;
        Ok(())
    }

    /// Closes both directions of the socket (every handle on it): the peer sees the link end.
    ///
    /// # Example
    /// ```
    /// let server = steer_igtl::IgtlServer::bind("127.0.0.1:0")?;
    /// let mut c = steer_igtl::connect(server.local_addr()?, &Default::default())?;
    /// server.accept()?.shutdown();
    /// assert!(c.receive().is_err());
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn shutdown(&self) {
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }

    /// Waits for the next message: a whole frame within the read timeout, if one is set (one
    /// deadline for the frame, however its bytes arrive). A timeout keeps what part of a frame
    /// has arrived, so the next call resumes it.
    ///
    /// # Errors
    /// [`IgtlError::Crc`], [`IgtlError::Malformed`] and a skipped [`IgtlError::TooLarge`] leave
    /// the connection usable; a `TooLarge` over 16 × the limit shuts it down;
    /// [`IgtlError::Closed`] and [`IgtlError::Io`] (a timeout among them) come from the socket.
    pub fn receive(&mut self) -> Result<Received, IgtlError> {
        let deadline = self.read_timeout.map(|d| Instant::now() + d);
        self.receive_frame(deadline)
    }

    /// Waits for the next whole message until `deadline`, whatever traffic or dribbled bytes
    /// come before it: a timeout once it has passed (a partial frame is kept for the next call).
    ///
    /// # Errors
    /// As [`IgtlConnection::receive`].
    ///
    /// # Example
    /// ```
    /// use std::time::{Duration, Instant};
    /// let server = steer_igtl::IgtlServer::bind("127.0.0.1:0")?;
    /// let mut c = steer_igtl::connect(server.local_addr()?, &Default::default())?;
    /// let _peer = server.accept()?; // connected, sends nothing
    /// let e = c.receive_before(Instant::now() + Duration::from_millis(20)).unwrap_err();
    /// assert!(e.is_timeout());
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn receive_before(&mut self, deadline: Instant) -> Result<Received, IgtlError> {
        self.receive_frame(Some(deadline))
    }

    fn receive_frame(&mut self, deadline: Option<Instant>) -> Result<Received, IgtlError> {
        let bytes = self.next_frame(deadline)?;
        let frame = read_frame(&mut bytes.as_slice(), self.limit)?;
        let message = Message::decode(&frame.header.kind, &frame.header.device, &frame.content)?;
        Ok(Received {
            header: frame.header,
            message,
            metadata: frame.metadata,
        })
    }

    /// Sets how long [`IgtlConnection::receive`] waits for a whole frame (`None`: for ever).
    ///
    /// # Errors
    /// [`IgtlError::Io`] for a zero duration.
    ///
    /// # Example
    /// A silent peer ends a wait as a timeout, and the connection stays usable:
    /// ```
    /// use std::time::Duration;
    /// use steer_igtl::{connect, Backoff, IgtlServer, Message, Status, Timestamp};
    /// let server = IgtlServer::bind("127.0.0.1:0")?;
    /// let mut client = connect(server.local_addr()?, &Backoff::default())?;
    /// let mut device = server.accept()?;
    /// device.set_read_timeout(Some(Duration::from_millis(20)))?;
    /// assert!(device.receive().unwrap_err().is_timeout());
    /// client.send("Stage", Timestamp::default(), &Message::Status(Status::ok("late")))?;
    /// device.set_read_timeout(None)?;
    /// assert_eq!(device.receive()?.header.device, "Stage");
    /// assert!(device.set_read_timeout(Some(Duration::ZERO)).is_err());
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn set_read_timeout(&mut self, timeout: Option<Duration>) -> Result<(), IgtlError> {
        if timeout.is_some_and(|d| d.is_zero()) {
            return Err(IgtlError::Io(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "a read timeout of zero",
            )));
        }
        self.read_timeout = timeout;
        Ok(())
    }

    /// Changes the body limit (default 16 MiB).
    ///
    /// # Errors
    /// [`IgtlError::Malformed`] for a limit over [`MAX_BODY_LIMIT`] (1 GiB).
    ///
    /// # Example
    /// ```
    /// # let server = steer_igtl::IgtlServer::bind("127.0.0.1:0")?;
    /// # let addr = server.local_addr()?;
    /// let mut c = steer_igtl::connect(addr, &Default::default())?;
    /// c.set_body_limit(1 << 20)?;
    /// assert!(c.set_body_limit(u64::MAX).is_err());
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn set_body_limit(&mut self, limit: u64) -> Result<(), IgtlError> {
        if limit > MAX_BODY_LIMIT {
            return Err(IgtlError::Malformed {
                kind: "settings".into(),
                device: "(local)".into(),
                why: format!(
                    "a body limit of {limit} bytes is over the {MAX_BODY_LIMIT}-byte maximum"
                ),
            });
        }
        self.limit = limit;
        Ok(())
    }

    /// The peer's address.
    ///
    /// # Errors
    /// [`IgtlError::Io`] when the socket is gone.
    pub fn peer(&self) -> Result<SocketAddr, IgtlError> {
        Ok(self.stream.peer_addr()?)
    }
}

/// A listening OpenIGTLink server.
///
/// # Example
/// ```
/// use steer_igtl::{connect, Backoff, IgtlServer, Message, Status, Timestamp};
/// let server = IgtlServer::bind("127.0.0.1:0")?;
/// let addr = server.local_addr()?;
/// let peer = std::thread::spawn(move || -> Result<(), steer_igtl::IgtlError> {
///     let mut c = connect(addr, &Backoff::default())?;
///     c.send("Stage", Timestamp::from_seconds(1.5), &Message::Status(Status::ok("ready")))
/// });
/// let mut conn = server.accept()?;
/// let got = conn.receive()?;
/// assert_eq!(got.header.device, "Stage");
/// assert_eq!(got.message, Message::Status(Status::ok("ready")));
/// peer.join().unwrap()?;
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug)]
pub struct IgtlServer {
    listener: TcpListener,
    limit: u64,
}

impl IgtlServer {
    /// Listens on `address` (use [`DEFAULT_ADDRESS`], or port 0 for any free port).
    ///
    /// # Errors
    /// [`IgtlError::Io`] when the address is taken or invalid.
    pub fn bind(address: impl ToSocketAddrs) -> Result<Self, IgtlError> {
        Ok(Self {
            listener: TcpListener::bind(address)?,
            limit: DEFAULT_BODY_LIMIT,
        })
    }

    /// The bound address.
    ///
    /// # Errors
    /// [`IgtlError::Io`].
    pub fn local_addr(&self) -> Result<SocketAddr, IgtlError> {
        Ok(self.listener.local_addr()?)
    }

    /// Makes [`IgtlServer::accept`] return at once (an `Io` error of kind `WouldBlock` when no
    /// client is waiting) instead of waiting.
    ///
    /// # Errors
    /// [`IgtlError::Io`].
    ///
    /// # Example
    /// ```
    /// let server = steer_igtl::IgtlServer::bind("127.0.0.1:0")?;
    /// server.set_nonblocking(true)?;
    /// assert!(server.accept().is_err());
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn set_nonblocking(&self, nonblocking: bool) -> Result<(), IgtlError> {
        Ok(self.listener.set_nonblocking(nonblocking)?)
    }

    /// Waits for a client.
    ///
    /// # Errors
    /// [`IgtlError::Io`].
    pub fn accept(&self) -> Result<IgtlConnection, IgtlError> {
        let (stream, _) = self.listener.accept()?;
        stream.set_nonblocking(false)?;
        IgtlConnection::new(stream, self.limit)
    }
}

/// Reconnection policy: `attempts` tries, waiting `initial`, then twice as long each time up
/// to `max`.
///
/// # Example
/// ```
/// let b = steer_igtl::Backoff::default();
/// assert_eq!(b.attempts, 10);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    /// First wait.
    pub initial: Duration,
    /// Longest wait.
    pub max: Duration,
    /// Tries in all.
    pub attempts: usize,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            initial: Duration::from_millis(50),
            max: Duration::from_secs(2),
            attempts: 10,
        }
    }
}

/// Connects to `address`, retrying with `backoff`.
///
/// # Errors
/// The last [`IgtlError::Io`] once every attempt failed.
pub fn connect(
    address: impl ToSocketAddrs,
    backoff: &Backoff,
) -> Result<IgtlConnection, IgtlError> {
    let addrs: Vec<SocketAddr> = address.to_socket_addrs()?.collect();
    let mut wait = backoff.initial;
    let mut last = std::io::Error::new(std::io::ErrorKind::InvalidInput, "no address to try");
    for attempt in 0..backoff.attempts.max(1) {
        if attempt > 0 {
            std::thread::sleep(wait);
            wait = (wait * 2).min(backoff.max);
        }
        match TcpStream::connect(addrs.as_slice()) {
            Ok(stream) => return IgtlConnection::new(stream, DEFAULT_BODY_LIMIT),
            Err(e) => last = e,
        }
    }
    Err(IgtlError::Io(last))
}

/// Connects to `address`, retrying with `backoff`, but gives up once `within` has passed (each
/// attempt is bounded by what time is left): how `safe_stop` reaches a device again.
///
/// # Errors
/// The last [`IgtlError::Io`] once the time is up or every attempt failed.
///
/// # Example
/// ```
/// use std::time::{Duration, Instant};
/// use steer_igtl::{connect_within, Backoff};
/// // nothing listens on this port: it gives up within the time allowed
/// let free = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?;
/// let start = Instant::now();
/// assert!(connect_within(free, &Backoff::default(), Duration::from_millis(300)).is_err());
/// assert!(start.elapsed() < Duration::from_secs(2));
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn connect_within(
    address: SocketAddr,
    backoff: &Backoff,
    within: Duration,
) -> Result<IgtlConnection, IgtlError> {
    let deadline = Instant::now() + within;
    let mut wait = backoff.initial;
    let mut last = std::io::Error::new(std::io::ErrorKind::TimedOut, "no time left to connect");
    for attempt in 0..backoff.attempts.max(1) {
        if attempt > 0 {
            let left = deadline.saturating_duration_since(Instant::now());
            if left <= wait {
                break;
            }
            std::thread::sleep(wait);
            wait = (wait * 2).min(backoff.max);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        match TcpStream::connect_timeout(&address, left) {
            Ok(stream) => return IgtlConnection::new(stream, DEFAULT_BODY_LIMIT),
            Err(e) => last = e,
        }
    }
    Err(IgtlError::Io(last))
}
