//! `pegsim run`: one process per robot. Turns a [`RunConfig`] into the plan of the run's six
//! processes (the world, the coordinator, three pursuers and the evader, or the user's
//! commands in their roles), has the [`supervisor`](crate::supervisor) start and supervise
//! them over iceoryx2, and returns the world's summary with the launcher's additions.
//!
//! Children die with the launcher: each watches its parent and ends when it is gone; the
//! supervisor also kills whatever is left when it returns (including on error). When the game
//! ends every child exits by itself and the run's shared memory goes with their nodes.

use std::path::{Path, PathBuf};

use pegsim_interfaces::names::ProcessRole;
use pegsim_transport::TransportKind;

pub use crate::config::{Kill, Restart, RunConfig};
use crate::report::parse_world_report;
pub use crate::report::{Fault, ProcessInfo, RecordingCheck, RunReport};
pub use crate::supervisor::{Children, LaunchError, Recipe};
use crate::supervisor::{IceoryxWatch, Policy, RunWatch, Supervised};
use pegsim_coordinator::CoordinatorReport;

/// A fresh run id: `r<pid>-<ms since the epoch, base 36>`.
pub fn fresh_run_id() -> String {
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    let mut n = ms;
    let mut s = String::new();
    while n > 0 {
        let d = (n % 36) as u8;
        s.insert(
            0,
            if d < 10 {
                (b'0' + d) as char
            } else {
                (b'a' + d - 10) as char
            },
        );
        n /= 36;
    }
    format!("r{}-{s}", std::process::id())
}

/// Where the process binaries live: next to the running `pegsim`.
pub fn binary(name: &str) -> Result<PathBuf, LaunchError> {
    let dir = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    // Test binaries live one level down (target/<profile>/deps).
    for candidate in [dir.join(name), dir.join("..").join(name)] {
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    Err(LaunchError::Missing {
        name: name.to_string(),
        dir: dir.display().to_string(),
    })
}

fn program(role: ProcessRole) -> &'static str {
    match role {
        ProcessRole::World => "pegsim-world",
        ProcessRole::Coordinator => "pegsim-coordinator",
        ProcessRole::Agent(pegsim_interfaces::AgentId::Evader) => "pegsim-evader",
        ProcessRole::Agent(pegsim_interfaces::AgentId::Pursuer(_)) => "pegsim-pursuer",
    }
}

fn recipes(cfg: &RunConfig, record: Option<&Path>) -> Result<Vec<Recipe>, LaunchError> {
    ProcessRole::ALL
        .into_iter()
        .map(
            |role| match cfg.user_agents.iter().find(|a| a.role == role) {
                Some(user) => Ok(user_recipe(cfg, role, &user.command)),
                None => Ok(Recipe {
                    role,
                    program: binary(program(role))?,
                    args: cfg.child_args(role, record),
                    env: Vec::new(),
                    user_command: None,
                    // The world prints its report, pegsim's own coordinator the samples it
                    // ignored.
                    capture_stdout: matches!(role, ProcessRole::World | ProcessRole::Coordinator),
                }),
            },
        )
        .collect()
}

/// A role played by the user's command: `sh -c 'exec COMMAND "$@"'` with the role's usual
/// flags as its arguments (so a program may parse them, or ignore them and read the PEGSIM_*
/// variables instead; docs/protocol.md lists both).
fn user_recipe(cfg: &RunConfig, role: ProcessRole, command: &str) -> Recipe {
    let mut args = vec![
        "-c".to_string(),
        format!("exec {command} \"$@\""),
        format!("pegsim-agent-{role}"),
    ];
    args.extend(cfg.child_args(role, None));
    let env = vec![
        ("PEGSIM_RUN_ID".to_string(), cfg.run_id.clone()),
        ("PEGSIM_ROLE".to_string(), role.as_str().to_string()),
        ("PEGSIM_NODE_ROLE".to_string(), role.node_role()),
        (
            "PEGSIM_DEADLINE_MS".to_string(),
            cfg.deadline.as_millis().to_string(),
        ),
        (
            "PEGSIM_PROTOCOL_VERSION".to_string(),
            pegsim_interfaces::PROTOCOL_VERSION.to_string(),
        ),
    ];
    Recipe {
        role,
        program: PathBuf::from("/bin/sh"),
        args,
        env,
        user_command: Some(command.to_string()),
        // Nothing a user's program prints is read (the world is always pegsim's own).
        capture_stdout: false,
    }
}

