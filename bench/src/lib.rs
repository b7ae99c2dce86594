//! pegsim-bench: the transport benchmark of issue 6.
//!
//! Two processes exchange messages over one transport, and this library measures the latency:
//!
//! - **transports** ([`Transport`]): iceoryx2 zero-copy publish-subscribe (the sender loans a
//!   sample in shared memory, writes it in place and sends it; the receiver reads it in place),
//!   Unix domain stream sockets and TCP on loopback (`TCP_NODELAY`), both with an 8-byte length
//!   prefix, the message written and read in full;
//! - **payloads**: the whole message in bytes, header included (64 B … 4 MiB; any size ≥ 32 for
//!   sockets, the sizes of [`ICEORYX2_PAYLOADS`] for iceoryx2). The sender writes the whole
//!   payload of every message, the receiver reads one byte of every cache line of it;
//! - **wait strategies** ([`Wait`]): `block` (iceoryx2: an event notification per message and a
//!   WaitSet/listener wait; sockets: a blocking `read`), `spin` (iceoryx2: `receive()` in a
//!   loop and no notification; sockets: non-blocking `read` in a loop), `spin-then-block`
//!   (spin for a while, 50 µs by default, then block as above);
//! - **modes** ([`Mode`]): `one-way` (the ping carries the payload, the peer answers with a
//!   32-byte acknowledgement) or `round-trip` (the peer echoes a full-size message back).
//!
//! Exactly one message is in flight at a time (ping-pong), so queueing never enters the
//! figures. The sender writes a `CLOCK_MONOTONIC` timestamp into every ping right before
//! handing it to the transport; the receiver reads the same clock when the transport has
//! delivered the message (iceoryx2: `receive()` returned it; sockets: the last byte has been
//! read) and again after it has read the payload, and returns both in its answer. Every
//! [`TransportResult`] therefore carries three latency distributions, from
//! `hdrhistogram` histograms (ns, 3 significant digits):
//!
//! - [`TransportResult::one_way`]: timestamp written → message delivered to the receiver;
//! - [`TransportResult::one_way_read`]: timestamp written → receiver has read the payload;
//! - [`TransportResult::round_trip`]: timestamp written → answer received (and, in round-trip
//!   mode, read) by the sender.
//!
//! # API (what `pegsim bench transport` calls)
//!
//! ```no_run
//! use pegsim_bench::{run, table, svg_latency_vs_payload, TransportBenchConfig, Transport, Wait};
//! let cfg = TransportBenchConfig {
//!     transports: vec![Transport::Iceoryx2, Transport::Uds],
//!     payloads: vec![64, 1 << 20],
//!     waits: vec![Wait::Block],
//!     samples: 2_000,
//!     ..TransportBenchConfig::default()
//! };
//! let results = run(&cfg)?;                       // Vec<TransportResult>, serde::Serialize
//! println!("{}", table(&results));                // fixed-width text table
//! std::fs::write("latency.svg", svg_latency_vs_payload(&results))?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! - [`run`] / [`run_with`] (with a progress callback) run the whole matrix, one case after the
//!   other, and stop at the first error;
//! - [`cli::TransportArgs`] is a ready `clap::Args` with every option (flatten it into the
//!   `bench transport` subcommand) and [`cli::run_transport`] does what the subcommand should:
//!   run, print the table (or JSON with `--json`), write `transport.json` and
//!   `transport-latency.svg` into `--out`;
//! - the peer process is the binary `pegsim-bench-peer` of this crate. [`run`] looks for it
//!   next to the current executable (and one directory up, for test binaries in `deps/`),
//!   unless [`TransportBenchConfig::peer_binary`] or the environment variable
//!   `PEGSIM_BENCH_PEER` names it. A program that calls [`run`] must therefore be built in the
//!   same workspace build as this crate's binary (`cargo build` builds both).
//!
//! CPU time per message is the CPU time (user + system, from `CLOCK_THREAD_CPUTIME_ID` and
//! `CLOCK_PROCESS_CPUTIME_ID`) of the runner's thread and of the whole peer process over the
//! recorded exchanges, divided by the number of samples.

