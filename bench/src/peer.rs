//! The peer process (`pegsim-bench-peer`): its command line, its main, and the runner's handle
//! on it.
//!
//! The runner starts one peer per case. The peer connects to the transport the runner set up
//! (`--endpoint`), answers `--warmup` + `--samples` pings, prints `cpu_ns=<N>` (its process CPU
//! time over the recorded exchanges) on stdout and exits 0; on any error it prints the reason
//! on stderr and exits 1. It dies with the runner (`PR_SET_PDEATHSIG`), and the runner kills
//! it if it is still running when the handle is dropped.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};

use clap::Parser;

use crate::{futex, ice, sock, sys, BenchError, Case, Mode, Transport, Wait};

/// File name of the peer executable.
pub const PEER_BIN: &str = "pegsim-bench-peer";

/// Environment variable that overrides where the peer executable is.
pub const PEER_ENV: &str = "PEGSIM_BENCH_PEER";

/// The peer executable: `$PEGSIM_BENCH_PEER`, else `pegsim-bench-peer` in the directory of the
/// current executable or the one above it (test binaries live in `target/<profile>/deps`).
pub fn peer_binary() -> Result<PathBuf, BenchError> {
    if let Some(p) = std::env::var_os(PEER_ENV) {
        return Ok(PathBuf::from(p));
    }
    let dir = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    [dir.join(PEER_BIN), dir.join("..").join(PEER_BIN)]
        .into_iter()
        .find(|c| c.is_file())
        .ok_or_else(|| BenchError::PeerMissing {
            name: PEER_BIN.to_string(),
            dir: dir.display().to_string(),
        })
}

/// Command line of `pegsim-bench-peer`. It is started by the benchmark runner
/// (`pegsim_bench::run`, `pegsim bench transport`), not by hand.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "pegsim-bench-peer",
    version,
    about = "The second process of pegsim's transport benchmark: answers the runner's pings.",
    long_about = "The second process of pegsim's transport benchmark (`pegsim bench transport`). \
        The runner sets up the transport, starts this program with the endpoint, and sends \
        pings; this program answers each one (with a 32-byte acknowledgement in one-way mode, \
        with a full-size echo in round-trip mode) carrying the time the ping was delivered and \
        the time its payload had been read. After the last ping it prints `cpu_ns=<N>`, its \
        CPU time over the recorded pings, and exits 0. It is not meant to be run by hand."
)]
pub struct PeerArgs {
    /// Transport: iceoryx2, uds, tcp or futex.
    #[arg(long)]
    pub transport: Transport,
    /// iceoryx2: the run id (services `pegsim/<id>/bench/{ping,pong}`); uds: the socket path;
    /// tcp: host:port; futex: the shared file.
    #[arg(long)]
    pub endpoint: String,
    /// Message size in bytes, header included.
    #[arg(long)]
    pub payload: usize,
    /// Wait strategy: block, spin, spin-then-block or spin-then-block:<µs>.
    #[arg(long, default_value = "block")]
    pub wait: Wait,
    /// one-way (answer with an acknowledgement) or round-trip (answer with an echo).
    #[arg(long, default_value = "one-way")]
    pub mode: Mode,
    /// Unrecorded pings before the recorded ones.
    #[arg(long, default_value_t = 0)]
    pub warmup: usize,
    /// Recorded pings.
    #[arg(long)]
    pub samples: usize,
    /// Pin this process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
}

impl PeerArgs {
    fn case(&self) -> Case {
        Case {
            transport: self.transport,
            wait: self.wait,
            mode: self.mode,
            payload: self.payload,
            samples: self.samples,
            warmup: self.warmup,
        }
    }
}

