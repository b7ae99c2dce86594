//! The recording: an append-only file of one header and one checksummed frame per tick.
//!
//! Layout (all integers little-endian):
//! - magic `b"PGSMREC1"` (8 bytes), format version (u32), header length (u32), the header
//!   encoded through `pegsim_interfaces::codec::encode`, CRC-32 of those header bytes (u32);
//! - then per tick: payload length (u32), the [`Frame`] encoded through `codec::encode`,
//!   CRC-32 of the payload (u32).
//!
//! A reader recovers every whole frame of a torn file (a crash mid-write leaves a short tail)
//! and says where it stopped; a complete frame whose checksum or contents are wrong is an
//! error naming its tick, never a silently wrong game.

use pegsim_interfaces::codec;
use serde::{Deserialize, Serialize};

use crate::world::Frame;

/// File magic.
pub const MAGIC: &[u8; 8] = b"PGSMREC1";
/// Format version written by this build.
pub const FORMAT_VERSION: u32 = 1;

/// What a recording says about its game.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// The scenario as TOML (replays validate it again).
    pub scenario_toml: String,
    /// The game seed.
    pub seed: u64,
    /// Writer build, e.g. `pegsim 0.1.0`.
    pub build: String,
}

/// Where a torn file stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TornTail {
    /// Byte offset of the first byte not read (the end of the last whole frame).
    pub offset: u64,
    /// Bytes after it that were dropped.
    pub dropped_bytes: u64,
}

/// A recording read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The header.
    pub header: Header,
    /// Every whole frame, in tick order.
    pub frames: Vec<Frame>,
    /// Set when the file ended inside a frame.
    pub torn: Option<TornTail>,
}

/// Largest header the reader accepts (bytes). A scenario is a few kilobytes; anything near this
/// is a corrupt length field, and refusing it keeps a damaged file from being read as a header.
pub const MAX_HEADER_BYTES: u32 = 16 * 1024 * 1024;
/// Largest frame payload the writer writes and the reader accepts (bytes). A frame is a few
/// kilobytes (four memory blocks at most); the writer refuses bigger ones so that every file it
/// writes reads back.
pub const MAX_FRAME_BYTES: u32 = 16 * 1024 * 1024;

/// Path label used in errors when reading from a byte slice.
const MEMORY_LABEL: &str = "<memory>";
/// Path label used in errors of a [`Recorder`] built on a bare writer.
const WRITER_LABEL: &str = "<writer>";
/// Bytes before the header: magic, format version, header length.
const PREFIX_BYTES: usize = 8 + 4 + 4;
/// Bytes of a length prefix or a CRC.
const WORD_BYTES: usize = 4;

