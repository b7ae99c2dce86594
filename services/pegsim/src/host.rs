//! `pegsim host`: the supervisor of one host of a run across several hosts over Zenoh. It
//! starts, watches and restarts the processes of the roles it is given (`--roles
//! pursuer1,pursuer2`), with the same `--restart`/`--policy`/scenario/seed flags as `pegsim run`
//! and the same supervisor ([`crate::supervisor::supervise`]); what differs is the plan (this
//! host's roles only), the endpoints its processes get (the host's `--zenoh-*` flags, see
//! [`HostEndpoints`]) and how it follows the run ([`ZenohWatch`]: a host without the world
//! learns that the game is over from `pegsim/<run-id>/over` and ends its children).
//!
//! The world's host reports what `pegsim run` reports ([`RunReport`]); any other host reports
//! its processes and their faults ([`HostReport`]). SIGINT/SIGTERM end the host and its
//! children within a second, as for `pegsim run`.

use std::path::PathBuf;

use pegsim_interfaces::names::ProcessRole;
use pegsim_transport::TransportKind;
use pegsim_zenoh::ZenohArgs;
use serde::{Deserialize, Serialize};

use crate::config::{GameFlags, HostEndpoints, RunConfig, RunFlags, UsageError};
use crate::launcher::{supervise_roles, world_report, LaunchError};
use crate::report::{Fault, ProcessInfo, RunReport};
use crate::supervisor::ZenohWatch;

/// `pegsim host` flags as parsed.
#[derive(clap::Args, Debug, Clone)]
pub struct HostArgs {
    /// The run this host takes part in: the same id on every host of the run.
    #[arg(long)]
    pub run_id: String,
    /// The roles played on this host, comma-separated: world, coordinator, pursuer1,
    /// pursuer2, pursuer3, evader (each role on exactly one host of the run).
    #[arg(long, value_delimiter = ',', required = true)]
    pub roles: Vec<String>,
    /// Where this host's processes meet the others (at least one endpoint or a config file).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// The game's flags, as for `pegsim run` (every host of a run should give the same).
    #[command(flatten)]
    pub game: GameFlags,
    /// Print one JSON object instead of the human summary.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report to this file.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
}

/// What a host without the world reports: its processes and every death among them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostReport {
    /// The run.
    pub run_id: String,
    /// The roles this host played.
    pub roles: Vec<ProcessRole>,
    /// Its processes as first started.
    pub processes: Vec<ProcessInfo>,
    /// Every death of one of them during the game.
    pub faults: Vec<Fault>,
}

/// What a host's supervision ends with.
#[derive(Debug)]
pub enum HostOutcome {
    /// The world was here: the run's report, as `pegsim run` gives it.
    World(Box<RunReport>),
    /// The world was elsewhere.
    Host(HostReport),
}

/// A checked `pegsim host` command: the run's configuration and this host's roles.
#[derive(Debug, Clone)]
pub struct HostConfig {
    /// The run, as `pegsim run` would play it, with this host's endpoints.
    pub run: RunConfig,
    /// This host's roles, in the order given.
    pub roles: Vec<ProcessRole>,
}

/// The roles of `--roles`, each known and given once.
pub fn parse_roles(names: &[String]) -> Result<Vec<ProcessRole>, UsageError> {
    let mut roles: Vec<ProcessRole> = Vec::new();
    for name in names {
        let role: ProcessRole = name
            .trim()
            .parse()
            .map_err(|e| UsageError(format!("--roles: {e}")))?;
        if roles.contains(&role) {
            return Err(UsageError(format!("--roles: {role} is listed twice")));
        }
        roles.push(role);
    }
    if roles.is_empty() {
        return Err(UsageError("--roles: no role given".into()));
    }
    Ok(roles)
}

