//! A pose on the ground, and the same with its yaw's sine and cosine worked
//! out once for the many points the search puts in a state's frame.

/// A pose on the ground: where a crawl cycle's frame (the body frame before the
/// crawl's body shift) is as the cycle begins, world x, y and yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose2 {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// rad.
    pub yaw: f64,
}

impl Pose2 {
    /// The world's origin, facing +x.
    pub const ORIGIN: Pose2 = Pose2 {
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };

    /// `p` in this pose's frame, in the world.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        self.frame().apply(p)
    }

    /// This pose moved by `motion` (`[x, y, yaw]` in its own frame).
    pub fn then(&self, motion: [f64; 3]) -> Pose2 {
        self.frame().then(motion)
    }

    /// `p` (world) in this pose's frame.
    pub fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Its frame with the yaw's sine and cosine worked out once.
    pub(super) fn frame(&self) -> Frame {
        let (s, c) = self.yaw.sin_cos();
        Frame { pose: *self, s, c }
    }

    pub(super) fn distance(&self, to: [f64; 2]) -> f64 {
        (self.x - to[0]).hypot(self.y - to[1])
    }
}

/// A pose with its yaw's sine and cosine, for the many points the search puts
/// in each state's frame.
#[derive(Clone, Copy, Debug)]
pub(super) struct Frame {
    pose: Pose2,
    s: f64,
    c: f64,
}

impl Frame {
    /// As [`Pose2::apply`].
    pub(super) fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let Frame { pose, s, c } = self;
        [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]]
    }

    /// As [`Pose2::then`].
    pub(super) fn then(&self, motion: [f64; 3]) -> Pose2 {
        let [x, y] = self.apply([motion[0], motion[1]]);
        Pose2 {
            x,
            y,
            yaw: self.pose.yaw + motion[2],
        }
    }
}
