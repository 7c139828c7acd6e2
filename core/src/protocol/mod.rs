//! The wire protocol of the whole system: one definition of every message, the frame
//! that carries it, and COBS for byte streams. docs/protocol.md is the byte-level
//! specification; its golden vectors are [`golden::EXAMPLES`].
//!
//! # The frame
//!
//! ```text
//! offset  size  field
//! 0       2     magic 0x55 0x54 ("UT")
//! 2       1     protocol version (VERSION = 2)
//! 3       1     message kind (Kind); bit 7 is reserved for authenticated frames
//! 4       2     payload length n, little-endian, at most MAX_PAYLOAD
//! 6       n     payload: the message's postcard encoding
//! 6+n     4     CRC-32/ISO-HDLC of bytes 0..6+n, little-endian
//! ```
//!
//! A UDP datagram carries exactly one frame; a byte stream carries each frame
//! COBS-encoded and followed by a zero byte ([`cobs`]).
//!
//! # Contract
//!
//! - [`Frame::new_checked`] accepts a buffer only if it holds exactly one whole frame
//!   with the right magic, a length within [`MAX_PAYLOAD`] and a matching CRC; after
//!   it succeeds no accessor of [`Frame`] panics.
//! - [`Message::parse`] and [`decode`] never panic, whatever the bytes: every failure
//!   is an [`Error`]. A decoded message contains no NaN or infinity.
//! - [`Message::emit`] and [`encode`] never panic: a buffer shorter than
//!   [`Message::buffer_len`] is [`Error::BufferTooSmall`].
//!
//! # Versions
//!
//! A receiver handles frames of its own [`VERSION`] only, and answers any other with
//! [`Error::UnsupportedVersion`], except [`Hello`], whose payload is the same in every
//! version and is parsed whatever the header says, so both peers can name the
//! mismatch. An unknown kind is [`Error::UnknownKind`]: the frame is dropped and the
//! link goes on. Kinds with bit 7 set are the authenticated form (a MAC and replay
//! counter after the payload, in the manner of MAVLink 2 signing) of the kind in bits
//! 0–6; a receiver that does not verify them reports [`Error::Unauthenticated`]. New
//! messages take new kind codes within a version; a version bump is reserved for a
//! change of an existing layout.

pub mod cobs;
mod crc;
pub mod golden;
mod message;

pub use crc::crc32;
pub use message::*;

/// The protocol version this code speaks.
pub const VERSION: u8 = 2;
/// The first two bytes of every frame: "UT".
pub const MAGIC: [u8; 2] = [0x55, 0x54];
/// Bytes before the payload.
pub const HEADER_LEN: usize = 6;
/// Bytes after the payload (the CRC).
pub const TRAILER_LEN: usize = 4;
/// The largest payload a frame may carry.
pub const MAX_PAYLOAD: usize = 512;
/// The largest frame.
pub const MAX_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + TRAILER_LEN;
/// The largest frame on a byte stream: COBS-encoded, with its delimiter.
pub const MAX_STREAM_FRAME: usize = cobs::max_encoded_len(MAX_FRAME) + 1;
/// Kind bit that marks an authenticated frame (reserved).
pub const AUTHENTICATED_KIND_BIT: u8 = 0x80;
/// How far from 1 an orientation quaternion's norm may be. Attitude filters
/// normalise to float precision; a norm further off (a zero quaternion from a sensor
/// that has not converged, a corrupted field) is no attitude at all, and a receiver
/// that took it would carry NaN into every estimate.
pub const ORIENTATION_TOLERANCE: f32 = 0.01;

