//! The game benchmark's results and reports (`pegsim bench game`): whole games of pegsim over
//! one transport, with the per-hop latencies the world records from the stamps in the messages
//! ([`pegsim_world::latency`]). The games themselves are played by the `pegsim` crate (it has
//! the launcher and the in-process mode); this module merges their reports into cases and
//! holds the file `game.json` ([`GameFile`]); `game_report.rs` prints the tables and draws the
//! plots.

use std::collections::{BTreeMap, BTreeSet};

use hdrhistogram::Histogram;
use pegsim_world::latency::{histogram, HopStats, LatencyReport};
use serde::{Deserialize, Serialize};

pub use crate::game_report::{
    frame_cost_table, hop_table, summary_table, svg_tick_cdf, svg_tick_vs_sensor,
};
use crate::report::{bytes_label, Palette};

/// How the processes of a game were connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GameTransport {
    /// One process per robot over iceoryx2, woken by pegsim's doorbell (the default).
    Iceoryx2,
    /// The same, woken by iceoryx2's own events (`--wake event`, what a run with a user's
    /// program uses).
    Iceoryx2Event,
    /// One process per robot over Unix domain sockets.
    Uds,
    /// Everything in one process, the in-memory transport.
    Inproc,
    /// One process per robot over Zenoh (TCP; loopback in `pegsim bench game`).
    Zenoh,
}

impl GameTransport {
    /// The name on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            GameTransport::Iceoryx2 => "iceoryx2",
            GameTransport::Iceoryx2Event => "iceoryx2-event",
            GameTransport::Uds => "uds",
            GameTransport::Inproc => "inproc",
            GameTransport::Zenoh => "zenoh",
        }
    }

    pub(crate) fn palette(self) -> Palette {
        match self {
            GameTransport::Iceoryx2 => Palette::Blue,
            GameTransport::Iceoryx2Event => Palette::Grey,
            GameTransport::Uds => Palette::Orange,
            GameTransport::Inproc => Palette::Green,
            GameTransport::Zenoh => Palette::Purple,
        }
    }
}

impl std::fmt::Display for GameTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for GameTransport {
    type Err = String;
    fn from_str(s: &str) -> Result<GameTransport, String> {
        match s {
            "iceoryx2" => Ok(GameTransport::Iceoryx2),
            "iceoryx2-event" => Ok(GameTransport::Iceoryx2Event),
            "uds" => Ok(GameTransport::Uds),
            "inproc" | "in-process" => Ok(GameTransport::Inproc),
            "zenoh" => Ok(GameTransport::Zenoh),
            other => Err(format!(
                "transport must be iceoryx2, iceoryx2-event, uds, inproc or zenoh, got {other:?}"
            )),
        }
    }
}

/// The machine's floor, measured in the same run as the games: the one-way latency of a
/// 64-byte message from one process to another that blocks waiting for it (`pegsim bench
/// transport`'s one-way case, wait `block`). A tick is a chain of such wake-ups; the summary
/// states it in units of this floor, so that the figure reads the same on any machine.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WakeFloor {
    /// The transport woken through (iceoryx2: a sample and an event; uds: a socket write;
    /// zenoh: a write on a loopback TCP socket, the link Zenoh's messages take).
    pub transport: GameTransport,
    /// One-way p50, ns.
    pub one_way_p50_ns: u64,
    /// One-way p99, ns.
    pub one_way_p99_ns: u64,
    /// Exchanges measured.
    pub samples: usize,
}

/// The machine's memory bandwidth for the two things a sensor frame costs, measured in the same
/// run with the frames' own code (`pegsim_transport::sensor::fill` and `checksum`) over a
/// buffer far larger than the caches: what a frame of N bytes costs at the least.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemoryBandwidth {
    /// Size of the buffer measured, bytes.
    pub buffer_bytes: u64,
    /// Writing a frame (the world's side), GB/s (10⁹ bytes), best of the repeats.
    pub write_gb_s: f64,
    /// Reading a frame whole (the agent's checksum), GB/s, best of the repeats.
    pub read_gb_s: f64,
}

impl MemoryBandwidth {
    /// The least time, ns, to write `bytes` bytes at this bandwidth.
    pub fn write_ns(&self, bytes: u64) -> f64 {
        bytes as f64 / self.write_gb_s
    }

    /// The least time, ns, to read `bytes` bytes at this bandwidth.
    pub fn read_ns(&self, bytes: u64) -> f64 {
        bytes as f64 / self.read_gb_s
    }
}

