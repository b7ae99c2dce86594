//! `pegsim export` (CSV, JSON lines) and `pegsim plot` (SVG) on real games played in process.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]
#![allow(clippy::unwrap_used)]

use pegsim::export::{export, ExportFormat};
use pegsim::plot::{trajectories_svg, PlotError};
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{Phase, N_ROBOTS};
use pegsim_world::recording::{Recorder, Recording};
use pegsim_world::Frame;
use proptest::prelude::*;

/// A seed whose game (paper scenario) goes from sweep to pursuit and ends in a capture.
const SEED: u64 = 3;

const HEADER: &str = "t,\
evader_x,evader_y,evader_heading,evader_vl,evader_vr,\
p1_x,p1_y,p1_heading,p1_vl,p1_vr,\
p2_x,p2_y,p2_heading,p2_vl,p2_vr,\
p3_x,p3_y,p3_heading,p3_vl,p3_vr,\
phase,role_p1,role_p2,role_p3,outcome";

fn game(seed: u64) -> Recording {
    let scenario = Scenario::paper();
    let header = pegsim::inproc::header(&scenario, seed);
    let mut frames: Vec<Frame> = Vec::new();
    pegsim::inproc::simulate(scenario, seed, &mut frames).unwrap();
    Recording {
        header,
        frames,
        torn: None,
    }
}

fn export_text(recording: &Recording, format: ExportFormat) -> String {
    let mut out = Vec::new();
    export(recording, format, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

/// x, y, heading, vl, vr of every robot, in column order.
fn numbers(frame: &Frame) -> Vec<f64> {
    (0..N_ROBOTS)
        .flat_map(|r| {
            let [x, y, h] = frame.poses[r];
            let [vl, vr] = frame.wheels[r];
            [x, y, h, vl, vr]
        })
        .collect()
}

fn phase_name(code: u8) -> &'static str {
    Phase::from_code(code).unwrap().as_str()
}

fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn csv_has_one_exact_row_per_frame() {
    let recording = game(SEED);
    let frames = &recording.frames;
    let text = export_text(&recording, ExportFormat::Csv);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), frames.len() + 1);
    assert!(text.ends_with('\n'));
    assert_eq!(lines[0], HEADER);

    let columns = HEADER.split(',').count();
    for (frame, line) in frames.iter().zip(&lines[1..]) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), columns, "tick {}: {line}", frame.tick);
        let t: f64 = cells[0].parse().unwrap();
        assert!(
            same_bits(t, frame.time),
            "tick {}: t {} vs {}",
            frame.tick,
            cells[0],
            frame.time
        );
        for (i, (cell, want)) in cells[1..=20].iter().zip(numbers(frame)).enumerate() {
            let got: f64 = cell.parse().unwrap();
            assert!(
                same_bits(got, want),
                "tick {}, column {}: {cell} reads back as {got:?}, frame has {want:?}",
                frame.tick,
                HEADER.split(',').nth(i + 1).unwrap()
            );
        }
        assert_eq!(cells[21], phase_name(frame.phase), "tick {}", frame.tick);
        for k in 0..3 {
            let role = pegsim_interfaces::Role::from_code(frame.roles[k]).unwrap();
            assert_eq!(cells[22 + k], role.as_str(), "tick {}", frame.tick);
        }
        let outcome = pegsim_interfaces::Outcome::from_code(frame.outcome).unwrap();
        assert_eq!(cells[25], outcome.as_str(), "tick {}", frame.tick);
    }

    // The phase column turns from sweep to pursuit exactly where the frames do.
    let change = frames
        .iter()
        .position(|f| f.phase != Phase::Sweep.code())
        .expect("this seed's game leaves the sweep phase");
    assert!(change > 0);
    assert_eq!(frames[change].phase, Phase::Pursuit.code());
    let phase_of = |row: usize| lines[row + 1].rsplit(',').nth(4).unwrap();
    assert_eq!(phase_of(change - 1), "sweep");
    assert_eq!(phase_of(change), "pursuit");
    assert!((0..change).all(|i| phase_of(i) == "sweep"));
    // The game ended in a capture, reported on the last row only.
    assert!(lines.last().unwrap().ends_with(",captured"));
    assert!(lines[1..lines.len() - 1]
        .iter()
        .all(|l| l.ends_with(",running")));
}

