//! `pegsim bench detect`: how long the world takes to notice, through Zenoh liveliness, that a
//! remote process has vanished (issue 11's goal: median ≤ the tick deadline + 10 ms).
//!
//! Each trial starts a real agent process (`pegsim-evader --transport zenoh`, connected to
//! this process over loopback TCP), waits until its liveliness token
//! (`pegsim/<run>/alive/evader`) is seen, then makes it vanish and times how long until the
//! token's disappearance comes out of a [`Mailbox`] fed by [`watch_into`] — the same watcher and
//! wait the world's Zenoh ports use ([`pegsim_world::zenoh`]). Two ways to vanish:
//!
//! - `kill`: SIGKILL. The kernel closes the process's TCP connection, and Zenoh undeclares
//!   its token at once.
//! - `stop`: SIGSTOP (a hung process, or a host whose link is gone without a word): nothing is
//!   closed; the token goes only when Zenoh's lease runs out (`--lease-ms`, set on both sides
//!   through a `--zenoh-config` file).
//!
//! The clock starts just before the signal is sent. Across network namespaces (a link taken
//! down) see `scripts/zenoh-netem.sh` and `transport-zenoh/tests/netns.rs`.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::AgentId;
use pegsim_zenoh::{watch_into, Mailbox, Presence, PresenceChange, Step, ZenohArgs};
use serde::Serialize;

use crate::launcher;

/// How a process vanishes in a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Vanish {
    /// SIGKILL: its connections close with it.
    Kill,
    /// SIGSTOP: it hangs; only Zenoh's lease notices.
    Stop,
}

/// Options of `pegsim bench detect`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectArgs {
    /// Trials per way of vanishing (the median is judged).
    #[arg(long, default_value_t = 9)]
    pub trials: usize,
    /// Ways of vanishing: kill (SIGKILL), stop (SIGSTOP; lasts about a lease per trial).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "kill,stop")]
    pub how: Vec<Vanish>,
    /// Zenoh's lease (`transport/link/tx/lease`) on both sides, ms; keep-alives every lease/4.
    #[arg(long, default_value_t = 1000)]
    pub lease_ms: u64,
    /// The tick deadline the goal is judged against, ms (`pegsim run`'s default).
    #[arg(long, default_value_t = 5000)]
    pub deadline_ms: u64,
    /// Print the results as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Directory for detect.json.
    #[arg(long, default_value = "results/bench")]
    pub out: PathBuf,
}

/// The detection times of one way of vanishing.
#[derive(Debug, Clone, Serialize)]
pub struct Detection {
    /// How the process vanished.
    pub how: Vanish,
    /// Every trial, ms from the signal to the world's mailbox reporting the token gone.
    pub trials_ms: Vec<f64>,
    /// Their median, ms.
    pub median_ms: f64,
    /// Their maximum, ms.
    pub max_ms: f64,
    /// Zenoh's lease of both sides, ms.
    pub lease_ms: u64,
    /// The goal: median ≤ deadline + 10 ms.
    pub goal_ms: f64,
    /// Whether the median meets it.
    pub meets_goal: bool,
}

/// The process of a trial (and its run id), killed and reaped however the trial ends; the
/// iceoryx2 node it leaves behind (it never closes it: it is killed) is removed with it.
struct Agent {
    child: Child,
    run_id: String,
}

impl Drop for Agent {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        pegsim_transport::cleanup_run_dead_nodes(&self.run_id);
    }
}

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    }
}

/// A Zenoh configuration file with lease `lease_ms` (the only thing it sets).
fn lease_config(out: &std::path::Path, lease_ms: u64) -> anyhow::Result<PathBuf> {
    let path = out.join(format!("detect-lease-{lease_ms}ms.json5"));
    std::fs::write(
        &path,
        format!("{{ transport: {{ link: {{ tx: {{ lease: {lease_ms}, keep_alive: 4 }} }} }} }}\n"),
    )?;
    Ok(path)
}

