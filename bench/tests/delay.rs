//! The delaying relay `pegsim-delay` as a real process between the test's own TCP clients and
//! server on 127.0.0.1: bytes arrive intact and in order both ways, over several connections
//! at once, and never before the delay (a lower bound by the test's own clock: the relay
//! cannot read a byte before it is written, and holds it for the delay; no upper bound is
//! asserted, a loaded machine may be late). Its JSON summary on SIGTERM counts what it
//! forwarded and how late; a target that cannot be reached closes the client; bad flags exit 2.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Barrier};
use std::thread;
use std::time::{Duration, Instant};

use serde_json::Value;

/// The delay of the main test: long enough that being early could not hide in scheduling noise.
const DELAY: Duration = Duration::from_millis(40);
/// Connections open at once.
const CONNECTIONS: u64 = 4;
/// Each direction is written in pieces of this size; every piece's first byte is timed.
const PIECE: usize = 48 * 1024;
/// Pieces client → server and server → client (not the same, so that the directions differ).
const UP_PIECES: usize = 6;
const DOWN_PIECES: usize = 4;
/// The deadline of any one read (a relay that hangs fails the test, it does not hang it).
const READ_DEADLINE: Duration = Duration::from_secs(30);

fn relay_bin() -> &'static str {
    env!("CARGO_BIN_EXE_pegsim-delay")
}

/// A running `pegsim-delay`, killed if the test ends without [`Relay::stop`].
struct Relay {
    child: Child,
    addr: SocketAddr,
}

impl Relay {
    /// Start it towards `to` and wait for its "listening on" line (it says it before accepting).
    fn start(to: SocketAddr, delay_ms: &str) -> Relay {
        let mut child = Command::new(relay_bin())
            .args(["--listen", "127.0.0.1:0", "--to", &to.to_string()])
            .args(["--delay-ms", delay_ms])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start pegsim-delay");
        let mut stderr = BufReader::new(child.stderr.take().expect("stderr"));
        let mut line = String::new();
        stderr.read_line(&mut line).expect("read its stderr");
        let addr = line
            .strip_prefix("pegsim-delay: listening on ")
            .and_then(|rest| rest.split(',').next())
            .and_then(|a| a.parse().ok())
            .unwrap_or_else(|| panic!("no listening line from pegsim-delay: {line:?}"));
        // Keep reading its stderr (per-connection lines), so that it never blocks on a full pipe.
        thread::spawn(move || {
            for l in stderr.lines().map_while(Result::ok) {
                eprintln!("[relay] {l}");
            }
        });
        Relay { child, addr }
    }

    /// SIGTERM it; its exit status must be 0 and its stdout one JSON summary.
    fn stop(mut self) -> Value {
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.child.id() as i32),
            nix::sys::signal::Signal::SIGTERM,
        )
        .expect("SIGTERM the relay");
        let status = self.child.wait().expect("wait for the relay");
        let mut out = String::new();
        self.child
            .stdout
            .take()
            .expect("stdout")
            .read_to_string(&mut out)
            .expect("read its stdout");
        assert!(
            status.success(),
            "pegsim-delay ended {status}; stdout {out:?}"
        );
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("summary {out:?}: {e}"))
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `len` bytes that differ per `seed` and per position (a swapped or lost chunk shows).
fn pattern(seed: u64, len: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut out: Vec<u8> = seed.to_le_bytes().to_vec();
    while out.len() < len {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        out.push(x as u8);
    }
    out
}

/// Write `data` piece by piece, then half-close; returns when each piece's write began.
fn send_pieces(mut s: &TcpStream, data: &[u8]) -> Vec<Instant> {
    let mut began = Vec::new();
    for piece in data.chunks(PIECE) {
        began.push(Instant::now());
        s.write_all(piece).expect("write a piece");
    }
    s.shutdown(Shutdown::Write).expect("half-close");
    began
}