/// Why a recording could not be written or read. Every variant names the file (or `<memory>` /
/// `<writer>`), and frame errors name the tick and byte offset, so a user can find the spot.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The operating system refused a read, write, create or flush.
    #[error("recording {path}: I/O error: {source}")]
    Io {
        /// The file.
        path: String,
        /// What kind of failure (not found, permission denied, disk full…), for callers that
        /// decide on it.
        kind: std::io::ErrorKind,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// An earlier write failed part-way, so the file may end in a partial frame; the recorder
    /// refuses to append after it (a reader would stop at the torn frame anyway).
    #[error("recording {path}: an earlier write failed; refusing to append after {frames} frames")]
    AfterFailedWrite {
        /// The file.
        path: String,
        /// Whole frames written before the failure.
        frames: u64,
    },
    /// The file already exists; a recorder never overwrites a recording.
    #[error("recording {path} already exists; refusing to overwrite it")]
    Exists {
        /// The file.
        path: String,
    },
    /// The file does not start with the magic, or ends before its header does.
    #[error("{path} is not a pegsim recording (wrong magic, or the file ends inside its header)")]
    NotARecording {
        /// The file.
        path: String,
    },
    /// The file was written in a format version this build cannot read.
    #[error("recording {path} has format version {found}; this build reads version {supported}")]
    UnsupportedVersion {
        /// The file.
        path: String,
        /// Version in the file.
        found: u32,
        /// Version this build reads and writes.
        supported: u32,
    },
    /// The header is complete but wrong: checksum, size, contents or version mismatch.
    #[error("recording {path}: bad header: {reason}")]
    BadHeader {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A complete frame is wrong (checksum, contents, tick or size), or a frame handed to the
    /// recorder would make such a frame.
    #[error("recording {path}: bad frame for tick {tick} at byte offset {offset}: {reason}")]
    DamagedFrame {
        /// The file.
        path: String,
        /// The tick the frame should hold (previous frame's tick + 1; 0 for the first frame).
        tick: u64,
        /// Byte offset of the frame's length prefix.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
}

fn io_error(path: &str, error: std::io::Error) -> RecordingError {
    RecordingError::Io {
        path: path.to_owned(),
        kind: error.kind(),
        source: error,
    }
}

/// The header's own version must match the prefix this build writes, or the file would be
/// refused by every reader (including this one).
fn check_header_version(header: &Header, path: &str) -> Result<(), RecordingError> {
    if header.format_version != FORMAT_VERSION {
        return Err(RecordingError::BadHeader {
            path: path.to_owned(),
            reason: format!(
                "header.format_version is {}, but this build writes version {FORMAT_VERSION}",
                header.format_version
            ),
        });
    }
    Ok(())
}

/// Writes a recording: the header on construction, then one frame per tick.
///
/// Each frame goes to the writer in one `write_all`, so a crash leaves at most one partial
/// frame at the end, which [`read_file`] recovers from. After a failed write the recorder
/// refuses further frames: appending after a partial frame would turn a recoverable torn tail
/// into a damaged frame in the middle of the file.
#[derive(Debug)]
pub struct Recorder<W: std::io::Write> {
    writer: W,
    path: String,
    /// Bytes written so far (the offset of the next frame), for error messages.
    offset: u64,
    frames: u64,
    failed: bool,
}

impl<W: std::io::Write> Recorder<W> {
    /// Start a recording on `writer`: writes magic, version and `header`.
    ///
    /// `header.format_version` must be [`FORMAT_VERSION`] (else [`RecordingError::BadHeader`]).
    /// Errors name the file `<writer>`; use [`Recorder::create`] for a named file.
    pub fn new(writer: W, header: &Header) -> Result<Self, RecordingError> {
        Self::with_label(writer, header, WRITER_LABEL.to_owned())
    }

    fn with_label(mut writer: W, header: &Header, path: String) -> Result<Self, RecordingError> {
        check_header_version(header, &path)?;
        let body = codec::encode(header).map_err(|e| RecordingError::BadHeader {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let len = u32::try_from(body.len())
            .ok()
            .filter(|&len| len <= MAX_HEADER_BYTES)
            .ok_or_else(|| RecordingError::BadHeader {
                path: path.clone(),
                reason: format!(
                    "encoded header is {} B, more than the {MAX_HEADER_BYTES} B limit",
                    body.len()
                ),
            })?;
        let mut bytes = Vec::with_capacity(PREFIX_BYTES + body.len() + WORD_BYTES);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&len.to_le_bytes());
        bytes.extend_from_slice(&body);
        bytes.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        writer.write_all(&bytes).map_err(|e| io_error(&path, e))?;
        Ok(Recorder {
            writer,
            path,
            offset: bytes.len() as u64,
            frames: 0,
            failed: false,
        })
    }

    /// Append the frame of the next tick.
    ///
    /// `frame.tick` must be [`Recorder::frames_written`] (ticks start at 0 and go up by one),
    /// and its encoding at most [`MAX_FRAME_BYTES`]; otherwise [`RecordingError::DamagedFrame`],
    /// because the reader would refuse such a frame. Nothing is written in that case.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        if self.failed {
            return Err(RecordingError::AfterFailedWrite {
                path: self.path.clone(),
                frames: self.frames,
            });
        }
        let expected = self.frames;
        let damaged = |reason: String| RecordingError::DamagedFrame {
            path: self.path.clone(),
            tick: expected,
            offset: self.offset,
            reason,
        };
        if frame.tick != expected {
            return Err(damaged(format!(
                "refusing to write a frame holding tick {}",
                frame.tick
            )));
        }
        let payload =
            codec::encode(frame).map_err(|e| damaged(format!("cannot encode the frame: {e}")))?;
        let len = u32::try_from(payload.len())
            .ok()
            .filter(|&len| len <= MAX_FRAME_BYTES)
            .ok_or_else(|| {
                damaged(format!(
                    "encoded frame is {} B, more than the {MAX_FRAME_BYTES} B limit",
                    payload.len()
                ))
            })?;
        let mut record = Vec::with_capacity(WORD_BYTES + payload.len() + WORD_BYTES);
        record.extend_from_slice(&len.to_le_bytes());
        record.extend_from_slice(&payload);
        record.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        if let Err(e) = self.writer.write_all(&record) {
            self.failed = true;
            return Err(io_error(&self.path, e));
        }
        self.offset += record.len() as u64;
        self.frames += 1;
        Ok(())
    }

    /// Flush buffered frames to the writer (for a file: to the operating system, not `fsync`).
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        if let Err(e) = self.writer.flush() {
            // A generic writer may have written part of its buffer: treat it like a failed write.
            self.failed = true;
            return Err(io_error(&self.path, e));
        }
        Ok(())
    }

    /// Frames written so far (also the tick the next frame must hold).
    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    /// Flush and hand back the writer.
    pub fn into_inner(mut self) -> Result<W, RecordingError> {
        self.flush()?;
        Ok(self.writer)
    }
}

