//! `pegsim dst`: the deterministic simulation of a whole run ([`sim`]) explored schedule by
//! schedule — every single crash point and every pair of crash points within a tick,
//! enumerated, over start-up, a mid-game tick and the last tick; then as many seeded random
//! schedules as asked. After each: under `pause` the game is the fault-free one (its
//! trajectory hash at the tick it stopped equals the in-process game's at that tick), no robot
//! moved without a command, the recording has every tick once, no deadline was missed without a
//! fault to explain it, and the run did not stand still; under `stall` it plays on. A failing
//! schedule is shrunk (crashes dropped, delays and crash points made smaller while it still
//! fails) and can be written to a file that `pegsim dst --replay FILE` plays again.

pub mod sim;

use std::time::Instant;

use pegsim_interfaces::scenario::Scenario;
use pegsim_protocol::{LossPolicy, Nanos, MS};
use pegsim_world::World;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use sim::{Crash, Role, Schedule, Sim, SimSettings, Verdict};

use crate::inproc::{play_tick, InMemoryTransport};

/// Ticks a schedule plays after every crash has happened and every role is back, to see that
/// the run goes on.
const PLAY_ON: u64 = 8;

/// Virtual time without a tick after which a run is said to stand still: well past every
/// deadline and restart a schedule draws.
const STILL: Nanos = 20_000 * MS;

/// Restart delays the exhaustive sets try (µs): at once, a usual supervisor's backoff, and
/// longer than the deadline (the world reports the miss).
const EXHAUSTIVE_DELAYS_US: [u64; 3] = [20, 5_000, 700_000];

/// One failing schedule, shrunk.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Failure {
    /// The schedule, shrunk.
    pub schedule: Schedule,
    /// What it came to.
    pub verdict: Verdict,
}

/// The counts of an exhaustive set.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Exhaustive {
    /// Single crash points tried (each role at each of its actions, each restart delay).
    pub single: u64,
    /// Pairs tried (two crash points within one tick, each pair of delays).
    pub pairs: u64,
    /// Of those, schedules that held.
    pub holds: u64,
    /// Of those, schedules that diverged or broke a check.
    pub diverged: u64,
}

/// What an exploration found (`pegsim dst --json`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Report {
    /// Random schedules played.
    pub schedules: u64,
    /// Of those, schedules in which the run stood still.
    pub holds: u64,
    /// Of those, schedules whose game differs from the fault-free one under `pause`, or that
    /// broke a check of the recording or of the commands.
    pub diverged: u64,
    /// Crashes that happened, over every schedule (exhaustive ones included).
    pub crash_points: u64,
    /// The enumerated sets.
    pub exhaustive: Exhaustive,
    /// Wall time of the whole exploration.
    pub seconds: f64,
    /// The loss policy explored.
    pub policy: String,
    /// The first failures, shrunk (at most a few).
    pub failures: Vec<Failure>,
}

/// How to explore.
#[derive(Debug, Clone)]
pub struct Exploration {
    /// The scenario.
    pub scenario: Scenario,
    /// The game's seed.
    pub game_seed: u64,
    /// The loss policy.
    pub policy: LossPolicy,
    /// Random schedules after the exhaustive sets.
    pub schedules: u64,
    /// The seed of the random schedules.
    pub seed: u64,
    /// Run the exhaustive sets first.
    pub exhaustive: bool,
    /// The world's deadline (and the relay's), ms.
    pub deadline_ms: u64,
    /// Most crashes in one random schedule (at least 1).
    pub max_crashes: u32,
}

/// A prepared exploration: the reference hashes and the snapshots schedules start from.
pub struct Explorer {
    settings: SimSettings,
    game_seed: u64,
    policy: LossPolicy,
    /// The in-process game's trajectory hash after each tick (index = ticks played).
    reference: Vec<String>,
    /// Fault-free runs of the simulator, taken as a tick's observations go out.
    snapshots: Vec<(u64, Sim)>,
    /// Print every event of the schedules played (a replay).
    pub trace: bool,
}

