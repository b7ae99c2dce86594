//! The delaying TCP relay `pegsim-delay`: a user-space stand-in for `tc qdisc … netem delay`
//! on a kernel without `sch_netem` (issue 11's latency cases, `scripts/zenoh-netem.sh`).
//!
//! `pegsim-delay --listen ADDR:PORT --to ADDR:PORT --delay-ms D` accepts TCP connections on
//! `--listen`; for each it opens one connection to `--to` and forwards both directions. Each
//! direction has a reader thread, which stamps every chunk it reads (up to [`CHUNK`] bytes) with
//! the time the kernel received it (`SO_TIMESTAMPNS`, as netem's delay runs from when a packet
//! enters the link; where the kernel will not stamp, the time it was read) and queues it, and a
//! writer thread, which sleeps until the chunk is due (received + D) and writes it whole: order
//! is kept, and no byte leaves before D has passed since it reached the relay's host. A clean
//! end of one direction (FIN) is passed on after D too, as a half-close; a reset or a failed
//! write closes the whole pair. `TCP_NODELAY` is set on both sockets, so that a chunk is not
//! held back again by Nagle's algorithm after its delay.
//!
//! What is *not* delayed: connection set-up (the client's connect completes when the relay
//! accepts; the relay then connects to `--to` at once), and the relay's own cost beyond the
//! delay (the writer's timer wake-up and the write; at D = 0 also the reader's wake-up and the
//! hand-over: a run with `--delay-ms 0` measures it). With two legs per
//! round trip, a request and its answer cost 2·D plus twice the relay's cost. The queue of a
//! direction holds at most [`QUEUE`] chunks; a sender faster than that waits (TCP back
//! pressure), as on a link of limited bandwidth.
//!
//! It runs until SIGTERM or SIGINT, then prints one JSON line on stdout, the [`Summary`]: the
//! connections accepted, those whose `--to` could not be reached, those still open, and the
//! bytes forwarded (written on) each way, so that a script can prove that traffic went through
//! it, and how late the chunks were written beyond D (its own cost); then it exits 0. Before it accepts anything it says on stderr
//! `pegsim-delay: listening on ADDR:PORT, …` (the bound address: `--listen` port 0 picks a free
//! one). Bad flags, a `--listen` address this host does not have or cannot bind: a message
//! naming the flag and exit code 2.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use clap::Parser;
use hdrhistogram::Histogram;
use nix::sys::signal::{SigSet, Signal};
use serde::Serialize;

/// The most bytes one read takes (one chunk of the queue).
pub const CHUNK: usize = 64 * 1024;

/// Chunks one direction's queue holds before its reader waits (at most 64 MiB in flight).
pub const QUEUE: usize = 1024;

/// How long the relay tries to connect to `--to` for one accepted connection.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// The largest `--delay-ms` taken (a minute; more is surely a typo).
pub const MAX_DELAY_MS: f64 = 60_000.0;

/// The command line of `pegsim-delay`.
#[derive(Debug, Parser)]
#[command(
    name = "pegsim-delay",
    about = "Forward TCP connections from --listen to --to, each chunk D ms after it arrived (a user-space netem delay)",
    long_about = "Forward TCP connections from --listen to --to, each chunk D ms after it arrived (a user-space netem delay). \
                  Runs until SIGTERM/SIGINT, then prints one JSON line on stdout: connections, refused, open, \
                  bytes_to_target, bytes_to_client, chunks, late_us_p50/p99/max."
)]
pub struct DelayArgs {
    /// Where to accept connections (port 0: a free one, printed on stderr).
    #[arg(long, value_name = "ADDR:PORT")]
    pub listen: SocketAddr,
    /// Where to forward each accepted connection.
    #[arg(long, value_name = "ADDR:PORT")]
    pub to: SocketAddr,
    /// Delay of each direction, milliseconds (decimals allowed; 0: forward at once).
    #[arg(long = "delay-ms", value_name = "D", value_parser = parse_delay, allow_negative_numbers = true)]
    pub delay: Duration,
}

