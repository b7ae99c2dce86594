//! Golden trajectory hashes: the games of `tests/golden/hashes.json` (the paper scenario and a
//! few rooms, every strategy pairing, 20 seeds each) replayed in process must give exactly the
//! committed hashes. Because the game's math comes from `pegsim-math` (libm: the same bits on
//! every platform), the file holds on every supported machine; a change in it means the game
//! changed.
//!
//! A change that alters the game on purpose regenerates the file with
//! `scripts/golden-hashes.sh` (which runs this test with `PEGSIM_WRITE_GOLDEN=1`), so that the
//! review diff shows which games moved. The file's `set` is a digest of all its hashes: the
//! results page names the set it was made with.

use pegsim_geometry::LoadScenario;
use std::fmt::Write as _;
use std::path::PathBuf;

use pegsim::inproc::simulate;
use pegsim_interfaces::scenario::{EvaderStrategy, PursuerStrategy, Scenario, SweepKind};

/// Seeds of every case.
const SEEDS: std::ops::RangeInclusive<u64> = 1..=20;

/// Rooms besides the paper's, from the scenario test cases (relative to the repository root).
const ROOMS: [&str; 4] = [
    "interfaces/tests/scenarios/valid/hexagon.toml",
    "interfaces/tests/scenarios/valid/triangle.toml",
    "interfaces/tests/scenarios/valid/long_thin.toml",
    "interfaces/tests/scenarios/valid/far_from_origin.toml",
];

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn golden_path() -> PathBuf {
    repo_root().join("tests/golden/hashes.json")
}

/// One game of the golden set.
#[derive(Clone, Debug)]
struct Case {
    /// `paper` or a path under the repository root.
    scenario: &'static str,
    sweep: SweepKind,
    pursuers: PursuerStrategy,
    evader: EvaderStrategy,
    seed: u64,
}

/// What a case played to.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct Entry {
    scenario: String,
    sweep: String,
    pursuers: String,
    evader: String,
    seed: u64,
    outcome: String,
    ticks: u64,
    hash: String,
}

impl Entry {
    fn key(&self) -> String {
        format!(
            "{} sweep={} {} vs {} seed {}",
            self.scenario, self.sweep, self.pursuers, self.evader, self.seed
        )
    }
}

/// The golden set: on the paper room every pursuer strategy against every evader strategy
/// (default sweep) and the paper's own pairing on the paper sweep; on the other rooms the
/// paper's pairing and the strongest pairing (improved against the gate-aware evader).
fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let mut push = |scenario, sweep, pursuers, evader| {
        for seed in SEEDS {
            out.push(Case {
                scenario,
                sweep,
                pursuers,
                evader,
                seed,
            });
        }
    };
    for &pursuers in PursuerStrategy::ALL {
        for &evader in EvaderStrategy::ALL {
            push("paper", SweepKind::Default, pursuers, evader);
        }
    }
    push(
        "paper",
        SweepKind::Paper,
        PursuerStrategy::Paper,
        EvaderStrategy::Paper,
    );
    for room in ROOMS {
        push(
            room,
            SweepKind::Default,
            PursuerStrategy::Paper,
            EvaderStrategy::Paper,
        );
        push(
            room,
            SweepKind::Default,
            PursuerStrategy::Improved,
            EvaderStrategy::GateAware,
        );
    }
    out
}

fn play(case: &Case) -> Entry {
    let mut scenario = if case.scenario == "paper" {
        Scenario::paper()
    } else {
        let path = repo_root().join(case.scenario);
        Scenario::resolve(&path.display().to_string())
            .unwrap_or_else(|e| panic!("{}: {e}", case.scenario))
    };
    scenario.sweep = case.sweep;
    scenario.source.pursuers.sweep = case.sweep;
    scenario.set_pursuer_strategy(case.pursuers);
    scenario.set_evader_strategy(case.evader);
    let summary = simulate(scenario, case.seed, &mut ()).expect("game");
    Entry {
        scenario: case.scenario.to_string(),
        sweep: case.sweep.as_str().to_string(),
        pursuers: case.pursuers.as_str().to_string(),
        evader: case.evader.as_str().to_string(),
        seed: case.seed,
        outcome: summary.outcome,
        ticks: summary.ticks,
        hash: summary.trajectory_hash,
    }
}

/// Plays every case, spread over the machine's cores (each game is independent and its result
/// does not depend on the thread that played it).
fn play_all(cases: &[Case]) -> Vec<Entry> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = cases.len().div_ceil(threads);
    std::thread::scope(|scope| {
        let handles: Vec<_> = cases
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().map(play).collect::<Vec<_>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a game panicked"))
            .collect()
    })
}

