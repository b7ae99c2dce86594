//! Shared memory and a plain futex, both sides: the floor under any zero-copy runtime's wake-up.
//!
//! iceoryx2 0.10's inter-process event wakes a listener through a Unix datagram socket (the one
//! its WaitSet can poll): a notification costs the same kernel path as a message over a socket,
//! and then the message itself still goes through shared memory. This transport measures what a
//! wake-up costs without a socket: the message is written in a shared mapping and the receiver
//! sleeps in `futex(FUTEX_WAIT)` on a sequence word that the sender bumps and `FUTEX_WAKE`s. It is
//! not a transport pegsim plays a game over; it is the machine's floor that the benchmark page
//! states iceoryx2 and the sockets against.
//!
//! Layout of the mapping (a file in `/dev/shm`, removed by the runner when the case ends): the
//! ping's sequence word at 0, the answer's at 64 (separate cache lines), then the ping message
//! (header and payload) from [`PAGE`], then the answer message. Sequence words count exchanges
//! from 1; the peer's handshake is the answer word set to [`READY`].

use std::path::Path;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use pegsim_transport::doorbell::{futex_wait, SharedMap};

use crate::payload::{fill, touch, Header, HEADER_BYTES};
use crate::peer::Peer;
use crate::sys::{now_ns, process_cpu_ns};
use crate::{drive, BenchError, Case, Link, Measured, Mode, RemovedOnDrop, Wait, TIMEOUT};

/// Where the messages start (the sequence words share the first page).
const PAGE: usize = 4096;

/// The answer word's value once the peer has mapped the file: the handshake.
const READY: u32 = u32::MAX;

/// The longest one futex wait sleeps before the waiter looks at the clock and its peer.
const SLICE: Duration = Duration::from_millis(100);

/// The shared mapping of one case.
struct Shared {
    map: SharedMap,
    payload: usize,
}

impl Shared {
    fn bytes_for(case: &Case) -> usize {
        PAGE + 2 * case.payload.next_multiple_of(PAGE)
    }

    /// Map `path` (created and sized by the runner) read-write, shared.
    fn map(path: &Path, case: &Case, create: bool) -> Result<Shared, BenchError> {
        let len = Shared::bytes_for(case);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(create)
            .truncate(create)
            .open(path)
            .map_err(|e| BenchError::io(format!("open {}", path.display()), e))?;
        if create {
            file.set_len(len as u64)
                .map_err(|e| BenchError::io(format!("size {}", path.display()), e))?;
        }
        Ok(Shared {
            map: SharedMap::map(&file, len).map_err(|e| BenchError::io("mmap", e))?,
            payload: case.payload,
        })
    }

    fn ping_word(&self) -> &AtomicU32 {
        self.map.word(0)
    }

    fn answer_word(&self) -> &AtomicU32 {
        self.map.word(64)
    }

    /// The message area `which` (0 the ping, 1 the answer), `bytes` long.
    #[allow(clippy::mut_from_ref)] // the sequence words order the two processes' accesses
    fn message(&self, which: usize, bytes: usize) -> &mut [u8] {
        let offset = PAGE + which * self.payload.next_multiple_of(PAGE);
        assert!(offset + bytes <= self.map.len());
        // SAFETY: inside the mapping; one side writes an area only before bumping the word
        // that hands it over, the other reads it only after seeing that word.
        unsafe { std::slice::from_raw_parts_mut(self.map.as_ptr().add(offset), bytes) }
    }
}

fn futex_wake(word: &AtomicU32) {
    pegsim_transport::doorbell::futex_wake(word, 1);
}

/// Wait until `word` holds `want`, as `wait` says; `alive` is asked every [`SLICE`] of waiting.
fn wait_for(
    word: &AtomicU32,
    want: u32,
    wait: Wait,
    what: &str,
    mut alive: impl FnMut() -> Result<(), BenchError>,
) -> Result<(), BenchError> {
    let start = now_ns();
    let deadline = start + TIMEOUT.as_nanos() as u64;
    let spin_until = wait.spin_until(start);
    let mut last_check = start;
    loop {
        let seen = word.load(Ordering::Acquire);
        if seen == want {
            return Ok(());
        }
        let now = now_ns();
        if now >= deadline {
            return Err(BenchError::Timeout(what.to_string()));
        }
        if now - last_check >= SLICE.as_nanos() as u64 {
            alive()?;
            last_check = now;
        }
        if now < spin_until {
            std::hint::spin_loop();
        } else {
            futex_wait(word, seen, SLICE);
        }
    }
}