/// One trial: the evader process appears, vanishes `how`, and the time until the world's
/// mailbox says so.
fn trial(how: Vanish, config: &std::path::Path, lease_ms: u64) -> anyhow::Result<Duration> {
    let run_id = format!("{}-detect", launcher::fresh_run_id());
    let port = std::net::TcpListener::bind(("127.0.0.1", 0))?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut zenoh = ZenohArgs::listening(&endpoint)?;
    zenoh.config = Some(config.to_path_buf());
    let session = zenoh.open()?;
    let mailbox: Mailbox<PresenceChange> = Mailbox::new(std::os::unix::process::parent_id());
    let _watch = watch_into(&session, &run_id, mailbox.sender(), |c| c)?;
    let child = Command::new(launcher::binary("pegsim-evader")?)
        .args([
            "--run-id",
            &run_id,
            "--transport",
            "zenoh",
            "--zenoh-connect",
            &endpoint,
            "--zenoh-config",
            &config.display().to_string(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let agent = Agent {
        child,
        run_id: run_id.clone(),
    };
    let evader = ProcessRole::Agent(AgentId::Evader);
    let wait_for = |presence: Presence, within: Duration| -> anyhow::Result<()> {
        let mut seen = false;
        let mut handle = |change: Option<PresenceChange>| match change {
            Some(c) if c.role == evader && c.presence == presence => {
                seen = true;
                Step::Wait
            }
            Some(_) => Step::Wait,
            None if seen => Step::Ready,
            None => Step::Wait,
        };
        mailbox.wait(Instant::now() + within, &mut handle, &|| false);
        anyhow::ensure!(
            seen,
            "the evader's token was not seen {presence:?} within {within:?}"
        );
        Ok(())
    };
    wait_for(Presence::Appeared, Duration::from_secs(30))?;
    let pid = Pid::from_raw(agent.child.id() as i32);
    let signal = match how {
        Vanish::Kill => Signal::SIGKILL,
        Vanish::Stop => Signal::SIGSTOP,
    };
    let start = Instant::now();
    kill(pid, signal)?;
    wait_for(
        Presence::Disappeared,
        Duration::from_millis(3 * lease_ms) + Duration::from_secs(5),
    )?;
    let took = start.elapsed();
    drop(agent);
    Ok(took)
}

/// Run `pegsim bench detect`.
pub fn run(args: &DetectArgs) -> anyhow::Result<Vec<Detection>> {
    anyhow::ensure!(args.trials > 0, "--trials must be at least 1");
    anyhow::ensure!(
        (100..=60_000).contains(&args.lease_ms),
        "--lease-ms must be 100 to 60000, got {}",
        args.lease_ms
    );
    std::fs::create_dir_all(&args.out)?;
    let config = lease_config(&args.out, args.lease_ms)?;
    let goal_ms = args.deadline_ms as f64 + 10.0;
    let mut results = Vec::new();
    for &how in &args.how {
        let mut trials_ms = Vec::new();
        for i in 0..args.trials {
            let took = trial(how, &config, args.lease_ms)?;
            let ms = took.as_secs_f64() * 1e3;
            eprintln!("[{how:?} {}/{}] {ms:.2} ms", i + 1, args.trials);
            trials_ms.push(ms);
        }
        let mut sorted = trials_ms.clone();
        sorted.sort_by(f64::total_cmp);
        let median_ms = median(&sorted);
        results.push(Detection {
            how,
            median_ms,
            max_ms: sorted[sorted.len() - 1],
            trials_ms,
            lease_ms: args.lease_ms,
            goal_ms,
            meets_goal: median_ms <= goal_ms,
        });
    }
    let json = serde_json::to_string_pretty(&results)?;
    std::fs::write(args.out.join("detect.json"), format!("{json}\n"))?;
    if args.json {
        println!("{json}");
    } else {
        println!("how   trials  median ms  max ms  lease ms  goal (≤ deadline + 10 ms)");
        for d in &results {
            println!(
                "{:<5} {:>6}  {:>9.2}  {:>6.2}  {:>8}  {} ({} ms)",
                format!("{:?}", d.how).to_lowercase(),
                d.trials_ms.len(),
                d.median_ms,
                d.max_ms,
                d.lease_ms,
                if d.meets_goal { "met" } else { "NOT MET" },
                d.goal_ms
            );
        }
        println!(
            "ms from the signal (SIGKILL / SIGSTOP of a pegsim-evader over Zenoh, loopback TCP) \
             to the world's liveliness watcher reporting its token gone"
        );
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn the_median_of_odd_and_even_counts() {
        assert_eq!(median(&[1.0, 2.0, 9.0]), 2.0);
        assert_eq!(median(&[1.0, 2.0, 4.0, 9.0]), 3.0);
    }
}
