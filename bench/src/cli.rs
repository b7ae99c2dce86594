//! Command-line glue for `pegsim bench transport`: flatten [`TransportArgs`] into the
//! subcommand and call [`run_transport`].
//!
//! ```no_run
//! # use clap::Parser;
//! #[derive(clap::Parser)]
//! struct Cli {
//!     #[command(flatten)]
//!     transport: pegsim_bench::cli::TransportArgs,
//! }
//! let cli = Cli::parse();
//! if let Err(e) = pegsim_bench::cli::run_transport(&cli.transport) {
//!     eprintln!("{e}");
//!     std::process::exit(1);
//! }
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::{
    run_with, svg_latency_vs_payload, table, BenchError, Mode, Transport, TransportBenchConfig,
    TransportResult, Wait,
};

/// Options of `pegsim bench transport` (a `clap::Args`; lists are comma-separated).
#[derive(Debug, Clone, clap::Args)]
pub struct TransportArgs {
    /// Transports: iceoryx2, uds, tcp, futex (shared memory and a plain futex: the wake-up floor).
    #[arg(long, value_delimiter = ',', default_value = "iceoryx2,uds,tcp,futex")]
    pub transports: Vec<Transport>,
    /// Message sizes, header included: bytes, or with K/KiB/M/MiB (iceoryx2: 64, 256, 1K, 4K,
    /// 16K, 64K, 256K, 1M or 4M).
    #[arg(long, value_delimiter = ',', value_parser = parse_size, default_value = "64,4K,64K,1M")]
    pub payloads: Vec<usize>,
    /// Wait strategies: block, spin, spin-then-block, spin-then-block:<µs>.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "block,spin,spin-then-block"
    )]
    pub waits: Vec<Wait>,
    /// Modes: one-way (answer is a 32-byte ack), round-trip (answer is a full-size echo).
    #[arg(long, value_delimiter = ',', default_value = "one-way")]
    pub modes: Vec<Mode>,
    /// Recorded exchanges per case.
    #[arg(long, default_value_t = 10_000)]
    pub samples: usize,
    /// Unrecorded exchanges per case before them.
    #[arg(long, default_value_t = 1_000)]
    pub warmup: usize,
    /// Pin the runner to CPU A and the peer to CPU B: `--pin A,B`.
    #[arg(long, value_parser = parse_pin)]
    pub pin: Option<(usize, usize)>,
    /// Print the results as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Directory for transport.json and transport-latency.svg.
    #[arg(long, default_value = "results/bench")]
    pub out: PathBuf,
    /// Print no progress on stderr.
    #[arg(long)]
    pub quiet: bool,
}

impl TransportArgs {
    /// The benchmark configuration these options ask for.
    pub fn config(&self) -> TransportBenchConfig {
        TransportBenchConfig {
            transports: self.transports.clone(),
            payloads: self.payloads.clone(),
            waits: self.waits.clone(),
            modes: self.modes.clone(),
            samples: self.samples,
            warmup: self.warmup,
            pin: self.pin,
            peer_binary: None,
        }
    }
}

/// `64`, `4K`, `4KiB`, `64k`, `1M`, `1MiB` → bytes.
pub fn parse_size(s: &str) -> Result<usize, String> {
    let t = s.trim();
    let (num, mult) = match t.find(|c: char| !c.is_ascii_digit()) {
        None => (t, 1),
        Some(i) => {
            let mult = match t[i..].trim().to_ascii_lowercase().as_str() {
                "b" => 1,
                "k" | "kib" | "kb" => 1 << 10,
                "m" | "mib" | "mb" => 1 << 20,
                other => return Err(format!("unknown size unit {other:?} in {s:?}")),
            };
            (&t[..i], mult)
        }
    };
    num.parse::<usize>()
        .map(|n| n * mult)
        .map_err(|_| format!("size must be a number with an optional K/M unit, got {s:?}"))
}

/// `A,B` → (A, B).
pub fn parse_pin(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("--pin takes two CPUs, A,B; got {s:?}"))?;
    let cpu = |x: &str| {
        x.trim()
            .parse::<usize>()
            .map_err(|_| format!("CPU must be a number, got {x:?}"))
    };
    Ok((cpu(a)?, cpu(b)?))
}

/// What the machine is, for the JSON file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Machine {
    /// CPU model, from /proc/cpuinfo.
    pub cpu: String,
    /// CPUs this process may use.
    pub cpus: usize,
    /// Kernel release, from /proc/sys/kernel/osrelease.
    pub kernel: String,
    /// /proc/loadavg when the run ended: other work on the machine disturbs the figures,
    /// spinning ones most.
    pub load_average: String,
}

impl Machine {
    /// Read the description of this machine.
    pub fn this() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "unknown".into());
        let load_average = std::fs::read_to_string("/proc/loadavg")
            .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .unwrap_or_else(|_| "unknown".into());
        Machine {
            cpu,
            cpus: crate::sys::available_cpus(),
            kernel,
            load_average,
        }
    }
}

/// The JSON file `transport.json`, written by `pegsim bench transport` and read back by the
/// benchmark page.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// The machine.
    pub machine: Machine,
    /// The matrix.
    pub config: TransportBenchConfig,
    /// One row per case.
    pub results: Vec<TransportResult>,
}

