//! Waiting: a process blocks on its one wake-up listener through a WaitSet, with a deadline,
//! a wait strategy, and a check that its parent (the launcher) is still alive; SIGINT/SIGTERM
//! end the wait.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use crate::{Svc, TransportError, WaitStrategy, EVENT_GAME_OVER};

/// How often a wait wakes up at the latest, to check its condition, the parent process and
/// signals. A poll that finds the condition true without a notification is counted
/// ([`WaitStats::advanced_by_poll`]): it is a lost wake-up unless a process really was missing.
/// After every poll timeout the listener is read, which clears a listener whose event state
/// says "notified" with nothing left in its socket (seen under load); before, such a listener
/// stayed that way and the whole run moved on this poll.
pub const POLL: Duration = Duration::from_millis(2);

/// The parent process as it was when this process started (recorded by
/// [`pegsim_process::init_tracing`], the first call of every binary's `main`): a launcher that
/// dies during our start-up is noticed too.
pub fn launcher_pid() -> u32 {
    *START_PARENT.get_or_init(std::os::unix::process::parent_id)
}

static START_PARENT: std::sync::OnceLock<u32> = std::sync::OnceLock::new();

/// How a wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// The condition holds.
    Ready,
    /// The deadline passed first.
    TimedOut,
    /// SIGINT or SIGTERM: the process should end.
    Terminated,
    /// The parent process (the launcher) died: the process should end.
    Orphaned,
}

/// What a process's waits did, counted over its life (the wake-up accounting of the game
/// benchmark, and the check that nothing advances on the poll).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct WaitStats {
    /// Calls of [`Waiter::wait_until`].
    pub waits: u64,
    /// Of those, how many found their condition without blocking at all.
    pub ready_at_once: u64,
    /// Times the process blocked in the WaitSet.
    pub blocked: u64,
    /// Blocks that ended with a notification for this process: real wake-ups.
    pub woken: u64,
    /// Wake-ups after which the condition still did not hold (a wake-up that was not needed).
    pub woken_in_vain: u64,
    /// Blocks that ended on the poll timeout ([`POLL`]) without a notification.
    pub polled: u64,
    /// Waits whose condition was found true after a poll timeout with no notification: the
    /// process moved on because it polled, not because it was woken — a lost wake-up, unless
    /// what it waited for was a restart or a deadline.
    pub advanced_by_poll: u64,
    /// Notifications found pending in the listener after a poll timeout: they had arrived but
    /// the WaitSet had not woken for them.
    pub pending_after_poll: u64,
}

/// Waits on one listener through a WaitSet; see [`with_waiter`].
pub struct Waiter<'a> {
    waitset: &'a WaitSet<Svc>,
    guard: WaitSetGuard<'a, 'a, Svc>,
    listener: &'a Listener<Svc>,
    strategy: WaitStrategy,
    parent: u32,
    game_over: bool,
    stats: WaitStats,
}

/// Run `f` with a [`Waiter`] on `listener`. The WaitSet lives for the whole call, so a
/// process's main loop runs inside it.
pub fn with_waiter<R>(
    listener: &Listener<Svc>,
    strategy: WaitStrategy,
    f: impl FnOnce(&mut Waiter<'_>) -> R,
) -> Result<R, TransportError> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| TransportError::service("waitset", e))?;
    let guard = waitset
        .attach_notification(listener)
        .map_err(|e| TransportError::service("waitset", e))?;
    let mut waiter = Waiter {
        waitset: &waitset,
        guard,
        listener,
        strategy,
        parent: launcher_pid(),
        game_over: false,
        stats: WaitStats::default(),
    };
    Ok(f(&mut waiter))
}

impl Waiter<'_> {
    /// Whether a game-over event has arrived.
    pub fn game_over(&self) -> bool {
        self.game_over
    }

    /// What the waits did so far.
    pub fn stats(&self) -> WaitStats {
        self.stats
    }

    /// Take every notification waiting in the listener; returns how many there were.
    fn drain_events(&mut self) -> usize {
        let mut over = false;
        let mut n = 0;
        let _ = self.listener.try_wait(|e| {
            n += 1;
            if e.id == EVENT_GAME_OVER {
                over = true;
            }
        });
        self.game_over |= over;
        n
    }

    /// Wait until `ready()` returns true, the deadline passes, a signal arrives or the parent
    /// dies. `ready` is called first, then after every wake-up; it should drain the process's
    /// subscribers and say whether what it waits for has come.
    pub fn wait_until(
        &mut self,
        deadline: Instant,
        ready: &mut dyn FnMut() -> Result<bool, TransportError>,
    ) -> Result<WaitOutcome, TransportError> {
        self.stats.waits += 1;
        // How the last block ended: with a notification, or on the poll timeout.
        let mut last_block: Option<bool> = None;
        loop {
            if ready()? {
                match last_block {
                    None => self.stats.ready_at_once += 1,
                    Some(false) => self.stats.advanced_by_poll += 1,
                    Some(true) => {}
                }
                return Ok(WaitOutcome::Ready);
            }
            if last_block == Some(true) {
                self.stats.woken_in_vain += 1;
            }
            if std::os::unix::process::parent_id() != self.parent {
                return Ok(WaitOutcome::Orphaned);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(WaitOutcome::TimedOut);
            }
            if let WaitStrategy::SpinThenBlock(spin) = self.strategy {
                let until = (now + spin).min(deadline);
                let mut hit = false;
                while Instant::now() < until {
                    if ready()? {
                        hit = true;
                        break;
                    }
                    std::hint::spin_loop();
                }
                if hit {
                    self.drain_events();
                    return Ok(WaitOutcome::Ready);
                }
            }
            let timeout = (deadline - Instant::now().min(deadline)).min(POLL);
            let listener = self.listener;
            let guard = &self.guard;
            let mut over = false;
            let mut notified = false;
            self.stats.blocked += 1;
            let result = self.waitset.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(guard) {
                        notified = true;
                        // Drain, or the WaitSet wakes again at once for the same events.
                        let _ = listener.try_wait(|e| {
                            if e.id == EVENT_GAME_OVER {
                                over = true;
                            }
                        });
                    }
                    CallbackProgression::Continue
                },
                timeout,
            );
            self.game_over |= over;
            if notified {
                self.stats.woken += 1;
            } else {
                self.stats.polled += 1;
                // A notification that came without waking the WaitSet is taken here, so that
                // it cannot hold the listener's state for the next one.
                if self.drain_events() > 0 {
                    self.stats.pending_after_poll += 1;
                }
            }
            last_block = Some(notified);
            match result {
                // An interrupted wait (EINTR: a debugger attaching, any signal) is not an end by
                // itself; SIGINT/SIGTERM are reported as a termination request on the next wait.
                Ok(iceoryx2::waitset::WaitSetRunResult::Interrupt) => {}
                Ok(iceoryx2::waitset::WaitSetRunResult::TerminationRequest) => {
                    return Ok(WaitOutcome::Terminated)
                }
                Ok(_) => {}
                Err(e) => return Err(TransportError::io("wait", "waitset", e)),
            }
        }
    }
}
