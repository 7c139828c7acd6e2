//! Operator messages over UDP: the onboard end that takes behaviour requests and
//! status queries, and the console end (`untether ctl`) that sends them.
//!
//! Every operator datagram is answered with a `Status`: accepted, or refused with
//! the reason (malformed, another protocol version, a kind that is not an operator
//! request, a parameter out of range, not now).

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use untether_core::protocol::{
    self, BodyPose, Error as WireError, MAX_FRAME, Message, Refusal, Status,
};

/// An operator datagram, read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// A valid operator message (a behaviour request or a status query).
    Message(Message),
    /// Refused before it reached the controller.
    Refused(Refusal),
}

/// A status reply as the console prints it: the outcome, the behaviour, the loop's
/// last second, the link, the battery, the robot's faults, and the pose.
pub fn describe_status(status: &Status) -> String {
    format!(
        "{:?}: behaviour {:?}, loop {} Hz, jitter {} µs, overruns {}, link loss {:.1} %, battery {:.2} V, faults {:#x}, {}",
        status.outcome,
        status.behaviour,
        status.loop_rate,
        status.jitter,
        status.overruns,
        100.0 * status.link_loss,
        status.battery_voltage,
        status.faults.0,
        status
            .pose
            .map_or("pose unknown".to_string(), |p| describe_pose(&p)),
    )
}

/// A pose as the console prints it: position and its standard deviations, yaw,
/// and the onboard time it holds for.
pub fn describe_pose(pose: &BodyPose) -> String {
    let [x, y, z] = pose.position;
    let [sx, sy, sz] = pose.position_sigma;
    let [w, qx, qy, qz] = pose.orientation.map(f64::from);
    let yaw = (2.0 * (w * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    format!(
        "pose x {x:.3} y {y:.3} z {z:.3} m (σ {sx:.3} {sy:.3} {sz:.3} m), yaw {:+.1}° at {:.3} s",
        yaw.to_degrees(),
        pose.time as f64 * 1e-6
    )
}

/// The onboard end.
pub struct OperatorServer {
    socket: UdpSocket,
}

impl OperatorServer {
    /// Listens on `addr`.
    pub fn bind(addr: SocketAddr) -> io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(OperatorServer { socket })
    }

    /// Where it listens.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The next operator datagram waiting, with its sender.
    pub fn poll(&mut self) -> io::Result<Option<(SocketAddr, Request)>> {
        let mut datagram = [0u8; MAX_FRAME + 64];
        loop {
            let (len, from) = match self.socket.recv_from(&mut datagram) {
                Ok(r) => r,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(e),
            };
            let request = match protocol::decode(&datagram[..len]) {
                Ok(
                    m @ (Message::Behaviour(_)
                    | Message::StatusQuery(_)
                    | Message::Estop(_)
                    | Message::Release(_)),
                ) => Request::Message(m),
                Ok(_) | Err(WireError::UnknownKind | WireError::Unauthenticated) => {
                    Request::Refused(Refusal::UnexpectedKind)
                }
                Err(WireError::UnsupportedVersion) => Request::Refused(Refusal::UnsupportedVersion),
                Err(_) => Request::Refused(Refusal::Malformed),
            };
            return Ok(Some((from, request)));
        }
    }

    /// Answers an operator.
    pub fn reply(&self, to: SocketAddr, status: &Status) -> io::Result<()> {
        let mut buffer = [0u8; MAX_FRAME];
        let frame = protocol::encode(&Message::Status(*status), &mut buffer)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?;
        match self.socket.send_to(frame, to) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(e),
        }
    }
}

/// Why the console got no answer.
#[derive(Debug, thiserror::Error)]
pub enum CtlError {
    /// A socket operation failed.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// Nothing answered in time.
    #[error("no answer from {to} within {timeout:?} (is `untether run` running there?)")]
    NoAnswer {
        /// Where the request went.
        to: SocketAddr,
        /// How long we waited.
        timeout: Duration,
    },
}

/// The console end: sends `message` to the onboard computer at `to` and waits for
/// its status reply, resending every 200 ms (UDP may lose either).
pub fn request(to: SocketAddr, message: &Message, timeout: Duration) -> Result<Status, CtlError> {
    let bind = if to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
    let socket = UdpSocket::bind(bind)?;
    let mut buffer = [0u8; MAX_FRAME];
    let frame = protocol::encode(message, &mut buffer)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?
        .to_vec();
    let wanted = match message {
        Message::Behaviour(b) => b.request_id,
        Message::StatusQuery(q) => q.request_id,
        _ => 0,
    };
    let started = Instant::now();
    while started.elapsed() < timeout {
        socket.send_to(&frame, to)?;
        let resend = Instant::now() + Duration::from_millis(200);
        while Instant::now() < resend {
            socket.set_read_timeout(Some(Duration::from_millis(50)))?;
            let mut reply = [0u8; MAX_FRAME];
            match socket.recv_from(&mut reply) {
                Ok((len, _)) => {
                    if let Ok(Message::Status(s)) = protocol::decode(&reply[..len])
                        && (s.request_id == wanted || s.request_id == 0)
                    {
                        return Ok(s);
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock
                            | io::ErrorKind::TimedOut
                            | io::ErrorKind::ConnectionRefused
                    ) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
    Err(CtlError::NoAnswer { to, timeout })
}