/// FNV-1a over the hashes in order: a short name for the whole set.
fn set_digest(entries: &[Entry]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for e in entries {
        for b in e.hash.bytes().chain(std::iter::once(b'\n')) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

#[derive(serde::Serialize, serde::Deserialize)]
struct GoldenFile {
    about: String,
    set: String,
    games: Vec<Entry>,
}

/// One game per line, so that a review diff shows exactly the games that moved.
fn render(entries: &[Entry]) -> String {
    let mut out = String::from("{\n");
    let about = "Trajectory hashes pegsim must reproduce on every platform; \
                 regenerate with scripts/golden-hashes.sh when the game changes on purpose.";
    writeln!(out, "  \"about\": {},", serde_json::json!(about)).expect("string");
    writeln!(out, "  \"set\": \"{}\",", set_digest(entries)).expect("string");
    out.push_str("  \"games\": [\n");
    for (i, e) in entries.iter().enumerate() {
        let comma = if i + 1 < entries.len() { "," } else { "" };
        let line = serde_json::to_string(e).expect("entry");
        writeln!(out, "    {line}{comma}").expect("string");
    }
    out.push_str("  ]\n}\n");
    out
}

#[test]
fn golden_hashes_replay() {
    let cases = cases();
    let played = play_all(&cases);
    if std::env::var_os("PEGSIM_WRITE_GOLDEN").is_some() {
        let path = golden_path();
        std::fs::create_dir_all(path.parent().expect("dir")).expect("tests/golden");
        std::fs::write(&path, render(&played)).expect("write the golden file");
        eprintln!("wrote {} games to {}", played.len(), path.display());
        return;
    }
    let text = std::fs::read_to_string(golden_path())
        .expect("tests/golden/hashes.json (scripts/golden-hashes.sh writes it)");
    let golden: GoldenFile = serde_json::from_str(&text).expect("tests/golden/hashes.json");
    assert_eq!(
        golden.set,
        set_digest(&golden.games),
        "the golden file's set digest does not match its hashes: edited by hand?"
    );
    let want: std::collections::BTreeMap<String, &Entry> =
        golden.games.iter().map(|e| (e.key(), e)).collect();
    let got: std::collections::BTreeMap<String, &Entry> =
        played.iter().map(|e| (e.key(), e)).collect();
    let mut problems = Vec::new();
    for (key, e) in &got {
        match want.get(key) {
            None => problems.push(format!("not in the golden file: {key}")),
            Some(w) if w != e => problems.push(format!(
                "{key}: golden {} {} ticks {}, played {} {} ticks {}",
                w.outcome, w.ticks, w.hash, e.outcome, e.ticks, e.hash
            )),
            Some(_) => {}
        }
    }
    problems.extend(
        want.keys()
            .filter(|k| !got.contains_key(*k))
            .map(|k| format!("in the golden file but not played: {k}")),
    );
    assert!(
        problems.is_empty(),
        "{} of {} golden games differ (if the game changed on purpose, run \
         scripts/golden-hashes.sh and review the diff):\n{}",
        problems.len(),
        played.len(),
        problems
            .iter()
            .take(20)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn the_golden_set_covers_every_strategy_and_room() {
    let cases = cases();
    for p in PursuerStrategy::ALL {
        assert!(cases.iter().any(|c| c.pursuers == *p), "{p}");
    }
    for e in EvaderStrategy::ALL {
        assert!(cases.iter().any(|c| c.evader == *e), "{e}");
    }
    for room in ROOMS {
        assert!(repo_root().join(room).is_file(), "{room}");
    }
}

/// A batch's games do not depend on how many threads play them: each game's seed comes from the
/// batch seed and the game's index, never from the thread or the order games finish in.
#[test]
fn thread_count_changes_no_game() {
    use pegsim::batch::{self, BatchSpec, Shard, BATCH_FORMAT};
    let scenario = Scenario::paper();
    let spec = BatchSpec {
        format: BATCH_FORMAT,
        scenario_toml: scenario.to_toml(),
        scenario: scenario.name.clone(),
        seed: 77,
        runs: 9,
        sweeps: vec![SweepKind::Default, SweepKind::Paper],
        shard: Shard { index: 1, count: 1 },
    };
    let hashes = |threads| {
        let rows = batch::run(&spec, &scenario, threads, &|_, _| {}, None).expect("batch");
        rows.into_iter()
            .map(|r| (r.summary.sweep, r.index, r.summary.trajectory_hash))
            .collect::<Vec<_>>()
    };
    let one = hashes(1);
    assert_eq!(one.len(), 18);
    assert_eq!(one, hashes(3));
}
