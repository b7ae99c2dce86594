//! `pegsim run`: one process per robot. Starts the world, the coordinator, three pursuers and
//! the evader as children with one run id, supervises them, and returns the world's summary.
//!
//! Children die with the launcher: each watches its parent and ends when it is gone; the
//! launcher also kills whatever is left when it returns (including on error). When the game
//! ends every child exits by itself and the run's shared memory goes with their nodes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;

pub use crate::config::{Kill, Restart, RunConfig};
use crate::report::parse_world_report;
pub use crate::report::{Fault, ProcessInfo, RecordingCheck, RunReport};
use crate::signals;
use pegsim_coordinator::CoordinatorReport;
use pegsim_world::summary::{StartupRefusal, EXIT_REFUSED};

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A binary was not found next to `pegsim`.
    #[error("cannot find {name} next to {dir} (build the workspace: cargo build --release)")]
    Missing {
        /// The binary.
        name: String,
        /// Where it was looked for.
        dir: String,
    },
    /// A child could not be started.
    #[error("cannot start {role}: {source}")]
    Spawn {
        /// Its role.
        role: ProcessRole,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The supervisor could not watch the run's ground truth.
    #[error("the supervisor cannot follow the run: {0}")]
    Monitor(#[source] pegsim_transport::TransportError),
    /// A child failed.
    #[error("{role} (pid {pid}) {status}; stderr above says why")]
    Child {
        /// Its role.
        role: ProcessRole,
        /// Its pid.
        pid: u32,
        /// How it ended.
        status: String,
    },
    /// A role played by the user's command (`--agent`) ended before the game did.
    #[error("{role}, played by your command `{command}` (pid {pid}), {status} before the game ended; its stderr above says why (docs/protocol.md says what an agent must do)")]
    UserAgent {
        /// Its role.
        role: ProcessRole,
        /// The user's command.
        command: String,
        /// Its pid.
        pid: u32,
        /// How it ended.
        status: String,
    },
    /// The world gave up before tick 0 in a run with user agents: one never said hello.
    #[error("world (pid {pid}) {status} before the game started: every process must say hello within the start-up time, and the world's message above names who did not; roles played by your commands: {user_roles} (docs/protocol.md, \"Hello\")")]
    WorldNeverStarted {
        /// The world's pid.
        pid: u32,
        /// How it ended.
        status: String,
        /// The user's roles and commands.
        user_roles: String,
    },
    /// The world refused a process at start-up (another protocol version, a hello for another
    /// role): the run ended at once instead of waiting out the start-up time.
    #[error("the world refused {role}{played_by} before the game started: {reason}")]
    Refused {
        /// The role refused.
        role: ProcessRole,
        /// ", played by your command `...`" when a user's command plays it, else empty.
        played_by: String,
        /// Why (for a version mismatch: both versions).
        reason: String,
    },
    /// The world printed no summary, or not one this build reads.
    #[error("the world's summary could not be read: {0}")]
    Summary(String),
    /// SIGINT or SIGTERM (the number) to the launcher.
    #[error("terminated by signal {0}; every process of the run was stopped")]
    Terminated(i32),
    /// The run took longer than its limit.
    #[error("the run did not finish within {0:?}")]
    Timeout(Duration),
}

/// A fresh run id: `r<pid>-<ms since the epoch, base 36>`.
pub fn fresh_run_id() -> String {
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    let mut n = ms;
    let mut s = String::new();
    while n > 0 {
        let d = (n % 36) as u8;
        s.insert(
            0,
            if d < 10 {
                (b'0' + d) as char
            } else {
                (b'a' + d - 10) as char
            },
        );
        n /= 36;
    }
    format!("r{}-{s}", std::process::id())
}

/// Where the process binaries live: next to the running `pegsim`.
pub fn binary(name: &str) -> Result<PathBuf, LaunchError> {
    let dir = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    // Test binaries live one level down (target/<profile>/deps).
    for candidate in [dir.join(name), dir.join("..").join(name)] {
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    Err(LaunchError::Missing {
        name: name.to_string(),
        dir: dir.display().to_string(),
    })
}

/// The children of a run; whatever is still running is killed on drop.
pub struct Children {
    /// (role, child), in [`ProcessRole::ALL`]'s order.
    pub procs: Vec<(ProcessRole, Child)>,
}

impl Children {
    /// Pids by role.
    pub fn infos(&self) -> Vec<ProcessInfo> {
        self.procs
            .iter()
            .map(|(role, c)| ProcessInfo {
                role: *role,
                pid: c.id(),
                command: None,
            })
            .collect()
    }

    /// Ask every child still running to stop (SIGTERM: iceoryx2 lets it drop its node and
    /// shared memory), give them `grace` to do so, then SIGKILL what is left, and reap all.
    pub fn stop_all(&mut self, grace: Duration) {
        for (_, c) in &mut self.procs {
            if let Ok(None) = c.try_wait() {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(c.id() as i32),
                    nix::sys::signal::Signal::SIGTERM,
                );
            }
        }
        let until = Instant::now() + grace;
        while Instant::now() < until
            && self
                .procs
                .iter_mut()
                .any(|(_, c)| matches!(c.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        self.kill_all();
    }

    /// Kill every child still running (SIGKILL) and reap it.
    pub fn kill_all(&mut self) {
        for (_, c) in &mut self.procs {
            if let Ok(None) = c.try_wait() {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all(Duration::from_secs(2));
    }
}

/// How a child is (re)started.
struct Recipe {
    role: ProcessRole,
    program: PathBuf,
    args: Vec<String>,
    /// Extra environment (a user's agent gets the run's facts as PEGSIM_* variables).
    env: Vec<(String, String)>,
    /// The user's command, when the role is played by one (`--agent`).
    user_command: Option<String>,
}

fn program(role: ProcessRole) -> &'static str {
    match role {
        ProcessRole::World => "pegsim-world",
        ProcessRole::Coordinator => "pegsim-coordinator",
        ProcessRole::Agent(pegsim_interfaces::AgentId::Evader) => "pegsim-evader",
        ProcessRole::Agent(pegsim_interfaces::AgentId::Pursuer(_)) => "pegsim-pursuer",
    }
}

fn recipes(cfg: &RunConfig, record: Option<&Path>) -> Result<Vec<Recipe>, LaunchError> {
    ProcessRole::ALL
        .into_iter()
        .map(
            |role| match cfg.user_agents.iter().find(|a| a.role == role) {
                Some(user) => Ok(user_recipe(cfg, role, &user.command)),
                None => Ok(Recipe {
                    role,
                    program: binary(program(role))?,
                    args: cfg.child_args(role, record),
                    env: Vec::new(),
                    user_command: None,
                }),
            },
        )
        .collect()
}

/// A role played by the user's command: `sh -c 'exec COMMAND "$@"'` with the role's usual
/// flags as its arguments (so a program may parse them, or ignore them and read the PEGSIM_*
/// variables instead; docs/protocol.md lists both).
fn user_recipe(cfg: &RunConfig, role: ProcessRole, command: &str) -> Recipe {
    let mut args = vec![
        "-c".to_string(),
        format!("exec {command} \"$@\""),
        format!("pegsim-agent-{role}"),
    ];
    args.extend(cfg.child_args(role, None));
    let env = vec![
        ("PEGSIM_RUN_ID".to_string(), cfg.run_id.clone()),
        ("PEGSIM_ROLE".to_string(), role.as_str().to_string()),
        ("PEGSIM_NODE_ROLE".to_string(), role.node_role()),
        (
            "PEGSIM_DEADLINE_MS".to_string(),
            cfg.deadline.as_millis().to_string(),
        ),
        (
            "PEGSIM_PROTOCOL_VERSION".to_string(),
            pegsim_interfaces::PROTOCOL_VERSION.to_string(),
        ),
    ];
    Recipe {
        role,
        program: PathBuf::from("/bin/sh"),
        args,
        env,
        user_command: Some(command.to_string()),
    }
}

fn start(recipe: &Recipe, resume: bool) -> Result<Child, LaunchError> {
    let mut cmd = Command::new(&recipe.program);
    cmd.args(&recipe.args)
        .envs(recipe.env.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null());
    // The world prints its report, pegsim's own coordinator the samples it ignored.
    let reports = recipe.role == ProcessRole::World
        || (recipe.role == ProcessRole::Coordinator && recipe.user_command.is_none());
    cmd.stdout(if reports {
        Stdio::piped()
    } else {
        Stdio::null()
    });
    if recipe.role == ProcessRole::World && resume {
        cmd.arg("--resume");
    }
    cmd.spawn().map_err(|source| LaunchError::Spawn {
        role: recipe.role,
        source,
    })
}

/// Read a world's stdout (its one summary line) on a thread, so a full pipe never blocks it.
fn read_stdout(child: &mut Child) -> std::thread::JoinHandle<String> {
    let mut out = child.stdout.take();
    std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(o) = out.as_mut() {
            let _ = std::io::Read::read_to_string(o, &mut s);
        }
        s
    })
}

/// Start the six processes of a run (no supervision; for tests that drive them directly).
pub fn spawn(cfg: &RunConfig) -> Result<Children, LaunchError> {
    let mut children = Children { procs: Vec::new() };
    for recipe in recipes(cfg, cfg.record.as_deref())? {
        let child = start(&recipe, false)?;
        children.procs.push((recipe.role, child));
    }
    Ok(children)
}

/// How long children get to end after SIGTERM before SIGKILL: when the launcher itself was
/// signalled, everything must be gone within a second.
const STOP_GRACE_ON_SIGNAL: Duration = Duration::from_millis(250);

/// Stop every child (SIGTERM, then SIGKILL after `grace`) and remove what a killed one left of
/// the run in iceoryx2.
fn stop_run(children: &mut Children, run_id: &str, grace: Duration) {
    children.stop_all(grace);
    pegsim_transport::cleanup_run_dead_nodes(run_id);
}

/// Play one supervised game: start the six processes, restart what dies (`cfg.restart`),
/// carry out `cfg.kills`, and return the report of the world that finished the game.
/// SIGINT/SIGTERM at any moment stop every process of the run (see [`signals`]).
pub fn supervise(cfg: &RunConfig) -> Result<RunReport, LaunchError> {
    pegsim_transport::cleanup_abandoned_runs();
    pegsim_transport::cleanup_run_dead_nodes(&cfg.run_id);
    let restart = matches!(cfg.restart, Restart::Always { .. });
    // A restarted world resumes from its recording, so a run that may restart always records.
    let temp_record = (restart && cfg.record.is_none())
        .then(|| std::env::temp_dir().join(format!("pegsim-{}.pgsm", cfg.run_id)));
    let remove_temp = || {
        if let Some(t) = &temp_record {
            let _ = std::fs::remove_file(t);
        }
    };
    remove_temp();
    let record = cfg.record.clone().or(temp_record.clone());
    let plan = recipes(cfg, record.as_deref())?;
    let mut children = Children { procs: Vec::new() };
    let terminated = |children: &mut Children, signal: i32| {
        let since = Instant::now();
        stop_run(children, &cfg.run_id, STOP_GRACE_ON_SIGNAL);
        remove_temp();
        tracing::info!(signal, took = ?since.elapsed(), "stopped every process of the run");
        LaunchError::Terminated(signal)
    };
    for r in &plan {
        if let Some(sig) = signals::requested() {
            return Err(terminated(&mut children, sig));
        }
        children.procs.push((r.role, start(r, false)?));
    }
    let mut infos = children.infos();
    for (info, recipe) in infos.iter_mut().zip(&plan) {
        info.command = recipe.user_command.clone();
    }
    let mut world_reader = read_stdout(&mut children.procs[0].1);
    let coordinator_at = plan
        .iter()
        .position(|r| r.role == ProcessRole::Coordinator)
        .unwrap_or(1);
    let mut coordinator_reader = read_stdout(&mut children.procs[coordinator_at].1);
    let monitor = pegsim_transport::open_node(&cfg.run_id, "supervisor")
        .and_then(|node| {
            pegsim_transport::subscriber::<pegsim_interfaces::GroundTruth>(
                &node,
                &pegsim_interfaces::names::truth(&cfg.run_id),
            )
            .map(|s| (node, s))
        })
        .map_err(LaunchError::Monitor)?;
    let mut tick: Option<u64> = None;
    let mut kills = cfg.kills.clone();
    kills.sort_by_key(|k| k.tick);
    let mut kills = std::collections::VecDeque::from(kills);
    let mut killed_at: std::collections::HashMap<ProcessRole, Instant> =
        std::collections::HashMap::new();
    let mut restarts: std::collections::HashMap<ProcessRole, u32> =
        std::collections::HashMap::new();
    let mut faults: Vec<Fault> = Vec::new();
    let mut awaiting_recovery: Vec<(usize, Instant, u64)> = Vec::new();
    let mut done = vec![false; children.procs.len()];
    let mut game_over = false;
    let mut world_done_at: Option<Instant> = None;
    let started = Instant::now();
    loop {
        // First, so that children ended by the same Ctrl-C (a terminal signals the whole
        // process group) are not taken for faults and restarted.
        if let Some(sig) = signals::requested() {
            return Err(terminated(&mut children, sig));
        }
        follow_truth(&monitor.1, &mut tick, &mut game_over);
        if let Some(now) = tick {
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
        let world_finished = done[0];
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
            if status.success() && (role == ProcessRole::World || game_over) {
                done[i] = true;
                continue;
            }
            use std::os::unix::process::ExitStatusExt;
            let mut fault = Fault {
                role,
                pid,
                signal: status.signal(),
                code: status.code(),
                tick,
                detection_ms: killed_at
                    .remove(&role)
                    .map(|t| t.elapsed().as_secs_f64() * 1e3),
                restarted_pid: None,
                restart_tick: None,
                recovery_ms: None,
                recording: None,
            };
            // A world that refused a process at start-up: restarting it would refuse again.
            if role == ProcessRole::World
                && tick.is_none()
                && status.code() == Some(i32::from(EXIT_REFUSED))
            {
                let refusal = refusal_of(std::mem::replace(
                    &mut world_reader,
                    std::thread::spawn(String::new),
                ));
                if let Some((role, reason)) = refusal {
                    stop_run(&mut children, &cfg.run_id, Duration::from_secs(2));
                    remove_temp();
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
            let backoff = match cfg.restart {
                Restart::Always { limit, backoff } if *count < limit && !world_finished => backoff,
                _ => {
                    faults.push(fault);
                    stop_run(&mut children, &cfg.run_id, Duration::from_secs(2));
                    remove_temp();
                    return Err(match &plan[i].user_command {
                        Some(command) => LaunchError::UserAgent {
                            role,
                            command: command.clone(),
                            pid,
                            status: describe(status),
                        },
                        None if role == ProcessRole::World
                            && tick.is_none()
                            && !cfg.user_agents.is_empty() =>
                        {
                            LaunchError::WorldNeverStarted {
                                pid,
                                status: describe(status),
                                user_roles: cfg
                                    .user_agents
                                    .iter()
                                    .map(|a| format!("{} (`{}`)", a.role, a.command))
                                    .collect::<Vec<_>>()
                                    .join(", "),
                            }
                        }
                        None => LaunchError::Child {
                            role,
                            pid,
                            status: describe(status),
                        },
                    });
                }
            };
            *count += 1;
            if role == ProcessRole::World {
                // What a reader (and the restarted world) finds: every whole frame, no gap.
                fault.recording = record.as_deref().map(RecordingCheck::of);
                if let Some(RecordingCheck { error: Some(e), .. }) = &fault.recording {
                    tracing::error!(error = %e, "the dead world's recording is damaged");
                }
            }
            tracing::warn!(%role, pid, tick = ?tick, ?backoff, "process died; restarting it after the backoff");
            if let Some(sig) = signals::sleep_unless_stopped(backoff) {
                return Err(terminated(&mut children, sig));
            }
            // Under `stall` the clock ran on during the backoff.
            follow_truth(&monitor.1, &mut tick, &mut game_over);
            pegsim_transport::cleanup_run_dead_nodes(&cfg.run_id);
            let mut child = start(&plan[i], role == ProcessRole::World)?;
            if role == ProcessRole::World {
                world_reader = read_stdout(&mut child);
            } else if i == coordinator_at && plan[i].user_command.is_none() {
                coordinator_reader = read_stdout(&mut child);
            }
            fault.restarted_pid = Some(child.id());
            fault.restart_tick = tick;
            tracing::warn!(%role, pid, tick = ?tick, "process died; restarted");
            children.procs[i].1 = child;
            faults.push(fault);
            awaiting_recovery.push((faults.len() - 1, Instant::now(), tick.unwrap_or(0)));
        }
        if done.iter().all(|&d| d) {
            break;
        }
        // The world has ended the game: the others follow within a moment, or are stopped.
        if done[0] {
            let since = *world_done_at.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_secs(3) {
                stop_run(&mut children, &cfg.run_id, Duration::from_secs(1));
                break;
            }
        }
        if started.elapsed() > cfg.limit {
            stop_run(&mut children, &cfg.run_id, Duration::from_secs(2));
            remove_temp();
            return Err(LaunchError::Timeout(cfg.limit));
        }
        // Polling exit status and ground truth (safe Rust has no SIGCHLD wait with a
        // timeout): 1 ms is far below any deadline. The wait is the monitor node's: where the
        // signals are not blocked (a library caller), iceoryx2 reports them here.
        if let Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) =
            monitor.0.wait(Duration::from_millis(1))
        {
            signals::note(nix::sys::signal::Signal::SIGTERM as i32);
        }
    }
    drop(monitor);
    remove_temp();
    let text = world_reader.join().unwrap_or_default();
    let mut world = parse_world_report(&text).map_err(LaunchError::Summary)?;
    // The coordinator's count of foreign team messages (a killed coordinator's is lost with
    // it; a user's coordinator reports none).
    let coordinator = coordinator_reader.join().unwrap_or_default();
    if let Ok(r) = serde_json::from_str::<CoordinatorReport>(coordinator.trim()) {
        world.foreign_samples.extend(r.foreign_samples);
    }
    Ok(RunReport {
        world,
        run_id: cfg.run_id.clone(),
        processes: infos,
        faults,
    })
}

/// What a world that exited before tick 0 said on stdout about a process it refused.
fn refusal_of(reader: std::thread::JoinHandle<String>) -> Option<(ProcessRole, String)> {
    let text = reader.join().ok()?;
    let refusal: StartupRefusal = serde_json::from_str(text.trim()).ok()?;
    let role = ProcessRole::ALL
        .into_iter()
        .find(|r| r.node_role() == refusal.refused_role)?;
    Some((role, refusal.reason))
}

/// Follow the run's ground truth: the latest tick, and whether the game is over.
fn follow_truth(
    truth: &pegsim_transport::Receiver<pegsim_interfaces::GroundTruth>,
    tick: &mut Option<u64>,
    game_over: &mut bool,
) {
    let _ = truth.drain(|t| {
        *tick = Some(t.tick);
        *game_over |= t.outcome != pegsim_interfaces::Outcome::Running.code();
    });
}

/// Play one supervised game; returns its report and the processes as first started.
pub fn run(cfg: &RunConfig) -> Result<(RunReport, Vec<ProcessInfo>), LaunchError> {
    supervise(cfg).map(|r| {
        let processes = r.processes.clone();
        (r, processes)
    })
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".to_string(),
    }
}
