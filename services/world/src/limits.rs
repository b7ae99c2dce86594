//! The ranges the world's numeric flags accept, shared by `pegsim-world` and the launcher
//! (`pegsim run`, `pegsim chaos`), which checks them before any process starts. Each check
//! returns the message a user sees (exit code 2).

use std::time::Duration;

/// Slowest `--speed` (game seconds per wall second): a tick of 10 ms lasts 10 s.
pub const MIN_SPEED: f64 = 1e-3;
/// Fastest `--speed`: beyond this pacing is no pacing (ticks take longer to compute).
pub const MAX_SPEED: f64 = 1e4;
/// Longest per-tick deadline, ms (an hour: longer is a hang, not a deadline).
pub const MAX_DEADLINE_MS: u64 = 3_600_000;
/// Longest startup wait, ms (an hour).
pub const MAX_STARTUP_MS: u64 = 3_600_000;

/// `--speed` with `--realtime`: finite, within [`MIN_SPEED`, `MAX_SPEED`] (a speed near 0
/// made the pacing overflow `Duration`; 1e-300 panicked).
pub fn check_speed(speed: f64) -> Result<f64, String> {
    if speed.is_finite() && (MIN_SPEED..=MAX_SPEED).contains(&speed) {
        Ok(speed)
    } else {
        Err(format!(
            "--speed must be a number from {MIN_SPEED} to {MAX_SPEED} (game seconds per wall \
             second), got {speed}"
        ))
    }
}

/// A duration flag in milliseconds within `min..=max`.
pub fn check_ms(flag: &str, ms: u64, min: u64, max: u64) -> Result<Duration, String> {
    if (min..=max).contains(&ms) {
        Ok(Duration::from_millis(ms))
    } else {
        Err(format!("{flag} must be from {min} to {max} ms, got {ms}"))
    }
}

/// `--deadline-ms`: at least 1 ms (0 would miss every tick), at most [`MAX_DEADLINE_MS`].
pub fn check_deadline_ms(ms: u64) -> Result<Duration, String> {
    check_ms("--deadline-ms", ms, 1, MAX_DEADLINE_MS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_outside_the_range_are_refused_with_the_flag_named() {
        for bad in [0.0, -1.0, 1e-300, 1e-4, 2e4, f64::NAN, f64::INFINITY] {
            let e = check_speed(bad).expect_err("out of range");
            assert!(e.contains("--speed"), "{e}");
        }
        for good in [MIN_SPEED, 0.5, 1.0, 100.0, MAX_SPEED] {
            assert_eq!(check_speed(good), Ok(good));
        }
    }

    #[test]
    fn deadlines_outside_the_range_are_refused() {
        assert!(check_deadline_ms(0).is_err());
        assert!(check_deadline_ms(MAX_DEADLINE_MS + 1).is_err());
        assert!(check_deadline_ms(u64::MAX).is_err());
        assert_eq!(check_deadline_ms(5), Ok(Duration::from_millis(5)));
    }
}
