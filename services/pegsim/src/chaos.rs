//! `pegsim chaos`: fault drills. Plays games under the supervisor (restart always) and sends
//! SIGKILL to seeded-random processes at seeded-random ticks, then reports each kill (detection
//! and recovery time), the outcome, the trajectory hash, whether it equals the fault-free game
//! (under `pause` it must), and whether anything of the run was left behind.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use pegsim_interfaces::N_ROBOTS;
use pegsim_world::Frame;

use crate::config::{Kill, Restart, RunConfig, UsageError, MAX_BACKOFF_MS};
use crate::inproc::simulate;
use crate::launcher::{self, LaunchError};
use crate::report::{Fault, ProcessInfo};
use crate::signals;
use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::AgentId;

/// The kinds of process a drill can kill (a pursuer is drawn among the three).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// The world.
    World,
    /// The coordinator.
    Coordinator,
    /// One of the pursuers.
    Pursuer,
    /// The evader.
    Evader,
}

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
        value_enum,
        default_value = "world,coordinator,pursuer,evader",
        value_delimiter = ','
    )]
    pub targets: Vec<Target>,
    /// Loss policy: pause or stall.
    #[arg(long, default_value = "pause")]
    pub policy: pegsim_transport::LossPolicy,
    /// How the processes talk: iceoryx2 or zenoh (uds has no fault tolerance to drill).
    #[arg(long, default_value = "iceoryx2")]
    pub transport: pegsim_transport::TransportKind,
    /// Games.
    #[arg(long, default_value_t = 1)]
    pub runs: u32,
    /// Per-tick deadline, ms.
    #[arg(long, default_value_t = 500)]
    pub deadline_ms: u64,
    /// Wait before restarting a killed process, ms. Under `stall`, a backoff longer than the
    /// deadline leaves the dead robot stopped for some ticks.
    #[arg(long, default_value_t = 20)]
    pub backoff_ms: u64,
    /// Keep each game's recording as DIR/game-<i>.pgsm and check it (frames, gaps, stopped
    /// robots); without it the drill records to a temporary file.
    #[arg(long)]
    pub record_dir: Option<std::path::PathBuf>,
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
    /// The processes as first started (restarted ones are in `faults`).
    pub processes: Vec<ProcessInfo>,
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
    /// Services, nodes or the doorbell file of the run still there afterwards.
    pub leftovers: Vec<String>,
    /// Ticks that moved on because a process polled instead of being woken (the world's
    /// `advanced_by_poll`; 0 in a healthy game, faults or not).
    pub advanced_by_poll: u64,
    /// The recording's check, with `--record-dir`.
    pub recording: Option<RecordingVerdict>,
}

/// A drilled game's recording read back and held against the fault-free game.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingVerdict {
    /// The file.
    pub path: String,
    /// Why it could not be read (a damaged frame names its tick: a gap or a duplicate is one).
    pub error: Option<String>,
    /// Whole frames.
    pub frames: u64,
    /// Bytes of a partial last frame (none once the game ended cleanly).
    pub torn_bytes: u64,
    /// Every frame equals the fault-free game's frame of the same tick (expected under
    /// `pause`), and there are as many.
    pub equal_to_fault_free: bool,
    /// Per robot (evader, pursuer 1..3): frames whose command did not arrive in time.
    pub uncommanded: Vec<u64>,
    /// Frames where a robot without a command still had non-zero wheel speeds (must be 0).
    pub uncommanded_moving: u64,
}

