//! `pegsim study`: the paper's Table 1 reproduced, and the conditions under which the strategy
//! works mapped out. Each study plays in-process games, and writes into `--out` (default
//! `results/`) a Markdown table (`<study>.md`), its figures as CSV, and hand-written SVG plots;
//! every game where the paper's sufficient condition held and the evader still escaped is saved
//! as a replayable scenario under `counterexamples/`.
//!
//! - [`table1`]: both sweeps over N paper games beside the paper's eight published rows;
//! - [`map`]: capture probability over the evader's start position (fixed starts on a grid);
//! - [`params`]: capture rate and interception time against D, gate width and room size;
//! - [`rooms`]: random convex rooms from a seeded generator;
//! - [`counter`]: counterexamples to the sufficient condition;
//! - [`degraded`]: capture with one or two pursuers lost at detection (under `stall`);
//! - [`baselines`]: every pursuer strategy against every evader strategy;
//! - [`ablation`]: one row per reading of the paper that decides how long the evader survives;
//! - [`stall`]: every paper game with the evader still for more than 2 s, per sweep;
//! - [`adversary`]: the strongest evader against each pursuer strategy (CMA-ES search, held-out
//!   evaluation).
//!
//! Games are seeded from `--seed` through [`crate::batch::game_seed`], so every figure is
//! reproducible; where a study is "N seeds of one scenario" it runs [`crate::batch::run`], and
//! `pegsim batch` with the same scenario, seed and runs plays exactly the same games.

pub mod ablation;
pub mod adversary;
pub mod baselines;
pub mod counter;
pub mod degraded;
mod figures;
pub mod map;
pub mod params;
pub mod rooms;
pub mod stall;
pub mod svg;
pub mod table1;

use pegsim_geometry::LoadScenario;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_world::GameSummary;

use crate::inproc::simulate;
use crate::stats::{quantile, Spread};

pub use figures::{Col, Figures};

/// `pegsim study <what>`: the flags after the study's name apply to every study.
#[derive(Args, Debug, Clone)]
pub struct StudyArgs {
    /// Which study to run.
    #[command(subcommand)]
    pub what: StudyWhat,
    /// Games per configuration (default: the study's own — table1 1000 per sweep, map 1 per
    /// cell and heading, params 100 per value, rooms 25 per room, baselines 200 per pairing).
    #[arg(long, global = true, value_parser = clap::value_parser!(u64).range(1..))]
    pub runs: Option<u64>,
    /// Base seed; game i of a configuration plays `batch::game_seed(seed, i)`.
    #[arg(long, global = true, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (default: the number of cores).
    #[arg(long, global = true)]
    pub jobs: Option<usize>,
    /// Directory for the tables, CSV, SVG and counterexamples (created if missing).
    #[arg(long, global = true, default_value = "results")]
    pub out: PathBuf,
    /// Print the study's figures as one JSON object instead of the Markdown table.
    #[arg(long, global = true)]
    pub json: bool,
    /// Sweep(s) played by map, params, rooms, baselines and stall (table1 always plays both).
    #[arg(long, global = true, value_enum, default_value_t = SweepChoice::Both)]
    pub sweep: SweepChoice,
}

