//! Supervision of a run's processes, whoever decides which ones to start: start each from its
//! [`Recipe`], watch them, carry out planned kills, restart what dies under the `--restart`
//! rules (limit per role, backoff), and stop everything at SIGINT/SIGTERM in every state
//! (starting, playing, backing off, restarting) within a second ([`crate::signals`]).
//!
//! `pegsim run` ([`crate::launcher`]) hands [`supervise`] the plan of all six processes and an
//! [`IceoryxWatch`] on the run's ground truth; a second front end (one supervisor per host,
//! starting only that host's processes) hands it its own plan and its own [`RunWatch`], and
//! gets the same restarts, kills, signal handling and fault records without copying them:
//! `pegsim host` ([`crate::host`]) hands it a [`ZenohWatch`].

use std::path::PathBuf;
use std::process::{Child, ExitStatus};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_world::summary::{StartupRefusal, EXIT_REFUSED};

mod children;
mod error;
mod iceoryx;
mod zenoh;

pub use crate::config::{Kill, Restart};
use crate::report::{Fault, ProcessInfo, RecordingCheck};
use crate::signals;
pub use children::{Children, Recipe};
pub use error::LaunchError;
pub use iceoryx::IceoryxWatch;
pub use zenoh::ZenohWatch;

/// What the supervisor knows of the game: the latest tick seen and whether it is over.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Progress {
    /// The latest tick published, once the game has started.
    pub tick: Option<u64>,
    /// The game has ended (a process's clean exit is then its part done, not a fault).
    pub game_over: bool,
    /// (A host without the world) The world's process is gone (its liveliness token), for
    /// whatever reason: the end of the game, a signal, a crash.
    pub world_gone: bool,
    /// (A host without the world) The world has been gone for longer than the watch waits
    /// for it to come back: this host's processes have no game left to play.
    pub world_lost: bool,
}

/// How a supervisor follows its run, on whatever transport the run uses.
pub trait RunWatch {
    /// Start following the run; called before its processes are started.
    fn attach(&mut self) -> Result<(), LaunchError>;
    /// Take in what the run published since the last call.
    fn follow(&mut self, progress: &mut Progress);
    /// Wait up to `timeout` before the next look at the children (a termination request seen
    /// here is passed to [`signals::note`]).
    fn pause(&mut self, timeout: Duration);
    /// Remove what dead processes of the run left behind (iceoryx2: their nodes' shared memory).
    fn clean_dead(&mut self);
}

/// The rules a supervision follows.
#[derive(Debug, Clone)]
pub struct Policy {
    /// Restart processes that die.
    pub restart: Restart,
    /// Planned kills (fault injection).
    pub kills: Vec<Kill>,
    /// Give up after this long.
    pub limit: Duration,
    /// The world's recording, read back after each death of the world.
    pub world_recording: Option<PathBuf>,
}

/// What a supervision that ended with the game hands back.
#[derive(Debug)]
pub struct Supervised {
    /// The processes as first started.
    pub processes: Vec<ProcessInfo>,
    /// Every process death during the game.
    pub faults: Vec<Fault>,
    /// What each process with [`Recipe::capture_stdout`] printed (its last incarnation), by role.
    pub stdout: Vec<(ProcessRole, String)>,
}

/// How long children get to end after SIGTERM before SIGKILL: when the launcher itself was
/// signalled, everything must be gone within a second.
pub const STOP_GRACE_ON_SIGNAL: Duration = Duration::from_millis(250);

/// Once the world has ended the game, how long the others get to follow before they are stopped.
const FOLLOW_WORLD: Duration = Duration::from_secs(3);

/// On a host without the world, how long a clean exit waits for the news of the game's end
/// before it counts as a fault: an agent ends on its last observation, which may come a moment
/// before the world's `over` reaches the supervisor (two sessions, no order between them), or
/// before the world's token is seen gone.
/// Three seconds: on a loaded 2-core machine (the tests) the news took over one.
const END_NEWS: Duration = Duration::from_secs(3);

/// Follow `watch` until the game is over or the world gone, or `within` passes; whether it
/// is. A process of pegsim's exits cleanly only on the game's end (its last observation) or
/// on a signal, so a clean exit with the world gone is the end even if its last word (`over`)
/// was lost with it.
fn ended_within(watch: &mut impl RunWatch, progress: &mut Progress, within: Duration) -> bool {
    let until = Instant::now() + within;
    loop {
        watch.follow(progress);
        let ended = progress.game_over || progress.world_gone;
        if ended || Instant::now() >= until {
            return ended;
        }
        watch.pause(Duration::from_millis(1));
    }
}

/// Stop every child (SIGTERM, then SIGKILL after `grace`) and remove what a killed one left.
fn stop_run(children: &mut Children, watch: &mut impl RunWatch, grace: Duration) {
    children.stop_all(grace);
    watch.clean_dead();
}

