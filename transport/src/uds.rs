//! The lockstep protocol over Unix domain stream sockets (`--transport uds`): the baseline the
//! game benchmark sets iceoryx2 against, with the same processes, messages and tick.
//!
//! - The world listens on `pegsim-<run>-world.sock` in the user's own socket directory
//!   ([`socket_dir`]: `pegsim-uds-<uid>` in the temporary directory, mode 0700, so that no
//!   other user can connect or replace a socket); every agent and the coordinator connect and
//!   say who they are with one byte (the robot index, or [`ROLE_COORDINATOR`]). Each role is
//!   accepted once. The coordinator listens on `pegsim-<run>-coordinator.sock`, where each
//!   pursuer connects and says its number. A process takes its role's iceoryx2 node before it
//!   binds or connects, which refuses a second process for a role ([`crate::open_node`]).
//! - Each message is the message struct itself, byte for byte ([`Wire`]): exactly the bytes
//!   iceoryx2 puts in shared memory, so both transports move the same data. A sensor frame
//!   follows its observation on the agent's stream (`Observation::sensor_bytes` says how
//!   long it is).
//! - World → agent: observations (then EOF); agent → world: commands; pursuer → coordinator:
//!   team messages; coordinator → pursuers and world: team states. The world closing its
//!   sockets is the end of the game for the coordinator.
//! - Waits use `poll(2)` over every connection of the process with a deadline; `block`
//!   polls at once, `spin-then-block` polls without sleeping for the spin time first.
//!
//! Not here, by design: fault tolerance. A peer that dies or misses the deadline ends the run
//! with an error naming it; nothing restarts or rejoins (`pegsim run` refuses
//! `--transport uds --restart always`). Ground truth for monitors still goes over iceoryx2.

use std::io::{ErrorKind, Read, Write};
use std::os::fd::{AsFd, BorrowedFd};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use pegsim_interfaces::{AgentId, Observation, TeamMessage, TeamState, WheelCommand, N_PURSUERS};
use zerocopy::{FromBytes, Immutable, IntoBytes};

use crate::agent::{
    lockstep, read_frame, AgentExit, AgentInbox, AgentOutbox, AgentPorts, Decide, FrameRead,
};
use crate::clock::now_ns;
use crate::{sensor, TransportError, WaitOutcome, WaitStrategy};

/// The byte the coordinator says hello with on the world's socket.
pub const ROLE_COORDINATOR: u8 = 4;

/// The longest single wait in `poll` before the process looks at its parent again.
const POLL_CAP: Duration = Duration::from_millis(50);

/// How long a read of the rest of a message may block once its first byte is in.
const READ_TIMEOUT: Duration = Duration::from_secs(10);

fn io_err(what: &'static str, who: &str, e: impl Into<crate::Cause>) -> TransportError {
    TransportError::io(what, who, e)
}

/// The directory of this user's pegsim sockets: `pegsim-uds-<uid>` in the temporary
/// directory.
pub fn socket_dir() -> PathBuf {
    std::env::temp_dir().join(format!("pegsim-uds-{}", nix::unistd::getuid()))
}

/// Whether `e` says that the peer closed its end (a broken pipe on send, a reset on receive).
pub fn peer_closed(e: &TransportError) -> bool {
    matches!(
        e.io_kind(),
        Some(std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset)
    )
}

/// The socket file of `who` (`world` or `coordinator`) in run `run_id`.
pub fn socket_path(run_id: &str, who: &str) -> PathBuf {
    socket_dir().join(format!("pegsim-{run_id}-{who}.sock"))
}

/// Make [`socket_dir`] (mode 0700) if it is not there, and refuse one that another user owns,
/// that others may enter, or that is not a directory (a symbolic link, a file): its sockets
/// could then be someone else's.
pub fn ensure_socket_dir() -> Result<PathBuf, TransportError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let dir = socket_dir();
    let shown = dir.display().to_string();
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io_err("create the socket directory", &shown, e)),
    }
    let meta = std::fs::symlink_metadata(&dir)
        .map_err(|e| io_err("inspect the socket directory", &shown, e))?;
    let uid = nix::unistd::getuid().as_raw();
    let mode = meta.permissions().mode() & 0o777;
    if !meta.is_dir() || meta.uid() != uid || mode != 0o700 {
        return Err(TransportError::Refused {
            service: shown,
            reason: format!(
                "the socket directory must be a directory of user {uid} with mode 0700; it is {} of user {} with mode {mode:o}: remove it",
                if meta.is_dir() { "a directory" } else { "not a directory" },
                meta.uid()
            ),
        });
    }
    Ok(dir)
}