/// The studies.
#[derive(Subcommand, Debug, Clone)]
pub enum StudyWhat {
    /// Both sweeps over N paper games beside the paper's Table 1 (histogram, median and
    /// slowest trajectories).
    Table1,
    /// Capture probability over the evader's start position (a grid of fixed starts, K
    /// headings per cell).
    Map {
        /// Grid size, columns x rows, over the room's bounding box.
        #[arg(long, default_value = "13x11", value_parser = parse_cells)]
        cells: (u32, u32),
        /// Fixed headings per cell, evenly spaced (the first at π/K).
        #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=64))]
        headings: u32,
    },
    /// Capture rate and median interception time against sensing range, gate width and room
    /// size.
    Params {
        /// Which parameter(s) to vary.
        #[arg(long, value_enum, default_value_t = params::Which::All)]
        which: params::Which,
    },
    /// Random convex rooms (seeded generator), capture rate against room area.
    Rooms {
        /// Number of rooms.
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        rooms: u32,
    },
    /// Capture rate with one and with two pursuers lost at detection, under `stall`.
    Degraded {
        /// `paper` (built in) or a scenario TOML file.
        #[arg(long, default_value = "paper")]
        scenario: String,
    },
    /// Every pursuer strategy (paper, improved, voronoi, gate-guard, greedy) against every
    /// evader (paper, random-walk, gate-aware) on the paper scenario.
    Baselines,
    /// One row per reading of the paper's evader and pursuit (speed law, walls, several
    /// pursuers, speed matching, capture test), paper-literal pursuers, with the games where
    /// the evader stood still over 2 s.
    Ablation,
    /// Every paper game (paper pursuers and evader, each sweep of --sweep) in which the
    /// evader stands still for more than 2 s, counted from the games (default 10,000 per
    /// sweep).
    Stall,
    /// The strongest (gate-aware, rule-abiding) evader against paper, default, improved and
    /// voronoi pursuers on held-out seeds; `--search` finds them first (CMA-ES, training
    /// seeds) and writes their parameter files.
    Adversary {
        /// Search (CMA-ES) instead of evaluating the named adversaries.
        #[arg(long)]
        search: bool,
        /// Only these targets (repeatable; default all four).
        #[arg(long, value_enum)]
        against: Vec<adversary::Target>,
        /// CMA-ES generations per target.
        #[arg(long, default_value_t = 8)]
        generations: usize,
        /// CMA-ES population.
        #[arg(long, default_value_t = 8)]
        population: usize,
        /// Training games per candidate.
        #[arg(long, default_value_t = 40)]
        train_runs: u64,
        /// Base seed of the training games (the held-out games use --seed).
        #[arg(long, default_value_t = adversary::DEFAULT_TRAIN_SEED)]
        train_seed: u64,
    },
}

/// Sweeps to play.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SweepChoice {
    /// The default (lanes) sweep.
    Default,
    /// The paper-literal zig-zag.
    Paper,
    /// Both, over the same seeds.
    Both,
}

impl SweepChoice {
    /// The sweeps, in table order.
    pub fn sweeps(self) -> Vec<SweepKind> {
        match self {
            SweepChoice::Default => vec![SweepKind::Default],
            SweepChoice::Paper => vec![SweepKind::Paper],
            SweepChoice::Both => vec![SweepKind::Default, SweepKind::Paper],
        }
    }
}

fn parse_cells(s: &str) -> Result<(u32, u32), String> {
    let (a, b) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("cells must be COLSxROWS, e.g. 13x11, got {s:?}"))?;
    let parse = |t: &str| -> Result<u32, String> {
        let v: u32 = t
            .trim()
            .parse()
            .map_err(|_| format!("cells: {t:?} is not a number"))?;
        if (1..=200).contains(&v) {
            Ok(v)
        } else {
            Err(format!("cells: {v} must be 1..=200"))
        }
    };
    Ok((parse(a)?, parse(b)?))
}

/// What every study needs besides its own sizes.
#[derive(Debug, Clone)]
pub struct Common {
    /// Base seed.
    pub seed: u64,
    /// Worker threads.
    pub jobs: usize,
    /// Sweeps to play (map, params, rooms).
    pub sweeps: Vec<SweepKind>,
    /// Show progress on standard error.
    pub progress: bool,
}

impl Common {
    /// Quiet, one thread per core, both sweeps.
    pub fn new(seed: u64) -> Common {
        Common {
            seed,
            jobs: cores(),
            sweeps: vec![SweepKind::Default, SweepKind::Paper],
            progress: false,
        }
    }

    /// A progress callback for `done` of `total` games of `what`.
    pub(crate) fn progress<'a>(&self, what: &'a str) -> impl Fn(usize, usize) + Sync + 'a {
        let show = self.progress;
        move |done: usize, total: usize| {
            if show && (done.is_multiple_of(20) || done == total) {
                eprint!("\r  {what}: {done}/{total} games");
                if done == total {
                    eprintln!();
                }
            }
        }
    }
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// What a study produced: files relative to the output directory, and its figures as JSON.
#[derive(Debug, Clone)]
pub struct Report {
    /// The study's name (`table1`, `map`, `params`, `rooms`): files start with it.
    pub name: String,
    /// The Markdown page (also in `files` as `<name>.md`).
    pub markdown: String,
    /// `(relative path, content)` of every file, the Markdown page included.
    pub files: Vec<(String, String)>,
    /// Counterexamples found (their files are in `files` too).
    pub counterexamples: Vec<counter::Counterexample>,
    /// The figures as one JSON object.
    pub json: serde_json::Value,
    /// Per-game rows of a batch-shaped study, written with [`crate::batch::write_outputs`].
    pub batch: Option<(crate::batch::BatchSpec, Vec<crate::batch::GameRow>)>,
}

