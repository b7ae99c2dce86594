//! pegsim: the command-line tool's library — the in-process mode, summaries, exports, plots.
//!
//! The binary (`main.rs`) parses arguments into these calls; everything here is usable from
//! tests without a process.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod batch;
pub mod bench_throughput;
pub mod chaos;
pub mod config;
pub mod export;
pub mod gamebench;
pub mod inproc;
pub mod launcher;
pub mod live;
pub mod mcap_export;
pub mod plot;
pub mod report;
pub mod scene;
pub mod signals;
pub mod stats;
pub mod study;
pub mod watch;

pub use inproc::{play, simulate, GameError};
pub use pegsim_world::GameSummary;
