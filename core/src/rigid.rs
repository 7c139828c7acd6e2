//! Best-fit rigid transforms between matched point sets (thesis 4.1; Kabsch/Horn).
//!
//! The naive odometry model treats stance feet as ball joints: the body pose is the
//! rigid transform that best maps the feet's body-frame positions (from kinematics)
//! onto their recorded world positions. The RMS residual of that fit says how far
//! the feet disagree with a rigid motion, which later detects a slipping foot.
//!
//! The fit works on borrowed slices and needs no storage: any number of matched
//! pairs from three up (three or four stance feet on the robot).

use crate::{Isometry3, Matrix3, Real, Rotation3, UnitQuaternion, Vector3};

/// The transform that best maps `from` points onto `to` points, and how well.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidFit {
    /// `to ≈ transform · from`, least squares.
    pub transform: Isometry3,
    /// √(mean of |transform · from_i − to_i|²), metres.
    pub rms_residual: Real,
}

/// Why a rigid fit could not be made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FitError {
    /// Fewer than three matched pairs.
    TooFewPoints,
    /// `from` and `to` have different lengths.
    LengthMismatch,
    /// A coordinate is NaN or infinite.
    NonFinite,
    /// The points are (nearly) collinear or coincident, so the rotation about their
    /// line is undetermined.
    Degenerate,
    /// The singular value decomposition did not converge.
    NoConvergence,
}

/// Relative size of the second singular value below which the points count as collinear.
#[cfg(not(feature = "f32"))]
const DEGENERATE_RATIO: Real = 1e-9;
#[cfg(feature = "f32")]
const DEGENERATE_RATIO: Real = 1e-5;