#![warn(missing_docs)]
// Benchmarks measure and plot; nothing here feeds a game, so std math (log scales) is fine.
#![allow(clippy::disallowed_methods)]

pub mod cli;
pub mod delay;
mod futex;
pub mod game;
mod game_report;
mod ice;
mod matrix;
pub mod page;
pub mod payload;
pub mod peer;
mod report;
mod sock;
pub mod sys;

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use hdrhistogram::Histogram;

pub use matrix::{LatencyStats, Mode, Transport, TransportBenchConfig, TransportResult, Wait};
pub use payload::{HEADER_BYTES, ICEORYX2_PAYLOADS};
pub use report::{svg_latency_vs_payload, table};

use payload::Header;
use peer::Peer;

/// How long the runner or the peer waits for any one message (or the handshake) before it
/// gives up.
pub const TIMEOUT: Duration = Duration::from_secs(20);

/// Default spin time of `spin-then-block` (the same as pegsim's own wait strategy).
pub const DEFAULT_SPIN: Duration = Duration::from_micros(50);

/// Why the benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The configuration is not runnable.
    #[error("invalid benchmark configuration: {0}")]
    Config(String),
    /// The peer executable was not found.
    #[error("the peer executable {name} is not in {dir} (build it with `cargo build -p pegsim-bench`, or set PEGSIM_BENCH_PEER)")]
    PeerMissing {
        /// File name looked for.
        name: String,
        /// Where.
        dir: String,
    },
    /// The peer process failed or could not be started.
    #[error("benchmark peer: {what}{}", if .stderr.is_empty() { String::new() } else { format!("; its stderr: {}", .stderr.trim_end()) })]
    Peer {
        /// What went wrong.
        what: String,
        /// What the peer wrote to stderr.
        stderr: String,
    },
    /// pegsim's iceoryx2 wiring failed.
    #[error(transparent)]
    Transport(#[from] pegsim_transport::TransportError),
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {what}: {reason}")]
    Iceoryx2 {
        /// What was attempted.
        what: String,
        /// Why.
        reason: String,
    },
    /// A socket or file operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was attempted.
        what: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Nothing arrived within [`TIMEOUT`].
    #[error("timed out after {timeout:?} waiting for {0}", timeout = TIMEOUT)]
    Timeout(String),
    /// A message was not what the protocol says.
    #[error("protocol: {0}")]
    Protocol(String),
    /// The process received SIGINT or SIGTERM.
    #[error("interrupted by a signal")]
    Interrupted,
    /// CPU pinning failed.
    #[error("CPU pinning: {0}")]
    Pin(String),
}

impl BenchError {
    pub(crate) fn io(what: impl Into<String>, source: std::io::Error) -> BenchError {
        BenchError::Io {
            what: what.into(),
            source,
        }
    }

    pub(crate) fn ice(what: impl Into<String>, reason: impl std::fmt::Debug) -> BenchError {
        BenchError::Iceoryx2 {
            what: what.into(),
            reason: format!("{reason:?}"),
        }
    }
}

/// One case of the matrix, as the runner and the peer both see it.
#[derive(Debug, Clone)]
pub(crate) struct Case {
    pub transport: Transport,
    pub wait: Wait,
    pub mode: Mode,
    pub payload: usize,
    pub samples: usize,
    pub warmup: usize,
}

impl Case {
    pub(crate) fn exchanges(&self) -> usize {
        self.warmup + self.samples
    }

    /// Bytes of the answer.
    pub(crate) fn answer_bytes(&self) -> usize {
        match self.mode {
            Mode::OneWay => HEADER_BYTES,
            Mode::RoundTrip => self.payload,
        }
    }
}

/// The runner's side of one transport: send ping `seq` and wait for its answer.
pub(crate) trait Link {
    /// Returns the answer's header (the ping's `t_send`, the peer's `t_recv` and `t_read`) and
    /// the clock when the runner had the answer (and had read it, in round-trip mode).
    fn exchange(&mut self, seq: u64, peer: &mut Peer) -> Result<(Header, u64), BenchError>;
}

