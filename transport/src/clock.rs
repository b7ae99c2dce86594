//! The clocks of the benchmark stamps carried in pegsim's messages.
//!
//! `CLOCK_MONOTONIC` is one clock for every process of a machine, so a stamp written by the
//! world and read by an agent (or the reverse) measures a real interval. The stamps never
//! enter the game: the world's step reads none of them, so the trajectory hash is the same with
//! or without them.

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
