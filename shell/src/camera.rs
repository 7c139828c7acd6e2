//! Camera frames on the onboard computer: the frame every source hands over
//! ([`Frame`]), and the HIL's camera stream as a [`Source`] ([`StreamCamera`]:
//! docs/camera.md, over TCP). The loop stamps each frame with the onboard clock when
//! it reads it, as it does every message; a frame also carries the camera's own
//! stamp of its exposure when the camera gives one.

use std::io::{self, Read};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use untether_core::camera::{FrameHeader, HEADER_LEN, HeaderError, PixelFormat};

use crate::link::Source;

/// One camera frame, as the camera gave it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// The camera's frame counter (a stale duplicate repeats an old one).
    pub sequence: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The pixel layout.
    pub format: PixelFormat,
    /// The pixels, rows top to bottom.
    pub pixels: Vec<u8>,
    /// The exposure's stamp on the camera's clock, µs, if the camera gives one.
    pub device_stamp_us: Option<u64>,
}

/// Why the camera stream was given up.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// A socket operation failed.
    #[error("camera {at}: {source}")]
    Io {
        /// The stream's address.
        at: SocketAddr,
        /// Why.
        source: io::Error,
    },
    /// A frame header broke the format: the stream cannot be followed past it.
    #[error("camera {at}: frame {after} is not a camera frame: {why}")]
    BadFrame {
        /// The stream's address.
        at: SocketAddr,
        /// Frames read before it.
        after: u64,
        /// What is wrong.
        why: HeaderError,
    },
    /// The camera closed the stream.
    #[error("camera {at}: the stream ended")]
    Ended {
        /// The stream's address.
        at: SocketAddr,
    },
}

impl From<CameraError> for io::Error {
    fn from(e: CameraError) -> io::Error {
        let kind = match &e {
            CameraError::Io { source, .. } => source.kind(),
            CameraError::BadFrame { .. } => io::ErrorKind::InvalidData,
            CameraError::Ended { .. } => io::ErrorKind::UnexpectedEof,
        };
        io::Error::new(kind, e)
    }
}

/// A camera stream over TCP (docs/camera.md): the HIL's camera, or an adapter
/// that serves a real camera in the same format.
pub struct StreamCamera {
    at: SocketAddr,
    socket: TcpStream,
    buffer: Vec<u8>,
    header: Option<FrameHeader>,
    frames: u64,
}

impl StreamCamera {
    /// Connects to the stream at `at`, waiting up to `timeout`.
    pub fn connect(at: SocketAddr, timeout: Duration) -> Result<StreamCamera, CameraError> {
        let io = |source| CameraError::Io { at, source };
        let socket = TcpStream::connect_timeout(&at, timeout).map_err(io)?;
        socket.set_nonblocking(true).map_err(io)?;
        Ok(StreamCamera {
            at,
            socket,
            buffer: Vec::new(),
            header: None,
            frames: 0,
        })
    }

    /// Frames read so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The next whole frame, if one has arrived.
    pub fn try_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        loop {
            if let Some(frame) = self.take()? {
                return Ok(Some(frame));
            }
            let mut chunk = [0u8; 64 * 1024];
            match self.socket.read(&mut chunk) {
                Ok(0) => return Err(CameraError::Ended { at: self.at }),
                Ok(n) => self.buffer.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(CameraError::Io {
                        at: self.at,
                        source,
                    });
                }
            }
        }
    }

    /// A frame out of the buffer, if a whole one is there.
    fn take(&mut self) -> Result<Option<Frame>, CameraError> {
        if self.header.is_none() && self.buffer.len() >= HEADER_LEN {
            let mut bytes = [0u8; HEADER_LEN];
            bytes.copy_from_slice(&self.buffer[..HEADER_LEN]);
            let header = FrameHeader::decode(&bytes).map_err(|why| CameraError::BadFrame {
                at: self.at,
                after: self.frames,
                why,
            })?;
            self.buffer.drain(..HEADER_LEN);
            self.header = Some(header);
        }
        let Some(header) = self.header else {
            return Ok(None);
        };
        let n = header.payload_len();
        if self.buffer.len() < n {
            return Ok(None);
        }
        let rest = self.buffer.split_off(n);
        let pixels = std::mem::replace(&mut self.buffer, rest);
        self.header = None;
        self.frames += 1;
        Ok(Some(Frame {
            sequence: header.sequence,
            width: u32::from(header.width),
            height: u32::from(header.height),
            format: header.format,
            pixels,
            device_stamp_us: header.device_stamp_us,
        }))
    }
}

impl Source<Frame> for StreamCamera {
    fn try_receive(&mut self) -> io::Result<Option<Frame>> {
        self.try_frame().map_err(io::Error::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::net::TcpListener;

    fn pair() -> (StreamCamera, TcpStream) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let at = listener.local_addr().unwrap();
        let camera = StreamCamera::connect(at, Duration::from_secs(2)).unwrap();
        let (server, _) = listener.accept().unwrap();
        (camera, server)
    }

    fn read_one(camera: &mut StreamCamera) -> Result<Frame, CameraError> {
        let until = std::time::Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(frame) = camera.try_frame()? {
                return Ok(frame);
            }
            assert!(std::time::Instant::now() < until, "no frame");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn frames_are_read_whole_however_the_bytes_arrive() {
        let (mut camera, mut server) = pair();
        let header = FrameHeader {
            format: PixelFormat::Grey8,
            width: 4,
            height: 3,
            sequence: 7,
            device_stamp_us: Some(123),
        };
        let mut bytes = header.encode().to_vec();
        bytes.extend(0..12u8);
        // Byte by byte, then two at once.
        for b in &bytes {
            server.write_all(&[*b]).unwrap();
        }
        let frame = read_one(&mut camera).unwrap();
        assert_eq!((frame.sequence, frame.width, frame.height), (7, 4, 3));
        assert_eq!(frame.pixels, (0..12u8).collect::<Vec<_>>());
        assert_eq!(frame.device_stamp_us, Some(123));
        let two: Vec<u8> = bytes.iter().chain(&bytes).copied().collect();
        server.write_all(&two).unwrap();
        assert_eq!(read_one(&mut camera).unwrap(), frame);
        assert_eq!(read_one(&mut camera).unwrap(), frame);
    }

    #[test]
    fn a_bad_header_or_a_closed_stream_is_an_error_that_says_so() {
        let (mut camera, mut server) = pair();
        server.write_all(&[0x42; HEADER_LEN]).unwrap();
        let e = read_one(&mut camera).unwrap_err().to_string();
        assert!(
            e.contains("frame 0 is not a camera frame: bad magic"),
            "{e}"
        );
        let (mut camera, server) = pair();
        drop(server);
        let e = read_one(&mut camera).unwrap_err().to_string();
        assert!(e.ends_with("the stream ended"), "{e}");
    }
}
