//! `pegsim batch`: many independent in-process games, in parallel, with per-game rows and a
//! summary; shards (`--shard K/N`) that merge into exactly the summary of one unsharded batch.
//!
//! Output directory layout (`--out DIR`):
//! - `batch.json`: what was asked (scenario, seed, runs, sweeps, shard) — the merge checks it;
//! - `games.jsonl`, `games.csv`: one row per game, in game-index order;
//! - `summary.json`: the summary.
//!
//! Rows stream into `games.jsonl.partial` while the batch runs; only a finished batch renames
//! its files into place, so a re-run never mixes old and new rows, and a batch killed half-way
//! leaves a `.partial` file that `merge` reports instead of merging.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_world::GameSummary;
use serde::{Deserialize, Serialize};

use crate::inproc::{simulate, GameError};
use crate::stats::Stats;

/// Format version of the batch files.
pub const BATCH_FORMAT: u32 = 1;

/// The seed of game `index` of a batch seeded `seed` (splitmix64 of the pair).
pub fn game_seed(seed: u64, index: u64) -> u64 {
    pegsim_world::agent_seed(
        seed.wrapping_add(0x6a09_e667_f3bc_c909u64.wrapping_mul(index)),
        7,
    )
}

/// Shard K of N (1-based K), as given on the command line `K/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 1..=count.
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("shard must be K/N, got {s:?}"))?;
        let index: u32 = k
            .trim()
            .parse()
            .map_err(|_| format!("shard K must be a number, got {k:?}"))?;
        let count: u32 = n
            .trim()
            .parse()
            .map_err(|_| format!("shard N must be a number, got {n:?}"))?;
        if count == 0 || index == 0 || index > count {
            return Err(format!("shard must have 1 ≤ K ≤ N, got {index}/{count}"));
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    /// The whole batch.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Whether game `i` belongs to this shard.
    pub fn owns(&self, i: u64) -> bool {
        i % self.count as u64 == (self.index - 1) as u64
    }
}

/// What a batch is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSpec {
    /// [`BATCH_FORMAT`].
    pub format: u32,
    /// The scenario as TOML (its sweep is overridden per row by `sweeps`).
    pub scenario_toml: String,
    /// Scenario name.
    pub scenario: String,
    /// Base seed.
    pub seed: u64,
    /// Games per sweep in the whole batch (all shards).
    pub runs: u64,
    /// Sweeps played, each over the same seeds.
    pub sweeps: Vec<SweepKind>,
    /// Which shard this is.
    pub shard: Shard,
}

/// One game of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GameRow {
    /// Game index within the batch, 0..runs.
    pub index: u64,
    /// The game's summary.
    #[serde(flatten)]
    pub summary: GameSummary,
}

/// The summary of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSummary {
    /// Scenario name.
    pub scenario: String,
    /// Base seed.
    pub seed: u64,
    /// All games.
    #[serde(flatten)]
    pub all: Stats,
    /// Split by the sufficient condition at detection: `held`, `not_held`, `never_detected`.
    pub by_sufficient_condition: std::collections::BTreeMap<String, Stats>,
    /// Split by sweep.
    pub by_sweep: std::collections::BTreeMap<String, Stats>,
}

impl BatchSummary {
    /// The summary of `rows` (taken in (sweep, index) order).
    pub fn of(spec: &BatchSpec, rows: &[GameRow]) -> BatchSummary {
        let mut rows: Vec<&GameRow> = rows.iter().collect();
        rows.sort_by(|a, b| {
            a.summary
                .sweep
                .cmp(&b.summary.sweep)
                .then(a.index.cmp(&b.index))
        });
        let games = || rows.iter().map(|r| &r.summary);
        let mut by_condition = std::collections::BTreeMap::new();
        for (key, want) in [
            ("held", Some(true)),
            ("not_held", Some(false)),
            ("never_detected", None),
        ] {
            by_condition.insert(
                key.to_string(),
                Stats::of(games().filter(|g| g.sufficient_condition == want)),
            );
        }
        let mut by_sweep = std::collections::BTreeMap::new();
        for sweep in &spec.sweeps {
            by_sweep.insert(
                sweep.as_str().to_string(),
                Stats::of(games().filter(|g| g.sweep == sweep.as_str())),
            );
        }
        BatchSummary {
            scenario: spec.scenario.clone(),
            seed: spec.seed,
            all: Stats::of(games()),
            by_sufficient_condition: by_condition,
            by_sweep,
        }
    }

