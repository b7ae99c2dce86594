//! The one JSON object the CLI prints: parsing it, running `sim`/`run` for it, comparing games
//! and report shapes.

use std::collections::BTreeSet;
use std::fs;
use std::process::Command;

use serde_json::Value;

use crate::*;

/// Parse `text` as exactly one JSON object (what `pegsim ... --json` prints).
///
/// # Panics
/// If it is not, naming `what` and showing the text.
pub fn parse_one_json(text: &str, what: &str) -> Value {
    match serde_json::from_str::<Value>(text.trim()) {
        Ok(v) if v.is_object() => v,
        Ok(v) => panic!("{what} printed JSON that is not an object: {v}"),
        Err(e) => panic!("{what} did not print one JSON object ({e}); stdout:\n{text}"),
    }
}

/// `pegsim sim --seed <seed> --json`: the in-process game's summary.
///
/// # Panics
/// If it fails, takes longer than [`GAME`], or prints anything but one JSON object.
pub fn sim_json(seed: u64) -> Value {
    sim_json_with(seed, &[])
}

/// `pegsim sim --seed <seed> --json <extra_args>` (e.g. `--scenario FILE`).
///
/// # Panics
/// As [`sim_json`].
pub fn sim_json_with(seed: u64, extra_args: &[&str]) -> Value {
    let dir = log_dir(&format!("sim-{seed}"));
    let mut cmd = Command::new(bin("pegsim"));
    cmd.args(["sim", "--seed", &seed.to_string(), "--json"]);
    cmd.args(extra_args);
    let what = format!("pegsim sim --seed {seed} {}", extra_args.join(" "));
    let mut child = ChildGuard::spawn("sim", cmd, &dir);
    child.expect_success(GAME, &what);
    let v = parse_one_json(&child.stdout(), &what);
    drop(child);
    let _ = fs::remove_dir_all(&dir);
    v
}

/// `pegsim run --seed <seed> --run-id <run_id> --json <extra_args>`: the process-per-robot
/// game's summary (with `processes` and `run_id`).
///
/// # Panics
/// If it fails, takes longer than [`GAME`], or prints anything but one JSON object.
pub fn run_json(seed: u64, run_id: &str, extra_args: &[&str]) -> Value {
    let seed = seed.to_string();
    let mut args = vec!["--seed", seed.as_str()];
    args.extend_from_slice(extra_args);
    Run::launch(run_id, &args).finish_json(GAME)
}

/// Panic unless `got` and `want` (two summaries) are the same game: the same
/// `trajectory_hash`, `outcome` and `ticks`. `what` says which two they are.
pub fn assert_same_game(what: &str, got: &Value, want: &Value) {
    for key in ["trajectory_hash", "outcome", "ticks"] {
        assert!(
            want.get(key).is_some_and(|v| !v.is_null()),
            "{what}: the reference summary has no {key}: {want}"
        );
        assert_eq!(
            got.get(key),
            want.get(key),
            "{what}: {key} differs\n got: {got}\nwant: {want}"
        );
    }
}

/// The `processes` list of a `pegsim run` summary, as (role, pid).
///
/// # Panics
/// If it is missing or malformed.
pub fn processes(summary: &Value) -> Vec<(String, u32)> {
    let list = summary
        .get("processes")
        .and_then(Value::as_array)
        .unwrap_or_else(|| panic!("the summary has no processes list: {summary}"));
    list.iter()
        .map(|p| {
            let role = p.get("role").and_then(Value::as_str);
            let pid = p.get("pid").and_then(Value::as_u64);
            match (role, pid) {
                (Some(r), Some(pid)) => (
                    r.to_string(),
                    u32::try_from(pid).unwrap_or_else(|_| panic!("pid {pid} out of range")),
                ),
                _ => panic!("malformed process entry {p} in {summary}"),
            }
        })
        .collect()
}

/// Every key path of a JSON value (`latency.hops.tick.count`; array elements as `[]`), to
/// compare the shape of two reports whose numbers differ.
pub fn key_paths(value: &Value) -> BTreeSet<String> {
    fn walk(v: &Value, at: String, out: &mut BTreeSet<String>) {
        match v {
            Value::Object(map) => {
                for (k, child) in map {
                    let path = if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    };
                    out.insert(path.clone());
                    walk(child, path, out);
                }
            }
            Value::Array(items) => {
                for child in items {
                    walk(child, format!("{at}[]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = BTreeSet::new();
    walk(value, String::new(), &mut out);
    out
}