/// Why bytes are not a message, or a message could not be written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Error {
    /// Fewer bytes than a header and trailer, or than the length field promises.
    Truncated,
    /// More bytes after the CRC than the length field accounts for.
    TrailingBytes,
    /// The first two bytes are not [`MAGIC`].
    BadMagic,
    /// The frame's protocol version is not [`VERSION`] (and it is not a [`Hello`]).
    UnsupportedVersion,
    /// The kind byte names no known message.
    UnknownKind,
    /// An authenticated frame, which this receiver cannot verify.
    Unauthenticated,
    /// The length field, or a stream frame, exceeds [`MAX_PAYLOAD`] / [`MAX_FRAME`].
    Oversized,
    /// The CRC does not match: the bytes were corrupted.
    BadChecksum,
    /// The payload is not a valid postcard encoding of the message its kind names.
    BadPayload,
    /// The payload holds bytes after the message.
    PayloadTrailingBytes,
    /// A floating-point field is NaN or infinite.
    NonFinite,
    /// An orientation quaternion's norm is not 1 within [`ORIENTATION_TOLERANCE`]
    /// (a zero quaternion, say): the reading carries no usable attitude.
    NonUnitOrientation,
    /// A stream frame is not valid COBS.
    BadCobs,
    /// The output buffer is too small for the frame.
    BufferTooSmall,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Error::Truncated => "truncated frame",
            Error::TrailingBytes => "bytes after the frame's CRC",
            Error::BadMagic => "bad magic (not an untether frame)",
            Error::UnsupportedVersion => "unsupported protocol version",
            Error::UnknownKind => "unknown message kind",
            Error::Unauthenticated => "authenticated frame, not supported by this receiver",
            Error::Oversized => "frame larger than the protocol allows",
            Error::BadChecksum => "CRC mismatch",
            Error::BadPayload => "payload does not decode as its message kind",
            Error::PayloadTrailingBytes => "bytes after the message in the payload",
            Error::NonFinite => "NaN or infinite value in a message",
            Error::NonUnitOrientation => "orientation quaternion is not of unit norm",
            Error::BadCobs => "invalid COBS encoding",
            Error::BufferTooSmall => "output buffer too small",
        })
    }
}

impl core::error::Error for Error {}

impl Error {
    /// Every reason a received frame is dropped, in the order docs/protocol.md checks
    /// them ([`Error::BadCobs`] first: a byte stream's framing comes before the frame).
    pub const RECEIVED: [Error; 13] = [
        Error::BadCobs,
        Error::Oversized,
        Error::Truncated,
        Error::BadMagic,
        Error::TrailingBytes,
        Error::BadChecksum,
        Error::Unauthenticated,
        Error::UnknownKind,
        Error::UnsupportedVersion,
        Error::BadPayload,
        Error::PayloadTrailingBytes,
        Error::NonFinite,
        Error::NonUnitOrientation,
    ];

    /// The reason's name in docs/protocol.md ("bad checksum"), for counters and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Error::Truncated => "truncated",
            Error::TrailingBytes => "trailing bytes",
            Error::BadMagic => "bad magic",
            Error::UnsupportedVersion => "unsupported version",
            Error::UnknownKind => "unknown kind",
            Error::Unauthenticated => "unauthenticated",
            Error::Oversized => "oversized",
            Error::BadChecksum => "bad checksum",
            Error::BadPayload => "bad payload",
            Error::PayloadTrailingBytes => "payload trailing bytes",
            Error::NonFinite => "non-finite",
            Error::NonUnitOrientation => "non-unit orientation",
            Error::BadCobs => "bad cobs",
            Error::BufferTooSmall => "buffer too small",
        }
    }
}

/// Received frames dropped, counted by reason ([`Error::RECEIVED`]): what both ends
/// of a link report, under the names docs/protocol.md gives them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Refused {
    counts: [u64; Error::RECEIVED.len()],
}

impl Refused {
    /// Counts one frame dropped for `why` (an error no receiver reports, such as
    /// [`Error::BufferTooSmall`], is not counted).
    pub fn count(&mut self, why: Error) {
        if let Some(i) = Error::RECEIVED.iter().position(|e| *e == why) {
            self.counts[i] = self.counts[i].saturating_add(1);
        }
    }

    /// Frames dropped for `why`.
    pub fn get(&self, why: Error) -> u64 {
        Error::RECEIVED
            .iter()
            .position(|e| *e == why)
            .map_or(0, |i| self.counts[i])
    }

    /// Frames dropped, all reasons.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Each reason with a non-zero count, in [`Error::RECEIVED`] order.
    pub fn nonzero(&self) -> impl Iterator<Item = (Error, u64)> + '_ {
        Error::RECEIVED
            .iter()
            .zip(self.counts)
            .filter(|(_, n)| *n > 0)
            .map(|(e, n)| (*e, n))
    }
}

impl core::fmt::Display for Refused {
    /// `"none"`, or `"bad checksum 3, non-finite 1"`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let mut first = true;
        for (why, n) in self.nonzero() {
            if !first {
                f.write_str(", ")?;
            }
            first = false;
            write!(f, "{} {n}", why.name())?;
        }
        if first {
            f.write_str("none")?;
        }
        Ok(())
    }
}