/// Start the six processes of a run (no supervision; for tests that drive them directly).
pub fn spawn(cfg: &RunConfig) -> Result<Children, LaunchError> {
    let mut children = Children { procs: Vec::new() };
    for recipe in recipes(cfg, cfg.record.as_deref())? {
        let child = recipe.start(false)?;
        children.procs.push((recipe.role, child));
    }
    Ok(children)
}

/// Play one supervised game: start the six processes, restart what dies (`cfg.restart`),
/// carry out `cfg.kills`, and return the report of the world that finished the game.
/// SIGINT/SIGTERM at any moment stop every process of the run (see [`crate::signals`]).
pub fn supervise(cfg: &RunConfig) -> Result<RunReport, LaunchError> {
    let supervised = supervise_roles(cfg, &ProcessRole::ALL, &mut IceoryxWatch::new(&cfg.run_id))?;
    world_report(cfg, supervised)
}

/// Start and supervise the processes of `roles` only (all six for `pegsim run`, one host's for
/// `pegsim host`), followed through `watch`; as [`supervise`] otherwise.
pub fn supervise_roles(
    cfg: &RunConfig,
    roles: &[ProcessRole],
    watch: &mut impl RunWatch,
) -> Result<Supervised, LaunchError> {
    pegsim_transport::cleanup_abandoned_runs();
    pegsim_transport::cleanup_run_dead_nodes(&cfg.run_id);
    let restart = matches!(cfg.restart, Restart::Always { .. });
    // A restarted world resumes from its recording, so a run that may restart always records.
    let temp_record = (restart && cfg.record.is_none() && roles.contains(&ProcessRole::World))
        .then(|| std::env::temp_dir().join(format!("pegsim-{}.pgsm", cfg.run_id)));
    let remove_temp = || {
        if let Some(t) = &temp_record {
            let _ = std::fs::remove_file(t);
        }
    };
    remove_temp();
    let record = cfg.record.clone().or(temp_record.clone());
    let mut plan = recipes(cfg, record.as_deref())?;
    plan.retain(|r| roles.contains(&r.role));
    let policy = Policy {
        restart: cfg.restart,
        kills: cfg.kills.clone(),
        limit: cfg.limit,
        world_recording: record,
    };
    let supervised = crate::supervisor::supervise(&plan, &policy, watch);
    remove_temp();
    // Every process of the run is gone: nobody rings or waits on its doorbells any more.
    if cfg.transport == TransportKind::Iceoryx2 && roles.contains(&ProcessRole::World) {
        pegsim_transport::remove_run_bells(&cfg.run_id);
    }
    supervised
}

/// The run's report from a supervision that included the world: what it printed, with the
/// coordinator's count of foreign samples when it ran there too, the processes and faults.
pub fn world_report(cfg: &RunConfig, supervised: Supervised) -> Result<RunReport, LaunchError> {
    let printed = |role: ProcessRole| {
        supervised
            .stdout
            .iter()
            .find(|(r, _)| *r == role)
            .map_or("", |(_, text)| text.as_str())
    };
    let mut world =
        parse_world_report(printed(ProcessRole::World)).map_err(LaunchError::Summary)?;
    // The coordinator's count of foreign team messages and of its slow notifications (a
    // killed coordinator's are lost with it, a restarted one's count its last life; a user's
    // coordinator reports none).
    let coordinator = printed(ProcessRole::Coordinator);
    if let Ok(r) = serde_json::from_str::<CoordinatorReport>(coordinator.trim()) {
        world.foreign_samples.extend(r.foreign_samples);
        world
            .latency
            .slow_notifies_by
            .insert("coordinator".to_string(), r.slow_notifies);
    }
    Ok(RunReport {
        world,
        run_id: cfg.run_id.clone(),
        processes: supervised.processes,
        faults: supervised.faults,
    })
}

/// Play one supervised game; returns its report and the processes as first started.
pub fn run(cfg: &RunConfig) -> Result<(RunReport, Vec<ProcessInfo>), LaunchError> {
    supervise(cfg).map(|r| {
        let processes = r.processes.clone();
        (r, processes)
    })
}