/// The tick p50 of `r` in units of its transport's one-way floor (`None` in process, or
/// without a floor for the transport).
pub fn tick_in_floors(r: &GameResult, floors: &[WakeFloor]) -> Option<f64> {
    let floor = floors.iter().find(|f| f.transport == r.transport)?;
    (floor.one_way_p50_ns > 0).then(|| r.hop("tick").p50_ns as f64 / floor.one_way_p50_ns as f64)
}

/// One game of a case.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GameRun {
    /// Its seed.
    pub seed: u64,
    /// Its trajectory hash.
    pub trajectory_hash: String,
    /// Ticks played.
    pub ticks: u64,
    /// What the world measured.
    pub latency: LatencyReport,
    /// CPU time of the run's child processes (getrusage RUSAGE_CHILDREN, user + system, whole
    /// run including start-up), ns per tick; none in process.
    pub rusage_cpu_ns_per_tick: Option<f64>,
    /// Context switches (voluntary + involuntary) of the run's child processes per tick
    /// (getrusage, whole run); none in process.
    pub rusage_csw_per_tick: Option<f64>,
    /// Minor page faults of the run's child processes per tick (getrusage, whole run: start-up
    /// faults included); none in process.
    pub rusage_minflt_per_tick: Option<f64>,
}

/// One case: every game of one transport, wait strategy and sensor frame size, merged.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GameResult {
    /// Transport.
    pub transport: GameTransport,
    /// Wait strategy (`-` in process, where nothing waits).
    pub wait: String,
    /// Sensor frame per agent per tick, bytes.
    pub sensor_bytes: u64,
    /// The games.
    pub games: Vec<GameRun>,
    /// Every hop over all games (merged histograms, without the buckets).
    pub hops: BTreeMap<String, HopStats>,
    /// Real-time factor at a 10 ms step over all games: ticks × 10 ms / wall time.
    pub rtf_10ms: f64,
    /// CPU time per tick, all processes, from the stamps (mean over games, weighted by ticks).
    pub cpu_ns_per_tick: f64,
    /// CPU time per tick of each process (mean over games, weighted by ticks).
    pub cpu_ns_per_tick_by_process: BTreeMap<String, f64>,
    /// CPU time per tick from getrusage (mean over games); none in process.
    pub rusage_cpu_ns_per_tick: Option<f64>,
    /// Sensor frames read wrong, over all games (must be 0).
    pub sensor_mismatches: u64,
    /// Context switches of all processes per tick (getrusage; mean over games).
    pub rusage_csw_per_tick: Option<f64>,
    /// Minor page faults of all processes per tick (getrusage; mean over games).
    pub rusage_minflt_per_tick: Option<f64>,
    /// Times the world blocked and was woken per tick (iceoryx2; mean over games).
    pub world_wakeups_per_tick: Option<f64>,
    /// Of those, wake-ups after which the world still had to wait (mean over games).
    pub world_vain_wakeups_per_tick: Option<f64>,
    /// Wake-ups of all agents per tick after which they still had to wait (a pursuer woken by
    /// its observation before the team state, or the other way round), from their commands;
    /// mean over games, where the world keeps an account too (iceoryx2, Zenoh).
    #[serde(default)]
    pub agents_vain_wakeups_per_tick: Option<f64>,
    /// Ticks that moved on because some process polled instead of being woken (sum).
    pub advanced_by_poll: u64,
    /// The tick's cumulative distribution: (latency ns, fraction of ticks at or below).
    pub tick_cdf: Vec<(u64, f64)>,
    /// The `compute` hop of each agent alone, over all games (merged, without the buckets).
    #[serde(default)]
    pub compute_by_agent: BTreeMap<String, HopStats>,
    /// Roles played by the user's own programs, as `ROLE=COMMAND` (`pegsim bench game
    /// --agent`); empty when every process is pegsim's own.
    #[serde(default)]
    pub user_agents: Vec<String>,
}

