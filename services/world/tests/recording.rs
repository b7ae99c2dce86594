//! Recording file format: round trip, torn-tail recovery, damage detection, no overwrite, and
//! no panic on arbitrary bytes.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]

use std::path::{Path, PathBuf};

use pegsim_interfaces::{codec, N_PURSUERS, N_ROBOTS};
use pegsim_world::recording::{
    read_bytes, read_file, Header, Recorder, Recording, RecordingError, TornTail, FORMAT_VERSION,
    MAGIC,
};
use pegsim_world::Frame;
use proptest::prelude::*;

/// A file under the temp dir, unique per process and test, removed when dropped (also when the
/// test fails, so reruns start clean).
struct TempPath(PathBuf);

impl TempPath {
    fn new(test: &str) -> TempPath {
        let path = std::env::temp_dir().join(format!(
            "pegsim-world-recording-{}-{test}.pgrec",
            std::process::id()
        ));
        // A stale file of an earlier, crashed run with the same pid would make `create` fail.
        let _ = std::fs::remove_file(&path);
        TempPath(path)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn header() -> Header {
    Header {
        format_version: FORMAT_VERSION,
        scenario_toml: "name = \"test\"\n[params]\nradius = 0.1\n".into(),
        seed: 0xdead_beef,
        build: "pegsim 0.1.0 (test)".into(),
    }
}

/// A frame with every field depending on the tick, so a frame read back in the wrong place or
/// with a wrong byte shows.
fn frame(tick: u64) -> Frame {
    let t = tick as f64;
    let mut poses = [[0.0; 3]; N_ROBOTS];
    let mut wheels = [[0.0; 2]; N_ROBOTS];
    for (i, (pose, wheel)) in poses.iter_mut().zip(wheels.iter_mut()).enumerate() {
        let i = i as f64;
        *pose = [t + i, -t * 0.5 + i, (t * 0.1 + i).sin()];
        *wheel = [0.25 * i - t * 0.01, -0.125 * i];
    }
    let mut commanded = [true; N_ROBOTS];
    commanded[(tick as usize) % N_ROBOTS] = tick & 1 == 0;
    Frame {
        tick,
        time: t * 0.05,
        poses,
        wheels,
        phase: (tick % 3) as u8,
        roles: [(tick % 4) as u8; N_PURSUERS],
        commanded,
        memories: (0..N_ROBOTS)
            .map(|i| {
                (0..(i + tick as usize) % 7)
                    .map(|b| b as u8 ^ tick as u8)
                    .collect()
            })
            .collect(),
        outcome: 0,
    }
}

/// Bytes of a recording holding frames `0..n`.
fn recording_bytes(n: u64) -> Vec<u8> {
    let mut recorder = Recorder::new(Vec::new(), &header()).expect("header");
    for tick in 0..n {
        recorder.write_frame(&frame(tick)).expect("frame");
    }
    assert_eq!(recorder.frames_written(), n);
    recorder.into_inner().expect("flush")
}

/// Byte offset of each frame of [`recording_bytes`]`(n)`, plus the end of the file.
fn frame_offsets(n: u64) -> Vec<usize> {
    (0..=n).map(|k| recording_bytes(k).len()).collect()
}

/// One frame record, built by hand (to write what the recorder refuses to).
fn raw_record(frame: &Frame) -> Vec<u8> {
    let payload = codec::encode(frame).expect("encode");
    let mut record = (payload.len() as u32).to_le_bytes().to_vec();
    record.extend_from_slice(&payload);
    record.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    record
}

fn expect_damaged(result: Result<Recording, RecordingError>) -> (u64, u64) {
    match result {
        Err(RecordingError::DamagedFrame { tick, offset, .. }) => (tick, offset),
        other => panic!("expected DamagedFrame, got {other:?}"),
    }
}

#[test]
fn round_trip_through_a_file() {
    let file = TempPath::new("round_trip");
    let mut recorder = Recorder::create(file.path(), &header()).expect("create");
    for tick in 0..10 {
        recorder.write_frame(&frame(tick)).expect("frame");
    }
    assert_eq!(recorder.frames_written(), 10);
    recorder.into_inner().expect("flush");

    let recording = read_file(file.path()).expect("read");
    assert_eq!(recording.header, header());
    assert_eq!(recording.frames, (0..10).map(frame).collect::<Vec<_>>());
    assert_eq!(recording.torn, None);
    // The file and the in-memory writer produce the same bytes.
    let on_disk = std::fs::read(file.path()).expect("read bytes");
    assert_eq!(on_disk, recording_bytes(10));
    assert_eq!(read_bytes(&on_disk).expect("read bytes"), recording);
}

#[test]
fn file_starts_with_the_documented_prefix() {
    let bytes = recording_bytes(0);
    let body = codec::encode(&header()).expect("encode");
    let mut expected = MAGIC.to_vec();
    expected.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    expected.extend_from_slice(&(body.len() as u32).to_le_bytes());
    expected.extend_from_slice(&body);
    expected.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    assert_eq!(bytes, expected);
}

#[test]
fn header_is_on_disk_before_the_first_frame() {
    // A crash right after `create` must still leave a readable, empty recording.
    let file = TempPath::new("header_flushed");
    let recorder = Recorder::create(file.path(), &header()).expect("create");
    let recording = read_file(file.path()).expect("read");
    assert!(recording.frames.is_empty());
    assert_eq!(recording.torn, None);
    drop(recorder);
}

#[test]
fn torn_tail_at_every_offset_inside_the_last_frame() {
    const N: u64 = 5;
    let file = TempPath::new("torn_tail");
    let mut recorder = Recorder::create(file.path(), &header()).expect("create");
    for tick in 0..N {
        recorder.write_frame(&frame(tick)).expect("frame");
    }
    recorder.into_inner().expect("flush");
    let full = std::fs::read(file.path()).expect("read");
    let offsets = frame_offsets(N);
    let (start, end) = (offsets[N as usize - 1], offsets[N as usize]);
    assert_eq!(end, full.len());
    let before: Vec<Frame> = (0..N - 1).map(frame).collect();

    // Shrink the real file one byte at a time, from just short of whole to the frame's start.
    let handle = std::fs::OpenOptions::new()
        .write(true)
        .open(file.path())
        .expect("open");
    for cut in (start + 1..end).rev() {
        handle.set_len(cut as u64).expect("truncate");
        let recording = read_file(file.path()).unwrap_or_else(|e| panic!("cut {cut}: {e}"));
        assert_eq!(recording.frames, before, "cut {cut}");
        assert_eq!(
            recording.torn,
            Some(TornTail {
                offset: start as u64,
                dropped_bytes: (cut - start) as u64,
            }),
            "cut {cut}"
        );
        // Reading the same bytes from memory agrees.
        assert_eq!(
            read_bytes(&full[..cut]).expect("bytes"),
            recording,
            "cut {cut}"
        );
    }
    // Cut exactly at a frame boundary: nothing torn.
    handle.set_len(start as u64).expect("truncate");
    let recording = read_file(file.path()).expect("read");
    assert_eq!(recording.frames, before);
    assert_eq!(recording.torn, None);
}

#[test]
fn torn_tail_inside_the_first_frame_keeps_the_header() {
    let full = recording_bytes(1);
    let offsets = frame_offsets(1);
    for cut in offsets[0] + 1..offsets[1] {
        let recording = read_bytes(&full[..cut]).expect("torn, not an error");
        assert_eq!(recording.header, header());
        assert!(recording.frames.is_empty());
        assert_eq!(recording.torn.map(|t| t.offset), Some(offsets[0] as u64));
    }
}

#[test]
fn truncating_inside_the_header_is_an_error() {
    let full = recording_bytes(2);
    let header_end = frame_offsets(0)[0];
    for cut in 0..header_end {
        match read_bytes(&full[..cut]) {
            Err(RecordingError::NotARecording { path }) => assert_eq!(path, "<memory>"),
            other => panic!("cut {cut}: expected NotARecording, got {other:?}"),
        }
    }
}

#[test]
fn wrong_magic_version_and_header_checksum_are_refused() {
    let good = recording_bytes(1);

    let mut bad_magic = good.clone();
    bad_magic[0] ^= 0xff;
    assert!(matches!(
        read_bytes(&bad_magic),
        Err(RecordingError::NotARecording { .. })
    ));

    let mut newer = good.clone();
    newer[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    match read_bytes(&newer) {
        Err(RecordingError::UnsupportedVersion {
            found, supported, ..
        }) => {
            assert_eq!((found, supported), (FORMAT_VERSION + 1, FORMAT_VERSION));
        }
        other => panic!("expected UnsupportedVersion, got {other:?}"),
    }

    // Every byte of the header body and its checksum is covered.
    let header_end = frame_offsets(0)[0];
    for i in 16..header_end {
        let mut damaged = good.clone();
        damaged[i] ^= 0x01;
        assert!(
            matches!(read_bytes(&damaged), Err(RecordingError::BadHeader { .. })),
            "byte {i}"
        );
    }
}

#[test]
fn flipped_payload_byte_names_the_frame() {
    const N: u64 = 6;
    const K: u64 = 3;
    let good = recording_bytes(N);
    let offsets = frame_offsets(N);
    let (start, end) = (offsets[K as usize], offsets[K as usize + 1]);
    // Payload and checksum bytes: always the frame's damage, found by the CRC.
    for i in start + 4..end {
        let mut damaged = good.clone();
        damaged[i] ^= 0x20;
        assert_eq!(
            expect_damaged(read_bytes(&damaged)),
            (K, start as u64),
            "byte {i}"
        );
    }
    // Length prefix bytes: a frame of the wrong size either fails its checksum or claims more
    // than the file holds (read as a torn tail); it is never read as good frames.
    for i in start..start + 4 {
        let mut damaged = good.clone();
        damaged[i] ^= 0x20;
        match read_bytes(&damaged) {
            Err(RecordingError::DamagedFrame { tick, offset, .. }) => {
                assert_eq!((tick, offset), (K, start as u64), "byte {i}");
            }
            Ok(recording) => {
                assert_eq!(recording.frames.len() as u64, K, "byte {i}");
                assert_eq!(
                    recording.torn.map(|t| t.offset),
                    Some(start as u64),
                    "byte {i}"
                );
            }
            Err(other) => panic!("byte {i}: {other}"),
        }
    }
}

#[test]
fn damaged_frame_message_names_file_tick_and_offset() {
    let file = TempPath::new("damaged_message");
    let mut bytes = recording_bytes(3);
    let offsets = frame_offsets(3);
    bytes[offsets[1] + 6] ^= 0xff;
    std::fs::write(file.path(), &bytes).expect("write");
    let err = read_file(file.path()).expect_err("damaged");
    let text = err.to_string();
    let path = file.path().display().to_string();
    for needle in [path.as_str(), "tick 1", &offsets[1].to_string()] {
        assert!(text.contains(needle), "{text:?} lacks {needle:?}");
    }
}

#[test]
fn wrong_tick_is_damage() {
    let offsets = frame_offsets(2);
    // Frames 0, 1, then one claiming tick 5 where tick 2 belongs.
    let mut bytes = recording_bytes(2);
    bytes.extend_from_slice(&raw_record(&frame(5)));
    assert_eq!(expect_damaged(read_bytes(&bytes)), (2, offsets[2] as u64));

    // A repeated tick.
    let mut bytes = recording_bytes(2);
    bytes.extend_from_slice(&raw_record(&frame(1)));
    assert_eq!(expect_damaged(read_bytes(&bytes)), (2, offsets[2] as u64));

    // A first frame that is not tick 0.
    let mut bytes = recording_bytes(0);
    bytes.extend_from_slice(&raw_record(&frame(1)));
    assert_eq!(expect_damaged(read_bytes(&bytes)), (0, offsets[0] as u64));
}

#[test]
fn undecodable_payload_with_a_good_checksum_is_damage() {
    let offsets = frame_offsets(1);
    let mut bytes = recording_bytes(1);
    let payload = [0xffu8; 9];
    bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&payload);
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    assert_eq!(expect_damaged(read_bytes(&bytes)), (1, offsets[1] as u64));
}

#[test]
fn recorder_refuses_out_of_order_ticks_and_writes_nothing() {
    let mut recorder = Recorder::new(Vec::new(), &header()).expect("header");
    recorder.write_frame(&frame(0)).expect("tick 0");
    let err = recorder.write_frame(&frame(2)).expect_err("tick 2 after 0");
    assert!(
        matches!(err, RecordingError::DamagedFrame { tick: 1, .. }),
        "{err}"
    );
    assert_eq!(recorder.frames_written(), 1);
    // The refusal left the stream intact: the next right frame still reads back.
    recorder.write_frame(&frame(1)).expect("tick 1");
    let bytes = recorder.into_inner().expect("flush");
    assert_eq!(
        read_bytes(&bytes).expect("read").frames,
        vec![frame(0), frame(1)]
    );
}

/// A writer that fails after `budget` bytes, like a full disk.
struct FailingWriter {
    written: Vec<u8>,
    budget: usize,
}

impl std::io::Write for FailingWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.budget == 0 {
            return Err(std::io::Error::other("disk full"));
        }
        let n = buf.len().min(self.budget);
        self.written.extend_from_slice(&buf[..n]);
        self.budget -= n;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn recorder_stops_after_a_failed_write_leaving_a_torn_tail() {
    let offsets = frame_offsets(2);
    let writer = FailingWriter {
        written: Vec::new(),
        budget: offsets[1] + 10,
    };
    let mut recorder = Recorder::new(writer, &header()).expect("header");
    recorder.write_frame(&frame(0)).expect("tick 0");
    assert!(matches!(
        recorder.write_frame(&frame(1)),
        Err(RecordingError::Io { .. })
    ));
    // Even if the disk recovers, nothing is appended after the partial frame.
    assert!(matches!(
        recorder.write_frame(&frame(1)),
        Err(RecordingError::AfterFailedWrite { frames: 1, .. })
    ));
    let written = recorder.into_inner().expect("flush").written;
    let recording = read_bytes(&written).expect("torn, not an error");
    assert_eq!(recording.frames, vec![frame(0)]);
    assert_eq!(
        recording.torn,
        Some(TornTail {
            offset: offsets[1] as u64,
            dropped_bytes: 10
        })
    );
}

#[test]
fn create_refuses_to_overwrite() {
    let file = TempPath::new("no_overwrite");
    let original = b"precious bytes, not a recording".to_vec();
    std::fs::write(file.path(), &original).expect("write");
    match Recorder::create(file.path(), &header()) {
        Err(RecordingError::Exists { path }) => {
            assert_eq!(path, file.path().display().to_string());
        }
        other => panic!("expected Exists, got {other:?}"),
    }
    assert_eq!(std::fs::read(file.path()).expect("read"), original);

    // An existing recording is not overwritten either.
    let second = TempPath::new("no_overwrite_recording");
    Recorder::create(second.path(), &header())
        .and_then(|mut r| r.write_frame(&frame(0)).map(|()| r))
        .and_then(Recorder::into_inner)
        .expect("first recording");
    let before = std::fs::read(second.path()).expect("read");
    assert!(matches!(
        Recorder::create(second.path(), &header()),
        Err(RecordingError::Exists { .. })
    ));
    assert_eq!(std::fs::read(second.path()).expect("read"), before);
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let file = TempPath::new("missing");
    let err = read_file(file.path()).expect_err("missing");
    assert!(
        matches!(
            err,
            RecordingError::Io {
                kind: std::io::ErrorKind::NotFound,
                ..
            }
        ),
        "{err}"
    );
    let cause = std::error::Error::source(&err).expect("the OS error is kept as the source");
    assert!(cause.downcast_ref::<std::io::Error>().is_some(), "{cause}");
    assert!(
        err.to_string().contains(&file.path().display().to_string()),
        "{err}"
    );
}

/// Whatever `read_bytes` returns for untrusted bytes must at least be self-consistent.
fn check_consistent(bytes: &[u8], result: Result<Recording, RecordingError>) {
    if let Ok(recording) = result {
        for (k, frame) in recording.frames.iter().enumerate() {
            assert_eq!(frame.tick, k as u64);
        }
        if let Some(torn) = recording.torn {
            assert_eq!(torn.offset + torn.dropped_bytes, bytes.len() as u64);
            assert!(torn.dropped_bytes > 0);
        }
    }
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        check_consistent(&bytes, read_bytes(&bytes));
    }

    #[test]
    fn arbitrary_bytes_after_a_valid_header_never_panic(
        tail in proptest::collection::vec(any::<u8>(), 0..2048),
    ) {
        let mut bytes = recording_bytes(0);
        bytes.extend_from_slice(&tail);
        check_consistent(&bytes, read_bytes(&bytes));
    }

    #[test]
    fn arbitrary_bytes_after_valid_frames_never_panic(
        frames in 0u64..4,
        tail in proptest::collection::vec(any::<u8>(), 0..512),
    ) {
        let mut bytes = recording_bytes(frames);
        bytes.extend_from_slice(&tail);
        let result = read_bytes(&bytes);
        check_consistent(&bytes, result);
    }

    #[test]
    fn arbitrary_payload_with_a_good_checksum_never_panics(
        payload in proptest::collection::vec(any::<u8>(), 0..1024),
    ) {
        // Random tails almost never pass the CRC; this reaches the decoder with junk.
        let mut bytes = recording_bytes(1);
        let start = bytes.len() as u64;
        bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&payload);
        bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        let result = read_bytes(&bytes);
        if let Err(RecordingError::DamagedFrame { tick, offset, .. }) = &result {
            prop_assert_eq!((*tick, *offset), (1, start));
        }
        check_consistent(&bytes, result);
    }

    #[test]
    fn arbitrary_byte_edits_never_panic(
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
    ) {
        let mut bytes = recording_bytes(3);
        let len = bytes.len();
        for (at, value) in edits {
            bytes[at % len] = value;
        }
        check_consistent(&bytes, read_bytes(&bytes));
    }

    #[test]
    fn any_truncation_keeps_the_whole_frames_before_it(frames in 1u64..5, cut in any::<usize>()) {
        let full = recording_bytes(frames);
        let offsets = frame_offsets(frames);
        let cut = offsets[0] + cut % (full.len() - offsets[0] + 1);
        let recording = read_bytes(&full[..cut]).expect("a truncation is never an error");
        let whole = offsets.iter().filter(|&&o| o <= cut).count() - 1;
        prop_assert_eq!(recording.frames, (0..whole as u64).map(frame).collect::<Vec<_>>());
        let torn = (cut != offsets[whole]).then_some(TornTail {
            offset: offsets[whole] as u64,
            dropped_bytes: (cut - offsets[whole]) as u64,
        });
        prop_assert_eq!(recording.torn, torn);
    }
}
