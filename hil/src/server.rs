//! The HIL on the network: the robot link and the motion-capture stream over UDP.
//!
//! - **Robot link.** The HIL listens on its robot port. The onboard computer sends a
//!   `Hello`; the HIL answers with its own and, if the Hello's `protocol_version` is
//!   its own, from then on sends every 10 ms state to the address the Hello came
//!   from (of another version, the answer lets the peer name both versions, and
//!   nothing more follows). One peer commands the robot at a time: a Hello from
//!   another address is refused while the peer is heard from within [`PEER_TIMEOUT`].
//!   Commands are applied when they arrive (the low-level computer checks them, runs
//!   the watchdog and the PD loops); a command whose sequence number is not above the
//!   last one applied in the session is a duplicate or arrived out of order and is
//!   dropped, counted. An `Estop` is taken from anyone; its `Release` only from the
//!   peer. Datagrams that do not decode are dropped and counted by the reason
//!   docs/protocol.md names; nothing on the link panics the HIL.
//! - **Faults.** Every datagram in either direction passes a seeded
//!   [`FaultInjector`] (scenario `[link.to_robot]`, `[link.from_robot]`).
//! - **Camera.** With a `[camera]` in the scenario, the HIL serves its frames over
//!   TCP to one client (docs/camera.md): in lock-step each tick's before the
//!   tick's state; in real time each at its own hand-over time.
//! - **Motion capture.** The HIL listens on its mocap port; any datagram there (a
//!   Hello, say) subscribes its sender to the 120 Hz stream of `MocapFrame`s, up to
//!   [`MAX_SUBSCRIBERS`] of them; more are refused and counted.
//! - **Clocks.** In [`Pace::Realtime`] a tick is 10 ms of wall time. In
//!   [`Pace::Lockstep`] simulated time advances only as the onboard computer keeps up:
//!   after each state the HIL waits for the next command (or for
//!   [`LOCKSTEP_WAIT`] of wall time, when one was lost), and link delays count in
//!   simulated time, so a run is as fast as both sides allow and repeatable.

use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use untether_core::protocol::{self, Command, MAX_FRAME, Message, Refused, VERSION};

use crate::camera::Captured;
use crate::camera::stream::{FrameStream, LOCKSTEP_WRITE_TIMEOUT, StreamCounters, WRITE_TIMEOUT};
use crate::faults::{FaultCounters, FaultInjector};
use crate::record::Recorder;
use crate::scenario::Scenario;
use crate::sim::{Reception, Simulation, TICK_MICROS, Tick};

/// How simulated time advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pace {
    /// Simulated time waits for the onboard computer.
    Lockstep,
    /// Simulated time follows the wall clock.
    Realtime,
}

/// In lock-step, how long the HIL waits for a command before it advances anyway.
pub const LOCKSTEP_WAIT: Duration = Duration::from_millis(200);

/// How long the commanding peer may be silent before another may say Hello, µs of
/// the link clock.
pub const PEER_TIMEOUT: u64 = 1_000_000;

/// The most motion-capture subscribers served at once.
pub const MAX_SUBSCRIBERS: usize = 8;

/// What the link saw, counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Datagrams received on the robot port (after faults).
    pub received: u64,
    /// Dropped, by the reason docs/protocol.md names.
    pub refused: Refused,
    /// Dropped: a valid message the robot does not take (a status query, a command
    /// or release from a peer that does not command the robot).
    pub unexpected: u64,
    /// Hellos refused: of another protocol version, or from a second peer while the
    /// first is heard from.
    pub hellos_refused: u64,
    /// Motion-capture subscriptions refused (the list is full).
    pub subscribers_refused: u64,
    /// Dropped: a command with a sequence number not above the last applied.
    pub stale_commands: u64,
    /// Hellos answered.
    pub hellos: u64,
    /// Commands applied.
    pub commands_accepted: u64,
    /// Commands refused by the low-level computer (outside limits, bad gains).
    pub commands_rejected: u64,
    /// Emergency stops taken.
    pub estops: u64,
    /// Emergency stops released.
    pub releases: u64,
    /// States offered to the link.
    pub states_sent: u64,
    /// Motion-capture frames sent (per subscriber).
    pub mocap_sent: u64,
}