impl Report {
    /// The content of file `path`, if the study wrote one.
    pub fn file(&self, path: &str) -> Option<&str> {
        self.files
            .iter()
            .find(|(p, _)| p == path)
            .map(|(_, c)| c.as_str())
    }
}

/// Write a report into `dir`: stale counterexamples of the same study are removed first, so
/// that a re-run never mixes old and new files. Returns the paths written.
pub fn write_report(dir: &Path, report: &Report) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let cx_dir = dir.join(counter::DIR);
    if let Ok(entries) = std::fs::read_dir(&cx_dir) {
        let prefix = format!("{}-", report.name);
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().to_string();
            if name.starts_with(&prefix) && name.ends_with(".toml") {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    let mut written = Vec::new();
    for (rel, content) in &report.files {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        std::fs::write(&path, content).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
    }
    if let Some((spec, rows)) = &report.batch {
        let games = dir.join(format!("{}-games", report.name));
        let summary = crate::batch::BatchSummary::of(spec, rows);
        crate::batch::write_outputs(&games, spec, rows, &summary)?;
        written.push(games);
    }
    Ok(written)
}

/// `pegsim study ...`: run the study, write its files, print its table (or JSON).
pub fn run(args: StudyArgs) -> anyhow::Result<()> {
    let common = Common {
        seed: args.seed,
        jobs: args.jobs.unwrap_or_else(cores).max(1),
        sweeps: args.sweep.sweeps(),
        progress: std::io::stderr().is_terminal(),
    };
    let report = match args.what {
        StudyWhat::Table1 => table1::study(args.runs.unwrap_or(table1::DEFAULT_RUNS), &common)?,
        StudyWhat::Map { cells, headings } => map::study(
            &map::MapConfig {
                cells,
                headings,
                runs: args.runs.unwrap_or(1),
            },
            &common,
        )?,
        StudyWhat::Params { which } => params::study(
            &params::ParamsConfig::defaults(which, args.runs.unwrap_or(params::DEFAULT_RUNS)),
            &common,
        )?,
        StudyWhat::Baselines => {
            baselines::study(args.runs.unwrap_or(baselines::DEFAULT_RUNS), &common)?
        }
        StudyWhat::Ablation => {
            ablation::study(args.runs.unwrap_or(ablation::DEFAULT_RUNS), &common)?
        }
        StudyWhat::Stall => stall::study(args.runs.unwrap_or(stall::DEFAULT_RUNS), &common)?,
        StudyWhat::Adversary {
            search,
            against,
            generations,
            population,
            train_runs,
            train_seed,
        } => {
            let targets = if against.is_empty() {
                adversary::Target::ALL.to_vec()
            } else {
                against
            };
            if train_seed == args.seed {
                anyhow::bail!(
                    "--train-seed {train_seed} equals --seed: the held-out games would be the training games"
                );
            }
            if search {
                adversary::search_study(
                    &adversary::SearchConfig {
                        targets,
                        generations,
                        population,
                        train_runs,
                        train_seed,
                    },
                    &common,
                )?
            } else {
                adversary::study(
                    args.runs.unwrap_or(adversary::DEFAULT_RUNS),
                    &targets,
                    &common,
                )?
            }
        }
        StudyWhat::Rooms { rooms } => rooms::study(
            &rooms::RoomsConfig {
                rooms,
                runs: args.runs.unwrap_or(rooms::DEFAULT_RUNS),
            },
            &common,
        )?,
        StudyWhat::Degraded { scenario } => degraded::study(
            &Scenario::resolve(&scenario)?,
            args.runs.unwrap_or(degraded::DEFAULT_RUNS),
            &common,
        )?,
    };
    let written = write_report(&args.out, &report)?;
    if args.json {
        println!("{}", serde_json::to_string(&report.json)?);
    } else {
        print!("{}", report.markdown);
        println!();
        for p in written {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}

/// One game to play: an index into a list of scenarios, and its seed.
#[derive(Debug, Clone, Copy)]
pub struct Job {
    /// Index of the scenario (with its sweep set) in the list handed to [`run_games`].
    pub scenario: usize,
    /// The game seed.
    pub seed: u64,
}

/// Play `jobs` on `threads` threads; the summaries come back in job order.
pub fn run_games(
    scenarios: &[Scenario],
    jobs: &[Job],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> anyhow::Result<Vec<GameSummary>> {
    run_games_with(scenarios, jobs, threads, progress, &|s, job| {
        simulate(s.clone(), job.seed, &mut ())
    })
}

/// How [`run_games_with`] plays one job.
pub type Play<'a> =
    dyn Fn(&Scenario, &Job) -> Result<GameSummary, crate::inproc::GameError> + Sync + 'a;

/// [`run_games`], each game played by `play` (e.g. with faults injected).
pub fn run_games_with(
    scenarios: &[Scenario],
    jobs: &[Job],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    play: &Play<'_>,
) -> anyhow::Result<Vec<GameSummary>> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<GameSummary, String>>>> =
        Mutex::new(vec![None; jobs.len()]);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(k) else {
                    break;
                };
                let result = match scenarios.get(job.scenario) {
                    Some(s) => play(s, job).map_err(|e| {
                        format!("game {k} (scenario {}, seed {}): {e}", s.name, job.seed)
                    }),
                    None => Err(format!("game {k}: no scenario {}", job.scenario)),
                };
                if let Ok(mut all) = results.lock() {
                    all[k] = Some(result);
                }
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, jobs.len());
            });
        }
    });
    let results = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker panicked"))?;
    results
        .into_iter()
        .enumerate()
        .map(|(k, r)| match r {
            Some(Ok(g)) => Ok(g),
            Some(Err(e)) => Err(anyhow::anyhow!(e)),
            None => Err(anyhow::anyhow!("game {k} was not played")),
        })
        .collect()
}

