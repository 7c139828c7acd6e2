//! Every estimator side by side ([`Estimators`], in [`ESTIMATORS`] order), or one
//! chosen by its name ([`Model`]).

use crate::Isometry3;
use crate::kinematics::RobotGeometry;
use crate::protocol::{Command, LEGS, State};
use crate::time::Instant;

use super::*;

/// Every estimator of [`ESTIMATORS`], in that order, to be run side by side.
#[derive(Clone, Copy, Debug)]
pub struct Estimators {
    naive: Naive,
    rolling: Rolling,
    kinodynamic: Kinodynamic,
    kinodynamic_euler: Kinodynamic,
    fused: Fused,
}

impl Estimators {
    /// All of them starting at `start`, the fused filter with the sensor figures
    /// `fused`.
    pub fn new(geometry: RobotGeometry, start: Isometry3, fused: FusedParams) -> Self {
        Estimators {
            naive: Naive::new(geometry, start),
            rolling: Rolling::new(geometry, start),
            kinodynamic: Kinodynamic::new(geometry, start, Scheme::Midpoint),
            kinodynamic_euler: Kinodynamic::new(geometry, start, Scheme::Euler),
            fused: Fused::new(geometry, start, fused),
        }
    }

    /// Each of them, in [`ESTIMATORS`] order.
    pub fn each(&mut self) -> [&mut dyn Odometry; ESTIMATORS.len()] {
        [
            &mut self.naive,
            &mut self.rolling,
            &mut self.kinodynamic,
            &mut self.kinodynamic_euler,
            &mut self.fused,
        ]
    }

    /// Every one takes a state ([`feed`]).
    pub fn update(&mut self, state: &State, stance: [bool; LEGS], command: Option<&Command>) {
        for model in self.each() {
            feed(model, state, stance, command);
        }
    }

    /// The fused filter, for what only it keeps (biases, the attitude filter's drift).
    pub fn fused(&self) -> &Fused {
        &self.fused
    }

    /// Their pose estimates, in [`ESTIMATORS`] order.
    pub fn poses(&self) -> [Isometry3; ESTIMATORS.len()] {
        [
            self.naive.pose(),
            self.rolling.pose(),
            self.kinodynamic.pose(),
            self.kinodynamic_euler.pose(),
            self.fused.pose(),
        ]
    }
}

/// One estimator of [`ESTIMATORS`], chosen by its name.
#[derive(Clone, Copy, Debug)]
#[allow(clippy::large_enum_variant)] // one per run, never moved in a loop
pub enum Model {
    /// `naive`.
    Naive(Naive),
    /// `rolling`.
    Rolling(Rolling),
    /// `kinodynamic` and `kinodynamic_euler`.
    Kinodynamic(Kinodynamic),
    /// `fused`.
    Fused(Fused),
}

impl Model {
    /// The estimator called `name`, starting at `start` (the fused filter with the
    /// sensor figures `fused`); `None` for a name not in [`ESTIMATORS`].
    pub fn named(
        name: &str,
        geometry: RobotGeometry,
        start: Isometry3,
        fused: FusedParams,
    ) -> Option<Model> {
        Some(match name {
            "naive" => Model::Naive(Naive::new(geometry, start)),
            "rolling" => Model::Rolling(Rolling::new(geometry, start)),
            "kinodynamic" => {
                Model::Kinodynamic(Kinodynamic::new(geometry, start, Scheme::Midpoint))
            }
            "kinodynamic_euler" => {
                Model::Kinodynamic(Kinodynamic::new(geometry, start, Scheme::Euler))
            }
            "fused" => Model::Fused(Fused::new(geometry, start, fused)),
            _ => return None,
        })
    }

    fn inner(&mut self) -> &mut dyn Odometry {
        match self {
            Model::Naive(m) => m,
            Model::Rolling(m) => m,
            Model::Kinodynamic(m) => m,
            Model::Fused(m) => m,
        }
    }
}

impl Odometry for Model {
    fn update(&mut self, state: &State, stance: [bool; LEGS], now: Instant) {
        self.inner().update(state, stance, now);
    }
    fn command(&mut self, command: &Command) {
        self.inner().command(command);
    }
    fn pose(&self) -> Isometry3 {
        match self {
            Model::Naive(m) => m.pose(),
            Model::Rolling(m) => m.pose(),
            Model::Kinodynamic(m) => m.pose(),
            Model::Fused(m) => m.pose(),
        }
    }
    fn covariance(&self) -> Option<Covariance> {
        match self {
            Model::Naive(m) => m.covariance(),
            Model::Rolling(m) => m.covariance(),
            Model::Kinodynamic(m) => m.covariance(),
            Model::Fused(m) => m.covariance(),
        }
    }
}