impl Explorer {
    /// Prepare: play the in-process game for its hashes, and the simulator fault-free to
    /// each snapshot tick (start-up, a mid-game tick, the tick before the last).
    pub fn new(
        scenario: Scenario,
        game_seed: u64,
        policy: LossPolicy,
        deadline_ms: u64,
    ) -> Explorer {
        let mut world = World::new(scenario.clone(), game_seed).expect("a valid scenario");
        let mut bus = InMemoryTransport::default();
        let mut reference = vec![world.trajectory_hash()];
        while play_tick(&mut world, &mut bus).is_some() {
            reference.push(world.trajectory_hash());
        }
        let last = reference.len() as u64 - 1;
        let settings = SimSettings {
            scenario,
            deadline: deadline_ms * MS,
            idle: 10 * STILL,
            window: 3,
        };
        let mut snapshots = Vec::new();
        let mut sim = Sim::new(&settings, game_seed, policy);
        let ticks = [
            0,
            1,
            last / 4,
            last / 2,
            3 * last / 4,
            last.saturating_sub(1),
        ];
        for &t in &ticks {
            if sim.play_until(t, STILL).is_none() && sim.tick() == t {
                snapshots.push((t, sim.clone()));
            }
        }
        Explorer {
            settings,
            game_seed,
            policy,
            reference,
            snapshots,
            trace: false,
        }
    }

    /// The snapshot ticks schedules may start at.
    pub fn snapshot_ticks(&self) -> Vec<u64> {
        self.snapshots.iter().map(|(t, _)| *t).collect()
    }

    fn snapshot(&self, tick: u64) -> Option<&Sim> {
        self.snapshots
            .iter()
            .find(|(t, _)| *t == tick)
            .map(|(_, s)| s)
    }

    /// Each role's actions over `ticks` ticks from the snapshot at `start`, fault-free.
    fn actions_over(&self, start: u64, ticks: u64) -> [u64; 6] {
        let Some(base) = self.snapshot(start) else {
            return [0; 6];
        };
        let mut sim = base.clone();
        sim.begin(&self.schedule(start, 0, Vec::new()));
        sim.play_until(start + ticks, STILL);
        sim.actions()
    }

    fn schedule(&self, start_tick: u64, seed: u64, crashes: Vec<Crash>) -> Schedule {
        Schedule {
            game_seed: self.game_seed,
            start_tick,
            seed,
            policy: self.policy,
            crashes,
        }
    }

    /// Play one schedule; its verdict and the crashes that happened.
    pub fn play(&self, schedule: &Schedule) -> (Verdict, u64) {
        let Some(base) = self.snapshot(schedule.start_tick) else {
            return (
                Verdict::Broken {
                    tick: schedule.start_tick,
                    why: format!(
                        "no snapshot at tick {} (snapshots: {:?})",
                        schedule.start_tick,
                        self.snapshot_ticks()
                    ),
                },
                0,
            );
        };
        let mut sim = base.clone();
        sim.begin(schedule);
        sim.trace = self.trace;
        let planned = schedule.crashes.len() as u64;
        let until = schedule.start_tick + self.settings.window;
        let verdict = match sim.play_until(until, STILL) {
            Some(v) => v,
            None => {
                let on = sim.tick() + PLAY_ON;
                sim.play_until(on, STILL)
                    .unwrap_or_else(|| self.judge(&sim))
            }
        };
        (verdict, planned - sim.pending_crashes() as u64)
    }

    /// The checks after a run that went on: under pause, the fault-free game so far.
    fn judge(&self, sim: &Sim) -> Verdict {
        if let Some(tick) = sim.unexplained_miss() {
            return Verdict::Broken {
                tick,
                why: "a deadline was missed with every process up".into(),
            };
        }
        if self.policy == LossPolicy::Stall {
            return Verdict::Ok;
        }
        let tick = sim.recording().len() as u64;
        match (sim.recorded_hash(), self.reference.get(tick as usize)) {
            (Some(h), Some(r)) if h == *r => Verdict::Ok,
            _ => Verdict::Diverged { tick },
        }
    }

    /// Shrink a failing schedule: drop crashes, make delays and crash points smaller, while it
    /// still fails the same way.
    pub fn shrink(&self, schedule: &Schedule, verdict: &Verdict) -> Failure {
        let same = |v: &Verdict| std::mem::discriminant(v) == std::mem::discriminant(verdict);
        let mut best = schedule.clone();
        let mut best_verdict = verdict.clone();
        let mut improved = true;
        while improved {
            improved = false;
            let mut candidates = Vec::new();
            for i in 0..best.crashes.len() {
                let mut c = best.clone();
                c.crashes.remove(i);
                candidates.push(c);
                for smaller in [
                    Crash {
                        restart_after_us: best.crashes[i].restart_after_us / 2,
                        ..best.crashes[i]
                    },
                    Crash {
                        at_action: best.crashes[i].at_action / 2,
                        ..best.crashes[i]
                    },
                    Crash {
                        at_action: best.crashes[i].at_action.saturating_sub(1),
                        ..best.crashes[i]
                    },
                ] {
                    if smaller != best.crashes[i] {
                        let mut c = best.clone();
                        c.crashes[i] = smaller;
                        candidates.push(c);
                    }
                }
            }
            for c in candidates {
                let (v, _) = self.play(&c);
                if !v.ok() && same(&v) {
                    best = c;
                    best_verdict = v;
                    improved = true;
                    break;
                }
            }
        }
        Failure {
            schedule: best,
            verdict: best_verdict,
        }
    }

