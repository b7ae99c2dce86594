//! SIGINT and SIGTERM to the launcher (`pegsim run`, `pegsim chaos`) at any moment: starting,
//! playing, backing off before a restart, restarting, between drilled games.
//!
//! The signals are blocked in the launcher and read from a `signalfd`, so none is lost between
//! two looks and none is swallowed by iceoryx2: iceoryx2's own handler keeps one "last
//! signal" that any node wait consumes (the supervisor's node creation did, which is how a
//! Ctrl-C during a chaos drill went unnoticed). Blocking must happen before the process starts
//! a thread, so that every thread inherits the mask.
//!
//! A child inherits the mask of the thread that starts it, across `exec` (the standard library
//! does not reset it): started with SIGTERM blocked, pegsim's own processes and the user's
//! agents never saw the supervisor's SIGTERM, and every stop waited out the whole grace before
//! SIGKILL and then removed six dead nodes. [`spawn`] starts a child with the two signals
//! unblocked: they are unblocked in the starting thread for the moment of the spawn only. A
//! signal that comes in that moment is taken by iceoryx2's handler, which the supervisor's node
//! has installed by then, and reported by the supervisor's next node wait.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::OnceLock;

use nix::sys::signal::{SigSet, Signal};
use nix::sys::signalfd::{SfdFlags, SignalFd};

static FD: OnceLock<SignalFd> = OnceLock::new();
/// The first termination signal seen (0: none yet). Sticky: once asked to stop, always.
static SEEN: AtomicI32 = AtomicI32::new(0);

fn termination_signals() -> SigSet {
    let mut set = SigSet::empty();
    set.add(Signal::SIGINT);
    set.add(Signal::SIGTERM);
    set
}

/// Block SIGINT and SIGTERM in this thread (call it first thing in `main`, before any thread
/// starts) and open the descriptor [`requested`] reads them from.
pub fn block_termination_signals() -> Result<(), String> {
    let set = termination_signals();
    set.thread_block()
        .map_err(|e| format!("cannot block SIGINT/SIGTERM: {e}"))?;
    let fd = SignalFd::with_flags(&set, SfdFlags::SFD_NONBLOCK | SfdFlags::SFD_CLOEXEC)
        .map_err(|e| format!("cannot open a signalfd: {e}"))?;
    let _ = FD.set(fd);
    Ok(())
}

/// Start `cmd` with SIGINT and SIGTERM unblocked in the child (see the module's docs), when
/// [`block_termination_signals`] blocked them here; otherwise as `cmd.spawn()` does.
pub fn spawn(cmd: &mut std::process::Command) -> std::io::Result<std::process::Child> {
    if FD.get().is_none() {
        return cmd.spawn();
    }
    let set = termination_signals();
    let _ = set.thread_unblock();
    let child = cmd.spawn();
    if let Err(e) = set.thread_block() {
        tracing::error!(error = %e, "cannot block SIGINT/SIGTERM again after a spawn");
    }
    child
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
