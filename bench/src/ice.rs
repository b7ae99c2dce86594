//! iceoryx2 zero-copy publish-subscribe, both sides.
//!
//! Per case: the pub-sub services `pegsim/<run>/bench/ping` (runner → peer, the payload type)
//! and `pegsim/<run>/bench/pong` (peer → runner, [`Ack`] or the payload type), and event
//! services of the same names for wake-ups. The sender loans a sample, writes the whole
//! payload and then the header in place, sends it and (unless spinning) notifies; the receiver
//! gets the sample from `receive()` and reads it where it lies.
//!
//! Handshake: the runner creates every service and its ports, then starts the peer; the peer
//! opens them, creates its ports and sends a READY answer (seq `u64::MAX`), notified. Once the
//! runner has it, the peer's ping subscriber exists, so the runner's first send reaches it.

use std::path::Path;
use std::time::Instant;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use pegsim_transport::{EventWaker, Svc, TransportError, WaitOutcome, WaitStrategy, EVENT_DATA};

use crate::payload::{touch, with_payload, Ack, Header, Message, HEADER_BYTES};
use crate::peer::Peer;
use crate::sys::{now_ns, process_cpu_ns};
use crate::{drive, BenchError, Case, Link, Measured, Mode, Wait, TIMEOUT};

/// Sequence number of the peer's handshake answer.
const READY: u64 = u64::MAX;

/// How often a blocked or spinning runner checks that the peer still runs.
const CHECK_NS: u64 = 100_000_000;

struct Names {
    ping: String,
    pong: String,
}

impl Names {
    fn new(run_id: &str) -> Names {
        Names {
            ping: format!("pegsim/{run_id}/bench/ping"),
            pong: format!("pegsim/{run_id}/bench/pong"),
        }
    }
}

type Factory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>;

/// The pub-sub service `name` of `T`, with the same settings on both sides. One publisher, one
/// subscriber, no history; one message is in flight at a time, so a buffer of 2 never fills.
fn pubsub<T: Message>(node: &Node<Svc>, name: &str) -> Result<Factory<T>, BenchError> {
    let service = ServiceName::new(name).map_err(|e| BenchError::ice(name, e))?;
    node.service_builder(&service)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(1)
        .max_nodes(4)
        .history_size(0)
        .subscriber_max_buffer_size(2)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| BenchError::ice(format!("service {name}"), e))
}

fn publisher<T: Message>(
    node: &Node<Svc>,
    name: &str,
) -> Result<Publisher<Svc, T, ()>, BenchError> {
    pubsub::<T>(node, name)?
        .publisher_builder()
        .max_loaned_samples(1)
        .create()
        .map_err(|e| BenchError::ice(format!("publisher on {name}"), e))
}

fn subscriber<T: Message>(
    node: &Node<Svc>,
    name: &str,
) -> Result<Subscriber<Svc, T, ()>, BenchError> {
    pubsub::<T>(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| BenchError::ice(format!("subscriber on {name}"), e))
}

/// Loan a `T`, write its whole payload (if it has one) and `h` in place, send it.
fn send<T: Message>(
    port: &Publisher<Svc, T, ()>,
    h: impl FnOnce() -> Header,
) -> Result<(), BenchError> {
    let mut sample = port.loan_uninit().map_err(|e| BenchError::ice("loan", e))?;
    let p = sample.payload_mut().as_mut_ptr();
    // SAFETY: `p` is the loaned, writable sample; payload and header together initialise it.
    let sample = unsafe {
        T::fill_in_place(p, 0x5a);
        T::write_header(p, h());
        sample.assume_init()
    };
    sample.send().map_err(|e| BenchError::ice("send", e))?;
    Ok(())
}

/// The runner's side of one case.
pub(crate) fn run_case(
    case: &Case,
    peer_binary: &Path,
    peer_cpu: Option<usize>,
) -> Result<Measured, BenchError> {
    with_payload!(case.payload, P => match case.mode {
        Mode::OneWay => run_typed::<P, Ack>(case, peer_binary, peer_cpu),
        Mode::RoundTrip => run_typed::<P, P>(case, peer_binary, peer_cpu),
    }, _ => Err(BenchError::Config(format!("iceoryx2 has no {} B payload type", case.payload))))
}

