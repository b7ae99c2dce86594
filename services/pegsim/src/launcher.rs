//! `pegsim run`: one process per robot. Starts the world, the coordinator, three pursuers and
//! the evader as children with one run id, supervises them, and returns the world's summary.
//!
//! Children die with the launcher: each watches its parent and ends when it is gone; the
//! launcher also kills whatever is left when it returns (including on error). When the game
//! ends every child exits by itself and the run's shared memory goes with their nodes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;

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
    #[error("cannot start {role}: {reason}")]
    Spawn {
        /// Its role.
        role: String,
        /// Why.
        reason: String,
    },
    /// A child failed.
    #[error("{role} (pid {pid}) {status}; stderr above says why")]
    Child {
        /// Its role.
        role: String,
        /// Its pid.
        pid: u32,
        /// How it ended.
        status: String,
    },
    /// The world printed no summary.
    #[error("the world's summary could not be read: {0}")]
    Summary(String),
    /// SIGINT or SIGTERM to the launcher.
    #[error("terminated by a signal; every process of the run was stopped")]
    Terminated,
    /// The run took longer than its limit.
    #[error("the run did not finish within {0:?}")]
    Timeout(Duration),
}

/// A child process of the run.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessInfo {
    /// `world`, `coordinator`, `pursuer1`…, `evader`.
    pub role: String,
    /// Its pid.
    pub pid: u32,
}

/// What `pegsim run` was asked.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Run id.
    pub run_id: String,
    /// `paper` or a file.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Sweep override.
    pub sweep: Option<String>,
    /// Recording path.
    pub record: Option<PathBuf>,
    /// Per-tick deadline, ms.
    pub deadline_ms: u64,
    /// Wait strategy, as the children take it.
    pub wait: String,
    /// Pace to the wall clock.
    pub realtime: bool,
    /// Pace speed-up.
    pub speed: f64,
    /// Give up after this long.
    pub limit: Duration,
    /// Loss policy of every process: `pause` or `stall`.
    pub policy: String,
    /// Restart processes that die.
    pub restart: bool,
    /// Most restarts per role.
    pub restart_limit: u32,
    /// Wait before a restart.
    pub backoff: Duration,
    /// Planned kills (fault injection).
    pub kills: Vec<Kill>,
    /// More flags for every process (`--transport uds`, `--sensor-bytes N`).
    pub child_args: Vec<String>,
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
    /// (role, child).
    pub procs: Vec<(String, Child)>,
}

