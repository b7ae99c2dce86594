//! The one-way wake-up of two iceoryx2 0.10 event flavours, side by side: the `ipc` service's
//! (`UnixDatagramShmCountingBitSet`: an event bit in shared memory and a Unix datagram that
//! wakes the listener, which is what lets a WaitSet wait on it) and the same service with
//! iceoryx2's `SemaphoreShmCountingBitSet` event (the bit and a process-shared semaphore, a
//! futex underneath: no socket, no file descriptor, so no WaitSet).
//!
//! It measures what a futex-based event would give pegsim's tick before pegsim builds one
//! (docs/bench-notes.md, "A semaphore event"): two processes ping-pong an event, and the
//! one-way wake-up is half the round trip; the CPU both processes used per round trip says
//! whether a wait slept or spun. The semaphore is measured twice: through the listener's
//! `timed_wait`, which iceoryx2 0.10 builds (monotonic clock) on its adaptive wait — spin,
//! yield, then short sleeps, polling the semaphore — and through `blocking_wait`, a real
//! futex sleep (`sem_wait`) but without a timeout, which pegsim's waits need. The flavours
//! alternate, `--rounds` times each, in one run, so that all see the same machine.
//!
//! `cargo run --release -p pegsim-bench --example event-flavours -- --samples 20000 --rounds 3`

use core::fmt::Debug;
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

use clap::Parser;
use iceoryx2::prelude::*;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    arc_sync_policy, bag, dynamic_storage, event, hash, monitoring, reactor,
    resizable_shared_memory, serialize, shared_memory, static_storage, zero_copy_connection,
};

/// iceoryx2's `ipc` service with one change: its event is the semaphore one.
#[derive(Debug, Clone)]
struct SemaphoreIpc;

impl iceoryx2::service::Service for SemaphoreIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<SemaphoreIpc> for SemaphoreIpc {}

/// One-way wake-up of iceoryx2's socket event against its semaphore event.
#[derive(Parser)]
#[command(name = "event-flavours")]
struct Cli {
    /// Round trips per flavour and round.
    #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u32).range(100..=10_000_000))]
    samples: u32,
    /// How many times each flavour is measured, alternating.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    rounds: u32,
    /// (internal) Run one side: `ping` or `pong`, flavour, service prefix.
    #[arg(long, num_args = 3, hide = true)]
    side: Option<Vec<String>>,
}

/// The event ids: a ping or pong, and the end.
const ONE: EventId = EventId::new(1);
const END: EventId = EventId::new(2);

/// How long a side waits for its peer's ports, or for one wake-up, before it gives up.
const PATIENCE: Duration = Duration::from_secs(10);

type Failure = Box<dyn std::error::Error>;

/// One side of the ping-pong over flavour `S` (`blocking`: wait without a timeout); the ping
/// side returns the sorted round trips.
fn side<S: iceoryx2::service::Service>(
    ping: bool,
    blocking: bool,
    prefix: &str,
    n: u32,
) -> Result<Vec<u64>, Failure> {
    // pegsim's configuration of the process's domain (no config file looked for).
    let node = NodeBuilder::new()
        .config(pegsim_transport::config())
        .create::<S>()?;
    let open = |name: &str| {
        let name: ServiceName = format!("{prefix}/{name}").as_str().try_into()?;
        let service = node
            .service_builder(&name)
            .event()
            .event_id_max_value(END.as_value())
            .open_or_create()?;
        Ok::<_, Failure>(service)
    };
    let (to_pong, to_ping) = (open("to-pong")?, open("to-ping")?);
    let (out, inbox) = if ping {
        (&to_pong, &to_ping)
    } else {
        (&to_ping, &to_pong)
    };
    let notifier = out.notifier_builder().create()?;
    let listener = inbox.listener_builder().create()?;
    // The peer's listener must exist before the first notification, or it reaches nobody.
    let since = Instant::now();
    while out.dynamic_config().number_of_listeners() == 0 {
        if since.elapsed() > PATIENCE {
            return Err("the peer never opened its listener".into());
        }
        std::thread::yield_now();
    }
    let wait_one = || -> Result<bool, Failure> {
        let mut ended = false;
        let mut got = 0;
        let since = Instant::now();
        while got == 0 {
            if since.elapsed() > PATIENCE {
                return Err("no wake-up within 10 s".into());
            }
            let seen = |e: EventActivation| ended |= e.id == END;
            got = if blocking {
                listener.blocking_wait(seen)?
            } else {
                listener.timed_wait(seen, Duration::from_millis(100))?
            };
        }
        Ok(ended)
    };
    if !ping {
        while !wait_one()? {
            notifier.notify_with_custom_event_id(ONE)?;
        }
        return Ok(Vec::new());
    }
    let mut trips = Vec::with_capacity(n as usize);
    for _ in 0..n {
        let t = Instant::now();
        notifier.notify_with_custom_event_id(ONE)?;
        wait_one()?;
        trips.push(t.elapsed().as_nanos() as u64);
    }
    notifier.notify_with_custom_event_id(END)?;
    trips.sort_unstable();
    Ok(trips)
}

fn run_side(args: &[String], n: u32) -> Result<(), Failure> {
    let [which, flavour, prefix] = args else {
        return Err("--side takes three values".into());
    };
    let ping = which == "ping";
    let trips = match flavour.as_str() {
        "socket" => side::<ipc::Service>(ping, false, prefix, n)?,
        "semaphore-timed" => side::<SemaphoreIpc>(ping, false, prefix, n)?,
        "semaphore-blocking" => side::<SemaphoreIpc>(ping, true, prefix, n)?,
        other => return Err(format!("no flavour {other:?}").into()),
    };
    if ping {
        let at = |q: f64| trips[((trips.len() - 1) as f64 * q).round() as usize] as f64 / 2e3;
        print!("{:<19} {:>8.2} {:>8.2}", flavour, at(0.5), at(0.99));
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.side {
        Some(args) => run_side(args, cli.samples),
        None => measure(&cli),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("event-flavours: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Both flavours, alternating, each in a fresh pair of processes.
fn measure(cli: &Cli) -> Result<(), Failure> {
    let exe = std::env::current_exe()?;
    println!(
        "one-way wake-up, µs (half a round trip; {} round trips each)",
        cli.samples
    );
    println!("flavour                  p50      p99  CPU µs per round trip (both processes)");
    for round in 0..cli.rounds {
        for flavour in ["socket", "semaphore-timed", "semaphore-blocking"] {
            let cpu_before = children_cpu_us();
            let prefix = format!(
                "pegsim-event-flavours-{}-{round}-{flavour}",
                std::process::id()
            );
            let spawn = |which: &str| {
                Command::new(&exe)
                    .args([
                        "--samples",
                        &cli.samples.to_string(),
                        "--side",
                        which,
                        flavour,
                        &prefix,
                    ])
                    .spawn()
            };
            let mut pong = spawn("pong")?;
            let ping = spawn("ping")?.wait()?;
            let pong_status = pong.wait()?;
            if !ping.success() || !pong_status.success() {
                return Err(format!("round {round}, {flavour}: a side failed").into());
            }
            let cpu = children_cpu_us() - cpu_before;
            println!(" {:>8.2}", cpu / f64::from(cli.samples));
        }
    }
    Ok(())
}

/// User and system CPU of every child that has ended and been waited for, µs.
fn children_cpu_us() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    let us = |t: libc::timeval| t.tv_sec as f64 * 1e6 + t.tv_usec as f64;
    us(usage.ru_utime) + us(usage.ru_stime)
}
