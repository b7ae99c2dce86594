//! `pegsim bench game`: whole games over each transport on the same scenario and seeds, with
//! the per-hop latencies of every tick (issue 6).
//!
//! - `iceoryx2` and `uds`: a supervised `pegsim run` (six processes) per game, with
//!   `--transport`, `--wait` and `--sensor-bytes` passed to every process; the world's summary
//!   carries its [`pegsim_world::latency::LatencyReport`]. The CPU time of the children is also
//!   taken from getrusage (whole run, start-up included).
//! - `inproc`: the same game in this process through [`TimedInProcess`], the in-memory
//!   transport with the same stamps and sensor frames (nothing waits, so no wait strategy).
//!
//! Every case plays the same seeds; the trajectory hashes must agree across all of them, and
//! the report says whether they do. Results go to `--out`: `game.json`, `game-tick.svg` (tick
//! latency against sensor frame size) and `game-tick-cdf-<size>.svg` (CDF of the tick).

use pegsim_geometry::LoadScenario;
use std::path::PathBuf;

use pegsim_bench::game::{
    frame_cost_table, hashes_agree, hop_table, summary_table, svg_tick_cdf, svg_tick_vs_sensor,
    GameFile, GameResult, GameRun, GameTransport, MemoryBandwidth, WakeFloor,
};
use pegsim_coordinator::stamp_state;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{GroundTruth, Observation, WheelCommand, N_ROBOTS};
use pegsim_transport::agent::{stamp_command, FrameRead};
use pegsim_transport::clock::now_ns;
use pegsim_transport::{sensor, TransportKind, WaitStrategy, WakeKind};
use pegsim_world::latency::{HopRecorder, LatencyReport};
use pegsim_world::service::{self, WorldLink};
use pegsim_world::{GameSummary, World};

use crate::config::UserAgent;
use crate::inproc::InMemoryTransport;
use crate::launcher::{self, RunConfig};

/// Options of `pegsim bench game` (lists are comma-separated).
#[derive(Debug, Clone, clap::Args)]
pub struct GameArgs {
    /// Game seeds; every case plays all of them.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Transports: iceoryx2 (woken by pegsim's doorbell), iceoryx2-event (woken by iceoryx2's
    /// events), uds, inproc, zenoh (loopback TCP).
    #[arg(long, value_delimiter = ',', default_value = "iceoryx2,uds,inproc")]
    pub transport: Vec<GameTransport>,
    /// Sensor frame per agent per tick: bytes, or with K/KiB/M/MiB (multiples of 8).
    #[arg(long, value_delimiter = ',', value_parser = pegsim_bench::cli::parse_size, default_value = "0,64K,1M")]
    pub sensor_bytes: Vec<usize>,
    /// Wait strategies of the processes: block, spin-then-block, spin-then-block:<µs>.
    #[arg(long, value_delimiter = ',', default_value = "block,spin-then-block")]
    pub wait: Vec<WaitStrategy>,
    /// `paper` (built in) or a scenario TOML file.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Print the results as JSON on stdout instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Directory for game.json and the SVG plots.
    #[arg(long, default_value = "results/bench")]
    pub out: PathBuf,
    /// Print no progress on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Exchanges of the same-run floor measurement (a 64-byte one-way wake-up between two
    /// processes, wait block: a futex for iceoryx2's doorbell, iceoryx2's event, a Unix socket,
    /// TCP for zenoh) that the tick is stated against; 0 skips it.
    #[arg(long, default_value_t = 5000)]
    pub floor_samples: usize,
    /// Put your own program in the loop: ROLE=COMMAND as for `pegsim run --agent` (repeatable).
    /// Every iceoryx2-event case (or, without one, every iceoryx2 case) is then played twice,
    /// side by side: with pegsim's own processes and with yours (woken by iceoryx2's events, as
    /// your program is), so the table shows what your robot costs per tick.
    #[arg(long = "agent", value_name = "ROLE=COMMAND")]
    pub agents: Vec<String>,
}

