//! The doorbell: pegsim's own wake-up between the processes of one run over iceoryx2, a futex
//! on a word in shared memory instead of iceoryx2's event (`--wake bell`, the default).
//!
//! Why: iceoryx2 0.10's inter-process event wakes its listener with a Unix datagram (so that a
//! WaitSet can poll it), so every wake-up costs a socket's kernel path on top of the shared
//! memory the data travels in — the game benchmark measured it about 2.7× a plain futex
//! wake-up one way (17.5 against 6.5 µs) and three times its CPU, and a tick has several in a
//! row. And its shared "notified" flag beside the socket can leave a listener unwoken
//! (docs/bench-notes.md, "Lost wake-ups"). A futex cannot lose a wake-up: the receiver sleeps
//! only while the word still holds the value it read before it last looked at its data, and
//! the kernel checks that atomically.
//!
//! One file per run in `/dev/shm`, `<domain prefix>pegsim-<run>.bells`, one page: a header
//! line (magic, layout version) and then one 64-byte line per role of the run
//! ([`ProcessRole::ALL`] order), holding the role's sequence word (bumped by every ring), its
//! flags (game over), and the tally of the answers it waits for in a tick with how many it
//! expects ([`Bell::expect`], [`Bell::ring_answer`]: the world is rung once a tick, by the
//! command that completes it, not by each; a pursuer once, by the second of its observation
//! and team state). Any process of the run creates or opens it, in any order, like the run's
//! iceoryx2 services: created whole (written under a temporary name, then linked into place),
//! so that a file at that name which is not a whole doorbell page of this layout is refused
//! and never written to.
//!
//! Its life is its holders': every process that maps it holds a shared `flock` on it for as
//! long as it does (one mapping per file per process), and whoever finds no other holder —
//! the last process of the run to let go, or a cleaner after a crash
//! ([`crate::Domain::remove_run_bells`], [`crate::Domain::cleanup_abandoned_runs`]) — removes
//! it under an exclusive lock. A process killed with SIGKILL lets go with its descriptors, and
//! a process restarted while others hold the file finds the same words. A process that opens
//! the file while a cleaner removes it sees that the name no longer points at what it locked,
//! and opens again.
//!
//! The data still travels in iceoryx2 publish-subscribe samples: a ring only says "look at
//! your subscribers" (the sender publishes first, then rings). Clients in other languages use
//! iceoryx2's events instead (`--wake event`, chosen by `pegsim run` for a run with a user's
//! own `--agent`): a run uses one kind throughout.

use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use pegsim_interfaces::names::ProcessRole;

use crate::TransportError;

/// The size of a run's doorbell file: one page.
const FILE_BYTES: usize = 4096;

/// One cache line per role (the header is the first), so that a ring of one role never
/// contends with another role's.
const LINE: usize = 64;

/// The header's first word: "PGBL".
const MAGIC: u32 = u32::from_le_bytes(*b"PGBL");

/// The layout's version, the header's second word.
const LAYOUT: u32 = 2;

/// A role's flag: the game is over (the world tells the coordinator).
const GAME_OVER: u32 = 1;

/// The name of run `run_id`'s doorbell file in a domain of iceoryx2 prefix `prefix`.
pub fn file_name(prefix: &str, run_id: &str) -> String {
    format!("{prefix}pegsim-{run_id}.bells")
}

/// Where run `run_id`'s doorbell file of a domain of iceoryx2 prefix `prefix` is.
pub fn path(prefix: &str, run_id: &str) -> PathBuf {
    Path::new("/dev/shm").join(file_name(prefix, run_id))
}

/// The run whose doorbell file this is, if it is one of domain prefix `prefix`.
pub fn run_of_file<'n>(prefix: &str, name: &'n str) -> Option<&'n str> {
    name.strip_prefix(prefix)?
        .strip_prefix("pegsim-")?
        .strip_suffix(".bells")
}

/// A file mapped read-write and shared, unmapped on drop: the doorbell page here, and the
/// futex floor's message area in the benchmark (`pegsim-bench`).
pub struct SharedMap {
    base: NonNull<std::ffi::c_void>,
    len: usize,
}

// SAFETY: the mapping is plain shared memory; what is stored in it is reached through atomics
// ([`SharedMap::word`]) or through raw pointers whose users order their accesses.
unsafe impl Send for SharedMap {}
// SAFETY: as above.
unsafe impl Sync for SharedMap {}

