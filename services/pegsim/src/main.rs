//! `pegsim`: the command-line tool. Parses arguments into a validated command, runs it, and
//! prints the error chain (exit code 2 for bad input, 1 for failures).

use pegsim_geometry::LoadScenario;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use pegsim::batch::BatchSummary;
use pegsim::export::{export, ExportFormat};
use pegsim::inproc::{header, simulate};
use pegsim_interfaces::scenario::{EvaderStrategy, PursuerStrategy, Scenario, ScenarioError};
use pegsim_world::recording::{read_file, Recorder};

#[derive(Parser, Debug)]
#[command(
    name = "pegsim",
    version,
    about = "Multi-robot pursuit-evasion simulator (three pursuers, one evader)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Play one game in one process and print its summary.
    Sim {
        /// `paper` (built in) or a scenario TOML file.
        #[arg(long, default_value = "paper")]
        scenario: String,
        /// Game seed (the evader's start and the agents' random choices).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Override the scenario's sweep.
        #[arg(long, value_enum)]
        sweep: Option<SweepArg>,
        #[command(flatten)]
        strategies: StrategyArgs,
        /// Write the recording to this file (refused if it exists); FILE.mcap writes MCAP for
        /// Foxglove instead of pegsim's own format.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Print one JSON object instead of the human summary.
        #[arg(long)]
        json: bool,
    },
    /// Play one game with one process per robot over iceoryx2 (world, coordinator, three
    /// pursuers, evader) and print its summary.
    Run {
        /// When a process misses its deadline: pause (hold the clock) or stall (run on).
        #[arg(long, default_value = "pause")]
        policy: pegsim_transport::LossPolicy,
        /// Restart processes that die: always or never.
        #[arg(long, value_enum, default_value = "never")]
        restart: RestartArg,
        /// Most restarts per process.
        #[arg(long, default_value_t = 5)]
        restart_limit: u32,
        /// Wait before restarting a process, ms.
        #[arg(long, default_value_t = 50)]
        backoff_ms: u64,
        /// `paper` (built in) or a scenario TOML file.
        #[arg(long, default_value = "paper")]
        scenario: String,
        /// Game seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Override the scenario's sweep.
        #[arg(long, value_enum)]
        sweep: Option<SweepArg>,
        /// Run id (service names start with pegsim/<run-id>/); default: a fresh one.
        #[arg(long)]
        run_id: Option<String>,
        /// How long the world waits for a tick's commands, ms.
        #[arg(long, default_value_t = 5000)]
        deadline_ms: u64,
        /// Wait strategy of every process: block, spin-then-block, spin-then-block:<µs>.
        #[arg(long, default_value = "block")]
        wait: pegsim_transport::WaitStrategy,
        /// How the processes talk: iceoryx2 (shared memory) or uds (Unix domain sockets; no
        /// fault tolerance).
        #[arg(long, default_value = "iceoryx2")]
        transport: pegsim_transport::TransportKind,
        /// A synthetic sensor frame of this many bytes (a multiple of 8) from the world to
        /// every agent every tick, read whole by the agent.
        #[arg(long, default_value = "0", value_parser = pegsim_bench::cli::parse_size)]
        sensor_bytes: usize,
        /// Write the recording to this file (refused if it exists); FILE.mcap writes MCAP for
        /// Foxglove instead of pegsim's own format.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Pace ticks to the wall clock (for `pegsim watch`).
        #[arg(long)]
        realtime: bool,
        /// Serve the game live to Foxglove/Lichtblick over the Foxglove WebSocket protocol on
        /// ADDR (default 127.0.0.1:8765); add --realtime to make it watchable.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        foxglove: Option<std::net::SocketAddr>,
        /// With --realtime: game seconds per wall second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Print one JSON object instead of the human summary.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks (speed lives here, never in tests).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Fault drills: play supervised games and SIGKILL processes at seeded-random moments.
    Chaos(pegsim::chaos::ChaosArgs),
    /// Show a live run in the terminal (start it with `pegsim run --realtime`).
    Watch {
        /// The run to watch; default: the only live one.
        #[arg(long)]
        run_id: Option<String>,
        /// Give up after this long without ground truth, seconds.
        #[arg(long, default_value_t = 10.0)]
        quiet_s: f64,
    },
    /// Play many independent games in parallel and summarise them (`batch merge DIR...` merges
    /// shards).
    #[command(args_conflicts_with_subcommands = true)]
    Batch(BatchArgs),
    /// Write a recording's per-tick ground truth as CSV or JSON lines, or the whole game as
    /// an MCAP file for Foxglove.
    Export {
        /// The recording.
        file: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value = "csv")]
        format: FormatArg,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Studies: Table 1 beside the paper's, capture maps, parameter sweeps, random rooms
    /// (tables, CSV and SVG plots under --out).
    Study(pegsim::study::StudyArgs),
    /// Draw a recording's trajectories as SVG.
    Plot {
        /// The recording.
        file: PathBuf,
        /// Output SVG file.
        #[arg(long, default_value = "trajectories.svg")]
        out: PathBuf,
    },
}