/// Read a child's stdout on a thread, so a full pipe never blocks it.
fn read_stdout(child: &mut Child) -> JoinHandle<String> {
    let mut out = child.stdout.take();
    std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(o) = out.as_mut() {
            let _ = std::io::Read::read_to_string(o, &mut s);
        }
        s
    })
}

/// Start `plan`'s processes, follow the game through `watch`, restart and kill under `policy`,
/// and return once every process has ended its part of the game. SIGINT/SIGTERM at any moment
/// stop every process ([`LaunchError::Terminated`]). The caller removes files it made for the
/// run (a temporary recording) whatever this returns.
pub fn supervise(
    plan: &[Recipe],
    policy: &Policy,
    watch: &mut impl RunWatch,
) -> Result<Supervised, LaunchError> {
    let mut children = Children { procs: Vec::new() };
    let terminated = |children: &mut Children, watch: &mut _, signal: i32| {
        let since = Instant::now();
        stop_run(children, watch, STOP_GRACE_ON_SIGNAL);
        tracing::info!(signal, took = ?since.elapsed(), "stopped every process of the run");
        LaunchError::Terminated(signal)
    };
    // Attached first: over iceoryx2 the supervisor's node installs iceoryx2's signal handler,
    // which takes a signal that comes while a child is being started ([`signals::spawn`]).
    watch.attach()?;
    for r in plan {
        if let Some(sig) = signals::requested() {
            return Err(terminated(&mut children, watch, sig));
        }
        children.procs.push((r.role, r.start(false)?));
    }
    let mut processes = children.infos();
    for (info, recipe) in processes.iter_mut().zip(plan) {
        info.command = recipe.user_command.clone();
    }
    let mut readers: Vec<Option<JoinHandle<String>>> = children
        .procs
        .iter_mut()
        .zip(plan)
        .map(|((_, c), r)| r.capture_stdout.then(|| read_stdout(c)))
        .collect();
    let world_at = plan.iter().position(|r| r.role == ProcessRole::World);
    let mut progress = Progress::default();
    let mut kills = policy.kills.clone();
    kills.sort_by_key(|k| k.tick);
    let mut kills = std::collections::VecDeque::from(kills);
    let mut killed_at: std::collections::HashMap<ProcessRole, Instant> =
        std::collections::HashMap::new();
    let mut restarts: std::collections::HashMap<ProcessRole, u32> =
        std::collections::HashMap::new();
    let mut faults: Vec<Fault> = Vec::new();
    let mut awaiting_recovery: Vec<(usize, Instant, u64)> = Vec::new();
    let mut done = vec![false; children.procs.len()];
    let mut ended_at: Option<Instant> = None;
    let started = Instant::now();
    loop {
        // First, so that children ended by the same Ctrl-C (a terminal signals the whole
        // process group) are not taken for faults and restarted.
        if let Some(sig) = signals::requested() {
            return Err(terminated(&mut children, watch, sig));
        }
        watch.follow(&mut progress);
        if progress.world_lost && !progress.game_over {
            stop_run(&mut children, watch, Duration::from_secs(1));
            return Err(LaunchError::WorldLost);
        }
        if let Some(now) = progress.tick {
            // Planned kills whose moment has come.
            // A second kill of a role waits until the first one's replacement is running.
            while kills
                .front()
                .is_some_and(|k| k.tick <= now && !killed_at.contains_key(&k.role))
            {
                let Some(k) = kills.pop_front() else { break };
                if let Some((_, c)) = children.procs.iter_mut().find(|(r, _)| *r == k.role) {
                    if let Ok(None) = c.try_wait() {
                        let _ = c.kill();
                        killed_at.insert(k.role, Instant::now());
                    }
                }
            }
            awaiting_recovery.retain(|&(i, since, at)| {
                if now > at {
                    faults[i].recovery_ms = Some(since.elapsed().as_secs_f64() * 1e3);
                    false
                } else {
                    true
                }
            });
        }
        let world_finished = world_at.is_some_and(|w| done[w]);
        for i in 0..children.procs.len() {
            if done[i] {
                continue;
            }
            let Ok(Some(status)) = children.procs[i].1.try_wait() else {
                continue;
            };
            let role = children.procs[i].0;
            let pid = children.procs[i].1.id();
            // A clean exit ends a process's part once the game is over (the world's exit is
            // the end of the game); before that it is a fault like any other.
            let over = progress.game_over
                || (status.success()
                    && world_at.is_none()
                    && ended_within(watch, &mut progress, END_NEWS));
            if status.success() && (role == ProcessRole::World || over) {
                done[i] = true;
                continue;
            }
            use std::os::unix::process::ExitStatusExt;
            let mut fault = Fault {
                role,
                pid,
                signal: status.signal(),
                code: status.code(),
                tick: progress.tick,
                detection_ms: killed_at
                    .remove(&role)
                    .map(|t| t.elapsed().as_secs_f64() * 1e3),
                restarted_pid: None,
                restart_tick: None,
                recovery_ms: None,
                recording: None,
            };
            // A world that refused a process at start-up: restarting it would refuse again.
            if role == ProcessRole::World && status.code() == Some(i32::from(EXIT_REFUSED)) {
                if let Some((role, reason)) = readers[i].take().and_then(refusal_of) {
                    stop_run(&mut children, watch, Duration::from_secs(2));
                    let played_by = plan
                        .iter()
                        .find(|r| r.role == role)
                        .and_then(|r| r.user_command.as_ref())
                        .map_or_else(String::new, |c| format!(", played by your command `{c}`,"));
                    return Err(LaunchError::Refused {
                        role,
                        played_by,
                        reason,
                    });
                }
            }
            let count = restarts.entry(role).or_insert(0);
            let backoff = match policy.restart {
                Restart::Always { limit, backoff } if *count < limit && !world_finished => backoff,
                _ => {
                    faults.push(fault);
                    stop_run(&mut children, watch, Duration::from_secs(2));
                    return Err(death_error(plan, i, pid, status, progress));
                }
            };
            *count += 1;
            if role == ProcessRole::World {
                // What a reader (and the restarted world) finds: every whole frame, no gap.
                fault.recording = policy.world_recording.as_deref().map(RecordingCheck::of);
                if let Some(RecordingCheck { error: Some(e), .. }) = &fault.recording {
                    tracing::error!(error = %e, "the dead world's recording is damaged");
                }
            }
            tracing::warn!(%role, pid, tick = ?progress.tick, ?backoff, "process died; restarting it after the backoff");
            if let Some(sig) = signals::sleep_unless_stopped(backoff) {
                return Err(terminated(&mut children, watch, sig));
            }
            // Under `stall` the clock ran on during the backoff.
            watch.follow(&mut progress);
            watch.clean_dead();
            let mut child = plan[i].start(role == ProcessRole::World)?;
            if plan[i].capture_stdout {
                readers[i] = Some(read_stdout(&mut child));
            }
            fault.restarted_pid = Some(child.id());
            fault.restart_tick = progress.tick;
            tracing::warn!(%role, pid, tick = ?progress.tick, "process died; restarted");
            children.procs[i].1 = child;
            faults.push(fault);
            awaiting_recovery.push((faults.len() - 1, Instant::now(), progress.tick.unwrap_or(0)));
        }
        if done.iter().all(|&d| d) {
            break;
        }
        // The game has ended (the world's exit; without a world here, its last ground truth):
        // the others follow within a moment, or are stopped.
        if world_at.map_or(progress.game_over, |w| done[w]) {
            let since = *ended_at.get_or_insert_with(Instant::now);
            if since.elapsed() > FOLLOW_WORLD {
                stop_run(&mut children, watch, Duration::from_secs(1));
                break;
            }
        }
        if started.elapsed() > policy.limit {
            stop_run(&mut children, watch, Duration::from_secs(2));
            return Err(LaunchError::Timeout(policy.limit));
        }
        // Polling exit status and the run (safe Rust has no SIGCHLD wait with a timeout):
        // 1 ms is far below any deadline.
        watch.pause(Duration::from_millis(1));
    }
    let stdout = readers
        .into_iter()
        .zip(plan)
        .filter_map(|(reader, r)| Some((r.role, reader?.join().unwrap_or_default())))
        .collect();
    Ok(Supervised {
        processes,
        faults,
        stdout,
    })
}

