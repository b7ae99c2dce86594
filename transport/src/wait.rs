//! Waiting: a process blocks on its one wake-up — its iceoryx2 listener through a WaitSet, or
//! its doorbell ([`crate::doorbell`]) — with a deadline, a wait strategy, and a check that its
//! parent (the launcher) is still alive; SIGINT/SIGTERM end the wait.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use iceoryx2_bb_posix::signal::SignalHandler;

use crate::doorbell::Bell;
use crate::{Svc, TransportError, WaitStrategy, EVENT_GAME_OVER};

/// How often a wait wakes up at the latest, to check the parent process (SIGINT/SIGTERM
/// interrupt the wait themselves). A poll timeout looks neither at the data nor into the
/// listener (until [`RESCUE`]), so the game never moves on the poll.
pub const POLL: Duration = Duration::from_millis(2);

/// How long a wait goes without any notification before it looks at its data anyway: the
/// rescue from a notification that never comes (a restarted peer's first notifications can be
/// lost, iceoryx2#1811) which would otherwise hold a `pause` game for good. Far above a tick,
/// far below the deadline; a wait that a rescue look ends is counted
/// ([`WaitStats::rescued`], and in [`WaitStats::advanced_by_poll`]), so it is never hidden.
pub const RESCUE: Duration = Duration::from_millis(100);

/// The parent process as it was when this process started (recorded by
/// [`pegsim_process::init_tracing`], the first call of every binary's `main`): a launcher that
/// dies during our start-up is noticed too.
pub fn launcher_pid() -> u32 {
    *START_PARENT.get_or_init(std::os::unix::process::parent_id)
}

static START_PARENT: std::sync::OnceLock<u32> = std::sync::OnceLock::new();

/// Take every notification waiting in `listener` (setting `game_over` if one is
/// [`EVENT_GAME_OVER`]); returns how many activations there were.
///
/// It drains until a drain finds nothing, and that is what keeps wake-ups from being lost.
/// iceoryx2 0.10's event (`UnixDatagramShmCountingBitSet`) keeps a shared flag beside the
/// socket that wakes the listener: a notifier that finds the flag "notified" sends nothing on
/// the socket, trusting the listener to look. One drain resets the flag, then empties the
/// socket, then takes the event bits. A notifier that runs wholly inside that window (flag
/// idle → it sends → its datagram is emptied with the others → it sets the flag) leaves the
/// flag "notified" with the socket empty: its own bit is taken by this drain, but the next
/// notifier sends nothing and the listener's WaitSet is not woken for it — a lost wake-up,
/// which only the 2 ms poll used to end (about 1 tick in 10,000 under load; 1 round in 100,000
/// in `transport/tests/wakeups.rs`). A second drain resets the flag again; every notifier
/// that slipped into a drain's window has set its bit before that drain took the bits, so a
/// drain that finds no bit left means no notifier was inside its window, and the flag and
/// socket agree again (docs/bench-notes.md, "Lost wake-ups").
fn drain_listener(listener: &Listener<Svc>, game_over: &mut bool) -> usize {
    let mut total = 0;
    loop {
        match take_once(listener, game_over) {
            0 => return total,
            n => total += n,
        }
    }
}

/// One look into `listener`: empties its socket and takes the event bits (setting `game_over`
/// if one is [`EVENT_GAME_OVER`]); returns how many activations there were. Unlike
/// [`drain_listener`] it may leave the listener's flag saying "notified" with the socket empty,
/// so a block must never follow it without a [`drain_listener`] between.
fn take_once(listener: &Listener<Svc>, game_over: &mut bool) -> usize {
    let mut n = 0;
    let _ = listener.try_wait(|e| {
        n += 1;
        if e.id == EVENT_GAME_OVER {
            *game_over = true;
        }
    });
    n
}

/// What a wait's last look at the listener found, which decides whether to look at the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LastLook {
    /// The wait has only begun: its data may have come before it.
    Start,
    /// A notification woke the WaitSet.
    Woken,
    /// A notification was waiting before the block (taken without sleeping: looked at like a
    /// wake-up, but not counted as one, in vain or not).
    Pending,
    /// [`RESCUE`] passed without a notification: look at the data anyway.
    Rescue,
    /// The poll timed out: nothing to look at (the listener is not even looked into).
    NothingCame,
}

