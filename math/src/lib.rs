//! pegsim-math: the one source of transcendental functions for everything that feeds the game.
//!
//! `f64::sin` and friends call the C library of the machine the game runs on, and C libraries
//! differ in the last bits (glibc, musl, Apple's libm, MSVC, and versions of each). One bit in a
//! heading changes a trajectory hash, and then the "same seed, same game" promise holds on one
//! machine only. Every function here is the `libm` crate's pure-Rust port of musl's libm: the
//! same instructions, hence the same bits, on every platform and in every process of a run
//! (a pursuer on another host included).
//!
//! Only the operations IEEE 754 rounds exactly (`+ - * /`, `sqrt`, `abs`, `min`/`max`, `floor`,
//! …) may be used from `std` in game code. The workspace's `clippy.toml` disallows the std
//! transcendentals, so a new `x.sin()` fails `cargo clippy -D warnings`; code that never feeds
//! the game (plots, statistics, benchmarks) may allow them locally.
//!
//! ```
//! let (s, c) = pegsim_math::sin_cos(0.5);
//! assert_eq!(s, pegsim_math::sin(0.5));
//! assert_eq!(c, pegsim_math::cos(0.5));
//! assert_eq!(pegsim_math::atan2(1.0, 1.0), std::f64::consts::FRAC_PI_4);
//! ```

#![warn(missing_docs)]
#![forbid(unsafe_code)]

/// Sine of `x` (radians).
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

/// Cosine of `x` (radians).
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// Sine and cosine of `x` at once; the same bits as [`sin`] and [`cos`] called apart.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// Tangent of `x` (radians).
#[inline]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}

/// Arc tangent of `x`, in [-π/2, π/2].
#[inline]
pub fn atan(x: f64) -> f64 {
    libm::atan(x)
}

/// The angle of the point (`x`, `y`), in [-π, π]; note the argument order (`y` first, as in C).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// Arc sine of `x`, in [-π/2, π/2].
#[inline]
pub fn asin(x: f64) -> f64 {
    libm::asin(x)
}

/// Arc cosine of `x`, in [0, π].
#[inline]
pub fn acos(x: f64) -> f64 {
    libm::acos(x)
}

/// e to the power `x`.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// Natural logarithm of `x`.
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// `x` to the power `y`.
#[inline]
pub fn pow(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}

/// √(x² + y²) without undue overflow.
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

/// The remainder of `x / y` with the sign of `x` (C's `fmod`; exact). Rust's `%` on `f64` calls
/// the C library's `fmod`; game code calls this one instead so that nothing of the C library's
/// math is linked into a game binary.
#[inline]
pub fn rem(x: f64, y: f64) -> f64 {
    libm::fmod(x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit patterns of a few results, taken from this implementation: if a `libm` update ever
    /// changed one, every trajectory hash would change with it, and this says why.
    #[test]
    fn results_are_the_pinned_bits() {
        let cases: [(f64, u64); 6] = [
            (sin(1.0), 0x3FEA_ED54_8F09_0CEE),
            (cos(1.0), 0x3FE1_4A28_0FB5_068C),
            (atan2(1.0, 2.0), 0x3FDD_AC67_0561_BB4F),
            (tan(0.3), 0x3FD3_CC2A_44E2_9998),
            (atan(0.7), 0x3FE3_8B11_2D7B_D4AD),
            (rem(7.5, 2.0), 0x3FF8_0000_0000_0000),
        ];
        for (i, (value, bits)) in cases.into_iter().enumerate() {
            assert_eq!(value.to_bits(), bits, "case {i}: {value:e}");
        }
    }

    #[test]
    fn sin_cos_equals_sin_and_cos() {
        for i in -1000..1000 {
            let x = i as f64 * 0.0137;
            assert_eq!(sin_cos(x), (sin(x), cos(x)), "x = {x}");
        }
    }
}