// Not in the generic impl: there `Recorder::create(..)` could not infer `W`.
impl Recorder<std::io::BufWriter<std::fs::File>> {
    /// Create a new recording file at `path` and write its header.
    ///
    /// Refuses to overwrite: an existing file gives [`RecordingError::Exists`] and is left
    /// untouched (the check and the creation are one atomic `create_new`). The header is
    /// flushed at once, so even a crash before the first frame leaves a readable recording.
    /// If writing the header fails, the new file is removed again.
    pub fn create(path: &std::path::Path, header: &Header) -> Result<Self, RecordingError> {
        let label = path.display().to_string();
        // Check before creating, so that a bad header leaves no empty file behind.
        check_header_version(header, &label)?;
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| {
                if e.kind() == std::io::ErrorKind::AlreadyExists {
                    RecordingError::Exists {
                        path: label.clone(),
                    }
                } else {
                    io_error(&label, e)
                }
            })?;
        let started = Recorder::with_label(std::io::BufWriter::new(file), header, label)
            .and_then(|mut recorder| recorder.flush().map(|()| recorder));
        if started.is_err() {
            // The file is ours (create_new) and holds no complete header: not a recording.
            let _ = std::fs::remove_file(path);
        }
        started
    }
}

impl Recorder<std::io::BufWriter<std::fs::File>> {
    /// Reopen an existing recording to append to it (a restarted world): read it, cut off a
    /// torn tail (the partial frame a crash left, which no reader uses), and continue after the
    /// last whole frame. A damaged file is refused, never appended to.
    pub fn resume(path: &std::path::Path) -> Result<(Recording, Self), RecordingError> {
        let label = path.display().to_string();
        let recording = read_file(path)?;
        let end = match recording.torn {
            Some(t) => t.offset,
            None => std::fs::metadata(path)
                .map_err(|e| io_error(&label, e))?
                .len(),
        };
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io_error(&label, e))?;
        file.set_len(end).map_err(|e| io_error(&label, e))?;
        let mut file = file;
        std::io::Seek::seek(&mut file, std::io::SeekFrom::Start(end))
            .map_err(|e| io_error(&label, e))?;
        let recorder = Recorder {
            writer: std::io::BufWriter::new(file),
            path: label,
            offset: end,
            frames: recording.frames.len() as u64,
            failed: false,
        };
        Ok((recording, recorder))
    }
}