/// The error for a death that is not restarted: plan index `i`, pid `pid`, ended with `status`.
fn death_error(
    plan: &[Recipe],
    i: usize,
    pid: u32,
    status: ExitStatus,
    progress: Progress,
) -> LaunchError {
    let role = plan[i].role;
    let user_roles: Vec<String> = plan
        .iter()
        .filter_map(|r| Some(format!("{} (`{}`)", r.role, r.user_command.as_ref()?)))
        .collect();
    match &plan[i].user_command {
        Some(command) => LaunchError::UserAgent {
            role,
            command: command.clone(),
            pid,
            status: describe(status),
        },
        None if role == ProcessRole::World && progress.tick.is_none() && !user_roles.is_empty() => {
            LaunchError::WorldNeverStarted {
                pid,
                status: describe(status),
                user_roles: user_roles.join(", "),
            }
        }
        None => LaunchError::Child {
            role,
            pid,
            status: describe(status),
        },
    }
}

/// What a world that exited before tick 0 said on stdout about a process it refused.
fn refusal_of(reader: JoinHandle<String>) -> Option<(ProcessRole, String)> {
    let text = reader.join().ok()?;
    let refusal: StartupRefusal = serde_json::from_str(text.trim()).ok()?;
    let role = ProcessRole::ALL
        .into_iter()
        .find(|r| r.node_role() == refusal.refused_role)?;
    Some((role, refusal.reason))
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".to_string(),
    }
}
