//! `pegsim dst`: the deterministic simulation of the lockstep (`pegsim_lab::dst`): the
//! exhaustive crash sets and `--schedules N` seeded random schedules under `--policy`, a JSON
//! report with `--json`, each failing schedule (shrunk) written to `--failures-dir`, and
//! `--replay FILE` to play one such file again, event by event with `--trace`.

use std::path::PathBuf;

use pegsim_geometry::scenario::LoadScenario;
use pegsim_interfaces::scenario::Scenario;
use pegsim_lab::dst::{explore, Exploration, Explorer, Schedule};
use pegsim_protocol::LossPolicy;

use crate::config::UsageError;

/// `pegsim dst`'s flags.
#[derive(Debug, clap::Args)]
pub struct DstArgs {
    /// Random schedules after the exhaustive sets.
    #[arg(long, default_value_t = 1000)]
    pub schedules: u64,
    /// The seed of the random schedules.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The loss policy: pause (the game must be the fault-free one) or stall (it must play on).
    #[arg(long, default_value = "pause")]
    pub policy: LossPolicy,
    /// The game's seed.
    #[arg(long, default_value_t = 3)]
    pub game_seed: u64,
    /// The world's deadline for a tick's commands, ms.
    #[arg(long, default_value_t = 500)]
    pub deadline_ms: u64,
    /// Most crashes in one random schedule.
    #[arg(long, default_value_t = 3)]
    pub max_crashes: u32,
    /// Skip the exhaustive sets.
    #[arg(long)]
    pub no_exhaustive: bool,
    /// Write each failing schedule (shrunk) to this directory, one JSON file each.
    #[arg(long)]
    pub failures_dir: Option<PathBuf>,
    /// Play this schedule file again (from --failures-dir) and print its verdict.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// With --replay: print every event.
    #[arg(long)]
    pub trace: bool,
    /// One JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run `pegsim dst`; a schedule that failed makes the exit status 1.
pub fn run(args: DstArgs) -> anyhow::Result<bool> {
    let scenario = Scenario::paper();
    if let Some(file) = &args.replay {
        let text = std::fs::read_to_string(file)
            .map_err(|e| UsageError(format!("cannot read {}: {e}", file.display())))?;
        let schedule: Schedule = serde_json::from_str(&text)
            .map_err(|e| UsageError(format!("{} is not a schedule: {e}", file.display())))?;
        let mut explorer = Explorer::new(
            scenario,
            schedule.game_seed,
            schedule.policy,
            args.deadline_ms,
        );
        explorer.trace = args.trace;
        let (verdict, crashed) = explorer.play(&schedule);
        let out = serde_json::json!({ "verdict": verdict, "crashes": crashed });
        println!("{}", serde_json::to_string(&out)?);
        return Ok(verdict.ok());
    }
    let report = explore(&Exploration {
        scenario,
        game_seed: args.game_seed,
        policy: args.policy,
        schedules: args.schedules,
        seed: args.seed,
        exhaustive: !args.no_exhaustive,
        deadline_ms: args.deadline_ms,
        max_crashes: args.max_crashes,
    });
    if let Some(dir) = &args.failures_dir {
        std::fs::create_dir_all(dir)?;
        for (i, f) in report.failures.iter().enumerate() {
            let path = dir.join(format!("schedule-{i}.json"));
            std::fs::write(&path, serde_json::to_string_pretty(&f.schedule)?)?;
            eprintln!("pegsim dst: failing schedule written to {}", path.display());
        }
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} random schedules: {} held, {} diverged; exhaustive: {} single, {} pairs, {} held, {} diverged; {} crashes in all; {:.1} s",
            report.schedules,
            report.holds,
            report.diverged,
            report.exhaustive.single,
            report.exhaustive.pairs,
            report.exhaustive.holds,
            report.exhaustive.diverged,
            report.crash_points,
            report.seconds
        );
        for f in &report.failures {
            println!("failed: {}", serde_json::to_string(f)?);
        }
    }
    let failed =
        report.holds + report.diverged + report.exhaustive.holds + report.exhaustive.diverged;
    Ok(failed == 0)
}