/// A message that travels as its own bytes: exactly the bytes iceoryx2 puts in shared memory.
///
/// The bounds are `zerocopy`'s, derived on the message structs in `pegsim-interfaces`: the
/// derives refuse (at compile time) a layout with implicit padding or a field for which some
/// bit pattern is not a valid value, so no byte conversion here needs `unsafe`.
pub trait Wire: IntoBytes + FromBytes + Immutable + Copy + 'static {}

impl<T: IntoBytes + FromBytes + Immutable + Copy + 'static> Wire for T {}

/// One connected peer.
pub struct Conn {
    stream: UnixStream,
    who: String,
}

impl Conn {
    fn new(stream: UnixStream, who: String) -> Result<Conn, TransportError> {
        stream
            .set_read_timeout(Some(READ_TIMEOUT))
            .and_then(|()| stream.set_write_timeout(Some(READ_TIMEOUT)))
            .map_err(|e| io_err("socket options", &who, e))?;
        Ok(Conn { stream, who })
    }

    /// A connection over an already connected stream (a socket pair, in tests).
    pub fn from_stream(stream: UnixStream, who: &str) -> Result<Conn, TransportError> {
        Conn::new(stream, who.to_string())
    }

    /// Who is at the other end (for errors).
    pub fn who(&self) -> &str {
        &self.who
    }

    /// The socket, for [`wait_readable`].
    pub fn fd(&self) -> BorrowedFd<'_> {
        self.stream.as_fd()
    }

    /// Send `msg`, all of it.
    pub fn send<T: Wire>(&mut self, msg: &T) -> Result<(), TransportError> {
        self.send_bytes(msg.as_bytes())
    }

    /// Send raw bytes (a sensor frame), all of them.
    pub fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.stream
            .write_all(bytes)
            .map_err(|e| io_err("send", &self.who, e))
    }

    /// Receive one message; `None` when the peer closed the connection between messages.
    pub fn recv<T: Wire>(&mut self) -> Result<Option<T>, TransportError> {
        let mut value = T::new_zeroed();
        if !self.fill(value.as_mut_bytes())? {
            return Ok(None);
        }
        Ok(Some(value))
    }

    /// Read exactly `buf.len()` bytes; `false` on EOF before the first byte.
    pub fn fill(&mut self, buf: &mut [u8]) -> Result<bool, TransportError> {
        let mut got = 0;
        while got < buf.len() {
            match self.stream.read(&mut buf[got..]) {
                Ok(0) if got == 0 => return Ok(false),
                Ok(0) => {
                    return Err(io_err(
                        "receive",
                        &self.who,
                        format!(
                            "connection closed inside a message ({got} of {} bytes)",
                            buf.len()
                        ),
                    ))
                }
                Ok(n) => got += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err("receive", &self.who, e)),
            }
        }
        Ok(true)
    }
}

/// A listening socket file, removed when dropped.
pub struct Listener {
    inner: UnixListener,
    path: PathBuf,
}

impl Drop for Listener {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl Listener {
    /// Listen on `path` (a file left by a crashed run of the same id is replaced).
    pub fn bind(path: &Path) -> Result<Listener, TransportError> {
        ensure_socket_dir()?;
        let who = path.display().to_string();
        let _ = std::fs::remove_file(path);
        let inner = UnixListener::bind(path).map_err(|e| io_err("bind", &who, e))?;
        // The directory already keeps other users out; the socket itself too (the umask
        // would leave it open to them).
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
            .map_err(|e| io_err("restrict the socket", &who, e))?;
        inner
            .set_nonblocking(true)
            .map_err(|e| io_err("listen", &who, e))?;
        Ok(Listener {
            inner,
            path: path.to_path_buf(),
        })
    }

