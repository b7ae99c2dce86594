//! The summary of one game, as printed by `pegsim sim` and `pegsim run`: a short human
//! text, or one JSON object.

use crate::world::World;
use pegsim_interfaces::{Outcome, N_PURSUERS};
use serde::{Deserialize, Serialize};

/// Time per phase, seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// From the start to the first detection (or the end).
    pub sweep: f64,
    /// From detection to the capture phase (or the end).
    pub pursuit: f64,
    /// From the capture phase to the end.
    pub capture: f64,
}

/// Distances over the pursuit and capture phases, metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Distances {
    /// The evader.
    pub evader: f64,
    /// P1, P2, P3.
    pub pursuers: [f64; N_PURSUERS],
}

/// One game's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GameSummary {
    /// "captured" | "escaped" | "timeout".
    pub outcome: String,
    /// Game time at the end, seconds.
    pub game_time_s: f64,
    /// From first detection to capture, seconds; null unless captured after a detection.
    pub interception_time_s: Option<f64>,
    /// Time per phase.
    pub phase_times_s: PhaseTimes,
    /// Distances over the pursuit and capture phases.
    pub distances_m: Distances,
    /// Ticks played.
    pub ticks: u64,
    /// Whether the paper's sufficient condition held at detection; null if never detected.
    pub sufficient_condition: Option<bool>,
    /// Hex trajectory hash: same scenario + seed ⇒ same hash.
    pub trajectory_hash: String,
    /// The game seed.
    pub seed: u64,
    /// Scenario name.
    pub scenario: String,
    /// Sweep variant.
    pub sweep: String,
    /// The evader's start [x, y, heading].
    pub evader_start: [f64; 3],
    /// Game time of the first detection, seconds (null if none).
    pub detection_time_s: Option<f64>,
    /// Commands whose wheel speeds were NaN, infinite or over the limit (clamped).
    pub clamped_commands: u64,
    /// Commands refused (wrong version, agent or tick).
    pub refused_commands: u64,
    /// How the agents were connected.
    pub transport: String,
}

impl GameSummary {
    /// The summary of a finished (or stopped) world.
    pub fn from_world(world: &World, transport: &str) -> GameSummary {
        let book = world.bookkeeping();
        let dt = world.scenario().params.dt;
        let end = book.end_tick.unwrap_or(world.tick());
        let secs = |t: u64| t as f64 * dt;
        let detection = book.detection_tick.map(|t| t.min(end));
        let capture_start = book.capture_phase_tick.map(|t| t.min(end));
        let outcome = world.outcome();
        let phase_times_s = PhaseTimes {
            sweep: secs(detection.unwrap_or(end)),
            pursuit: detection.map_or(0.0, |d| secs(capture_start.unwrap_or(end) - d)),
            capture: capture_start.map_or(0.0, |c| secs(end - c)),
        };
        GameSummary {
            outcome: match outcome {
                Outcome::Running => "running".into(),
                other => other.as_str().into(),
            },
            game_time_s: secs(end),
            interception_time_s: match (outcome, detection) {
                (Outcome::Captured, Some(d)) => Some(secs(end - d)),
                _ => None,
            },
            phase_times_s,
            distances_m: Distances {
                evader: book.distances[0],
                pursuers: [book.distances[1], book.distances[2], book.distances[3]],
            },
            ticks: end,
            sufficient_condition: book.sufficient_condition,
            trajectory_hash: world.trajectory_hash(),
            seed: world.seed(),
            scenario: world.scenario().name.clone(),
            sweep: world.scenario().sweep.as_str().into(),
            evader_start: world.evader_start(),
            detection_time_s: detection.map(secs),
            clamped_commands: book.clamped_commands,
            refused_commands: book.refused_commands,
            transport: transport.into(),
        }
    }

    /// A few lines for a person.
    pub fn human(&self) -> String {
        let mut s = format!(
            "{} after {:.2} s ({} ticks), scenario {} (sweep {}), seed {}\n",
            self.outcome, self.game_time_s, self.ticks, self.scenario, self.sweep, self.seed
        );
        match self.detection_time_s {
            Some(t) => s += &format!("  evader first seen at {t:.2} s"),
            None => s += "  evader never seen",
        }
        if let Some(t) = self.interception_time_s {
            s += &format!(", intercepted {t:.2} s later");
        }
        s += "\n";
        s += &format!(
            "  phases: sweep {:.2} s, pursuit {:.2} s, capture {:.2} s\n",
            self.phase_times_s.sweep, self.phase_times_s.pursuit, self.phase_times_s.capture
        );
        let p = self.distances_m.pursuers;
        s += &format!(
            "  distance in pursuit+capture: evader {:.2} m, P1 {:.2} m, P2 {:.2} m, P3 {:.2} m\n",
            self.distances_m.evader, p[0], p[1], p[2]
        );
        if let Some(c) = self.sufficient_condition {
            s += &format!(
                "  sufficient condition at detection: {}\n",
                if c { "held" } else { "did not hold" }
            );
        }
        if self.clamped_commands > 0 || self.refused_commands > 0 {
            s += &format!(
                "  commands clamped: {}, refused: {}\n",
                self.clamped_commands, self.refused_commands
            );
        }
        s += &format!(
            "  trajectory hash {} ({})\n",
            self.trajectory_hash, self.transport
        );
        s
    }
}