/// Whether `listener`'s socket has a datagram waiting (looked at without waiting).
fn socket_readable(listener: &Listener<Svc>) -> bool {
    use std::os::fd::BorrowedFd;
    // SAFETY: the descriptor belongs to `listener`, which outlives this call; it is only
    // polled, never closed or read.
    let fd = unsafe { BorrowedFd::borrow_raw(listener.file_descriptor().native_handle()) };
    let mut fds = [nix::poll::PollFd::new(fd, nix::poll::PollFlags::POLLIN)];
    nix::poll::poll(&mut fds, nix::poll::PollTimeout::ZERO).is_ok_and(|n| n > 0)
}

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
    /// A game-over event ([`EVENT_GAME_OVER`]) has come (now or in an earlier wait) and the
    /// condition does not hold: the game is over for this process. Only for a waiter that
    /// asked for it ([`Waiter::end_on_game_over`]).
    GameOver,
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
    /// Waits that did not end on a wake-up: the look taken after [`RESCUE`] without any
    /// notification found their data (also in `rescued`). The poll never moves a wait on
    /// ([`Waiter::wait_until`]).
    pub advanced_by_poll: u64,
    /// Rescue looks that found event bits in the listener with its socket empty: a
    /// notification had come (or its sender had set its bit and then stopped for the whole
    /// [`RESCUE`]) without waking the WaitSet — a lost wake-up.
    pub pending_after_poll: u64,
    /// Notifications found waiting in the listener right before a block (and taken, so that
    /// they cannot wake it in vain): left by a wait that found its data without blocking, or
    /// just arrived.
    pub pending_before_block: u64,
    /// Waits that found their data on the look taken after [`RESCUE`] without any
    /// notification: the notification was lost, or its sender stopped between the two for
    /// that long (also counted in `advanced_by_poll`).
    pub rescued: u64,
}

impl WaitStats {
    /// Whether the waits counted since `before` moved on without a wake-up (`Some`), and if
    /// so whether it was a lost wake-up (`Some(true)`: the rescue look found event bits with
    /// the socket empty).
    pub fn advanced_by_poll_since(&self, before: &WaitStats) -> Option<bool> {
        (self.advanced_by_poll > before.advanced_by_poll)
            .then_some(self.pending_after_poll > before.pending_after_poll)
    }
}

/// Waits on a process's one wake-up: an iceoryx2 listener through a WaitSet ([`with_waiter`])
/// or the process's doorbell ([`with_bell_waiter`]).
pub struct Waiter<'a> {
    source: Source<'a>,
    core: Core,
}

/// A [`Waiter`]'s state apart from what it blocks on.
struct Core {
    strategy: WaitStrategy,
    parent: u32,
    game_over: bool,
    end_on_game_over: bool,
    /// SIGINT/SIGTERM came before the first wait (doorbell waits read iceoryx2's signal
    /// flag themselves, which takes it).
    terminated: bool,
    stats: WaitStats,
}

/// What a [`Waiter`] blocks on.
enum Source<'a> {
    /// iceoryx2's event (`--wake event`).
    Event {
        waitset: &'a WaitSet<Svc>,
        guard: WaitSetGuard<'a, 'a, Svc>,
        listener: &'a Listener<Svc>,
    },
    /// The process's doorbell (`--wake bell`, [`crate::doorbell`]).
    Bell(&'a Bell),
}

/// What a process wakes on: its iceoryx2 listener or its doorbell, as the run's
/// [`WakeKind`](crate::WakeKind) says ([`crate::ear`]).
pub enum Ear {
    /// iceoryx2's event service `pegsim/<run>/wake/<role>` (boxed: it is large, the doorbell
    /// small).
    Event(Box<Listener<Svc>>),
    /// The role's doorbell.
    Bell(Bell),
}

