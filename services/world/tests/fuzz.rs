//! Fuzzing the three parsers that read bytes from outside: the scenario reader
//! (`Scenario::from_toml`), the recording reader (`recording::read_bytes`) and the codec
//! (`codec::decode` / `decode_block`, here of recording frames and headers). On stable Rust,
//! with proptest: inputs are arbitrary bytes, or the committed case files (the scenario cases
//! in `interfaces/tests/scenarios/`, the recording in `tests/fuzz-seeds/`) with bytes
//! overwritten, flipped, inserted or cut off. The property: the parser returns, `Ok` or `Err`,
//! and never panics (proptest reports a panic as a failure, shrunk to a small input).
//!
//! The suite runs a bounded number of inputs per parser (`PEGSIM_FUZZ_CASES`, default 20 000:
//! a few seconds); `scripts/fuzz.sh` runs 10^6 per parser and reports the figures.

use pegsim_geometry::LoadScenario;
use std::path::{Path, PathBuf};

use pegsim_interfaces::codec::{decode, decode_block};
use pegsim_interfaces::scenario::Scenario;
use pegsim_world::recording::{read_bytes, read_file, Header};
use pegsim_world::Frame;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

fn cases() -> u32 {
    std::env::var("PEGSIM_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000)
}

/// Run `parse` on `cases()` inputs drawn from `seeds`, and say how many were tried.
fn fuzz(name: &str, seeds: Vec<Vec<u8>>, parse: impl Fn(&[u8])) {
    assert!(!seeds.is_empty(), "{name}: no seed inputs");
    let n = cases();
    let mut runner = TestRunner::new(Config {
        cases: n,
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&inputs(seeds), |bytes| {
        parse(&bytes);
        Ok(())
    });
    match result {
        Ok(()) => println!("fuzz {name}: {n} inputs tried, 0 panics"),
        Err(e) => panic!("fuzz {name}: a panic within {n} inputs: {e}"),
    }
}

/// One edit of a seed input.
#[derive(Debug, Clone)]
enum Edit {
    Overwrite(usize, u8),
    FlipBit(usize, u8),
    Insert(usize, Vec<u8>),
    Truncate(usize),
    Remove(usize, usize),
}

fn apply(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for edit in edits {
        let len = bytes.len();
        match edit {
            Edit::Overwrite(at, b) if len > 0 => bytes[at % len] = *b,
            Edit::FlipBit(at, bit) if len > 0 => bytes[at % len] ^= 1 << (bit % 8),
            Edit::Insert(at, new) => {
                let at = at % (len + 1);
                bytes.splice(at..at, new.iter().copied());
            }
            Edit::Truncate(at) => bytes.truncate(at % (len + 1)),
            Edit::Remove(at, n) if len > 0 => {
                let at = at % len;
                let end = (at + n % 64).min(len);
                bytes.drain(at..end);
            }
            _ => {}
        }
    }
    bytes
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Edit::Overwrite(a, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Edit::FlipBit(a, b)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(a, v)| Edit::Insert(a, v)),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), any::<usize>()).prop_map(|(a, n)| Edit::Remove(a, n)),
    ]
}

/// Arbitrary bytes (1 in 4), or a seed with 1 to 8 edits.
fn inputs(seeds: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    let edited = (
        prop::sample::select(seeds),
        prop::collection::vec(edit(), 1..8),
    )
        .prop_map(|(seed, edits)| apply(seed, &edits));
    prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..512),
        3 => edited,
    ]
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn files_under(dir: &Path, ext: &str) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.expect("directory entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == ext) {
                out.push(std::fs::read(&path).expect("seed file"));
            }
        }
    }
    out
}

fn recording_seed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-seeds/short-game.pgsm")
}

#[test]
fn fuzz_the_scenario_reader() {
    let mut seeds = files_under(&repo().join("interfaces/tests/scenarios"), "toml");
    seeds.push(pegsim_interfaces::scenario::PAPER_TOML.as_bytes().to_vec());
    fuzz("scenario", seeds, |bytes| {
        let _ = Scenario::from_toml(&String::from_utf8_lossy(bytes));
    });
}

#[test]
fn fuzz_the_recording_reader() {
    let seed = std::fs::read(recording_seed()).expect("the committed recording");
    let recording = read_bytes(&seed).expect("the seed recording reads");
    assert!(!recording.frames.is_empty(), "the seed has frames");
    fuzz("recording", vec![seed], |bytes| {
        let _ = read_bytes(bytes);
    });
}

#[test]
fn fuzz_the_codec() {
    let recording = read_file(&recording_seed()).expect("the committed recording");
    let mut seeds: Vec<Vec<u8>> = recording
        .frames
        .iter()
        .map(|f| pegsim_interfaces::codec::encode(f).expect("encode"))
        .collect();
    seeds.push(pegsim_interfaces::codec::encode(&recording.header).expect("encode"));
    // Blocks: a two-byte length, then the encoding.
    let framed: Vec<Vec<u8>> = seeds
        .iter()
        .map(|s| {
            let mut b = (s.len() as u16).to_le_bytes().to_vec();
            b.extend(s);
            b
        })
        .collect();
    seeds.extend(framed);
    fuzz("codec", seeds, |bytes| {
        let _ = decode::<Frame>(bytes);
        let _ = decode::<Header>(bytes);
        let _ = decode_block::<Frame>(bytes);
        let _ = decode_block::<Header>(bytes);
    });
}