impl SharedMap {
    /// Map the first `len` bytes of `file`, shared; refused if the file is shorter (touching
    /// a page past its end would be SIGBUS).
    pub fn map(file: &std::fs::File, len: usize) -> std::io::Result<SharedMap> {
        use nix::sys::mman::{mmap, MapFlags, ProtFlags};
        let have = file.metadata()?.len();
        if have < len as u64 {
            return Err(std::io::Error::other(format!(
                "the file has {have} bytes, {len} are to be mapped"
            )));
        }
        let size = std::num::NonZeroUsize::new(len)
            .ok_or_else(|| std::io::Error::other("cannot map 0 bytes"))?;
        // SAFETY: a new shared mapping of a file the caller opened; it is only reached through
        // `word` (atomically) and `as_ptr` (whose users order their accesses) while it lives.
        let base = unsafe {
            mmap(
                None,
                size,
                ProtFlags::PROT_READ | ProtFlags::PROT_WRITE,
                MapFlags::MAP_SHARED,
                file,
                0,
            )
        }
        .map_err(std::io::Error::from)?;
        Ok(SharedMap { base, len })
    }

    /// The 32-bit word at byte `offset` (a multiple of 4, inside the mapping).
    pub fn word(&self, offset: usize) -> &AtomicU32 {
        // SAFETY: `AtomicU32` is 4 bytes, aligned to 4, valid for any bit pattern.
        unsafe { &*self.at(offset, 4).cast::<AtomicU32>() }
    }

    /// The 64-bit word at byte `offset` (a multiple of 8, inside the mapping).
    pub fn word64(&self, offset: usize) -> &AtomicU64 {
        // SAFETY: `AtomicU64` is 8 bytes, aligned to 8, valid for any bit pattern.
        unsafe { &*self.at(offset, 8).cast::<AtomicU64>() }
    }

    /// The address of the `size`-byte word at byte `offset`, checked to be inside the mapping
    /// and aligned to `size` (the base is page-aligned). Every process touches such a word
    /// atomically only.
    fn at(&self, offset: usize, size: usize) -> *const u8 {
        assert!(
            offset.is_multiple_of(size)
                && offset.checked_add(size).is_some_and(|end| end <= self.len),
            "word {offset} ({size} bytes) of {}",
            self.len
        );
        // SAFETY: inside the mapping (checked above).
        unsafe { self.base.as_ptr().cast::<u8>().add(offset) }
    }

    /// The first byte of the mapping.
    pub fn as_ptr(&self) -> *mut u8 {
        self.base.as_ptr().cast()
    }

    /// How many bytes are mapped.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is mapped (never: a mapping has at least one byte).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl Drop for SharedMap {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `SharedMap::map`, unmapped once.
        let _ = unsafe { nix::sys::mman::munmap(self.base, self.len) };
    }
}

/// `FUTEX_WAIT` on `word` while it holds `seen`, at most `timeout`. Returns at once if it
/// holds another value; may return early (a signal). Not `FUTEX_PRIVATE`: the word is shared
/// between processes.
pub fn futex_wait(word: &AtomicU32, seen: u32, timeout: Duration) {
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: `word` is a valid, aligned u32 (in a shared mapping); the kernel reads it and the
    // timespec only. Its errors (EAGAIN: the word moved on; EINTR; ETIMEDOUT) all mean "look
    // at the word again".
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            seen,
            &ts as *const libc::timespec,
        );
    }
}

/// `FUTEX_WAKE` up to `waiters` sleepers of `word`; waking nobody is not an error.
pub fn futex_wake(word: &AtomicU32, waiters: i32) {
    // SAFETY: as in `futex_wait`; the kernel only uses the address.
    unsafe {
        libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, waiters);
    }
}

/// A run's doorbell file, mapped, with this process's shared lock on it.
struct Mapping {
    map: SharedMap,
    /// Holds the shared lock while the mapping lives.
    file: std::fs::File,
    path: PathBuf,
}

/// Every doorbell file this process has mapped: one mapping, and so one lock, per file.
static MAPPINGS: std::sync::Mutex<Vec<(PathBuf, std::sync::Weak<Mapping>)>> =
    std::sync::Mutex::new(Vec::new());

/// How long an open waits for a file another process is creating or removing.
const OPEN_PATIENCE: Duration = Duration::from_secs(5);