fn run_typed<P: Message, R: Message>(
    case: &Case,
    peer_binary: &Path,
    peer_cpu: Option<usize>,
) -> Result<Measured, BenchError> {
    let run_id = crate::run_id();
    let names = Names::new(&run_id);
    // The runner lives inside the pegsim CLI (or a test): keep the default signal dispositions,
    // so Ctrl-C still ends it. The peer dies with it.
    let node_name = format!("pegsim-{run_id}-bench-runner");
    let node = NodeBuilder::new()
        .name(&NodeName::new(&node_name).map_err(|e| BenchError::ice(&node_name, e))?)
        .config(pegsim_transport::config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| BenchError::ice(format!("node {node_name}"), e))?;
    let mut link = IceLink::<P, R> {
        ping: publisher::<P>(&node, &names.ping)?,
        pong: subscriber::<R>(&node, &names.pong)?,
        wake: pegsim_transport::notifier(&node, &names.ping)?,
        woken: pegsim_transport::listener(&node, &names.pong)?,
        wait: case.wait,
    };
    let mut peer = Peer::spawn(peer_binary, case, &run_id, peer_cpu)?;
    let handshake = runner_wait(
        &link.pong,
        &link.woken,
        Wait::Block,
        &mut peer,
        "the peer's handshake",
        |r: &R| r.header().seq == READY,
    );
    if let Err(e) = handshake {
        return Err(peer.fail(e));
    }
    drive(&mut link, peer, case)
}

struct IceLink<P: Message, R: Message> {
    ping: Publisher<Svc, P, ()>,
    pong: Subscriber<Svc, R, ()>,
    wake: EventWaker,
    woken: Listener<Svc>,
    wait: Wait,
}

impl<P: Message, R: Message> Link for IceLink<P, R> {
    fn exchange(&mut self, seq: u64, peer: &mut Peer) -> Result<(Header, u64), BenchError> {
        send(&self.ping, || Header {
            seq,
            t_send: now_ns(),
            t_recv: 0,
            t_read: 0,
        })?;
        if self.wait != Wait::Spin {
            self.wake.wake(EVENT_DATA)?;
        }
        let mut got = None;
        runner_wait(
            &self.pong,
            &self.woken,
            self.wait,
            peer,
            "an answer",
            |r: &R| {
                if r.header().seq != seq {
                    return false;
                }
                if R::SIZE > HEADER_BYTES {
                    touch(r.data());
                }
                got = Some((*r.header(), now_ns()));
                true
            },
        )?;
        got.ok_or_else(|| BenchError::Protocol("answer lost".into()))
    }
}

/// Receive on `sub` until `accept` takes a sample, waiting as `wait` says (blocking on
/// `listener` with `timed_wait`). Checks the peer every 100 ms of waiting.
fn runner_wait<R: Message>(
    sub: &Subscriber<Svc, R, ()>,
    listener: &Listener<Svc>,
    wait: Wait,
    peer: &mut Peer,
    what: &str,
    mut accept: impl FnMut(&R) -> bool,
) -> Result<(), BenchError> {
    let start = now_ns();
    let deadline = start + TIMEOUT.as_nanos() as u64;
    let spin_until = wait.spin_until(start);
    let mut last_check = start;
    let mut now = start;
    let mut n: u32 = 0;
    loop {
        match sub.receive() {
            Ok(Some(sample)) => {
                if accept(sample.payload()) {
                    return Ok(());
                }
                continue;
            }
            Ok(None) => {}
            Err(e) => return Err(BenchError::ice("receive", e)),
        }
        n = n.wrapping_add(1);
        // While spinning, read the clock every 16th poll only.
        if now < spin_until && !n.is_multiple_of(16) {
            std::hint::spin_loop();
            continue;
        }
        now = now_ns();
        if now >= deadline {
            return Err(BenchError::Timeout(what.to_string()));
        }
        if now - last_check >= CHECK_NS {
            peer.check_alive()?;
            last_check = now;
        }
        if now < spin_until {
            std::hint::spin_loop();
            continue;
        }
        listener
            .timed_wait(|_| {}, pegsim_transport::POLL)
            .map_err(|e| BenchError::ice("listener wait", e))?;
    }
}

/// The peer's side of one case; returns its CPU time over the recorded exchanges.
pub(crate) fn serve(case: &Case, run_id: &str) -> Result<u64, BenchError> {
    with_payload!(case.payload, P => match case.mode {
        Mode::OneWay => serve_typed::<P, Ack>(case, run_id),
        Mode::RoundTrip => serve_typed::<P, P>(case, run_id),
    }, _ => Err(BenchError::Config(format!("iceoryx2 has no {} B payload type", case.payload))))
}

