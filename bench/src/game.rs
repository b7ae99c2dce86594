//! The game benchmark's results and reports (`pegsim bench game`): whole games of pegsim over
//! one transport, with the per-hop latencies the world records from the stamps in the messages
//! ([`pegsim_world::latency`]). The games themselves are played by the `pegsim` crate (it has
//! the launcher and the in-process mode); this module merges their reports, prints the tables
//! and draws the plots.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use hdrhistogram::Histogram;
use pegsim_world::latency::{histogram, HopStats, LatencyReport, HOPS};
use serde::{Deserialize, Serialize};

use crate::report::{
    bytes_label, decade_label, marker, polyline, table_text, us, xml_escape, Palette,
};

/// How the processes of a game were connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GameTransport {
    /// One process per robot over iceoryx2.
    Iceoryx2,
    /// One process per robot over Unix domain sockets.
    Uds,
    /// Everything in one process, the in-memory transport.
    Inproc,
}

impl GameTransport {
    /// The name on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            GameTransport::Iceoryx2 => "iceoryx2",
            GameTransport::Uds => "uds",
            GameTransport::Inproc => "inproc",
        }
    }

    fn palette(self) -> Palette {
        match self {
            GameTransport::Iceoryx2 => Palette::Blue,
            GameTransport::Uds => Palette::Orange,
            GameTransport::Inproc => Palette::Green,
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
            "uds" => Ok(GameTransport::Uds),
            "inproc" | "in-process" => Ok(GameTransport::Inproc),
            other => Err(format!(
                "transport must be iceoryx2, uds or inproc, got {other:?}"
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
    /// The transport woken through (iceoryx2: a sample and an event; uds: a socket write).
    pub transport: GameTransport,
    /// One-way p50, ns.
    pub one_way_p50_ns: u64,
    /// One-way p99, ns.
    pub one_way_p99_ns: u64,
    /// Exchanges measured.
    pub samples: usize,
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
    let mut names: Vec<&String> = games.iter().flat_map(|g| hops(g).keys()).collect();
    names.sort_by_key(|n| HOPS.iter().position(|h| h == n).unwrap_or(HOPS.len()));
    names.dedup();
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

    fn label(&self) -> String {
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

/// The summary table: one row per case; the tick (also in units of the same run's one-way
/// wake-up `floors`), real-time factor, CPU per tick.
pub fn summary_table(results: &[GameResult], floors: &[WakeFloor]) -> String {
    let header = [
        "transport",
        "wait",
        "sensor",
        "games",
        "ticks",
        "tick p50",
        "p90",
        "p99",
        "max",
        "tick/floor",
        "lockstep p50",
        "RTF@10ms",
        "cpu/tick",
        "rusage/tick",
        "csw/tick",
        "minflt/tick",
        "world wake/tick",
        "in vain",
        "by poll",
    ];
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            let t = r.hop("tick");
            vec![
                r.case_transport(),
                r.wait.clone(),
                bytes_label(r.sensor_bytes as usize),
                r.games.len().to_string(),
                r.games.iter().map(|g| g.ticks).sum::<u64>().to_string(),
                us(t.p50_ns),
                us(t.p90_ns),
                us(t.p99_ns),
                us(t.max_ns),
                tick_in_floors(r, floors).map_or("-".into(), |x| format!("{x:.1}×")),
                us(r.hop("lockstep").p50_ns),
                format!("{:.0}×", r.rtf_10ms),
                us(r.cpu_ns_per_tick as u64),
                r.rusage_cpu_ns_per_tick
                    .map_or("-".into(), |v| us(v as u64)),
                per_tick(r.rusage_csw_per_tick),
                per_tick(r.rusage_minflt_per_tick),
                per_tick(r.world_wakeups_per_tick),
                per_tick(r.world_vain_wakeups_per_tick),
                r.advanced_by_poll.to_string(),
            ]
        })
        .collect();
    let mut out = table_text(&header, &rows, 3);
    out.push_str(
        "µs; tick = world starts tick k -> starts tick k+1 (whole loop); tick/floor = tick p50 over \
         the same run's one-way wake-up p50 of that transport (how many sequential wake-ups a \
         tick costs); lockstep = until every \
         command and the team state are in; RTF@10ms = ticks x 10 ms / wall time; cpu/tick = \
         CPU of every process per tick from the stamps (steady state), rusage = getrusage of \
         the children over the whole run (start-up included); csw = context switches and \
         minflt = minor page faults of the children per tick (getrusage, whole run); world \
         wake = times the world was woken per tick, in vain = of those, wake-ups after which it \
         still waited; by poll = ticks that moved on because a process polled instead of being \
         woken (must be 0)\n",
    );
    out
}

/// The per-hop table: one row per case and hop, p50 / p90 / p99 / max in µs.
pub fn hop_table(results: &[GameResult]) -> String {
    let header = [
        "transport",
        "wait",
        "sensor",
        "hop",
        "samples",
        "p50",
        "p90",
        "p99",
        "max",
    ];
    let mut rows = Vec::new();
    for r in results {
        let by_agent = r
            .compute_by_agent
            .iter()
            .map(|(a, h)| (format!("compute {a}"), h));
        let hops = HOPS
            .iter()
            .filter_map(|&name| Some((name.to_string(), r.hops.get(name)?)));
        for (name, h) in hops.chain(by_agent) {
            rows.push(vec![
                r.case_transport(),
                r.wait.clone(),
                bytes_label(r.sensor_bytes as usize),
                name,
                h.count.to_string(),
                us(h.p50_ns),
                us(h.p90_ns),
                us(h.p99_ns),
                us(h.max_ns),
            ]);
        }
    }
    let mut out = table_text(&header, &rows, 4);
    out.push_str(
        "µs; hops as in pegsim_world::latency (per agent for observation .. command; \
         `compute <agent>` is one agent's alone)\n",
    );
    out
}

/// A per-tick count for the tables (`-` where there is none).
fn per_tick(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

/// Plot geometry shared by the two plots.
struct Frame {
    w: f64,
    h: f64,
    ml: f64,
    mt: f64,
    pw: f64,
    ph: f64,
}

impl Frame {
    fn new() -> Frame {
        let (w, h, ml, mr, mt, mb) = (960.0, 600.0, 80.0, 280.0, 50.0, 60.0);
        Frame {
            w,
            h,
            ml,
            mt,
            pw: w - ml - mr,
            ph: h - mt - mb,
        }
    }

    fn open(&self, title: &str) -> String {
        format!(
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{}" y="24" text-anchor="middle" font-size="16">{}</text>
<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#333"/>
"##,
            self.ml + self.pw / 2.0,
            xml_escape(title),
            self.ml,
            self.mt,
            self.pw,
            self.ph,
            w = self.w,
            h = self.h,
        )
    }

    /// Log-scale latency axis (µs) on y from 10^y0 to 10^y1.
    fn y_log(&self, svg: &mut String, y0: f64, y1: f64) {
        let mut d = y0 as i32;
        while d <= y1 as i32 {
            let v = 10f64.powi(d);
            let y = self.mt + self.ph - (v.log10() - y0) / (y1 - y0) * self.ph;
            let label = decade_label(v);
            let _ = writeln!(
                svg,
                r##"<line x1="{}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{label}</text>"##,
                self.ml,
                self.ml + self.pw,
                self.ml - 6.0,
                y + 4.0
            );
            d += 1;
        }
    }

    fn legend(&self, svg: &mut String, i: usize, colour: &str, n: usize, name: &str, dash: &str) {
        let ly = self.mt + 10.0 + i as f64 * 20.0;
        let lx = self.ml + self.pw + 16.0;
        let _ = writeln!(
            svg,
            r#"<line x1="{lx}" y1="{ly}" x2="{:.1}" y2="{ly}" stroke="{colour}" stroke-width="2"{dash}/>{}<text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 24.0,
            marker(n, lx + 12.0, ly, colour),
            lx + 30.0,
            ly + 4.0,
            xml_escape(name)
        );
    }
}

fn decades(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v.max(0.001)), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let (y0, mut y1) = (lo.log10().floor(), hi.log10().ceil());
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    (y0, y1)
}

/// Tick latency (p50 solid, p99 dashed) against the sensor frame size, one line per
/// transport and wait strategy; the sizes are evenly spaced categories (0 has no logarithm).
pub fn svg_tick_vs_sensor(results: &[GameResult]) -> String {
    let f = Frame::new();
    let mut svg = f.open("Tick latency against sensor frame size (p50 solid, p99 dashed)");
    let mut sizes: Vec<u64> = results.iter().map(|r| r.sensor_bytes).collect();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.is_empty() {
        svg.push_str("</svg>\n");
        return svg;
    }
    let px = |b: u64| {
        let i = sizes.iter().position(|&s| s == b).unwrap_or(0) as f64;
        f.ml + (i + 0.5) / sizes.len() as f64 * f.pw
    };
    let (y0, y1) = decades(results.iter().flat_map(|r| {
        let t = r.hop("tick");
        [t.p50_ns as f64 / 1e3, t.p99_ns as f64 / 1e3]
    }));
    let py = |ns: u64| f.mt + f.ph - ((ns.max(1) as f64 / 1e3).log10() - y0) / (y1 - y0) * f.ph;
    f.y_log(&mut svg, y0, y1);
    for &s in &sizes {
        let x = px(s);
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            f.mt,
            f.mt + f.ph,
            f.mt + f.ph + 18.0,
            bytes_label(s as usize)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">sensor frame per agent per tick</text>"#,
        f.ml + f.pw / 2.0,
        f.h - 14.0
    );
    let mut series: Vec<((GameTransport, String), Vec<&GameResult>)> = Vec::new();
    for r in results {
        // One line per transport, wait strategy and set of user's programs.
        let key = (r.transport, format!("{} {}", r.case_transport(), r.wait));
        match series.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r),
            None => series.push((key, vec![r])),
        }
    }
    let mut per_transport: BTreeMap<GameTransport, usize> = BTreeMap::new();
    for (i, ((transport, name), mut rows)) in series.into_iter().enumerate() {
        rows.sort_by_key(|r| r.sensor_bytes);
        let n = *per_transport
            .entry(transport)
            .and_modify(|n| *n += 1)
            .or_insert(0);
        let colour = transport.palette().shade(n);
        for (dash, p99) in [("", false), (r#" stroke-dasharray="6 4""#, true)] {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .map(|r| {
                    let t = r.hop("tick");
                    (
                        px(r.sensor_bytes),
                        py(if p99 { t.p99_ns } else { t.p50_ns }),
                    )
                })
                .collect();
            let _ = writeln!(svg, "{}", polyline(&points, colour, dash));
            if !p99 {
                for &(x, y) in &points {
                    let _ = writeln!(svg, "{}", marker(n, x, y, colour));
                }
            }
        }
        f.legend(&mut svg, i, colour, n, &name, "");
    }
    svg.push_str("</svg>\n");
    svg
}

