//! What `pegsim run --json` prints: the world's report ([`WorldReport`], owned by the world
//! crate, which prints it) with what the launcher adds: the run id, the processes as first
//! started and every process death. One type per producer, so that a renamed field is a
//! compile error where it is read, not a `null` in a user's pipeline. The JSON's shape is pinned
//! by a committed example (`docs/examples/run-report.json`, tested below).

use pegsim_interfaces::names::ProcessRole;
use pegsim_world::summary::WorldReport;
use serde::{Deserialize, Serialize};

/// A child process of the run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessInfo {
    /// Its role.
    pub role: ProcessRole,
    /// Its pid.
    pub pid: u32,
    /// The user's command playing this role (`--agent ROLE=COMMAND`); absent for pegsim's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<String>,
}

/// A recording read back after its world died: it must read up to its last whole frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    pub fn of(path: &std::path::Path) -> RecordingCheck {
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

/// What happened to one process that died during a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Its role.
    pub role: ProcessRole,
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

/// A supervised run's report: `pegsim run --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// What the world that finished the game printed.
    #[serde(flatten)]
    pub world: WorldReport,
    /// The run id.
    pub run_id: String,
    /// The processes as first started (replacements are in `faults`).
    pub processes: Vec<ProcessInfo>,
    /// Every process death during the game.
    pub faults: Vec<Fault>,
}

/// Parse the world's stdout: one JSON object, a [`WorldReport`]. Anything else (nothing, an
/// array, a number, a missing field) is an error that quotes what was printed.
pub fn parse_world_report(text: &str) -> Result<WorldReport, String> {
    serde_json::from_str(text.trim()).map_err(|e| {
        let shown: String = text.chars().take(200).collect();
        format!("{e}; the world printed {shown:?}")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> String {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../docs/examples/run-report.json"
        );
        std::fs::read_to_string(path).expect("the committed example")
    }

    #[test]
    fn the_committed_example_reads_into_the_types_and_writes_back_identically() {
        let text = example();
        let report: RunReport = serde_json::from_str(&text).expect("the example is a RunReport");
        // Same keys, same values, same (alphabetical) order: nothing the types do not know
        // (it would be dropped here) and nothing renamed.
        let again = pegsim_world::summary::json_line(&report).expect("serialise");
        assert_eq!(again, text.trim());
        assert_eq!(report.processes.len(), 6);
        assert_eq!(report.processes[0].role, ProcessRole::World);
    }

    #[test]
    fn a_world_that_prints_no_object_is_an_error_quoting_it() {
        for bad in [
            "",
            "[1, 2]",
            "42",
            "\"captured\"",
            "{\"outcome\": \"captured\"}",
            "{",
        ] {
            let e = parse_world_report(bad).expect_err(bad);
            assert!(e.contains("the world printed"), "{e}");
        }
    }
}
