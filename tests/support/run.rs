//! [`Run`]: the processes of one run, started through the launcher or directly.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::*;

/// How to start the six processes of a run directly (as `pegsim run` does, see
/// `launcher::spawn`), without the launcher.
#[derive(Debug, Clone)]
pub struct Direct<'a> {
    /// `--seed` of the world.
    pub seed: u64,
    /// `--wait` of every process.
    pub wait: &'a str,
    /// `--deadline-ms` of the world and the coordinator.
    pub deadline_ms: u64,
    /// `--realtime --speed X` of the world, if paced.
    pub realtime_speed: Option<f64>,
    /// More flags of the evader (e.g. `--corrupt nan`).
    pub evader_args: &'a [&'a str],
}

impl Default for Direct<'_> {
    fn default() -> Self {
        Direct {
            seed: 1,
            wait: "block",
            deadline_ms: 5000,
            realtime_speed: None,
            evader_args: &[],
        }
    }
}

/// The processes of one run id: a launcher (`pegsim run`, [`Run::launch`]), the six process
/// binaries started directly ([`Run::direct`]), or anything added with [`Run::spawn`].
///
/// Dropping it kills whatever still runs (see [`ChildGuard`]). Its processes' output files are
/// removed on drop, unless the test is panicking (then the panic message names them).
pub struct Run {
    /// The run id.
    pub run_id: String,
    log_dir: PathBuf,
    procs: Vec<ChildGuard>,
}

impl Run {
    /// A run with no process yet.
    pub fn new(run_id: &str) -> Run {
        Run {
            run_id: run_id.to_string(),
            log_dir: log_dir(run_id),
            procs: Vec::new(),
        }
    }

    /// Start `cmd` as part of this run, labelled `label`.
    pub fn spawn(&mut self, label: &str, cmd: Command) -> &mut ChildGuard {
        let guard = ChildGuard::spawn(label, cmd, &self.log_dir);
        self.procs.push(guard);
        let last = self.procs.len() - 1;
        &mut self.procs[last]
    }

    /// Start `pegsim run --run-id <run_id> --json <args>` (labelled `launcher`).
    pub fn launch(run_id: &str, args: &[&str]) -> Run {
        let mut run = Run::new(run_id);
        let mut cmd = Command::new(bin("pegsim"));
        cmd.args(["run", "--run-id", run_id, "--json"]).args(args);
        run.spawn("launcher", cmd);
        run
    }

    /// Start the six process binaries of a run directly, with the flags `pegsim run` gives
    /// them, labelled with their [`ROLES`] (`world`, `coordinator`, `pursuer1`…, `evader`).
    pub fn direct(run_id: &str, how: &Direct<'_>) -> Run {
        let mut run = Run::new(run_id);
        let common = |cmd: &mut Command| {
            cmd.args(["--run-id", run_id, "--wait", how.wait]);
        };
        let deadline = how.deadline_ms.to_string();
        let mut world = Command::new(bin("pegsim-world"));
        common(&mut world);
        world.args([
            "--scenario",
            "paper",
            "--seed",
            &how.seed.to_string(),
            "--deadline-ms",
            &deadline,
        ]);
        if let Some(speed) = how.realtime_speed {
            world.args(["--realtime", "--speed", &speed.to_string()]);
        }
        run.spawn("world", world);
        let mut coordinator = Command::new(bin("pegsim-coordinator"));
        common(&mut coordinator);
        coordinator.args(["--deadline-ms", &deadline]);
        run.spawn("coordinator", coordinator);
        for id in 1..=3 {
            let mut p = Command::new(bin("pegsim-pursuer"));
            common(&mut p);
            p.args(["--id", &id.to_string()]);
            run.spawn(&format!("pursuer{id}"), p);
        }
        let mut evader = Command::new(bin("pegsim-evader"));
        common(&mut evader);
        evader.args(how.evader_args);
        run.spawn("evader", evader);
        run
    }

    /// The directory holding its processes' stdout and stderr files.
    pub fn log_dir(&self) -> &Path {
        &self.log_dir
    }

    /// Every process, in the order started.
    pub fn procs(&mut self) -> &mut [ChildGuard] {
        &mut self.procs
    }

    /// The process labelled `label`.
    ///
    /// # Panics
    /// If there is none.
    pub fn proc(&mut self, label: &str) -> &mut ChildGuard {
        let known: Vec<String> = self.procs.iter().map(|c| c.label().to_string()).collect();
        self.procs
            .iter_mut()
            .find(|c| c.label() == label)
            .unwrap_or_else(|| panic!("run has no process {label:?}; it has {known:?}"))
    }

    /// The launcher of a [`Run::launch`]ed run.
    pub fn launcher(&mut self) -> &mut ChildGuard {
        self.proc("launcher")
    }

    /// (label, pid) of every process.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.procs
            .iter()
            .map(|c| (c.label().to_string(), c.pid()))
            .collect()
    }

    /// Wait for the launcher to exit with code 0 within `deadline` and parse the one JSON
    /// object it printed.
    ///
    /// # Panics
    /// On a timeout, a failure or anything but one JSON object, with its stderr.
    pub fn finish_json(&mut self, deadline: Duration) -> Value {
        let run_id = self.run_id.clone();
        let launcher = self.launcher();
        launcher.expect_success(deadline, &format!("the game of run {run_id}"));
        parse_one_json(&launcher.stdout(), &format!("pegsim run --run-id {run_id}"))
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // Each guard kills its own process group: a launcher's takes its children too.
        let mut killed = false;
        for p in &mut self.procs {
            killed |= p.kill();
        }
        self.procs.clear();
        if killed {
            // Remove what the killed processes left. Another process of the domain may be
            // cleaning the same dead nodes at the same moment, so check, and retry.
            let run_id = self.run_id.clone();
            // The doorbell file is the launcher's to remove, and there is none here.
            domain().remove_run_bells(&run_id);
            let _ = try_poll_until(EXIT, || {
                domain().cleanup_run_dead_nodes(&run_id);
                if run_nodes(&run_id).is_empty() && run_services(&run_id).is_empty() {
                    Ok(())
                } else {
                    Err(run_leftovers(&run_id))
                }
            });
        }
        if std::thread::panicking() {
            eprintln!(
                "pegsim-e2e: the output of run {} is kept in {}",
                self.run_id,
                self.log_dir.display()
            );
        } else {
            let _ = fs::remove_dir_all(&self.log_dir);
        }
    }
}