impl HostConfig {
    /// Check every flag; the first problem is the error.
    pub fn from_args(args: HostArgs) -> Result<HostConfig, UsageError> {
        let roles = parse_roles(&args.roles)?;
        let z = &args.zenoh;
        if z.listen.is_empty() && z.connect.is_empty() && z.config.is_none() {
            return Err(UsageError(
                "pegsim host needs to know where the run's other hosts are: give \
                 --zenoh-connect tcp/ADDR:PORT (a host that listens), --zenoh-listen \
                 tcp/ADDR:PORT (others connect here) or --zenoh-config FILE"
                    .into(),
            ));
        }
        if z.listen.iter().any(|e| e.port() == 0) {
            return Err(UsageError(
                "--zenoh-listen with port 0: this host's supervisor and other processes, and \
                 the other hosts, could not find the listener; give a fixed port"
                    .into(),
            ));
        }
        let world_here = roles.contains(&ProcessRole::World);
        if args.game.record.is_some() && !world_here {
            return Err(UsageError(
                "--record needs the world on this host (--roles world,...): the world records"
                    .into(),
            ));
        }
        let flags = RunFlags {
            game: args.game,
            run_id: Some(args.run_id),
            transport: TransportKind::Zenoh,
            sensor_bytes: 0,
            foxglove: None,
            realtime: false,
            speed: 1.0,
            agents: Vec::new(),
            wake: None,
        };
        let mut run = RunConfig::from_flags(flags)?;
        let listener = if world_here {
            ProcessRole::World
        } else {
            roles[0]
        };
        run.zenoh_host = Some(HostEndpoints {
            args: args.zenoh,
            listener,
        });
        Ok(HostConfig { run, roles })
    }

    /// Supervise this host's processes until the game is over (or a signal, or a failure).
    pub fn supervise(&self) -> Result<HostOutcome, LaunchError> {
        let world_here = self.roles.contains(&ProcessRole::World);
        // The supervisor's session joins the run like the host's processes, never listening
        // in the listener's place.
        let zenoh = self
            .run
            .zenoh_host
            .as_ref()
            .map(HostEndpoints::follower)
            .unwrap_or_default();
        let mut watch = ZenohWatch::new(&self.run.run_id, &zenoh, world_here, self.run.deadline);
        let supervised = supervise_roles(&self.run, &self.roles, &mut watch)?;
        if world_here {
            return Ok(HostOutcome::World(Box::new(world_report(
                &self.run, supervised,
            )?)));
        }
        Ok(HostOutcome::Host(HostReport {
            run_id: self.run.run_id.clone(),
            roles: self.roles.clone(),
            processes: supervised.processes,
            faults: supervised.faults,
        }))
    }
}

impl HostOutcome {
    /// The report as one JSON line.
    pub fn json(&self) -> Result<String, serde_json::Error> {
        match self {
            HostOutcome::World(r) => pegsim_world::summary::json_line(r.as_ref()),
            HostOutcome::Host(r) => pegsim_world::summary::json_line(r),
        }
    }

    /// The report for a person.
    pub fn human(&self) -> String {
        let (processes, faults, head) = match self {
            HostOutcome::World(r) => (&r.processes, &r.faults, r.world.game.human()),
            HostOutcome::Host(r) => (
                &r.processes,
                &r.faults,
                format!("run {}: this host's part of the game is over\n", r.run_id),
            ),
        };
        let list: Vec<String> = processes
            .iter()
            .map(|p| format!("{} (pid {})", p.role, p.pid))
            .collect();
        format!(
            "{head}  processes here: {}\n  deaths here: {}\n",
            list.join(", "),
            faults.len()
        )
    }
}