/// How to start the HIL.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The world.
    pub scenario: Scenario,
    /// The seed of every error model and fault.
    pub seed: u64,
    /// Lock-step or real time.
    pub pace: Pace,
    /// Where to listen for the onboard computer.
    pub robot_addr: SocketAddr,
    /// Where to listen for motion-capture subscribers.
    pub mocap_addr: SocketAddr,
    /// Where the camera's frames are served over TCP (scenarios with a camera).
    pub camera_addr: SocketAddr,
    /// Stop after this much simulated time, s.
    pub duration: Option<f64>,
}

/// What a finished run reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Simulated time, s.
    pub simulated: f64,
    /// Wall time, s.
    pub wall: f64,
    /// The link's counters.
    pub link: LinkCounters,
    /// Faults injected toward the robot.
    pub to_robot: FaultCounters,
    /// Faults injected from the robot.
    pub from_robot: FaultCounters,
}

/// The HIL serving one simulation over UDP.
pub struct Server {
    sim: Simulation,
    pace: Pace,
    duration: Option<f64>,
    robot: UdpSocket,
    mocap: UdpSocket,
    camera: Option<FrameStream>,
    peer: Option<SocketAddr>,
    /// When the peer was last heard from, µs of the link clock.
    peer_heard: u64,
    subscribers: Vec<SocketAddr>,
    to_robot: FaultInjector<SocketAddr>,
    from_robot: FaultInjector<SocketAddr>,
    counters: LinkCounters,
    last_sequence: Option<u32>,
    command_since_state: bool,
    /// Commands accepted since the recorders last saw them, with simulated time.
    applied: Vec<(u64, Command)>,
    /// Real time: camera frames waiting for their hand-over time.
    frames: VecDeque<Captured>,
    /// Real time: the least a state has gone out to the peer (link clock) after the
    /// simulated time it was sampled at, µs (negative: before it, the tick simulated
    /// ahead); `None` before the first.
    least_lag_us: Option<i64>,
}

fn micros(d: Duration) -> u64 {
    d.as_micros().min(u128::from(u64::MAX)) as u64
}

impl Server {
    /// Binds both sockets and builds the world.
    pub fn bind(config: &ServerConfig) -> io::Result<Server> {
        let robot = UdpSocket::bind(config.robot_addr)?;
        let mocap = UdpSocket::bind(config.mocap_addr)?;
        let camera = config
            .scenario
            .camera
            .is_some()
            .then(|| {
                let timeout = match config.pace {
                    Pace::Lockstep => LOCKSTEP_WRITE_TIMEOUT,
                    Pace::Realtime => WRITE_TIMEOUT,
                };
                FrameStream::bind(config.camera_addr, timeout)
            })
            .transpose()?;
        mocap.set_nonblocking(true)?;
        let faults = &config.scenario.link;
        let mut sim = Simulation::new(&config.scenario, config.seed);
        if config.pace == Pace::Realtime {
            // Each frame goes out at its own hand-over time, which may fall in the
            // tick after the one that handed it over.
            sim.hand_frames_ahead(TICK_MICROS);
        }
        Ok(Server {
            sim,
            pace: config.pace,
            duration: config.duration,
            robot,
            mocap,
            camera,
            peer: None,
            peer_heard: 0,
            subscribers: Vec::new(),
            to_robot: FaultInjector::new(&faults.to_robot, config.seed, "link.to_robot"),
            from_robot: FaultInjector::new(&faults.from_robot, config.seed, "link.from_robot"),
            counters: LinkCounters::default(),
            last_sequence: None,
            command_since_state: false,
            applied: Vec::new(),
            frames: VecDeque::new(),
            least_lag_us: None,
        })
    }

    /// The robot link's address.
    pub fn robot_addr(&self) -> io::Result<SocketAddr> {
        self.robot.local_addr()
    }

    /// The camera stream's address, if the scenario has a camera.
    pub fn camera_addr(&self) -> io::Result<Option<SocketAddr>> {
        self.camera
            .as_ref()
            .map(FrameStream::local_addr)
            .transpose()
    }