/// This process's mapping of the doorbell file at `path`, made (and the file created) if it
/// has none.
fn mapping(path: &Path) -> Result<Arc<Mapping>, TransportError> {
    let mut open = MAPPINGS.lock().unwrap_or_else(|e| e.into_inner());
    open.retain(|(_, m)| m.strong_count() > 0);
    if let Some(m) = open
        .iter()
        .find(|(p, _)| p == path)
        .and_then(|(_, m)| m.upgrade())
    {
        return Ok(m);
    }
    let m = Arc::new(Mapping::open(path)?);
    open.push((path.to_path_buf(), Arc::downgrade(&m)));
    Ok(m)
}

/// `flock(file, how)`; `Err` if it would block (with `LOCK_NB`) or failed.
fn flock(file: &std::fs::File, how: libc::c_int) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid descriptor owned by `file` for the call.
    match unsafe { libc::flock(file.as_raw_fd(), how) } {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}

/// Whether `path` still names the file `file` has open (not removed, not replaced).
fn still_named(file: &std::fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::symlink_metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Open the existing file at `path` read-write, not following a symbolic link.
fn open_existing(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
}

/// Put a whole, fresh doorbell page at `path` unless a file is there already: written under
/// a temporary name, then linked into place, so that no process ever opens a half-made one.
fn create_whole(path: &Path) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut temp = path.as_os_str().to_owned();
    temp.push(format!(".{}.new", std::process::id()));
    let temp = PathBuf::from(temp);
    // One left by a killed process that had this pid is stale (this process makes its pages
    // one at a time, under `MAPPINGS`).
    let _ = std::fs::remove_file(&temp);
    let mut page = vec![0u8; FILE_BYTES];
    page[..4].copy_from_slice(&MAGIC.to_le_bytes());
    page[4..8].copy_from_slice(&LAYOUT.to_le_bytes());
    let written = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&temp)
        .and_then(|mut f| f.write_all(&page));
    let linked = written.and_then(|()| match std::fs::hard_link(&temp, path) {
        // Another process made it first: theirs is the one.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        other => other,
    });
    let _ = std::fs::remove_file(&temp);
    linked
}

impl Mapping {
    /// Open the file at `path` (creating it whole if it is not there), lock it shared and map
    /// it; refuses a file that is not a doorbell page of this layout (and changes nothing in
    /// it).
    fn open(path: &Path) -> Result<Mapping, TransportError> {
        let what = path.display().to_string();
        let io = |e: std::io::Error| TransportError::io("open the doorbell file", &what, e);
        let refused = |reason: String| TransportError::Refused {
            service: what.clone(),
            reason,
        };
        let until = std::time::Instant::now() + OPEN_PATIENCE;
        let file = loop {
            let file = match open_existing(path) {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    create_whole(path).map_err(io)?;
                    continue;
                }
                Err(e) => return Err(io(e)),
            };
            // A cleaner holds the lock exclusively only to remove the file.
            flock(&file, libc::LOCK_SH).map_err(io)?;
            if still_named(&file, path) {
                break file;
            }
            // Removed (or replaced) between the open and the lock: open what is there now.
            if std::time::Instant::now() >= until {
                return Err(io(std::io::Error::other(
                    "the file kept being removed while it was opened",
                )));
            }
        };
        let len = file.metadata().map_err(io)?.len();
        if len != FILE_BYTES as u64 {
            return Err(refused(format!(
                "not a pegsim doorbell file: {len} bytes, a doorbell file has {FILE_BYTES}; \
                 remove it if no run of this name is alive"
            )));
        }
        let map = SharedMap::map(&file, FILE_BYTES)
            .map_err(|e| TransportError::io("map the doorbell file", &what, e))?;
        // Checked before it becomes a `Mapping`: a refused file is not this process's to
        // remove when it lets go.
        match map.word(0).load(Ordering::Acquire) {
            MAGIC => {}
            other => {
                return Err(refused(format!(
                    "not a pegsim doorbell file (its first word is {other:#x})"
                )))
            }
        }
        match map.word(4).load(Ordering::Acquire) {
            LAYOUT => Ok(Mapping {
                map,
                file,
                path: path.to_path_buf(),
            }),
            v => Err(refused(format!(
                "a doorbell file of layout {v}; this pegsim reads layout {LAYOUT} \
                 (a run of another pegsim version?)"
            ))),
        }
    }

    /// The word at `offset` of line `line`.
    fn word(&self, line: usize, offset: usize) -> &AtomicU32 {
        debug_assert!(offset + 4 <= LINE);
        self.map.word(line * LINE + offset)
    }

    /// The 64-bit word at `offset` of line `line`.
    fn word64(&self, line: usize, offset: usize) -> &AtomicU64 {
        debug_assert!(offset + 8 <= LINE);
        self.map.word64(line * LINE + offset)
    }
}

