//! The JSON of each message type: Foxglove's primitives as their schemas spell them, and
//! pegsim's game state. Every function returns a `serde_json::Value` that validates against
//! its topic's schema (checked by the Python suite against the vendored schemas).
#![allow(clippy::disallowed_methods)]

use pegsim_interfaces::{N_PURSUERS, N_ROBOTS};
use serde_json::{json, Value};

use super::{robot_name, SceneInfo, TickState, BODY_HEIGHT_M, CIRCLE_POINTS};
use crate::export::{outcome_name, phase_name, role_name};

/// `/room`: the walls as a line loop and the gate as a thicker amber segment, in `world`.
pub(super) fn room(info: &SceneInfo, t_ns: u64) -> Value {
    let walls: Vec<Value> = info
        .vertices
        .iter()
        .map(|&[x, y]| point(x, y, 0.0))
        .collect();
    let gate: Vec<Value> = info.gate.iter().map(|&[x, y]| point(x, y, 0.0)).collect();
    let mut entity = entity(t_ns, "world", "room", false);
    entity["lines"] = json!([
        line(LINE_LOOP, 0.03, walls, WALL_COLOUR),
        line(LINE_STRIP, 0.08, gate, GATE_COLOUR),
    ]);
    json!({ "deletions": [], "entities": [entity] })
}

/// `/robots`: per robot its body, heading arrow, sensing circle and label, frame-locked.
pub(super) fn robots(info: &SceneInfo, t_ns: u64, roles: &[u8; N_PURSUERS]) -> Value {
    let r = info.radius;
    let d = info.sensing_range;
    let circle: Vec<Value> = (0..CIRCLE_POINTS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / CIRCLE_POINTS as f64;
            point(d * a.cos(), d * a.sin(), 0.0)
        })
        .collect();
    let entities: Vec<Value> = (0..N_ROBOTS)
        .map(|i| {
            let name = robot_name(i);
            let rgba = ROBOT_COLOURS[i];
            let label = match i.checked_sub(1).and_then(|k| roles.get(k)) {
                Some(&role) => format!("{} {}", name.to_uppercase(), role_name(role)),
                None => "evader".to_string(),
            };
            let mut e = entity(t_ns, &name, &name, true);
            e["cylinders"] = json!([{
                "pose": pose(0.0, 0.0, BODY_HEIGHT_M / 2.0, 0.0),
                "size": { "x": 2.0 * r, "y": 2.0 * r, "z": BODY_HEIGHT_M },
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": colour(rgba),
            }]);
            e["arrows"] = json!([{
                "pose": pose(0.0, 0.0, BODY_HEIGHT_M, 0.0),
                "shaft_length": round(1.2 * r),
                "shaft_diameter": round(0.25 * r),
                "head_length": round(0.6 * r),
                "head_diameter": round(0.6 * r),
                "color": colour(WHITE),
            }]);
            e["lines"] = json!([line(LINE_LOOP, 0.01, circle.clone(), faded(rgba))]);
            e["texts"] = json!([{
                "pose": pose(0.0, 0.0, BODY_HEIGHT_M + 0.15, 0.0),
                "billboard": true,
                "font_size": 14.0,
                "scale_invariant": true,
                "color": colour(rgba),
                "text": label,
            }]);
            e
        })
        .collect();
    json!({ "deletions": [], "entities": entities })
}

/// An RGBA colour.
type Rgba = [f64; 4];

/// Robot colours by index, as in the SVG plots: evader red, P1 blue, P2 green, P3 purple.
const ROBOT_COLOURS: [Rgba; N_ROBOTS] = [
    [0.839, 0.153, 0.157, 1.0],
    [0.122, 0.467, 0.706, 1.0],
    [0.173, 0.627, 0.173, 1.0],
    [0.580, 0.404, 0.741, 1.0],
];
const WALL_COLOUR: Rgba = [0.85, 0.85, 0.85, 1.0];
const GATE_COLOUR: Rgba = [0.941, 0.627, 0.0, 1.0];
const WHITE: Rgba = [1.0, 1.0, 1.0, 1.0];

/// `foxglove.LinePrimitive` types.
pub(super) const LINE_STRIP: u8 = 0;
pub(super) const LINE_LOOP: u8 = 1;
/// `foxglove.LogLevel` values.
pub(super) const LOG_INFO: u8 = 2;
pub(super) const LOG_WARNING: u8 = 3;