/// The in-memory transport of `pegsim sim`, with the stamps and sensor frames of the process
/// transports: each agent's observation is stamped when the world hands it over, the agent
/// reads its frame and decides, and the coordinator relays, all in this thread; the hops
/// recorded are therefore the compute and the copying, with no transport at all.
pub struct TimedInProcess {
    bus: InMemoryTransport,
    sensor_bytes: u64,
    frames: Vec<Vec<u8>>,
    /// The per-hop latencies.
    pub hops: HopRecorder,
}

impl TimedInProcess {
    /// A link whose agents get `sensor_bytes`-byte frames.
    pub fn new(sensor_bytes: u64) -> TimedInProcess {
        TimedInProcess {
            bus: InMemoryTransport::default(),
            sensor_bytes,
            frames: vec![vec![0; sensor_bytes as usize]; N_ROBOTS],
            hops: HopRecorder::new(sensor_bytes),
        }
    }
}

impl WorldLink for TimedInProcess {
    type Error = std::convert::Infallible;

    fn publish(
        &mut self,
        observations: &[Observation; N_ROBOTS],
        truth: &GroundTruth,
    ) -> Result<(), Self::Error> {
        self.hops.tick_started(truth.tick);
        let mut stamped = *observations;
        for (i, obs) in stamped.iter_mut().enumerate() {
            if self.sensor_bytes > 0 && obs.game_over == 0 {
                sensor::fill(&mut self.frames[i], sensor::base(obs.tick, i as u8));
                obs.sensor_bytes = self.sensor_bytes;
            }
            obs.sent_ns = now_ns();
            self.hops.observation_sent(i, obs.sent_ns);
        }
        self.bus.publish(&stamped, truth)?;
        self.hops.published();
        Ok(())
    }

    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], Self::Error> {
        // The same decisions, in the same order, as InMemoryTransport::collect.
        for i in 0..N_ROBOTS {
            let obs = self.bus.observations[i];
            let received = now_ns();
            let frame = (obs.sensor_bytes > 0).then(|| FrameRead {
                tick: obs.tick,
                sum: sensor::checksum(&self.frames[i]),
                done_ns: now_ns(),
            });
            let mut cmd = if i == 0 {
                pegsim_evader::decide(&obs)
            } else {
                let (cmd, mut msg) = pegsim_pursuer::decide(&obs, &self.bus.team_down);
                msg.sent_ns = now_ns();
                self.bus.team_up[i - 1] = Some(msg);
                cmd
            };
            stamp_command(&mut cmd, received, frame);
            self.hops.command(i, &cmd, now_ns());
            self.bus.commands[i] = Some(cmd);
        }
        let gathered = now_ns();
        let state = stamp_state(
            self.bus.coordinator.relay(tick, &self.bus.team_up),
            gathered,
        );
        self.hops.team(&state, now_ns());
        self.bus.team_down = state;
        self.hops.collected();
        Ok(self.bus.commands)
    }
}

/// Play one in-process game with the stamps.
pub fn inproc_game(scenario: &Scenario, seed: u64, sensor_bytes: u64) -> anyhow::Result<GameRun> {
    let mut world = World::new(scenario.clone(), seed)?;
    let mut link = TimedInProcess::new(sensor_bytes);
    match service::run(&mut world, &mut link, &mut ()) {
        Ok(()) => {}
        Err(e) => anyhow::bail!("in-process game: {e}"),
    }
    let summary = GameSummary::from_world(&world, "in-process");
    Ok(GameRun {
        seed,
        trajectory_hash: summary.trajectory_hash,
        ticks: summary.ticks,
        latency: link.hops.report(),
        rusage_cpu_ns_per_tick: None,
        rusage_csw_per_tick: None,
        rusage_minflt_per_tick: None,
    })
}

/// getrusage of the waited-for children: CPU ns, context switches (voluntary + involuntary),
/// minor page faults.
fn children_usage() -> [u64; 3] {
    use nix::sys::resource::{getrusage, UsageWho};
    getrusage(UsageWho::RUSAGE_CHILDREN).map_or([0; 3], |u| {
        let ns = |t: nix::sys::time::TimeVal| {
            t.tv_sec() as u64 * 1_000_000_000 + t.tv_usec() as u64 * 1000
        };
        [
            ns(u.user_time()) + ns(u.system_time()),
            (u.voluntary_context_switches() + u.involuntary_context_switches()) as u64,
            u.minor_page_faults() as u64,
        ]
    })
}

