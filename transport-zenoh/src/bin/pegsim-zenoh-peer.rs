//! pegsim-zenoh-peer: a small process that plays one side of a pegsim exchange over Zenoh, for
//! the crate's tests (real processes over real TCP, on loopback or across network namespaces).
//!
//! - `world`: waits for the agent's hello, then plays `--ticks` lockstep ticks (observation k
//!   out, command k back), echoing the agent's memory block like pegsim's world, then game
//!   over until the agent's liveliness token goes (`--for-ms`: ticks on until that long has
//!   passed); prints `playing` once the first tick is answered, then one summary line
//!   (`ticks=… counter=… rtt_p50_us=… rtt_p99_us=… rtt_max_us=…`), and exits 0 when every
//!   command answered its tick.
//! - `agent`: says hello until its first observation, answers each with a command, exits at
//!   game over; `--corrupt version|size` instead sends commands the receiver must refuse,
//!   each followed by a good hello.
//! - `watch`: watches the run's liveliness tokens, prints `appeared ROLE` when `--role`'s token
//!   appears and exits 0 printing `gone ROLE` when it disappears (a watcher inside a network
//!   namespace, where the test process itself cannot be).
//! - `alive`: holds the liveliness token of `--role`, prints `alive`, and waits for stdin to
//!   close (the test's handle) or a signal.
//! - `eavesdrop`: subscribes to `--keys` of the run (under `pegsim/<run-id>/`, e.g. `truth`,
//!   `obs/evader`) and to `over`, as a process on an agent's host that asks for more than its
//!   own could; counts what comes until the world's `over` (or the idle time), and prints
//!   `KEY=N` for each key (the test of the world host's access control).

use std::io::Read;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand, ValueEnum};
use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::{AgentId, Observation, WheelCommand, HELLO_TICK, PROTOCOL_VERSION};
use pegsim_zenoh::{
    keys, AliveToken, AliveWatcher, Message, Presence, Publisher, Subscriber, ZenohArgs, ZenohError,
};

#[derive(Parser)]
#[command(about = "A test peer of pegsim's Zenoh transport")]
struct Cli {
    #[command(subcommand)]
    role: Role,
}

#[derive(clap::Args)]
struct Common {
    /// Run id: every key expression starts with pegsim/<run-id>/.
    #[arg(long)]
    run_id: String,
    /// Give up when nothing comes for this long, ms.
    #[arg(long, default_value_t = 20_000)]
    idle_ms: u64,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

#[derive(Subcommand)]
enum Role {
    /// Play the world's side for one agent.
    World {
        #[command(flatten)]
        common: Common,
        /// The agent (robot index: 0 evader, 1-3 pursuers).
        #[arg(long, default_value_t = 1)]
        agent: usize,
        /// Ticks to play.
        #[arg(long, default_value_t = 100)]
        ticks: u64,
        /// Play on past `--ticks` until this long has passed since the first tick, ms (a
        /// stream of ticks that spans a fault the test makes meanwhile).
        #[arg(long, default_value_t = 0)]
        for_ms: u64,
    },
    /// Play an agent.
    Agent {
        #[command(flatten)]
        common: Common,
        /// The agent (robot index: 0 evader, 1-3 pursuers).
        #[arg(long, default_value_t = 1)]
        agent: usize,
        /// Send commands a receiver must refuse.
        #[arg(long, value_enum)]
        corrupt: Option<Corrupt>,
    },
    /// Report a role's token appearing, then disappearing.
    Watch {
        #[command(flatten)]
        common: Common,
        /// The role to watch.
        #[arg(long)]
        role: ProcessRole,
    },
    /// Count what comes on some keys of a run, until its end.
    Eavesdrop {
        #[command(flatten)]
        common: Common,
        /// Keys under pegsim/<run-id>/, comma-separated (`truth,obs/evader`).
        #[arg(long, value_delimiter = ',', required = true)]
        keys: Vec<String>,
    },
    /// Hold a liveliness token.
    Alive {
        #[command(flatten)]
        common: Common,
        /// The role whose token to declare (world, coordinator, pursuer1..3, evader).
        #[arg(long)]
        role: ProcessRole,
    },
}

#[derive(ValueEnum, Clone, Copy)]
enum Corrupt {
    /// Protocol version + 1.
    Version,
    /// 8 bytes short.
    Size,
}

/// The wheel speed the agent answers observation `tick` with, so the world can check that
/// each command answers the observation it was sent.
fn left_for(tick: u64) -> f64 {
    tick as f64 * 0.5
}

fn agent_id(index: usize) -> Result<AgentId, String> {
    AgentId::from_index(index).ok_or_else(|| format!("--agent {index}: robot indices are 0-3"))
}

fn counter(memory: &[u8]) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&memory[..8]);
    u64::from_le_bytes(b)
}