/// Little-endian u32 at `pos`, or `None` if the bytes end first.
fn u32_at(bytes: &[u8], pos: usize) -> Option<u32> {
    let end = pos.checked_add(WORD_BYTES)?;
    let word: [u8; WORD_BYTES] = bytes.get(pos..end)?.try_into().ok()?;
    Some(u32::from_le_bytes(word))
}

/// Read a recording held in memory; errors name the file `<memory>`.
pub fn read_bytes(bytes: &[u8]) -> Result<Recording, RecordingError> {
    parse(bytes, MEMORY_LABEL)
}

/// Read a recording file.
///
/// A file that ends inside a frame (a crash mid-write) is not an error: every whole frame is
/// returned and [`Recording::torn`] says where reading stopped. A complete frame that is wrong
/// is [`RecordingError::DamagedFrame`]. The whole file is read into memory; the frames it
/// returns take about as much anyway.
pub fn read_file(path: &std::path::Path) -> Result<Recording, RecordingError> {
    let label = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| io_error(&label, e))?;
    parse(&bytes, &label)
}

/// Parse the header; returns it and the offset of the first frame.
fn parse_header(bytes: &[u8], path: &str) -> Result<(Header, usize), RecordingError> {
    let not_a_recording = || RecordingError::NotARecording {
        path: path.to_owned(),
    };
    let bad = |reason: String| RecordingError::BadHeader {
        path: path.to_owned(),
        reason,
    };
    if bytes.get(..MAGIC.len()) != Some(&MAGIC[..]) {
        return Err(not_a_recording());
    }
    let version = u32_at(bytes, MAGIC.len()).ok_or_else(not_a_recording)?;
    // The version comes before everything else: a newer layout may not even have a length here.
    if version != FORMAT_VERSION {
        return Err(RecordingError::UnsupportedVersion {
            path: path.to_owned(),
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let len = u32_at(bytes, MAGIC.len() + WORD_BYTES).ok_or_else(not_a_recording)?;
    if len > MAX_HEADER_BYTES {
        return Err(bad(format!(
            "header length {len} B is more than the {MAX_HEADER_BYTES} B limit"
        )));
    }
    let body_end = PREFIX_BYTES
        .checked_add(len as usize)
        .ok_or_else(not_a_recording)?;
    let body = bytes
        .get(PREFIX_BYTES..body_end)
        .ok_or_else(not_a_recording)?;
    let crc = u32_at(bytes, body_end).ok_or_else(not_a_recording)?;
    let actual = crc32fast::hash(body);
    if crc != actual {
        return Err(bad(format!(
            "checksum mismatch (stored {crc:#010x}, computed {actual:#010x})"
        )));
    }
    let header: Header = codec::decode(body).map_err(|e| bad(e.to_string()))?;
    if header.format_version != version {
        return Err(bad(format!(
            "header says format version {} but the file prefix says {version}",
            header.format_version
        )));
    }
    Ok((header, body_end + WORD_BYTES))
}

fn parse(bytes: &[u8], path: &str) -> Result<Recording, RecordingError> {
    let (header, mut pos) = parse_header(bytes, path)?;
    let mut frames = Vec::new();
    let mut expected: u64 = 0;
    let torn_at = |pos: usize| {
        Some(TornTail {
            offset: pos as u64,
            dropped_bytes: bytes.len().saturating_sub(pos) as u64,
        })
    };
    let torn = loop {
        if pos >= bytes.len() {
            break None;
        }
        // An incomplete length prefix: the writer died inside it.
        let Some(len) = u32_at(bytes, pos) else {
            break torn_at(pos);
        };
        let payload_start = pos + WORD_BYTES;
        // Overflow can only mean "more than the file holds", which is the torn case too.
        let Some(payload_end) = payload_start.checked_add(len as usize) else {
            break torn_at(pos);
        };
        let (Some(payload), Some(crc)) = (
            bytes.get(payload_start..payload_end),
            u32_at(bytes, payload_end),
        ) else {
            // The file ends before the frame does. A torn write is the likely cause; note that a
            // corrupted length prefix claiming more than the file holds lands here as well, which
            // is why `dropped_bytes` is reported.
            break torn_at(pos);
        };
        let damaged = |reason: String| RecordingError::DamagedFrame {
            path: path.to_owned(),
            tick: expected,
            offset: pos as u64,
            reason,
        };
        // The writer never writes such a frame, so with all of it present this is damage.
        if len > MAX_FRAME_BYTES {
            return Err(damaged(format!(
                "length prefix {len} B is more than the {MAX_FRAME_BYTES} B limit"
            )));
        }
        let actual = crc32fast::hash(payload);
        if crc != actual {
            return Err(damaged(format!(
                "checksum mismatch (stored {crc:#010x}, computed {actual:#010x})"
            )));
        }
        let frame: Frame = codec::decode(payload).map_err(|e| damaged(e.to_string()))?;
        if frame.tick != expected {
            return Err(damaged(format!("the frame holds tick {}", frame.tick)));
        }
        frames.push(frame);
        expected = expected.saturating_add(1);
        pos = payload_end + WORD_BYTES;
    };
    Ok(Recording {
        header,
        frames,
        torn,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            format_version: FORMAT_VERSION,
            scenario_toml: "name = \"unit\"\n".into(),
            seed: 7,
            build: "pegsim test".into(),
        }
    }

    #[test]
    fn u32_at_never_reads_past_the_end() {
        let bytes = [1, 0, 0, 0, 2];
        assert_eq!(u32_at(&bytes, 0), Some(1));
        assert_eq!(u32_at(&bytes, 1), Some(2 << 24));
        assert_eq!(u32_at(&bytes, 2), None);
        assert_eq!(u32_at(&bytes, 5), None);
        assert_eq!(u32_at(&bytes, usize::MAX), None);
    }

    #[test]
    fn header_only_recording_reads_back_with_no_frames() {
        let bytes = Recorder::new(Vec::new(), &header())
            .and_then(Recorder::into_inner)
            .expect("write");
        let recording = read_bytes(&bytes).expect("read");
        assert_eq!(recording.header, header());
        assert!(recording.frames.is_empty());
        assert_eq!(recording.torn, None);
    }

    #[test]
    fn recorder_refuses_a_header_of_another_version() {
        let mut other = header();
        other.format_version = FORMAT_VERSION + 1;
        let err = Recorder::new(Vec::new(), &other).expect_err("must refuse");
        assert!(matches!(err, RecordingError::BadHeader { .. }), "{err}");
    }

    #[test]
    fn messages_name_the_file_tick_and_offset() {
        let err = RecordingError::DamagedFrame {
            path: "/tmp/game.pgrec".into(),
            tick: 42,
            offset: 1234,
            reason: "checksum mismatch".into(),
        };
        let text = err.to_string();
        for needle in ["/tmp/game.pgrec", "42", "1234", "checksum mismatch"] {
            assert!(text.contains(needle), "{text:?} lacks {needle:?}");
        }
        let err = read_bytes(b"nope").expect_err("not a recording");
        assert!(err.to_string().contains("<memory>"), "{err}");
    }

    #[test]
    fn oversized_complete_frame_is_damage() {
        let mut bytes = Recorder::new(Vec::new(), &header())
            .and_then(Recorder::into_inner)
            .expect("write");
        let start = bytes.len() as u64;
        let len = MAX_FRAME_BYTES as usize + 1;
        bytes.extend_from_slice(&(len as u32).to_le_bytes());
        bytes.resize(bytes.len() + len + WORD_BYTES, 0);
        match read_bytes(&bytes) {
            Err(RecordingError::DamagedFrame {
                tick: 0, offset, ..
            }) => assert_eq!(offset, start),
            other => panic!("expected DamagedFrame, got {other:?}"),
        }
        // The same prefix with the file ending before the frame does is a torn tail.
        bytes.truncate(bytes.len() - 1);
        let recording = read_bytes(&bytes).expect("torn, not an error");
        assert_eq!(recording.torn.map(|t| t.offset), Some(start));
    }
}