/// Run `f` with a [`Waiter`] on `ear`, whichever kind it is.
pub fn with_ear<R>(
    ear: &Ear,
    strategy: WaitStrategy,
    f: impl FnOnce(&mut Waiter<'_>) -> R,
) -> Result<R, TransportError> {
    match ear {
        Ear::Event(listener) => with_waiter(listener, strategy, f),
        Ear::Bell(bell) => Ok(with_bell_waiter(bell, strategy, f)),
    }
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
    let mut waiter = Waiter::new(
        Source::Event {
            waitset: &waitset,
            guard,
            listener,
        },
        strategy,
    );
    Ok(f(&mut waiter))
}

/// Run `f` with a [`Waiter`] on the process's doorbell `bell`.
pub fn with_bell_waiter<R>(
    bell: &Bell,
    strategy: WaitStrategy,
    f: impl FnOnce(&mut Waiter<'_>) -> R,
) -> R {
    // A game-over mark left for this role's last process (a coordinator restarted after the
    // world ended on a fault) is not this process's: iceoryx2's event, too, tells only the
    // listener that exists when it is sent.
    bell.clear_game_over();
    // Nor is what it expected: until this process says what it waits for, every answer rings.
    bell.expect_nothing();
    let mut waiter = Waiter::new(Source::Bell(bell), strategy);
    // Installs iceoryx2's SIGINT/SIGTERM handler if no node did yet; a request that came
    // already is kept for the first wait.
    waiter.core.terminated = SignalHandler::termination_requested();
    f(&mut waiter)
}

impl<'a> Waiter<'a> {
    fn new(source: Source<'a>, strategy: WaitStrategy) -> Waiter<'a> {
        Waiter {
            source,
            core: Core {
                strategy,
                parent: launcher_pid(),
                game_over: false,
                end_on_game_over: false,
                terminated: false,
                stats: WaitStats::default(),
            },
        }
    }

    /// End every wait with [`WaitOutcome::GameOver`] once a game-over event has come (the
    /// coordinator, whom the world tells so; agents learn it from their observation, and the
    /// world ignores such events).
    pub fn end_on_game_over(&mut self) {
        self.core.end_on_game_over = true;
    }

    /// Whether a game-over event (or doorbell mark) has arrived.
    pub fn game_over(&self) -> bool {
        self.core.game_over
    }

    /// Say that `answers` answers to `tick` (a world's commands, a pursuer's observation and
    /// team state) are to come before the wait for them can end: on a doorbell only the one
    /// that completes them rings ([`Bell::expect`]); nothing changes over iceoryx2's event.
    pub fn expect_answers(&self, tick: u64, answers: u32) {
        if let Source::Bell(bell) = self.source {
            bell.expect(tick, answers);
        }
    }

    /// What the waits did so far.
    pub fn stats(&self) -> WaitStats {
        self.core.stats
    }

    /// Wait until `ready()` returns true, the deadline passes, a signal arrives or the parent
    /// dies. `ready` is called first, then after every notification; it should drain the
    /// process's subscribers and say whether what it waits for has come.
    ///
    /// The poll ([`POLL`]) never moves a wait on by itself: after a poll timeout the wait
    /// blocks again without calling `ready` or touching the listener. A sample whose
    /// notification never comes (its sender killed between the two, a restarted peer's
    /// notifier not yet connected) is taken at the next notification, or by the look taken
    /// after [`RESCUE`] without any ([`WaitStats::rescued`]), or the wait runs into its
    /// deadline, where a missing process belongs.
    pub fn wait_until(
        &mut self,
        deadline: Instant,
        ready: &mut dyn FnMut() -> Result<bool, TransportError>,
    ) -> Result<WaitOutcome, TransportError> {
        self.core.stats.waits += 1;
        match &self.source {
            Source::Bell(bell) => {
                let bell: &'a Bell = bell;
                self.wait_bell(bell, deadline, ready)
            }
            Source::Event { .. } => self.wait_event(deadline, ready),
        }
    }

    /// [`Waiter::wait_until`] on an iceoryx2 listener.
    fn wait_event(
        &mut self,
        deadline: Instant,
        ready: &mut dyn FnMut() -> Result<bool, TransportError>,
    ) -> Result<WaitOutcome, TransportError> {
        let Source::Event {
            waitset,
            guard,
            listener,
        } = &self.source
        else {
            unreachable!("wait_event on a doorbell");
        };
        let listener: &'a Listener<Svc> = listener;
        let mut last = LastLook::Start;
        // When the wait last heard from its listener (or took a rescue look): the clock of
        // [`RESCUE`].
        let mut heard_at = Instant::now();
        loop {
            match self.core.look(last, &mut heard_at, deadline, ready)? {
                Look::Done(outcome) => return Ok(outcome),
                Look::SpunReady => {
                    // Take the notifications of what the spin found, or they wake the next
                    // wait's block in vain.
                    drain_listener(listener, &mut self.core.game_over);
                    return Ok(WaitOutcome::Ready);
                }
                Look::Block => {}
            }
            // Take what the listener already holds before blocking: notifications of samples
            // the last `ready()` already took (a wait that found its data at once leaves them),
            // which would wake this block in vain, and any flag state they left behind (see
            // [`drain_listener`]). Something new among them is looked at first. After a poll
            // timeout the listener is as the last drain left it, but for notifications on
            // their way, whose writes wake the block: it is left alone.
            if last != LastLook::NothingCame
                && drain_listener(listener, &mut self.core.game_over) > 0
            {
                self.core.stats.pending_before_block += 1;
                heard_at = Instant::now();
                last = LastLook::Pending;
                continue;
            }
            let timeout = (deadline - Instant::now().min(deadline)).min(POLL);
            let mut over = false;
            let mut notified = false;
            self.core.stats.blocked += 1;
            let result = waitset.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(guard) {
                        notified = true;
                        // Take what woke us (or the WaitSet wakes again at once for it). One
                        // look is enough here: a notifier that slipped into it is set right by
                        // the full drain that precedes every block.
                        take_once(listener, &mut over);
                    }
                    CallbackProgression::Continue
                },
                timeout,
            );
            self.core.game_over |= over;
            last = if notified {
                heard_at = Instant::now();
                self.core.stats.woken += 1;
                LastLook::Woken
            } else {
                self.core.stats.polled += 1;
                // A poll timeout leaves the listener alone: a notification whose sender was
                // preempted between its event bit and its socket write (milliseconds on a
                // loaded machine) wakes the next block when the write comes. Taking its bit
                // here would take that write too, if it landed during the take, and leave
                // the wait to the rescue. Only a wait that heard nothing for [`RESCUE`]
                // takes what the listener holds, and looks.
                if heard_at.elapsed() >= RESCUE {
                    let unannounced = !socket_readable(listener);
                    if drain_listener(listener, &mut self.core.game_over) > 0 && unannounced {
                        // Event bits without a write for a whole rescue: a lost wake-up.
                        self.core.stats.pending_after_poll += 1;
                    }
                    LastLook::Rescue
                } else {
                    LastLook::NothingCame
                }
            };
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

    /// [`Waiter::wait_until`] on a doorbell. The sequence word is read before every look at
    /// the data and the wait sleeps only while it still holds that value, so a ring that
    /// comes during a look (or before the first) ends the next sleep at once: no wake-up can
    /// be lost, and no poll ever moves the wait on ([`WaitStats::advanced_by_poll`] counts
    /// only [`RESCUE`] looks here: a sender killed between publishing and ringing).
    fn wait_bell(
        &mut self,
        bell: &Bell,
        deadline: Instant,
        ready: &mut dyn FnMut() -> Result<bool, TransportError>,
    ) -> Result<WaitOutcome, TransportError> {
        let mut last = LastLook::Start;
        let mut heard_at = Instant::now();
        let mut seen = bell.seq();
        loop {
            self.core.game_over |= bell.take_game_over();
            self.core.terminated |= SignalHandler::termination_requested();
            match self.core.look(last, &mut heard_at, deadline, ready)? {
                Look::Done(outcome) => return Ok(outcome),
                Look::SpunReady => return Ok(WaitOutcome::Ready),
                Look::Block => {}
            }
            // A ring during the look: look again (its data may be what the look took).
            let now_seq = bell.seq();
            if now_seq != seen {
                seen = now_seq;
                self.core.stats.pending_before_block += 1;
                heard_at = Instant::now();
                last = LastLook::Pending;
                continue;
            }
            let timeout = (deadline - Instant::now().min(deadline)).min(POLL);
            self.core.stats.blocked += 1;
            bell.wait(seen, timeout);
            let after = bell.seq();
            last = if after != seen {
                seen = after;
                heard_at = Instant::now();
                self.core.stats.woken += 1;
                LastLook::Woken
            } else {
                // The poll ran out (or a signal came): nothing rang.
                self.core.stats.polled += 1;
                if heard_at.elapsed() >= RESCUE {
                    LastLook::Rescue
                } else {
                    LastLook::NothingCame
                }
            };
        }
    }
}

/// What [`Core::look`] found.
enum Look {
    /// The wait is over.
    Done(WaitOutcome),
    /// The spin of [`WaitStrategy::SpinThenBlock`] found the condition true.
    SpunReady,
    /// Block until a wake-up, the poll or the deadline.
    Block,
}

impl Core {
    /// The part of a wait that does not depend on what it blocks on: call `ready` unless the
    /// last look found nothing to look at (counting what it was), then the signals, the
    /// parent, the deadline, and the spin of a spinning strategy.
    fn look(
        &mut self,
        last: LastLook,
        heard_at: &mut Instant,
        deadline: Instant,
        ready: &mut dyn FnMut() -> Result<bool, TransportError>,
    ) -> Result<Look, TransportError> {
        if last != LastLook::NothingCame {
            if ready()? {
                match last {
                    LastLook::Start => self.stats.ready_at_once += 1,
                    LastLook::Rescue => {
                        self.stats.advanced_by_poll += 1;
                        self.stats.rescued += 1;
                    }
                    LastLook::Woken | LastLook::Pending | LastLook::NothingCame => {}
                }
                return Ok(Look::Done(WaitOutcome::Ready));
            }
            if last == LastLook::Woken {
                self.stats.woken_in_vain += 1;
            }
            if last == LastLook::Rescue {
                *heard_at = Instant::now();
            }
            if self.game_over && self.end_on_game_over {
                return Ok(Look::Done(WaitOutcome::GameOver));
            }
        }
        if self.terminated {
            return Ok(Look::Done(WaitOutcome::Terminated));
        }
        if std::os::unix::process::parent_id() != self.parent {
            return Ok(Look::Done(WaitOutcome::Orphaned));
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(Look::Done(WaitOutcome::TimedOut));
        }
        if let WaitStrategy::SpinThenBlock(spin) = self.strategy {
            let until = (now + spin).min(deadline);
            while Instant::now() < until {
                if ready()? {
                    return Ok(Look::SpunReady);
                }
                std::hint::spin_loop();
            }
        }
        Ok(Look::Block)
    }
}