/// Read until the peer's end; returns the bytes and when each piece's first byte was read.
fn receive_pieces(mut s: &TcpStream) -> (Vec<u8>, Vec<Instant>) {
    s.set_read_timeout(Some(READ_DEADLINE))
        .expect("read deadline");
    let (mut data, mut arrived) = (Vec::new(), Vec::new());
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        let n = match s.read(&mut buf) {
            Ok(n) => n,
            // A signal that interrupts the read (seen once in 60 runs, EINTR) is not the
            // connection's doing: read again.
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => panic!("read after {} bytes: {e}", data.len()),
        };
        if n == 0 {
            return (data, arrived);
        }
        let now = Instant::now();
        let end = data.len() + n;
        // Every piece whose first byte is in this read arrived now.
        while arrived.len() * PIECE < end {
            arrived.push(now);
        }
        data.extend_from_slice(&buf[..n]);
    }
}

/// Each piece arrived at least the delay after its write began.
fn not_early(what: &str, began: &[Instant], arrived: &[Instant]) {
    assert_eq!(began.len(), arrived.len(), "{what}: pieces");
    for (k, (b, a)) in began.iter().zip(arrived).enumerate() {
        let took = a.duration_since(*b);
        assert!(
            took >= DELAY,
            "{what}: piece {k} took {took:?}, less than the delay {DELAY:?}"
        );
    }
}

#[test]
fn bytes_arrive_intact_in_order_and_not_before_the_delay_both_ways_on_several_connections() {
    let server = TcpListener::bind("127.0.0.1:0").expect("the test's server");
    let target = server.local_addr().expect("its address");
    let relay = Relay::start(target, &(DELAY.as_millis().to_string()));

    // The server: per connection, read the client's bytes to their end, then answer.
    let (served_tx, served) = mpsc::channel();
    let server_thread = thread::spawn(move || {
        let mut handlers = Vec::new();
        for _ in 0..CONNECTIONS {
            let (s, _) = server.accept().expect("accept from the relay");
            let served_tx = served_tx.clone();
            handlers.push(thread::spawn(move || {
                let (got, arrived) = receive_pieces(&s);
                let id = u64::from_le_bytes(got[..8].try_into().expect("8 bytes"));
                assert!(
                    got == pattern(id, UP_PIECES * PIECE),
                    "connection {id}: the server got other bytes ({} of {})",
                    got.len(),
                    UP_PIECES * PIECE
                );
                let began = send_pieces(&s, &pattern(id + 100, DOWN_PIECES * PIECE));
                served_tx.send((id, arrived, began)).expect("report");
            }));
        }
        for h in handlers {
            h.join().expect("a server handler failed");
        }
    });

    // The clients: all connected before any sends, then each sends and reads the answer.
    let together = Arc::new(Barrier::new(CONNECTIONS as usize));
    let clients: Vec<_> = (0..CONNECTIONS)
        .map(|id| {
            let together = Arc::clone(&together);
            let to = relay.addr;
            thread::spawn(move || {
                let s = TcpStream::connect(to).expect("connect to the relay");
                together.wait();
                let began = send_pieces(&s, &pattern(id, UP_PIECES * PIECE));
                let (got, arrived) = receive_pieces(&s);
                assert!(
                    got == pattern(id + 100, DOWN_PIECES * PIECE),
                    "connection {id}: the client got other bytes ({} of {})",
                    got.len(),
                    DOWN_PIECES * PIECE
                );
                (id, began, arrived)
            })
        })
        .collect();
    let mut sent: Vec<_> = clients
        .into_iter()
        .map(|c| c.join().expect("a client failed"))
        .collect();
    server_thread.join().expect("the server failed");
    let mut answered: Vec<_> = served.try_iter().collect();
    sent.sort_by_key(|c| c.0);
    answered.sort_by_key(|a| a.0);
    assert_eq!(answered.len(), CONNECTIONS as usize, "answers");
    for ((id, up_began, down_arrived), (sid, up_arrived, down_began)) in sent.iter().zip(&answered)
    {
        assert_eq!(id, sid, "connections");
        not_early(
            &format!("connection {id} client → server"),
            up_began,
            up_arrived,
        );
        not_early(
            &format!("connection {id} server → client"),
            down_began,
            down_arrived,
        );
    }

    let summary = relay.stop();
    let field = |k: &str| {
        summary[k]
            .as_u64()
            .unwrap_or_else(|| panic!("{k} in {summary}"))
    };
    assert_eq!(field("connections"), CONNECTIONS, "{summary}");
    assert_eq!(field("refused"), 0, "{summary}");
    assert_eq!(field("open"), 0, "{summary}");
    let up = CONNECTIONS * (UP_PIECES * PIECE) as u64;
    let down = CONNECTIONS * (DOWN_PIECES * PIECE) as u64;
    assert_eq!(field("bytes_to_target"), up, "{summary}");
    assert_eq!(field("bytes_to_client"), down, "{summary}");
    assert_eq!(
        summary["delay_ms"].as_f64(),
        Some(DELAY.as_millis() as f64),
        "{summary}"
    );
    // Every chunk is timed: at least as many as the bytes fill reads of the relay's chunk size.
    let chunk = pegsim_bench::delay::CHUNK as u64;
    assert!(field("chunks") >= (up + down).div_ceil(chunk), "{summary}");
    let late = |k: &str| {
        summary[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} in {summary}"))
    };
    let (p50, p99, max) = (
        late("late_us_p50"),
        late("late_us_p99"),
        late("late_us_max"),
    );
    assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{summary}");
}