/// `pegsim host`: check the flags, supervise, print (and write) the report.
pub fn run(args: HostArgs) -> anyhow::Result<()> {
    let json = args.json;
    let report_file = args.report.clone();
    if let Some(path) = &report_file {
        if path.exists() {
            return Err(UsageError(format!(
                "--report {}: the file exists; a report is never overwritten",
                path.display()
            ))
            .into());
        }
    }
    let cfg = HostConfig::from_args(args)?;
    let outcome = cfg.supervise()?;
    let line = outcome.json()?;
    if let Some(path) = &report_file {
        std::fs::write(path, format!("{line}\n"))
            .map_err(|e| anyhow::anyhow!("cannot write the report to {}: {e}", path.display()))?;
    }
    if json {
        println!("{line}");
    } else {
        print!("{}", outcome.human());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Cli {
        #[command(flatten)]
        host: HostArgs,
    }

    fn config(args: &[&str]) -> Result<HostConfig, String> {
        let cli = Cli::try_parse_from(std::iter::once("pegsim-host").chain(args.iter().copied()))
            .map_err(|e| e.to_string())?;
        HostConfig::from_args(cli.host).map_err(|e| e.to_string())
    }

    #[test]
    fn bad_flags_are_clear_errors() {
        for (args, part) in [
            (
                &[
                    "--run-id",
                    "h",
                    "--roles",
                    "pursuer1,robot7",
                    "--zenoh-connect",
                    "tcp/10.77.0.1:7447",
                ][..],
                "unknown process role \"robot7\"",
            ),
            (
                &[
                    "--run-id",
                    "h",
                    "--roles",
                    "pursuer1,pursuer1",
                    "--zenoh-connect",
                    "tcp/10.77.0.1:7447",
                ],
                "pursuer1 is listed twice",
            ),
            (&["--run-id", "h", "--roles", "evader"], "--zenoh-connect"),
            (
                &[
                    "--run-id",
                    "h",
                    "--roles",
                    "world,coordinator",
                    "--zenoh-listen",
                    "tcp/0.0.0.0:0",
                ],
                "fixed port",
            ),
            (
                &[
                    "--run-id",
                    "h",
                    "--roles",
                    "evader",
                    "--zenoh-connect",
                    "tcp/x:1",
                    "--record",
                    "/tmp/nope.pgsm",
                ],
                "--record needs the world",
            ),
            (
                &[
                    "--run-id",
                    "a/b",
                    "--roles",
                    "evader",
                    "--zenoh-connect",
                    "tcp/x:1",
                ],
                "run id",
            ),
            (&["--run-id", "h", "--zenoh-connect", "tcp/x:1"], "--roles"),
        ] {
            let e = config(args).expect_err(&args.join(" "));
            assert!(e.contains(part), "{args:?}: {e}");
        }
    }

    #[test]
    fn the_listener_serves_the_hosts_other_processes() {
        let c = config(&[
            "--run-id",
            "h1",
            "--roles",
            "coordinator,world",
            "--zenoh-listen",
            "tcp/0.0.0.0:7447",
            "--zenoh-connect",
            "tcp/10.77.0.9:7447",
            "--policy",
            "stall",
            "--seed",
            "7",
        ])
        .expect("valid");
        assert_eq!(c.roles, [ProcessRole::Coordinator, ProcessRole::World]);
        let world = c.run.child_args(ProcessRole::World, None).join(" ");
        assert!(
            world.contains("--zenoh-listen tcp/0.0.0.0:7447")
                && world.contains("--zenoh-connect tcp/10.77.0.9:7447")
                && world.contains("--seed 7")
                && world.contains("--policy stall")
                && world.contains("--transport zenoh"),
            "{world}"
        );
        let coordinator = c.run.child_args(ProcessRole::Coordinator, None).join(" ");
        assert!(
            !coordinator.contains("--zenoh-listen")
                && coordinator.contains("--zenoh-connect tcp/10.77.0.9:7447")
                && coordinator.contains("--zenoh-connect tcp/127.0.0.1:7447"),
            "{coordinator}"
        );
        // Without the world, the first role listens.
        let c = config(&[
            "--run-id",
            "h2",
            "--roles",
            "pursuer2,pursuer1",
            "--zenoh-listen",
            "tcp/10.77.1.2:7450",
        ])
        .expect("valid");
        let p2 = c.run.child_args(
            ProcessRole::Agent(pegsim_interfaces::AgentId::Pursuer(2)),
            None,
        );
        assert!(
            p2.join(" ").contains("--zenoh-listen tcp/10.77.1.2:7450"),
            "{p2:?}"
        );
        let p1 = c.run.child_args(
            ProcessRole::Agent(pegsim_interfaces::AgentId::Pursuer(1)),
            None,
        );
        assert!(
            p1.join(" ").contains("--zenoh-connect tcp/10.77.1.2:7450"),
            "{p1:?}"
        );
    }
}
