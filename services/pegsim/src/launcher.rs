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

/// Start the six processes of a run.
pub fn spawn(cfg: &RunConfig) -> Result<Children, LaunchError> {
    let common = |cmd: &mut Command| {
        cmd.args(["--run-id", &cfg.run_id, "--wait", &cfg.wait])
            .stdin(Stdio::null());
    };
    let mut plan: Vec<(String, Command)> = Vec::new();
    let mut world = Command::new(binary("pegsim-world")?);
    common(&mut world);
    world.args([
        "--scenario",
        &cfg.scenario,
        "--seed",
        &cfg.seed.to_string(),
        "--deadline-ms",
        &cfg.deadline_ms.to_string(),
    ]);
    if let Some(s) = &cfg.sweep {
        world.args(["--sweep", s]);
    }
    if let Some(r) = &cfg.record {
        world.arg("--record").arg(r);
    }
    if cfg.realtime {
        world.args(["--realtime", "--speed", &cfg.speed.to_string()]);
    }
    world.stdout(Stdio::piped());
    plan.push(("world".into(), world));
    let mut coordinator = Command::new(binary("pegsim-coordinator")?);
    common(&mut coordinator);
    coordinator.args(["--deadline-ms", &cfg.deadline_ms.to_string()]);
    plan.push(("coordinator".into(), coordinator));
    for id in 1..=3 {
        let mut p = Command::new(binary("pegsim-pursuer")?);
        common(&mut p);
        p.args(["--id", &id.to_string()]);
        plan.push((format!("pursuer{id}"), p));
    }
    let mut evader = Command::new(binary("pegsim-evader")?);
    common(&mut evader);
    plan.push(("evader".into(), evader));

    let mut children = Children { procs: Vec::new() };
    for (role, mut cmd) in plan {
        if role != "world" {
            cmd.stdout(Stdio::null());
        }
        let child = cmd.spawn().map_err(|e| LaunchError::Spawn {
            role: role.clone(),
            reason: e.to_string(),
        })?;
        children.procs.push((role, child));
    }
    Ok(children)
}

/// Play one supervised game; returns the world's summary (JSON) and the processes.
pub fn run(cfg: &RunConfig) -> Result<(serde_json::Value, Vec<ProcessInfo>), LaunchError> {
    pegsim_transport::cleanup_dead_nodes();
    let mut children = spawn(cfg)?;
    let infos = children.infos();
    let started = Instant::now();
    let mut world_out = children.procs[0].1.stdout.take();
    // The world's stdout is one line at the end; read it on a thread so a chatty child never
    // blocks on a full pipe.
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(out) = world_out.as_mut() {
            let _ = std::io::Read::read_to_string(out, &mut s);
        }
        s
    });
    // Supervise: the world ends the game; any other child failing first is an error.
    let mut done = vec![false; children.procs.len()];
    loop {
        for (i, (role, child)) in children.procs.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Ok(Some(status)) = child.try_wait() {
                done[i] = true;
                if !status.success() {
                    let pid = child.id();
                    let role = role.clone();
                    children.stop_all(Duration::from_secs(2));
                    return Err(LaunchError::Child {
                        role,
                        pid,
                        status: describe(status),
                    });
                }
            }
        }
        if done.iter().all(|&d| d) {
            break;
        }
        if started.elapsed() > cfg.limit {
            children.stop_all(Duration::from_secs(2));
            return Err(LaunchError::Timeout(cfg.limit));
        }
        // Polling the children's exit status (no signal handling in safe Rust): 5 ms is far
        // below any deadline and costs nothing measurable.
        std::thread::sleep(Duration::from_millis(5));
    }
    let text = reader.join().unwrap_or_default();
    let mut json: serde_json::Value = serde_json::from_str(text.trim())
        .map_err(|e| LaunchError::Summary(format!("{e}: {text:?}")))?;
    json["processes"] =
        serde_json::to_value(&infos).map_err(|e| LaunchError::Summary(e.to_string()))?;
    json["run_id"] = serde_json::json!(cfg.run_id);
    Ok((json, infos))
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".to_string(),
    }
}