impl Drop for Mapping {
    /// The last holder of the file removes it (an exclusive lock is had only when no other
    /// process holds the shared one).
    fn drop(&mut self) {
        if flock(&self.file, libc::LOCK_EX | libc::LOCK_NB).is_ok()
            && still_named(&self.file, &self.path)
        {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Remove the doorbell file at `path` if no process holds it (a run that is over, or whose
/// processes all died). Returns whether it was removed.
pub fn remove_if_unheld(path: &Path) -> bool {
    let Ok(file) = open_existing(path) else {
        return false;
    };
    flock(&file, libc::LOCK_EX | libc::LOCK_NB).is_ok()
        && still_named(&file, path)
        && std::fs::remove_file(path).is_ok()
}

/// The line of node role `role` in a doorbell file (at `path`, for the error).
fn line_of(role: &str, path: &Path) -> Result<usize, TransportError> {
    ProcessRole::ALL
        .iter()
        .position(|r| r.node_role() == role)
        .map(|index| 1 + index)
        .ok_or_else(|| TransportError::Refused {
            service: path.display().to_string(),
            reason: format!("{role:?} is not a role of a run, so it has no doorbell"),
        })
}

/// One role's doorbell of one run: ring it (a sender) or wait on it (the role's own process).
/// Cheap to clone; every clone shares the one mapping.
#[derive(Clone)]
pub struct Bell {
    mapping: Arc<Mapping>,
    line: usize,
    role: String,
}

impl std::fmt::Debug for Bell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bell")
            .field("file", &self.mapping.path)
            .field("role", &self.role)
            .finish()
    }
}

impl Bell {
    /// The doorbell of node role `role` (`world`, `coordinator`, `p1`..`p3`, `evader`) of run
    /// `run_id` in the domain of iceoryx2 prefix `prefix`, the file created if it is not there.
    pub fn open(prefix: &str, run_id: &str, role: &str) -> Result<Bell, TransportError> {
        Bell::open_at(&path(prefix, run_id), role)
    }

    /// As [`Bell::open`], the file at `path`.
    pub fn open_at(path: &Path, role: &str) -> Result<Bell, TransportError> {
        let line = line_of(role, path)?;
        Ok(Bell {
            mapping: mapping(path)?,
            line,
            role: role.to_string(),
        })
    }

    /// The same file's doorbell of another role (one mapping per process).
    pub fn of(&self, role: &str) -> Result<Bell, TransportError> {
        Ok(Bell {
            line: line_of(role, &self.mapping.path)?,
            mapping: Arc::clone(&self.mapping),
            role: role.to_string(),
        })
    }

    /// The role this doorbell wakes.
    pub fn role(&self) -> &str {
        &self.role
    }

    fn seq_word(&self) -> &AtomicU32 {
        self.mapping.word(self.line, 0)
    }

    fn flags_word(&self) -> &AtomicU32 {
        self.mapping.word(self.line, 4)
    }

    /// The tally of a tick's answers ([`Bell::expect`]): the tick (its low 32 bits) in the
    /// high half, how many answers have come in the low half.
    fn tally_word(&self) -> &AtomicU64 {
        self.mapping.word64(self.line, 8)
    }

    fn expected_word(&self) -> &AtomicU32 {
        self.mapping.word(self.line, 16)
    }

    /// (The waiter, before it sends what is answered) Expect `answers` answers for `tick`:
    /// [`Bell::ring_answer`] rings only for the one that completes them, so the waiter is
    /// woken once when they are all in, not once per answer.
    ///
    /// A tally of an older tick is reset; one of `tick` (answers that came early) or of a
    /// newer tick (the waiter is behind) is kept, so that no answer is ever dropped from its
    /// tick's count: an answer is either counted in its tick's tally or rings on its own
    /// (see [`Bell::ring_answer`]), and a waiter is never left short of the ring that
    /// completes what it holds.
    pub fn expect(&self, tick: u64, answers: u32) {
        self.expected_word().store(answers, Ordering::SeqCst);
        let tally = self.tally_word();
        let mut seen = tally.load(Ordering::SeqCst);
        while newer(tick as u32, (seen >> 32) as u32) {
            let fresh = tally_of(tick, 0);
            match tally.compare_exchange_weak(seen, fresh, Ordering::SeqCst, Ordering::SeqCst) {
                Ok(_) => break,
                Err(now) => seen = now,
            }
        }
    }

    /// (The waiter, when it starts) Expect nothing: every answer rings until the next
    /// [`Bell::expect`] (what a process that died had expected is not its successor's).
    pub fn expect_nothing(&self) {
        self.expected_word().store(0, Ordering::SeqCst);
    }

    /// (A sender, after publishing its answer for `tick`) Count the answer and ring if it
    /// completes the tick's expected answers. An answer for a tick newer than the one tallied
    /// (early: its waiter has not said it expects it yet — a peer that moved on without it,
    /// a restarted world resending) starts that tick's tally and rings; any other (a
    /// hello, a late answer) rings without counting: the waiter should look at it at once.
    pub fn ring_answer(&self, tick: u64) {
        if tick == pegsim_interfaces::HELLO_TICK {
            return self.ring();
        }
        let tally = self.tally_word();
        let mut seen = tally.load(Ordering::SeqCst);
        let counted = loop {
            let tallied = (seen >> 32) as u32;
            let (next, early) = if tallied == tick as u32 {
                (seen + 1, false)
            } else if newer(tick as u32, tallied) {
                (tally_of(tick, 1), true)
            } else {
                return self.ring();
            };
            match tally.compare_exchange_weak(seen, next, Ordering::SeqCst, Ordering::SeqCst) {
                Ok(_) if early => return self.ring(),
                Ok(_) => break next,
                Err(now) => seen = now,
            }
        };
        let count = (counted & u64::from(u32::MAX)) as u32;
        if count >= self.expected_word().load(Ordering::SeqCst) {
            self.ring();
        }
    }

    /// The sequence word now: a waiter reads it before it looks at its data, then sleeps
    /// only while it still holds this value ([`Bell::wait`]).
    pub fn seq(&self) -> u32 {
        self.seq_word().load(Ordering::SeqCst)
    }

    /// Ring: bump the sequence word and wake whoever sleeps on it. Call it after publishing
    /// what the role should look at.
    ///
    /// It always makes the `FUTEX_WAKE` call (about a microsecond when nobody sleeps) rather
    /// than keep a count of sleepers: the call is also the barrier that orders the bump
    /// before any later sleep, and a protocol without a sleeper count is one other languages
    /// can follow with a plain increment.
    pub fn ring(&self) {
        let word = self.seq_word();
        word.fetch_add(1, Ordering::SeqCst);
        futex_wake(word, i32::MAX);
    }

    /// Mark the game over for this role, then ring.
    pub fn ring_game_over(&self) {
        self.flags_word().fetch_or(GAME_OVER, Ordering::SeqCst);
        self.ring();
    }

    /// Whether the game is over for this role ([`Bell::ring_game_over`]), taking the mark:
    /// like iceoryx2's event it is said once, to the process that waits then. (A mark left
    /// for a process that is gone — the world ended on a fault, its coordinator restarted —
    /// is cleared by the next waiter of the role when it starts: [`Bell::clear_game_over`].)
    pub fn take_game_over(&self) -> bool {
        self.flags_word().fetch_and(!GAME_OVER, Ordering::SeqCst) & GAME_OVER != 0
    }

    /// Clear this role's game-over mark (its waiter, when it starts).
    pub fn clear_game_over(&self) {
        self.flags_word().fetch_and(!GAME_OVER, Ordering::SeqCst);
    }

    /// Sleep while the sequence word holds `seen`, at most `timeout`. Returns at once if it
    /// has moved on already (a ring after `seen` was read is never slept through); may
    /// return early (a signal). Read [`Bell::seq`] after to tell a ring from a timeout.
    pub fn wait(&self, seen: u32, timeout: Duration) {
        futex_wait(self.seq_word(), seen, timeout);
    }
}

/// The tally word of `count` answers to `tick`: the tick's low 32 bits in the high half.
fn tally_of(tick: u64, count: u32) -> u64 {
    (u64::from(tick as u32) << 32) | u64::from(count)
}

/// Whether tick `a` comes after tick `b`, both taken modulo 2^32 as the tally keeps them
/// (a game is far shorter than 2^31 ticks).
fn newer(a: u32, b: u32) -> bool {
    (1..1 << 31).contains(&a.wrapping_sub(b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    fn scratch(name: &str) -> PathBuf {
        let path = std::env::temp_dir().join(format!("{name}-{}.bells", std::process::id()));
        let _ = std::fs::remove_file(&path);
        path
    }

    #[test]
    fn a_ring_before_the_wait_is_never_slept_through() {
        let path = scratch("ring-before");
        let world = Bell::open_at(&path, "world").expect("open");
        let agent_side = Bell::open_at(&path, "world").expect("open again");
        let seen = world.seq();
        agent_side.ring();
        let started = Instant::now();
        world.wait(seen, Duration::from_secs(5));
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "slept through a ring"
        );
        assert_ne!(world.seq(), seen);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_ring_from_another_thread_wakes_a_sleeper_and_roles_are_apart() {
        let path = scratch("ring-wakes");
        let world = Bell::open_at(&path, "world").expect("open");
        let coordinator = world.of("coordinator").expect("coordinator");
        let seen = world.seq();
        let ringer = Bell::open_at(&path, "world").expect("open");
        let (tx, rx) = std::sync::mpsc::channel();
        let t = std::thread::spawn(move || {
            // Ring once the sleeper is asleep (or about to be: either way it must wake).
            rx.recv().expect("go");
            ringer.ring();
        });
        tx.send(()).expect("go");
        let deadline = Instant::now() + Duration::from_secs(10);
        while world.seq() == seen && Instant::now() < deadline {
            world.wait(seen, Duration::from_secs(1));
        }
        t.join().expect("ringer");
        assert_ne!(world.seq(), seen, "never woken");
        assert_eq!(coordinator.seq(), 0, "another role's word moved");
        assert!(!coordinator.take_game_over());
        coordinator.ring_game_over();
        assert!(!world.take_game_over(), "another role's mark");
        assert!(coordinator.take_game_over());
        assert!(!coordinator.take_game_over(), "a mark is taken once");
        coordinator.ring_game_over();
        coordinator.clear_game_over();
        assert!(!coordinator.take_game_over(), "cleared");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_file_that_is_not_a_doorbell_file_is_refused_and_left_as_it_was() {
        let path = scratch("foreign");
        std::fs::write(&path, b"someone else's data").expect("write");
        match Bell::open_at(&path, "world") {
            Err(TransportError::Refused { reason, .. }) => {
                assert!(reason.contains("not a pegsim doorbell file"), "{reason}")
            }
            other => panic!("accepted: {other:?}"),
        }
        assert_eq!(std::fs::read(&path).expect("read"), b"someone else's data");
        let mut page = vec![0u8; FILE_BYTES];
        page[..4].copy_from_slice(b"ABCD");
        std::fs::write(&path, &page).expect("write");
        assert!(Bell::open_at(&path, "world").is_err());
        page[..4].copy_from_slice(&MAGIC.to_le_bytes());
        page[4..8].copy_from_slice(&7u32.to_le_bytes());
        std::fs::write(&path, &page).expect("write");
        match Bell::open_at(&path, "world") {
            Err(TransportError::Refused { reason, .. }) => assert!(reason.contains("layout 7")),
            other => panic!("accepted: {other:?}"),
        }
        // Empty, or a page of zeros (a file being made by hand, or torn): refused, untouched.
        for bytes in [0, FILE_BYTES] {
            std::fs::write(&path, vec![0u8; bytes]).expect("write");
            assert!(Bell::open_at(&path, "world").is_err(), "{bytes} zero bytes");
            assert_eq!(std::fs::read(&path).expect("read"), vec![0u8; bytes]);
        }
        let role = scratch("role");
        assert!(Bell::open_at(&role, "pilot").is_err());
        assert!(!role.exists(), "a refused role made a file");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn the_last_holder_removes_the_file_and_a_cleaner_only_an_unheld_one() {
        let path = scratch("holders");
        let world = Bell::open_at(&path, "world").expect("open");
        let evader = Bell::open_at(&path, "evader").expect("open");
        assert!(path.exists());
        // Another open file (as another process's would be) cannot take it from a holder.
        assert!(!remove_if_unheld(&path), "removed while held");
        drop(world);
        assert!(
            path.exists(),
            "removed while the evader's bell still held it"
        );
        drop(evader);
        assert!(!path.exists(), "the last holder left it");
        // Left by a crash (nobody holds it): the cleaner removes it.
        create_whole(&path).expect("create");
        assert!(remove_if_unheld(&path));
        assert!(!path.exists());
        // Opened again after a removal: a fresh, whole page.
        let again = Bell::open_at(&path, "world").expect("reopen");
        assert_eq!(again.seq(), 0);
        drop(again);
        assert!(!path.exists());
    }

    /// Whether an answer to `tick` rings `bell` (its sequence word moves).
    fn answer_rings(bell: &Bell, tick: u64) -> bool {
        let before = bell.seq();
        bell.ring_answer(tick);
        bell.seq() != before
    }

    #[test]
    fn only_the_answer_that_completes_a_tick_rings_and_any_other_always_does() {
        let path = scratch("answers");
        let world = Bell::open_at(&path, "world").expect("open");
        world.expect(7, 3);
        assert!(!answer_rings(&world, 7), "the first of three rang");
        assert!(!answer_rings(&world, 7), "the second of three rang");
        assert!(answer_rings(&world, 7), "the third did not ring");
        assert!(
            answer_rings(&world, 7),
            "one more than expected must be looked at"
        );
        assert!(answer_rings(&world, 6), "a late answer must be looked at");
        assert!(answer_rings(&world, u64::MAX), "a hello must be looked at");
        // The next tick starts its own tally.
        world.expect(8, 1);
        assert!(answer_rings(&world, 8));
        world.expect(9, 0);
        assert!(
            answer_rings(&world, 9),
            "nothing expected: any answer rings"
        );
        drop(world);
        assert!(!path.exists());
    }

    /// A pursuer waits for two inputs a tick (its observation, the team state); one of them
    /// may come before the pursuer has said it expects the tick (a peer that moved on without
    /// it): that one rings, and still counts once the pursuer expects the tick, so that the
    /// other completes it — none lost, none in vain.
    #[test]
    fn an_answer_before_its_tick_is_expected_rings_and_stays_counted() {
        let path = scratch("early");
        let pursuer = Bell::open_at(&path, "p1").expect("open");
        pursuer.expect(4, 2);
        assert!(!answer_rings(&pursuer, 4));
        assert!(answer_rings(&pursuer, 4), "tick 4 complete");
        // The team state for tick 5 comes while the pursuer still decides tick 4.
        assert!(answer_rings(&pursuer, 5), "an early answer rings");
        pursuer.expect(5, 2);
        assert!(
            answer_rings(&pursuer, 5),
            "the early answer was forgotten: the second of two did not ring"
        );
        // A pursuer behind the game (the world moved on without it): inputs of
        // tick 8 come while it still expects 6. They ring and are tallied for 8; the pursuer's
        // expectation of 7 keeps that tally, so the late inputs of 7 ring on their own, and
        // when it expects 8 the second input of 8 completes the two.
        pursuer.expect(6, 2);
        assert!(answer_rings(&pursuer, 8), "an early answer rings");
        assert!(answer_rings(&pursuer, 6), "late now: 8 is tallied");
        pursuer.expect(7, 2);
        assert!(answer_rings(&pursuer, 7), "7 is behind the tally");
        pursuer.expect(8, 2);
        assert!(answer_rings(&pursuer, 8), "the count of 8 was lost");
        // A successor expects nothing of what its predecessor did.
        pursuer.expect_nothing();
        assert!(answer_rings(&pursuer, 8));
        assert!(answer_rings(&pursuer, 9));
        // Ticks are compared modulo 2^32: 2^32 − 1 comes before 2^32.
        pursuer.expect((1 << 32) - 1, 2);
        assert!(answer_rings(&pursuer, 1 << 32), "early across the wrap");
        pursuer.expect(1 << 32, 2);
        assert!(answer_rings(&pursuer, 1 << 32));
        drop(pursuer);
        assert!(!path.exists());
    }

    #[test]
    fn file_names_name_their_run() {
        let name = file_name("iox2_", "r-1");
        assert_eq!(run_of_file("iox2_", &name), Some("r-1"));
        assert_eq!(run_of_file("lab_", &name), None);
        assert_eq!(run_of_file("iox2_", "iox2_pegsim-r-1.service"), None);
    }
}