fn world(c: &Common, agent: AgentId, ticks: u64, for_ms: u64) -> Result<String, String> {
    let session = c.zenoh.open().map_err(|e| e.to_string())?;
    let _alive = AliveToken::declare(&session, &c.run_id, ProcessRole::World).map_err(s)?;
    let peers = AliveWatcher::watch(&session, &c.run_id).map_err(s)?;
    let obs_pub = Publisher::declare(&session, &keys::observation(&c.run_id, agent).map_err(s)?)
        .map_err(s)?;
    let cmds =
        Subscriber::declare(&session, &keys::command(&c.run_id, agent).map_err(s)?).map_err(s)?;
    let idle = Duration::from_millis(c.idle_ms);
    let mut obs = Observation {
        agent: agent.index() as u8,
        ..Observation::default()
    };
    let mut rtts = Vec::with_capacity(ticks as usize);
    let play_for = Duration::from_millis(for_ms);
    let mut started = None;
    let mut tick = 0;
    loop {
        obs.tick = tick;
        obs.time = tick as f64 * 0.01;
        let over = tick >= ticks && started.is_some_and(|t: Instant| t.elapsed() >= play_for);
        obs.game_over = u8::from(over);
        if over {
            break;
        }
        let sent = Instant::now();
        obs_pub.put(&obs).map_err(s)?;
        let until = Instant::now() + idle;
        let cmd = loop {
            let Some(cmd) = cmds.recv_deadline(until).map_err(s)? else {
                return Err(format!("no command of tick {tick} within {idle:?}"));
            };
            if cmd.tick == HELLO_TICK {
                // The agent is (re)starting: it may have missed the observation in flight.
                obs_pub.put(&obs).map_err(s)?;
                continue;
            }
            if cmd.tick == tick {
                break cmd;
            }
            return Err(format!("command of tick {} in tick {tick}", cmd.tick));
        };
        rtts.push(sent.elapsed());
        if cmd.left != left_for(tick) || usize::from(cmd.agent) != agent.index() {
            return Err(format!("tick {tick}: command {cmd:?} does not answer it"));
        }
        obs.memory = cmd.memory;
        if started.is_none() {
            started = Some(sent);
            // For a test that makes a fault while the exchange runs.
            println!("playing");
        }
        tick += 1;
    }
    // Game over, repeated until the agent's liveliness token goes: the agent has read it
    // and ended (a message still queued when this process exits could be lost).
    let until = Instant::now() + idle;
    loop {
        obs_pub.put(&obs).map_err(s)?;
        let soon = (Instant::now() + Duration::from_millis(100)).min(until);
        let role = ProcessRole::Agent(agent);
        if peers
            .wait_for(role, Presence::Disappeared, soon)
            .map_err(s)?
        {
            break;
        }
        if Instant::now() >= until {
            return Err(format!("{role} did not end within {idle:?} of game over"));
        }
    }
    rtts.sort();
    let pct = |p: usize| {
        rtts.get(rtts.len() * p / 100)
            .map_or(0, Duration::as_micros)
    };
    Ok(format!(
        "ticks={tick} counter={} rtt_p50_us={} rtt_p99_us={} rtt_max_us={}",
        counter(&obs.memory),
        pct(50),
        pct(99),
        rtts.last().map_or(0, Duration::as_micros)
    ))
}

fn s(e: ZenohError) -> String {
    e.to_string()
}

fn agent(c: &Common, agent: AgentId, corrupt: Option<Corrupt>) -> Result<String, String> {
    let session = c.zenoh.open().map_err(s)?;
    let role = ProcessRole::Agent(agent);
    let _alive = AliveToken::declare(&session, &c.run_id, role).map_err(s)?;
    let observations =
        Subscriber::declare(&session, &keys::observation(&c.run_id, agent).map_err(s)?)
            .map_err(s)?;
    let cmd_pub =
        Publisher::declare(&session, &keys::command(&c.run_id, agent).map_err(s)?).map_err(s)?;
    let hello = WheelCommand {
        agent: agent.index() as u8,
        tick: HELLO_TICK,
        ..WheelCommand::default()
    };
    let idle_until = Instant::now() + Duration::from_millis(c.idle_ms);
    if let Some(corrupt) = corrupt {
        // Until the test has seen enough and kills it: a bad command, then a good hello.
        while Instant::now() < idle_until {
            let mut bytes = WheelCommand { tick: 0, ..hello }.to_wire();
            match corrupt {
                Corrupt::Version => {
                    bytes[..4].copy_from_slice(&(PROTOCOL_VERSION + 1).to_le_bytes())
                }
                Corrupt::Size => bytes.truncate(bytes.len() - 8),
            }
            cmd_pub.put_bytes(bytes).map_err(s)?;
            cmd_pub.put(&hello).map_err(s)?;
            if observations
                .recv_deadline(Instant::now() + Duration::from_millis(50))
                .map_err(s)?
                .is_some_and(|o| o.game_over == 1)
            {
                break;
            }
        }
        return Ok("corrupt sender done".into());
    }
    // Hello every 50 ms until the first observation.
    let first = loop {
        cmd_pub.put(&hello).map_err(s)?;
        let until = Instant::now() + Duration::from_millis(50);
        if let Some(obs) = observations.recv_deadline(until).map_err(s)? {
            break obs;
        }
        if Instant::now() >= idle_until {
            return Err("no observation: is the world up?".into());
        }
    };
    let mut obs = first;
    let mut answered = 0u64;
    loop {
        if obs.game_over == 1 {
            return Ok(format!("game over after {answered} commands"));
        }
        let mut memory = obs.memory;
        memory[..8].copy_from_slice(&(counter(&obs.memory) + 1).to_le_bytes());
        cmd_pub
            .put(&WheelCommand {
                tick: obs.tick,
                left: left_for(obs.tick),
                memory,
                ..hello
            })
            .map_err(s)?;
        answered += 1;
        let until = Instant::now() + Duration::from_millis(c.idle_ms);
        obs = loop {
            let Some(next) = observations.recv_deadline(until).map_err(s)? else {
                return Err(format!("no observation after tick {}", obs.tick));
            };
            // The world re-sends the observation in flight when it sees a hello.
            if next.tick > obs.tick {
                break next;
            }
        };
    }
}