/// One case of the benchmark: how the processes of its games are connected and who plays.
#[derive(Debug, Clone)]
struct Case {
    transport: GameTransport,
    /// The processes' wait strategy (none in process).
    wait: Option<WaitStrategy>,
    sensor_bytes: u64,
    /// Roles played by the user's programs (empty: pegsim's own processes only).
    user_agents: Vec<UserAgent>,
}

/// Play one game with one process per robot, the user's programs in their roles.
fn process_game(
    scenario: &str,
    seed: u64,
    case: &Case,
    wait: WaitStrategy,
    index: usize,
) -> anyhow::Result<GameRun> {
    let (transport, wake) = match case.transport {
        GameTransport::Iceoryx2Event => (TransportKind::Iceoryx2, WakeKind::Event),
        other => (
            other.to_string().parse().map_err(anyhow::Error::msg)?,
            WakeKind::Bell,
        ),
    };
    let cfg = RunConfig {
        wait,
        limit: std::time::Duration::from_secs(600),
        transport,
        // A user's program is woken by iceoryx2's events whatever the case says.
        wake: if case.user_agents.is_empty() {
            wake
        } else {
            WakeKind::Event
        },
        sensor_bytes: case.sensor_bytes,
        user_agents: case.user_agents.clone(),
        ..RunConfig::new(
            format!("{}-g{index}", launcher::fresh_run_id()),
            scenario,
            seed,
        )
    };
    let before = children_usage();
    let (summary, _) = launcher::run(&cfg)?;
    let after = children_usage();
    let [cpu, csw, minflt] = [0, 1, 2].map(|i| after[i].saturating_sub(before[i]));
    let latency: LatencyReport = summary.world.latency;
    let ticks = summary.world.game.ticks;
    Ok(GameRun {
        seed,
        trajectory_hash: summary.world.game.trajectory_hash,
        ticks,
        rusage_cpu_ns_per_tick: (ticks > 0).then(|| cpu as f64 / ticks as f64),
        rusage_csw_per_tick: (ticks > 0).then(|| csw as f64 / ticks as f64),
        rusage_minflt_per_tick: (ticks > 0).then(|| minflt as f64 / ticks as f64),
        latency,
    })
}

