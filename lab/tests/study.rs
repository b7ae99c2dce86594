//! `pegsim study`: tiny configurations produce complete tables and well-formed SVG; the random
//! room generator is deterministic and its rooms validate; a counterexample file replays its
//! game. No figure copied from the paper is asserted anywhere here.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]
#![allow(clippy::unwrap_used)]

use pegsim_geometry::LoadScenario;
use std::path::PathBuf;

use clap::Parser;
use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_lab::batch::game_seed;
use pegsim_lab::study::{self, counter, map, params, rooms, Common, Report, StudyArgs, StudyWhat};

struct TempDir(PathBuf);
impl TempDir {
    fn new(name: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!("pegsim-study-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn common(sweeps: Vec<SweepKind>) -> Common {
    Common {
        seed: 11,
        jobs: 2,
        sweeps,
        progress: false,
    }
}

/// Tags balance, the root is `<svg>`, every attribute quote is closed, no non-number leaks in.
fn assert_well_formed_svg(name: &str, text: &str) {
    assert!(
        text.starts_with("<svg "),
        "{name}: does not start with <svg"
    );
    assert!(
        text.trim_end().ends_with("</svg>"),
        "{name}: does not end with </svg>"
    );
    for bad in ["NaN", "inf\"", "undefined"] {
        assert!(!text.contains(bad), "{name}: contains {bad}");
    }
    let mut stack: Vec<String> = Vec::new();
    let mut rest = text;
    let mut elements = 0;
    while let Some(start) = rest.find('<') {
        let end = rest[start..]
            .find('>')
            .unwrap_or_else(|| panic!("{name}: unclosed tag"))
            + start;
        let tag = &rest[start + 1..end];
        assert_eq!(
            tag.matches('"').count() % 2,
            0,
            "{name}: unbalanced quotes in <{tag}>"
        );
        assert!(!tag.contains('<'), "{name}: '<' inside a tag: {tag}");
        if let Some(closing) = tag.strip_prefix('/') {
            let open = stack
                .pop()
                .unwrap_or_else(|| panic!("{name}: </{closing}> closes nothing"));
            assert_eq!(open, closing.trim(), "{name}: </{closing}> closes <{open}>");
        } else if !tag.ends_with('/') && !tag.starts_with('?') && !tag.starts_with('!') {
            let element = tag.split_whitespace().next().unwrap_or("").to_string();
            stack.push(element);
        }
        elements += 1;
        rest = &rest[end + 1..];
        // Text content between tags must not hold a raw '&' that is not an entity.
        if let Some(next) = rest.find('<') {
            let content = &rest[..next];
            for (i, _) in content.match_indices('&') {
                assert!(
                    content[i..].find(';').is_some_and(|k| k < 8),
                    "{name}: raw & in text {content:?}"
                );
            }
        }
    }
    assert!(stack.is_empty(), "{name}: unclosed elements {stack:?}");
    assert!(elements > 10, "{name}: only {elements} elements");
}

/// Every Markdown table has as many cells in each row as in its header, none empty, and the
/// page holds no NaN; returns the number of data rows per table.
fn assert_complete_tables(name: &str, md: &str) -> Vec<usize> {
    assert!(!md.contains("NaN"), "{name}: NaN in the page");
    let cells = |line: &str| -> Vec<String> {
        let inner = line.trim().trim_start_matches('|').trim_end_matches('|');
        let mut out = Vec::new();
        let mut cur = String::new();
        let mut prev = ' ';
        for c in inner.chars() {
            if c == '|' && prev != '\\' {
                out.push(cur.trim().to_string());
                cur.clear();
            } else {
                cur.push(c);
            }
            prev = c;
        }
        out.push(cur.trim().to_string());
        out
    };
    let mut tables = Vec::new();
    let lines: Vec<&str> = md.lines().collect();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].starts_with('|') {
            let header = cells(lines[i]);
            assert!(
                lines.get(i + 1).is_some_and(|l| l.starts_with("|---")),
                "{name}: table at line {i} has no separator"
            );
            let mut j = i + 2;
            let mut rows = 0;
            while j < lines.len() && lines[j].starts_with('|') {
                let row = cells(lines[j]);
                assert_eq!(row.len(), header.len(), "{name}: line {j} {:?}", lines[j]);
                assert!(
                    row.iter().all(|c| !c.is_empty()),
                    "{name}: empty cell in {:?}",
                    lines[j]
                );
                rows += 1;
                j += 1;
            }
            tables.push(rows);
            i = j;
        } else {
            i += 1;
        }
    }
    assert!(!tables.is_empty(), "{name}: no table");
    tables
}