/// One histogram per key of the games' `hops(game)` maps, merged exactly from their buckets
/// (`each` sees every merged histogram), summarised without the buckets.
fn merged(
    games: &[GameRun],
    hops: impl Fn(&GameRun) -> &BTreeMap<String, HopStats>,
    each: &mut dyn FnMut(&str, &Histogram<u64>),
) -> BTreeMap<String, HopStats> {
    // Each name once, however many games have it (sorting by hop order and dropping adjacent
    // repeats left an agent's name, outside HOPS, to be merged once per game).
    let names: BTreeSet<&String> = games.iter().flat_map(|g| hops(g).keys()).collect();
    let mut out = BTreeMap::new();
    for name in names {
        let mut h = histogram();
        for g in games {
            if let Some(s) = hops(g).get(name) {
                rebuild(s, &mut h);
            }
        }
        if h.is_empty() {
            continue;
        }
        each(name, &h);
        let mut stats = HopStats::of(&h);
        stats.recorded.clear();
        out.insert(name.clone(), stats);
    }
    out
}

fn rebuild(stats: &HopStats, into: &mut Histogram<u64>) {
    for &(v, c) in &stats.recorded {
        let _ = into.record_n(v.max(1), c);
    }
}

/// The cumulative distribution of `h` at its bucket values (at most ~200 points).
fn cdf(h: &Histogram<u64>) -> Vec<(u64, f64)> {
    if h.is_empty() {
        return Vec::new();
    }
    let total = h.len() as f64;
    let mut points: Vec<(u64, f64)> = h
        .iter_recorded()
        .map(|v| (v.value_iterated_to(), v.count_since_last_iteration() as f64))
        .scan(0.0, |acc, (v, c)| {
            *acc += c;
            Some((v, *acc / total))
        })
        .collect();
    if points.len() > 200 {
        let step = points.len() / 200 + 1;
        let last = points[points.len() - 1];
        points = points.into_iter().step_by(step).collect();
        points.push(last);
    }
    points
}

impl GameResult {
    /// Merge the games of one case.
    pub fn merge(
        transport: GameTransport,
        wait: String,
        sensor_bytes: u64,
        games: Vec<GameRun>,
    ) -> GameResult {
        let mut tick_cdf = Vec::new();
        let hops = merged(&games, |g| &g.latency.hops, &mut |name, h| {
            if name == "tick" {
                tick_cdf = cdf(h);
            }
        });
        let compute_by_agent = merged(&games, |g| &g.latency.compute_by_agent, &mut |_, _| {});
        let ticks: u64 = games.iter().map(|g| g.latency.ticks).sum();
        let wall: f64 = games.iter().map(|g| g.latency.wall_s).sum();
        let weight = |g: &GameRun| g.latency.ticks as f64 / ticks.max(1) as f64;
        let mut by_process: BTreeMap<String, f64> = BTreeMap::new();
        for g in &games {
            for (p, v) in &g.latency.cpu_ns_per_tick {
                *by_process.entry(p.clone()).or_default() += v * weight(g);
            }
        }
        let mean = |f: &dyn Fn(&GameRun) -> Option<f64>| {
            let v: Vec<f64> = games.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let per_tick = |g: &GameRun, n: u64| (g.ticks > 0).then(|| n as f64 / g.ticks as f64);
        GameResult {
            transport,
            wait,
            sensor_bytes,
            hops,
            rtf_10ms: if wall > 0.0 {
                ticks as f64 * pegsim_world::latency::CONTROL_STEP_S / wall
            } else {
                0.0
            },
            cpu_ns_per_tick: by_process.values().sum(),
            cpu_ns_per_tick_by_process: by_process,
            rusage_cpu_ns_per_tick: mean(&|g| g.rusage_cpu_ns_per_tick),
            rusage_csw_per_tick: mean(&|g| g.rusage_csw_per_tick),
            rusage_minflt_per_tick: mean(&|g| g.rusage_minflt_per_tick),
            world_wakeups_per_tick: mean(&|g| {
                g.latency.world_waits.and_then(|w| per_tick(g, w.woken))
            }),
            world_vain_wakeups_per_tick: mean(&|g| {
                g.latency
                    .world_waits
                    .and_then(|w| per_tick(g, w.woken_in_vain))
            }),
            agents_vain_wakeups_per_tick: mean(&|g| {
                g.latency.world_waits?;
                per_tick(g, g.latency.woken_in_vain_by.values().sum())
            }),
            advanced_by_poll: games.iter().map(|g| g.latency.advanced_by_poll).sum(),
            sensor_mismatches: games.iter().map(|g| g.latency.sensor_mismatches).sum(),
            tick_cdf,
            compute_by_agent,
            games,
            user_agents: Vec::new(),
        }
    }

    /// The same case, played with the user's own programs in these roles (`ROLE=COMMAND`).
    pub fn with_user_agents(self, user_agents: Vec<String>) -> GameResult {
        GameResult {
            user_agents,
            ..self
        }
    }

    /// The transport column: the transport, and the roles the user's programs played
    /// (`iceoryx2 +evader`), so that a row with a Python robot stands beside pegsim's own.
    pub fn case_transport(&self) -> String {
        let mut name = self.transport.to_string();
        for spec in &self.user_agents {
            let role = spec.split_once('=').map_or(spec.as_str(), |(r, _)| r);
            name.push_str(&format!(" +{role}"));
        }
        name
    }

    /// The stats of hop `name` (empty if it has none).
    pub fn hop(&self, name: &str) -> HopStats {
        self.hops.get(name).cloned().unwrap_or_default()
    }

    pub(crate) fn label(&self) -> String {
        format!(
            "{} {} {}",
            self.case_transport(),
            self.wait,
            bytes_label(self.sensor_bytes as usize)
        )
    }
}

/// The file `game.json`: written by `pegsim bench game`, read back by the benchmark page.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GameFile {
    /// The machine.
    pub machine: crate::cli::Machine,
    /// The scenario.
    pub scenario: String,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The machine's one-way wake-up floor, measured in this run before the games.
    #[serde(default)]
    pub wake_floor: Vec<WakeFloor>,
    /// The machine's memory bandwidth for writing and reading frames, measured in this run
    /// (none when no case had frames).
    #[serde(default)]
    pub memory: Option<MemoryBandwidth>,
    /// Whether every case played the same game per seed.
    pub hashes_agree: bool,
    /// The disagreements, if any.
    pub hash_disagreements: Vec<String>,
    /// One entry per case.
    pub results: Vec<GameResult>,
}

