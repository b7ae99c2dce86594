//! pegsim-lab: everything that plays games in bulk and turns them into figures — the in-process
//! mode, batches, statistics, studies and SVG plots. The `pegsim` CLI parses arguments into
//! these calls (and re-exports the modules, so `pegsim::batch` and friends still resolve);
//! everything here can be read and tested without the launcher, the supervisor or a process.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod batch;
pub mod bench_throughput;
pub mod dst;
pub mod inproc;
pub mod plot;
pub mod stats;
pub mod stillness;
pub mod study;

pub use inproc::{play, simulate, GameError};
pub use pegsim_world::GameSummary;
