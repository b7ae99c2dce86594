//! `pegsim chaos`: fault drills. Plays games under the supervisor (restart always) and sends
//! SIGKILL to seeded-random processes at seeded-random ticks, then reports each kill (detection
//! and recovery time), the outcome, the trajectory hash, whether it equals the fault-free game
//! (under `pause` it must), and whether anything of the run was left behind.

use pegsim_interfaces::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::inproc::simulate;
use crate::launcher::{self, Fault, Kill, RunConfig};

/// The processes a drill can kill.
pub const TARGETS: [&str; 4] = ["world", "coordinator", "pursuer", "evader"];

/// `pegsim chaos` flags.
#[derive(clap::Args, Debug, Clone)]
pub struct ChaosArgs {
    /// `paper` (built in) or a scenario TOML file.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Base seed: game i plays `batch::game_seed(seed, i)` and its kills are drawn from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Kills per game.
    #[arg(long, default_value_t = 3)]
    pub kills: u32,
    /// Comma-separated kinds of process to kill: world, coordinator, pursuer, evader.
    #[arg(
        long,
        default_value = "world,coordinator,pursuer,evader",
        value_delimiter = ','
    )]
    pub targets: Vec<String>,
    /// Loss policy: pause or stall.
    #[arg(long, default_value = "pause")]
    pub policy: pegsim_transport::LossPolicy,
    /// Games.
    #[arg(long, default_value_t = 1)]
    pub runs: u32,
    /// Per-tick deadline, ms.
    #[arg(long, default_value_t = 500)]
    pub deadline_ms: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One drilled game.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosGame {
    /// Game index.
    pub index: u32,
    /// Its seed.
    pub seed: u64,
    /// The kills planned.
    pub planned: Vec<Kill>,
    /// What the supervisor saw.
    pub faults: Vec<Fault>,
    /// Outcome, or the error that stopped the game.
    pub outcome: String,
    /// Trajectory hash of the drilled game.
    pub trajectory_hash: Option<String>,
    /// Trajectory hash of the same game without faults (in process).
    pub fault_free_hash: String,
    /// Whether they are equal.
    pub equal_to_fault_free: bool,
    /// Services or nodes of the run still there afterwards.
    pub leftovers: Vec<String>,
}

/// The drill's report.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosReport {
    /// Games played.
    pub runs: u32,
    /// Games that finished (captured, escaped or timeout).
    pub finished: u32,
    /// Games whose hash equals the fault-free one.
    pub equal_hashes: u32,
    /// Games that left something behind.
    pub with_leftovers: u32,
    /// Supervisor detection latency over all kills, ms: median and max.
    pub detection_ms: [Option<f64>; 2],
    /// Recovery time over all kills, ms: median and max.
    pub recovery_ms: [Option<f64>; 2],
    /// Every game.
    pub games: Vec<ChaosGame>,
}

fn median_max(mut v: Vec<f64>) -> [Option<f64>; 2] {
    v.sort_by(f64::total_cmp);
    [crate::stats::quantile(&v, 0.5), v.last().copied()]
}

/// Plan `n` kills for a game of `ticks` ticks from `rng`.
pub fn plan_kills(rng: &mut ChaCha8Rng, targets: &[String], n: u32, ticks: u64) -> Vec<Kill> {
    let mut kills: Vec<Kill> = (0..n)
        .map(|_| {
            let kind = &targets[rng.random_range(0..targets.len())];
            let role = if kind == "pursuer" {
                format!("pursuer{}", rng.random_range(1..=3))
            } else {
                kind.clone()
            };
            Kill {
                role,
                tick: rng.random_range(20..ticks.max(40) - 10),
            }
        })
        .collect();
    kills.sort_by_key(|k| k.tick);
    kills
}

