//! Batches: reproducible summaries, shards that merge into exactly the whole, and merges that
//! refuse what is missing or broken.

use pegsim_geometry::LoadScenario;
use std::path::PathBuf;

use pegsim::batch::{self, BatchSpec, BatchSummary, Shard, BATCH_FORMAT};
use pegsim_interfaces::scenario::{Scenario, SweepKind};

const RUNS: u64 = 12;

fn spec(shard: Shard) -> BatchSpec {
    let s = Scenario::paper();
    BatchSpec {
        format: BATCH_FORMAT,
        scenario_toml: s.to_toml(),
        scenario: s.name.clone(),
        seed: 5,
        runs: RUNS,
        sweeps: vec![SweepKind::Default, SweepKind::Paper],
        shard,
    }
}

fn play(shard: Shard, dir: Option<&PathBuf>) -> (BatchSpec, Vec<batch::GameRow>, BatchSummary) {
    let spec = spec(shard);
    let rows = batch::run(&spec, &Scenario::paper(), 2, &|_, _| {}, None).expect("batch");
    let summary = BatchSummary::of(&spec, &rows);
    if let Some(d) = dir {
        batch::write_outputs(d, &spec, &rows, &summary).expect("write");
    }
    (spec, rows, summary)
}

struct TempDir(PathBuf);
impl TempDir {
    fn new(name: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!("pegsim-batch-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("temp dir");
        TempDir(p)
    }
    fn sub(&self, s: &str) -> PathBuf {
        self.0.join(s)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn same_call_same_summary_and_shards_merge_to_the_whole() {
    let tmp = TempDir::new("merge");
    let (_, rows, whole) = play(Shard::WHOLE, None);
    assert_eq!(rows.len() as u64, 2 * RUNS);
    let (_, again, whole_again) = play(Shard::WHOLE, None);
    assert_eq!(rows, again);
    assert_eq!(whole, whole_again);

    let a = tmp.sub("a");
    let b = tmp.sub("b");
    play(Shard { index: 1, count: 2 }, Some(&a));
    play(Shard { index: 2, count: 2 }, Some(&b));
    let (spec, merged_rows) = batch::merge(&[b.clone(), a.clone()]).expect("merge");
    let merged = BatchSummary::of(&spec, &merged_rows);
    assert_eq!(merged, whole);
    assert_eq!(
        serde_json::to_string(&merged).expect("json"),
        serde_json::to_string(&whole).expect("json")
    );
}

#[test]
fn merge_refuses_missing_duplicate_foreign_and_unfinished_shards() {
    let tmp = TempDir::new("refuse");
    let a = tmp.sub("a");
    let b = tmp.sub("b");
    play(Shard { index: 1, count: 2 }, Some(&a));
    play(Shard { index: 2, count: 2 }, Some(&b));

    let err = |dirs: &[PathBuf]| batch::merge(dirs).expect_err("must refuse").to_string();
    assert!(err(std::slice::from_ref(&a)).contains("shards missing: 2/2"));
    assert!(err(&[a.clone(), a.clone()]).contains("given twice"));

    // A torn rows file: one row dropped.
    let torn = tmp.sub("torn");
    std::fs::create_dir_all(&torn).expect("dir");
    for f in ["batch.json", "summary.json", "games.csv"] {
        std::fs::copy(b.join(f), torn.join(f)).expect("copy");
    }
    let text = std::fs::read_to_string(b.join("games.jsonl")).expect("rows");
    let kept: Vec<&str> = text.lines().skip(1).collect();
    std::fs::write(torn.join("games.jsonl"), kept.join("\n") + "\n").expect("write");
    let e = err(&[a.clone(), torn.clone()]);
    assert!(e.contains("rows where the shard needs"), "{e}");

    // A garbled line.
    std::fs::write(
        torn.join("games.jsonl"),
        text.replacen("\"outcome\"", "\"outc", 1),
    )
    .expect("write");
    assert!(err(&[a.clone(), torn.clone()]).contains("line 1"));

    // A batch killed half-way: only the partial file is there.
    let killed = tmp.sub("killed");
    std::fs::create_dir_all(&killed).expect("dir");
    std::fs::write(killed.join("games.jsonl.partial"), "{}\n{}\n").expect("write");
    let e = err(&[a.clone(), killed]);
    assert!(e.contains("unfinished") && e.contains("2 games"), "{e}");

    // A shard of another batch.
    let other = tmp.sub("other");
    let mut foreign = spec(Shard { index: 2, count: 2 });
    foreign.seed = 6;
    let rows = batch::run(&foreign, &Scenario::paper(), 2, &|_, _| {}, None).expect("batch");
    batch::write_outputs(&other, &foreign, &rows, &BatchSummary::of(&foreign, &rows))
        .expect("write");
    assert!(err(&[a, other]).contains("another batch"));
}

#[test]
fn rewriting_an_output_directory_replaces_every_row() {
    let tmp = TempDir::new("rewrite");
    let dir = tmp.sub("out");
    play(Shard::WHOLE, Some(&dir));
    let mut small = spec(Shard::WHOLE);
    small.runs = 3;
    small.sweeps = vec![SweepKind::Default];
    let rows = batch::run(&small, &Scenario::paper(), 2, &|_, _| {}, None).expect("batch");
    batch::write_outputs(&dir, &small, &rows, &BatchSummary::of(&small, &rows)).expect("write");
    let text = std::fs::read_to_string(dir.join("games.jsonl")).expect("rows");
    assert_eq!(text.lines().count(), 3);
    let csv = std::fs::read_to_string(dir.join("games.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 4);
    let (spec, rows) = batch::read_shard(&dir).expect("readable");
    assert_eq!((spec.runs, rows.len()), (3, 3));
}

#[test]
fn shard_syntax_is_checked() {
    assert!("1/2".parse::<Shard>().is_ok());
    for bad in ["0/2", "3/2", "2", "a/b", "1/0"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
}