fn faded(c: Rgba) -> Rgba {
    [c[0], c[1], c[2], 0.45]
}

fn colour(c: Rgba) -> Value {
    json!({ "r": c[0], "g": c[1], "b": c[2], "a": c[3] })
}

/// Round to a micrometre (or 10⁻⁶ of a quaternion component); non-finite becomes 0, which
/// JSON could not carry anyway.
fn round(v: f64) -> f64 {
    if v.is_finite() {
        (v * 1e6).round() / 1e6
    } else {
        0.0
    }
}

fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A rounded number; zero is written `0`, not `0.0` (every file has a great many).
fn num(v: f64) -> Value {
    let v = round(v);
    if v == 0.0 {
        json!(0)
    } else {
        json!(v)
    }
}

fn point(x: f64, y: f64, z: f64) -> Value {
    json!({ "x": num(x), "y": num(y), "z": num(z) })
}

/// A pose at (x, y, z) turned `heading` about z.
fn pose(x: f64, y: f64, z: f64, heading: f64) -> Value {
    let half = if heading.is_finite() {
        heading / 2.0
    } else {
        0.0
    };
    json!({
        "position": point(x, y, z),
        "orientation": { "x": 0, "y": 0, "z": num(half.sin()), "w": num(half.cos()) },
    })
}

/// A scene entity with no primitives yet, living until replaced.
fn entity(t_ns: u64, frame_id: &str, id: &str, frame_locked: bool) -> Value {
    json!({
        "timestamp": time(t_ns),
        "frame_id": frame_id,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
        "lines": [], "triangles": [], "texts": [], "models": [],
    })
}

fn line(kind: u8, thickness: f64, points: Vec<Value>, c: Rgba) -> Value {
    json!({
        "type": kind,
        "pose": pose(0.0, 0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": false,
        "points": points,
        "color": colour(c),
        "colors": [],
        "indices": [],
    })
}

pub(super) fn log(t_ns: u64, level: u8, message: String) -> Value {
    json!({
        "timestamp": time(t_ns),
        "level": level,
        "message": message,
        "name": "pegsim",
        "file": "",
        "line": 0,
    })
}

/// `/tf`: `world → <robot>` for every robot.
pub(super) fn transforms(t_ns: u64, poses: &[[f64; 3]; N_ROBOTS]) -> Value {
    let transforms: Vec<Value> = poses
        .iter()
        .enumerate()
        .map(|(i, &[x, y, heading])| {
            let p = pose(x, y, 0.0, heading);
            json!({
                "timestamp": time(t_ns),
                "parent_frame_id": "world",
                "child_frame_id": robot_name(i),
                "translation": p["position"],
                "rotation": p["orientation"],
            })
        })
        .collect();
    json!({ "transforms": transforms })
}

pub(super) fn poses_in_frame(t_ns: u64, points: &[[f64; 3]]) -> Value {
    let poses: Vec<Value> = points.iter().map(|&[x, y, h]| pose(x, y, 0.0, h)).collect();
    json!({ "timestamp": time(t_ns), "frame_id": "world", "poses": poses })
}

pub(super) fn game_state(state: &TickState, t: f64, pursuit: &[f64; N_ROBOTS]) -> Value {
    let [ex, ey, _] = state.poses[0];
    let mut roles = serde_json::Map::new();
    let mut separation = serde_json::Map::new();
    for (k, &role) in state.roles.iter().enumerate() {
        let p = state.poses[k + 1];
        roles.insert(robot_name(k + 1), json!(role_name(role)));
        separation.insert(
            robot_name(k + 1),
            json!(round((p[0] - ex).hypot(p[1] - ey))),
        );
    }
    let travelled: serde_json::Map<String, Value> = pursuit
        .iter()
        .enumerate()
        .map(|(i, &d)| (robot_name(i), json!(round(d))))
        .collect();
    json!({
        "tick": state.tick,
        "time_s": round(t),
        "phase": phase_name(state.phase),
        "roles": roles,
        "outcome": outcome_name(state.outcome),
        "separation_m": separation,
        "pursuit_distance_m": travelled,
    })
}
