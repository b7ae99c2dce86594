//! The transport benchmark's matrix and results: which transports, wait strategies, payloads
//! and modes a run measures ([`TransportBenchConfig`]), and what it found per case
//! ([`TransportResult`], [`LatencyStats`]); the types `transport.json` is made of.

use std::path::PathBuf;
use std::time::Duration;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize, Serializer};

use crate::{report, BenchError, DEFAULT_SPIN, HEADER_BYTES, ICEORYX2_PAYLOADS};

/// The transport between the two processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// iceoryx2 inter-process zero-copy publish-subscribe (plus an event service for wake-ups).
    Iceoryx2,
    /// Unix domain stream socket.
    Uds,
    /// TCP on 127.0.0.1 with `TCP_NODELAY`.
    Tcp,
    /// Shared memory and a plain futex: the wake-up floor without a socket (not a transport
    /// pegsim plays over; see the `futex` module).
    Futex,
}

impl Transport {
    /// All transports.
    pub const ALL: [Transport; 4] = [
        Transport::Iceoryx2,
        Transport::Uds,
        Transport::Tcp,
        Transport::Futex,
    ];

    /// The name used on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Uds => "uds",
            Transport::Tcp => "tcp",
            Transport::Futex => "futex",
        }
    }
}

impl std::fmt::Display for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> Result<Transport, String> {
        match s {
            "iceoryx2" | "iox2" => Ok(Transport::Iceoryx2),
            "uds" | "unix" => Ok(Transport::Uds),
            "tcp" => Ok(Transport::Tcp),
            "futex" => Ok(Transport::Futex),
            other => Err(format!(
                "transport must be iceoryx2, uds, tcp or futex, got {other:?}"
            )),
        }
    }
}

/// How the receiving side of each process waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wait {
    /// Block in the kernel until woken: iceoryx2 sends an event notification with every
    /// message and the receiver waits on its listener (the peer through pegsim's
    /// [`pegsim_transport::Waiter`], a WaitSet); sockets do a blocking `read`.
    Block,
    /// Busy-poll: iceoryx2 calls `receive()` in a loop and sends no notifications; sockets are
    /// non-blocking and `read` in a loop.
    Spin,
    /// Poll for the given time, then block as with [`Wait::Block`] (iceoryx2 notifies every
    /// message; sockets `poll(2)` after the spin).
    SpinThenBlock(Duration),
}

impl Wait {
    /// The three strategies, `spin-then-block` with [`DEFAULT_SPIN`].
    pub const ALL: [Wait; 3] = [Wait::Block, Wait::Spin, Wait::SpinThenBlock(DEFAULT_SPIN)];

    /// Until when (ns, the clock of [`crate::sys::now_ns`]) a wait that began at `start` spins
    /// before it blocks: `start` for block, never for spin.
    pub(crate) fn spin_until(self, start: u64) -> u64 {
        match self {
            Wait::Block => start,
            Wait::Spin => u64::MAX,
            Wait::SpinThenBlock(d) => start + d.as_nanos() as u64,
        }
    }
}

impl std::fmt::Display for Wait {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Wait::Block => f.write_str("block"),
            Wait::Spin => f.write_str("spin"),
            Wait::SpinThenBlock(d) if *d == DEFAULT_SPIN => f.write_str("spin-then-block"),
            Wait::SpinThenBlock(d) => write!(f, "spin-then-block:{}", d.as_micros()),
        }
    }
}

impl std::str::FromStr for Wait {
    type Err = String;
    /// `block`, `spin`, `spin-then-block` or `spin-then-block:<µs>`.
    fn from_str(s: &str) -> Result<Wait, String> {
        match s {
            "block" => Ok(Wait::Block),
            "spin" => Ok(Wait::Spin),
            "spin-then-block" => Ok(Wait::SpinThenBlock(DEFAULT_SPIN)),
            other => match other.strip_prefix("spin-then-block:") {
                Some(us) => us
                    .parse::<u64>()
                    .map(|us| Wait::SpinThenBlock(Duration::from_micros(us)))
                    .map_err(|_| format!("spin time must be microseconds, got {us:?}")),
                None => Err(format!(
                    "wait must be block, spin, spin-then-block or spin-then-block:<µs>, got {other:?}"
                )),
            },
        }
    }
}

impl Serialize for Wait {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Wait {
    /// The command-line spelling, as [`Wait`]'s `Serialize` writes it.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Wait, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// What the peer sends back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The ping carries the payload; the answer is a 32-byte acknowledgement.
    OneWay,
    /// The answer is a full-size message too (an echo).
    RoundTrip,
}

impl Mode {
    /// The name used on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            Mode::OneWay => "one-way",
            Mode::RoundTrip => "round-trip",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "one-way" | "oneway" => Ok(Mode::OneWay),
            "round-trip" | "roundtrip" | "rtt" => Ok(Mode::RoundTrip),
            other => Err(format!("mode must be one-way or round-trip, got {other:?}")),
        }
    }
}