/// The memory bandwidth of writing and reading a frame, with the frames' own code, over a
/// 256 MiB buffer (far beyond any cache), best of five: the least a frame of N bytes costs.
fn memory_bandwidth(quiet: bool) -> MemoryBandwidth {
    const BYTES: usize = 256 << 20;
    let mut buf = vec![0u8; BYTES];
    // Touch every page first, so that the figure is bandwidth, not page faults.
    sensor::fill(&mut buf, 1);
    let best = |f: &mut dyn FnMut()| {
        (0..5)
            .map(|_| {
                let start = std::time::Instant::now();
                f();
                start.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let mut base = 0;
    let write_s = best(&mut || {
        base += 1;
        sensor::fill(std::hint::black_box(&mut buf), base);
    });
    let read_s = best(&mut || {
        std::hint::black_box(sensor::checksum(std::hint::black_box(&buf)));
    });
    let m = MemoryBandwidth {
        buffer_bytes: BYTES as u64,
        write_gb_s: BYTES as f64 / write_s / 1e9,
        read_gb_s: BYTES as f64 / read_s / 1e9,
    };
    if !quiet {
        eprintln!(
            "memory bandwidth (frame code, 256 MiB): write {:.1} GB/s, read {:.1} GB/s",
            m.write_gb_s, m.read_gb_s
        );
    }
    m
}

/// The one-way wake-up floor of each process transport the benchmark plays, measured now (so
/// that the tick can be stated in units of it, on the same machine in the same state).
fn wake_floor(args: &GameArgs) -> anyhow::Result<Vec<WakeFloor>> {
    let transports: Vec<(GameTransport, pegsim_bench::Transport)> = args
        .transport
        .iter()
        .filter_map(|t| match t {
            // The doorbell is a futex in shared memory: its floor is the plain futex's.
            GameTransport::Iceoryx2 => Some((*t, pegsim_bench::Transport::Futex)),
            GameTransport::Iceoryx2Event => Some((*t, pegsim_bench::Transport::Iceoryx2)),
            GameTransport::Uds => Some((*t, pegsim_bench::Transport::Uds)),
            // Zenoh's link here is one loopback TCP connection: its floor is a TCP write.
            GameTransport::Zenoh => Some((*t, pegsim_bench::Transport::Tcp)),
            GameTransport::Inproc => None,
        })
        .collect();
    if args.floor_samples == 0 || transports.is_empty() {
        return Ok(Vec::new());
    }
    let cfg = pegsim_bench::TransportBenchConfig {
        transports: transports.iter().map(|(_, b)| *b).collect(),
        payloads: vec![64],
        waits: vec![pegsim_bench::Wait::Block],
        modes: vec![pegsim_bench::Mode::OneWay],
        samples: args.floor_samples,
        warmup: (args.floor_samples / 10).max(10),
        ..pegsim_bench::TransportBenchConfig::default()
    };
    let rows = pegsim_bench::run(&cfg).map_err(|e| anyhow::anyhow!("the wake-up floor: {e}"))?;
    let floors: Vec<WakeFloor> = rows
        .iter()
        .filter_map(|row| {
            let (game, _) = transports.iter().find(|(_, b)| *b == row.transport)?;
            Some(WakeFloor {
                transport: *game,
                one_way_p50_ns: row.one_way.p50_ns,
                one_way_p99_ns: row.one_way.p99_ns,
                samples: row.samples,
            })
        })
        .collect();
    if !args.quiet {
        for f in &floors {
            eprintln!(
                "wake-up floor {}: one-way p50 {:.1} µs, p99 {:.1} µs ({} exchanges)",
                f.transport,
                f.one_way_p50_ns as f64 / 1e3,
                f.one_way_p99_ns as f64 / 1e3,
                f.samples
            );
        }
    }
    Ok(floors)
}

/// Run `pegsim bench game`.
pub fn run(args: &GameArgs) -> anyhow::Result<Vec<GameResult>> {
    let scenario = Scenario::resolve(&args.scenario).map_err(|e| anyhow::anyhow!("{e}"))?;
    for &b in &args.sensor_bytes {
        sensor::check_size(b as u64).map_err(|e| anyhow::anyhow!(e))?;
    }
    anyhow::ensure!(!args.seeds.is_empty(), "--seeds needs at least one seed");
    let user_agents = UserAgent::parse_all(&args.agents).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        user_agents.is_empty()
            || args
                .transport
                .iter()
                .any(|t| matches!(t, GameTransport::Iceoryx2 | GameTransport::Iceoryx2Event)),
        "--agent plays your program over iceoryx2 (docs/protocol.md): add iceoryx2-event (or \
         iceoryx2) to --transport"
    );
    let mut cases = Vec::new();
    for &transport in &args.transport {
        for &b in &args.sensor_bytes {
            let case = |wait, user_agents| Case {
                transport,
                wait,
                sensor_bytes: b as u64,
                user_agents,
            };
            if transport == GameTransport::Inproc {
                cases.push(case(None, Vec::new()));
                continue;
            }
            for &w in &args.wait {
                cases.push(case(Some(w), Vec::new()));
                // A user's program wakes through iceoryx2's events: its case is beside the
                // event case, or beside iceoryx2's when that is the only one asked for.
                let users_beside = transport == GameTransport::Iceoryx2Event
                    || (transport == GameTransport::Iceoryx2
                        && !args.transport.contains(&GameTransport::Iceoryx2Event));
                if users_beside && !user_agents.is_empty() {
                    cases.push(Case {
                        transport: GameTransport::Iceoryx2Event,
                        ..case(Some(w), user_agents.clone())
                    });
                }
            }
        }
    }
    let floors = wake_floor(args)?;
    let memory = (args.sensor_bytes.iter().any(|&b| b > 0)).then(|| memory_bandwidth(args.quiet));
    let total = cases.len() * args.seeds.len();
    let mut results = Vec::new();
    let mut done = 0;
    for case in cases {
        let mut games = Vec::new();
        for &seed in &args.seeds {
            let game = match case.wait {
                None => inproc_game(&scenario, seed, case.sensor_bytes)?,
                Some(w) => process_game(&args.scenario, seed, &case, w, done)?,
            };
            done += 1;
            if !args.quiet {
                let t = game.latency.hops.get("tick").cloned().unwrap_or_default();
                eprintln!(
                    "[{done}/{total}] {}{} {} {} seed {seed}: {} ticks, tick p50 {:.1} µs p99 {:.1} µs, hash {}",
                    case.transport,
                    case.user_agents.iter().map(|a| format!(" +{}", a.role)).collect::<String>(),
                    case.wait.map_or("-".to_string(), |w| w.to_string()),
                    case.sensor_bytes,
                    game.ticks,
                    t.p50_ns as f64 / 1e3,
                    t.p99_ns as f64 / 1e3,
                    game.trajectory_hash
                );
            }
            games.push(game);
        }
        let wait = case.wait.map_or("-".to_string(), |w| w.to_string());
        let specs = case
            .user_agents
            .iter()
            .map(|a| format!("{}={}", a.role, a.command))
            .collect();
        results.push(
            GameResult::merge(case.transport, wait, case.sensor_bytes, games)
                .with_user_agents(specs),
        );
    }
    let agree = hashes_agree(&results);
    let report = GameFile {
        machine: pegsim_bench::cli::Machine::this(),
        scenario: args.scenario.clone(),
        seeds: args.seeds.clone(),
        wake_floor: floors,
        memory,
        hashes_agree: agree.is_ok(),
        hash_disagreements: agree.clone().err().unwrap_or_default(),
        results,
    };
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(args.out.join("game.json"), format!("{json}\n"))?;
    let GameFile {
        results,
        wake_floor: floors,
        memory,
        ..
    } = report;
    std::fs::write(args.out.join("game-tick.svg"), svg_tick_vs_sensor(&results))?;
    let mut sizes: Vec<u64> = results.iter().map(|r| r.sensor_bytes).collect();
    sizes.sort_unstable();
    sizes.dedup();
    for s in sizes {
        let rows: Vec<GameResult> = results
            .iter()
            .filter(|r| r.sensor_bytes == s)
            .cloned()
            .collect();
        let label = pegsim_bench::game::size_tag(s);
        std::fs::write(
            args.out.join(format!("game-tick-cdf-{label}.svg")),
            svg_tick_cdf(
                &rows,
                &format!("CDF of the tick latency, sensor frame {label}"),
            ),
        )?;
    }
    if args.json {
        println!("{json}");
    } else {
        print!(
            "{}\n{}\n{}",
            summary_table(&results, &floors),
            hop_table(&results),
            frame_cost_table(&results, memory.as_ref())
        );
        match &agree {
            Ok(n) => println!(
                "trajectory hashes agree: every case played the same game for each of the {n} seeds"
            ),
            Err(bad) => println!("TRAJECTORY HASHES DIFFER:\n  {}", bad.join("\n  ")),
        }
    }
    if !args.quiet {
        eprintln!("wrote {}/game.json and SVG plots", args.out.display());
    }
    if let Err(bad) = agree {
        anyhow::bail!(
            "trajectory hashes differ across transports: {}",
            bad.join("; ")
        );
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The instrumented in-memory link plays the game of `pegsim sim`, frames or not, and
    /// every frame is read whole.
    #[test]
    fn timed_inproc_plays_the_same_game() {
        let scenario = Scenario::resolve("paper").expect("built-in scenario");
        let plain = crate::inproc::simulate(scenario.clone(), 2, &mut ()).expect("plays");
        for bytes in [0, 4096] {
            let g = inproc_game(&scenario, 2, bytes).expect("plays");
            assert_eq!(g.trajectory_hash, plain.trajectory_hash, "{bytes} bytes");
            assert_eq!(g.latency.sensor_mismatches, 0);
            assert_eq!(g.latency.hops["compute"].count, 4 * g.ticks);
            assert_eq!(g.latency.hops.contains_key("sensor_read"), bytes > 0);
        }
    }
}
