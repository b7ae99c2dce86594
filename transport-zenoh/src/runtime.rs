//! Zenoh's threads in a pegsim process: pegsim's layout (every Zenoh runtime on one worker
//! thread) unless the user's `ZENOH_RUNTIME` says otherwise, and that variable checked before
//! Zenoh reads it.
//!
//! Zenoh 1.10 runs its work on five tokio runtimes (`app`, `acc`, `tx`, `rx`, `net`; six
//! worker threads in all by default), configured only through the `ZENOH_RUNTIME` environment
//! variable (RON), read once, the first time a session needs a runtime — and read with
//! `unwrap`: a value it cannot parse panics the process at its first session. [`prepare`]
//! reads it first, inside `catch_unwind`, and turns that into an error naming the variable and
//! what is wrong.
//!
//! **pegsim's layout** ([`PEGSIM_LAYOUT`]): every runtime handed over to one `app` worker. A
//! pegsim process's Zenoh work is a few small messages a tick; six threads a process, six
//! processes on a small machine, cost a thread wake-up per message in each direction. Measured
//! A/B/A/B on 2026-12-23 (`pegsim bench game --transport zenoh`, seeds 1-3, 2 cores), the one
//! worker took the loopback tick p50 from 488-537 µs to 378-453 µs without frames (865-915 →
//! 670-755 µs at 64 KiB, 3.76 → 3.02-3.39 ms at 1 MiB), context switches a tick from 57 to 31
//! and CPU a tick from 924-1018 to 699-816 µs.
//!
//! It needs room in Zenoh's sending queues: a push into a full one waits for the link's
//! sending task, which runs on the same worker, so the session stands still until the push
//! gives up (5 s). Agents push from their callbacks, Zenoh's receiving task pushes its control
//! messages; pegsim's session defaults give every priority 16 batches, Zenoh's most
//! ([`crate::session::PEGSIM_DEFAULTS`]; with Zenoh's 2, 2-3 of 20 games stalled at the start).
//!
//! It depends on Zenoh's TCP links closing at once. Zenoh sets `SO_LINGER` on them, 10 s unless
//! the build says otherwise, and a link whose host is cut off is closed on a runtime worker,
//! which then blocks in `close(2)` for the linger time: with one worker the whole session stood
//! still for over 20 s when one host was lost. pegsim's build sets the linger to 0
//! (`.cargo/config.toml`, `TCP_LINGER_TIMEOUT`, which Zenoh reads at compile time): a closed
//! link is reset at once; a build without it keeps Zenoh's layout ([`LINKS_CLOSE_AT_ONCE`]).
//! `tests/netns.rs` `a_lost_host_does_not_hold_up_the_others` fails with this layout and a
//! 10 s linger (22 s, measured), and `tests/runtime.rs` checks the build's setting, the linger
//! of a live link and the layouts.

use std::sync::OnceLock;

use crate::error::ZenohError;

/// The environment variable Zenoh reads its runtimes' threads from.
pub const VARIABLE: &str = "ZENOH_RUNTIME";

/// Whether this build closes Zenoh's TCP links at once: Zenoh reads its linger from the
/// compile-time variable `TCP_LINGER_TIMEOUT`, and so does this crate, in the same build (this
/// repository's `.cargo/config.toml` sets it; another workspace that builds pegsim-zenoh may
/// not).
pub const LINKS_CLOSE_AT_ONCE: bool = match option_env!("TCP_LINGER_TIMEOUT") {
    // ("0", compared byte by byte: a constant cannot compare strings.)
    Some(v) => matches!(v.as_bytes(), [b'0']),
    None => false,
};

/// pegsim's layout, the value of [`VARIABLE`] a pegsim process sets when it is not set and
/// [`LINKS_CLOSE_AT_ONCE`] (else Zenoh's own stays): every runtime on one `app` worker.
/// `ZENOH_RUNTIME='()'` gives Zenoh's own layout back.
pub const PEGSIM_LAYOUT: &str = "(app: (worker_threads: 1), acc: (handover: app), \
                                 tx: (handover: app), rx: (handover: app), net: (handover: app))";

/// Set pegsim's layout when `ZENOH_RUNTIME` is not set (and this build's links close at once),
/// and check that Zenoh can read the one in force. Called before a process's first session
/// ([`crate::ZenohArgs::open`]), which in every pegsim process comes before it starts threads
/// of its own; once a process, later calls return the first answer. A child process started
/// afterwards inherits the variable.
pub fn prepare() -> Result<(), ZenohError> {
    static ANSWER: OnceLock<Result<(), String>> = OnceLock::new();
    ANSWER
        .get_or_init(|| {
            // With Zenoh's 10 s linger one worker would stall on a lost host: keep Zenoh's.
            if std::env::var_os(VARIABLE).is_none() && LINKS_CLOSE_AT_ONCE {
                std::env::set_var(VARIABLE, PEGSIM_LAYOUT);
            }
            check_zenoh_reads_it()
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