    /// Every single crash point and every pair within one tick, over the start-up, a
    /// mid-game tick and the last tick.
    pub fn exhaustive(&self, report: &mut Report) {
        let last = *self.snapshot_ticks().last().unwrap_or(&0);
        let mid = self.snapshot_ticks().get(3).copied().unwrap_or(0);
        // Start-up: from before the first hello to tick 1; the others one tick.
        for (start, ticks) in [(0, 1), (mid, 1), (last, 2)] {
            let counts = self.actions_over(start, ticks);
            let points: Vec<(Role, u64)> = Role::ALL
                .iter()
                .flat_map(|&r| (0..counts[r as usize]).map(move |i| (r, i)))
                .collect();
            for &(role, at) in &points {
                for delay in EXHAUSTIVE_DELAYS_US {
                    let crash = Crash {
                        role,
                        at_action: at,
                        restart_after_us: delay,
                    };
                    report.exhaustive.single += 1;
                    self.record(self.schedule(start, at ^ delay, vec![crash]), report, true);
                }
            }
            for (n, &(ra, ia)) in points.iter().enumerate() {
                for &(rb, ib) in &points[n + 1..] {
                    for (da, db) in [(20, 20), (5_000, 700_000)] {
                        let crashes = vec![
                            Crash {
                                role: ra,
                                at_action: ia,
                                restart_after_us: da,
                            },
                            Crash {
                                role: rb,
                                at_action: ib,
                                restart_after_us: db,
                            },
                        ];
                        report.exhaustive.pairs += 1;
                        self.record(self.schedule(start, ia * 31 + ib, crashes), report, true);
                    }
                }
            }
        }
    }

    /// Seeded random schedules: a snapshot, one to three crashes of any roles at any of their
    /// actions over the next three ticks, restarted after 10 µs to 1.5 s.
    pub fn random(&self, n: u64, seed: u64, max_crashes: u32, report: &mut Report) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let ticks = self.snapshot_ticks();
        let counts: Vec<[u64; 6]> = ticks.iter().map(|&t| self.actions_over(t, 3)).collect();
        for _ in 0..n {
            let k = rng.random_range(0..ticks.len());
            let crashes = (0..rng.random_range(1..=max_crashes.max(1)))
                .map(|_| {
                    let role = Role::ALL[rng.random_range(0..6)];
                    let most = counts[k][role as usize].max(1);
                    let restart_after_us = match rng.random_range(0..3) {
                        0 => rng.random_range(10..2_000),
                        1 => rng.random_range(2_000..100_000),
                        _ => rng.random_range(100_000..1_500_000),
                    };
                    Crash {
                        role,
                        at_action: rng.random_range(0..most),
                        restart_after_us,
                    }
                })
                .collect();
            report.schedules += 1;
            self.record(
                self.schedule(ticks[k], rng.random(), crashes),
                report,
                false,
            );
        }
    }

    fn record(&self, schedule: Schedule, report: &mut Report, exhaustive: bool) {
        let (verdict, crashed) = self.play(&schedule);
        report.crash_points += crashed;
        let hold = matches!(verdict, Verdict::Hold { .. });
        match (&verdict, exhaustive) {
            (Verdict::Ok, _) => return,
            (_, true) if hold => report.exhaustive.holds += 1,
            (_, true) => report.exhaustive.diverged += 1,
            (_, false) if hold => report.holds += 1,
            (_, false) => report.diverged += 1,
        }
        if report.failures.len() < 3 {
            report.failures.push(self.shrink(&schedule, &verdict));
        }
    }
}

/// Explore as `how` says.
pub fn explore(how: &Exploration) -> Report {
    let started = Instant::now();
    let explorer = Explorer::new(
        how.scenario.clone(),
        how.game_seed,
        how.policy,
        how.deadline_ms,
    );
    let mut report = Report {
        policy: how.policy.to_string(),
        ..Report::default()
    };
    if how.exhaustive {
        explorer.exhaustive(&mut report);
    }
    explorer.random(how.schedules, how.seed, how.max_crashes, &mut report);
    report.seconds = started.elapsed().as_secs_f64();
    report
}