impl RecordingVerdict {
    /// Read `path` and compare it with the fault-free `reference` frames.
    pub fn check(path: &std::path::Path, reference: &[Frame]) -> RecordingVerdict {
        let mut v = RecordingVerdict {
            path: path.display().to_string(),
            error: None,
            frames: 0,
            torn_bytes: 0,
            equal_to_fault_free: false,
            uncommanded: vec![0; N_ROBOTS],
            uncommanded_moving: 0,
        };
        match pegsim_world::recording::read_file(path) {
            Err(e) => v.error = Some(e.to_string()),
            Ok(r) => {
                v.frames = r.frames.len() as u64;
                v.torn_bytes = r.torn.map_or(0, |t| t.dropped_bytes);
                v.equal_to_fault_free = r.frames == reference;
                for f in &r.frames {
                    for i in 0..N_ROBOTS {
                        if !f.commanded[i] {
                            v.uncommanded[i] += 1;
                            if f.wheels[i] != [0.0, 0.0] {
                                v.uncommanded_moving += 1;
                            }
                        }
                    }
                }
            }
        }
        v
    }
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
    /// Ticks advanced by a poll, over all games.
    pub ticks_advanced_by_poll: u64,
    /// Games whose recording (with `--record-dir`) read back whole, with no robot moving
    /// without a command.
    pub recordings_ok: u32,
    /// The deadline the drill ran with, ms.
    pub deadline_ms: u64,
    /// Supervisor detection latency (kill to child exit seen) over all kills, ms: median,
    /// p99 and max.
    pub detection_ms: [Option<f64>; 3],
    /// The world's detection (how long it waited in a tick before declaring a command or
    /// the team state missing, i.e. the deadline it holds), ms: median, p99 and max.
    pub world_detection_ms: [Option<f64>; 3],
    /// Recovery time (detection to the clock moving again) over all kills, ms: median, p99
    /// and max.
    pub recovery_ms: [Option<f64>; 3],
    /// Every game.
    pub games: Vec<ChaosGame>,
}

fn median_p99_max(mut v: Vec<f64>) -> [Option<f64>; 3] {
    v.sort_by(f64::total_cmp);
    [
        crate::stats::quantile(&v, 0.5),
        crate::stats::quantile(&v, 0.99),
        v.last().copied(),
    ]
}