/// The numbers of a JSON line in text order, read with `str::parse` (exact), not through
/// serde_json's number parser (best effort without its `float_roundtrip` feature).
fn json_numbers(line: &str) -> Vec<f64> {
    line.split(|c: char| ",:{}[]".contains(c))
        .filter_map(|token| token.parse::<f64>().ok())
        .collect()
}

#[test]
fn jsonl_has_one_object_per_frame_with_the_frame_values() {
    let recording = game(SEED);
    let frames = &recording.frames;
    let text = export_text(&recording, ExportFormat::Jsonl);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), frames.len());
    for (frame, line) in frames.iter().zip(&lines) {
        let value: serde_json::Value = serde_json::from_str(line).unwrap();
        let object = value.as_object().unwrap();
        let keys: Vec<&str> = object.keys().map(String::as_str).collect();
        let mut want = vec![
            "t", "tick", "evader", "p1", "p2", "p3", "phase", "roles", "outcome",
        ];
        want.sort_unstable();
        let mut keys_sorted = keys.clone();
        keys_sorted.sort_unstable();
        assert_eq!(keys_sorted, want);
        assert_eq!(value["tick"].as_u64(), Some(frame.tick));
        assert_eq!(value["phase"], phase_name(frame.phase));
        let roles: Vec<&str> = value["roles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap())
            .collect();
        let want_roles: Vec<&str> = frame
            .roles
            .iter()
            .map(|&r| pegsim_interfaces::Role::from_code(r).unwrap().as_str())
            .collect();
        assert_eq!(roles, want_roles);
        let outcome = pegsim_interfaces::Outcome::from_code(frame.outcome).unwrap();
        assert_eq!(value["outcome"], outcome.as_str());
        for (r, name) in ["evader", "p1", "p2", "p3"].iter().enumerate() {
            let robot = value[*name].as_object().unwrap();
            let fields: Vec<&str> = robot.keys().map(String::as_str).collect();
            assert_eq!(fields.len(), 5, "{fields:?}");
            let want = [
                frame.poses[r][0],
                frame.poses[r][1],
                frame.poses[r][2],
                frame.wheels[r][0],
                frame.wheels[r][1],
            ];
            for (key, want) in ["x", "y", "heading", "vl", "vr"].iter().zip(want) {
                let got = robot[*key].as_f64().unwrap();
                // serde_json's default float parser is best effort (a few units in the last
                // place); the exact check on the text follows below.
                assert!(
                    (got - want).abs() <= 1e-15 * want.abs(),
                    "tick {} {name}.{key}: {got:?} vs {want:?}",
                    frame.tick
                );
            }
        }
        // Exactly: t, tick, then the five numbers of each robot, in key order, bit for bit.
        let mut want = vec![frame.time, frame.tick as f64];
        want.extend(numbers(frame));
        let got = json_numbers(line);
        assert_eq!(got.len(), want.len(), "{line}");
        for (g, w) in got.iter().zip(&want) {
            assert!(
                same_bits(*g, *w),
                "tick {}: {g:?} vs {w:?} in {line}",
                frame.tick
            );
        }
        // Key order as documented.
        let t_at = line.find("\"t\":").unwrap();
        let order: Vec<usize> = [
            "\"tick\":",
            "\"evader\":",
            "\"p1\":",
            "\"p2\":",
            "\"p3\":",
            "\"phase\":",
            "\"roles\":",
            "\"outcome\":",
        ]
        .iter()
        .map(|k| line.find(k).unwrap())
        .collect();
        assert!(
            t_at < order[0] && order.windows(2).all(|w| w[0] < w[1]),
            "{line}"
        );
    }
}

#[test]
fn unknown_codes_are_written_as_unknown() {
    let mut recording = game(11);
    let frame = &mut recording.frames[0];
    frame.phase = 9;
    frame.roles = [0, 77, 3];
    frame.outcome = 200;
    let csv = export_text(&recording, ExportFormat::Csv);
    let row = csv.lines().nth(1).unwrap();
    assert!(
        row.ends_with(",unknown(9),none,unknown(77),encloser,unknown(200)"),
        "{row}"
    );
    let jsonl = export_text(&recording, ExportFormat::Jsonl);
    let value: serde_json::Value = serde_json::from_str(jsonl.lines().next().unwrap()).unwrap();
    assert_eq!(value["phase"], "unknown(9)");
    assert_eq!(
        value["roles"],
        serde_json::json!(["none", "unknown(77)", "encloser"])
    );
    assert_eq!(value["outcome"], "unknown(200)");
    // The plot draws it too.
    let svg = trajectories_svg(&recording).unwrap();
    assert_tags_balance(&svg);
}