impl GameFile {
    /// The case of pegsim's own processes over `transport` with wait strategy `wait` (a
    /// prefix: `spin-then-block` finds `spin-then-block:50`; `-` in process) and frames of
    /// `sensor_bytes`.
    pub fn case(
        &self,
        transport: GameTransport,
        wait: &str,
        sensor_bytes: u64,
    ) -> Option<&GameResult> {
        self.results.iter().find(|r| {
            r.transport == transport
                && r.wait.starts_with(wait)
                && r.sensor_bytes == sensor_bytes
                && r.user_agents.is_empty()
        })
    }

    /// The one-way floor of `transport`, if it was measured.
    pub fn floor(&self, transport: GameTransport) -> Option<&WakeFloor> {
        self.wake_floor.iter().find(|f| f.transport == transport)
    }
}

/// A frame size for file names: `0B`, `64KiB`, `1MiB`.
pub fn size_tag(bytes: u64) -> String {
    bytes_label(bytes as usize).replace(' ', "")
}

/// Whether every case played the same game for each seed (the cases with the user's own
/// programs compared among themselves: they play their own game): `Ok(n)` with the number of
/// seeds compared, or the disagreements (seed, case, hash).
pub fn hashes_agree(results: &[GameResult]) -> Result<usize, Vec<String>> {
    // A user's program plays its own game: it is compared only with the cases it played in.
    /// A seed and who played it (the user's programs, none for pegsim's own).
    type Players<'a> = (u64, &'a [String]);
    let mut by_seed: BTreeMap<Players, Vec<(String, &str)>> = BTreeMap::new();
    for r in results {
        for g in &r.games {
            by_seed
                .entry((g.seed, &r.user_agents))
                .or_default()
                .push((r.label(), &g.trajectory_hash));
        }
    }
    let mut bad = Vec::new();
    for ((seed, _), list) in &by_seed {
        if list.iter().any(|(_, h)| *h != list[0].1) {
            for (case, h) in list {
                bad.push(format!("seed {seed}: {case}: {h}"));
            }
        }
    }
    if bad.is_empty() {
        Ok(by_seed
            .keys()
            .map(|(seed, _)| seed)
            .collect::<BTreeSet<_>>()
            .len())
    } else {
        Err(bad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_world::latency::HopRecorder;

    fn game(seed: u64, hash: &str, ticks: u64) -> GameRun {
        let mut rec = HopRecorder::new(0);
        for t in 0..ticks {
            rec.tick_started(t);
            rec.published();
            rec.collected();
        }
        GameRun {
            seed,
            trajectory_hash: hash.into(),
            ticks,
            latency: rec.report(),
            rusage_cpu_ns_per_tick: Some(1000.0),
            rusage_csw_per_tick: Some(ticks as f64),
            rusage_minflt_per_tick: None,
        }
    }

    #[test]
    fn frames_are_costed_at_the_measured_bandwidth() {
        let mut r = GameResult::merge(GameTransport::Iceoryx2, "block".into(), 1 << 20, vec![]);
        r.hops.insert(
            "sensor_read".into(),
            HopStats {
                count: 1,
                p50_ns: 200_000,
                ..HopStats::default()
            },
        );
        let m = MemoryBandwidth {
            buffer_bytes: 256 << 20,
            write_gb_s: 10.0,
            read_gb_s: 10.0,
        };
        // 1 MiB at 10 GB/s = 104.9 µs; read in 200 µs = 1.9× that.
        assert!((m.read_ns(1 << 20) - 104_857.6).abs() < 1e-6);
        let table = frame_cost_table(&[r.clone()], Some(&m));
        assert!(table.contains("104.9") && table.contains("1.9×"), "{table}");
        assert!(frame_cost_table(&[r], None).is_empty());
    }

    #[test]
    fn merging_adds_the_games_up() {
        let r = GameResult::merge(
            GameTransport::Uds,
            "block".into(),
            0,
            vec![game(1, "a", 50), game(2, "b", 30)],
        );
        assert_eq!(r.hop("lockstep").count, 80);
        assert_eq!(r.hop("tick").count, 49 + 29);
        assert!(r.hop("lockstep").recorded.is_empty());
        assert!(r
            .tick_cdf
            .last()
            .is_some_and(|&(_, q)| (q - 1.0).abs() < 1e-9));
        assert_eq!(r.rusage_cpu_ns_per_tick, Some(1000.0));
        assert_eq!(r.rusage_csw_per_tick, Some(40.0), "the mean of 50 and 30");
        assert_eq!(r.rusage_minflt_per_tick, None);
        assert_eq!(r.advanced_by_poll, 0);
        let table = summary_table(std::slice::from_ref(&r), &[]);
        assert!(table.contains("uds") && table.contains("80"));
        let floor = |transport, p50| WakeFloor {
            transport,
            one_way_p50_ns: p50,
            one_way_p99_ns: p50 * 2,
            samples: 100,
        };
        let tick = r.hop("tick").p50_ns as f64;
        // Only the floor of the case's own transport counts.
        let floors = [
            floor(GameTransport::Iceoryx2, 1),
            floor(GameTransport::Uds, 10),
        ];
        assert_eq!(tick_in_floors(&r, &floors), Some(tick / 10.0));
        assert_eq!(tick_in_floors(&r, &floors[..1]), None);
        assert!(summary_table(std::slice::from_ref(&r), &floors)
            .contains(&format!("{:.1}×", tick / 10.0)));
        assert!(hop_table(std::slice::from_ref(&r)).contains("lockstep"));
    }

    #[test]
    fn hashes_must_agree_per_seed() {
        let a = GameResult::merge(
            GameTransport::Uds,
            "block".into(),
            0,
            vec![game(1, "h1", 3)],
        );
        let b = GameResult::merge(
            GameTransport::Iceoryx2,
            "block".into(),
            0,
            vec![game(1, "h1", 3), game(2, "h2", 3)],
        );
        assert_eq!(hashes_agree(&[a.clone(), b.clone()]), Ok(2));
        let c = GameResult::merge(GameTransport::Inproc, "-".into(), 0, vec![game(1, "zz", 3)]);
        let bad = hashes_agree(&[a, b, c]).expect_err("seed 1 differs");
        assert!(bad.iter().any(|l| l.contains("inproc") && l.contains("zz")));
    }

    #[test]
    fn plots_are_well_formed_enough() {
        let rows: Vec<GameResult> = [0u64, 65_536, 1 << 20]
            .iter()
            .flat_map(|&s| {
                [GameTransport::Iceoryx2, GameTransport::Uds]
                    .map(|t| GameResult::merge(t, "block".into(), s, vec![game(1, "h", 20)]))
            })
            .collect();
        let svg = svg_tick_vs_sensor(&rows);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 4);
        assert!(svg.contains("64 KiB") && svg.contains("1 MiB"));
        let cdf = svg_tick_cdf(&rows[..2], "CDF");
        assert_eq!(cdf.matches("<polyline").count(), 2);
        assert!(!svg.contains("NaN") && !cdf.contains("NaN") && !cdf.contains("inf"));
    }
}