/// The least-squares rigid transform with `to_i ≈ R · from_i + t` (Kabsch, with the
/// reflection case folded back into a proper rotation).
pub fn fit_rigid(from: &[Vector3], to: &[Vector3]) -> Result<RigidFit, FitError> {
    if from.len() != to.len() {
        return Err(FitError::LengthMismatch);
    }
    if from.len() < 3 {
        return Err(FitError::TooFewPoints);
    }
    if !from
        .iter()
        .chain(to)
        .all(|p| p.iter().all(|v| v.is_finite()))
    {
        return Err(FitError::NonFinite);
    }
    let n = from.len() as Real;
    let from_mean = from.iter().sum::<Vector3>() / n;
    let to_mean = to.iter().sum::<Vector3>() / n;
    let covariance: Matrix3 = from
        .iter()
        .zip(to)
        .map(|(p, q)| (p - from_mean) * (q - to_mean).transpose())
        .sum();
    let svd = covariance
        .try_svd(true, true, Real::EPSILON, 200)
        .ok_or(FitError::NoConvergence)?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(FitError::NoConvergence);
    };
    // nalgebra does not promise an order of the singular values.
    let sigma = svd.singular_values;
    let by_size = |a: &usize, b: &usize| sigma[*a].total_cmp(&sigma[*b]);
    let (largest, smallest) = match ((0..3).max_by(by_size), (0..3).min_by(by_size)) {
        (Some(l), Some(s)) => (l, s),
        _ => return Err(FitError::NoConvergence),
    };
    let middle = 3 - largest - smallest;
    // Inputs are finite, so the singular values are too.
    if largest == smallest || sigma[middle] <= DEGENERATE_RATIO * sigma[largest] {
        return Err(FitError::Degenerate);
    }
    let v = v_t.transpose();
    // A reflection fits better than any rotation: flip the least certain direction.
    let mut d = Matrix3::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        d[(smallest, smallest)] = -1.0;
    }
    let rotation = Rotation3::from_matrix_unchecked(v * d * u.transpose());
    let translation = to_mean - rotation * from_mean;
    let transform = Isometry3::from_parts(
        translation.into(),
        UnitQuaternion::from_rotation_matrix(&rotation),
    );
    let squared: Real = from
        .iter()
        .zip(to)
        .map(|(p, q)| {
            (transform * nalgebra::Point3::from(*p) - nalgebra::Point3::from(*q)).norm_squared()
        })
        .sum();
    Ok(RigidFit {
        transform,
        rms_residual: crate::math::sqrt(squared / n),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator for test noise.
    struct XorShift(u64);
    impl XorShift {
        fn uniform(&mut self) -> Real {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as Real / (1u64 << 53) as Real * 2.0 - 1.0
        }
        fn vector(&mut self, scale: Real) -> Vector3 {
            Vector3::new(self.uniform(), self.uniform(), self.uniform()) * scale
        }
    }

    fn stance_feet() -> [Vector3; 4] {
        [
            Vector3::new(0.11, 0.08, -0.16),
            Vector3::new(0.10, -0.07, -0.15),
            Vector3::new(-0.09, 0.09, -0.17),
            Vector3::new(-0.12, -0.08, -0.16),
        ]
    }

    fn known_transform() -> Isometry3 {
        Isometry3::new(Vector3::new(1.2, -0.4, 0.16), Vector3::new(0.05, -0.1, 2.3))
    }

    fn apply(t: &Isometry3, p: &Vector3) -> Vector3 {
        (t * nalgebra::Point3::from(*p)).coords
    }

    #[test]
    fn recovers_an_exact_transform_from_three_and_four_feet() {
        let truth = known_transform();
        let from = stance_feet();
        let to = from.map(|p| apply(&truth, &p));
        for n in [3, 4] {
            let fit = fit_rigid(&from[..n], &to[..n]).unwrap();
            assert!(fit.rms_residual < 1e-6, "{}", fit.rms_residual);
            let error = fit.transform.inverse() * truth;
            assert!(error.translation.vector.norm() < 1e-6);
            assert!(error.rotation.angle() < 1e-5);
        }
    }

    #[test]
    fn noisy_points_give_a_close_transform_and_a_residual_that_grows_with_noise() {
        let truth = known_transform();
        let from = stance_feet();
        let mut rng = XorShift(0x5eed);
        let mut last_residual = 0.0;
        for noise in [0.0005, 0.002, 0.008] {
            let mut residual_sum = 0.0;
            for _ in 0..50 {
                let to = from.map(|p| apply(&truth, &p) + rng.vector(noise));
                let fit = fit_rigid(&from, &to).unwrap();
                let error = fit.transform.inverse() * truth;
                assert!(error.translation.vector.norm() < 3.0 * noise, "{noise}");
                residual_sum += fit.rms_residual;
            }
            let residual = residual_sum / 50.0;
            assert!(
                residual > 0.2 * noise && residual < 2.0 * noise,
                "{noise}: {residual}"
            );
            assert!(residual > 2.0 * last_residual);
            last_residual = residual;
        }
    }

    #[test]
    fn a_mirrored_set_still_gives_a_proper_rotation() {
        // Not planar: a planar set's mirror image is also a rotation of it.
        let from = [
            Vector3::zeros(),
            Vector3::x(),
            Vector3::y(),
            Vector3::z() * 0.5,
        ];
        let to = from.map(|p| Vector3::new(p.x, -p.y, p.z));
        let fit = fit_rigid(&from, &to).unwrap();
        let r = fit.transform.rotation.to_rotation_matrix();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-6);
        assert!(fit.rms_residual > 0.05, "{}", fit.rms_residual);
    }

    #[test]
    fn bad_input_is_an_error() {
        let p = stance_feet();
        assert_eq!(fit_rigid(&p[..2], &p[..2]), Err(FitError::TooFewPoints));
        assert_eq!(fit_rigid(&p[..3], &p[..4]), Err(FitError::LengthMismatch));
        let line = [Vector3::x(), Vector3::x() * 2.0, Vector3::x() * 3.0];
        assert_eq!(fit_rigid(&line, &line), Err(FitError::Degenerate));
        let mut nan = p;
        nan[1].y = Real::NAN;
        assert_eq!(fit_rigid(&nan, &p), Err(FitError::NonFinite));
    }
}
