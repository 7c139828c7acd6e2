//! The onboard computer's connections to the world, each behind a small trait.
//!
//! A [`Source`] is anything that hands the control loop messages as they arrive,
//! without waiting: the robot's states, motion-capture frames, and the sources to
//! come (camera frames, serial sensors). [`RobotLink`] is the robot's source that
//! also takes commands; [`UdpRobotLink`] speaks the core protocol over UDP, to the
//! HIL now and to a real robot's adapter later. It starts with the version handshake
//! (both sides compare the Hello payload's `protocol_version`) and refuses to go on,
//! naming both versions, when the robot speaks another. It notices a robot restart:
//! a Hello answered with another session (the link says Hello again when no state
//! has come for [`REHELLO`], or after [`RESTART_STALE`] states in a row older than
//! the newest, the way a restarted robot's sequence numbers look), after which the
//! robot's sequence numbers count afresh. Every datagram it drops is counted by the
//! reason docs/protocol.md names.
//! [`MocapLink`] subscribes to a motion-capture stream.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use untether_core::protocol::{
    self, Hello, MAX_FRAME, Message, MocapFrame, Peer, Refused, State, VERSION,
};

/// Something that hands over messages of type `T` as they arrive.
pub trait Source<T> {
    /// The next message received, without waiting; `None` if none is waiting.
    fn try_receive(&mut self) -> io::Result<Option<T>>;
}

/// What the control loop needs of a robot link: its states, and a way to command it.
pub trait RobotLink: Source<State> {
    /// Sends a message to the robot: a command, an estop, a release.
    fn send(&mut self, message: &Message) -> io::Result<()>;
    /// What the link has counted.
    fn counters(&self) -> LinkCounters;
    /// Whether the robot restarted since the last call (a new session): what it
    /// holds is no longer what was commanded.
    fn take_restart(&mut self) -> bool {
        false
    }
}

/// What the link saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// States received and taken.
    pub states: u64,
    /// States dropped as duplicates or out of order (sequence not above the newest).
    pub stale: u64,
    /// States missing: gaps in the sequence numbers.
    pub missing: u64,
    /// Datagrams that did not decode, by the reason docs/protocol.md names.
    pub refused: Refused,
    /// Valid messages that are not for the onboard computer (a command, say).
    pub unexpected: u64,
    /// Robot restarts noticed (a Hello with a new session).
    pub restarts: u64,
    /// Commands sent.
    pub commands: u64,
}

/// With no state for this long, the link says Hello again (a restarted robot
/// streams to nobody until it is greeted).
pub const REHELLO: Duration = Duration::from_millis(250);

/// This many states in a row below the newest sequence number make the link say
/// Hello again: a robot that restarted without being greeted counts from 0.
pub const RESTART_STALE: u32 = 10;

/// A session number drawn at random at start, so a peer notices a restart (the
/// process id repeats across boots; a seed repeats across runs).
pub fn random_session() -> u32 {
    use std::hash::{BuildHasher, RandomState};
    RandomState::new().hash_one(std::time::SystemTime::now()) as u32
}

/// Why the link could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A socket operation failed.
    #[error("robot link: {0}")]
    Io(#[from] io::Error),
    /// Nothing answered the Hello in time.
    #[error(
        "robot link: no answer from {robot} within {timeout:?} (is the robot or the HIL running?)"
    )]
    NoAnswer {
        /// Where the Hello went.
        robot: SocketAddr,
        /// How long we waited.
        timeout: Duration,
    },
    /// The robot speaks another protocol version (its Hello's `protocol_version`).
    #[error("robot link: {robot} speaks protocol version {theirs}, this untether speaks {ours}")]
    VersionMismatch {
        /// The robot.
        robot: SocketAddr,
        /// Our version.
        ours: u8,
        /// Theirs.
        theirs: u8,
    },
}

/// The robot link over UDP.
pub struct UdpRobotLink {
    socket: UdpSocket,
    robot: SocketAddr,
    hello: Vec<u8>,
    /// The robot's session, from its Hello.
    session: u32,
    newest: Option<u32>,
    /// States in a row older than the newest.
    stale_run: u32,
    last_state: Instant,
    last_hello: Instant,
    restarted: bool,
    counters: LinkCounters,
    pending: Vec<State>,
}

