//! Unix domain stream sockets and TCP on loopback, both sides.
//!
//! A frame is an 8-byte little-endian length, then the message (the 32-byte header and the
//! payload), written with `write` until all of it is out and read with `read` until all of it
//! is in. The runner listens (a socket file in the temporary directory, or 127.0.0.1 on a
//! port the kernel picks) before it starts the peer; the peer connects, and the accepted
//! connection is the handshake. Both ends of a TCP connection set `TCP_NODELAY`.
//!
//! `block` uses blocking sockets (with a receive/send timeout of [`TIMEOUT`]); `spin` uses
//! non-blocking sockets and retries `read`/`write` at once; `spin-then-block` retries for the
//! spin time, then waits in `poll(2)`.

use std::fs::File;
use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::fd::{AsFd, BorrowedFd, OwnedFd};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};

use crate::payload::{fill, touch, Header, HEADER_BYTES};
use crate::peer::Peer;
use crate::sys::{now_ns, process_cpu_ns};
use crate::{
    drive, BenchError, Case, Link, Measured, Mode, RemovedOnDrop, Transport, Wait, TIMEOUT,
};

const PREFIX: usize = 8;

/// Put a connected stream into the mode the wait strategy needs, and make it a plain fd.
macro_rules! prepare {
    ($stream:expr, $wait:expr) => {{
        let s = $stream;
        let r: io::Result<()> = (|| {
            match $wait {
                Wait::Block => {
                    s.set_nonblocking(false)?;
                    s.set_read_timeout(Some(TIMEOUT))?;
                    s.set_write_timeout(Some(TIMEOUT))?;
                }
                Wait::Spin | Wait::SpinThenBlock(_) => s.set_nonblocking(true)?,
            }
            Ok(())
        })();
        r.map(|()| File::from(OwnedFd::from(s)))
    }};
}

/// The runner's side of one case.
pub(crate) fn run_case(
    case: &Case,
    peer_binary: &Path,
    peer_cpu: Option<usize>,
) -> Result<Measured, BenchError> {
    let run_id = crate::run_id();
    let (io, peer) = match case.transport {
        Transport::Uds => {
            let path = std::env::temp_dir().join(format!("pegsim-{run_id}.sock"));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path)
                .map_err(|e| BenchError::io(format!("bind {}", path.display()), e))?;
            listener
                .set_nonblocking(true)
                .map_err(|e| BenchError::io("non-blocking listener", e))?;
            let _file = RemovedOnDrop(path.clone());
            let endpoint = path.to_string_lossy().into_owned();
            let mut peer = Peer::spawn(peer_binary, case, &endpoint, peer_cpu)?;
            let stream = match accept(&listener, || listener.accept().map(|(s, _)| s), &mut peer) {
                Ok(s) => s,
                Err(e) => return Err(peer.fail(e)),
            };
            let io = prepare!(stream, case.wait).map_err(|e| BenchError::io("socket setup", e));
            (io, peer)
        }
        Transport::Tcp => {
            let listener = TcpListener::bind("127.0.0.1:0")
                .map_err(|e| BenchError::io("bind 127.0.0.1:0", e))?;
            listener
                .set_nonblocking(true)
                .map_err(|e| BenchError::io("non-blocking listener", e))?;
            let addr = listener
                .local_addr()
                .map_err(|e| BenchError::io("local address", e))?;
            let mut peer = Peer::spawn(peer_binary, case, &addr.to_string(), peer_cpu)?;
            let stream = match accept(&listener, || listener.accept().map(|(s, _)| s), &mut peer) {
                Ok(s) => s,
                Err(e) => return Err(peer.fail(e)),
            };
            let io = stream
                .set_nodelay(true)
                .and_then(|()| prepare!(stream, case.wait))
                .map_err(|e| BenchError::io("socket setup", e));
            (io, peer)
        }
        Transport::Iceoryx2 | Transport::Futex => {
            return Err(BenchError::Config(format!(
                "{} is not a socket",
                case.transport
            )))
        }
    };
    let io = match io {
        Ok(io) => io,
        Err(e) => return Err(peer.fail(e)),
    };
    let mut link = SockLink::new(io, case);
    drive(&mut link, peer, case)
}

