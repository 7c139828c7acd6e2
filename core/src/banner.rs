//! The start line `untether run` and `untether-hil` print on stdout: among other
//! things, each address they listen on, as `<what> listens on udp <address>` (or
//! `tcp`).
//! Scripts, the tests and `untether odometry eval --scenario` read the addresses
//! back from it with [`listens_on`] (a port 0 asks the system for a free one, so the
//! line is the only place to learn it).

/// `untether-hil`'s robot link.
pub const ROBOT_LINK: &str = "robot link";
/// `untether-hil`'s motion-capture stream.
pub const MOCAP: &str = "mocap";
/// `untether run`'s operator port.
pub const OPERATOR: &str = "operator";
/// `untether-hil`'s camera stream (TCP).
pub const CAMERA: &str = "camera";

/// The address `line` says `what` listens on (the text after
/// `<what> listens on udp ` or `… tcp `, up to a space or comma), if it says so.
pub fn listens_on<'a>(line: &'a str, what: &str) -> Option<&'a str> {
    let mut rest = line;
    while let Some(at) = rest.find(what) {
        let after = &rest[at + what.len()..];
        if let Some(address) = after
            .strip_prefix(" listens on udp ")
            .or_else(|| after.strip_prefix(" listens on tcp "))
        {
            let end = address.find([' ', ',']).unwrap_or(address.len());
            return (end > 0).then(|| &address[..end]);
        }
        rest = after;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_each_address_and_nothing_else() {
        let line = "untether-hil 0.1.0: scenario flat seed 1 lock-step: robot link listens on udp 127.0.0.1:7700 (states to the Hello's sender), mocap listens on udp 127.0.0.1:40111 (frames to subscribers), recording none";
        assert_eq!(listens_on(line, ROBOT_LINK), Some("127.0.0.1:7700"));
        assert_eq!(listens_on(line, MOCAP), Some("127.0.0.1:40111"));
        assert_eq!(listens_on(line, OPERATOR), None);
        let untether = "untether 0.1.0: robot 127.0.0.1:7700 (protocol 1), operator listens on udp 0.0.0.0:7702, mocap none";
        assert_eq!(listens_on(untether, OPERATOR), Some("0.0.0.0:7702"));
        assert_eq!(listens_on("mocap listens on udp ", MOCAP), None);
        let hil = "untether-hil 0.1.0: scenario camera seed 1 realtime: robot link listens on udp 127.0.0.1:7700 (…), camera listens on tcp 127.0.0.1:7702 (frames to one client)";
        assert_eq!(listens_on(hil, CAMERA), Some("127.0.0.1:7702"));
    }
}