#[test]
fn a_recording_without_frames_exports_only_the_header() {
    let mut recording = game(11);
    recording.frames.clear();
    assert_eq!(
        export_text(&recording, ExportFormat::Csv),
        format!("{HEADER}\n")
    );
    assert_eq!(export_text(&recording, ExportFormat::Jsonl), "");
}

#[test]
fn export_reads_back_from_a_recording_file() {
    // Through the real file format: Recorder, then read_bytes.
    let recording = game(11);
    let mut recorder = Recorder::new(Vec::new(), &recording.header).unwrap();
    for frame in &recording.frames {
        recorder.write_frame(frame).unwrap();
    }
    let bytes = recorder.into_inner().unwrap();
    let read = pegsim_world::recording::read_bytes(&bytes).unwrap();
    assert_eq!(
        export_text(&read, ExportFormat::Csv),
        export_text(&recording, ExportFormat::Csv)
    );
}

/// Every element opens and closes in order (`<x ...>` … `</x>`, or `<x .../>`).
fn assert_tags_balance(svg: &str) {
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = svg;
    let mut count = 0;
    while let Some(open) = rest.find('<') {
        let close = rest[open..]
            .find('>')
            .map(|c| open + c)
            .expect("a tag that never ends");
        let tag = &rest[open + 1..close];
        assert!(!tag.contains('<'), "a '<' inside a tag: {tag:?}");
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(
                stack.pop(),
                Some(name.trim()),
                "closing </{name}> out of order"
            );
        } else if !tag.starts_with('!') && !tag.starts_with('?') {
            let name = tag
                .split(|c: char| c.is_whitespace() || c == '/')
                .next()
                .unwrap();
            assert!(!name.is_empty(), "empty tag name");
            // Attribute values are quoted and hold no quote.
            assert_eq!(
                tag.matches('"').count() % 2,
                0,
                "unbalanced quotes in <{tag}>"
            );
            if !tag.ends_with('/') {
                stack.push(name);
            }
            count += 1;
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "unclosed elements: {stack:?}");
    assert!(count > 10);
}

#[test]
fn svg_of_a_full_game_is_small_well_formed_and_complete() {
    let recording = game(SEED);
    let svg = trajectories_svg(&recording).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_tags_balance(&svg);
    for tag in ["polyline", "circle", "text"] {
        let opened = svg.matches(&format!("<{tag} ")).count();
        let closed = svg.matches(&format!("</{tag}>")).count()
            + svg
                .split(&format!("<{tag} "))
                .skip(1)
                .filter(|s| s.split('>').next().unwrap().ends_with('/'))
                .count();
        assert_eq!(opened, closed, "<{tag}>");
        assert!(opened > 0, "no <{tag}>");
    }
    assert!(svg.contains("id=\"gate\""));
    assert!(svg.contains(">gate</text>"));
    assert!(svg.contains("id=\"legend\""));
    for phase in ["sweep phase", "pursuit phase", "capture phase"] {
        assert!(svg.contains(phase), "legend lacks {phase}");
    }
    assert!(svg.contains("id=\"scale-bar\"") && svg.contains(">1 m</text>"));
    assert_eq!(svg.matches("class=\"start\"").count(), 4);
    assert_eq!(svg.matches("class=\"end\"").count(), 4);
    for label in ["E", "P1", "P2", "P3"] {
        assert!(
            svg.contains(&format!(">{label}</text>")),
            "no label {label}"
        );
    }
    assert!(svg.contains("captured"), "the title names the outcome");
    let end_time = format!("{:.2} s", recording.frames.len() as f64 * 0.01);
    assert!(
        svg.contains(&end_time),
        "the title gives the game time {end_time}"
    );
    // Both phases this game went through are drawn, for every robot.
    assert_eq!(svg.matches("<polyline class=\"sweep\"").count(), 4);
    assert_eq!(svg.matches("<polyline class=\"pursuit\"").count(), 4);
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    assert!(svg.len() < 500_000, "{} bytes", svg.len());
    // Thinning really thins: far fewer points than frames × robots.
    let points = svg.matches(',').count();
    assert!(
        points < recording.frames.len() * N_ROBOTS / 2,
        "{points} points"
    );
}