fn assert_report(report: &Report) {
    let md = report.file(&format!("{}.md", report.name)).unwrap();
    assert_eq!(md, report.markdown);
    assert_complete_tables(&report.name, md);
    assert!(md.contains("Counterexamples to the sufficient condition"));
    let mut svgs = 0;
    for (path, text) in &report.files {
        if path.ends_with(".svg") {
            assert_well_formed_svg(path, text);
            svgs += 1;
        }
        if path.ends_with(".csv") {
            let mut lines = text.lines();
            let width = lines.next().unwrap().split(',').count();
            for l in lines {
                if !l.contains('"') {
                    assert_eq!(l.split(',').count(), width, "{path}: {l}");
                }
            }
        }
    }
    assert!(svgs >= 1, "{}: no SVG", report.name);
    assert!(report.json.is_object());
}

#[test]
fn a_tiny_map_gives_a_complete_table_and_a_well_formed_heatmap() {
    let cfg = map::MapConfig {
        cells: (3, 3),
        headings: 1,
        runs: 1,
    };
    let report = map::study(&cfg, &common(vec![SweepKind::Default])).unwrap();
    assert_report(&report);
    // The summary table, then a 3-row matrix of rates and one of times.
    let tables = assert_complete_tables("map", &report.markdown);
    assert_eq!(tables, vec![1, 3, 3]);
    // Every cell is in the CSV: played once per sweep, or skipped with a reason.
    let csv = report.file("map.csv").unwrap();
    assert_eq!(csv.lines().count(), 1 + 9);
    let cells = map::grid(&Scenario::paper(), (3, 3));
    let played = cells.iter().filter(|c| c.skipped.is_none()).count();
    assert!(
        played > 0 && played < 9,
        "the gate corner's cell is skipped, the rest played"
    );
    assert_eq!(csv.matches(",played,").count(), played);
}

#[test]
fn two_values_of_two_parameters_give_tables_plots_and_a_refusal() {
    let cfg = params::ParamsConfig {
        runs: 2,
        sets: vec![
            (params::Param::Sensing, vec![0.75, 1.25]),
            // 0.5 m at the corner puts P1 closer than r to the side wall: refused, reported.
            (params::Param::Gate, vec![0.5, 2.0]),
        ],
    };
    let report = params::study(&cfg, &common(vec![SweepKind::Default])).unwrap();
    assert_report(&report);
    let tables = assert_complete_tables("params", &report.markdown);
    assert_eq!(
        tables,
        vec![2, 1],
        "two sensing values; one gate value played"
    );
    assert!(report
        .markdown
        .contains("gate = 0.5: scenario field `environment.gate`"));
    assert!(report.file("params-sensing.svg").is_some());
    assert!(report.file("params-gate.svg").is_some());
    assert_eq!(report.file("params.csv").unwrap().lines().count(), 1 + 3);
}

#[test]
fn two_random_rooms_with_two_games_each() {
    let cfg = rooms::RoomsConfig { rooms: 2, runs: 2 };
    let report = rooms::study(&cfg, &common(vec![SweepKind::Default, SweepKind::Paper])).unwrap();
    assert_report(&report);
    let tables = assert_complete_tables("rooms", &report.markdown);
    assert_eq!(tables[0], 4, "two rooms × two sweeps");
    for k in 0..2 {
        let text = report.file(&format!("rooms/room-{k:02}.toml")).unwrap();
        let s = Scenario::from_toml(text).unwrap();
        assert_eq!(s.name, format!("room-{k:02}"));
    }
    // The files land in a directory, and a re-run replaces them.
    let dir = TempDir::new("rooms");
    let written = study::write_report(&dir.0, &report).unwrap();
    assert!(written.iter().all(|p| p.exists()));
    assert!(dir.0.join("rooms.md").exists() && dir.0.join("rooms.svg").exists());
}

#[test]
fn the_random_room_generator_is_deterministic_and_its_rooms_validate() {
    let mut distinct = std::collections::BTreeSet::new();
    for k in 0..60 {
        let seed = rooms::room_seed(3, k);
        let a = rooms::random_room(seed).unwrap();
        let b = rooms::random_room(seed).unwrap();
        assert_eq!(a, b, "room {k}: same seed, same room");
        let again = Scenario::from_toml(&a.to_toml()).unwrap();
        assert_eq!(again.vertices, a.vertices);
        assert!(a.vertices.len() >= 3 && a.vertices.len() <= 10);
        let area = rooms::polygon_area(&a.vertices);
        assert!(
            area > 0.0 && area <= rooms::AREA_RANGE[1] + 0.1,
            "room {k}: area {area}"
        );
        let [o1, o2] = a.gate;
        assert!(((o2[0] - o1[0]).hypot(o2[1] - o1[1]) - rooms::GATE_WIDTH).abs() < 1e-6);
        // A game can be set up in it (the world finds a random evader start).
        pegsim_world::World::new(a.clone(), 1).unwrap();
        distinct.insert(format!("{:?}", a.vertices));
    }
    assert_eq!(distinct.len(), 60, "different seeds, different rooms");
}