/// Hand an area over: publish `value` in `word` and wake its waiter (unless spinning: the
/// other side polls the word, as the other transports' spinning receivers poll theirs).
fn hand_over(word: &AtomicU32, value: u32, wait: Wait) {
    word.store(value, Ordering::Release);
    if wait != Wait::Spin {
        futex_wake(word);
    }
}

/// The runner's side of one case.
pub(crate) fn run_case(
    case: &Case,
    peer_binary: &Path,
    peer_cpu: Option<usize>,
) -> Result<Measured, BenchError> {
    let dir = Path::new("/dev/shm");
    let dir = if dir.is_dir() {
        dir.to_path_buf()
    } else {
        std::env::temp_dir()
    };
    let path = dir.join(format!("pegsim-{}.futex", crate::run_id()));
    let _file = RemovedOnDrop(path.clone());
    let shared = Shared::map(&path, case, true)?;
    let mut peer = Peer::spawn(peer_binary, case, &path.to_string_lossy(), peer_cpu)?;
    let handshake = wait_for(
        shared.answer_word(),
        READY,
        Wait::Block,
        "the peer's handshake",
        || peer.check_alive(),
    );
    if let Err(e) = handshake {
        return Err(peer.fail(e));
    }
    let mut link = FutexLink {
        shared,
        wait: case.wait,
        answer_bytes: case.answer_bytes(),
    };
    drive(&mut link, peer, case)
}

struct FutexLink {
    shared: Shared,
    wait: Wait,
    answer_bytes: usize,
}

impl Link for FutexLink {
    fn exchange(&mut self, seq: u64, peer: &mut Peer) -> Result<(Header, u64), BenchError> {
        let ping = self.shared.message(0, self.shared.payload);
        fill(&mut ping[HEADER_BYTES..], seq as u8);
        let header = Header {
            seq,
            t_send: now_ns(),
            t_recv: 0,
            t_read: 0,
        };
        ping[..HEADER_BYTES].copy_from_slice(&header.to_bytes());
        let n = seq as u32 + 1;
        hand_over(self.shared.ping_word(), n, self.wait);
        wait_for(self.shared.answer_word(), n, self.wait, "an answer", || {
            peer.check_alive()
        })?;
        let answer = self.shared.message(1, self.answer_bytes);
        if answer.len() > HEADER_BYTES {
            touch(&answer[HEADER_BYTES..]);
        }
        Ok((Header::from_bytes(answer), now_ns()))
    }
}

/// The peer's side of one case; returns its CPU time over the recorded exchanges.
pub(crate) fn serve(case: &Case, endpoint: &str) -> Result<u64, BenchError> {
    let shared = Shared::map(Path::new(endpoint), case, false)?;
    hand_over(shared.answer_word(), READY, Wait::Block);
    let parent = std::os::unix::process::parent_id();
    let runner_alive = || {
        if std::os::unix::process::parent_id() == parent {
            Ok(())
        } else {
            Err(BenchError::Config("the runner is gone".into()))
        }
    };
    let mut cpu0 = process_cpu_ns();
    for i in 0..case.exchanges() {
        if i == case.warmup {
            cpu0 = process_cpu_ns();
        }
        let n = i as u32 + 1;
        wait_for(shared.ping_word(), n, case.wait, "a ping", runner_alive)?;
        let t_recv = now_ns();
        let ping = shared.message(0, case.payload);
        let sent = Header::from_bytes(ping);
        if sent.seq != i as u64 {
            return Err(BenchError::Protocol(format!(
                "expected ping {i}, got {}",
                sent.seq
            )));
        }
        touch(&ping[HEADER_BYTES..]);
        let t_read = now_ns();
        let answer = shared.message(1, case.answer_bytes());
        if case.mode == Mode::RoundTrip {
            fill(&mut answer[HEADER_BYTES..], i as u8);
        }
        let header = Header {
            t_recv,
            t_read,
            ..sent
        };
        answer[..HEADER_BYTES].copy_from_slice(&header.to_bytes());
        hand_over(shared.answer_word(), n, case.wait);
    }
    Ok(process_cpu_ns().saturating_sub(cpu0))
}
