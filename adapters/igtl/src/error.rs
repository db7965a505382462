//! How the OpenIGTLink link fails.

/// A refused frame or a failed link. After [`IgtlError::Crc`], [`IgtlError::Malformed`] and a
/// skipped [`IgtlError::TooLarge`] the frame has been consumed and the connection stays usable;
/// after a `TooLarge` that was not skipped, [`IgtlError::Io`] and [`IgtlError::Closed`] the
/// connection is closed.
///
/// # Example
/// ```
/// let e = steer_igtl::IgtlError::TooLarge { device: "Tip".into(), size: 1 << 40, limit: 1 << 24, skipped: false };
/// assert!(e.to_string().contains("limit"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IgtlError {
    /// The body is larger than the configured limit; it was never allocated.
    #[error("{device}: body of {size} bytes is over the limit of {limit} bytes ({})", if *skipped { "skipped" } else { "link closed" })]
    TooLarge {
        /// The frame's device name.
        device: String,
        /// Its body size, bytes.
        size: u64,
        /// The limit, bytes.
        limit: u64,
        /// Whether it was read past (up to 16 × the limit) so the link goes on.
        skipped: bool,
    },
    /// The body's CRC-64 does not match the header's.
    #[error(
        "{device} ({kind}): CRC-64 {computed:#018x} does not match the header's {header:#018x}"
    )]
    Crc {
        /// The frame's device name.
        device: String,
        /// The message type.
        kind: String,
        /// The header's CRC.
        header: u64,
        /// The body's CRC.
        computed: u64,
    },
    /// A header or body that does not follow the protocol.
    #[error("{kind} message from {device}: {why}")]
    Malformed {
        /// The message type (or `header`).
        kind: String,
        /// The frame's device name.
        device: String,
        /// What is wrong.
        why: String,
    },
    /// The peer closed the connection.
    #[error("the peer closed the connection")]
    Closed,
    /// A socket error.
    #[error("OpenIGTLink socket: {0}")]
    Io(#[from] std::io::Error),
}

impl IgtlError {
    /// A read timeout (the socket's read timeout or a non-blocking call with nothing there):
    /// nothing is lost, the next call resumes.
    ///
    /// # Example
    /// ```
    /// use steer_igtl::IgtlError;
    /// let e = IgtlError::Io(std::io::ErrorKind::TimedOut.into());
    /// assert!(e.is_timeout() && !IgtlError::Closed.is_timeout());
    /// ```
    pub fn is_timeout(&self) -> bool {
        matches!(self, Self::Io(e) if matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ))
    }

    /// A refused frame after which the connection is still usable: a bad CRC or layout, or a
    /// skipped oversized body.
    ///
    /// # Example
    /// ```
    /// use steer_igtl::IgtlError;
    /// let e = IgtlError::TooLarge { device: "Cam".into(), size: 1 << 25, limit: 1 << 24, skipped: true };
    /// assert!(e.is_refused_frame() && !IgtlError::Closed.is_refused_frame());
    /// ```
    pub fn is_refused_frame(&self) -> bool {
        matches!(
            self,
            Self::Crc { .. } | Self::Malformed { .. } | Self::TooLarge { skipped: true, .. }
        )
    }
}