/// An escaped game of a wide-gate variant (the paper sweep lets many through).
fn an_escape() -> (Scenario, pegsim_world::GameSummary) {
    let wide = params::Param::Gate
        .variant(&Scenario::paper(), 6.0)
        .unwrap();
    let played = study::with_sweep(&wide, SweepKind::Paper);
    for i in 0..200 {
        let g = pegsim_lab::simulate(played.clone(), game_seed(2, i), &mut ()).unwrap();
        if g.outcome == "escaped" {
            return (played, g);
        }
    }
    panic!("no escape in 200 wide-gate games");
}

#[test]
fn a_counterexample_file_replays_its_game() {
    let (played, g) = an_escape();
    let text = counter::replay_toml(&played, &g, "test").unwrap();
    assert!(text.starts_with("# seed = "));
    assert_eq!(counter::replay_seed(&text), Some(g.seed));
    let dir = TempDir::new("replay");
    let path = dir.0.join("replay.toml");
    std::fs::write(&path, &text).unwrap();
    let scenario = Scenario::load(&path).unwrap();
    assert_eq!(scenario.sweep, SweepKind::Paper);
    let again =
        pegsim_lab::simulate(scenario, counter::replay_seed(&text).unwrap(), &mut ()).unwrap();
    assert_eq!(again.outcome, g.outcome);
    assert_eq!(again.evader_start, g.evader_start);
    assert_eq!(
        again.trajectory_hash, g.trajectory_hash,
        "the very same game"
    );
}

#[test]
fn only_held_and_escaped_games_are_saved_and_stale_ones_are_removed() {
    let (played, g) = an_escape();
    let mut refuting = g.clone();
    refuting.sufficient_condition = Some(true);
    let mut held_captured = g.clone();
    held_captured.sufficient_condition = Some(true);
    held_captured.outcome = "captured".into();
    let found =
        counter::collect("params", "gate 6", &played, [&g, &refuting, &held_captured]).unwrap();
    assert_eq!(
        found.len(),
        usize::from(g.sufficient_condition == Some(true)) + 1
    );
    let c = found.last().unwrap();
    assert!(c
        .path()
        .starts_with("counterexamples/params-gate_6-paper-seed"));
    // The saved file replays the game it was saved from (whatever the label says of it).
    let scenario = Scenario::from_toml(&c.toml).unwrap();
    let again =
        pegsim_lab::simulate(scenario, counter::replay_seed(&c.toml).unwrap(), &mut ()).unwrap();
    assert_eq!(again.outcome, "escaped");

    // A re-run of the study removes its old counterexamples, not other studies'.
    let dir = TempDir::new("stale");
    let cx = dir.0.join(counter::DIR);
    std::fs::create_dir_all(&cx).unwrap();
    std::fs::write(cx.join("params-old-default-seed1.toml"), "x").unwrap();
    std::fs::write(cx.join("rooms-old-default-seed1.toml"), "x").unwrap();
    let report = Report {
        name: "params".into(),
        markdown: String::new(),
        files: vec![(c.path(), c.toml.clone())],
        counterexamples: found.clone(),
        json: serde_json::json!({}),
        batch: None,
    };
    study::write_report(&dir.0, &report).unwrap();
    assert!(!cx.join("params-old-default-seed1.toml").exists());
    assert!(cx.join("rooms-old-default-seed1.toml").exists());
    assert!(dir.0.join(c.path()).exists());
}

/// Game 306 of the paper sweep of `pegsim study table1 --seed 1`: a counterexample when this was
/// written (the condition held at detection at 4.9 s; the pursuers lost the evader in a corner and
/// it escaped at 42.6 s). If a change to the strategy captures it now, the test falls back to
/// any escape, which exercises the same file round trip.
const KNOWN_COUNTEREXAMPLE: (u64, u64) = (1, 306);