/// Run the benchmark as `pegsim bench transport` does: progress on stderr, the table (or, with
/// `--json`, the JSON report) on stdout, `transport.json` and `transport-latency.svg` in
/// `--out`. Returns the rows.
pub fn run_transport(args: &TransportArgs) -> Result<Vec<TransportResult>, BenchError> {
    let cfg = args.config();
    cfg.validate()?;
    let quiet = args.quiet;
    let results = run_with(&cfg, |done, total, r| {
        if !quiet {
            eprintln!(
                "[{done}/{total}] {} {} {} {}: one-way p50 {:.2} µs, p99 {:.2} µs",
                r.transport,
                r.wait,
                r.mode,
                crate::report::bytes_label(r.payload_bytes),
                r.one_way.p50_ns as f64 / 1000.0,
                r.one_way.p99_ns as f64 / 1000.0
            );
        }
    })?;
    let report = Report {
        machine: Machine::this(),
        config: cfg,
        results,
    };
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| BenchError::Config(format!("JSON: {e}")))?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| BenchError::io(format!("create {}", args.out.display()), e))?;
    let json_path = args.out.join("transport.json");
    let svg_path = args.out.join("transport-latency.svg");
    std::fs::write(&json_path, format!("{json}\n"))
        .map_err(|e| BenchError::io(format!("write {}", json_path.display()), e))?;
    std::fs::write(&svg_path, svg_latency_vs_payload(&report.results))
        .map_err(|e| BenchError::io(format!("write {}", svg_path.display()), e))?;
    if args.json {
        println!("{json}");
    } else {
        print!("{}", table(&report.results));
    }
    if !quiet {
        eprintln!("wrote {} and {}", json_path.display(), svg_path.display());
    }
    Ok(report.results)
}

/// Options of `pegsim bench page`.
#[derive(Debug, Clone, clap::Args)]
pub struct PageArgs {
    /// The transport benchmark's `transport.json`.
    #[arg(long)]
    pub transport_json: PathBuf,
    /// The game benchmark's `game.json`.
    #[arg(long)]
    pub game_json: PathBuf,
    /// `rustc --version` of the build.
    #[arg(long, default_value = "")]
    pub rustc: String,
    /// The commit benchmarked.
    #[arg(long, default_value = "")]
    pub commit: String,
    /// When (UTC).
    #[arg(long, default_value = "")]
    pub date: String,
    /// A command line that made the figures (repeatable).
    #[arg(long = "command")]
    pub commands: Vec<String>,
    /// A plot to show: `title=relative/path.svg` (repeatable).
    #[arg(long = "image")]
    pub images: Vec<String>,
    /// The page to write.
    #[arg(long, default_value = "docs/bench.md")]
    pub out: PathBuf,
}

/// Write the benchmark page from the two JSON files.
pub fn run_page(args: &PageArgs) -> Result<(), BenchError> {
    fn read<T: serde::de::DeserializeOwned>(p: &PathBuf, what: &str) -> Result<T, BenchError> {
        let text = std::fs::read_to_string(p)
            .map_err(|e| BenchError::io(format!("read {}", p.display()), e))?;
        // A file of an older or newer pegsim names the field it lacks or does not know.
        serde_json::from_str(&text)
            .map_err(|e| BenchError::Config(format!("{} is not a {what} report: {e}", p.display())))
    }
    let images = args
        .images
        .iter()
        .map(|i| {
            i.split_once('=')
                .map(|(t, p)| (t.to_string(), p.to_string()))
                .ok_or_else(|| BenchError::Config(format!("--image takes title=path, got {i:?}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let ctx = crate::page::PageContext {
        rustc: args.rustc.clone(),
        commit: args.commit.clone(),
        date: args.date.clone(),
        commands: args.commands.clone(),
        images,
    };
    let transport: Report = read(&args.transport_json, "`pegsim bench transport`")?;
    let game: crate::game::GameFile = read(&args.game_json, "`pegsim bench game`")?;
    let page = crate::page::render(&transport, &game, &ctx);
    std::fs::write(&args.out, page)
        .map_err(|e| BenchError::io(format!("write {}", args.out.display()), e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        t: TransportArgs,
    }

    #[test]
    fn sizes_and_pins_parse() {
        assert_eq!(parse_size("64"), Ok(64));
        assert_eq!(parse_size("4K"), Ok(4096));
        assert_eq!(parse_size("64KiB"), Ok(65536));
        assert_eq!(parse_size("1M"), Ok(1 << 20));
        assert!(parse_size("1G").is_err());
        assert_eq!(parse_pin("0,1"), Ok((0, 1)));
        assert!(parse_pin("0").is_err());
    }

    #[test]
    fn defaults_are_the_full_matrix() {
        let cli = Cli::try_parse_from(["x"]).expect("defaults parse");
        let cfg = cli.t.config();
        assert_eq!(cfg.transports, Transport::ALL.to_vec());
        assert_eq!(cfg.payloads, vec![64, 4096, 65536, 1 << 20]);
        assert_eq!(cfg.waits, Wait::ALL.to_vec());
        assert_eq!(cfg.cases(), 48);
        let cli = Cli::try_parse_from([
            "x",
            "--transports",
            "uds",
            "--payloads",
            "1K",
            "--waits",
            "spin-then-block:20",
            "--modes",
            "one-way,round-trip",
            "--pin",
            "1,0",
        ])
        .expect("options parse");
        let cfg = cli.t.config();
        assert_eq!(cfg.cases(), 2);
        assert_eq!(cfg.pin, Some((1, 0)));
    }
}