/// The cumulative distribution of the tick latency (log-scale x), one line per case of
/// `results` (draw one plot per sensor frame size to keep it legible).
pub fn svg_tick_cdf(results: &[GameResult], title: &str) -> String {
    let f = Frame::new();
    let mut svg = f.open(title);
    let (x0, x1) = decades(
        results
            .iter()
            .flat_map(|r| r.tick_cdf.iter().map(|&(ns, _)| ns as f64 / 1e3)),
    );
    let px = |ns: u64| f.ml + ((ns.max(1) as f64 / 1e3).log10() - x0) / (x1 - x0) * f.pw;
    let py = |q: f64| f.mt + f.ph - q * f.ph;
    let mut d = x0 as i32;
    while d <= x1 as i32 {
        let v = 10f64.powi(d);
        let x = px((v * 1e3) as u64);
        let label = decade_label(v);
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{label}</text>"##,
            f.mt,
            f.mt + f.ph,
            f.mt + f.ph + 18.0
        );
        d += 1;
    }
    for q in [0.0, 0.25, 0.5, 0.75, 0.9, 1.0] {
        let y = py(q);
        let _ = writeln!(
            svg,
            r##"<line x1="{}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" text-anchor="end">{q}</text>"##,
            f.ml,
            f.ml + f.pw,
            f.ml - 6.0,
            y + 4.0
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">tick latency (log scale)</text>
<text x="18" y="{:.1}" text-anchor="middle" transform="rotate(-90 18 {:.1})">fraction of ticks at or below</text>"#,
        f.ml + f.pw / 2.0,
        f.h - 14.0,
        f.mt + f.ph / 2.0,
        f.mt + f.ph / 2.0
    );
    let mut per_transport: BTreeMap<GameTransport, usize> = BTreeMap::new();
    for (i, r) in results.iter().enumerate() {
        let n = *per_transport
            .entry(r.transport)
            .and_modify(|n| *n += 1)
            .or_insert(0);
        let colour = r.transport.palette().shade(n);
        let dash = if n % 2 == 1 {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let points: Vec<(f64, f64)> = r.tick_cdf.iter().map(|&(ns, q)| (px(ns), py(q))).collect();
        let _ = writeln!(svg, "{}", polyline(&points, colour, dash));
        f.legend(&mut svg, i, colour, n, &r.label(), dash);
    }
    svg.push_str("</svg>\n");
    svg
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