/// `--pursuers NAME` / `--evader NAME`: override the scenario's strategies.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
struct StrategyArgs {
    /// Override the pursuers' strategy: paper, improved, voronoi, gate-guard, greedy.
    #[arg(long, value_name = "NAME")]
    pursuers: Option<PursuerStrategy>,
    /// Override the evader's strategy: paper, random-walk, gate-aware.
    #[arg(long, value_name = "NAME")]
    evader: Option<EvaderStrategy>,
}

impl StrategyArgs {
    fn apply(self, scenario: &mut Scenario) {
        if let Some(p) = self.pursuers {
            scenario.set_pursuer_strategy(p);
        }
        if let Some(e) = self.evader {
            scenario.set_evader_strategy(e);
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
enum SweepArg {
    Default,
    Paper,
}

#[derive(Subcommand, Debug)]
enum BenchWhat {
    /// Transport latency between two processes: iceoryx2 against Unix sockets and TCP.
    Transport(pegsim_bench::cli::TransportArgs),
    /// Batch throughput (games/s at 1 and 2 jobs) and ns per part of a tick (World::step,
    /// observations, decisions).
    Throughput(pegsim::bench_throughput::ThroughputArgs),
    /// Whole games per transport (iceoryx2, uds, in-process), per hop, with sensor frames.
    Game(pegsim::gamebench::GameArgs),
    /// Write the benchmark page (docs/bench.md) from transport.json and game.json.
    Page(pegsim_bench::cli::PageArgs),
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
enum RestartArg {
    Always,
    Never,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
enum BatchSweepArg {
    Default,
    Paper,
    /// Both sweeps over the same seeds.
    Both,
}

#[derive(clap::Args, Debug)]
struct BatchArgs {
    #[command(subcommand)]
    action: Option<BatchAction>,
    /// `paper` (built in) or a scenario TOML file.
    #[arg(long, default_value = "paper")]
    scenario: String,
    /// Games per sweep.
    #[arg(long, default_value_t = 100)]
    runs: u64,
    /// Base seed; game i plays a seed derived from it and i.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Sweep(s) to play (default: the scenario's).
    #[arg(long, value_enum)]
    sweep: Option<BatchSweepArg>,
    #[command(flatten)]
    strategies: StrategyArgs,
    /// Directory for batch.json, games.jsonl, games.csv, summary.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Play only shard K of N (games with index i ≡ K−1 mod N).
    #[arg(long)]
    shard: Option<pegsim::batch::Shard>,
}

#[derive(Subcommand, Debug)]
enum BatchAction {
    /// Merge shard directories into the summary of the whole batch.
    Merge {
        /// Shard directories (each written by `batch --shard K/N --out DIR`).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Also write the merged batch into this directory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum FormatArg {
    Csv,
    Jsonl,
    /// MCAP for Foxglove/Lichtblick: room, robots, /tf, trajectories, events, game state.
    Mcap,
}

/// An error that is the user's input, not a failure: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct UsageError(String);

fn load_scenario(name: &str, sweep: Option<SweepArg>) -> anyhow::Result<Scenario> {
    let mut scenario =
        Scenario::resolve(name).map_err(|e: ScenarioError| UsageError(e.to_string()))?;
    if let Some(s) = sweep {
        scenario.sweep = match s {
            SweepArg::Default => pegsim_interfaces::scenario::SweepKind::Default,
            SweepArg::Paper => pegsim_interfaces::scenario::SweepKind::Paper,
        };
        scenario.source.pursuers.sweep = scenario.sweep;
    }
    // Coordinates within 1 mm of where they must lie were moved there: say so, once.
    for warning in &scenario.warnings {
        eprintln!("pegsim: warning: scenario {name}: {warning}");
    }
    Ok(scenario)
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim {
            scenario,
            seed,
            sweep,
            strategies,
            record,
            json,
        } => {
            let mut scenario = load_scenario(&scenario, sweep)?;
            strategies.apply(&mut scenario);
            let summary = match record {
                Some(path) if pegsim::mcap_export::is_mcap_path(&path) => {
                    if path.exists() {
                        return Err(UsageError(format!(
                            "{} exists; the recording is never overwritten",
                            path.display()
                        ))
                        .into());
                    }
                    let mut recorder = Recorder::new(Vec::new(), &header(&scenario, seed))
                        .map_err(|e| UsageError(e.to_string()))?;
                    let summary = simulate(scenario, seed, &mut recorder)?;
                    let bytes = recorder.into_inner().context("finishing the recording")?;
                    let recording = pegsim_world::recording::read_bytes(&bytes)
                        .context("reading back the recording")?;
                    pegsim::mcap_export::export_to(&recording, Some(&path))?;
                    summary
                }
                Some(path) => {
                    let mut recorder = Recorder::create(&path, &header(&scenario, seed))
                        .map_err(|e| UsageError(e.to_string()))?;
                    let summary = simulate(scenario, seed, &mut recorder)?;
                    recorder.into_inner().context("finishing the recording")?;
                    summary
                }
                None => simulate(scenario, seed, &mut ())?,
            };
            if json {
                println!("{}", serde_json::to_string(&summary)?);
            } else {
                print!("{}", summary.human());
            }
        }
        Command::Chaos(args) => pegsim::chaos::run(args)?,
        Command::Bench {
            what: BenchWhat::Transport(args),
        } => {
            pegsim_bench::cli::run_transport(&args)?;
        }
        Command::Bench {
            what: BenchWhat::Throughput(args),
        } => {
            use pegsim::bench_throughput::{measure, ThroughputError};
            let report =
                measure(&args, &mut |line| eprintln!("  {line}")).map_err(|e| match e {
                    ThroughputError::Usage(m) => anyhow::Error::new(UsageError(m)),
                    other => other.into(),
                })?;
            if args.json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print!("{}", report.human());
            }
        }
        Command::Bench {
            what: BenchWhat::Game(args),
        } => {
            pegsim::gamebench::run(&args)?;
        }
        Command::Bench {
            what: BenchWhat::Page(args),
        } => {
            pegsim_bench::cli::run_page(&args)?;
        }
        Command::Run {
            policy,
            restart,
            restart_limit,
            backoff_ms,
            scenario,
            seed,
            sweep,
            run_id,
            deadline_ms,
            wait,
            transport,
            sensor_bytes,
            record,
            realtime,
            foxglove,
            speed,
            json,
        } => {
            // Validate here, so that bad input is refused before any process starts.
            let loaded = load_scenario(&scenario, sweep)?;
            pegsim_transport::sensor::check_size(sensor_bytes as u64).map_err(UsageError)?;
            if transport == pegsim_transport::TransportKind::Uds && restart == RestartArg::Always {
                return Err(UsageError(
                    "--restart always needs --transport iceoryx2: the uds transport has no fault \
                     tolerance (a process that dies ends the run)"
                        .into(),
                )
                .into());
            }
            // `--record FILE.mcap`: the world records natively beside it; converted at the end.
            let mcap_record = record
                .as_ref()
                .filter(|p| pegsim::mcap_export::is_mcap_path(p))
                .cloned();
            let record = match &mcap_record {
                Some(path) if path.exists() => {
                    return Err(UsageError(format!(
                        "{} exists; the recording is never overwritten",
                        path.display()
                    ))
                    .into())
                }
                Some(path) => Some(pegsim::mcap_export::native_path_for(path)),
                None => record,
            };
            if let Some(path) = &record {
                if path.exists() {
                    return Err(UsageError(format!(
                        "{} exists; the recording is never overwritten",
                        path.display()
                    ))
                    .into());
                }
            }
            if !(speed.is_finite() && speed > 0.0) {
                return Err(
                    UsageError(format!("--speed must be a positive number, got {speed}")).into(),
                );
            }
            let run_id = run_id.unwrap_or_else(pegsim::launcher::fresh_run_id);
            if !pegsim_interfaces::names::valid_run_id(&run_id) {
                return Err(UsageError(format!(
                    "run id {run_id:?} must be 1-64 letters, digits, '-' or '_'"
                ))
                .into());
            }
            let cfg = pegsim::launcher::RunConfig {
                run_id,
                scenario,
                seed,
                sweep: sweep.map(|s| {
                    if s == SweepArg::Paper {
                        "paper".to_string()
                    } else {
                        "default".to_string()
                    }
                }),
                record,
                deadline_ms,
                wait: wait.to_string(),
                realtime,
                speed,
                limit: std::time::Duration::from_secs(3600),
                policy: policy.to_string(),
                restart: restart == RestartArg::Always,
                restart_limit,
                backoff: std::time::Duration::from_millis(backoff_ms),
                kills: Vec::new(),
                child_args: vec![
                    "--transport".into(),
                    transport.to_string(),
                    "--sensor-bytes".into(),
                    sensor_bytes.to_string(),
                ],
            };
            let live = match foxglove {
                Some(addr) => Some(
                    pegsim::live::start(&cfg.run_id, &loaded, addr)
                        .map_err(|e| UsageError(e.to_string()))?,
                ),
                None => None,
            };
            if let Some(view) = &live {
                eprintln!("pegsim: serving Foxglove on ws://{}", view.addr());
            }
            let result = pegsim::launcher::run(&cfg);
            if let Some(view) = live {
                let stats = view.stop()?;
                eprintln!(
                    "pegsim: Foxglove view sent {} of {} ticks read, to at most {} client(s)",
                    stats.ticks_sent, stats.samples, stats.max_clients
                );
            }
            let (value, processes) = result?;
            if let (Some(mcap), Some(native)) = (&mcap_record, &cfg.record) {
                pegsim::mcap_export::convert_native(native, mcap)?;
            }
            if json {
                println!("{value}");
            } else {
                let summary: pegsim_world::GameSummary = serde_json::from_value(value.clone())?;
                print!("{}", summary.human());
                if let Some(t) = value.get("tick_wall_us") {
                    println!(
                        "  wall time per tick: median {} µs, p99 {} µs over {} ticks",
                        t["median"], t["p99"], t["n"]
                    );
                }
                if let Some(rtf) = value["latency"]["rtf_10ms"].as_f64() {
                    println!("  real-time factor at a 10 ms step: {rtf:.0}×");
                }
                let list: Vec<String> = processes
                    .iter()
                    .map(|p| format!("{} {}", p.role, p.pid))
                    .collect();
                println!("  run {}: {}", cfg.run_id, list.join(", "));
            }
        }
        Command::Watch { run_id, quiet_s } => {
            let quiet = std::time::Duration::try_from_secs_f64(quiet_s).map_err(|_| {
                UsageError(format!(
                    "--quiet-s must be a positive number, got {quiet_s}"
                ))
            })?;
            let last = pegsim::watch::watch(run_id, quiet, &mut std::io::stdout().lock())
                .map_err(|e| UsageError(e.to_string()))?;
            println!(
                "game over at tick {}: {}",
                last.tick,
                pegsim_interfaces::Outcome::from_code(last.outcome).map_or("?", |o| o.as_str())
            );
        }
        Command::Batch(args) => batch(args)?,
        Command::Study(args) => pegsim::study::run(args)?,
        Command::Export { file, format, out } => {
            let recording = read_file(&file).map_err(|e| UsageError(e.to_string()))?;
            let format = match format {
                FormatArg::Csv => ExportFormat::Csv,
                FormatArg::Jsonl => ExportFormat::Jsonl,
                FormatArg::Mcap => {
                    return pegsim::mcap_export::export_to(&recording, out.as_deref()).map_err(
                        |e| match e.downcast::<pegsim::mcap_export::McapExportError>() {
                            Ok(e @ pegsim::mcap_export::McapExportError::InvalidScenario(_)) => {
                                UsageError(e.to_string()).into()
                            }
                            Ok(other) => other.into(),
                            Err(other) => other,
                        },
                    )
                }
            };
            match out {
                Some(path) => {
                    let f = std::fs::File::create(&path)
                        .with_context(|| format!("creating {}", path.display()))?;
                    export(&recording, format, &mut std::io::BufWriter::new(f))?;
                }
                // A reader that stops early (`| head`) is not a failure.
                None => match export(&recording, format, &mut std::io::stdout().lock()) {
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                    other => other?,
                },
            }
        }
        Command::Plot { file, out } => {
            let recording = read_file(&file).map_err(|e| UsageError(e.to_string()))?;
            let svg = pegsim::plot::trajectories_svg(&recording)
                .map_err(|e| UsageError(e.to_string()))?;
            std::fs::write(&out, svg).with_context(|| format!("writing {}", out.display()))?;
        }
    }
    Ok(())
}

fn print_batch(summary: &BatchSummary, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(summary)?);
    } else {
        print!("{}", summary.human());
    }
    Ok(())
}

fn batch(args: BatchArgs) -> anyhow::Result<()> {
    use pegsim::batch::{self, BatchSpec, Shard, BATCH_FORMAT};
    use pegsim_interfaces::scenario::SweepKind;
    use std::io::IsTerminal;

    if let Some(BatchAction::Merge { dirs, out, json }) = args.action {
        let (spec, rows) = batch::merge(&dirs).map_err(|e| UsageError(e.to_string()))?;
        let summary = BatchSummary::of(&spec, &rows);
        if let Some(dir) = out {
            batch::write_outputs(&dir, &spec, &rows, &summary)?;
        }
        return print_batch(&summary, json);
    }
    let mut scenario = load_scenario(&args.scenario, None)?;
    args.strategies.apply(&mut scenario);
    let sweeps = match args.sweep {
        None => vec![scenario.sweep],
        Some(BatchSweepArg::Default) => vec![SweepKind::Default],
        Some(BatchSweepArg::Paper) => vec![SweepKind::Paper],
        Some(BatchSweepArg::Both) => vec![SweepKind::Default, SweepKind::Paper],
    };
    let spec = BatchSpec {
        format: BATCH_FORMAT,
        scenario_toml: scenario.to_toml(),
        scenario: scenario.name.clone(),
        seed: args.seed,
        runs: args.runs,
        sweeps,
        shard: args.shard.unwrap_or(Shard::WHOLE),
    };
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let partial = match &args.out {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            // A directory being rewritten is not a finished batch until the end.
            let _ = std::fs::remove_file(dir.join("batch.json"));
            let path = dir.join("games.jsonl.partial");
            let f = std::fs::File::create(&path)
                .with_context(|| format!("creating {}", path.display()))?;
            Some(std::sync::Mutex::new(
                Box::new(std::io::LineWriter::new(f)) as Box<dyn std::io::Write + Send>
            ))
        }
        None => None,
    };
    let show = std::io::stdout().is_terminal();
    let progress = |done: usize, total: usize| {
        if show && (done.is_multiple_of(10) || done == total) {
            eprint!("\r  {done}/{total} games");
            if done == total {
                eprintln!();
            }
        }
    };
    let rows = batch::run(&spec, &scenario, threads, &progress, partial.as_ref())?;
    let summary = BatchSummary::of(&spec, &rows);
    if let Some(dir) = &args.out {
        batch::write_outputs(dir, &spec, &rows, &summary)?;
    }
    print_batch(&summary, args.json)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pegsim: {e:#}");
            if e.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