/// `--delay-ms`: a finite number of milliseconds from 0 to [`MAX_DELAY_MS`].
pub fn parse_delay(text: &str) -> Result<Duration, String> {
    let ms: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of milliseconds"))?;
    if !ms.is_finite() || !(0.0..=MAX_DELAY_MS).contains(&ms) {
        return Err(format!(
            "{text:?}: the delay must be between 0 and {MAX_DELAY_MS} ms"
        ));
    }
    Ok(Duration::from_secs_f64(ms / 1000.0))
}

/// Why the relay could not start.
#[derive(Debug, thiserror::Error)]
pub enum DelayError {
    /// `--listen` and `--to` are the same address.
    #[error("--to {0} is the --listen address: the relay would forward to itself")]
    Loop(SocketAddr),
    /// `--listen` could not be bound.
    #[error("--listen {addr}: cannot listen there: {source}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// Why.
        #[source]
        source: io::Error,
    },
}

/// What the relay has done so far (updated by its threads as they go).
#[derive(Debug)]
pub struct Counts {
    /// Connections accepted on `--listen`.
    pub accepted: AtomicU64,
    /// Accepted connections whose `--to` could not be reached (closed at once).
    pub refused: AtomicU64,
    /// Connection pairs not yet closed in both directions.
    pub open: AtomicU64,
    /// Bytes written to `--to` (from the clients).
    pub to_target: AtomicU64,
    /// Bytes written back to the clients (from `--to`).
    pub to_client: AtomicU64,
    /// How late each chunk was written, ns: from its due time (received + D) to the end of its
    /// write; the relay's own cost on top of D (thread wake-ups, the copy, the write call).
    pub late: Mutex<Histogram<u64>>,
}

impl Default for Counts {
    fn default() -> Counts {
        Counts {
            accepted: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            open: AtomicU64::new(0),
            to_target: AtomicU64::new(0),
            to_client: AtomicU64::new(0),
            // Auto-resizing, 3 significant digits: `new` fails only for more than 5 digits.
            late: Mutex::new(Histogram::new(3).unwrap_or_else(|_| unreachable!("3 digits"))),
        }
    }
}

/// The JSON line printed at the end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The bound `--listen` address.
    pub listen: String,
    /// `--to`.
    pub to: String,
    /// `--delay-ms`.
    pub delay_ms: f64,
    /// Connections accepted.
    pub connections: u64,
    /// Of those, the ones whose `--to` could not be reached.
    pub refused: u64,
    /// Connection pairs still open at the end.
    pub open: u64,
    /// Bytes forwarded from the clients to `--to`.
    pub bytes_to_target: u64,
    /// Bytes forwarded from `--to` back to the clients.
    pub bytes_to_client: u64,
    /// Chunks written (both ways).
    pub chunks: u64,
    /// How late a chunk was written beyond its delay (received → written, minus D), µs: median,
    /// 99th percentile, largest. The relay's own cost per pass.
    pub late_us_p50: f64,
    /// See `late_us_p50`.
    pub late_us_p99: f64,
    /// See `late_us_p50`.
    pub late_us_max: f64,
}

/// A bound relay, ready to [`serve`](Relay::serve).
#[derive(Debug)]
pub struct Relay {
    listener: TcpListener,
    to: SocketAddr,
    delay: Duration,
    counts: Arc<Counts>,
}

impl Relay {
    /// Bind `listen`; connections will go to `to`, each direction delayed by `delay`.
    pub fn bind(listen: SocketAddr, to: SocketAddr, delay: Duration) -> Result<Relay, DelayError> {
        if listen == to {
            return Err(DelayError::Loop(to));
        }
        let listener = TcpListener::bind(listen).map_err(|source| DelayError::Listen {
            addr: listen,
            source,
        })?;
        // Turn the kernel's receive stamps on now (accepted sockets inherit the option), so
        // that its work queue has done so before the first connection's first bytes; a refusal
        // shows again, and counts, per connection.
        let _ = kernel_stamps_on(&listener);
        Ok(Relay {
            listener,
            to,
            delay,
            counts: Arc::default(),
        })
    }

