//! pegsim: the command-line tool's library — the launcher and supervisor, fault drills,
//! exports, the live view and the game benchmark. The lab (in-process mode, batches,
//! statistics, studies, plots) is its own crate, `pegsim-lab`, re-exported here under its old
//! paths (`pegsim::batch`, `pegsim::study`, …) so that the binary and the tests keep calling it
//! as before.
//!
//! The binary (`main.rs`) parses arguments into these calls; everything here is usable from
//! tests without a process.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod chaos;
pub mod config;
pub mod detectbench;
pub mod dst;
pub mod export;
pub mod gamebench;
pub mod host;
pub mod launcher;
pub mod live;
pub mod mcap_export;
pub mod report;
pub mod scene;
pub mod signals;
pub mod supervisor;
pub mod watch;

pub use pegsim_lab::{batch, bench_throughput, inproc, plot, stats, study};
pub use pegsim_lab::{play, simulate, GameError};
pub use pegsim_world::GameSummary;