    /// A short table for a person.
    pub fn human(&self) -> String {
        fn line(name: &str, s: &Stats) -> String {
            let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
            let ci = s
                .capture_rate_ci95
                .map_or("-".into(), |[lo, hi]| format!("[{:.3}, {:.3}]", lo, hi));
            format!(
                "{name:<16} {:>6} {:>8} {:>7} {:>7} {:>7} {:<16} {:>6} {:>6} {:>6}\n",
                s.runs,
                s.captured,
                s.escaped,
                s.timeout,
                f(s.capture_rate),
                ci,
                f(s.interception_time_s.min),
                f(s.interception_time_s.median),
                f(s.interception_time_s.max),
            )
        }
        let mut out = format!("batch of scenario {} (seed {})\n", self.scenario, self.seed);
        out += &format!(
            "{:<16} {:>6} {:>8} {:>7} {:>7} {:>7} {:<16} {:>6} {:>6} {:>6}\n",
            "",
            "runs",
            "captured",
            "escaped",
            "timeout",
            "rate",
            "95% CI",
            "it min",
            "it med",
            "it max"
        );
        out += &line("all", &self.all);
        for (k, s) in &self.by_sweep {
            out += &line(&format!("sweep {k}"), s);
        }
        for (k, s) in &self.by_sufficient_condition {
            out += &line(&format!("suff. {k}"), s);
        }
        out += "(it = interception time from first detection to capture, seconds)\n";
        out
    }
}

/// Why a batch or a merge failed.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A game could not be played.
    #[error("game {index} (seed {seed}): {source}")]
    Game {
        /// Index.
        index: u64,
        /// Seed.
        seed: u64,
        /// Why.
        source: GameError,
    },
    /// File trouble.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// A shard directory that cannot be merged.
    #[error("cannot merge: {0}")]
    Merge(String),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> BatchError {
    BatchError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// The (sweep, index) pairs a spec asks for, in order.
fn jobs(spec: &BatchSpec) -> Vec<(SweepKind, u64)> {
    spec.sweeps
        .iter()
        .flat_map(|&s| {
            (0..spec.runs)
                .filter(|&i| spec.shard.owns(i))
                .map(move |i| (s, i))
        })
        .collect()
}

/// Play the batch `spec` on `jobs` threads; `progress(done, total)` is called as games finish,
/// and `partial` receives each row as it is done (in completion order).
pub fn run(
    spec: &BatchSpec,
    scenario: &Scenario,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    partial: Option<&Mutex<Box<dyn Write + Send>>>,
) -> Result<Vec<GameRow>, BatchError> {
    let work = jobs(spec);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Result<GameRow, BatchError>>> =
        Mutex::new(Vec::with_capacity(work.len()));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(sweep, index)) = work.get(k) else {
                    break;
                };
                let mut s = scenario.clone();
                s.sweep = sweep;
                s.source.pursuers.sweep = sweep;
                let seed = game_seed(spec.seed, index);
                let row = simulate(s, seed, &mut ())
                    .map(|summary| GameRow { index, summary })
                    .map_err(|source| BatchError::Game {
                        index,
                        seed,
                        source,
                    });
                if let (Ok(r), Some(w)) = (&row, partial) {
                    if let (Ok(line), Ok(mut w)) = (serde_json::to_string(r), w.lock()) {
                        let _ = writeln!(w, "{line}");
                    }
                }
                if let Ok(mut all) = results.lock() {
                    all.push(row);
                }
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, work.len());
            });
        }
    });
    let mut rows = results
        .into_inner()
        .map_err(|_| BatchError::Merge("a worker panicked".into()))?
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    rows.sort_by(|a, b| {
        a.summary
            .sweep
            .cmp(&b.summary.sweep)
            .then(a.index.cmp(&b.index))
    });
    Ok(rows)
}

/// CSV columns of `games.csv`.
pub const CSV_COLUMNS: &str = "index,seed,sweep,outcome,game_time_s,interception_time_s,detection_time_s,sweep_s,pursuit_s,capture_s,evader_m,p1_m,p2_m,p3_m,sufficient_condition,ticks,trajectory_hash,evader_x,evader_y,evader_heading";

fn csv_row(r: &GameRow) -> String {
    let g = &r.summary;
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.index,
        g.seed,
        g.sweep,
        g.outcome,
        g.game_time_s,
        opt(g.interception_time_s),
        opt(g.detection_time_s),
        g.phase_times_s.sweep,
        g.phase_times_s.pursuit,
        g.phase_times_s.capture,
        g.distances_m.evader,
        g.distances_m.pursuers[0],
        g.distances_m.pursuers[1],
        g.distances_m.pursuers[2],
        g.sufficient_condition
            .map_or(String::new(), |b| b.to_string()),
        g.ticks,
        g.trajectory_hash,
        g.evader_start[0],
        g.evader_start[1],
        g.evader_start[2],
    )
}

fn write_atomic(path: &Path, text: &str) -> Result<(), BatchError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| io_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

/// Write a finished batch into `dir` (each file replaced whole).
pub fn write_outputs(
    dir: &Path,
    spec: &BatchSpec,
    rows: &[GameRow],
    summary: &BatchSummary,
) -> Result<(), BatchError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let mut jsonl = String::new();
    let mut csv = format!("{CSV_COLUMNS}\n");
    for r in rows {
        jsonl += &serde_json::to_string(r).map_err(|e| io_err(dir, e))?;
        jsonl.push('\n');
        csv += &csv_row(r);
        csv.push('\n');
    }
    // Rows first, the spec last: a directory with a `batch.json` is complete.
    let _ = std::fs::remove_file(dir.join("batch.json"));
    write_atomic(&dir.join("games.jsonl"), &jsonl)?;
    write_atomic(&dir.join("games.csv"), &csv)?;
    write_atomic(&dir.join("summary.json"), &pretty(summary)?)?;
    write_atomic(&dir.join("batch.json"), &pretty(spec)?)?;
    let _ = std::fs::remove_file(dir.join("games.jsonl.partial"));
    Ok(())
}

