//! The camera's frames to the onboard computer over TCP (docs/camera.md): one
//! client at a time; each frame a header (`untether_core::camera`) and its pixels,
//! written in the order the camera hands them over (in lock-step, each after a
//! clock mark of its arrival). A client that stops reading for
//! [`WRITE_TIMEOUT`] is dropped (a camera does not wait either; in lock-step the
//! simulation waits for it up to [`LOCKSTEP_WRITE_TIMEOUT`], as it waits for the
//! onboard computer's commands); a second client is refused while one is connected.

use std::io::{self, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::Duration;

use untether_core::camera::{ClockMark, FrameHeader, PixelFormat, SyncMark};

use super::Captured;

/// The longest a frame's write may block before the client is dropped.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// The same in lock-step, where a slow reader slows the simulation down.
pub const LOCKSTEP_WRITE_TIMEOUT: Duration = Duration::from_secs(60);

/// What the stream did, counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamCounters {
    /// Frames written to a client.
    pub sent: u64,
    /// Frames handed over while no client was connected.
    pub unseen: u64,
    /// Connections refused while another client was connected.
    pub refused: u64,
    /// Clients dropped (they went away, or stopped reading).
    pub dropped: u64,
}

/// The camera's TCP server.
pub struct FrameStream {
    listener: TcpListener,
    write_timeout: Duration,
    client: Option<TcpStream>,
    counters: StreamCounters,
}

impl FrameStream {
    /// Listens on `addr`; a client whose reading holds a write up for
    /// `write_timeout` is dropped.
    pub fn bind(addr: SocketAddr, write_timeout: Duration) -> io::Result<FrameStream> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(FrameStream {
            listener,
            write_timeout,
            client: None,
            counters: StreamCounters::default(),
        })
    }

    /// Where it listens.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// What it counted.
    pub fn counters(&self) -> StreamCounters {
        self.counters
    }

    /// Takes a waiting connection, if there is one (refused if a client is
    /// connected).
    pub fn accept(&mut self) -> io::Result<()> {
        loop {
            match self.listener.accept() {
                Ok((socket, _)) if self.client.is_none() => {
                    socket.set_nodelay(true)?;
                    socket.set_write_timeout(Some(self.write_timeout))?;
                    self.client = Some(socket);
                }
                // Closed at once: one reader of the camera at a time.
                Ok(_) => self.counters.refused += 1,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }

    /// Writes `frame` to the client, if one is connected, after a clock mark of
    /// its `arrival` on the onboard clock if given (lock-step).
    pub fn send(&mut self, frame: &Captured, arrival: Option<u64>) -> io::Result<()> {
        self.accept()?;
        let Some(client) = &mut self.client else {
            self.counters.unseen += 1;
            return Ok(());
        };
        let image = &frame.image;
        let header = FrameHeader {
            format: PixelFormat::Rgb8,
            // The scenario's check keeps both sides within 4096.
            width: image.width as u16,
            height: image.height as u16,
            sequence: frame.sequence,
            device_stamp_us: frame.device_stamp_us,
        };
        let mark = arrival.map(|onboard_us| ClockMark { onboard_us }.encode());
        let written = client
            .write_all(mark.as_ref().map_or(&[][..], |m| &m[..]))
            .and_then(|()| client.write_all(&header.encode()))
            .and_then(|()| client.write_all(&image.rgb));
        match written {
            Ok(()) => self.counters.sent += 1,
            Err(_) => {
                self.client = None;
                self.counters.dropped += 1;
            }
        }
        Ok(())
    }

    /// Lock-step: tells the client, if one is connected, that every frame handed
    /// over up to `onboard_us` (the tick's state's robot clock) is written.
    pub fn sync(&mut self, onboard_us: u64) -> io::Result<()> {
        self.accept()?;
        if let Some(client) = &mut self.client
            && client.write_all(&SyncMark { onboard_us }.encode()).is_err()
        {
            // Gone: the next frame finds no client and counts itself unseen.
            self.client = None;
        }
        Ok(())
    }
}