#[test]
fn a_target_that_cannot_be_reached_closes_each_client_and_is_counted() {
    // A port nobody listens on: bound, then closed.
    let gone = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port");
    let relay = Relay::start(gone, "0");
    for _ in 0..2 {
        let s = TcpStream::connect(relay.addr).expect("connect to the relay");
        let (got, _) = receive_pieces(&s);
        assert!(got.is_empty(), "bytes from nowhere: {got:?}");
    }
    let summary = relay.stop();
    assert_eq!(summary["connections"].as_u64(), Some(2), "{summary}");
    assert_eq!(summary["refused"].as_u64(), Some(2), "{summary}");
    assert_eq!(summary["bytes_to_target"].as_u64(), Some(0), "{summary}");
}

#[test]
fn bad_flags_and_addresses_exit_2_naming_the_problem() {
    let ok = [
        "--listen",
        "127.0.0.1:0",
        "--to",
        "127.0.0.1:9",
        "--delay-ms",
        "1",
    ];
    let with = |flag: &str, value: &str| -> Vec<String> {
        let mut args: Vec<String> = ok.iter().map(|s| s.to_string()).collect();
        let i = args.iter().position(|a| a == flag).expect("flag");
        args[i + 1] = value.to_string();
        args
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (with("--listen", "nonsense"), "--listen"),
        (with("--listen", "localhost:7447"), "--listen"),
        (with("--to", "10.0.0.1"), "--to"),
        (with("--delay-ms", "-1"), "between 0 and"),
        (with("--delay-ms", "5ms"), "not a number"),
        (with("--delay-ms", "nan"), "between 0 and"),
        // An address this machine does not have (TEST-NET-1).
        (
            with("--listen", "192.0.2.1:7447"),
            "--listen 192.0.2.1:7447: cannot listen",
        ),
        (with("--listen", "127.0.0.1:9"), "would forward to itself"),
        (
            ok[..4].iter().map(|s| s.to_string()).collect(),
            "--delay-ms",
        ),
    ];
    for (args, says) in cases {
        let out = Command::new(relay_bin())
            .args(&args)
            .output()
            .expect("run pegsim-delay");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(says),
            "{args:?}: {stderr:?} does not say {says:?}"
        );
        assert!(out.stdout.is_empty(), "{args:?}: stdout {:?}", out.stdout);
    }
}