/// Measurements of one case before they become a [`TransportResult`].
pub(crate) struct Measured {
    one_way: Histogram<u64>,
    one_way_read: Histogram<u64>,
    round_trip: Histogram<u64>,
    elapsed_ns: u64,
    cpu_runner_ns: u64,
    cpu_peer_ns: u64,
}

fn histogram() -> Histogram<u64> {
    // 1 ns .. 100 s at 3 significant digits (larger values saturate).
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("constant, valid bounds")
}

/// Run the warm-up and the recorded exchanges of a case over `link`, then collect the peer.
pub(crate) fn drive(
    link: &mut dyn Link,
    mut peer: Peer,
    case: &Case,
) -> Result<Measured, BenchError> {
    let result = (|| {
        for seq in 0..case.warmup as u64 {
            link.exchange(seq, &mut peer)?;
        }
        let mut m = Measured {
            one_way: histogram(),
            one_way_read: histogram(),
            round_trip: histogram(),
            elapsed_ns: 0,
            cpu_runner_ns: 0,
            cpu_peer_ns: 0,
        };
        let cpu0 = sys::thread_cpu_ns();
        let t0 = sys::now_ns();
        for seq in case.warmup as u64..case.exchanges() as u64 {
            let (h, t_done) = link.exchange(seq, &mut peer)?;
            if h.t_recv < h.t_send || h.t_read < h.t_recv || t_done < h.t_read {
                return Err(BenchError::Protocol(format!(
                    "timestamps out of order in exchange {seq}: sent {}, delivered {}, read {}, answered {}",
                    h.t_send, h.t_recv, h.t_read, t_done
                )));
            }
            m.one_way.saturating_record((h.t_recv - h.t_send).max(1));
            m.one_way_read
                .saturating_record((h.t_read - h.t_send).max(1));
            m.round_trip.saturating_record((t_done - h.t_send).max(1));
        }
        m.elapsed_ns = sys::now_ns() - t0;
        m.cpu_runner_ns = sys::thread_cpu_ns().saturating_sub(cpu0);
        Ok(m)
    })();
    match result {
        Ok(mut m) => {
            m.cpu_peer_ns = peer.finish()?;
            Ok(m)
        }
        Err(e) => Err(peer.fail(e)),
    }
}

/// A file of one case (a socket, a shared mapping) that the runner removes when the case ends,
/// however it ends.
pub(crate) struct RemovedOnDrop(pub std::path::PathBuf);

impl Drop for RemovedOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

static RUNS: AtomicU64 = AtomicU64::new(0);

/// A name unique to this process and case: iceoryx2 node and service names, socket paths.
pub(crate) fn run_id() -> String {
    format!(
        "bench{}x{}",
        std::process::id(),
        RUNS.fetch_add(1, Ordering::Relaxed)
    )
}

/// Run the matrix; see [`run_with`].
pub fn run(cfg: &TransportBenchConfig) -> Result<Vec<TransportResult>, BenchError> {
    run_with(cfg, |_, _, _| {})
}

/// Run the matrix (transports × waits × modes × payloads, in that nesting order), calling
/// `progress(done, total, &row)` after each case. Stops at the first error. The calling thread
/// is pinned to `cfg.pin.0` for the duration of the call, if asked.
pub fn run_with(
    cfg: &TransportBenchConfig,
    mut progress: impl FnMut(usize, usize, &TransportResult),
) -> Result<Vec<TransportResult>, BenchError> {
    cfg.validate()?;
    let peer_binary = match &cfg.peer_binary {
        Some(p) => p.clone(),
        None => peer::peer_binary()?,
    };
    let _affinity = match cfg.pin {
        Some((runner, _)) => sys::AffinityGuard::pin(runner).map_err(BenchError::Pin)?,
        None => sys::AffinityGuard::none(),
    };
    if cfg.transports.contains(&Transport::Iceoryx2) {
        pegsim_transport::cleanup_abandoned_runs();
    }
    let total = cfg.cases();
    let mut rows = Vec::with_capacity(total);
    for &transport in &cfg.transports {
        for &wait in &cfg.waits {
            for &mode in &cfg.modes {
                for &payload in &cfg.payloads {
                    let case = Case {
                        transport,
                        wait,
                        mode,
                        payload,
                        samples: cfg.samples,
                        warmup: cfg.warmup,
                    };
                    let peer_cpu = cfg.pin.map(|(_, p)| p);
                    let m = match transport {
                        Transport::Iceoryx2 => ice::run_case(&case, &peer_binary, peer_cpu)?,
                        Transport::Uds | Transport::Tcp => {
                            sock::run_case(&case, &peer_binary, peer_cpu)?
                        }
                        Transport::Futex => futex::run_case(&case, &peer_binary, peer_cpu)?,
                    };
                    let row = result_row(&case, cfg.pin, &m);
                    progress(rows.len() + 1, total, &row);
                    rows.push(row);
                }
            }
        }
    }
    Ok(rows)
}