/// A scenario with its sweep set (both the validated field and the raw source).
pub fn with_sweep(scenario: &Scenario, sweep: SweepKind) -> Scenario {
    let mut s = scenario.clone();
    s.sweep = sweep;
    s.source.pursuers.sweep = sweep;
    s
}

/// Parse a summary's sweep name.
pub fn sweep_of(name: &str) -> SweepKind {
    if name == SweepKind::Paper.as_str() {
        SweepKind::Paper
    } else {
        SweepKind::Default
    }
}

/// A number with `digits` decimals, or "–".
pub fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "–".into(),
    }
}

/// "12.3 (8.1–17.0)": a median with its p10–p90.
pub fn median_cell(s: &Spread) -> String {
    match (s.median, s.p10, s.p90) {
        (Some(m), Some(lo), Some(hi)) => format!("{m:.1} ({lo:.1}–{hi:.1})"),
        _ => "–".into(),
    }
}

/// A Markdown table from a header and rows (cells have `|` escaped).
pub fn md_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let cell = |c: &str| c.replace('|', "\\|").replace('\n', " ");
    let mut out = format!(
        "| {} |\n|{}\n",
        header
            .iter()
            .map(|h| cell(h))
            .collect::<Vec<_>>()
            .join(" | "),
        header.iter().map(|_| "---|").collect::<Vec<_>>().join("")
    );
    for r in rows {
        out += &format!(
            "| {} |\n",
            r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
        );
    }
    out
}

/// CSV text from a header and rows (cells quoted when needed).
pub fn csv(header: &[&str], rows: &[Vec<String>]) -> String {
    let cell = |c: &str| {
        if c.contains([',', '"', '\n']) {
            format!("\"{}\"", c.replace('"', "\"\""))
        } else {
            c.to_string()
        }
    };
    let mut out = header.join(",") + "\n";
    for r in rows {
        out += &r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(",");
        out.push('\n');
    }
    out
}

/// A CSV number: empty for none.
pub fn csv_opt(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map_or(String::new(), |x| format!("{x}"))
}

/// The lower median of sorted values' indices: the game shown as "the median game".
pub fn median_index(n: usize) -> Option<usize> {
    (n > 0).then(|| (n - 1) / 2)
}

/// Quantile of unsorted values.
pub fn quantile_of(values: &[f64], q: f64) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    quantile(&v, q)
}

/// The page footer: how the page was made.
pub fn provenance(command: &str, common: &Common) -> String {
    format!(
        "Made by `{command}` (pegsim {}, seed {}, {} thread(s)); games are deterministic for the seed, whatever the thread count.\n",
        env!("CARGO_PKG_VERSION"),
        common.seed,
        common.jobs
    )
}