/// Accept the peer's connection on a non-blocking `listener`, checking every 100 ms that the
/// peer still runs (a peer that dies before connecting cannot hang the runner).
fn accept<L: AsFd, S>(
    listener: &L,
    mut try_accept: impl FnMut() -> io::Result<S>,
    peer: &mut Peer,
) -> Result<S, BenchError> {
    let deadline = now_ns() + TIMEOUT.as_nanos() as u64;
    loop {
        match try_accept() {
            Ok(s) => return Ok(s),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                let _ = poll(
                    &mut [PollFd::new(listener.as_fd(), PollFlags::POLLIN)],
                    PollTimeout::from(100u16),
                );
                peer.check_alive()?;
                if now_ns() >= deadline {
                    return Err(BenchError::Timeout("the peer's connection".into()));
                }
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(BenchError::io("accept", e)),
        }
    }
}

/// Waits of one read or write, as the strategy says.
struct Pause {
    wait: Wait,
    start: u64,
}

impl Pause {
    fn new(wait: Wait) -> Pause {
        Pause {
            wait,
            start: now_ns(),
        }
    }

    /// The socket said "would block": spin, or poll for `flags`.
    fn pause(&mut self, fd: BorrowedFd<'_>, flags: PollFlags) -> io::Result<()> {
        let now = now_ns();
        let timed_out = || io::Error::new(io::ErrorKind::TimedOut, "nothing moved in time");
        if now - self.start >= TIMEOUT.as_nanos() as u64 {
            return Err(timed_out());
        }
        match self.wait {
            // A blocking socket says so only when SO_RCVTIMEO/SO_SNDTIMEO expired.
            Wait::Block => Err(timed_out()),
            Wait::Spin => {
                std::hint::spin_loop();
                Ok(())
            }
            Wait::SpinThenBlock(d) => {
                if now - self.start < d.as_nanos() as u64 {
                    std::hint::spin_loop();
                } else {
                    match poll(&mut [PollFd::new(fd, flags)], PollTimeout::from(100u16)) {
                        Ok(_) | Err(nix::errno::Errno::EINTR) => {}
                        Err(e) => return Err(io::Error::from(e)),
                    }
                }
                Ok(())
            }
        }
    }
}

/// Read exactly `buf.len()` bytes.
fn read_full(io: &mut File, buf: &mut [u8], wait: Wait) -> io::Result<()> {
    let mut off = 0;
    let mut pause = None;
    while off < buf.len() {
        match io.read(&mut buf[off..]) {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "the other side closed the connection",
                ))
            }
            Ok(n) => off += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => pause
                .get_or_insert_with(|| Pause::new(wait))
                .pause(io.as_fd(), PollFlags::POLLIN)?,
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Write all of `buf`.
fn write_full(io: &mut File, buf: &[u8], wait: Wait) -> io::Result<()> {
    let mut off = 0;
    let mut pause = None;
    while off < buf.len() {
        match io.write(&buf[off..]) {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::WriteZero,
                    "the socket took nothing",
                ))
            }
            Ok(n) => off += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => pause
                .get_or_insert_with(|| Pause::new(wait))
                .pause(io.as_fd(), PollFlags::POLLOUT)?,
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// A frame buffer of `len` message bytes with its length prefix written.
fn frame(len: usize) -> Vec<u8> {
    let mut b = vec![0u8; PREFIX + len];
    b[..PREFIX].copy_from_slice(&(len as u64).to_le_bytes());
    b
}

/// Check the length prefix of a received frame; its header.
fn parse(buf: &[u8]) -> Result<Header, BenchError> {
    let mut len = [0u8; PREFIX];
    len.copy_from_slice(&buf[..PREFIX]);
    let len = u64::from_le_bytes(len);
    if len as usize != buf.len() - PREFIX {
        return Err(BenchError::Protocol(format!(
            "frame of {len} bytes, expected {}",
            buf.len() - PREFIX
        )));
    }
    Ok(Header::from_bytes(&buf[PREFIX..]))
}

