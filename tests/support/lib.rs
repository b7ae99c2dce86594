//! The harness of pegsim's end-to-end tests (`tests/*.rs`): they start the real process
//! binaries (`pegsim`, `pegsim-world`, `pegsim-coordinator`, `pegsim-pursuer`,
//! `pegsim-evader`) and look at what they do over iceoryx2 from the outside.
//!
//! - [`bin`] finds a binary in the target profile directory of the running test;
//! - [`unique_run_id`] gives every test its own run id, so tests running side by side (and
//!   other people's runs on the same machine) never meet;
//! - [`ChildGuard`] and [`Run`] start processes and kill them (and everything they started)
//!   when dropped, so no process outlives its test, even when the test panics;
//! - [`wait_exit`] waits for a process to end with a deadline, blocking on the exit itself
//!   (no sleeping); [`poll_until`] waits with a deadline for a condition that has no event to
//!   block on (e.g. "the service now lists 6 nodes");
//! - [`domain`] is the running test's own iceoryx2 domain: every process a test starts here
//!   works in it ([`command`], [`ChildGuard`]), and every listing and cleanup here looks in it;
//! - [`service_nodes`], [`run_services`], [`run_nodes`] list what iceoryx2 knows about a run,
//!   with pegsim's configuration of the test's domain;
//! - [`sim_json`] and [`run_json`] run the CLI and parse the one JSON object it prints;
//! - [`TruthMonitor`] follows a live run's ground truth (to act "mid-game"), and [`test_node`]
//!   gives a test its own iceoryx2 node; both observe without cleaning up dead nodes
//!   ([`observer_config`]), so they never hide what pegsim's processes failed to clean up.
//!
//! The binaries are NOT built by `cargo test -p pegsim-e2e` (Cargo builds the binaries of the
//! package under test only): `cargo test --workspace` builds them, or `cargo build --workspace
//! --bins` before `cargo test -p pegsim-e2e`. A missing binary is a test failure that says so.
//!
//! The modules, one concern each (everything is re-exported here): `domain` (the test's
//! iceoryx2 domain, [`command`]), `binaries` (binaries, run ids, node names), `procfs` (signals, `/proc`), `child` ([`ChildGuard`]), `run` ([`Run`],
//! [`Direct`]), `json` (the CLI's JSON, [`key_paths`]), `waiting` ([`poll_until`]), `iceoryx`
//! (nodes, services, [`TruthMonitor`]).
//!
//! Every wait has a deadline, and a deadline failure says what it waited for and what it saw
//! last. Nothing here sleeps to synchronise: processes are waited for by blocking on their
//! exit; only [`poll_until`] re-checks a condition at a short interval, and it ends as soon as
//! the condition holds.

#![warn(missing_docs)]

mod binaries;
mod child;
mod domain;
mod iceoryx;
mod json;
mod procfs;
mod run;
mod waiting;

pub use binaries::*;
pub use child::*;
pub use domain::*;
pub use iceoryx::*;
pub use json::*;
pub use procfs::*;
pub use run::*;
pub use waiting::*;

use std::time::Duration;

pub use serde_json::Value;

/// The six processes of a run: (role in `pegsim run`'s `processes` list, role in the node
/// name `pegsim-<run-id>-<role>`), in the order the launcher starts them.
pub const ROLES: [(&str, &str); 6] = [
    ("world", "world"),
    ("coordinator", "coordinator"),
    ("pursuer1", "p1"),
    ("pursuer2", "p2"),
    ("pursuer3", "p3"),
    ("evader", "evader"),
];

/// The agents' names in service and node names.
pub const AGENTS: [&str; 4] = ["p1", "p2", "p3", "evader"];

/// How long a process may take to start and attach to its services (generous: it only bounds a
/// hang; a healthy run is attached in well under a second).
pub const STARTUP: Duration = Duration::from_secs(20);

/// How long a whole unpaced game (or a paced one in the tests here) may take before the test
/// calls it a hang. A healthy one takes a few seconds.
pub const GAME: Duration = Duration::from_secs(60);

/// How long a process may take to exit once told to (a signal, its parent gone, game over).
pub const EXIT: Duration = Duration::from_secs(10);

/// The interval at which [`poll_until`] re-checks its condition.
pub const POLL_INTERVAL: Duration = Duration::from_millis(10);
