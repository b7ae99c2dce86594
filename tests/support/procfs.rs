//! Processes from the outside: signals (through `kill(1)`), `/proc` state, command lines,
//! exit statuses.

use std::fmt::Write as _;
use std::fs;
use std::os::unix::process::ExitStatusExt;
use std::process::{Command, ExitStatus, Stdio};

/// A signal the harness sends (through `kill(1)`: the standard library sends only SIGKILL, and
/// only to its own children).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// SIGINT (Ctrl-C): pegsim's processes end cleanly on it.
    Int,
    /// SIGTERM: pegsim's processes end cleanly on it.
    Term,
    /// SIGKILL: no clean-up at all.
    Kill,
    /// SIGSTOP: the process is frozen (as on a host that hangs); only SIGKILL or SIGCONT
    /// move it again.
    Stop,
}

impl Signal {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Signal::Int => "INT",
            Signal::Term => "TERM",
            Signal::Kill => "KILL",
            Signal::Stop => "STOP",
        }
    }

    /// The signal's number on Linux.
    pub fn number(self) -> i32 {
        match self {
            Signal::Int => 2,
            Signal::Term => 15,
            Signal::Kill => 9,
            Signal::Stop => 19,
        }
    }
}

/// Send `signal` to each pid in `targets` (a negative number is a process group).
pub fn send_signal(targets: &[i64], signal: Signal) -> Result<(), String> {
    if targets.is_empty() {
        return Ok(());
    }
    let out = Command::new("kill")
        .args(["-s", signal.name(), "--"])
        .args(targets.iter().map(i64::to_string))
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run kill(1): {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "kill -s {} {targets:?}: {}",
            signal.name(),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// What `/proc/<pid>/stat` says of a process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProcStat {
    /// Its pid.
    pub pid: u32,
    /// Its executable's name (at most 15 characters).
    pub comm: String,
    /// `R`, `S`, `D`, `T`, `Z` (zombie: exited, not yet reaped), `X` (dead)…
    pub state: char,
    /// Its parent's pid.
    pub ppid: u32,
    /// Its process group.
    pub pgrp: u32,
}

impl ProcStat {
    /// Whether the process is still running (not a zombie, not dead).
    pub fn running(&self) -> bool {
        !matches!(self.state, 'Z' | 'X' | 'x')
    }
}

/// `/proc/<pid>/stat`, if the process exists.
pub fn proc_stat(pid: u32) -> Option<ProcStat> {
    let text = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid pgrp ..."; comm may hold spaces and parentheses.
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let comm = text[open + 1..close].to_string();
    let mut rest = text[close + 1..].split_whitespace();
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    let pgrp = rest.next()?.parse().ok()?;
    Some(ProcStat {
        pid,
        comm,
        state,
        ppid,
        pgrp,
    })
}

/// Every process on the machine (that can be read), from `/proc`.
pub fn all_processes() -> Vec<ProcStat> {
    let Ok(dir) = fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter_map(proc_stat)
        .collect()
}

/// The running (non-zombie) children of `pid`, sorted.
pub fn children_of(pid: u32) -> Vec<u32> {
    let mut v: Vec<u32> = all_processes()
        .into_iter()
        .filter(|p| p.ppid == pid && p.running())
        .map(|p| p.pid)
        .collect();
    v.sort_unstable();
    v
}

/// The running (non-zombie) members of process group `pgrp`.
pub fn group_members(pgrp: u32) -> Vec<u32> {
    all_processes()
        .into_iter()
        .filter(|p| p.pgrp == pgrp && p.running())
        .map(|p| p.pid)
        .collect()
}

/// One line per running member of process group `pgrp`: pid, name, state, kernel wait
/// channel, CPU time (for the message of a timeout: who waits on what, who spins).
pub fn group_report(pgrp: u32) -> String {
    let mut out = String::new();
    for p in all_processes().into_iter().filter(|p| p.pgrp == pgrp) {
        let wchan = fs::read_to_string(format!("/proc/{}/wchan", p.pid)).unwrap_or_default();
        let cpu = fs::read_to_string(format!("/proc/{}/stat", p.pid))
            .ok()
            .and_then(|t| {
                let rest = t
                    .get(t.rfind(')')? + 2..)?
                    .split_whitespace()
                    .collect::<Vec<_>>();
                Some(format!("utime={} stime={}", rest.get(11)?, rest.get(12)?))
            })
            .unwrap_or_default();
        let args = proc_cmdline(p.pid).unwrap_or_default().join(" ");
        let _ = writeln!(
            out,
            "  pid {} {} state {} wchan {wchan} {cpu}: {args}",
            p.pid, p.comm, p.state
        );
    }
    if out.is_empty() {
        out.push_str("  (none running)");
    }
    out
}

/// The command line of `pid`, if it exists.
pub fn proc_cmdline(pid: u32) -> Option<Vec<String>> {
    let raw = fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    Some(
        raw.split(|&b| b == 0)
            .filter(|s| !s.is_empty())
            .map(|s| String::from_utf8_lossy(s).into_owned())
            .collect(),
    )
}

/// Whether `pid` is a running (non-zombie) process of run `run_id` (its command line holds
/// `--run-id <run_id>`; a pid reused by an unrelated process does not count).
pub fn run_process_alive(pid: u32, run_id: &str) -> bool {
    proc_stat(pid).is_some_and(|s| s.running())
        && proc_cmdline(pid).is_some_and(|args| {
            args.windows(2)
                .any(|w| w[0] == "--run-id" && w[1] == run_id)
        })
}

/// How a process ended, in words.
pub fn describe_status(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => format!("ended ({status:?})"),
    }
}