impl UdpRobotLink {
    /// Opens the link: sends Hello (again every 100 ms) until the robot answers or
    /// `timeout` passes.
    pub fn connect(robot: SocketAddr, timeout: Duration, session: u32) -> Result<Self, LinkError> {
        let bind: SocketAddr = if robot.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        }
        .parse()
        .map_err(|_| io::Error::other("bad bind address"))?;
        let socket = UdpSocket::bind(bind)?;
        socket.connect(robot)?;
        let hello = Message::Hello(Hello {
            protocol_version: VERSION,
            peer: Peer::Onboard,
            session,
        });
        let mut buffer = [0u8; MAX_FRAME];
        let frame = protocol::encode(&hello, &mut buffer)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?
            .to_vec();
        let started = Instant::now();
        let mut link = UdpRobotLink {
            socket,
            robot,
            hello: frame.clone(),
            session: 0,
            newest: None,
            stale_run: 0,
            last_state: started,
            last_hello: started,
            restarted: false,
            counters: LinkCounters::default(),
            pending: Vec::new(),
        };
        while started.elapsed() < timeout {
            // The robot may not be up yet: a refusal is a reason to try again.
            match link.socket.send(&frame) {
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(e.into()),
            }
            let answer_by = Instant::now() + Duration::from_millis(100);
            while Instant::now() < answer_by {
                link.socket
                    .set_read_timeout(Some(Duration::from_millis(20)))?;
                let mut datagram = [0u8; MAX_FRAME];
                let len = match link.socket.recv(&mut datagram) {
                    Ok(len) => len,
                    Err(e)
                        if matches!(
                            e.kind(),
                            io::ErrorKind::WouldBlock
                                | io::ErrorKind::TimedOut
                                | io::ErrorKind::ConnectionRefused
                        ) =>
                    {
                        continue;
                    }
                    Err(e) => return Err(e.into()),
                };
                match protocol::decode(&datagram[..len]) {
                    Ok(Message::Hello(h)) if h.protocol_version == VERSION => {
                        link.socket.set_nonblocking(true)?;
                        link.session = h.session;
                        link.last_state = Instant::now();
                        return Ok(link);
                    }
                    Ok(Message::Hello(h)) => {
                        return Err(LinkError::VersionMismatch {
                            robot,
                            ours: VERSION,
                            theirs: h.protocol_version,
                        });
                    }
                    // A state from before our Hello was answered: keep it.
                    Ok(Message::State(s)) => link.take(s),
                    Ok(_) => link.counters.unexpected += 1,
                    Err(e) => link.counters.refused.count(e),
                }
            }
        }
        Err(LinkError::NoAnswer { robot, timeout })
    }

    fn take(&mut self, state: State) {
        match self.newest {
            Some(n) if state.sequence <= n => {
                self.counters.stale += 1;
                self.stale_run += 1;
            }
            _ => {
                if let Some(n) = self.newest {
                    self.counters.missing += u64::from(state.sequence - n - 1);
                }
                self.newest = Some(state.sequence);
                self.stale_run = 0;
                self.last_state = Instant::now();
                self.counters.states += 1;
                self.pending.push(state);
            }
        }
    }

    /// The robot's Hello, after the handshake: another session is a restart.
    fn greeted(&mut self, hello: Hello) -> io::Result<()> {
        if hello.protocol_version != VERSION {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                LinkError::VersionMismatch {
                    robot: self.robot,
                    ours: VERSION,
                    theirs: hello.protocol_version,
                },
            ));
        }
        if hello.session != self.session {
            tracing::warn!(
                "robot link: the robot restarted (session {:#010x} → {:#010x}); its states count afresh",
                self.session,
                hello.session
            );
            self.session = hello.session;
            self.newest = None;
            self.stale_run = 0;
            self.restarted = true;
            self.counters.restarts += 1;
        }
        Ok(())
    }

    /// Says Hello again if the robot has gone quiet, or streams only old sequence
    /// numbers.
    fn greet_if_quiet(&mut self) -> io::Result<()> {
        let quiet = self.last_state.elapsed() >= REHELLO || self.stale_run >= RESTART_STALE;
        if quiet && self.last_hello.elapsed() >= REHELLO {
            self.last_hello = Instant::now();
            self.stale_run = 0;
            match self.socket.send(&self.hello) {
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// The robot's address.
    pub fn robot(&self) -> SocketAddr {
        self.robot
    }
}

impl RobotLink for UdpRobotLink {
    fn counters(&self) -> LinkCounters {
        self.counters
    }

    fn take_restart(&mut self) -> bool {
        std::mem::take(&mut self.restarted)
    }

    fn send(&mut self, message: &Message) -> io::Result<()> {
        let mut buffer = [0u8; MAX_FRAME];
        let frame = protocol::encode(message, &mut buffer)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?;
        match self.socket.send(frame) {
            Ok(_) => {
                if matches!(message, Message::Command(_)) {
                    self.counters.commands += 1;
                }
                Ok(())
            }
            // The robot went away for a moment; the loop goes on and its watchdog acts.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(e),
        }
    }
}

impl Source<State> for UdpRobotLink {
    fn try_receive(&mut self) -> io::Result<Option<State>> {
        let mut datagram = [0u8; MAX_FRAME];
        loop {
            if !self.pending.is_empty() {
                return Ok(Some(self.pending.remove(0)));
            }
            let len = match self.socket.recv(&mut datagram) {
                Ok(len) => len,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::ConnectionRefused
                    ) =>
                {
                    self.greet_if_quiet()?;
                    return Ok(None);
                }
                Err(e) => return Err(e),
            };
            match protocol::decode(&datagram[..len]) {
                Ok(Message::State(s)) => self.take(s),
                Ok(Message::Hello(h)) => self.greeted(h)?,
                Ok(_) => self.counters.unexpected += 1,
                Err(e) => {
                    if self.counters.refused.get(e) == 0 {
                        tracing::warn!(
                            "robot link: dropped a datagram: {e} (each is counted, by reason)"
                        );
                    }
                    self.counters.refused.count(e);
                }
            }
        }
    }
}

/// A motion-capture subscription over UDP: any datagram to the capture server's
/// port subscribes its sender (the HIL's rule), so the subscriber sends a `Hello`
/// at start, and again each second while no frame arrives (a lost datagram, or a
/// server that started later).
pub struct MocapLink {
    socket: UdpSocket,
    hello: Vec<u8>,
    last_heard: Option<Instant>,
    last_asked: Instant,
    frames: u64,
    refused: Refused,
    unexpected: u64,
}

/// How long the subscriber waits for frames before it asks again.
const RESUBSCRIBE: Duration = Duration::from_secs(1);

impl MocapLink {
    /// Subscribes to the capture server at `server`.
    pub fn subscribe(server: SocketAddr, session: u32) -> io::Result<Self> {
        let bind: SocketAddr = if server.is_ipv4() {
            SocketAddr::from(([0, 0, 0, 0], 0))
        } else {
            SocketAddr::from(([0u16; 8], 0))
        };
        let socket = UdpSocket::bind(bind)?;
        socket.connect(server)?;
        socket.set_nonblocking(true)?;
        let mut buffer = [0u8; MAX_FRAME];
        let hello = protocol::encode(
            &Message::Hello(Hello {
                protocol_version: VERSION,
                peer: Peer::Onboard,
                session,
            }),
            &mut buffer,
        )
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?
        .to_vec();
        let mut link = MocapLink {
            socket,
            hello,
            last_heard: None,
            last_asked: Instant::now(),
            frames: 0,
            refused: Refused::default(),
            unexpected: 0,
        };
        link.ask()?;
        Ok(link)
    }

    fn ask(&mut self) -> io::Result<()> {
        self.last_asked = Instant::now();
        match self.socket.send(&self.hello) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(e),
        }
    }

    /// Frames received; datagrams refused, by reason; valid messages that are not
    /// frames.
    pub fn counters(&self) -> (u64, Refused, u64) {
        (self.frames, self.refused, self.unexpected)
    }
}

impl Source<MocapFrame> for MocapLink {
    fn try_receive(&mut self) -> io::Result<Option<MocapFrame>> {
        let mut datagram = [0u8; MAX_FRAME];
        loop {
            let len = match self.socket.recv(&mut datagram) {
                Ok(len) => len,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::ConnectionRefused
                    ) =>
                {
                    let quiet = self.last_heard.is_none_or(|t| t.elapsed() > RESUBSCRIBE);
                    if quiet && self.last_asked.elapsed() > RESUBSCRIBE {
                        self.ask()?;
                    }
                    return Ok(None);
                }
                Err(e) => return Err(e),
            };
            match protocol::decode(&datagram[..len]) {
                Ok(Message::Mocap(frame)) => {
                    self.last_heard = Some(Instant::now());
                    self.frames += 1;
                    return Ok(Some(frame));
                }
                Ok(_) => self.unexpected += 1,
                Err(e) => self.refused.count(e),
            }
        }
    }
}

#[cfg(test)]
mod tests;