#[test]
fn a_saved_counterexample_replays_to_the_same_outcome() {
    let paper = study::with_sweep(&Scenario::paper(), SweepKind::Paper);
    let (base, index) = KNOWN_COUNTEREXAMPLE;
    let g = pegsim_lab::simulate(paper.clone(), game_seed(base, index), &mut ()).unwrap();
    let (played, g, genuine) = if counter::refutes(&g) {
        (paper, g, true)
    } else {
        eprintln!(
            "game {index} of seed {base} is no longer a counterexample ({}); using an escape",
            g.outcome
        );
        let (p, e) = an_escape();
        (p, e, false)
    };
    let found = if genuine {
        counter::collect("table1", "paper-room", &played, [&g]).unwrap()
    } else {
        vec![counter::Counterexample {
            study: "table1".into(),
            label: "escape".into(),
            toml: counter::replay_toml(&played, &g, "an escape").unwrap(),
            summary: g.clone(),
        }]
    };
    assert_eq!(found.len(), 1);
    let dir = TempDir::new("known");
    let report = Report {
        name: "table1".into(),
        markdown: String::new(),
        files: found.iter().map(|c| (c.path(), c.toml.clone())).collect(),
        counterexamples: found.clone(),
        json: serde_json::json!({}),
        batch: None,
    };
    study::write_report(&dir.0, &report).unwrap();
    let path = dir.0.join(found[0].path());
    let text = std::fs::read_to_string(&path).unwrap();
    let seed = counter::replay_seed(&text).unwrap();
    assert_eq!(seed, g.seed);
    let scenario = Scenario::load(&path).unwrap();
    let again = pegsim_lab::simulate(scenario, seed, &mut ()).unwrap();
    assert_eq!(again.outcome, g.outcome);
    assert_eq!(again.sufficient_condition, g.sufficient_condition);
    assert_eq!(again.trajectory_hash, g.trajectory_hash);
    assert_eq!(counter::refutes(&again), genuine);
}

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: StudyArgs,
}

#[test]
fn a_tiny_baselines_study_has_every_pairing_in_its_table_and_plot() {
    let common = common(vec![SweepKind::Paper]);
    let report = study::baselines::study(2, &common).unwrap();
    let tables = assert_complete_tables("baselines", &report.markdown);
    // paper, improved, greedy with the one sweep; voronoi and gate-guard: 5 × 3 evaders.
    assert_eq!(tables, vec![15]);
    let svg = report.file("baselines.svg").unwrap();
    assert_well_formed_svg("baselines.svg", svg);
    for name in ["gate-guard", "voronoi", "improved", "greedy"] {
        assert!(svg.contains(name), "{name} not in the plot");
    }
    let csv = report.file("baselines.csv").unwrap();
    assert_eq!(csv.lines().count(), 1 + 15);
    assert!(csv.contains("\npaper,paper,gate-aware,2,"), "{csv}");
    // Each pairing plays exactly the games of the batch with the same strategies and seed.
    let p = study::baselines::Pairing {
        pursuers: pegsim_interfaces::scenario::PursuerStrategy::GateGuard,
        sweep: None,
        evader: pegsim_interfaces::scenario::EvaderStrategy::RandomWalk,
    };
    let played: Vec<_> = (0..2)
        .map(|i| pegsim_lab::inproc::simulate(p.scenario(), game_seed(11, i), &mut ()).unwrap())
        .collect();
    let pairings = report.json["pairings"].as_array().unwrap();
    let row = pairings
        .iter()
        .find(|r| r["pursuers"] == "gate-guard" && r["evader"] == "random-walk")
        .unwrap();
    assert_eq!(row["figures"]["runs"], 2);
    for outcome in ["captured", "escaped", "timeout"] {
        let n = played.iter().filter(|g| g.outcome == outcome).count() as u64;
        assert_eq!(row["figures"][outcome].as_u64(), Some(n), "{outcome}");
    }
}

#[test]
fn the_command_line_takes_flags_after_the_study() {
    let cli = Cli::try_parse_from([
        "study",
        "map",
        "--cells",
        "5x4",
        "--headings",
        "2",
        "--runs",
        "3",
        "--seed",
        "9",
        "--jobs",
        "1",
        "--out",
        "x",
        "--json",
        "--sweep",
        "paper",
    ])
    .unwrap();
    let a = cli.args;
    assert!(matches!(
        a.what,
        StudyWhat::Map {
            cells: (5, 4),
            headings: 2
        }
    ));
    assert_eq!(
        (a.runs, a.seed, a.jobs, a.json),
        (Some(3), 9, Some(1), true)
    );
    assert_eq!(a.sweep.sweeps(), vec![SweepKind::Paper]);
    assert!(Cli::try_parse_from(["study", "map", "--cells", "0x3"]).is_err());
    assert!(Cli::try_parse_from(["study", "table1", "--runs", "0"]).is_err());
    assert!(Cli::try_parse_from(["study", "table1"]).is_ok());
    assert!(matches!(
        Cli::try_parse_from(["study", "baselines", "--runs", "5"])
            .unwrap()
            .args
            .what,
        StudyWhat::Baselines
    ));
}