    /// The address it listens on (the port picked, for `--listen` port 0).
    pub fn local_addr(&self) -> SocketAddr {
        // A bound listener always has one; fall back to the port-0 form rather than panic.
        self.listener
            .local_addr()
            .unwrap_or_else(|_| SocketAddr::from(([0, 0, 0, 0], 0)))
    }

    /// Its counters, to read while it serves.
    pub fn counts(&self) -> Arc<Counts> {
        Arc::clone(&self.counts)
    }

    /// The summary of what it has done so far.
    pub fn summary_of(
        counts: &Counts,
        listen: SocketAddr,
        to: SocketAddr,
        delay: Duration,
    ) -> Summary {
        let late = counts.late.lock().unwrap_or_else(PoisonError::into_inner);
        let us = |ns: u64| ns as f64 / 1000.0;
        Summary {
            listen: listen.to_string(),
            to: to.to_string(),
            delay_ms: delay.as_secs_f64() * 1000.0,
            connections: counts.accepted.load(Ordering::Relaxed),
            refused: counts.refused.load(Ordering::Relaxed),
            open: counts.open.load(Ordering::Relaxed),
            bytes_to_target: counts.to_target.load(Ordering::Relaxed),
            bytes_to_client: counts.to_client.load(Ordering::Relaxed),
            chunks: late.len(),
            late_us_p50: us(late.value_at_quantile(0.5)),
            late_us_p99: us(late.value_at_quantile(0.99)),
            late_us_max: us(late.max()),
        }
    }

    /// Accept and forward connections, each on threads of its own, for ever.
    pub fn serve(self) {
        let mut n = 0u64;
        loop {
            match self.listener.accept() {
                Ok((client, from)) => {
                    n += 1;
                    self.counts.accepted.fetch_add(1, Ordering::Relaxed);
                    let (to, delay, counts) = (self.to, self.delay, Arc::clone(&self.counts));
                    let spawned = thread::Builder::new()
                        .name(format!("conn{n}"))
                        .spawn(move || connection(n, client, from, to, delay, &counts));
                    if let Err(e) = spawned {
                        eprintln!(
                            "pegsim-delay: connection {n} from {from}: no thread for it: {e}"
                        );
                    }
                }
                Err(e) => {
                    // Out of descriptors or memory, or a connection reset before it was taken:
                    // say so and go on, without spinning on a lasting failure.
                    eprintln!("pegsim-delay: accept: {e}");
                    thread::sleep(Duration::from_millis(10));
                }
            }
        }
    }
}

/// One accepted connection: reach `to`, then forward both ways until both are closed.
fn connection(
    n: u64,
    client: TcpStream,
    from: SocketAddr,
    to: SocketAddr,
    delay: Duration,
    counts: &Counts,
) {
    let target = match TcpStream::connect_timeout(&to, CONNECT_TIMEOUT) {
        Ok(t) => t,
        Err(e) => {
            counts.refused.fetch_add(1, Ordering::Relaxed);
            eprintln!(
                "pegsim-delay: connection {n} from {from}: cannot connect to {to}: {e}; closed"
            );
            return;
        }
    };
    let pair = PairOpen::new(&counts.open);
    if let Err(e) = forward(&client, &target, delay, counts, &pair) {
        eprintln!("pegsim-delay: connection {n} from {from}: {e}");
    }
    pair.closed();
}

/// A pair's place in [`Counts::open`], given back when its last direction ends, before that
/// direction's close goes out: a peer that has seen both ends of its connection never finds
/// the pair still counted open (the pair's threads may still be winding down).
struct PairOpen<'a> {
    directions: AtomicU8,
    open: &'a AtomicU64,
}