    /// The camera stream's counters, if the scenario has a camera.
    pub fn camera_counters(&self) -> Option<StreamCounters> {
        self.camera.as_ref().map(FrameStream::counters)
    }

    /// The motion-capture server's address.
    pub fn mocap_addr(&self) -> io::Result<SocketAddr> {
        self.mocap.local_addr()
    }

    /// The link's counters so far.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// Runs until `stop` is set or the configured duration is simulated, handing
    /// every accepted command and every tick to each of `recorders` (the MCAP
    /// recording, the CSV truth log), and finishing them at the end.
    pub fn run(
        &mut self,
        stop: &Arc<AtomicBool>,
        recorders: &mut [&mut dyn Recorder],
    ) -> io::Result<RunSummary> {
        let started = Instant::now();
        let mut ticks: u64 = 0;
        while !stop.load(Ordering::Relaxed) {
            if let Some(d) = self.duration
                && ticks as f64 * TICK_MICROS as f64 * 1e-6 >= d
            {
                break;
            }
            match self.pace {
                Pace::Realtime => {
                    let deadline = started + Duration::from_micros(ticks * TICK_MICROS);
                    self.serve_until(deadline, started, stop)?;
                }
                Pace::Lockstep => self.wait_lockstep(stop)?,
            }
            let tick = self.sim.tick();
            ticks += 1;
            self.publish(&tick, started)?;
            for r in recorders.iter_mut() {
                for (at, command) in &self.applied {
                    r.command(*at, command)?;
                }
                r.tick(&tick)?;
            }
            self.applied.clear();
        }
        for r in recorders.iter_mut() {
            r.finish()?;
        }
        Ok(RunSummary {
            simulated: ticks as f64 * TICK_MICROS as f64 * 1e-6,
            wall: started.elapsed().as_secs_f64(),
            link: self.counters,
            to_robot: self.to_robot.counters(),
            from_robot: self.from_robot.counters(),
        })
    }

    /// The link clock: wall time in real time, simulated time in lock-step, µs.
    fn link_now(&self, started: Instant) -> u64 {
        match self.pace {
            Pace::Realtime => micros(started.elapsed()),
            Pace::Lockstep => self.sim.time_us(),
        }
    }

    /// Real time: receives and delivers datagrams until `deadline`. Even when the
    /// HIL is behind (a deadline already past), what has arrived is taken first, so a
    /// stalled HIL catching up does not starve the robot of its commands.
    fn serve_until(
        &mut self,
        deadline: Instant,
        started: Instant,
        stop: &AtomicBool,
    ) -> io::Result<()> {
        self.drain(started)?;
        loop {
            self.deliver(started)?;
            self.send_due_frames(started)?;
            let now = Instant::now();
            if now >= deadline || stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            let mut wake = deadline;
            let frame_due = self.frames.front().map(|f| self.frame_due_us(f.deliver_us));
            for due in [
                self.to_robot.next_due(),
                self.from_robot.next_due(),
                frame_due,
            ]
            .into_iter()
            .flatten()
            {
                wake = wake.min(started + Duration::from_micros(due));
            }
            let wait = wake
                .saturating_duration_since(now)
                .max(Duration::from_micros(100));
            self.receive_for(wait, started)?;
        }
    }

    /// Lock-step: waits until a command has come since the last state, or the wait
    /// runs out; before the first Hello, waits for it.
    fn wait_lockstep(&mut self, stop: &AtomicBool) -> io::Result<()> {
        let started = Instant::now();
        loop {
            self.deliver(started)?;
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            if self.peer.is_some()
                && (self.command_since_state || started.elapsed() >= LOCKSTEP_WAIT)
            {
                self.command_since_state = false;
                return Ok(());
            }
            self.receive_for(Duration::from_millis(5), started)?;
        }
    }

