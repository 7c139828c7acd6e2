//! The camera stream's frame header: what a camera hands the onboard computer with
//! each frame, defined once for the HIL that sends it and the shell that reads it.
//! docs/camera.md is the byte-level specification.
//!
//! ```text
//! offset  size  field
//! 0       4     magic "UTCF"
//! 4       1     stream version (VERSION = 1)
//! 5       1     pixel format (PixelFormat)
//! 6       2     width, pixels
//! 8       2     height, pixels
//! 10      2     flags: bit 0, a device stamp follows; other bits 0
//! 12      4     sequence: the camera's frame counter
//! 16      8     device stamp, µs on the camera's clock (0 without one)
//! 24      4     payload length n = width × height × bytes per pixel
//! 28      n     pixels, rows top to bottom, each left to right
//! ```
//!
//! All fields little-endian. A reader refuses a header that breaks any rule (it
//! names which: [`HeaderError`]) and, the stream being unframed past it, drops the
//! connection.
//!
//! In lock-step only, a simulated camera also writes a [`ClockMark`] before each
//! frame: the onboard clock's reading when the frame arrives. A lock-step run has no
//! onboard clock of its own (the robot's clock stands in for it), so without the
//! mark a reader could not stamp a frame's arrival between two 10 ms ticks, nor
//! repeatably. A real camera never writes one.
//!
//! ```text
//! offset  size  field
//! 0       4     magic "UTCK"
//! 4       1     stream version (VERSION = 1)
//! 5       3     zero
//! 8       8     the onboard clock at the next frame's arrival, µs
//! ```
//!
//! And after each 10 ms tick's frames, before the tick's robot state, a
//! [`SyncMark`] of the same layout (magic "UTCS"): every frame handed over up to
//! that onboard clock is written. A reader that has taken every frame before the
//! mark has seen all the camera will give up to then, so a lock-step onboard
//! computer can wait for its vision of them before it acts on the state, and a run
//! repeats.

mod lens;

pub use lens::{Lens, Mount, optical_in_link};

/// The first four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"UTCF";
/// The stream version this code speaks.
pub const VERSION: u8 = 1;
/// Bytes of the header.
pub const HEADER_LEN: usize = 28;
/// The largest side of a frame, pixels.
pub const MAX_SIDE: u16 = 4096;

/// The first four bytes of a lock-step clock mark.
pub const MARK_MAGIC: [u8; 4] = *b"UTCK";
/// Bytes of a clock mark.
pub const MARK_LEN: usize = 16;

/// In lock-step, the onboard clock's reading when the frame that follows arrives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClockMark {
    /// The onboard clock, µs (in lock-step, the robot's clock).
    pub onboard_us: u64,
}

impl ClockMark {
    /// The mark's bytes.
    pub fn encode(&self) -> [u8; MARK_LEN] {
        encode_mark(MARK_MAGIC, self.onboard_us)
    }

    /// Reads a mark, checking every rule.
    pub fn decode(b: &[u8; MARK_LEN]) -> Result<ClockMark, HeaderError> {
        decode_mark(MARK_MAGIC, b).map(|onboard_us| ClockMark { onboard_us })
    }
}

/// The first four bytes of a lock-step sync mark.
pub const SYNC_MAGIC: [u8; 4] = *b"UTCS";

/// In lock-step, after a tick's frames: every frame handed over up to this onboard
/// clock has been written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncMark {
    /// The onboard clock, µs (in lock-step, the robot's clock: the tick's state's).
    pub onboard_us: u64,
}

impl SyncMark {
    /// The mark's bytes.
    pub fn encode(&self) -> [u8; MARK_LEN] {
        encode_mark(SYNC_MAGIC, self.onboard_us)
    }

    /// Reads a mark, checking every rule.
    pub fn decode(b: &[u8; MARK_LEN]) -> Result<SyncMark, HeaderError> {
        decode_mark(SYNC_MAGIC, b).map(|onboard_us| SyncMark { onboard_us })
    }
}

fn encode_mark(magic: [u8; 4], onboard_us: u64) -> [u8; MARK_LEN] {
    let mut b = [0u8; MARK_LEN];
    b[0..4].copy_from_slice(&magic);
    b[4] = VERSION;
    b[8..16].copy_from_slice(&onboard_us.to_le_bytes());
    b
}