/// Run the drill.
pub fn run(args: ChaosArgs) -> anyhow::Result<()> {
    for t in &args.targets {
        if !TARGETS.contains(&t.as_str()) {
            anyhow::bail!("unknown target {t:?}; targets are {}", TARGETS.join(", "));
        }
    }
    let scenario = Scenario::resolve(&args.scenario)?;
    let mut games = Vec::new();
    for index in 0..args.runs {
        let seed = crate::batch::game_seed(args.seed, index as u64);
        let reference = simulate(scenario.clone(), seed, &mut ())?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xc4a0_5000);
        let planned = plan_kills(&mut rng, &args.targets, args.kills, reference.ticks);
        let run_id = format!("chaos{}-{index}", std::process::id());
        let cfg = RunConfig {
            run_id: run_id.clone(),
            scenario: args.scenario.clone(),
            seed,
            sweep: None,
            record: None,
            deadline_ms: args.deadline_ms,
            wait: "block".into(),
            realtime: false,
            speed: 1.0,
            limit: std::time::Duration::from_secs(300),
            policy: args.policy.to_string(),
            restart: true,
            restart_limit: args.kills + 1,
            backoff: std::time::Duration::from_millis(20),
            kills: planned.clone(),
            child_args: Vec::new(),
        };
        let report = launcher::supervise(&cfg);
        let prefix = format!("pegsim/{run_id}/");
        let node_prefix = format!("pegsim-{run_id}-");
        let mut leftovers: Vec<String> = pegsim_transport::service_names()
            .into_iter()
            .filter(|s| s.starts_with(&prefix))
            .collect();
        leftovers.extend(
            pegsim_transport::node_names()
                .into_iter()
                .filter(|n| n.starts_with(&node_prefix)),
        );
        let game = match report {
            Ok(r) => {
                let hash = r.summary["trajectory_hash"].as_str().map(str::to_string);
                ChaosGame {
                    index,
                    seed,
                    planned,
                    faults: r.faults,
                    outcome: r.summary["outcome"].as_str().unwrap_or("?").to_string(),
                    equal_to_fault_free: hash.as_deref()
                        == Some(reference.trajectory_hash.as_str()),
                    trajectory_hash: hash,
                    fault_free_hash: reference.trajectory_hash.clone(),
                    leftovers,
                }
            }
            Err(e) => ChaosGame {
                index,
                seed,
                planned,
                faults: Vec::new(),
                outcome: format!("error: {e}"),
                trajectory_hash: None,
                fault_free_hash: reference.trajectory_hash.clone(),
                equal_to_fault_free: false,
                leftovers,
            },
        };
        if !args.json {
            println!(
                "game {index} seed {seed}: {} {} ({} kills: {})",
                game.outcome,
                if game.equal_to_fault_free {
                    "= fault-free"
                } else {
                    "≠ fault-free"
                },
                game.faults.len(),
                game.faults
                    .iter()
                    .map(|f| format!(
                        "{}@{} det {:.1} ms rec {:.1} ms",
                        f.role,
                        f.tick.unwrap_or(0),
                        f.detection_ms.unwrap_or(f64::NAN),
                        f.recovery_ms.unwrap_or(f64::NAN)
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        games.push(game);
    }
    let faults: Vec<&Fault> = games.iter().flat_map(|g| &g.faults).collect();
    let report = ChaosReport {
        runs: args.runs,
        finished: games
            .iter()
            .filter(|g| ["captured", "escaped", "timeout"].contains(&g.outcome.as_str()))
            .count() as u32,
        equal_hashes: games.iter().filter(|g| g.equal_to_fault_free).count() as u32,
        with_leftovers: games.iter().filter(|g| !g.leftovers.is_empty()).count() as u32,
        detection_ms: median_max(faults.iter().filter_map(|f| f.detection_ms).collect()),
        recovery_ms: median_max(faults.iter().filter_map(|f| f.recovery_ms).collect()),
        games,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} of {} games finished, {} equal to the fault-free game, {} left something behind; detection median {:?} ms, recovery median {:?} ms",
            report.finished, report.runs, report.equal_hashes, report.with_leftovers, report.detection_ms[0], report.recovery_ms[0]
        );
    }
    Ok(())
}