/// `main` of `pegsim-bench-peer`.
pub fn main() -> ExitCode {
    let args = PeerArgs::parse();
    match serve(&args) {
        Ok(cpu_ns) => {
            println!("cpu_ns={cpu_ns}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("pegsim-bench-peer: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Answer every ping of the case; returns the process CPU time over the recorded ones.
pub fn serve(args: &PeerArgs) -> Result<u64, BenchError> {
    // Die with the runner, whatever it is doing (a spinning peer would never notice).
    let parent = std::os::unix::process::parent_id();
    nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGKILL)
        .map_err(|e| BenchError::Config(format!("PR_SET_PDEATHSIG: {e}")))?;
    if std::os::unix::process::parent_id() != parent {
        return Err(BenchError::Config("the runner is gone".into()));
    }
    if let Some(cpu) = args.cpu {
        sys::pin_to(cpu).map_err(BenchError::Pin)?;
    }
    let case = args.case();
    match case.transport {
        Transport::Iceoryx2 => ice::serve(&case, &args.endpoint),
        Transport::Uds | Transport::Tcp => sock::serve(&case, &args.endpoint),
        Transport::Futex => futex::serve(&case, &args.endpoint),
    }
}

/// The runner's handle on a running peer; kills it when dropped.
pub(crate) struct Peer {
    child: Option<Child>,
}

impl Peer {
    /// Start the peer for `case` on `endpoint`.
    pub(crate) fn spawn(
        bin: &Path,
        case: &Case,
        endpoint: &str,
        cpu: Option<usize>,
    ) -> Result<Peer, BenchError> {
        let mut cmd = Command::new(bin);
        cmd.arg("--transport")
            .arg(case.transport.name())
            .arg("--endpoint")
            .arg(endpoint)
            .arg("--payload")
            .arg(case.payload.to_string())
            .arg("--wait")
            .arg(case.wait.to_string())
            .arg("--mode")
            .arg(case.mode.name())
            .arg("--warmup")
            .arg(case.warmup.to_string())
            .arg("--samples")
            .arg(case.samples.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(cpu) = cpu {
            cmd.arg("--cpu").arg(cpu.to_string());
        }
        let child = cmd.spawn().map_err(|e| BenchError::Peer {
            what: format!("could not start {}: {e}", bin.display()),
            stderr: String::new(),
        })?;
        Ok(Peer { child: Some(child) })
    }

    /// An error if the peer has exited (called on the slow paths of waits only).
    pub(crate) fn check_alive(&mut self) -> Result<(), BenchError> {
        let status = match self.child.as_mut() {
            Some(c) => c.try_wait(),
            None => return Err(peer_err("already collected", String::new())),
        };
        match status {
            Ok(None) => Ok(()),
            Ok(Some(status)) => {
                let stderr = self.take_stderr();
                self.child = None;
                Err(peer_err(format!("exited early ({status})"), stderr))
            }
            Err(e) => Err(peer_err(format!("waitpid: {e}"), String::new())),
        }
    }

    fn take_stderr(&mut self) -> String {
        let mut s = String::new();
        if let Some(mut err) = self.child.as_mut().and_then(|c| c.stderr.take()) {
            let _ = err.read_to_string(&mut s);
        }
        s
    }

    /// Wait for the peer to exit after the last exchange; its CPU time (ns).
    pub(crate) fn finish(mut self) -> Result<u64, BenchError> {
        let Some(mut child) = self.child.take() else {
            return Err(peer_err("already collected", String::new()));
        };
        let mut out = String::new();
        if let Some(mut stdout) = child.stdout.take() {
            let _ = stdout.read_to_string(&mut out);
        }
        let status = child
            .wait()
            .map_err(|e| peer_err(format!("waitpid: {e}"), String::new()))?;
        let mut stderr = String::new();
        if let Some(mut err) = child.stderr.take() {
            let _ = err.read_to_string(&mut stderr);
        }
        if !status.success() {
            return Err(peer_err(format!("failed ({status})"), stderr));
        }
        out.lines()
            .find_map(|l| l.strip_prefix("cpu_ns=")?.trim().parse::<u64>().ok())
            .ok_or_else(|| peer_err(format!("no cpu_ns=<N> line in its output {out:?}"), stderr))
    }

    /// Kill the peer (if running) and add what it wrote to stderr to `e`.
    pub(crate) fn fail(mut self, e: BenchError) -> BenchError {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
        let stderr = self.take_stderr();
        self.child = None;
        match e {
            BenchError::Peer { .. } => e,
            other if !stderr.trim().is_empty() => peer_err(other.to_string(), stderr),
            other => other,
        }
    }
}

fn peer_err(what: impl Into<String>, stderr: String) -> BenchError {
    BenchError::Peer {
        what: what.into(),
        stderr,
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
