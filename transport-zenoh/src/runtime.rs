//! Zenoh's threads in a pegsim process: Zenoh's own layout, and a user's `ZENOH_RUNTIME`
//! checked before Zenoh reads it.
//!
//! Zenoh 1.10 runs its work on five tokio runtimes (`app`, `acc`, `tx`, `rx`, `net`; six
//! worker threads in all), configured only through the `ZENOH_RUNTIME` environment variable
//! (RON), read once, the first time a session needs a runtime — and read with `unwrap`: a value
//! it cannot parse panics the process at its first session. [`check`] reads it first, inside
//! `catch_unwind`, and turns that into an error naming the variable and what is wrong.
//!
//! pegsim keeps Zenoh's layout. Fewer threads are faster on a small machine — measured
//! A/B/A/B on 2026-12-23 (`pegsim bench game --transport zenoh`, seeds 1-3, 2 cores), every
//! runtime handed over to one `app` worker took the tick p50 from 488-537 µs to 378-453 µs
//! without frames (865-915 → 670-755 µs at 64 KiB, 3.76 → 3.02-3.39 ms at 1 MiB), context
//! switches a tick from 57 to 31 and CPU a tick from 924-1018 to 699-816 µs; `rx` and `acc`
//! alone handed over to `app`, 411-464 µs — but neither survives a lost host. Zenoh's TCP
//! link sets `SO_LINGER` to 10 s, and a link whose host is cut off is closed on a runtime
//! worker, which then blocks in `close(2)` for those 10 s: with one worker the whole session
//! stands still. A world and an agent on one host, a third process on another whose link went
//! down (`tests/netns.rs`, `a_lost_host_does_not_hold_up_the_others`): the world's longest
//! round trip was 20 ms to 1.0 s with Zenoh's layout (five runs), 10.0-10.2 s with `rx`/`acc`
//! on one `app` worker, and with everything on one worker the exchange stopped for more than
//! 20 s (five runs of six; two links to the lost host, 10 s each). `ZENOH_RUNTIME` stays the
//! user's choice, for a run that can afford it.

use std::sync::OnceLock;

use crate::error::ZenohError;

/// The environment variable Zenoh reads its runtimes' threads from.
pub const VARIABLE: &str = "ZENOH_RUNTIME";

/// Check that Zenoh can read the `ZENOH_RUNTIME` in force (nothing to check when it is not
/// set). Called before a process's first session ([`crate::ZenohArgs::open`]); once a
/// process, later calls return the first answer.
pub fn check() -> Result<(), ZenohError> {
    static ANSWER: OnceLock<Result<(), String>> = OnceLock::new();
    ANSWER
        .get_or_init(|| match std::env::var_os(VARIABLE) {
            None => Ok(()),
            Some(_) => check_zenoh_reads_it(),
        })
        .clone()
        .map_err(|reason| ZenohError::Runtime {
            value: std::env::var(VARIABLE).unwrap_or_default(),
            reason,
        })
}

/// Make Zenoh parse `ZENOH_RUNTIME` now, and catch the panic it answers a value it cannot read
/// with (its own message, without the default hook's report on stderr).
fn check_zenoh_reads_it() -> Result<(), String> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let parsed = std::panic::catch_unwind(|| {
        let _ = &*zenoh_runtime::ZRUNTIME_PARAM;
    });
    std::panic::set_hook(hook);
    parsed.map_err(|payload| {
        payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "Zenoh cannot read it".to_string())
    })
}
