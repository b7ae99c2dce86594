//! `pegsim bench throughput`: how fast batches play, and where a tick's time goes.
//!
//! Two measurements, each repeated and reported as the median over the repeats:
//! - **batch**: the same batch of `--games` games (the `pegsim batch` code path, no output
//!   files) played with each `--jobs` count in turn, one after the other in every repeat, so
//!   the counts are compared side by side on the same (shared, noisy) machine: games/s.
//! - **breakdown**: the in-process tick taken apart: ns per `World::step`, per observation
//!   built, per ground-truth snapshot, per evader and pursuer decision, per coordinator relay,
//!   and per whole tick (the step is timed as `World::advance`, the step without the recording
//!   frame that a batch does not keep). The games are the batch's first `--breakdown-games` games, played on
//!   one thread with a clock read around each part; their trajectory hashes are checked against
//!   the batch's rows, so the taken-apart loop is known to play the very same games. On a
//!   shared machine the thread is preempted inside the parts; the per-call figures are
//!   therefore the parts' shares of the wall time applied to the thread's CPU time per tick
//!   (preemption removed pro rata), and the raw wall time per tick is reported beside them.

use pegsim_geometry::LoadScenario;
use std::time::Instant;

use pegsim_coordinator::Coordinator;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{Observation, Outcome, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS};
use pegsim_pursuer::decide_into;
use pegsim_pursuer::team::Team;
use pegsim_world::World;
use serde::Serialize;

use crate::batch::{self, game_seed, BatchSpec, GameRow, Shard, BATCH_FORMAT};

