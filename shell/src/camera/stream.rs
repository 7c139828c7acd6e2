//! The camera stream over TCP (docs/camera.md) as a [`FrameSource`]: the HIL's
//! camera, or an adapter serving a real one in the same format. A lock-step HIL puts
//! a clock mark before each frame, the onboard clock at its arrival, and a sync mark
//! after each tick's frames; otherwise a frame is stamped when its last byte is
//! read.

use std::io::{self, Read};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use untether_core::camera::{
    ClockMark, FrameHeader, HEADER_LEN, MARK_LEN, MARK_MAGIC, SYNC_MAGIC, SyncMark,
};

use super::{CameraError, Frame, FrameSource};

/// A camera stream over TCP (docs/camera.md): the HIL's camera, or an adapter
/// that serves a real camera in the same format.
pub struct StreamCamera {
    at: SocketAddr,
    socket: TcpStream,
    buffer: Vec<u8>,
    header: Option<FrameHeader>,
    mark: Option<ClockMark>,
    /// The newest sync mark's onboard clock, and whether `try_frame` has yet to
    /// return at it.
    synced: Option<u64>,
    fresh_sync: bool,
    frames: u64,
}

impl StreamCamera {
    /// Connects to the stream at `at`, waiting up to `timeout`.
    pub fn connect(at: SocketAddr, timeout: Duration) -> Result<StreamCamera, CameraError> {
        let io = |error| CameraError::Io {
            source_name: format!("tcp:{at}"),
            error,
        };
        let socket = TcpStream::connect_timeout(&at, timeout).map_err(io)?;
        socket.set_nonblocking(true).map_err(io)?;
        Ok(StreamCamera {
            at,
            socket,
            buffer: Vec::new(),
            header: None,
            mark: None,
            synced: None,
            fresh_sync: false,
            frames: 0,
        })
    }

    /// Frames read so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn name(&self) -> String {
        format!("tcp:{}", self.at)
    }

    /// The next whole frame, if one has arrived, stamped `onboard_us` unless the
    /// stream marked its arrival; `None` also at a sync mark.
    pub fn try_frame(&mut self, onboard_us: u64) -> Result<Option<Frame>, CameraError> {
        loop {
            if let Some(frame) = self.take(onboard_us)? {
                return Ok(Some(frame));
            }
            if std::mem::take(&mut self.fresh_sync) {
                return Ok(None);
            }
            let mut chunk = [0u8; 64 * 1024];
            match self.socket.read(&mut chunk) {
                Ok(0) => {
                    return Err(CameraError::Ended {
                        source_name: self.name(),
                    });
                }
                Ok(n) => self.buffer.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(error) => {
                    return Err(CameraError::Io {
                        source_name: self.name(),
                        error,
                    });
                }
            }
        }
    }

    /// A frame out of the buffer, if a whole one is there.
    fn take(&mut self, onboard_us: u64) -> Result<Option<Frame>, CameraError> {
        let bad = |this: &Self, why| CameraError::BadFrame {
            source_name: this.name(),
            after: this.frames,
            why,
        };
        if self.header.is_none() && self.buffer.len() >= 4 && self.buffer[..4] == SYNC_MAGIC {
            if self.buffer.len() < MARK_LEN {
                return Ok(None);
            }
            let mut bytes = [0u8; MARK_LEN];
            bytes.copy_from_slice(&self.buffer[..MARK_LEN]);
            let sync = SyncMark::decode(&bytes).map_err(|why| bad(self, why))?;
            self.buffer.drain(..MARK_LEN);
            self.synced = Some(sync.onboard_us);
            self.fresh_sync = true;
            return Ok(None);
        }
        if self.header.is_none() && self.buffer.len() >= 4 && self.buffer[..4] == MARK_MAGIC {
            if self.buffer.len() < MARK_LEN {
                return Ok(None);
            }
            let mut bytes = [0u8; MARK_LEN];
            bytes.copy_from_slice(&self.buffer[..MARK_LEN]);
            self.mark = Some(ClockMark::decode(&bytes).map_err(|why| bad(self, why))?);
            self.buffer.drain(..MARK_LEN);
        }
        if self.header.is_none() && self.buffer.len() >= HEADER_LEN {
            let mut bytes = [0u8; HEADER_LEN];
            bytes.copy_from_slice(&self.buffer[..HEADER_LEN]);
            let header = FrameHeader::decode(&bytes).map_err(|why| bad(self, why))?;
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
            arrival_us: self.mark.take().map_or(onboard_us, |m| m.onboard_us),
            device_stamp_us: header.device_stamp_us,
            file: None,
        }))
    }
}

impl FrameSource for StreamCamera {
    fn next_frame(
        &mut self,
        onboard_us: &dyn Fn() -> u64,
        wait: Duration,
    ) -> Result<Option<Frame>, CameraError> {
        let until = Instant::now() + wait;
        let synced = self.synced;
        loop {
            if let Some(frame) = self.try_frame(onboard_us())? {
                return Ok(Some(frame));
            }
            if self.synced != synced || Instant::now() >= until {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    fn describe(&self) -> String {
        self.name()
    }

    fn synced(&self) -> Option<u64> {
        self.synced
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::net::TcpListener;
    use untether_core::camera::PixelFormat;

    fn pair() -> (StreamCamera, TcpStream) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let at = listener.local_addr().unwrap();
        let camera = StreamCamera::connect(at, Duration::from_secs(2)).unwrap();
        let (server, _) = listener.accept().unwrap();
        (camera, server)
    }

    fn read_one(camera: &mut StreamCamera) -> Result<Frame, CameraError> {
        camera
            .next_frame(&|| 42, Duration::from_secs(5))
            .map(|f| f.expect("a frame within 5 s"))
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
        assert_eq!(frame.arrival_us, 42, "stamped when read, without a mark");
        let two: Vec<u8> = bytes.iter().chain(&bytes).copied().collect();
        server.write_all(&two).unwrap();
        assert_eq!(read_one(&mut camera).unwrap(), frame);
        assert_eq!(read_one(&mut camera).unwrap(), frame);
        // A clock mark stamps the frame after it, and only that one.
        let mark = ClockMark { onboard_us: 9_000 }.encode();
        let marked: Vec<u8> = mark.iter().chain(&bytes).chain(&bytes).copied().collect();
        for b in &marked {
            server.write_all(&[*b]).unwrap();
        }
        assert_eq!(read_one(&mut camera).unwrap().arrival_us, 9_000);
        assert_eq!(read_one(&mut camera).unwrap().arrival_us, 42);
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