    /// Reads datagrams for up to `wait`, passing each to the inbound fault injector.
    fn receive_for(&mut self, wait: Duration, started: Instant) -> io::Result<()> {
        if !wait.is_zero() {
            self.robot.set_read_timeout(Some(wait))?;
        }
        let mut buffer = [0u8; MAX_FRAME + 64];
        loop {
            match self.robot.recv_from(&mut buffer) {
                Ok((len, from)) => {
                    if self.pace == Pace::Lockstep
                        && matches!(protocol::decode(&buffer[..len]), Ok(Message::Command(_)))
                    {
                        // The onboard computer answered this state: the tick may go on
                        // (even if the fault injector loses the command).
                        self.command_since_state = true;
                    }
                    let now = self.link_now(started);
                    self.to_robot.send(now, &buffer[..len], from);
                    self.robot
                        .set_read_timeout(Some(Duration::from_micros(1)))?;
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) =>
                {
                    break;
                }
                // A previous send's ICMP "port unreachable" surfaces here: not ours.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                // A signal (Ctrl-C asking us to stop): the caller checks the flag.
                Err(e) if e.kind() == io::ErrorKind::Interrupted => break,
                Err(e) => return Err(e),
            }
        }
        self.accept_subscribers();
        Ok(())
    }

    /// Takes every datagram already waiting, without waiting for more.
    fn drain(&mut self, started: Instant) -> io::Result<()> {
        self.robot.set_nonblocking(true)?;
        let result = self.receive_for(Duration::ZERO, started);
        self.robot.set_nonblocking(false)?;
        result
    }

    fn accept_subscribers(&mut self) {
        let mut buffer = [0u8; 64];
        while let Ok((_, from)) = self.mocap.recv_from(&mut buffer) {
            if self.subscribers.contains(&from) {
                continue;
            }
            if self.subscribers.len() < MAX_SUBSCRIBERS {
                self.subscribers.push(from);
            } else {
                self.counters.subscribers_refused += 1;
            }
        }
    }

    /// Delivers what the fault injectors have due: commands to the robot, states out.
    fn deliver(&mut self, started: Instant) -> io::Result<()> {
        let now = self.link_now(started);
        for (from, datagram) in self.to_robot.due(now) {
            self.handle(from, &datagram, started)?;
        }
        let now = self.link_now(started);
        for (to, datagram) in self.from_robot.due(now) {
            send_ignoring_refusal(&self.robot, &datagram, to)?;
        }
        Ok(())
    }

    fn handle(&mut self, from: SocketAddr, datagram: &[u8], started: Instant) -> io::Result<()> {
        self.counters.received += 1;
        let message = match protocol::decode(datagram) {
            Ok(m) => m,
            Err(e) => {
                self.counters.refused.count(e);
                return Ok(());
            }
        };
        let now = self.link_now(started);
        let from_peer = self.peer == Some(from);
        if from_peer {
            self.peer_heard = now;
        }
        match &message {
            Message::Hello(h) => {
                let other_peer_active = !from_peer
                    && self.peer.is_some()
                    && now.saturating_sub(self.peer_heard) < PEER_TIMEOUT;
                if other_peer_active {
                    self.counters.hellos_refused += 1;
                    return Ok(());
                }
                if h.protocol_version != VERSION {
                    // Answered, so the peer can name both versions; nothing follows.
                    self.counters.hellos_refused += 1;
                    if let Reception::Answer(hello) = self.sim.receive(&message) {
                        self.answer(hello, from, started);
                    }
                    return Ok(());
                }
                self.peer = Some(from);
                self.peer_heard = now;
                self.last_sequence = None;
                self.counters.hellos += 1;
            }
            Message::Command(c) => {
                if !from_peer {
                    // Only the peer that said Hello commands the robot.
                    self.counters.unexpected += 1;
                    return Ok(());
                }
                if self.last_sequence.is_some_and(|last| c.sequence <= last) {
                    self.counters.stale_commands += 1;
                    return Ok(());
                }
                self.last_sequence = Some(c.sequence);
            }
            // Anyone may stop the robot; only the peer may release it.
            Message::Estop(_) => {}
            Message::Release(_) if from_peer => {}
            _ => {
                self.counters.unexpected += 1;
                return Ok(());
            }
        }
        let reception = self.sim.receive(&message);
        if let (Reception::Accepted, Message::Command(c)) = (reception, &message) {
            self.applied.push((self.sim.time_us(), *c));
        }
        match reception {
            Reception::Answer(hello) => self.answer(hello, from, started),
            Reception::Accepted => self.counters.commands_accepted += 1,
            Reception::Rejected(_) => self.counters.commands_rejected += 1,
            Reception::Stopped => self.counters.estops += 1,
            Reception::Released => self.counters.releases += 1,
            Reception::Ignored => self.counters.unexpected += 1,
        }
        Ok(())
    }

