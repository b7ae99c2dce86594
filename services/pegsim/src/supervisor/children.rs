//! The processes a supervisor starts: how each is started ([`Recipe`]) and the set of them
//! that is stopped (SIGTERM, a grace, SIGKILL) whenever the supervision ends ([`Children`]).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;

use super::LaunchError;
use crate::report::ProcessInfo;

/// How a child is (re)started.
#[derive(Debug, Clone)]
pub struct Recipe {
    /// The role it plays.
    pub role: ProcessRole,
    /// The program.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// Extra environment (a user's agent gets the run's facts as PEGSIM_* variables).
    pub env: Vec<(String, String)>,
    /// The user's command, when the role is played by one (`--agent`).
    pub user_command: Option<String>,
    /// Keep what it prints on stdout (the world's report, pegsim's coordinator's count of
    /// foreign samples); everything else goes to /dev/null.
    pub capture_stdout: bool,
}

impl Recipe {
    /// Start the process; a world started with `resume` resumes from its recording.
    pub fn start(&self, resume: bool) -> Result<Child, LaunchError> {
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args)
            .envs(self.env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(if self.capture_stdout {
                Stdio::piped()
            } else {
                Stdio::null()
            });
        if self.role == ProcessRole::World && resume {
            cmd.arg("--resume");
        }
        cmd.spawn().map_err(|source| LaunchError::Spawn {
            role: self.role,
            source,
        })
    }
}

/// The children of a run; whatever is still running is killed on drop.
pub struct Children {
    /// (role, child), in the plan's order.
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
