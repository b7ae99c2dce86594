//! `pegsim export --format mcap`: a real game played in process, written as MCAP and read back
//! with the `mcap` crate's reader (which checks the CRCs it finds).

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]
#![allow(clippy::unwrap_used)]

use pegsim_geometry::LoadScenario;
use std::collections::BTreeMap;

use pegsim::mcap_export::export_mcap;
use pegsim::scene::Topic;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{Outcome, N_ROBOTS};
use pegsim_world::recording::Recording;
use pegsim_world::Frame;
use serde_json::Value;

/// A seed whose paper game (20.85 s) goes from sweep to pursuit and ends in a capture.
const SEED: u64 = 3;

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

/// Messages by topic: (log time, JSON).
fn read_back(bytes: &[u8]) -> BTreeMap<String, Vec<(u64, Value)>> {
    let mut topics: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for message in mcap::MessageStream::new(bytes).unwrap() {
        let message = message.unwrap();
        assert_eq!(message.channel.message_encoding, "json");
        let schema = message.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let value: Value = serde_json::from_slice(&message.data).unwrap();
        topics
            .entry(message.channel.topic.clone())
            .or_default()
            .push((message.log_time, value));
    }
    topics
}

#[test]
fn a_game_round_trips_through_mcap() {
    let recording = game(SEED);
    let frames = &recording.frames;
    let dt = Scenario::paper().params.dt;
    let bytes = export_mcap(&recording, std::io::Cursor::new(Vec::new()))
        .unwrap()
        .into_inner();
    let topics = read_back(&bytes);

    let names: Vec<String> = Topic::ALL.iter().map(|t| t.name().into_owned()).collect();
    assert_eq!(
        topics
            .keys()
            .cloned()
            .collect::<std::collections::BTreeSet<_>>(),
        names.iter().cloned().collect(),
        "every topic carries messages"
    );

    // One /tf per tick, at tick × dt, with the frame's poses to a micrometre.
    let tf = &topics["/tf"];
    assert_eq!(tf.len(), frames.len());
    for ((log_time, value), frame) in tf.iter().zip(frames) {
        assert_eq!(*log_time, (frame.tick as f64 * dt * 1e9).round() as u64);
        let transforms = value["transforms"].as_array().unwrap();
        assert_eq!(transforms.len(), N_ROBOTS);
        for (i, t) in transforms.iter().enumerate() {
            assert_eq!(t["parent_frame_id"], "world");
            let [x, y, heading] = frame.poses[i];
            let tx = t["translation"]["x"].as_f64().unwrap();
            let ty = t["translation"]["y"].as_f64().unwrap();
            assert!(
                (tx - x).abs() <= 1e-6 && (ty - y).abs() <= 1e-6,
                "tick {}",
                frame.tick
            );
            let qz = t["rotation"]["z"].as_f64().unwrap();
            let qw = t["rotation"]["w"].as_f64().unwrap();
            let back = 2.0 * qz.atan2(qw);
            let wrapped = (back - heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(wrapped.abs() < 1e-5, "heading at tick {}", frame.tick);
        }
    }

    // The room once, at time 0, with the scenario's vertices and gate.
    let room = &topics["/room"];
    assert_eq!(room.len(), 1);
    let lines = room[0].1["entities"][0]["lines"].as_array().unwrap();
    assert_eq!(lines[0]["points"].as_array().unwrap().len(), 4);
    assert_eq!(lines[0]["type"], 1, "the walls are a line loop");
    assert_eq!(lines[1]["points"][1]["x"], 1.0, "the gate runs to (1, 0)");

    // Robots: four frame-locked entities, with a sensing circle of radius D.
    let robots = &topics["/robots"][0].1["entities"];
    assert_eq!(robots.as_array().unwrap().len(), N_ROBOTS);
    for robot in robots.as_array().unwrap() {
        assert_eq!(robot["frame_locked"], true);
        assert_eq!(robot["frame_id"], robot["id"]);
        let circle = robot["lines"][0]["points"].as_array().unwrap();
        for p in circle {
            let r = p["x"].as_f64().unwrap().hypot(p["y"].as_f64().unwrap());
            assert!((r - 1.0).abs() < 1e-5, "sensing circle radius {r}");
        }
    }

    // Game state per tick, with the frame's phase and the final outcome.
    let state = &topics["/game/state"];
    assert_eq!(state.len(), frames.len());
    assert_eq!(state.last().unwrap().1["outcome"], "captured");
    assert_eq!(frames.last().unwrap().outcome, Outcome::Captured.code());

    // Events: the start, each phase change, the first detection and the capture, in order.
    let events: Vec<&str> = topics["/events"]
        .iter()
        .map(|(_, v)| v["message"].as_str().unwrap())
        .collect();
    let phase_changes = frames
        .windows(2)
        .filter(|w| w[0].phase != w[1].phase)
        .count();
    assert!(phase_changes >= 1, "seed {SEED} goes from sweep to pursuit");
    assert_eq!(
        events.iter().filter(|e| e.starts_with("phase ")).count(),
        phase_changes
    );
    assert!(events[0].starts_with("game starts"));
    assert!(events.iter().any(|e| e.starts_with("first detection")));
    assert!(events.last().unwrap().starts_with("game over: captured"));

    // Trajectories: each ends at the robot's last recorded position, thinned.
    for i in 0..N_ROBOTS {
        let path = &topics[&Topic::Trajectory(i).name().into_owned()];
        let poses = path.last().unwrap().1["poses"].as_array().unwrap();
        assert!(
            poses.len() < frames.len() / 10,
            "{} poses kept",
            poses.len()
        );
        let last = poses.last().unwrap();
        let [x, y, _] = frames.last().unwrap().poses[i];
        assert!((last["position"]["x"].as_f64().unwrap() - x).abs() <= 1e-6);
        assert!((last["position"]["y"].as_f64().unwrap() - y).abs() <= 1e-6);
    }

    // Log times never go back.
    let mut all: Vec<u64> = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        all.push(message.unwrap().log_time);
    }
    assert!(all.windows(2).all(|w| w[0] <= w[1]));
}