mod field {
    use core::ops::Range;
    pub const MAGIC: Range<usize> = 0..2;
    pub const VERSION: usize = 2;
    pub const KIND: usize = 3;
    pub const LENGTH: Range<usize> = 4..6;
    pub const PAYLOAD: usize = 6;
}

/// A zero-copy view of a frame in a buffer (smoltcp's `Packet` pattern).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<T: AsRef<[u8]>> {
    buffer: T,
}

impl<T: AsRef<[u8]>> Frame<T> {
    /// A view without checks: accessors may panic until [`Frame::check`] succeeds.
    pub const fn new_unchecked(buffer: T) -> Self {
        Frame { buffer }
    }

    /// A view of a buffer that holds exactly one valid frame (see the contract).
    pub fn new_checked(buffer: T) -> Result<Self, Error> {
        let frame = Frame { buffer };
        frame.check()?;
        Ok(frame)
    }

    /// Checks magic, length and CRC; afterwards no accessor panics.
    pub fn check(&self) -> Result<(), Error> {
        let bytes = self.buffer.as_ref();
        if bytes.len() > MAX_FRAME {
            return Err(Error::Oversized);
        }
        if bytes.len() < HEADER_LEN + TRAILER_LEN {
            return Err(Error::Truncated);
        }
        if bytes[field::MAGIC] != MAGIC {
            return Err(Error::BadMagic);
        }
        let payload_len = usize::from(self.payload_len());
        if payload_len > MAX_PAYLOAD {
            return Err(Error::Oversized);
        }
        let total = HEADER_LEN + payload_len + TRAILER_LEN;
        if bytes.len() < total {
            return Err(Error::Truncated);
        }
        if bytes.len() > total {
            return Err(Error::TrailingBytes);
        }
        if crc32(&bytes[..total - TRAILER_LEN]) != self.checksum() {
            return Err(Error::BadChecksum);
        }
        Ok(())
    }

    /// The protocol version byte.
    pub fn version(&self) -> u8 {
        self.buffer.as_ref()[field::VERSION]
    }

    /// The raw kind byte.
    pub fn kind_code(&self) -> u8 {
        self.buffer.as_ref()[field::KIND]
    }

    /// The payload length field.
    pub fn payload_len(&self) -> u16 {
        let b = self.buffer.as_ref();
        u16::from_le_bytes([b[field::LENGTH.start], b[field::LENGTH.start + 1]])
    }

    /// The payload bytes.
    pub fn payload(&self) -> &[u8] {
        let end = field::PAYLOAD + usize::from(self.payload_len());
        &self.buffer.as_ref()[field::PAYLOAD..end]
    }

    /// The CRC field.
    pub fn checksum(&self) -> u32 {
        let at = field::PAYLOAD + usize::from(self.payload_len());
        let b = self.buffer.as_ref();
        u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
    }

    /// The buffer.
    pub fn into_inner(self) -> T {
        self.buffer
    }
}

impl Message {
    /// Reads the message from a checked frame.
    pub fn parse<T: AsRef<[u8]>>(frame: &Frame<T>) -> Result<Message, Error> {
        let code = frame.kind_code();
        if code & AUTHENTICATED_KIND_BIT != 0 {
            return Err(Error::Unauthenticated);
        }
        let kind = Kind::from_code(code).ok_or(Error::UnknownKind)?;
        if frame.version() != VERSION && kind != Kind::Hello {
            return Err(Error::UnsupportedVersion);
        }
        let payload = frame.payload();
        let message = match kind {
            Kind::Hello => Message::Hello(from_payload(payload)?),
            Kind::Command => Message::Command(from_payload(payload)?),
            Kind::State => Message::State(from_payload(payload)?),
            Kind::Mocap => Message::Mocap(from_payload(payload)?),
            Kind::Estop => Message::Estop(from_payload(payload)?),
            Kind::Release => Message::Release(from_payload(payload)?),
            Kind::Behaviour => Message::Behaviour(from_payload(payload)?),
            Kind::StatusQuery => Message::StatusQuery(from_payload(payload)?),
            Kind::Status => Message::Status(from_payload(payload)?),
        };
        if !message.is_finite() {
            return Err(Error::NonFinite);
        }
        if !message.has_unit_orientations() {
            return Err(Error::NonUnitOrientation);
        }
        Ok(message)
    }

