//! Scalar functions through `libm`, for the chosen [`Real`].
//!
//! The core calls these instead of `f64::sin` and friends: those are `std`, and on a
//! desktop they would come from the system's libm, which need not agree to the last
//! bit with the board's or a microcontroller's. One implementation on every target
//! keeps the self-test numbers and replays comparable.

use crate::Real;

macro_rules! unary {
    ($($name:ident => $f64:ident, $f32:ident;)*) => {$(
        #[doc = concat!("`", stringify!($f64), "` of the chosen scalar.")]
        #[inline]
        pub fn $name(x: Real) -> Real {
            #[cfg(not(feature = "f32"))]
            { libm::$f64(x) }
            #[cfg(feature = "f32")]
            { libm::$f32(x) }
        }
    )*};
}

unary! {
    sin => sin, sinf;
    cos => cos, cosf;
    acos => acos, acosf;
    sqrt => sqrt, sqrtf;
}

/// `atan2(y, x)` of the chosen scalar.
#[inline]
pub fn atan2(y: Real, x: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    {
        libm::atan2(y, x)
    }
    #[cfg(feature = "f32")]
    {
        libm::atan2f(y, x)
    }
}

/// The non-negative remainder of `x / m` (for `m > 0`): `x` wrapped into [0, m).
pub fn rem_euclid(x: Real, m: Real) -> Real {
    #[cfg(not(feature = "f32"))]
    let r = libm::fmod(x, m);
    #[cfg(feature = "f32")]
    let r = libm::fmodf(x, m);
    if r < 0.0 { r + m } else { r }
}

/// π in the chosen scalar.
#[cfg(not(feature = "f32"))]
pub const PI: Real = core::f64::consts::PI;
/// π in the chosen scalar.
#[cfg(feature = "f32")]
pub const PI: Real = core::f32::consts::PI;

/// `x` wrapped into (-π, π].
pub fn wrap_angle(x: Real) -> Real {
    let two_pi = 2.0 * PI;
    #[cfg(not(feature = "f32"))]
    let mut y = libm::fmod(x, two_pi);
    #[cfg(feature = "f32")]
    let mut y = libm::fmodf(x, two_pi);
    if y > PI {
        y -= two_pi;
    } else if y <= -PI {
        y += two_pi;
    }
    y
}
