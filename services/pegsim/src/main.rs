//! `pegsim`: the command-line tool. Parses arguments into a validated command, runs it, and
//! prints the error chain (exit code 2 for bad input, 1 for failures).

use pegsim_geometry::LoadScenario;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use pegsim::batch::BatchSummary;
use pegsim::config::{SweepArg, UsageError};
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
        #[command(flatten)]
        flags: pegsim::config::RunFlags,
        /// Print one JSON object instead of the human summary.
        #[arg(long)]
        json: bool,
    },
    /// Supervise one host's processes of a game across several hosts over Zenoh (e.g.
    /// `--roles pursuer1,pursuer2 --zenoh-connect tcp/ADDR:PORT`); docs/zenoh.md, "Hosts".
    Host(pegsim::host::HostArgs),
    /// Benchmarks (speed lives here, never in tests).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Fault drills: play supervised games and SIGKILL processes at seeded-random moments.
    Chaos(pegsim::chaos::ChaosArgs),
    /// Deterministic simulation of the lockstep: every role crashed at every action of a few
    /// ticks (enumerated), then seeded random schedules; docs/protocol.md, "Exploring it".
    Dst(pegsim::dst::DstArgs),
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

#[derive(Subcommand, Debug)]
enum BenchWhat {
    /// Transport latency between two processes: iceoryx2 against Unix sockets and TCP.
    Transport(pegsim_bench::cli::TransportArgs),
    /// Batch throughput (games/s at 1 and 2 jobs) and ns per part of a tick (World::step,
    /// observations, decisions).
    Throughput(pegsim::bench_throughput::ThroughputArgs),
    /// Whole games per transport (iceoryx2, uds, in-process, zenoh), per hop, with sensor
    /// frames.
    Game(pegsim::gamebench::GameArgs),
    /// How long the world takes to notice a vanished process over Zenoh (liveliness).
    Detect(pegsim::detectbench::DetectArgs),
    /// Write the benchmark page (docs/bench.md) from transport.json and game.json.
    Page(pegsim_bench::cli::PageArgs),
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

fn load_scenario(name: &str, sweep: Option<SweepArg>) -> anyhow::Result<Scenario> {
    let mut scenario =
        Scenario::resolve(name).map_err(|e: ScenarioError| UsageError(e.to_string()))?;
    if let Some(s) = sweep {
        scenario.sweep = s.into();
        scenario.source.pursuers.sweep = scenario.sweep;
    }
    // Coordinates within 1 mm of where they must lie were moved there: say so, once.
    for warning in &scenario.warnings {
        eprintln!("pegsim: warning: scenario {name}: {warning}");
    }
    Ok(scenario)
}

/// Read a recording named on the command line. A file that is missing, unreadable or not a
/// recording at all is the user's mistake (exit 2); a recording that is damaged inside (a bad
/// header checksum, a damaged frame) is a failure of the data (exit 1), and the message says
/// where.
fn read_recording(file: &std::path::Path) -> anyhow::Result<pegsim_world::recording::Recording> {
    use pegsim_world::recording::RecordingError as E;
    read_file(file).map_err(|e| match e {
        E::Io { .. } | E::NotARecording { .. } | E::UnsupportedVersion { .. } => {
            anyhow::Error::new(UsageError(e.to_string()))
        }
        damaged => anyhow::Error::new(damaged),
    })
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
        Command::Dst(args) => {
            if !pegsim::dst::run(args)? {
                anyhow::bail!("some schedules failed (see above)");
            }
        }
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
            what: BenchWhat::Detect(args),
        } => {
            pegsim::detectbench::run(&args)?;
        }
        Command::Bench {
            what: BenchWhat::Page(args),
        } => {
            pegsim_bench::cli::run_page(&args)?;
        }
        Command::Host(args) => pegsim::host::run(args)?,
        Command::Run { flags, json } => {
            // Checked here, so that bad input is refused before any process starts.
            let foxglove = flags.foxglove;
            let mut cfg = pegsim::launcher::RunConfig::from_flags(flags)?;
            // `--record FILE.mcap`: the world records natively beside it; converted at the end.
            let mcap_record = cfg
                .record
                .as_ref()
                .filter(|p| pegsim::mcap_export::is_mcap_path(p))
                .cloned();
            if let Some(path) = &mcap_record {
                cfg.record = Some(pegsim::mcap_export::native_path_for(path));
            }
            let live = match foxglove {
                Some(addr) => {
                    let loaded = load_scenario(&cfg.scenario, None)?;
                    Some(
                        pegsim::live::start(&cfg.run_id, &loaded, addr)
                            .map_err(|e| UsageError(e.to_string()))?,
                    )
                }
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
            let (report, processes) = result?;
            if let (Some(mcap), Some(native)) = (&mcap_record, &cfg.record) {
                pegsim::mcap_export::convert_native(native, mcap)?;
            }
            if json {
                println!("{}", pegsim_world::summary::json_line(&report)?);
            } else {
                print!("{}", report.world.game.human());
                let t = &report.world.tick_wall_us;
                if let (Some(median), Some(p99)) = (t.median, t.p99) {
                    println!(
                        "  wall time per tick: median {median} µs, p99 {p99} µs over {} ticks",
                        t.n
                    );
                }
                let rtf = report.world.latency.rtf_10ms;
                println!("  real-time factor at a 10 ms step: {rtf:.0}×");
                let list: Vec<String> = processes
                    .iter()
                    .map(|p| match &p.command {
                        Some(c) => format!("{} {} (your `{c}`)", p.role, p.pid),
                        None => format!("{} {}", p.role, p.pid),
                    })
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
            let recording = read_recording(&file)?;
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
            let recording = read_recording(&file)?;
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
    // Before any thread starts (see pegsim::signals): a launcher must see every SIGINT/SIGTERM.
    if matches!(
        cli.command,
        Command::Run { .. } | Command::Chaos(_) | Command::Host(_)
    ) {
        if let Err(e) = pegsim::signals::block_termination_signals() {
            eprintln!("pegsim: {e}");
            return ExitCode::FAILURE;
        }
    }
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pegsim: {e:#}");
            exit_code(&e)
        }
    }
}

/// The exit codes (README, "Exit codes"): 2 for the user's input (flags, scenario files, a
/// file that is not a recording), 128 + N for a launcher stopped by signal N, 1 for every
/// other failure (a process of the run failed, a damaged recording, an I/O error).
fn exit_code(e: &anyhow::Error) -> ExitCode {
    if e.downcast_ref::<UsageError>().is_some() {
        return ExitCode::from(2);
    }
    match e.downcast_ref::<pegsim::launcher::LaunchError>() {
        Some(pegsim::launcher::LaunchError::Terminated(sig)) => {
            ExitCode::from(pegsim::signals::exit_code(*sig))
        }
        _ => ExitCode::FAILURE,
    }
}
