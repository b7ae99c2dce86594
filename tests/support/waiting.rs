//! Waiting for a condition with a deadline (never for a fixed time).

use std::time::{Duration, Instant};

use crate::*;

/// Wait for `check` to return `Ok`, for at most `deadline`, and return its value.
///
/// This waits on a *condition* with a deadline, never for a fixed time: it returns as soon as
/// the condition holds. It is for conditions that have no event to block on (e.g. "the
/// service now lists 6 nodes"); it re-checks every [`POLL_INTERVAL`]. `check` returns
/// `Err(what it sees now)`, which the failure message shows.
///
/// # Panics
/// At the deadline: "timed out after … waiting for `<what>`; last seen: …".
#[track_caller]
pub fn poll_until<T>(
    deadline: Duration,
    what: &str,
    check: impl FnMut() -> Result<T, String>,
) -> T {
    match try_poll_until(deadline, check) {
        Ok(v) => v,
        Err(last) => panic!("timed out after {deadline:?} waiting for {what}; last seen: {last}"),
    }
}

/// [`poll_until`] without the panic: `Err(last thing seen)` at the deadline. `check` runs at
/// least once.
pub fn try_poll_until<T>(
    deadline: Duration,
    mut check: impl FnMut() -> Result<T, String>,
) -> Result<T, String> {
    let end = Instant::now() + deadline;
    loop {
        let last = match check() {
            Ok(v) => return Ok(v),
            Err(seen) => seen,
        };
        let now = Instant::now();
        if now >= end {
            return Err(last);
        }
        std::thread::sleep(POLL_INTERVAL.min(end - now));
    }
}