#[test]
fn a_recording_with_an_invalid_scenario_is_refused_with_the_reason() {
    let mut recording = game(SEED);
    recording.header.scenario_toml =
        "[environment]\nvertices = [[0,0],[1,0]]\ngate = [[0,0],[1,0]]\n".into();
    let err = export_mcap(&recording, std::io::Cursor::new(Vec::new()))
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("invalid scenario") && err.contains("at least 3 vertices"),
        "{err}"
    );
}

#[test]
fn a_recording_without_frames_is_a_valid_file_with_no_messages() {
    let mut recording = game(SEED);
    recording.frames.clear();
    let bytes = export_mcap(&recording, std::io::Cursor::new(Vec::new()))
        .unwrap()
        .into_inner();
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 0);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.channels.len(), Topic::ALL.len());
}

/// The two rooms a new user wrote by hand, typed to four decimals, play to an end and export.
#[test]
fn hand_written_rooms_play_and_export() {
    for (name, corners) in [
        ("hexagon_four_decimals", 6),
        ("rotated_room_four_decimals", 4),
    ] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../interfaces/tests/scenarios/valid")
            .join(format!("{name}.toml"));
        let scenario = Scenario::load(&path).unwrap();
        assert!(!scenario.warnings.is_empty(), "{name} was snapped");
        let header = pegsim::inproc::header(&scenario, 1);
        let mut frames: Vec<Frame> = Vec::new();
        let summary = pegsim::inproc::simulate(scenario, 1, &mut frames).unwrap();
        let last = frames.last().unwrap();
        assert_ne!(last.outcome, Outcome::Running.code(), "{name}: {summary:?}");
        let recording = Recording {
            header,
            frames,
            torn: None,
        };
        let bytes = export_mcap(&recording, std::io::Cursor::new(Vec::new()))
            .unwrap()
            .into_inner();
        let topics = read_back(&bytes);
        let walls = &topics["/room"][0].1["entities"][0]["lines"][0]["points"];
        assert_eq!(walls.as_array().unwrap().len(), corners, "{name}");
    }
}
