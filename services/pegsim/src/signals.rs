//! SIGINT and SIGTERM to the launcher (`pegsim run`, `pegsim chaos`) at any moment: starting,
//! playing, backing off before a restart, restarting, between drilled games.
//!
//! The signals are blocked in the launcher and read from a `signalfd`, so none is lost between
//! two looks and none is swallowed by iceoryx2: iceoryx2's own handler keeps one "last
//! signal" that any node wait consumes (the supervisor's node creation did, which is how a
//! Ctrl-C during a chaos drill went unnoticed). Blocking must happen before the process starts
//! a thread, so that every thread inherits the mask; children do not inherit it (the standard
//! library resets the signal mask of every process it spawns).

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::OnceLock;

use nix::sys::signal::{SigSet, Signal};
use nix::sys::signalfd::{SfdFlags, SignalFd};

static FD: OnceLock<SignalFd> = OnceLock::new();
/// The first termination signal seen (0: none yet). Sticky: once asked to stop, always.
static SEEN: AtomicI32 = AtomicI32::new(0);

/// Block SIGINT and SIGTERM in this thread (call it first thing in `main`, before any thread
/// starts) and open the descriptor [`requested`] reads them from.
pub fn block_termination_signals() -> Result<(), String> {
    let mut set = SigSet::empty();
    set.add(Signal::SIGINT);
    set.add(Signal::SIGTERM);
    set.thread_block()
        .map_err(|e| format!("cannot block SIGINT/SIGTERM: {e}"))?;
    let fd = SignalFd::with_flags(&set, SfdFlags::SFD_NONBLOCK | SfdFlags::SFD_CLOEXEC)
        .map_err(|e| format!("cannot open a signalfd: {e}"))?;
    let _ = FD.set(fd);
    Ok(())
}

/// The termination signal (2 for SIGINT, 15 for SIGTERM) if one has arrived; never blocks.
/// `None` also when [`block_termination_signals`] was not called (a library user keeps the
/// default handling).
pub fn requested() -> Option<i32> {
    if let Some(fd) = FD.get() {
        while let Ok(Some(info)) = fd.read_signal() {
            let _ =
                SEEN.compare_exchange(0, info.ssi_signo as i32, Ordering::SeqCst, Ordering::SeqCst);
        }
    }
    match SEEN.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// Record a termination seen another way (iceoryx2's handler, when signals are not blocked).
pub fn note(signal: i32) {
    let _ = SEEN.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
}

/// Sleep for `total`, waking every few milliseconds to look for a termination signal; returns
/// it if one came (the rest of the wait is skipped).
pub fn sleep_unless_stopped(total: std::time::Duration) -> Option<i32> {
    let until = std::time::Instant::now() + total;
    loop {
        if let Some(s) = requested() {
            return Some(s);
        }
        let now = std::time::Instant::now();
        if now >= until {
            return None;
        }
        std::thread::sleep((until - now).min(std::time::Duration::from_millis(5)));
    }
}

/// The conventional exit code of a process ended by `signal`: 128 + its number.
pub fn exit_code(signal: i32) -> u8 {
    (128 + signal.clamp(0, 127)) as u8
}