/// What the peer does with a ping: note the delivery time, read the payload, note that time.
fn on_ping<P: Message>(p: &P) -> Header {
    let t_recv = now_ns();
    touch(p.data());
    let t_read = now_ns();
    Header {
        seq: p.header().seq,
        t_send: p.header().t_send,
        t_recv,
        t_read,
    }
}

fn serve_typed<P: Message, R: Message>(case: &Case, run_id: &str) -> Result<u64, BenchError> {
    let names = Names::new(run_id);
    let node = pegsim_transport::open_node(run_id, "bench-peer")?;
    let pings = subscriber::<P>(&node, &names.ping)?;
    let pongs = publisher::<R>(&node, &names.pong)?;
    let woken = pegsim_transport::listener(&node, &names.ping)?;
    let wake = pegsim_transport::notifier(&node, &names.pong)?;
    send(&pongs, || Header {
        seq: READY,
        ..Header::default()
    })?;
    wake.wake(EVENT_DATA)?;

    let notify = case.wait != Wait::Spin;
    let answer = |h: Header| -> Result<(), BenchError> {
        send(&pongs, || h)?;
        if notify {
            wake.wake(EVENT_DATA)?;
        }
        Ok(())
    };
    let check = |i: usize, h: &Header| {
        if h.seq == i as u64 {
            Ok(())
        } else {
            Err(BenchError::Protocol(format!(
                "expected ping {i}, got {}",
                h.seq
            )))
        }
    };
    let mut cpu0 = process_cpu_ns();
    match case.wait {
        Wait::Spin => {
            let parent = std::os::unix::process::parent_id();
            for i in 0..case.exchanges() {
                if i == case.warmup {
                    cpu0 = process_cpu_ns();
                }
                let h = spin_receive(&pings, parent)?;
                check(i, &h)?;
                answer(h)?;
            }
        }
        Wait::Block | Wait::SpinThenBlock(_) => {
            let strategy = match case.wait {
                Wait::SpinThenBlock(d) => WaitStrategy::SpinThenBlock(d),
                _ => WaitStrategy::Block,
            };
            pegsim_transport::with_waiter(&woken, strategy, |waiter| {
                for i in 0..case.exchanges() {
                    if i == case.warmup {
                        cpu0 = process_cpu_ns();
                    }
                    let mut got = None;
                    let outcome = waiter.wait_until(
                        Instant::now() + TIMEOUT,
                        &mut || match pings.receive() {
                            Ok(Some(s)) => {
                                got = Some(on_ping(s.payload()));
                                Ok(true)
                            }
                            Ok(None) => Ok(false),
                            Err(e) => Err(TransportError::io("receive", &names.ping, e)),
                        },
                    )?;
                    match outcome {
                        WaitOutcome::Ready => {}
                        WaitOutcome::TimedOut => {
                            return Err(BenchError::Timeout(format!("ping {i}")))
                        }
                        WaitOutcome::Terminated | WaitOutcome::GameOver => {
                            return Err(BenchError::Interrupted)
                        }
                        WaitOutcome::Orphaned => {
                            return Err(BenchError::Config("the runner is gone".into()))
                        }
                    }
                    let h = got.ok_or_else(|| BenchError::Protocol("ping lost".into()))?;
                    check(i, &h)?;
                    answer(h)?;
                }
                Ok(())
            })??;
        }
    }
    Ok(process_cpu_ns().saturating_sub(cpu0))
}

/// Busy-poll `receive()` until a ping comes; checks the clock and the parent now and then.
fn spin_receive<P: Message>(
    sub: &Subscriber<Svc, P, ()>,
    parent: u32,
) -> Result<Header, BenchError> {
    let deadline = now_ns() + TIMEOUT.as_nanos() as u64;
    let mut n: u32 = 0;
    loop {
        match sub.receive() {
            Ok(Some(s)) => return Ok(on_ping(s.payload())),
            Ok(None) => {}
            Err(e) => return Err(BenchError::ice("receive", e)),
        }
        n = n.wrapping_add(1);
        if n.is_multiple_of(4096) {
            if now_ns() >= deadline {
                return Err(BenchError::Timeout("a ping".into()));
            }
            if std::os::unix::process::parent_id() != parent {
                return Err(BenchError::Config("the runner is gone".into()));
            }
        }
        std::hint::spin_loop();
    }
}