/// Pretty JSON with a final newline, for the files written whole.
fn pretty<T: Serialize>(value: &T) -> Result<String, BatchError> {
    serde_json::to_string_pretty(value)
        .map(|s| s + "\n")
        .map_err(|e| BatchError::Merge(e.to_string()))
}

/// Read one shard directory: its spec and rows, checked.
pub fn read_shard(dir: &Path) -> Result<(BatchSpec, Vec<GameRow>), BatchError> {
    let spec_path = dir.join("batch.json");
    let partial = dir.join("games.jsonl.partial");
    if !spec_path.exists() {
        if partial.exists() {
            let n = std::fs::read_to_string(&partial)
                .map(|t| t.lines().count())
                .unwrap_or(0);
            return Err(BatchError::Merge(format!(
                "{} is unfinished: the batch was stopped after {n} games (games.jsonl.partial) — re-run it",
                dir.display()
            )));
        }
        return Err(BatchError::Merge(format!(
            "{} holds no batch (no batch.json)",
            dir.display()
        )));
    }
    let text = std::fs::read_to_string(&spec_path).map_err(|e| io_err(&spec_path, e))?;
    let spec: BatchSpec = serde_json::from_str(&text)
        .map_err(|e| io_err(&spec_path, format!("not a batch spec: {e}")))?;
    if spec.format != BATCH_FORMAT {
        return Err(io_err(
            &spec_path,
            format!(
                "batch format {} (this build reads {BATCH_FORMAT})",
                spec.format
            ),
        ));
    }
    let rows_path = dir.join("games.jsonl");
    let text = std::fs::read_to_string(&rows_path).map_err(|e| io_err(&rows_path, e))?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let row: GameRow = serde_json::from_str(line)
            .map_err(|e| io_err(&rows_path, format!("line {}: {e}", n + 1)))?;
        rows.push(row);
    }
    let expected = jobs(&spec);
    let mut got: Vec<(String, u64)> = rows
        .iter()
        .map(|r| (r.summary.sweep.clone(), r.index))
        .collect();
    got.sort();
    let mut want: Vec<(String, u64)> = expected
        .iter()
        .map(|(s, i)| (s.as_str().to_string(), *i))
        .collect();
    want.sort();
    if got != want {
        let missing: Vec<String> = want
            .iter()
            .filter(|w| !got.contains(w))
            .take(5)
            .map(|(s, i)| format!("{s}#{i}"))
            .collect();
        return Err(BatchError::Merge(format!(
            "{}: {} rows where the shard needs {} (missing e.g. {:?}; extra or duplicate rows otherwise)",
            rows_path.display(),
            got.len(),
            want.len(),
            missing
        )));
    }
    for r in &rows {
        if r.summary.seed != game_seed(spec.seed, r.index) {
            return Err(BatchError::Merge(format!(
                "{}: game {} has seed {}, not the batch's",
                rows_path.display(),
                r.index,
                r.summary.seed
            )));
        }
    }
    Ok((spec, rows))
}

/// Merge shard directories into the spec and rows of the whole batch; refuses anything
/// missing, duplicated or inconsistent.
pub fn merge(dirs: &[PathBuf]) -> Result<(BatchSpec, Vec<GameRow>), BatchError> {
    let mut shards = Vec::new();
    for d in dirs {
        shards.push(read_shard(d)?);
    }
    let Some((first, _)) = shards.first() else {
        return Err(BatchError::Merge("no shard directories given".into()));
    };
    let count = first.shard.count;
    let mut seen = vec![false; count as usize];
    for (spec, _) in &shards {
        let same = spec.scenario_toml == first.scenario_toml
            && spec.seed == first.seed
            && spec.runs == first.runs
            && spec.sweeps == first.sweeps
            && spec.shard.count == count;
        if !same {
            return Err(BatchError::Merge(format!(
                "shard {}/{} is of another batch (scenario, seed, runs, sweeps or shard count differ)",
                spec.shard.index, spec.shard.count
            )));
        }
        let slot = &mut seen[spec.shard.index as usize - 1];
        if *slot {
            return Err(BatchError::Merge(format!(
                "shard {}/{count} given twice",
                spec.shard.index
            )));
        }
        *slot = true;
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| !**s)
        .map(|(i, _)| format!("{}/{count}", i + 1))
        .collect();
    if !missing.is_empty() {
        return Err(BatchError::Merge(format!(
            "shards missing: {}",
            missing.join(", ")
        )));
    }
    let mut spec = first.clone();
    spec.shard = Shard::WHOLE;
    let rows = shards.into_iter().flat_map(|(_, r)| r).collect();
    Ok((spec, rows))
}