    fn answer(&mut self, hello: untether_core::protocol::Hello, to: SocketAddr, started: Instant) {
        let mut buffer = [0u8; MAX_FRAME];
        if let Ok(frame) = protocol::encode(&Message::Hello(hello), &mut buffer) {
            let now = self.link_now(started);
            self.from_robot.send(now, frame, to);
        }
    }

    /// Real time: the link clock (µs since the start) at which a frame handed over
    /// at simulated `deliver_us` goes out: on the states' own timeline as the
    /// onboard computer's clock map reads it, by the least-delayed state. A tick is
    /// simulated in a burst and its state sent at the burst's end, so the states run
    /// behind the wall by however long the bursts take, and the onboard computer
    /// takes the least of those lags (`untether_core::time::ClockMap`): the frames
    /// keep to that timeline, so that a camera's latency measured against the
    /// states is the one the scenario gives, however loaded the machine.
    fn frame_due_us(&self, deliver_us: u64) -> u64 {
        deliver_us.saturating_add_signed(self.least_lag_us.unwrap_or(0))
    }

    /// Real time: sends the waiting camera frames whose hand-over time has come.
    fn send_due_frames(&mut self, started: Instant) -> io::Result<()> {
        let now = self.link_now(started);
        while self
            .frames
            .front()
            .is_some_and(|f| self.frame_due_us(f.deliver_us) <= now)
        {
            if let (Some(frame), Some(stream)) = (self.frames.pop_front(), &mut self.camera) {
                stream.send(&frame, None)?;
            }
        }
        Ok(())
    }

    /// Sends the tick's state (through the faults) and its motion-capture frames.
    fn publish(&mut self, tick: &Tick, started: Instant) -> io::Result<()> {
        match self.pace {
            // The tick's camera frames first: a lock-step onboard computer reading
            // on the state finds them there, so a run repeats. Each carries the
            // onboard clock of its arrival (the robot's clock stands in for it);
            // a sync mark after them says the tick's frames are all written.
            Pace::Lockstep => {
                if let Some(stream) = &mut self.camera {
                    for frame in &tick.frames {
                        stream.send(frame, Some(self.sim.robot_clock_us(frame.deliver_us)))?;
                    }
                    stream.sync(tick.state.robot_time)?;
                }
            }
            // Each at its own time.
            Pace::Realtime => {
                self.frames.extend(tick.frames.iter().cloned());
                self.send_due_frames(started)?;
            }
        }
        // The tick's motion-capture frames before its state, as its camera frames:
        // an onboard computer that reads them on the state finds them all there, so
        // in lock-step each is read on the same tick every run.
        let mut buffer = [0u8; MAX_FRAME];
        for frame in &tick.mocap {
            if let Ok(bytes) = protocol::encode(&Message::Mocap(*frame), &mut buffer) {
                for &to in &self.subscribers {
                    send_ignoring_refusal(&self.mocap, bytes, to)?;
                    self.counters.mocap_sent += 1;
                }
            }
        }
        if let Some(peer) = self.peer
            && let Ok(frame) = protocol::encode(&Message::State(tick.state), &mut buffer)
        {
            let now = self.link_now(started);
            self.from_robot.send(now, frame, peer);
            self.counters.states_sent += 1;
            if self.pace == Pace::Realtime {
                let lag = now as i64 - tick.truth.time_us as i64;
                self.least_lag_us = Some(self.least_lag_us.map_or(lag, |l| l.min(lag)));
            }
        }
        self.deliver(started)?;
        Ok(())
    }
}

/// UDP has no connection: a peer that went away is not an error of ours.
fn send_ignoring_refusal(socket: &UdpSocket, datagram: &[u8], to: SocketAddr) -> io::Result<()> {
    match socket.send_to(datagram, to) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
        Err(e) => Err(e),
    }
}
