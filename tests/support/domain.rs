//! Each test its own iceoryx2 domain: [`domain`] is the domain of the running test (one per
//! test thread; libtest runs every test in a thread of its own), and everything here that
//! starts a process ([`ChildGuard`], [`command`]) or looks at iceoryx2 (the listings, the
//! cleanups, [`TruthMonitor`], [`test_node`]) uses it. So tests running side by side never see
//! each other's nodes, services or dead processes, whatever their run ids, and nothing a test
//! does touches iceoryx2's default domain (where people's own runs and `iox2` live).

use std::ffi::OsStr;
use std::process::Command;

use pegsim_transport::{Domain, ScratchDomain, DOMAIN_ENV};

thread_local! {
    /// Made on the test's first use, dropped when its thread ends (after the test's own
    /// guards have stopped its processes): iceoryx2's global segment of the domain goes then.
    static DOMAIN: ScratchDomain = Domain::scratch(&format!("e2e-{}-", test_stem()));
}

/// A short, file-name-safe form of the running test's name (its thread's name): it shows in
/// the domain's prefix, so that anything left in /dev/shm names the test that left it.
fn test_stem() -> String {
    let thread = std::thread::current();
    let name = thread.name().unwrap_or("t");
    let last = name.rsplit("::").next().unwrap_or(name);
    last.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .take(24)
        .collect()
}

/// The iceoryx2 domain of the running test.
pub fn domain() -> Domain {
    DOMAIN.with(|d| Domain::clone(d))
}

/// `cmd`, told to work in the running test's domain (unless the test chose another one for
/// it with `cmd.env(DOMAIN_ENV, …)`).
pub fn in_test_domain(cmd: &mut Command) -> &mut Command {
    let chosen = cmd.get_envs().any(|(k, _)| k == OsStr::new(DOMAIN_ENV));
    if !chosen {
        let d = domain();
        let (key, value) = d.env();
        cmd.env(key, value);
    }
    cmd
}

/// A command for `program` that works in the running test's domain.
pub fn command(program: impl AsRef<OsStr>) -> Command {
    let mut cmd = Command::new(program);
    in_test_domain(&mut cmd);
    cmd
}