impl Children {
    /// Pids by role.
    pub fn infos(&self) -> Vec<ProcessInfo> {
        self.procs
            .iter()
            .map(|(role, c)| ProcessInfo {
                role: role.clone(),
                pid: c.id(),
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

/// A planned fault: SIGKILL the process of `role` once the game reaches `tick`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Kill {
    /// `world`, `coordinator`, `pursuer1`..`pursuer3` or `evader`.
    pub role: String,
    /// The tick at (or just after) which to kill it.
    pub tick: u64,
}

/// What happened to one process that died during a run.
#[derive(Debug, Clone, Serialize)]
pub struct Fault {
    /// Its role.
    pub role: String,
    /// The pid that died.
    pub pid: u32,
    /// The signal that ended it (9 for SIGKILL), if a signal did.
    pub signal: Option<i32>,
    /// Its exit code, if it exited.
    pub code: Option<i32>,
    /// The game tick when the supervisor noticed (from ground truth).
    pub tick: Option<u64>,
    /// From the kill (when the supervisor sent it) to the supervisor noticing, ms.
    pub detection_ms: Option<f64>,
    /// The pid of its replacement.
    pub restarted_pid: Option<u32>,
    /// The game tick when its replacement was started.
    pub restart_tick: Option<u64>,
    /// From noticing to the game's clock moving again, ms.
    pub recovery_ms: Option<f64>,
    /// For a world: the recording as the dead world left it, read before the restart.
    pub recording: Option<RecordingCheck>,
}

/// A recording read back after its world died: it must read up to its last whole frame.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingCheck {
    /// Whole frames in it.
    pub frames: u64,
    /// The tick of the last whole frame.
    pub last_tick: Option<u64>,
    /// Bytes of a partial frame at the end (a kill mid-write), dropped on resume.
    pub torn_bytes: u64,
    /// Why it could not be read, if it could not: a damaged frame, a bad header.
    pub error: Option<String>,
}

impl RecordingCheck {
    /// Read the recording at `path`.
    pub fn of(path: &Path) -> RecordingCheck {
        match pegsim_world::recording::read_file(path) {
            Ok(r) => RecordingCheck {
                frames: r.frames.len() as u64,
                last_tick: r.frames.last().map(|f| f.tick),
                torn_bytes: r.torn.map_or(0, |t| t.dropped_bytes),
                error: None,
            },
            Err(e) => RecordingCheck {
                frames: 0,
                last_tick: None,
                torn_bytes: 0,
                error: Some(e.to_string()),
            },
        }
    }
}

/// How a child is (re)started.
struct Recipe {
    role: String,
    program: PathBuf,
    args: Vec<String>,
}

fn recipes(cfg: &RunConfig, record: Option<&Path>) -> Result<Vec<Recipe>, LaunchError> {
    let common = vec![
        "--run-id".to_string(),
        cfg.run_id.clone(),
        "--wait".to_string(),
        cfg.wait.clone(),
        "--policy".to_string(),
        cfg.policy.clone(),
    ]
    .into_iter()
    .chain(cfg.child_args.iter().cloned())
    .collect::<Vec<_>>();
    let deadline = cfg.deadline_ms.to_string();
    let mut world = common.clone();
    world.extend([
        "--scenario".into(),
        cfg.scenario.clone(),
        "--seed".into(),
        cfg.seed.to_string(),
    ]);
    world.extend(["--deadline-ms".into(), deadline.clone()]);
    if let Some(s) = &cfg.sweep {
        world.extend(["--sweep".into(), s.clone()]);
    }
    if let Some(r) = record {
        world.extend(["--record".into(), r.display().to_string()]);
    }
    if cfg.realtime {
        world.extend(["--realtime".into(), "--speed".into(), cfg.speed.to_string()]);
    }
    let mut coordinator = common.clone();
    coordinator.extend(["--deadline-ms".into(), deadline]);
    let mut list = vec![
        Recipe {
            role: "world".into(),
            program: binary("pegsim-world")?,
            args: world,
        },
        Recipe {
            role: "coordinator".into(),
            program: binary("pegsim-coordinator")?,
            args: coordinator,
        },
    ];
    let mut agent = common.clone();
    agent.extend(["--deadline-ms".into(), cfg.deadline_ms.to_string()]);
    for id in 1..=3 {
        let mut args = agent.clone();
        args.extend(["--id".into(), id.to_string()]);
        list.push(Recipe {
            role: format!("pursuer{id}"),
            program: binary("pegsim-pursuer")?,
            args,
        });
    }
    list.push(Recipe {
        role: "evader".into(),
        program: binary("pegsim-evader")?,
        args: agent,
    });
    Ok(list)
}

fn start(recipe: &Recipe, resume: bool) -> Result<Child, LaunchError> {
    let mut cmd = Command::new(&recipe.program);
    cmd.args(&recipe.args).stdin(Stdio::null());
    if recipe.role == "world" {
        cmd.stdout(Stdio::piped());
        if resume {
            cmd.arg("--resume");
        }
    } else {
        cmd.stdout(Stdio::null());
    }
    cmd.spawn().map_err(|e| LaunchError::Spawn {
        role: recipe.role.clone(),
        reason: e.to_string(),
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

/// What a supervised run returns.
pub struct RunReport {
    /// The world's summary with `processes`, `run_id` and `faults` added.
    pub summary: serde_json::Value,
    /// The processes as first started.
    pub processes: Vec<ProcessInfo>,
    /// Every process death during the game.
    pub faults: Vec<Fault>,
}

/// Play one supervised game: start the six processes, restart what dies (`cfg.restart`, at
/// most `cfg.restart_limit` times per role, after `cfg.backoff`), carry out `cfg.kills`, and
/// return the summary of the world that finished the game.
pub fn supervise(cfg: &RunConfig) -> Result<RunReport, LaunchError> {
    pegsim_transport::cleanup_abandoned_runs();
    pegsim_transport::cleanup_run_dead_nodes(&cfg.run_id);
    // A restarted world resumes from its recording, so a run that may restart always records.
    let temp_record = (cfg.restart && cfg.record.is_none())
        .then(|| std::env::temp_dir().join(format!("pegsim-{}.pgsm", cfg.run_id)));
    if let Some(t) = &temp_record {
        let _ = std::fs::remove_file(t);
    }
    let record = cfg.record.clone().or(temp_record.clone());
    let plan = recipes(cfg, record.as_deref())?;
    let mut children = Children { procs: Vec::new() };
    for r in &plan {
        children.procs.push((r.role.clone(), start(r, false)?));
    }
    let infos = children.infos();
    let mut world_reader = read_stdout(&mut children.procs[0].1);
    let monitor = pegsim_transport::open_node(&cfg.run_id, "supervisor")
        .and_then(|node| {
            pegsim_transport::subscriber::<pegsim_interfaces::GroundTruth>(
                &node,
                &pegsim_interfaces::names::truth(&cfg.run_id),
            )
            .map(|s| (node, s))
        })
        .map_err(|e| LaunchError::Spawn {
            role: "supervisor".into(),
            reason: e.to_string(),
        })?;
    let mut tick: Option<u64> = None;
    let mut kills = cfg.kills.clone();
    kills.sort_by_key(|k| k.tick);
    let mut kills = std::collections::VecDeque::from(kills);
    let mut killed_at: std::collections::HashMap<String, Instant> =
        std::collections::HashMap::new();
    let mut restarts: std::collections::HashMap<String, u32> = std::collections::HashMap::new();
    let mut faults: Vec<Fault> = Vec::new();
    let mut awaiting_recovery: Vec<(usize, Instant, u64)> = Vec::new();
    let mut done = vec![false; children.procs.len()];
    let mut game_over = false;
    let mut world_done_at: Option<Instant> = None;
    let started = Instant::now();
    loop {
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
                        killed_at.insert(k.role.clone(), Instant::now());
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
            let role = children.procs[i].0.clone();
            let pid = children.procs[i].1.id();
            // A clean exit ends a process's part once the game is over (the world's exit is
            // the end of the game); before that it is a fault like any other.
            if status.success() && (i == 0 || game_over) {
                done[i] = true;
                continue;
            }
            use std::os::unix::process::ExitStatusExt;
            let mut fault = Fault {
                role: role.clone(),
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
            let count = restarts.entry(role.clone()).or_insert(0);
            if !cfg.restart || *count >= cfg.restart_limit || world_finished {
                faults.push(fault);
                children.stop_all(Duration::from_secs(2));
                return Err(LaunchError::Child {
                    role,
                    pid,
                    status: describe(status),
                });
            }
            *count += 1;
            if role == "world" {
                // What a reader (and the restarted world) finds: every whole frame, no gap.
                fault.recording = record.as_deref().map(RecordingCheck::of);
                if let Some(RecordingCheck { error: Some(e), .. }) = &fault.recording {
                    tracing::error!(error = %e, "the dead world's recording is damaged");
                }
            }
            std::thread::sleep(cfg.backoff);
            // Under `stall` the clock ran on during the backoff.
            follow_truth(&monitor.1, &mut tick, &mut game_over);
            pegsim_transport::cleanup_run_dead_nodes(&cfg.run_id);
            let mut child = start(&plan[i], role == "world")?;
            if role == "world" {
                world_reader = read_stdout(&mut child);
            }
            fault.restarted_pid = Some(child.id());
            fault.restart_tick = tick;
            tracing::warn!(role = %role, pid, tick = ?tick, "process died; restarted");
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
                children.stop_all(Duration::from_secs(1));
                break;
            }
        }
        if started.elapsed() > cfg.limit {
            children.stop_all(Duration::from_secs(2));
            return Err(LaunchError::Timeout(cfg.limit));
        }
        // Polling exit status and ground truth (safe Rust has no SIGCHLD wait with a
        // timeout): 1 ms is far below any deadline. The wait is the monitor node's, because
        // iceoryx2 owns SIGINT/SIGTERM in a process with a node: a signal ends the run.
        if monitor.0.wait(Duration::from_millis(1)).is_err() {
            children.stop_all(Duration::from_secs(2));
            return Err(LaunchError::Terminated);
        }
    }
    drop(monitor);
    if let Some(t) = &temp_record {
        let _ = std::fs::remove_file(t);
    }
    let text = world_reader.join().unwrap_or_default();
    let mut json: serde_json::Value = serde_json::from_str(text.trim())
        .map_err(|e| LaunchError::Summary(format!("{e}: {text:?}")))?;
    json["processes"] =
        serde_json::to_value(&infos).map_err(|e| LaunchError::Summary(e.to_string()))?;
    json["run_id"] = serde_json::json!(cfg.run_id);
    json["faults"] =
        serde_json::to_value(&faults).map_err(|e| LaunchError::Summary(e.to_string()))?;
    Ok(RunReport {
        summary: json,
        processes: infos,
        faults,
    })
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

/// Play one supervised game; returns the world's summary (JSON) and the processes.
pub fn run(cfg: &RunConfig) -> Result<(serde_json::Value, Vec<ProcessInfo>), LaunchError> {
    supervise(cfg).map(|r| (r.summary, r.processes))
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".to_string(),
    }
}