    /// Accept peers until every role `name` accepts (`Some(name)`) has connected once, or
    /// `timeout` passes. Returns the connections by role, in the order of `roles`.
    pub fn accept_roles(
        &self,
        roles: &[u8],
        name: impl Fn(u8) -> String,
        timeout: Duration,
    ) -> Result<Vec<Conn>, TransportError> {
        let until = Instant::now() + timeout;
        let mut slots: Vec<Option<Conn>> = roles.iter().map(|_| None).collect();
        while slots.iter().any(Option::is_none) {
            match self.inner.accept() {
                Ok((stream, _)) => {
                    stream
                        .set_nonblocking(false)
                        .map_err(|e| io_err("accept", "peer", e))?;
                    let mut conn = Conn::new(stream, "a new peer".into())?;
                    let mut role = [0u8; 1];
                    if !conn.fill(&mut role)? {
                        continue;
                    }
                    match roles.iter().position(|&r| r == role[0]) {
                        Some(i) if slots[i].is_none() => {
                            conn.who = name(role[0]);
                            slots[i] = Some(conn);
                        }
                        _ => tracing::warn!(role = role[0], "unexpected peer; closed"),
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    let now = Instant::now();
                    if now >= until {
                        let missing: Vec<String> = roles
                            .iter()
                            .zip(&slots)
                            .filter(|(_, s)| s.is_none())
                            .map(|(&r, _)| name(r))
                            .collect();
                        return Err(io_err(
                            "start-up",
                            &self.path.display().to_string(),
                            format!(
                                "not connected after {} ms: {}",
                                timeout.as_millis(),
                                missing.join(", ")
                            ),
                        ));
                    }
                    let wait = (until - now).min(POLL_CAP);
                    let mut fds = [PollFd::new(self.inner.as_fd(), PollFlags::POLLIN)];
                    let _ = poll(&mut fds, timeout_of(wait));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err("accept", &self.path.display().to_string(), e)),
            }
        }
        Ok(slots.into_iter().flatten().collect())
    }
}

/// Poll timeouts are whole milliseconds: a sub-millisecond remainder is rounded up, so that
/// the last moments before a deadline are not spent in zero-timeout polls.
fn timeout_of(d: Duration) -> PollTimeout {
    let ms = d.as_micros().div_ceil(1000).min(u128::from(u16::MAX));
    PollTimeout::try_from(ms as i32).unwrap_or(PollTimeout::MAX)
}

/// Connect to the socket at `path` as `role`, retrying until it exists or `timeout` passes
/// (the listener's process may still be starting).
pub fn connect(
    path: &Path,
    role: u8,
    who: &str,
    timeout: Duration,
) -> Result<Conn, TransportError> {
    ensure_socket_dir()?;
    let until = Instant::now() + timeout;
    loop {
        match UnixStream::connect(path) {
            Ok(stream) => {
                let mut conn = Conn::new(stream, who.to_string())?;
                conn.send_bytes(&[role])?;
                return Ok(conn);
            }
            Err(e)
                if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::ConnectionRefused)
                    && Instant::now() < until =>
            {
                // The listener is not up yet: a short pause, not a synchronisation (the
                // connection itself is the hello).
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(e) => return Err(io_err("connect", &path.display().to_string(), e)),
        }
    }
}

/// How a wait on sockets ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Readable {
    /// These connections (by position) have data or were closed.
    Ready(Vec<usize>),
    /// The deadline passed.
    TimedOut,
    /// The parent (the launcher) died.
    Orphaned,
}

/// Wait until some of `fds` can be read (or was closed), with the wait strategy and a
/// deadline. `spin-then-block` polls without sleeping for its spin time first.
pub fn wait_readable(
    fds: &[BorrowedFd<'_>],
    strategy: WaitStrategy,
    deadline: Instant,
) -> Result<Readable, TransportError> {
    let parent = crate::launcher_pid();
    let ready = |timeout: PollTimeout| -> Result<Vec<usize>, TransportError> {
        let mut pfds: Vec<PollFd> = fds
            .iter()
            .map(|fd| PollFd::new(*fd, PollFlags::POLLIN))
            .collect();
        match poll(&mut pfds, timeout) {
            Ok(0) | Err(nix::errno::Errno::EINTR) => Ok(Vec::new()),
            Ok(_) => Ok(pfds
                .iter()
                .enumerate()
                .filter(|(_, p)| p.revents().is_some_and(|r| !r.is_empty()))
                .map(|(i, _)| i)
                .collect()),
            Err(e) => Err(io_err("poll", "sockets", e)),
        }
    };
    if let WaitStrategy::SpinThenBlock(spin) = strategy {
        let until = (Instant::now() + spin).min(deadline);
        while Instant::now() < until {
            let r = ready(PollTimeout::ZERO)?;
            if !r.is_empty() {
                return Ok(Readable::Ready(r));
            }
            std::hint::spin_loop();
        }
    }
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Ok(Readable::TimedOut);
        }
        let r = ready(timeout_of((deadline - now).min(POLL_CAP)))?;
        if !r.is_empty() {
            return Ok(Readable::Ready(r));
        }
        if std::os::unix::process::parent_id() != parent {
            return Ok(Readable::Orphaned);
        }
    }
}

/// The name of robot `index` for errors.
pub fn agent_name(index: u8) -> String {
    AgentId::from_index(index as usize).map_or_else(|| "coordinator".to_string(), |a| a.name())
}

/// Read observation and (if it has one) its sensor frame from the world; `None` at EOF.
fn read_observation(
    world: &mut Conn,
    frame_buf: &mut Vec<u8>,
) -> Result<Option<(Observation, u64, Option<FrameRead>)>, TransportError> {
    let Some(obs) = world.recv::<Observation>()? else {
        return Ok(None);
    };
    let received = now_ns();
    let mut frame = None;
    if obs.sensor_bytes > 0 {
        sensor::check_size(obs.sensor_bytes).map_err(|e| io_err("receive", world.who(), e))?;
        frame_buf.resize(obs.sensor_bytes as usize, 0);
        if !world.fill(frame_buf)? {
            return Err(io_err(
                "receive",
                world.who(),
                "closed before the sensor frame",
            ));
        }
        frame = Some(read_frame(obs.tick, frame_buf));
    }
    Ok(Some((obs, received, frame)))
}