fn watch(c: &Common, role: ProcessRole) -> Result<String, String> {
    let session = c.zenoh.open().map_err(s)?;
    let watcher = AliveWatcher::watch(&session, &c.run_id).map_err(s)?;
    let until = Instant::now() + Duration::from_millis(c.idle_ms);
    if !watcher
        .wait_for(role, Presence::Appeared, until)
        .map_err(s)?
    {
        return Err(format!("{role} never appeared"));
    }
    println!("appeared {role}");
    // Waits as long as it takes: the test decides what is too long.
    if !watcher
        .wait_for(
            role,
            Presence::Disappeared,
            Instant::now() + Duration::from_secs(3600),
        )
        .map_err(s)?
    {
        return Err(format!("{role} never went"));
    }
    Ok(format!("gone {role}"))
}

fn eavesdrop(c: &Common, names: &[String]) -> Result<String, String> {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;
    use zenoh::Wait;
    let session = c.zenoh.open().map_err(s)?;
    let over_key = keys::game_over(&c.run_id).map_err(s)?.key().to_string();
    let (over_tx, over_rx) = std::sync::mpsc::channel::<()>();
    let mut counts = Vec::new();
    let mut subscribers = Vec::new();
    for name in names.iter().chain(std::iter::once(&"over".to_string())) {
        let key = format!("{}/{name}", pegsim_interfaces::names::run_prefix(&c.run_id));
        let count = Arc::new(AtomicU64::new(0));
        let (n, over, is_over) = (count.clone(), over_tx.clone(), key == over_key);
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |_| {
                n.fetch_add(1, Ordering::Relaxed);
                if is_over {
                    let _ = over.send(());
                }
            })
            .wait()
            .map_err(|e| format!("subscribe to {key}: {e}"))?;
        subscribers.push(subscriber);
        counts.push((name.clone(), count));
    }
    println!("subscribed");
    // Then the world: once its token is here, the link to it is up and these subscriptions
    // went to it with the link's first declarations (a test starts the game only then, lest
    // the first ticks go out before this process is connected).
    let watcher = AliveWatcher::watch(&session, &c.run_id).map_err(s)?;
    let until = Instant::now() + Duration::from_millis(c.idle_ms);
    if !watcher
        .wait_for(ProcessRole::World, Presence::Appeared, until)
        .map_err(s)?
    {
        return Err("the world never appeared".to_string());
    }
    println!("world seen");
    if over_rx
        .recv_timeout(Duration::from_millis(c.idle_ms))
        .is_err()
    {
        return Err(format!("no {over_key} within {} ms", c.idle_ms));
    }
    drop(subscribers);
    Ok(counts
        .iter()
        .map(|(name, n)| format!("{name}={}", n.load(Ordering::Relaxed)))
        .collect::<Vec<_>>()
        .join(" "))
}

fn alive(c: &Common, role: ProcessRole) -> Result<String, String> {
    let session = c.zenoh.open().map_err(s)?;
    let token = AliveToken::declare(&session, &c.run_id, role).map_err(s)?;
    println!("alive {}", token.key());
    // Held until the test closes our stdin (or kills us).
    let mut sink = Vec::new();
    let _ = std::io::stdin().read_to_end(&mut sink);
    Ok("stdin closed".into())
}

fn main() -> ExitCode {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    let cli = Cli::parse();
    let result = match &cli.role {
        Role::World {
            common,
            agent: a,
            ticks,
            for_ms,
        } => agent_id(*a).and_then(|a| world(common, a, *ticks, *for_ms)),
        Role::Agent {
            common,
            agent: a,
            corrupt,
        } => agent_id(*a).and_then(|a| agent(common, a, *corrupt)),
        Role::Watch { common, role } => watch(common, *role),
        Role::Alive { common, role } => alive(common, *role),
        Role::Eavesdrop { common, keys } => eavesdrop(common, keys),
    };
    match result {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("pegsim-zenoh-peer: {e}");
            ExitCode::FAILURE
        }
    }
}
