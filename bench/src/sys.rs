//! Clocks, CPU time and CPU pinning.

use nix::sched::{sched_getaffinity, sched_setaffinity, CpuSet};
use nix::time::{clock_gettime, ClockId};
use nix::unistd::Pid;

/// `CLOCK_MONOTONIC` in nanoseconds: one clock for every process of the machine, so a
/// timestamp written by one process can be compared with the clock read by another.
#[inline]
pub fn now_ns() -> u64 {
    clock_ns(ClockId::CLOCK_MONOTONIC)
}

fn clock_ns(clock: ClockId) -> u64 {
    match clock_gettime(clock) {
        Ok(t) => (t.tv_sec() as u64) * 1_000_000_000 + t.tv_nsec() as u64,
        Err(_) => 0,
    }
}

// CPU time comes from the CPU-time clocks (the scheduler's exact runtime, in ns), not from
// getrusage: getrusage splits runtime into user and system time by sampling at timer ticks
// and keeps each part monotonic, so over a window of a few milliseconds its sum can stand
// still (measured here: 0 µs for 1.8 ms of busy polling).

/// CPU time (ns, user + system) of the calling thread: `CLOCK_THREAD_CPUTIME_ID`.
pub fn thread_cpu_ns() -> u64 {
    clock_ns(ClockId::CLOCK_THREAD_CPUTIME_ID)
}

/// CPU time (ns, user + system) of the whole process: `CLOCK_PROCESS_CPUTIME_ID`.
pub fn process_cpu_ns() -> u64 {
    clock_ns(ClockId::CLOCK_PROCESS_CPUTIME_ID)
}

/// Pin the calling thread to `cpu`.
pub fn pin_to(cpu: usize) -> Result<(), String> {
    let mut set = CpuSet::new();
    set.set(cpu)
        .map_err(|e| format!("CPU {cpu} is out of range: {e}"))?;
    sched_setaffinity(Pid::from_raw(0), &set).map_err(|e| format!("pin to CPU {cpu}: {e}"))
}

/// Restores the calling thread's CPU affinity when dropped.
pub(crate) struct AffinityGuard(Option<CpuSet>);

impl AffinityGuard {
    /// Pin the calling thread to `cpu` until the guard is dropped.
    pub(crate) fn pin(cpu: usize) -> Result<AffinityGuard, String> {
        let before = sched_getaffinity(Pid::from_raw(0)).map_err(|e| format!("affinity: {e}"))?;
        pin_to(cpu)?;
        Ok(AffinityGuard(Some(before)))
    }

    /// A guard that restores nothing.
    pub(crate) fn none() -> AffinityGuard {
        AffinityGuard(None)
    }
}

impl Drop for AffinityGuard {
    fn drop(&mut self) {
        if let Some(set) = self.0.take() {
            let _ = sched_setaffinity(Pid::from_raw(0), &set);
        }
    }
}

/// Number of CPUs the calling thread may run on.
pub fn available_cpus() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_advances() {
        let a = now_ns();
        let b = now_ns();
        assert!(a > 0 && b >= a);
    }

    #[test]
    fn cpu_time_grows_with_work() {
        let a = thread_cpu_ns();
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        std::hint::black_box(x);
        assert!(thread_cpu_ns() > a);
        assert!(process_cpu_ns() > 0);
    }
}