#[test]
fn svg_of_a_timeout_length_wiggly_game_stays_under_half_a_megabyte() {
    // Worst case for thinning: every robot turns at every tick, at full speed, for the whole
    // 120 s timeout.
    let mut recording = game(11);
    let template = recording.frames[0].clone();
    let ticks = 12_000u64;
    let step = 0.005;
    let mut pos = [[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]];
    recording.frames = (0..ticks)
        .map(|tick| {
            let mut frame = template.clone();
            frame.tick = tick;
            frame.time = tick as f64 * 0.01;
            frame.phase = (tick * 3 / ticks) as u8;
            for (r, p) in pos.iter_mut().enumerate() {
                let heading = (tick as f64 * 0.7 + r as f64).sin() * 3.0 + tick as f64 * 0.001;
                p[0] = (p[0] + step * heading.cos()).clamp(0.2, 6.3);
                p[1] = (p[1] + step * heading.sin()).clamp(0.2, 5.3);
                frame.poses[r] = [p[0], p[1], heading];
            }
            frame.outcome = if tick + 1 == ticks { 3 } else { 0 };
            frame
        })
        .collect();
    let svg = trajectories_svg(&recording).unwrap();
    assert_tags_balance(&svg);
    assert!(svg.contains("timeout at t = 120.00 s"), "title");
    assert_eq!(svg.matches("<polyline class=\"capture\"").count(), 4);
    assert!(svg.len() < 500_000, "{} bytes", svg.len());
}

#[test]
fn svg_of_an_empty_recording_is_an_error() {
    let mut recording = game(11);
    recording.frames.clear();
    let err = trajectories_svg(&recording).unwrap_err();
    assert_eq!(err, PlotError::NoFrames);
    assert!(err.to_string().contains("no frames"), "{err}");
}

#[test]
fn svg_of_a_recording_with_an_invalid_scenario_is_an_error_naming_it() {
    let mut recording = game(11);
    recording.header.scenario_toml = recording
        .header
        .scenario_toml
        .replace("sensing_range = 1.0", "sensing_range = -1.0");
    assert!(
        recording
            .header
            .scenario_toml
            .contains("sensing_range = -1.0"),
        "{}",
        recording.header.scenario_toml
    );
    let err = trajectories_svg(&recording).unwrap_err();
    assert!(matches!(err, PlotError::InvalidScenario(_)), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains("scenario") && text.contains("robots.sensing_range"),
        "{text}"
    );

    recording.header.scenario_toml = "this is not toml".into();
    let err = trajectories_svg(&recording).unwrap_err();
    assert!(err.to_string().contains("invalid scenario"), "{err}");
}

#[test]
fn svg_survives_non_finite_poses() {
    let mut recording = game(11);
    recording.frames[5].poses[2] = [f64::NAN, f64::INFINITY, 0.0];
    let last = recording.frames.len() - 1;
    recording.frames[last].poses[1] = [f64::NAN, 1.0, 0.0];
    let svg = trajectories_svg(&recording).unwrap();
    assert_tags_balance(&svg);
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    assert_eq!(svg.matches("class=\"end\"").count(), 3);
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        -10.0f64..10.0,
        Just(0.0),
        Just(-0.0),
        Just(f64::MIN_POSITIVE),
        Just(f64::MAX),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
    ]
}

proptest! {
    #[test]
    fn csv_numbers_round_trip_bit_for_bit(values in proptest::collection::vec(any_f64(), 21)) {
        let mut recording = game_cache();
        let frame = &mut recording.frames[0];
        frame.time = values[0];
        for r in 0..N_ROBOTS {
            frame.poses[r] = [values[1 + 5 * r], values[2 + 5 * r], values[3 + 5 * r]];
            frame.wheels[r] = [values[4 + 5 * r], values[5 + 5 * r]];
        }
        recording.frames.truncate(1);
        let csv = export_text(&recording, ExportFormat::Csv);
        let row = csv.lines().nth(1).unwrap();
        let got: Vec<f64> = row.split(',').take(21).map(|c| c.parse().unwrap()).collect();
        for (g, w) in got.iter().zip(&values) {
            prop_assert!(same_bits(*g, *w), "{} vs {}", g, w);
        }
        let jsonl = export_text(&recording, ExportFormat::Jsonl);
        prop_assert!(serde_json::from_str::<serde_json::Value>(jsonl.trim_end()).is_ok(), "{}", jsonl);
    }
}

/// One short game, played once for all proptest cases.
fn game_cache() -> Recording {
    static GAME: std::sync::OnceLock<Recording> = std::sync::OnceLock::new();
    GAME.get_or_init(|| game(11)).clone()
}
