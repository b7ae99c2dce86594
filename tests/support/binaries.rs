//! Finding the workspace binaries, and naming runs and their nodes.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::SystemTime;

use pegsim_interfaces::names;

use crate::*;

/// The path of the workspace binary `name` (e.g. `"pegsim"`, `"pegsim-world"`) in the target
/// profile directory of the running test (`target/<profile>/`; the test itself runs from
/// `target/<profile>/deps/`).
///
/// # Panics
/// If the binary is not there, with a message saying how to build it.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe()
        .unwrap_or_else(|e| panic!("cannot find the running test executable: {e}"));
    let mut dir = exe
        .parent()
        .unwrap_or_else(|| panic!("{} has no parent directory", exe.display()))
        .to_path_buf();
    if dir.file_name().is_some_and(|n| n == "deps") {
        dir.pop();
    }
    let path = dir.join(name);
    if path.is_file() {
        warn_if_stale(&path);
    } else {
        panic!(
            "the end-to-end tests need the binary {name}, which is not at {}: build the \
             workspace's binaries first (`cargo test --workspace` does; with `cargo test -p \
             pegsim-e2e` run `cargo build --workspace --bins` before, in the same profile)",
            path.display()
        );
    }
    path
}

/// The newest source file (`*.rs`, `Cargo.toml`) of the workspace's packages, and its time.
fn newest_source() -> Option<&'static (SystemTime, PathBuf)> {
    fn walk(dir: &Path, best: &mut Option<(SystemTime, PathBuf)>) {
        let Ok(entries) = fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            let Ok(meta) = e.metadata() else { continue };
            if meta.is_dir() {
                if path.file_name().is_some_and(|n| n != "target") {
                    walk(&path, best);
                }
            } else if path.extension().is_some_and(|x| x == "rs")
                || path.file_name().is_some_and(|n| n == "Cargo.toml")
            {
                if let Ok(t) = meta.modified() {
                    if best.as_ref().is_none_or(|(b, _)| t > *b) {
                        *best = Some((t, path));
                    }
                }
            }
        }
    }
    static NEWEST: OnceLock<Option<(SystemTime, PathBuf)>> = OnceLock::new();
    NEWEST
        .get_or_init(|| {
            let root = Path::new(env!("CARGO_MANIFEST_DIR"));
            let mut best = None;
            for dir in ["interfaces", "geometry", "transport", "services"] {
                walk(&root.join(dir), &mut best);
            }
            best
        })
        .as_ref()
}

/// Say on stderr (shown with a failing test's output) if `binary` is older than the newest
/// source of the workspace: `cargo test -p pegsim-e2e` does not rebuild it.
fn warn_if_stale(binary: &Path) {
    let built = fs::metadata(binary).and_then(|m| m.modified());
    if let (Ok(built), Some((newest, source))) = (built, newest_source()) {
        if built < *newest {
            eprintln!(
                "pegsim-e2e: warning: {} is older than {}; it may be stale (rebuild with \
                 `cargo build --workspace --bins`, or run `cargo test --workspace`)",
                binary.display(),
                source.display()
            );
        }
    }
}

/// A run id of its own for test `test`: the test name (characters a run id may not hold become
/// `_`) and this process's id, e.g. `wiring-4242`; always valid per
/// [`names::valid_run_id`].
pub fn unique_run_id(test: &str) -> String {
    let pid = std::process::id().to_string();
    let room = 64 - pid.len() - 1;
    let mut stem: String = test
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(room)
        .collect();
    if stem.is_empty() {
        stem.push('t');
    }
    let id = format!("{stem}-{pid}");
    assert!(names::valid_run_id(&id), "run id {id:?} is not valid");
    id
}

/// The node name of `role` (`world`, `coordinator`, `p1`…, `evader`) in run `run_id`.
pub fn node_name(run_id: &str, role: &str) -> String {
    format!("pegsim-{run_id}-{role}")
}

/// The node names of the six processes of run `run_id`.
pub fn run_node_names(run_id: &str) -> BTreeSet<String> {
    ROLES.iter().map(|(_, r)| node_name(run_id, r)).collect()
}

/// The repository's root directory.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Install the system tools the tests need when they are missing (`scripts/system-tools.sh`:
/// iproute2 for the network-namespace tests, python3-venv); an error says what is missing.
pub fn ensure_system_tools() -> Result<(), String> {
    let out = std::process::Command::new(repo().join("scripts/system-tools.sh"))
        .output()
        .map_err(|e| format!("scripts/system-tools.sh: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).trim().to_string())
    }
}

/// The project's Python, in the virtual environment `scripts/python-env.sh` makes (built on
/// first use; later calls return at once).
pub fn project_python() -> PathBuf {
    let out = std::process::Command::new(repo().join("scripts/python-env.sh"))
        .output()
        .expect("scripts/python-env.sh");
    assert!(
        out.status.success(),
        "scripts/python-env.sh failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}