/// Run agent `agent` of run `run_id` over Unix sockets until the game ends: the same
/// lockstep as over iceoryx2 ([`crate::agent::lockstep`]: observation k, for pursuers also
/// team state k−1, then command k and team message k), over [`UdsAgentPorts`].
pub fn run_agent(
    run_id: &str,
    agent: AgentId,
    strategy: WaitStrategy,
    idle: Duration,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    // The role's node, though no data goes over iceoryx2: it is how a second process for the
    // same role is refused (and how the supervisor's tools see the process), as over iceoryx2.
    let _seat = crate::open_node(run_id, &agent.name())?;
    let index = agent.index() as u8;
    let world = connect(&socket_path(run_id, "world"), index, "world", idle)?;
    let coordinator = match agent {
        AgentId::Pursuer(n) => Some(connect(
            &socket_path(run_id, "coordinator"),
            n,
            "coordinator",
            idle,
        )?),
        AgentId::Evader => None,
    };
    let mut ports = UdsAgentPorts {
        world,
        coordinator,
        pursuer: matches!(agent, AgentId::Pursuer(_)),
        strategy,
        frame_buf: Vec::new(),
    };
    lockstep(
        &mut ports,
        index,
        crate::agent::Patience { idle, team: None },
        decide,
    )
}

/// An agent's connections: the world's stream (observations in, each followed by its sensor
/// frame; commands out) and a pursuer's to the coordinator (team states in, messages out).
/// No fault tolerance: the world closing its stream mid-game is an error.
pub struct UdsAgentPorts {
    world: Conn,
    coordinator: Option<Conn>,
    pursuer: bool,
    strategy: WaitStrategy,
    frame_buf: Vec<u8>,
}

impl AgentOutbox for UdsAgentPorts {
    /// The connection is the hello.
    fn send_hello(
        &mut self,
        _: &WheelCommand,
        _: Option<&TeamMessage>,
    ) -> Result<(), TransportError> {
        Ok(())
    }

    fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError> {
        self.world.send(cmd)
    }

    fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
        let Some(c) = self.coordinator.as_mut() else {
            return Ok(());
        };
        match c.send(msg) {
            // The coordinator ends with the world, which does not wait for the team state:
            // the last team message may find it gone.
            Err(e) if peer_closed(&e) => {
                self.coordinator = None;
                Ok(())
            }
            sent => sent,
        }
    }
}

impl AgentPorts for UdsAgentPorts {
    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn AgentInbox,
    ) -> Result<WaitOutcome, TransportError> {
        while !inbox.ready() {
            let fds: Vec<BorrowedFd> = std::iter::once(self.world.fd())
                .chain(self.coordinator.as_ref().map(Conn::fd))
                .collect();
            let which = match wait_readable(&fds, self.strategy, until)? {
                Readable::Ready(which) => which,
                Readable::TimedOut => return Ok(WaitOutcome::TimedOut),
                Readable::Orphaned => return Ok(WaitOutcome::Orphaned),
            };
            drop(fds);
            if which.contains(&0) {
                let Some((obs, received, frame)) =
                    read_observation(&mut self.world, &mut self.frame_buf)?
                else {
                    return Err(io_err(
                        "receive",
                        "world",
                        "the world closed the connection",
                    ));
                };
                inbox.observation(obs, received);
                if let Some(f) = frame {
                    inbox.frame(f);
                }
            }
            if which.contains(&1) {
                if let Some(c) = self.coordinator.as_mut() {
                    match c.recv::<TeamState>() {
                        Ok(Some(s)) => inbox.team(s),
                        // The coordinator ends with the world: the game-over observation is
                        // on its way. (Closed with our last team message unread, its socket
                        // resets rather than ends.)
                        Ok(None) => {
                            self.coordinator = None;
                            inbox.team_closed();
                        }
                        Err(e) if peer_closed(&e) => {
                            self.coordinator = None;
                            inbox.team_closed();
                        }
                        Err(e) => return Err(e),
                    }
                }
            }
        }
        Ok(WaitOutcome::Ready)
    }

    fn has_team(&self) -> bool {
        self.pursuer
    }

    fn has_frames(&self) -> bool {
        true
    }

    fn says_hello(&self) -> bool {
        false
    }
}

/// The roles of the coordinator's socket: the pursuers' numbers.
pub fn pursuer_roles() -> Vec<u8> {
    (1..=N_PURSUERS as u8).collect()
}