/// Options of `pegsim bench throughput`.
#[derive(Debug, Clone, clap::Args)]
pub struct ThroughputArgs {
    /// `paper` (built in) or a scenario TOML file.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Games per batch run.
    #[arg(long, default_value_t = 200)]
    pub games: u64,
    /// Base seed of the batch.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker-thread counts to compare (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub jobs: Vec<usize>,
    /// Repeats of every measurement; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Games played taken apart for the per-call breakdown (the batch's first ones).
    #[arg(long, default_value_t = 50)]
    pub breakdown_games: u64,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum ThroughputError {
    /// Bad options.
    #[error("{0}")]
    Usage(String),
    /// A game failed.
    #[error(transparent)]
    Batch(#[from] batch::BatchError),
    /// The taken-apart loop played another game than the batch.
    #[error("breakdown game {index} (seed {seed}) has trajectory hash {got}, the batch's is {want}: the benchmark's tick loop no longer matches the in-process one")]
    Diverged {
        /// Game index.
        index: u64,
        /// Its seed.
        seed: u64,
        /// Hash of the breakdown loop.
        got: String,
        /// Hash of the batch.
        want: String,
    },
}

/// Batch throughput at one worker count.
#[derive(Debug, Clone, Serialize)]
pub struct BatchThroughput {
    /// Worker threads.
    pub jobs: usize,
    /// Median games per second over the repeats.
    pub games_per_s: f64,
    /// Wall time of each repeat (s).
    pub wall_s: Vec<f64>,
    /// Median games per CPU second (all threads): steadier than wall time on a shared
    /// machine, and what an optimisation of the game loop changes.
    pub games_per_cpu_s: f64,
    /// CPU time of each repeat (s, all threads).
    pub cpu_s: Vec<f64>,
}

/// Median ns per call of each part of the in-process tick.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Breakdown {
    /// One whole tick: observations, truth, decisions, relay, step (thread CPU time).
    pub tick_ns: f64,
    /// One whole tick, wall time (includes time the thread was preempted).
    pub tick_wall_ns: f64,
    /// `World::advance`: the step as a batch plays it (the same step, no frame built).
    pub step_ns: f64,
    /// `World::observe`, per observation (four a tick).
    pub observe_ns: f64,
    /// `World::truth`.
    pub truth_ns: f64,
    /// `pegsim_evader::decide`.
    pub evader_decide_ns: f64,
    /// `pegsim_pursuer::decide`, per pursuer (three a tick; the team state decoded once a tick
    /// for all three, counted here).
    pub pursuer_decide_ns: f64,
    /// `Coordinator::relay`.
    pub relay_ns: f64,
    /// Ticks per game played, mean.
    pub ticks_per_game: f64,
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct ThroughputReport {
    /// Scenario name.
    pub scenario: String,
    /// Games per batch run.
    pub games: u64,
    /// Base seed.
    pub seed: u64,
    /// Repeats.
    pub repeats: usize,
    /// Batch throughput by worker count.
    pub batch: Vec<BatchThroughput>,
    /// Games taken apart per repeat.
    pub breakdown_games: u64,
    /// Per-call times.
    pub breakdown: Breakdown,
}

/// The median of `values` (0 when empty).
fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}

/// Time spent in one part of the tick.
#[derive(Debug, Clone, Copy, Default)]
struct Part {
    ns: u128,
    calls: u64,
}

impl Part {
    fn add(&mut self, from: Instant, to: Instant, calls: u64) {
        self.ns += (to - from).as_nanos();
        self.calls += calls;
    }
    fn per_call(&self) -> f64 {
        if self.calls == 0 {
            0.0
        } else {
            self.ns as f64 / self.calls as f64
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Parts {
    tick: Part,
    step: Part,
    observe: Part,
    truth: Part,
    evader: Part,
    pursuer: Part,
    relay: Part,
}

/// Play one game the way the in-process transport does (`inproc::InMemoryTransport` driven by
/// `pegsim_world::service::run`), with a clock read around each part. Returns its hash.
fn play_taken_apart(
    scenario: Scenario,
    seed: u64,
    parts: &mut Parts,
) -> Result<World, ThroughputError> {
    let mut world = World::new(scenario, seed)
        .map_err(|e| ThroughputError::Usage(format!("game of seed {seed}: {e}")))?;
    let coordinator = Coordinator::new();
    let mut team_down = TeamState::default();
    let mut team_up = [None; N_PURSUERS];
    let mut commands: [Option<WheelCommand>; N_ROBOTS] = [None; N_ROBOTS];
    let mut observations = [Observation::default(); N_ROBOTS];
    while world.outcome() == Outcome::Running {
        let t0 = Instant::now();
        pegsim_world::service::observe_all(&world, &mut observations);
        let t1 = Instant::now();
        let truth = world.truth();
        std::hint::black_box(&truth);
        let t2 = Instant::now();
        // As the in-process transport does: in place, the team state decoded once for all.
        let [evader, pursuers @ ..] = &mut commands;
        pegsim_evader::decide_into(&observations[0], evader.get_or_insert_default());
        let t3 = Instant::now();
        let team = Team::decode(&team_down);
        for (p, (cmd, msg)) in pursuers.iter_mut().zip(&mut team_up).enumerate() {
            decide_into(
                &observations[p + 1],
                &team,
                cmd.get_or_insert_default(),
                msg.get_or_insert_default(),
            );
        }
        let t4 = Instant::now();
        team_down = coordinator.relay(world.tick(), &team_up);
        let t5 = Instant::now();
        std::hint::black_box(world.advance(&commands));
        let t6 = Instant::now();
        parts.observe.add(t0, t1, N_ROBOTS as u64);
        parts.truth.add(t1, t2, 1);
        parts.evader.add(t2, t3, 1);
        parts.pursuer.add(t3, t4, N_PURSUERS as u64);
        parts.relay.add(t4, t5, 1);
        parts.step.add(t5, t6, 1);
        parts.tick.add(t0, t6, 1);
    }
    Ok(world)
}

/// CPU time of the whole process so far (s); 0 where the clock is unavailable.
fn process_cpu_s() -> f64 {
    cpu_s(nix::time::ClockId::CLOCK_PROCESS_CPUTIME_ID)
}

/// CPU time of `clock` (s); 0 where it is unavailable.
fn cpu_s(clock: nix::time::ClockId) -> f64 {
    nix::time::clock_gettime(clock).map_or(0.0, |t| t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9)
}

/// The spec of the benchmark's batch.
fn spec(scenario: &Scenario, seed: u64, games: u64) -> BatchSpec {
    BatchSpec {
        format: BATCH_FORMAT,
        scenario_toml: scenario.to_toml(),
        scenario: scenario.name.clone(),
        seed,
        runs: games,
        sweeps: vec![scenario.sweep],
        shard: Shard::WHOLE,
    }
}

/// Run the benchmark; `progress` gets a line per finished measurement.
pub fn measure(
    args: &ThroughputArgs,
    progress: &mut dyn FnMut(&str),
) -> Result<ThroughputReport, ThroughputError> {
    if args.games == 0 || args.repeats == 0 || args.jobs.is_empty() || args.jobs.contains(&0) {
        return Err(ThroughputError::Usage(
            "--games, --repeats and every --jobs count must be at least 1".into(),
        ));
    }
    if args.breakdown_games > args.games {
        return Err(ThroughputError::Usage(format!(
            "--breakdown-games ({}) cannot exceed --games ({})",
            args.breakdown_games, args.games
        )));
    }
    let scenario =
        Scenario::resolve(&args.scenario).map_err(|e| ThroughputError::Usage(e.to_string()))?;
    let spec = spec(&scenario, args.seed, args.games);
    let mut walls: Vec<Vec<f64>> = vec![Vec::new(); args.jobs.len()];
    let mut cpus: Vec<Vec<f64>> = vec![Vec::new(); args.jobs.len()];
    let mut rows: Vec<GameRow> = Vec::new();
    let mut per_repeat: Vec<Breakdown> = Vec::new();
    for repeat in 0..args.repeats {
        for (slot, &jobs) in args.jobs.iter().enumerate() {
            let (start, cpu_start) = (Instant::now(), process_cpu_s());
            rows = batch::run(&spec, &scenario, jobs, &|_, _| {}, None)?;
            let secs = start.elapsed().as_secs_f64();
            walls[slot].push(secs);
            cpus[slot].push(process_cpu_s() - cpu_start);
            progress(&format!(
                "repeat {}: {} games, {jobs} jobs: {secs:.2} s ({:.1} games/s)",
                repeat + 1,
                args.games,
                args.games as f64 / secs
            ));
        }
        let mut parts = Parts::default();
        let mut ticks = 0u64;
        let thread_cpu = || cpu_s(nix::time::ClockId::CLOCK_THREAD_CPUTIME_ID);
        let cpu_start = thread_cpu();
        for row in rows.iter().take(args.breakdown_games as usize) {
            let seed = game_seed(args.seed, row.index);
            let world = play_taken_apart(scenario.clone(), seed, &mut parts)?;
            ticks += world.tick();
            let got = world.trajectory_hash();
            if got != row.summary.trajectory_hash {
                return Err(ThroughputError::Diverged {
                    index: row.index,
                    seed,
                    got,
                    want: row.summary.trajectory_hash.clone(),
                });
            }
        }
        let cpu_ns = (thread_cpu() - cpu_start) * 1e9;
        let wall_ns = parts.tick.ns as f64;
        // The games' CPU time over their wall time (1 on an idle machine).
        let on_cpu = if cpu_ns > 0.0 && wall_ns > 0.0 {
            (cpu_ns / wall_ns).min(1.0)
        } else {
            1.0
        };
        let b = Breakdown {
            tick_ns: parts.tick.per_call() * on_cpu,
            tick_wall_ns: parts.tick.per_call(),
            step_ns: parts.step.per_call() * on_cpu,
            observe_ns: parts.observe.per_call() * on_cpu,
            truth_ns: parts.truth.per_call() * on_cpu,
            evader_decide_ns: parts.evader.per_call() * on_cpu,
            pursuer_decide_ns: parts.pursuer.per_call() * on_cpu,
            relay_ns: parts.relay.per_call() * on_cpu,
            ticks_per_game: ticks as f64 / args.breakdown_games.max(1) as f64,
        };
        progress(&format!(
            "repeat {}: breakdown of {} games: {:.0} ns/tick, {:.0} ns/step",
            repeat + 1,
            args.breakdown_games,
            b.tick_ns,
            b.step_ns
        ));
        per_repeat.push(b);
    }
    let med = |f: fn(&Breakdown) -> f64| median(&mut per_repeat.iter().map(f).collect::<Vec<_>>());
    let breakdown = Breakdown {
        tick_ns: med(|b| b.tick_ns),
        tick_wall_ns: med(|b| b.tick_wall_ns),
        step_ns: med(|b| b.step_ns),
        observe_ns: med(|b| b.observe_ns),
        truth_ns: med(|b| b.truth_ns),
        evader_decide_ns: med(|b| b.evader_decide_ns),
        pursuer_decide_ns: med(|b| b.pursuer_decide_ns),
        relay_ns: med(|b| b.relay_ns),
        ticks_per_game: med(|b| b.ticks_per_game),
    };
    let batch = args
        .jobs
        .iter()
        .zip(walls.into_iter().zip(cpus))
        .map(|(&jobs, (wall_s, cpu_s))| {
            let rate = |times: &[f64]| {
                median(
                    &mut times
                        .iter()
                        .map(|s| args.games as f64 / s)
                        .collect::<Vec<_>>(),
                )
            };
            BatchThroughput {
                jobs,
                games_per_s: rate(&wall_s),
                wall_s,
                games_per_cpu_s: rate(&cpu_s),
                cpu_s,
            }
        })
        .collect();
    Ok(ThroughputReport {
        scenario: scenario.name.clone(),
        games: args.games,
        seed: args.seed,
        repeats: args.repeats,
        batch,
        breakdown_games: args.breakdown_games,
        breakdown,
    })
}

impl ThroughputReport {
    /// A table for a person.
    pub fn human(&self) -> String {
        let mut out = format!(
            "batch throughput, scenario {} ({} games, seed {}, median of {} repeats)\n",
            self.scenario, self.games, self.seed, self.repeats
        );
        for b in &self.batch {
            out += &format!(
                "  {} jobs: {:8.1} games/s  ({:.0} s for 10,000 games), {:.1} games per CPU second\n",
                b.jobs,
                b.games_per_s,
                10_000.0 / b.games_per_s,
                b.games_per_cpu_s
            );
        }
        let b = &self.breakdown;
        out += &format!(
            "per call, one thread, CPU time ({} games, {:.0} ticks a game; wall time per tick {:.0} ns):\n",
            self.breakdown_games, b.ticks_per_game, b.tick_wall_ns
        );
        let rows = [
            ("whole tick", b.tick_ns, 1.0),
            ("World::advance", b.step_ns, 1.0),
            ("World::observe", b.observe_ns, N_ROBOTS as f64),
            ("World::truth", b.truth_ns, 1.0),
            ("evader decide", b.evader_decide_ns, 1.0),
            ("pursuer decide", b.pursuer_decide_ns, N_PURSUERS as f64),
            ("coordinator relay", b.relay_ns, 1.0),
        ];
        for (name, ns, per_tick) in rows {
            out += &format!(
                "  {name:<18} {ns:9.0} ns  ×{per_tick:.0}/tick = {:5.1}% of a tick\n",
                100.0 * ns * per_tick / b.tick_ns.max(1.0)
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut []), 0.0);
    }

    #[test]
    fn the_taken_apart_loop_plays_the_in_process_game() {
        let scenario = Scenario::paper();
        let seed = game_seed(1, 0);
        let mut parts = Parts::default();
        let world = play_taken_apart(scenario.clone(), seed, &mut parts).expect("plays");
        let summary = crate::inproc::simulate(scenario, seed, &mut ()).expect("plays");
        assert_eq!(world.trajectory_hash(), summary.trajectory_hash);
        assert_eq!(parts.step.calls, world.tick());
        assert_eq!(parts.observe.calls, world.tick() * N_ROBOTS as u64);
    }

    #[test]
    fn zero_games_is_refused() {
        let args = ThroughputArgs {
            scenario: "paper".into(),
            games: 0,
            seed: 1,
            jobs: vec![1],
            repeats: 1,
            breakdown_games: 0,
            json: false,
        };
        let err = measure(&args, &mut |_| {}).expect_err("refused");
        assert!(err.to_string().contains("at least 1"), "{err}");
    }
}