impl<'a> PairOpen<'a> {
    fn new(open: &'a AtomicU64) -> PairOpen<'a> {
        open.fetch_add(1, Ordering::SeqCst);
        PairOpen {
            directions: AtomicU8::new(2),
            open,
        }
    }

    /// One direction has ended (its writer is about to close its side, or both).
    fn direction_ended(&self) {
        self.end(1);
    }

    /// The pair is closed as a whole (idempotent).
    fn closed(&self) {
        self.end(2);
    }

    fn end(&self, directions: u8) {
        let ended = self
            .directions
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |left| {
                (left > 0).then(|| left.saturating_sub(directions))
            });
        if ended.is_ok_and(|left| left <= directions) {
            self.open.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// The four threads of a pair (a reader and a writer each way); returns when all have ended.
fn forward(
    client: &TcpStream,
    target: &TcpStream,
    delay: Duration,
    counts: &Counts,
    pair: &PairOpen<'_>,
) -> io::Result<()> {
    for s in [client, target] {
        s.set_nodelay(true)?;
    }
    let (up_tx, up_rx) = mpsc::sync_channel(QUEUE);
    let (down_tx, down_rx) = mpsc::sync_channel(QUEUE);
    let (c_read, t_read) = (client.try_clone()?, target.try_clone()?);
    thread::scope(|s| {
        let builder = || thread::Builder::new();
        let started = builder()
            .spawn_scoped(s, move || read_chunks(c_read, delay, &up_tx))
            .and_then(|_| builder().spawn_scoped(s, move || read_chunks(t_read, delay, &down_tx)))
            .and_then(|_| {
                builder().spawn_scoped(s, move || {
                    write_chunks(
                        down_rx,
                        target,
                        client,
                        &counts.to_client,
                        &counts.late,
                        pair,
                    )
                })
            });
        if let Err(e) = started {
            // Out of threads: close the pair, so that the threads already started end (their
            // reads see the end, and a writer whose reader never started has no sender).
            let _ = client.shutdown(Shutdown::Both);
            let _ = target.shutdown(Shutdown::Both);
            return Err(io::Error::new(e.kind(), format!("no thread for it: {e}")));
        }
        write_chunks(up_rx, client, target, &counts.to_target, &counts.late, pair);
        Ok(())
    })
}

/// What a reader queues: bytes, or the end of its direction, each due at a time.
enum Chunk {
    Data(Instant, Vec<u8>),
    /// The sender closed its side cleanly (FIN).
    End(Instant),
    /// The read failed (a reset): the pair is closed (as a close, not a reset).
    Failed(Instant),
}

/// Read `src` into the queue, each chunk stamped due `delay` after it arrived, until it ends.
fn read_chunks(mut src: TcpStream, delay: Duration, queue: &SyncSender<Chunk>) {
    let mut buf = vec![0u8; CHUNK];
    // Without the kernel's stamps (a kernel that refuses the option) a chunk counts from when
    // it was read, as before: the reader's own wake-up then adds itself to the delay.
    let stamped = kernel_stamps_on(&src);
    loop {
        let (read, arrived) = if stamped {
            read_stamped(&src, &mut buf)
        } else {
            (src.read(&mut buf), None)
        };
        let due = arrived.unwrap_or_else(Instant::now) + delay;
        let chunk = match read {
            Ok(0) => Chunk::End(due),
            Ok(n) => Chunk::Data(due, buf[..n].to_vec()),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => Chunk::Failed(due),
        };
        let last = !matches!(chunk, Chunk::Data(..));
        // A writer that has gone (its side failed) has closed both sockets already.
        if queue.send(chunk).is_err() || last {
            return;
        }
    }
}

/// The longest a chunk's kernel stamp is believed to lie in the past: an older one (a clock
/// stepped back) counts from when the chunk was read instead.
const STAMP_AGE_LIMIT: Duration = Duration::from_secs(10);

/// Ask the kernel to stamp what `socket` receives (`SO_TIMESTAMPNS`); whether it will.
fn kernel_stamps_on(socket: &impl std::os::fd::AsFd) -> bool {
    use nix::sys::socket::{setsockopt, sockopt::ReceiveTimestampns};
    setsockopt(socket, ReceiveTimestampns, &true).is_ok()
}

/// Read what `src` holds (as `read` does) and when the kernel received it, as an [`Instant`]:
/// netem's delay runs from when a packet enters the link, not from when a process gets round
/// to it, so the relay's reader must not add its wake-up to the delay. TCP reports the stamp
/// of the last segment read. `None` for a read without a stamp: the end, an error, or bytes
/// that came before the kernel turned stamping on (it does so a moment after the first socket
/// asks, from a work queue).
fn read_stamped(src: &TcpStream, buf: &mut [u8]) -> (io::Result<usize>, Option<Instant>) {
    use nix::sys::socket::{recvmsg, ControlMessageOwned, MsgFlags};
    use std::os::fd::AsRawFd;
    use std::time::{SystemTime, UNIX_EPOCH};
    let mut space = nix::cmsg_space!(nix::sys::time::TimeSpec);
    let mut iov = [io::IoSliceMut::new(buf)];
    let received = recvmsg::<()>(
        src.as_raw_fd(),
        &mut iov,
        Some(&mut space),
        MsgFlags::empty(),
    );
    let (now, wall) = (Instant::now(), SystemTime::now());
    match received {
        Ok(msg) => {
            let stamp = msg
                .cmsgs()
                .ok()
                .into_iter()
                .flatten()
                .find_map(|c| match c {
                    ControlMessageOwned::ScmTimestampns(ts) => Some(
                        UNIX_EPOCH
                            + Duration::new(
                                u64::try_from(ts.tv_sec()).ok()?,
                                u32::try_from(ts.tv_nsec()).ok()?,
                            ),
                    ),
                    _ => None,
                });
            let arrived = stamp
                .and_then(|s| wall.duration_since(s).ok())
                .filter(|age| *age <= STAMP_AGE_LIMIT)
                .and_then(|age| now.checked_sub(age));
            (Ok(msg.bytes), arrived)
        }
        Err(errno) => (Err(io::Error::from(errno)), None),
    }
}

/// Write each queued chunk of `src` to `dst` when it is due, counting the bytes written and
/// how late each chunk was; at the direction's end, tell `pair` before closing.
fn write_chunks(
    queue: Receiver<Chunk>,
    src: &TcpStream,
    mut dst: &TcpStream,
    written: &AtomicU64,
    late: &Mutex<Histogram<u64>>,
    pair: &PairOpen<'_>,
) {
    let close_both = || {
        pair.closed();
        let _ = src.shutdown(Shutdown::Both);
        let _ = dst.shutdown(Shutdown::Both);
    };
    for chunk in queue {
        let due = match &chunk {
            Chunk::Data(due, _) | Chunk::End(due) | Chunk::Failed(due) => *due,
        };
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            thread::sleep(wait);
        }
        match chunk {
            Chunk::Data(_, bytes) => match dst.write_all(&bytes) {
                Ok(()) => {
                    let ns = Instant::now().saturating_duration_since(due).as_nanos();
                    let mut late = late.lock().unwrap_or_else(PoisonError::into_inner);
                    let _ = late.record(u64::try_from(ns).unwrap_or(u64::MAX));
                    written.fetch_add(bytes.len() as u64, Ordering::Relaxed);
                }
                Err(_) => return close_both(),
            },
            Chunk::End(_) => {
                pair.direction_ended();
                let _ = dst.shutdown(Shutdown::Write);
                return;
            }
            Chunk::Failed(_) => return close_both(),
        }
    }
    // The reader went without an end (it cannot, but for a panic): this direction is over.
    pair.direction_ended();
}

/// `pegsim-delay`'s main: see the module docs.
pub fn main() -> ExitCode {
    // clap prints its own errors, naming the flag, and exits 2.
    let args = DelayArgs::parse();
    // SIGTERM and SIGINT are taken by this thread alone (sigwait below): block them before any
    // other thread exists, so that every thread inherits the mask.
    let mut signals = SigSet::empty();
    signals.add(Signal::SIGTERM);
    signals.add(Signal::SIGINT);
    if let Err(e) = signals.thread_block() {
        eprintln!("pegsim-delay: cannot block SIGTERM/SIGINT: {e}");
        return ExitCode::FAILURE;
    }
    // The kernel's default timer slack (50 µs) would add itself to every chunk's sleep; threads
    // inherit the slack of the thread that makes them.
    let _ = nix::sys::prctl::set_timerslack(1_000);
    let relay = match Relay::bind(args.listen, args.to, args.delay) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("pegsim-delay: {e}");
            return ExitCode::from(2);
        }
    };
    let (listen, counts) = (relay.local_addr(), relay.counts());
    eprintln!(
        "pegsim-delay: listening on {listen}, forwarding to {}, {} ms each way",
        args.to,
        args.delay.as_secs_f64() * 1000.0
    );
    if let Err(e) = thread::Builder::new()
        .name("accept".into())
        .spawn(move || relay.serve())
    {
        eprintln!("pegsim-delay: cannot start: {e}");
        return ExitCode::FAILURE;
    }
    if let Err(e) = signals.wait() {
        eprintln!("pegsim-delay: waiting for SIGTERM: {e}");
    }
    let summary = Relay::summary_of(&counts, listen, args.to, args.delay);
    match serde_json::to_string(&summary) {
        Ok(line) => println!("{line}"),
        Err(e) => {
            eprintln!("pegsim-delay: summary: {e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_parse_in_milliseconds_with_decimals() {
        assert_eq!(parse_delay("0"), Ok(Duration::ZERO));
        assert_eq!(parse_delay("5"), Ok(Duration::from_millis(5)));
        assert_eq!(parse_delay("0.25"), Ok(Duration::from_micros(250)));
        assert_eq!(parse_delay("60000"), Ok(Duration::from_secs(60)));
    }

    #[test]
    fn bad_delays_are_refused_saying_why() {
        for (text, why) in [
            ("-1", "between 0 and"),
            ("60001", "between 0 and"),
            ("nan", "between 0 and"),
            ("inf", "between 0 and"),
            ("5ms", "not a number"),
            ("", "not a number"),
        ] {
            let e = parse_delay(text).expect_err(text);
            assert!(e.contains(why), "{text}: {e}");
        }
    }

    #[test]
    fn a_chunk_counts_from_when_the_kernel_received_it_not_from_when_it_was_read() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let mut client = TcpStream::connect(listener.local_addr().expect("addr")).expect("connect");
        let (server, _) = listener.accept().expect("accept");
        assert!(kernel_stamps_on(&server), "SO_TIMESTAMPNS refused");
        let mut buf = [0u8; 64];
        // The kernel turns stamping on from a work queue: probe until a read is stamped.
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            client.write_all(b"p").expect("probe");
            let (read, arrived) = read_stamped(&server, &mut buf);
            assert_eq!(read.expect("probe read"), 1);
            if arrived.is_some() {
                break;
            }
            assert!(Instant::now() < deadline, "no read stamped within 5 s");
            thread::yield_now();
        }
        let before = Instant::now();
        client.write_all(b"stamped").expect("write");
        let written = Instant::now();
        // The bytes wait in the socket for a while before they are read: their age is what
        // the stamp must show (not a synchronisation: the read takes them whenever it runs).
        thread::sleep(Duration::from_millis(30));
        let (read, arrived) = read_stamped(&server, &mut buf);
        assert_eq!(read.expect("read"), 7);
        assert_eq!(&buf[..7], b"stamped");
        let arrived = arrived.expect("a stamp, stamping being on");
        // Within a millisecond of the write (loopback delivers in the write call), not 30 ms
        // later when it was read.
        assert!(
            arrived + Duration::from_millis(1) >= before
                && arrived <= written + Duration::from_millis(1),
            "arrived {:?} after the write began, which took {:?}",
            arrived.saturating_duration_since(before),
            written - before
        );
    }

    #[test]
    fn a_relay_to_itself_is_refused() {
        let addr: SocketAddr = "127.0.0.1:47000".parse().expect("addr");
        let e = Relay::bind(addr, addr, Duration::ZERO).expect_err("loop");
        assert!(e.to_string().contains("--to 127.0.0.1:47000"), "{e}");
    }
}