/// The benchmark matrix: every transport × wait × payload × mode is one case (one peer
/// process, `warmup` unrecorded exchanges, then `samples` recorded ones).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TransportBenchConfig {
    /// Transports to measure.
    pub transports: Vec<Transport>,
    /// Message sizes in bytes, header included (≥ [`HEADER_BYTES`]; for iceoryx2 one of
    /// [`ICEORYX2_PAYLOADS`]).
    pub payloads: Vec<usize>,
    /// Wait strategies.
    pub waits: Vec<Wait>,
    /// Modes.
    pub modes: Vec<Mode>,
    /// Recorded exchanges per case.
    pub samples: usize,
    /// Unrecorded exchanges before them.
    pub warmup: usize,
    /// Pin the runner (the calling thread, restored afterwards) to the first CPU and the peer
    /// to the second.
    pub pin: Option<(usize, usize)>,
    /// The `pegsim-bench-peer` executable; `None`: `PEGSIM_BENCH_PEER`, else next to the
    /// current executable.
    #[serde(skip)]
    pub peer_binary: Option<PathBuf>,
}

impl Default for TransportBenchConfig {
    /// The full matrix of issue 6: iceoryx2, uds, tcp × 64 B, 4 KiB, 64 KiB, 1 MiB × block,
    /// spin, spin-then-block, one-way, 10 000 samples after 1 000 warm-up exchanges, unpinned.
    fn default() -> Self {
        TransportBenchConfig {
            transports: Transport::ALL.to_vec(),
            payloads: vec![64, 4 << 10, 64 << 10, 1 << 20],
            waits: Wait::ALL.to_vec(),
            modes: vec![Mode::OneWay],
            samples: 10_000,
            warmup: 1_000,
            pin: None,
            peer_binary: None,
        }
    }
}

impl TransportBenchConfig {
    /// Number of cases of the matrix.
    pub fn cases(&self) -> usize {
        self.transports.len() * self.waits.len() * self.modes.len() * self.payloads.len()
    }

    /// Check the matrix before anything runs.
    pub fn validate(&self) -> Result<(), BenchError> {
        let bad = |m: String| Err(BenchError::Config(m));
        if self.cases() == 0 {
            return bad("empty matrix: give at least one transport, payload, wait and mode".into());
        }
        if self.samples == 0 {
            return bad("samples must be at least 1".into());
        }
        for &p in &self.payloads {
            if p < HEADER_BYTES {
                return bad(format!(
                    "payload {p} B is smaller than the {HEADER_BYTES}-byte header"
                ));
            }
            if p > 64 << 20 {
                return bad(format!("payload {p} B is larger than 64 MiB"));
            }
            if self.transports.contains(&Transport::Iceoryx2) && !ICEORYX2_PAYLOADS.contains(&p) {
                return bad(format!(
                    "iceoryx2 payload sizes are {}; {p} B is not one of them",
                    ICEORYX2_PAYLOADS
                        .iter()
                        .map(|s| report::bytes_label(*s))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        if let Some((a, b)) = self.pin {
            // CpuSet holds 1024 CPUs; whether the CPU exists, sched_setaffinity says.
            if a >= 1024 || b >= 1024 {
                return bad(format!(
                    "CPU pinning {a},{b}: CPU numbers must be below 1024"
                ));
            }
        }
        Ok(())
    }
}

/// Latency distribution of one case, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Recorded values (= samples).
    pub count: u64,
    /// Smallest.
    pub min_ns: u64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
}

impl LatencyStats {
    /// The figures of a histogram (values in ns).
    pub fn from_histogram(h: &Histogram<u64>) -> LatencyStats {
        LatencyStats {
            count: h.len(),
            min_ns: h.min(),
            p50_ns: h.value_at_quantile(0.50),
            p90_ns: h.value_at_quantile(0.90),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            max_ns: h.max(),
            mean_ns: h.mean(),
        }
    }
}

/// The figures of one case (one row of the table). Serialises to JSON as is.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TransportResult {
    /// Transport.
    pub transport: Transport,
    /// Wait strategy of both processes.
    pub wait: Wait,
    /// What the peer answers.
    pub mode: Mode,
    /// Message size in bytes, header included.
    pub payload_bytes: usize,
    /// Recorded exchanges.
    pub samples: usize,
    /// Unrecorded exchanges before them.
    pub warmup: usize,
    /// (runner CPU, peer CPU), if pinned.
    pub pin: Option<(usize, usize)>,
    /// Timestamp written by the sender → message delivered to the receiver.
    pub one_way: LatencyStats,
    /// Timestamp written by the sender → receiver has read the payload.
    pub one_way_read: LatencyStats,
    /// Timestamp written by the sender → answer back at the sender (and read, in round-trip
    /// mode).
    pub round_trip: LatencyStats,
    /// Wall time of the recorded exchanges, seconds.
    pub elapsed_s: f64,
    /// Recorded exchanges per second (one ping and its answer each).
    pub messages_per_s: f64,
    /// CPU time of the runner thread over the recorded exchanges, ns.
    pub cpu_runner_ns: u64,
    /// CPU time of the peer process over the recorded exchanges, ns.
    pub cpu_peer_ns: u64,
    /// (runner + peer CPU time) / samples, ns.
    pub cpu_ns_per_msg: f64,
}

impl TransportResult {
    /// The distribution the mode is about: [`Self::one_way`] in one-way mode,
    /// [`Self::round_trip`] in round-trip mode.
    pub fn primary(&self) -> &LatencyStats {
        match self.mode {
            Mode::OneWay => &self.one_way,
            Mode::RoundTrip => &self.round_trip,
        }
    }
}
