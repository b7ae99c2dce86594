//! `pegsim-world`: the world as its own process. Owns ground truth, publishes each agent's
//! observation over iceoryx2 (or, with `--transport uds`, Unix sockets), steps the game in
//! lockstep, records it, and prints the game's summary as one JSON object on stdout when the
//! game ends, with the per-hop latencies of its ticks (`latency`).

use pegsim_geometry::LoadScenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_process::{init_tracing, RunArgs};
use pegsim_transport::{ear, open_node, with_ear, TransportKind};
use pegsim_world::ipc::IpcWorldPorts;
use pegsim_world::latency::LatencyReport;
use pegsim_world::lockstep::{LinkError, Lockstep, MissedDeadline, Pacing, Settings, WorldPorts};
use pegsim_world::recording::{Header, Recorder, FORMAT_VERSION};
use pegsim_world::service::{self, FrameSink, LoopError};
use pegsim_world::summary::{
    json_line, played_without, ForeignSamples, PlayedWithout, StartupRefusal, TickWall,
    WorldReport, EXIT_REFUSED,
};
use pegsim_world::uds::UdsWorldPorts;
use pegsim_world::zenoh::ZenohWorldPorts;
use pegsim_world::{limits, GameSummary, World};

#[derive(Parser, Debug)]
#[command(
    name = "pegsim-world",
    version,
    about = "The pegsim world: physics, sensing, referee, recording"
)]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// `paper` (built in) or a scenario TOML file.
    #[arg(long, default_value = "paper")]
    scenario: String,
    /// Game seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Override the scenario's sweep: default or paper.
    #[arg(long)]
    sweep: Option<String>,
    /// Write the recording to this file (refused if it exists).
    #[arg(long)]
    record: Option<PathBuf>,
    /// How long to wait for a tick's commands and team state, ms.
    #[arg(long, default_value_t = 5000)]
    deadline_ms: u64,
    /// How long to wait for every process to say hello, ms.
    #[arg(long, default_value_t = 30_000)]
    startup_ms: u64,
    /// Pace ticks to the wall clock.
    #[arg(long)]
    realtime: bool,
    /// Restarted world: continue the game from the recording (--record) if it exists.
    #[arg(long)]
    resume: bool,
    /// With --realtime: game seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
}

/// What a played game leaves for the report: tick wall times, missed deadlines, latencies and
/// the samples ignored for their writer.
struct Played {
    micros: Vec<u64>,
    missed: Vec<MissedDeadline>,
    played_without: PlayedWithout,
    latency: LatencyReport,
    foreign_samples: ForeignSamples,
}