fn decode_mark(magic: [u8; 4], b: &[u8; MARK_LEN]) -> Result<u64, HeaderError> {
    if b[0..4] != magic {
        return Err(HeaderError::BadMagic);
    }
    if b[4] != VERSION {
        return Err(HeaderError::UnsupportedVersion(b[4]));
    }
    if b[5..8] != [0, 0, 0] {
        return Err(HeaderError::BadPadding);
    }
    let mut t = [0u8; 8];
    t.copy_from_slice(&b[8..16]);
    Ok(u64::from_le_bytes(t))
}

/// How the pixels are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum PixelFormat {
    /// 8-bit red, green, blue per pixel.
    Rgb8 = 1,
    /// 8-bit grey per pixel.
    Grey8 = 2,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub const fn bytes(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Grey8 => 1,
        }
    }
}

/// A frame's header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameHeader {
    /// The pixel layout.
    pub format: PixelFormat,
    /// Width, pixels.
    pub width: u16,
    /// Height, pixels.
    pub height: u16,
    /// The camera's frame counter.
    pub sequence: u32,
    /// The exposure's stamp on the camera's clock, µs, if the camera gives one.
    pub device_stamp_us: Option<u64>,
}

/// Why bytes are not a frame header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeaderError {
    /// The first four bytes are not [`MAGIC`].
    BadMagic,
    /// A stream version other than [`VERSION`].
    UnsupportedVersion(u8),
    /// A pixel format code this reader does not know.
    UnknownFormat(u8),
    /// A side of zero or above [`MAX_SIDE`].
    BadSize {
        /// Width.
        width: u16,
        /// Height.
        height: u16,
    },
    /// Flag bits other than bit 0, or a stamp without its flag.
    BadFlags(u16),
    /// The payload length is not width × height × bytes per pixel.
    BadLength(u32),
    /// A clock mark's zero bytes are not zero.
    BadPadding,
}

impl core::fmt::Display for HeaderError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            HeaderError::BadMagic => f.write_str("bad magic (not an untether camera frame)"),
            HeaderError::UnsupportedVersion(v) => {
                write!(f, "camera stream version {v}, this reader speaks {VERSION}")
            }
            HeaderError::UnknownFormat(c) => write!(f, "unknown pixel format {c}"),
            HeaderError::BadSize { width, height } => {
                write!(
                    f,
                    "frame size {width} × {height} (each side 1 … {MAX_SIDE})"
                )
            }
            HeaderError::BadPadding => f.write_str("a mark's bytes 5 … 7 are not zero"),
            HeaderError::BadFlags(b) => write!(f, "unknown or inconsistent flags {b:#06x}"),
            HeaderError::BadLength(n) => {
                write!(
                    f,
                    "payload length {n} is not width × height × bytes per pixel"
                )
            }
        }
    }
}

impl core::error::Error for HeaderError {}

impl FrameHeader {
    /// The pixels' byte count.
    pub const fn payload_len(&self) -> usize {
        self.width as usize * self.height as usize * self.format.bytes()
    }