fn result_row(case: &Case, pin: Option<(usize, usize)>, m: &Measured) -> TransportResult {
    let secs = m.elapsed_ns as f64 / 1e9;
    TransportResult {
        transport: case.transport,
        wait: case.wait,
        mode: case.mode,
        payload_bytes: case.payload,
        samples: case.samples,
        warmup: case.warmup,
        pin,
        one_way: LatencyStats::from_histogram(&m.one_way),
        one_way_read: LatencyStats::from_histogram(&m.one_way_read),
        round_trip: LatencyStats::from_histogram(&m.round_trip),
        elapsed_s: secs,
        messages_per_s: if secs > 0.0 {
            case.samples as f64 / secs
        } else {
            0.0
        },
        cpu_runner_ns: m.cpu_runner_ns,
        cpu_peer_ns: m.cpu_peer_ns,
        cpu_ns_per_msg: (m.cpu_runner_ns + m.cpu_peer_ns) as f64 / case.samples as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for w in ["block", "spin", "spin-then-block", "spin-then-block:200"] {
            assert_eq!(w.parse::<Wait>().map(|w| w.to_string()), Ok(w.to_string()));
        }
        assert_eq!(
            "spin-then-block:50".parse::<Wait>(),
            Ok(Wait::SpinThenBlock(DEFAULT_SPIN))
        );
        assert!("nap".parse::<Wait>().is_err());
        for t in Transport::ALL {
            assert_eq!(t.name().parse::<Transport>(), Ok(t));
        }
        for m in [Mode::OneWay, Mode::RoundTrip] {
            assert_eq!(m.name().parse::<Mode>(), Ok(m));
        }
    }

    #[test]
    fn validation_rejects_unrunnable_matrices() {
        let ok = TransportBenchConfig::default();
        assert!(ok.validate().is_ok());
        assert_eq!(ok.cases(), 48);
        let small = TransportBenchConfig {
            payloads: vec![16],
            ..ok.clone()
        };
        assert!(small.validate().is_err());
        let odd = TransportBenchConfig {
            payloads: vec![1000],
            ..ok.clone()
        };
        assert!(odd.validate().is_err());
        let sockets_only = TransportBenchConfig {
            transports: vec![Transport::Uds],
            ..odd
        };
        assert!(sockets_only.validate().is_ok());
        let none = TransportBenchConfig { samples: 0, ..ok };
        assert!(none.validate().is_err());
    }

    #[test]
    fn result_rows_serialise_with_names() {
        let mut h = histogram();
        for v in 1..=1000u64 {
            h.saturating_record(v * 1000);
        }
        let s = LatencyStats::from_histogram(&h);
        assert!(s.p50_ns <= s.p99_ns && s.p99_ns <= s.max_ns && s.count == 1000);
        let json = serde_json::to_value(Wait::SpinThenBlock(DEFAULT_SPIN)).ok();
        assert_eq!(json, Some(serde_json::json!("spin-then-block")));
        assert_eq!(
            serde_json::to_value(Mode::RoundTrip).ok(),
            Some(serde_json::json!("round-trip"))
        );
    }
}