fn run(args: Args) -> Result<(), (ExitCode, String)> {
    let usage = |m: String| (ExitCode::from(2), m);
    let fail = |m: String| (ExitCode::FAILURE, m);
    let mut scenario = Scenario::resolve(&args.scenario).map_err(|e| usage(e.to_string()))?;
    match args.sweep.as_deref() {
        None => {}
        Some("default") => scenario.sweep = SweepKind::Default,
        Some("paper") => scenario.sweep = SweepKind::Paper,
        Some(other) => {
            return Err(usage(format!(
                "--sweep must be default or paper, got {other:?}"
            )))
        }
    }
    scenario.source.pursuers.sweep = scenario.sweep;
    if args.resume && args.run.transport == TransportKind::Uds {
        return Err(usage(
            "--resume needs --transport iceoryx2: the uds transport has no fault tolerance".into(),
        ));
    }
    // The role first, before anything else is touched (a recording, a socket): a second world
    // for a live run is refused here, naming the live one.
    let node = open_node(&args.run.run_id, "world").map_err(|e| match e {
        pegsim_transport::TransportError::Duplicate { .. }
        | pegsim_transport::TransportError::Domain { .. } => usage(e.to_string()),
        e => fail(e.to_string()),
    })?;
    let speed = limits::check_speed(args.speed).map_err(usage)?;
    let deadline = limits::check_deadline_ms(args.deadline_ms).map_err(usage)?;
    let startup = limits::check_ms("--startup-ms", args.startup_ms, 1, limits::MAX_STARTUP_MS)
        .map_err(usage)?;
    let header = Header {
        format_version: FORMAT_VERSION,
        scenario_toml: scenario.to_toml(),
        seed: args.seed,
        build: format!("pegsim-world {}", env!("CARGO_PKG_VERSION")),
    };
    // A restarted world (--resume) continues its recording; a new one never overwrites.
    let mut resumed_frames = None;
    let mut recorder = match &args.record {
        Some(path) if args.resume && path.exists() => {
            let (recording, recorder) = Recorder::resume(path).map_err(|e| fail(e.to_string()))?;
            if recording.header.scenario_toml != header.scenario_toml
                || recording.header.seed != args.seed
            {
                return Err(usage(format!(
                    "{} records another game (scenario or seed differ); refusing to resume it",
                    path.display()
                )));
            }
            resumed_frames = Some(recording.frames);
            Some(recorder)
        }
        Some(path) => Some(Recorder::create(path, &header).map_err(|e| usage(e.to_string()))?),
        None => None,
    };
    let pacing = args.realtime.then_some(Pacing {
        dt: scenario.params.dt,
        speed,
    });
    let resuming = resumed_frames.is_some();
    let mut world = match resumed_frames {
        Some(frames) => {
            let world =
                World::resume(scenario, args.seed, &frames).map_err(|e| fail(e.to_string()))?;
            tracing::info!(tick = world.tick(), "resumed from the recording");
            world
        }
        None => World::new(scenario, args.seed).map_err(|e| usage(e.to_string()))?,
    };

    let sink: &mut dyn FrameSink = match recorder.as_mut() {
        Some(r) => r,
        None => &mut (),
    };
    let settings = Settings {
        deadline,
        pacing,
        policy: args.run.policy,
        sensor_bytes: args.run.sensor_bytes,
    };
    let outcome: Result<Played, LoopError<LinkError>> = match args.run.transport {
        TransportKind::Uds => (|| {
            let ports = UdsWorldPorts::open(
                &node,
                &args.run.run_id,
                args.run.wait,
                startup,
                args.run.sensor_bytes,
            )
            .map_err(LoopError::Link)?;
            // The game-over observations tell the agents; closing the sockets (dropping the
            // link) tells the coordinator.
            play(Lockstep::new(ports, settings), &mut world, sink, None)
        })(),
        TransportKind::Zenoh => (|| {
            let ports = ZenohWorldPorts::open(
                &node,
                &args.run.run_id,
                &args.run.zenoh,
                args.run.sensor_bytes,
            )
            .map_err(LoopError::Link)?;
            // As over iceoryx2: a resumed world's agents are waiting; one that is not says
            // hello and is handed its observation again.
            let hellos = (!resuming).then_some(startup);
            play(Lockstep::new(ports, settings), &mut world, sink, hellos)
        })(),
        TransportKind::Iceoryx2 => {
            let wake = ear(&node, &args.run.run_id, "world", args.run.wake)
                .map_err(|e| fail(e.to_string()))?;
            with_ear(&wake, args.run.wait, |waiter| {
                let ports = IpcWorldPorts::open(
                    &node,
                    &args.run.run_id,
                    waiter,
                    args.run.sensor_bytes,
                    args.run.wake,
                )
                .map_err(|e| LoopError::Link(e.into()))?;
                // A resumed world's agents are (mostly) still there and waiting; one that is
                // not says hello and is handed its observation again (see Lockstep::collect).
                let hellos = (!resuming).then_some(startup);
                play(Lockstep::new(ports, settings), &mut world, sink, hellos)
            })
            .map_err(|e| fail(e.to_string()))?
        }
    };
    let played = outcome.map_err(|e| match e {
        // Refused at start-up: say who and why on stdout too, for the launcher's report.
        LoopError::Link(LinkError::Refused { role, reason }) => {
            let refusal = StartupRefusal {
                refused_role: role,
                reason,
            };
            if let Ok(line) = json_line(&refusal) {
                println!("{line}");
            }
            (
                ExitCode::from(EXIT_REFUSED),
                format!(
                    "{} refused before the game: {}",
                    refusal.refused_role, refusal.reason
                ),
            )
        }
        e => fail(e.to_string()),
    })?;
    if let Some(r) = recorder {
        r.into_inner().map_err(|e| fail(e.to_string()))?;
    }
    let report = WorldReport {
        game: GameSummary::from_world(&world, &args.run.transport.to_string()),
        tick_wall_us: TickWall::of(played.micros),
        missed_deadline_ticks: played.missed.len(),
        missed_deadlines: played.missed,
        played_without: played.played_without,
        wait: args.run.wait.to_string(),
        wake: match args.run.transport {
            TransportKind::Iceoryx2 => args.run.wake.to_string(),
            _ => String::new(),
        },
        advanced_by_poll: played.latency.advanced_by_poll,
        latency: played.latency,
        foreign_samples: played.foreign_samples,
    };
    println!("{}", json_line(&report).map_err(|e| fail(e.to_string()))?);
    Ok(())
}

/// Play the game over `link`: wait for every hello first (within `hellos`, for transports
/// whose hellos are messages), then tell the run's processes that it ended — also when the
/// world stops on a signal mid-game (the last observations flagged), so every process ends.
fn play<P: WorldPorts>(
    mut link: Lockstep<P>,
    world: &mut World,
    sink: &mut dyn FrameSink,
    hellos: Option<Duration>,
) -> Result<Played, LoopError<LinkError>> {
    if let Some(timeout) = hellos {
        link.await_hellos(timeout).map_err(LoopError::Link)?;
    }
    let played = service::run(world, &mut link, sink);
    if link.ports().tolerates_faults() {
        let stopped = matches!(&played, Err(LoopError::Link(LinkError::Terminated)));
        let last = stopped.then(|| service::observations(world));
        if let Err(e) = link.announce_end(last) {
            tracing::warn!(error = %e, "could not tell the run's processes that it ended");
        }
    }
    played?;
    Ok(Played {
        micros: std::mem::take(&mut link.tick_micros),
        missed: std::mem::take(&mut link.missed),
        played_without: played_without(&link.played_without()),
        latency: link.hops.report(),
        foreign_samples: link.foreign_samples(),
    })
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing();
    if let Err(code) = args.run.check("pegsim-world") {
        return code;
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            eprintln!("pegsim-world: {message}");
            code
        }
    }
}