struct SockLink {
    io: File,
    wait: Wait,
    round_trip: bool,
    ping: Vec<u8>,
    pong: Vec<u8>,
}

impl SockLink {
    fn new(io: File, case: &Case) -> SockLink {
        SockLink {
            io,
            wait: case.wait,
            round_trip: case.mode == Mode::RoundTrip,
            ping: frame(case.payload),
            pong: frame(case.answer_bytes()),
        }
    }
}

impl Link for SockLink {
    fn exchange(&mut self, seq: u64, _peer: &mut Peer) -> Result<(Header, u64), BenchError> {
        fill(&mut self.ping[PREFIX + HEADER_BYTES..], 0x5a);
        let h = Header {
            seq,
            t_send: now_ns(),
            t_recv: 0,
            t_read: 0,
        };
        self.ping[PREFIX..PREFIX + HEADER_BYTES].copy_from_slice(&h.to_bytes());
        write_full(&mut self.io, &self.ping, self.wait)
            .map_err(|e| BenchError::io(format!("send ping {seq}"), e))?;
        read_full(&mut self.io, &mut self.pong, self.wait)
            .map_err(|e| BenchError::io(format!("receive answer {seq}"), e))?;
        let answer = parse(&self.pong)?;
        if answer.seq != seq {
            return Err(BenchError::Protocol(format!(
                "expected answer {seq}, got {}",
                answer.seq
            )));
        }
        if self.round_trip {
            touch(&self.pong[PREFIX + HEADER_BYTES..]);
        }
        Ok((answer, now_ns()))
    }
}

/// The peer's side of one case; returns its CPU time over the recorded exchanges.
pub(crate) fn serve(case: &Case, endpoint: &str) -> Result<u64, BenchError> {
    let connect = |e| BenchError::io(format!("connect to {endpoint}"), e);
    let setup = |e| BenchError::io("socket setup", e);
    let mut io = match case.transport {
        Transport::Uds => {
            prepare!(UnixStream::connect(endpoint).map_err(connect)?, case.wait).map_err(setup)?
        }
        Transport::Tcp => {
            let s = TcpStream::connect(endpoint).map_err(connect)?;
            s.set_nodelay(true).map_err(setup)?;
            prepare!(s, case.wait).map_err(setup)?
        }
        Transport::Iceoryx2 | Transport::Futex => {
            return Err(BenchError::Config(format!(
                "{} is not a socket",
                case.transport
            )))
        }
    };
    let mut ping = frame(case.payload);
    let mut pong = frame(case.answer_bytes());
    let round_trip = case.mode == Mode::RoundTrip;
    let mut cpu0 = process_cpu_ns();
    for i in 0..case.exchanges() {
        if i == case.warmup {
            cpu0 = process_cpu_ns();
        }
        read_full(&mut io, &mut ping, case.wait)
            .map_err(|e| BenchError::io(format!("receive ping {i}"), e))?;
        let t_recv = now_ns();
        let h = parse(&ping)?;
        if h.seq != i as u64 {
            return Err(BenchError::Protocol(format!(
                "expected ping {i}, got {}",
                h.seq
            )));
        }
        touch(&ping[PREFIX + HEADER_BYTES..]);
        let t_read = now_ns();
        if round_trip {
            fill(&mut pong[PREFIX + HEADER_BYTES..], 0x5a);
        }
        let answer = Header {
            seq: h.seq,
            t_send: h.t_send,
            t_recv,
            t_read,
        };
        pong[PREFIX..PREFIX + HEADER_BYTES].copy_from_slice(&answer.to_bytes());
        write_full(&mut io, &pong, case.wait)
            .map_err(|e| BenchError::io(format!("send answer {i}"), e))?;
    }
    Ok(process_cpu_ns().saturating_sub(cpu0))
}