    /// The payload's length in bytes.
    pub fn payload_len(&self) -> usize {
        let size = match self {
            Message::Hello(m) => payload_size(m),
            Message::Command(m) => payload_size(m),
            Message::State(m) => payload_size(m),
            Message::Mocap(m) => payload_size(m),
            Message::Estop(m) => payload_size(m),
            Message::Release(m) => payload_size(m),
            Message::Behaviour(m) => payload_size(m),
            Message::StatusQuery(m) => payload_size(m),
            Message::Status(m) => payload_size(m),
        };
        // The size flavour cannot fail; every message is far below MAX_PAYLOAD.
        size.unwrap_or(MAX_PAYLOAD)
    }

    /// The length of the whole frame [`Message::emit`] writes.
    pub fn buffer_len(&self) -> usize {
        HEADER_LEN + self.payload_len() + TRAILER_LEN
    }

    /// Writes the message as a frame at the start of `buffer`; returns its length.
    pub fn emit(&self, buffer: &mut [u8]) -> Result<usize, Error> {
        if !self.is_finite() {
            return Err(Error::NonFinite);
        }
        if !self.has_unit_orientations() {
            return Err(Error::NonUnitOrientation);
        }
        let payload_area = buffer.get_mut(HEADER_LEN..).ok_or(Error::BufferTooSmall)?;
        let written = match self {
            Message::Hello(m) => to_payload(m, payload_area),
            Message::Command(m) => to_payload(m, payload_area),
            Message::State(m) => to_payload(m, payload_area),
            Message::Mocap(m) => to_payload(m, payload_area),
            Message::Estop(m) => to_payload(m, payload_area),
            Message::Release(m) => to_payload(m, payload_area),
            Message::Behaviour(m) => to_payload(m, payload_area),
            Message::StatusQuery(m) => to_payload(m, payload_area),
            Message::Status(m) => to_payload(m, payload_area),
        }?;
        if written > MAX_PAYLOAD {
            return Err(Error::Oversized);
        }
        let crc_at = HEADER_LEN + written;
        let total = crc_at + TRAILER_LEN;
        if buffer.len() < total {
            return Err(Error::BufferTooSmall);
        }
        buffer[field::MAGIC].copy_from_slice(&MAGIC);
        buffer[field::VERSION] = VERSION;
        buffer[field::KIND] = self.kind() as u8;
        // `written` ≤ MAX_PAYLOAD < 2^16, checked above.
        buffer[field::LENGTH].copy_from_slice(&(written as u16).to_le_bytes());
        let crc = crc32(&buffer[..crc_at]);
        buffer[crc_at..total].copy_from_slice(&crc.to_le_bytes());
        Ok(total)
    }
}

fn payload_size<M: serde::Serialize>(message: &M) -> postcard::Result<usize> {
    postcard::serialize_with_flavor(message, postcard::ser_flavors::Size::default())
}

fn from_payload<'de, M: serde::Deserialize<'de>>(payload: &'de [u8]) -> Result<M, Error> {
    let (message, rest) = postcard::take_from_bytes(payload).map_err(|_| Error::BadPayload)?;
    if rest.is_empty() {
        Ok(message)
    } else {
        Err(Error::PayloadTrailingBytes)
    }
}

fn to_payload<M: serde::Serialize>(message: &M, area: &mut [u8]) -> Result<usize, Error> {
    match postcard::to_slice(message, area) {
        Ok(written) => Ok(written.len()),
        Err(postcard::Error::SerializeBufferFull) => Err(Error::BufferTooSmall),
        Err(_) => Err(Error::BadPayload),
    }
}

/// Decodes one datagram (exactly one frame) into a message.
pub fn decode(datagram: &[u8]) -> Result<Message, Error> {
    Message::parse(&Frame::new_checked(datagram)?)
}

/// Encodes a message as one frame at the start of `buffer`; returns the frame.
pub fn encode<'b>(message: &Message, buffer: &'b mut [u8]) -> Result<&'b [u8], Error> {
    let len = message.emit(buffer)?;
    Ok(&buffer[..len])
}

/// Encodes a message for a byte stream: COBS of its frame, then the zero delimiter.
/// `buffer` should hold [`MAX_STREAM_FRAME`] bytes.
pub fn encode_stream<'b>(message: &Message, buffer: &'b mut [u8]) -> Result<&'b [u8], Error> {
    let mut frame = [0u8; MAX_FRAME];
    let len = message.emit(&mut frame)?;
    let coded = cobs::encode(&frame[..len], buffer)?;
    *buffer.get_mut(coded).ok_or(Error::BufferTooSmall)? = 0;
    Ok(&buffer[..=coded])
}

#[cfg(test)]
mod tests;