/// Wall time per tick of a process-per-robot game, µs (`tick_wall_us`); null when no tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickWall {
    /// Ticks measured.
    pub n: usize,
    /// Median.
    pub median: Option<u64>,
    /// 99th percentile.
    pub p99: Option<u64>,
    /// Slowest.
    pub max: Option<u64>,
}

impl TickWall {
    /// Of the per-tick wall times `micros` (any order).
    pub fn of(mut micros: Vec<u64>) -> TickWall {
        micros.sort_unstable();
        let at = |q: f64| {
            (!micros.is_empty()).then(|| micros[((micros.len() - 1) as f64 * q).round() as usize])
        };
        TickWall {
            n: micros.len(),
            median: at(0.5),
            p99: at(0.99),
            max: micros.last().copied(),
        }
    }
}

/// What the world process prints when its game ends: the game's summary (the same fields as
/// `pegsim sim --json`) and how the game went over the transport. The crate that prints it
/// owns its shape; readers (the launcher, chaos, benchmarks) parse it into this type, so a
/// renamed field is a compile error, not a silent `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldReport {
    /// The game.
    #[serde(flatten)]
    pub game: GameSummary,
    /// Wall time per tick.
    pub tick_wall_us: TickWall,
    /// How many ticks had a missed deadline.
    pub missed_deadline_ticks: usize,
    /// Every missed deadline (tick, who, how long the world waited).
    pub missed_deadlines: Vec<crate::lockstep::MissedDeadline>,
    /// Under `stall`: ticks played without each robot's command because it had missed a
    /// deadline or vanished and had not been heard from since (not waited for), by robot
    /// name; 0 everywhere in a run without faults.
    #[serde(default)]
    pub played_without: PlayedWithout,
    /// The processes' wait strategy.
    pub wait: String,
    /// (iceoryx2) How the processes woke each other: `bell` or `event`; empty (and left out)
    /// for the other transports and in reports written before it was recorded.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub wake: String,
    /// Ticks whose lockstep moved on because a wait polled, not because a notification woke
    /// it (a lost wake-up; 0 in a healthy run). By process under `latency`.
    pub advanced_by_poll: u64,
    /// Per-hop latencies.
    pub latency: crate::latency::LatencyReport,
    /// Samples ignored because a process other than the service's own writer sent them, by
    /// service (`cmd/<agent>`, `team/down` counted by the world; `team/up` by the coordinator,
    /// added by the launcher). 0 everywhere in a run that only its own processes touched.
    pub foreign_samples: ForeignSamples,
}

/// Ticks played without a robot's command, by robot name.
pub type PlayedWithout = std::collections::BTreeMap<String, u64>;

/// [`PlayedWithout`] from counts by robot index.
pub fn played_without(counts: &[u64; pegsim_interfaces::N_ROBOTS]) -> PlayedWithout {
    pegsim_interfaces::AgentId::ALL
        .iter()
        .map(|a| (a.name(), counts[a.index()]))
        .collect()
}

/// Samples ignored for their writer, by service name below `pegsim/<run>/`.
pub type ForeignSamples = std::collections::BTreeMap<String, u64>;

/// The services whose writers the world checks, each at 0 (what a transport without foreign
/// writers reports: over uds each role is one accepted connection).
pub fn no_foreign_samples() -> ForeignSamples {
    pegsim_interfaces::AgentId::ALL
        .iter()
        .map(|a| format!("cmd/{}", a.name()))
        .chain(std::iter::once("team/down".to_string()))
        .map(|s| (s, 0))
        .collect()
}

/// The world's exit code when it refused a process at start-up ([`StartupRefusal`]).
pub const EXIT_REFUSED: u8 = 4;

/// What the world prints on stdout (one JSON line) when it refused a process at start-up:
/// the launcher reads it to name the role and the reason in its own error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartupRefusal {
    /// The role refused (`evader`, `p1`..`p3`, `coordinator`).
    pub refused_role: String,
    /// Why (for a protocol mismatch: both versions).
    pub reason: String,
}

/// One JSON object on one line, keys in alphabetical order at every level: the order the
/// reports had when they were built as `serde_json::Value` maps, which users' tools may diff.
pub fn json_line<T: Serialize>(report: &T) -> Result<String, serde_json::Error> {
    serde_json::to_value(report).map(|v| v.to_string())
}