/// Plan `n` kills for a game of `ticks` ticks from `rng` (`targets` not empty).
pub fn plan_kills(rng: &mut ChaCha8Rng, targets: &[Target], n: u32, ticks: u64) -> Vec<Kill> {
    let mut kills: Vec<Kill> = (0..n)
        .map(|_| {
            let role = match targets[rng.random_range(0..targets.len())] {
                Target::World => ProcessRole::World,
                Target::Coordinator => ProcessRole::Coordinator,
                Target::Pursuer => ProcessRole::Agent(AgentId::Pursuer(rng.random_range(1..=3))),
                Target::Evader => ProcessRole::Agent(AgentId::Evader),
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

/// Run the drill. SIGINT/SIGTERM end it at once, in a game or between games, with every
/// process of the game in play stopped: the error is [`LaunchError::Terminated`].
pub fn run(args: ChaosArgs) -> anyhow::Result<()> {
    let usage = |m: String| anyhow::Error::new(UsageError(m));
    if args.targets.is_empty() {
        return Err(usage("--targets needs at least one kind of process".into()));
    }
    if args.transport == pegsim_transport::TransportKind::Uds {
        return Err(usage(
            "pegsim chaos needs --transport iceoryx2 or zenoh: the uds transport has no fault tolerance"
                .into(),
        ));
    }
    let deadline = pegsim_world::limits::check_deadline_ms(args.deadline_ms).map_err(usage)?;
    let backoff =
        pegsim_world::limits::check_ms("--backoff-ms", args.backoff_ms, 0, MAX_BACKOFF_MS)
            .map_err(usage)?;
    let scenario = Scenario::resolve(&args.scenario).map_err(|e| usage(e.to_string()))?;
    pegsim_transport::Domain::of_process().map_err(|e| usage(e.to_string()))?;
    if let Some(dir) = &args.record_dir {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    }
    let mut games = Vec::new();
    let mut world_waits = Vec::new();
    for index in 0..args.runs {
        if let Some(sig) = signals::requested() {
            return Err(LaunchError::Terminated(sig).into());
        }
        let seed = crate::batch::game_seed(args.seed, index as u64);
        let mut reference_frames: Vec<Frame> = Vec::new();
        let reference = simulate(scenario.clone(), seed, &mut reference_frames)?;
        let record = args
            .record_dir
            .as_ref()
            .map(|d| d.join(format!("game-{index}.pgsm")));
        if let Some(path) = &record {
            // A recorder never overwrites; a drill re-run into the same folder starts afresh.
            match std::fs::remove_file(path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    anyhow::bail!("cannot replace {}: {e}", path.display())
                }
                _ => {}
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xc4a0_5000);
        let planned = plan_kills(&mut rng, &args.targets, args.kills, reference.ticks);
        let run_id = format!("chaos{}-{index}", std::process::id());
        let cfg = RunConfig {
            record: record.clone(),
            deadline,
            limit: std::time::Duration::from_secs(300),
            policy: args.policy,
            restart: Restart::Always {
                limit: args.kills + 1,
                backoff,
            },
            kills: planned.clone(),
            transport: args.transport,
            ..RunConfig::new(run_id.clone(), &args.scenario, seed)
        };
        let report = launcher::supervise(&cfg);
        if let Err(LaunchError::Terminated(sig)) = report {
            return Err(LaunchError::Terminated(sig).into());
        }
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
        let bells = pegsim_transport::Domain::of_process()?.bells_path(&run_id);
        if bells.exists() {
            leftovers.push(bells.display().to_string());
        }
        let recording = record
            .as_deref()
            .map(|p| RecordingVerdict::check(p, &reference_frames));
        let game = match report {
            Ok(r) => {
                world_waits.extend(r.world.missed_deadlines.iter().map(|m| m.waited_ms));
                let hash = Some(r.world.game.trajectory_hash.clone());
                ChaosGame {
                    index,
                    seed,
                    planned,
                    processes: r.processes,
                    faults: r.faults,
                    outcome: r.world.game.outcome.clone(),
                    equal_to_fault_free: hash.as_deref()
                        == Some(reference.trajectory_hash.as_str()),
                    trajectory_hash: hash,
                    fault_free_hash: reference.trajectory_hash.clone(),
                    leftovers,
                    advanced_by_poll: r.world.advanced_by_poll,
                    recording,
                }
            }
            Err(e) => ChaosGame {
                index,
                seed,
                planned,
                processes: Vec::new(),
                faults: Vec::new(),
                outcome: format!("error: {e}"),
                trajectory_hash: None,
                fault_free_hash: reference.trajectory_hash.clone(),
                equal_to_fault_free: false,
                leftovers,
                advanced_by_poll: 0,
                recording,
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
        ticks_advanced_by_poll: games.iter().map(|g| g.advanced_by_poll).sum(),
        recordings_ok: games
            .iter()
            .filter(|g| {
                g.recording.as_ref().is_some_and(|r| {
                    r.error.is_none() && r.torn_bytes == 0 && r.uncommanded_moving == 0
                })
            })
            .count() as u32,
        deadline_ms: args.deadline_ms,
        detection_ms: median_p99_max(faults.iter().filter_map(|f| f.detection_ms).collect()),
        world_detection_ms: median_p99_max(world_waits),
        recovery_ms: median_p99_max(faults.iter().filter_map(|f| f.recovery_ms).collect()),
        games,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} of {} games finished, {} equal to the fault-free game, {} left something behind, \
             {} ticks advanced by a poll; detection median {:?} ms (p99 {:?}); world's detection median {:?} ms (p99 {:?}) \
             at a {} ms deadline; recovery median {:?} ms",
            report.finished,
            report.runs,
            report.equal_hashes,
            report.with_leftovers,
            report.ticks_advanced_by_poll,
            report.detection_ms[0],
            report.detection_ms[1],
            report.world_detection_ms[0],
            report.world_detection_ms[1],
            report.deadline_ms,
            report.recovery_ms[0]
        );
        if args.record_dir.is_some() {
            println!(
                "{} of {} recordings read back whole",
                report.recordings_ok, report.runs
            );
        }
    }
    Ok(())
}