    /// The header's bytes.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[0..4].copy_from_slice(&MAGIC);
        b[4] = VERSION;
        b[5] = self.format as u8;
        b[6..8].copy_from_slice(&self.width.to_le_bytes());
        b[8..10].copy_from_slice(&self.height.to_le_bytes());
        let flags: u16 = if self.device_stamp_us.is_some() { 1 } else { 0 };
        b[10..12].copy_from_slice(&flags.to_le_bytes());
        b[12..16].copy_from_slice(&self.sequence.to_le_bytes());
        b[16..24].copy_from_slice(&self.device_stamp_us.unwrap_or(0).to_le_bytes());
        // At most 4096² × 3 bytes: within u32.
        b[24..28].copy_from_slice(&(self.payload_len() as u32).to_le_bytes());
        b
    }

    /// Reads a header, checking every rule.
    pub fn decode(b: &[u8; HEADER_LEN]) -> Result<FrameHeader, HeaderError> {
        let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        if b[0..4] != MAGIC {
            return Err(HeaderError::BadMagic);
        }
        if b[4] != VERSION {
            return Err(HeaderError::UnsupportedVersion(b[4]));
        }
        let format = match b[5] {
            1 => PixelFormat::Rgb8,
            2 => PixelFormat::Grey8,
            other => return Err(HeaderError::UnknownFormat(other)),
        };
        let (width, height) = (u16_at(6), u16_at(8));
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(HeaderError::BadSize { width, height });
        }
        let flags = u16_at(10);
        let mut stamp = [0u8; 8];
        stamp.copy_from_slice(&b[16..24]);
        let stamp = u64::from_le_bytes(stamp);
        if flags > 1 || (flags == 0 && stamp != 0) {
            return Err(HeaderError::BadFlags(flags));
        }
        let header = FrameHeader {
            format,
            width,
            height,
            sequence: u32_at(12),
            device_stamp_us: (flags == 1).then_some(stamp),
        };
        let length = u32_at(24);
        if length as usize != header.payload_len() {
            return Err(HeaderError::BadLength(length));
        }
        Ok(header)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header of docs/camera.md's example.
    pub const EXAMPLE: FrameHeader = FrameHeader {
        format: PixelFormat::Rgb8,
        width: 640,
        height: 480,
        sequence: 300,
        device_stamp_us: Some(5_000_000),
    };

    #[test]
    fn the_documents_example_encodes_to_its_bytes_and_back() {
        let bytes = EXAMPLE.encode();
        assert_eq!(
            bytes,
            [
                0x55, 0x54, 0x43, 0x46, 0x01, 0x01, 0x80, 0x02, 0xe0, 0x01, 0x01, 0x00, 0x2c, 0x01,
                0x00, 0x00, 0x40, 0x4b, 0x4c, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x10, 0x0e, 0x00
            ]
        );
        assert_eq!(FrameHeader::decode(&bytes), Ok(EXAMPLE));
    }

    #[test]
    fn every_rule_is_checked_and_named() {
        let good = EXAMPLE.encode();
        let with = |i: usize, v: u8| {
            let mut b = good;
            b[i] = v;
            FrameHeader::decode(&b)
        };
        assert_eq!(with(0, b'X'), Err(HeaderError::BadMagic));
        assert_eq!(with(4, 2), Err(HeaderError::UnsupportedVersion(2)));
        assert_eq!(with(5, 9), Err(HeaderError::UnknownFormat(9)));
        assert!(matches!(with(7, 0x20), Err(HeaderError::BadSize { .. })));
        assert_eq!(with(10, 3), Err(HeaderError::BadFlags(3)));
        assert_eq!(with(10, 0), Err(HeaderError::BadFlags(0)));
        assert!(matches!(with(24, 1), Err(HeaderError::BadLength(_))));
        let grey = FrameHeader {
            format: PixelFormat::Grey8,
            device_stamp_us: None,
            ..EXAMPLE
        };
        assert_eq!(FrameHeader::decode(&grey.encode()), Ok(grey));
        assert_eq!(grey.payload_len(), 640 * 480);
    }

    #[test]
    fn a_clock_mark_encodes_to_its_bytes_and_back() {
        let mark = ClockMark {
            onboard_us: 5_060_000,
        };
        let b = mark.encode();
        assert_eq!(
            b,
            [
                0x55, 0x54, 0x43, 0x4b, 0x01, 0, 0, 0, 0xa0, 0x35, 0x4d, 0x00, 0, 0, 0, 0
            ]
        );
        assert_eq!(ClockMark::decode(&b), Ok(mark));
        let mut bad = b;
        bad[6] = 1;
        assert_eq!(ClockMark::decode(&bad), Err(HeaderError::BadPadding));
        bad = b;
        bad[3] = b'F';
        assert_eq!(ClockMark::decode(&bad), Err(HeaderError::BadMagic));
        // A sync mark: the same layout, its own magic.
        let sync = SyncMark {
            onboard_us: 5_060_000,
        };
        let s = sync.encode();
        assert_eq!(&s[..4], b"UTCS");
        assert_eq!(s[4..], b[4..]);
        assert_eq!(SyncMark::decode(&s), Ok(sync));
        assert_eq!(SyncMark::decode(&b), Err(HeaderError::BadMagic));
        assert_eq!(ClockMark::decode(&s), Err(HeaderError::BadMagic));
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        let mut state = 0x1234_5678_u64;
        for _ in 0..10_000 {
            let mut b = EXAMPLE.encode();
            for byte in b.iter_mut() {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1);
                if state >> 61 == 0 {
                    *byte = (state >> 33) as u8;
                }
            }
            let _ = FrameHeader::decode(&b);
        }
    }
}
