//! The clocks of the benchmark stamps carried in pegsim's messages.
//!
//! `CLOCK_MONOTONIC` is one clock for every process of a machine, so a stamp written by the
//! world and read by an agent (or the reverse) measures a real interval. The stamps never
//! enter the game: the world's step reads none of them, so the trajectory hash is the same with
//! or without them. The protocol's machines take `now` as these nanoseconds too;
//! [`instant_at`] and [`nanos`] turn them into what a transport's waits take and back.

use std::time::{Duration, Instant};

use nix::time::{clock_gettime, ClockId};

fn clock_ns(clock: ClockId) -> u64 {
    clock_gettime(clock).map_or(0, |t| {
        (t.tv_sec() as u64)
            .wrapping_mul(1_000_000_000)
            .wrapping_add(t.tv_nsec() as u64)
    })
}

/// `CLOCK_MONOTONIC` in nanoseconds.
#[inline]
pub fn now_ns() -> u64 {
    clock_ns(ClockId::CLOCK_MONOTONIC)
}

/// CPU time (user + system, ns) of the whole calling process, from
/// `CLOCK_PROCESS_CPUTIME_ID`: the scheduler's exact runtime (getrusage samples at timer ticks
/// and can stand still over a few milliseconds).
pub fn process_cpu_ns() -> u64 {
    clock_ns(ClockId::CLOCK_PROCESS_CPUTIME_ID)
}

/// The instant at which the clock reads `at` ns ([`now_ns`]): the protocol's times are clock
/// readings, a transport's waits take instants.
pub fn instant_at(at: u64) -> Instant {
    let now = now_ns();
    let ahead = Duration::from_nanos(at.saturating_sub(now));
    Instant::now()
        .checked_add(ahead)
        .unwrap_or_else(|| Instant::now() + Duration::from_secs(86_400))
}

/// A [`Duration`] in the protocol's nanoseconds.
pub fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clocks_advance() {
        let a = now_ns();
        let c = process_cpu_ns();
        let mut x = 0u64;
        for i in 0..5_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        std::hint::black_box(x);
        assert!(now_ns() > a && a > 0);
        assert!(process_cpu_ns() > c);
    }
}
