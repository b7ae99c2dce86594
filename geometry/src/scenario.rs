//! Scenario validation: a parsed [`ScenarioFile`] becomes a [`Scenario`] here, where the plane
//! geometry lives (`pegsim-interfaces` holds the schema and the parser, and stays data).
//!
//! Files are written by people, who type coordinates to a few decimals. So a gate end or a
//! vertex within [`SNAP_TOLERANCE_M`] (1 mm) of where it must lie is accepted and moved there,
//! with a warning naming the distance ([`Scenario::warnings`]): a gate end onto its edge (or
//! onto the corner it is meant to be at), a vertex that runs (nearly) straight between its
//! neighbours is dropped. Further off is refused as before, and the message says by how much.
//! The scenario's `source` holds the snapped file, so a recording's header replays exactly and
//! quietly.
//!
//! [`LoadScenario`] gives [`Scenario`] its constructors (`paper`, `from_toml`, `load`,
//! `resolve`, `from_file`); bring it into scope with `use pegsim_geometry::LoadScenario;`.

use std::path::Path;

use pegsim_interfaces::scenario::{
    EvaderStart, Scenario, ScenarioError, ScenarioFile, StartSpec, PAPER_TOML,
};
use pegsim_interfaces::truth::MAX_TRUTH_VERTICES;
use pegsim_interfaces::RobotParams;

use crate::{cross, v2, Vec2};

/// How far a gate end or vertex may lie from where it must be and still be moved there, metres.
pub const SNAP_TOLERANCE_M: f64 = 1e-3;

/// Scenario constructors that validate (implemented for [`Scenario`]).
pub trait LoadScenario: Sized {
    /// The built-in scenario `paper` (STRATEGY.md section 1).
    fn paper() -> Self;
    /// Parse and validate TOML text.
    fn from_toml(text: &str) -> Result<Self, ScenarioError>;
    /// Read, parse and validate a file.
    fn load(path: &Path) -> Result<Self, ScenarioError>;
    /// `paper` for the built-in scenario, otherwise a path to a TOML file.
    fn resolve(name_or_path: &str) -> Result<Self, ScenarioError>;
    /// Validate a parsed file.
    fn from_file(file: ScenarioFile) -> Result<Self, ScenarioError>;
}

impl LoadScenario for Scenario {
    fn paper() -> Scenario {
        #[allow(clippy::expect_used)]
        Scenario::from_toml(PAPER_TOML).expect("the built-in paper scenario is valid")
    }

    fn from_toml(text: &str) -> Result<Scenario, ScenarioError> {
        validate(ScenarioFile::from_toml(text)?)
    }

    fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        validate(ScenarioFile::load(path)?)
    }

    fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if name_or_path == "paper" {
            Ok(Scenario::paper())
        } else {
            Scenario::load(Path::new(name_or_path))
        }
    }

    fn from_file(file: ScenarioFile) -> Result<Scenario, ScenarioError> {
        validate(file)
    }
}

fn invalid(field: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn positive(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if !value.is_finite() {
        return Err(invalid(
            field,
            format!("must be a finite number, got {value}"),
        ));
    }
    if value <= 0.0 {
        return Err(invalid(field, format!("must be positive, got {value}")));
    }
    Ok(value)
}

/// A distance for a message: in millimetres, to a thousandth.
fn mm(metres: f64) -> String {
    format!("{:.3} mm", metres * 1e3)
}

/// Angle of `v` measured from `axis`, in [0, 2π).
fn angle_from(axis: Vec2, v: Vec2) -> f64 {
    let a = pegsim_math::atan2(cross(axis, v), axis.dot(&v));
    if a < 0.0 {
        a + std::f64::consts::TAU
    } else {
        a
    }
}

/// Validate a parsed file into a scenario (snapping what lies within 1 mm, see the module doc).
pub fn validate(mut file: ScenarioFile) -> Result<Scenario, ScenarioError> {
    let robots = &file.robots;
    let radius = positive("robots.radius", robots.radius)?;
    let axle = positive("robots.axle", robots.axle)?;
    let max_speed = positive("robots.max_speed", robots.max_speed)?;
    let sensing_range = positive("robots.sensing_range", robots.sensing_range)?;
    if sensing_range <= 2.0 * radius {
        return Err(invalid(
            "robots.sensing_range",
            format!("must exceed the robot's diameter 2r = {}", 2.0 * radius),
        ));
    }
    let game = &file.game;
    let dt = positive("game.dt", game.dt)?;
    let timeout = positive("game.timeout", game.timeout)?;
    if timeout / dt > 1.0e8 {
        return Err(invalid(
            "game.timeout",
            "more than 10^8 ticks; raise game.dt or lower the timeout",
        ));
    }
    if !game.capture_epsilon.is_finite() || game.capture_epsilon < 0.0 {
        return Err(invalid(
            "game.capture_epsilon",
            format!("must be a finite number ≥ 0, got {}", game.capture_epsilon),
        ));
    }
    let capture_epsilon = game.capture_epsilon;

    let mut warnings = Vec::new();
    let vertices = validate_polygon(&file.environment.vertices, &mut warnings)?;
    let written_gate = file.environment.gate;
    let (snapped_gate, gate_edge) = validate_gate(
        &vertices,
        written_gate,
        radius,
        sensing_range,
        &mut warnings,
    )?;
    // Order the ends the boundary's way (counter-clockwise): O1 nearer vertex `gate_edge`.
    let a = v2(vertices[gate_edge]);
    let e = v2(vertices[(gate_edge + 1) % vertices.len()]) - a;
    let gate = if (v2(snapped_gate[0]) - a).dot(&e) <= (v2(snapped_gate[1]) - a).dot(&e) {
        snapped_gate
    } else {
        [snapped_gate[1], snapped_gate[0]]
    };
    let (theta1, theta2) = gate_angles(&vertices, gate, gate_edge);
    let starts = pursuer_starts(gate, theta1, theta2, radius);
    for (k, start) in starts.iter().enumerate() {
        let clearance = min_wall_distance(&vertices, [start[0], start[1]]);
        if clearance < radius - 1e-9 {
            return Err(invalid(
                "environment.gate",
                format!(
                    "pursuer P{} would start at ({:.3}, {:.3}), {:.3} m from a wall, closer than r = {radius}: \
                     the gate is too short or its corner too sharp",
                    k + 1,
                    start[0],
                    start[1],
                    clearance
                ),
            ));
        }
    }

    let evader_start = match &file.evader.start {
        StartSpec::Word(w) if w == "random" => EvaderStart::Random,
        StartSpec::Word(w) => {
            return Err(invalid(
                "evader.start",
                format!("must be \"random\" or {{ x, y, heading }}, got \"{w}\""),
            ))
        }
        StartSpec::Fixed(f) => {
            if !(f.x.is_finite() && f.y.is_finite() && f.heading.is_finite()) {
                return Err(invalid(
                    "evader.start",
                    "x, y and heading must be finite numbers",
                ));
            }
            let p = [f.x, f.y];
            if min_wall_distance(&vertices, p) < radius {
                return Err(invalid(
                    "evader.start",
                    format!(
                        "({}, {}) is not inside the room at least r = {radius} from every wall",
                        f.x, f.y
                    ),
                ));
            }
            EvaderStart::Fixed {
                position: p,
                heading: f.heading,
            }
        }
    };

    file.environment.vertices = vertices.clone();
    file.environment.gate = snapped_gate;
    Ok(Scenario {
        name: file.name.clone().unwrap_or_else(|| "custom".to_string()),
        vertices,
        gate,
        gate_edge,
        theta1,
        theta2,
        pursuer_start_poses: starts,
        params: RobotParams {
            radius,
            axle,
            max_speed,
            sensing_range,
            dt,
            capture_epsilon,
        },
        timeout,
        evader_start,
        sweep: file.pursuers.sweep,
        pursuer_strategy: file.pursuers.strategy,
        evader_strategy: file.evader.strategy,
        warnings,
        source: file,
    })
}

/// The pursuers' start poses `[x, y, heading]` (Eq. 2, 3): P_i at (2i−1)/6 of the way from O1
/// to O2, moved r inwards so that its body stands on the gate, heading θ1 − (2i−1)(θ1−θ2)/6
/// from the gate axis (room-frame heading in (−π, π]).
pub fn pursuer_starts(gate: [[f64; 2]; 2], theta1: f64, theta2: f64, radius: f64) -> [[f64; 3]; 3] {
    let along = v2(gate[1]) - v2(gate[0]);
    let axis = along / along.norm();
    let inward = Vec2::new(-axis.y, axis.x);
    let axis_angle = pegsim_math::atan2(axis.y, axis.x);
    let mut starts = [[0.0; 3]; 3];
    for (k, start) in starts.iter_mut().enumerate() {
        let f = (2.0 * (k + 1) as f64 - 1.0) / 6.0;
        let heading = axis_angle + theta1 - (2.0 * (k + 1) as f64 - 1.0) * (theta1 - theta2) / 6.0;
        let p = v2(gate[0]) + along * f + inward * radius;
        let (s, c) = pegsim_math::sin_cos(heading);
        *start = [p.x, p.y, pegsim_math::atan2(s, c)];
    }
    starts
}

/// Signed distance from `p` to the line of edge i (positive inside a counter-clockwise polygon),
/// minimised over the edges: the clearance from the walls (negative outside).
pub fn min_wall_distance(vertices: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let a = v2(vertices[i]);
            let e = v2(vertices[(i + 1) % n]) - a;
            cross(e, v2(p) - a) / e.norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Check the room and return its vertices, less any that run straight (within 1 mm) between
/// their neighbours.
fn validate_polygon(
    written: &[[f64; 2]],
    warnings: &mut Vec<String>,
) -> Result<Vec<[f64; 2]>, ScenarioError> {
    const FIELD: &str = "environment.vertices";
    if written.len() < 3 {
        return Err(invalid(
            FIELD,
            format!("need at least 3 vertices, got {}", written.len()),
        ));
    }
    if written.len() > MAX_TRUTH_VERTICES {
        return Err(invalid(
            FIELD,
            format!(
                "at most {MAX_TRUTH_VERTICES} vertices, got {}",
                written.len()
            ),
        ));
    }
    for (i, v) in written.iter().enumerate() {
        if !(v[0].is_finite() && v[1].is_finite()) {
            return Err(invalid(
                FIELD,
                format!("vertex {i} is not a finite point: {v:?}"),
            ));
        }
    }
    let n = written.len();
    let mut area2 = 0.0;
    for i in 0..n {
        let (a, b) = (v2(written[i]), v2(written[(i + 1) % n]));
        if (b - a).norm() < 1e-9 {
            return Err(invalid(
                FIELD,
                format!("vertices {i} and {} coincide", (i + 1) % n),
            ));
        }
        area2 += cross(a, b);
    }
    if area2 <= 0.0 {
        return Err(invalid(
            FIELD,
            "vertices run clockwise (or enclose no area); list them counter-clockwise",
        ));
    }

    // Drop the vertices where the boundary runs straight, or turns clockwise by less than
    // 1 mm, one at a time (each drop changes its neighbours' turns). `index` keeps the
    // written numbering for messages.
    let mut kept: Vec<(usize, [f64; 2])> = written.iter().copied().enumerate().collect();
    loop {
        let m = kept.len();
        let straight = (0..m).find_map(|k| {
            let (prev, here, next) = (
                v2(kept[(k + m - 1) % m].1),
                v2(kept[k].1),
                v2(kept[(k + 1) % m].1),
            );
            let turn =
                cross(here - prev, next - here) / ((here - prev).norm() * (next - here).norm());
            // How far `here` lies inside the straight line from `prev` to `next`.
            let inside = cross(next - prev, here - prev) / (next - prev).norm();
            (turn <= 1e-9).then_some((k, inside))
        });
        let Some((k, inside)) = straight else { break };
        let (index, here) = kept[k];
        if inside > SNAP_TOLERANCE_M || m <= 3 {
            return Err(invalid(
                FIELD,
                format!(
                    "the room is not strictly convex: the boundary turns clockwise or runs straight at vertex {index} {here:?}, \
                     {} inside the line through its neighbours (at most {} is taken as straight and the vertex dropped)",
                    mm(inside.max(0.0)),
                    mm(SNAP_TOLERANCE_M)
                ),
            ));
        }
        warnings.push(format!(
            "environment.vertices: vertex {index} {here:?} lies {} from the straight line through its neighbours; \
             dropped (the room runs straight there)",
            mm(inside.abs())
        ));
        kept.remove(k);
    }
    let vertices: Vec<[f64; 2]> = kept.iter().map(|&(_, v)| v).collect();

    // A convex polygon whose every turn is left can still wind around twice.
    let m = vertices.len();
    let total: f64 = (0..m)
        .map(|i| {
            let (prev, here, next) = (
                v2(vertices[(i + m - 1) % m]),
                v2(vertices[i]),
                v2(vertices[(i + 1) % m]),
            );
            angle_from(here - prev, next - here)
        })
        .sum();
    if (total - std::f64::consts::TAU).abs() > 1e-6 {
        return Err(invalid(
            FIELD,
            "the boundary winds around more than once: not a simple convex polygon",
        ));
    }
    Ok(vertices)
}

/// Where a gate end lands on edge `i`: the corner it is within 1 mm of, or its foot on the
/// edge; with its distance from there. `None` when it lies beyond the edge's ends by more
/// than 1 mm.
fn snap_to_edge(vertices: &[[f64; 2]], i: usize, p: [f64; 2]) -> Option<([f64; 2], f64)> {
    let n = vertices.len();
    let (a, b) = (v2(vertices[i]), v2(vertices[(i + 1) % n]));
    let p = v2(p);
    for corner in [a, b] {
        let d = (p - corner).norm();
        if d <= SNAP_TOLERANCE_M {
            return Some(([corner.x, corner.y], d));
        }
    }
    let e = b - a;
    let len = e.norm();
    let t = (p - a).dot(&e) / len;
    if t < -SNAP_TOLERANCE_M || t > len + SNAP_TOLERANCE_M {
        return None;
    }
    let off = (cross(e, p - a) / len).abs();
    let foot = a + e * (t.clamp(0.0, len) / len);
    Some(([foot.x, foot.y], off.max((p - foot).norm())))
}

fn validate_gate(
    vertices: &[[f64; 2]],
    gate: [[f64; 2]; 2],
    radius: f64,
    sensing_range: f64,
    warnings: &mut Vec<String>,
) -> Result<([[f64; 2]; 2], usize), ScenarioError> {
    const FIELD: &str = "environment.gate";
    if !gate.iter().all(|p| p[0].is_finite() && p[1].is_finite()) {
        return Err(invalid(
            FIELD,
            format!("ends must be finite points, got {gate:?}"),
        ));
    }
    let length = (v2(gate[1]) - v2(gate[0])).norm();
    if length < 1e-9 {
        return Err(invalid(FIELD, "the two ends coincide"));
    }
    if length <= 2.0 * radius {
        return Err(invalid(
            FIELD,
            format!(
                "length {length} m is no wider than a robot (2r = {} m): nobody could pass",
                2.0 * radius
            ),
        ));
    }
    if length > 6.0 * sensing_range + 1e-12 {
        return Err(invalid(
            FIELD,
            format!(
                "length {length} m exceeds 6D = {} m (paper Sec. 2)",
                6.0 * sensing_range
            ),
        ));
    }
    // The edge both ends lie nearest to (by the farther of the two), and how far off they are.
    let tol = edge_tolerance(vertices);
    let mut best: Option<(usize, [[f64; 2]; 2], [f64; 2])> = None;
    for i in 0..vertices.len() {
        let (Some((s0, d0)), Some((s1, d1))) = (
            snap_to_edge(vertices, i, gate[0]),
            snap_to_edge(vertices, i, gate[1]),
        ) else {
            continue;
        };
        if best.is_none_or(|(_, _, d)| d0.max(d1) < d[0].max(d[1])) {
            best = Some((i, [s0, s1], [d0, d1]));
        }
    }
    match best {
        Some((i, snapped, off)) if off[0].max(off[1]) <= SNAP_TOLERANCE_M => {
            for (k, (&d, p)) in off.iter().zip(gate).enumerate() {
                if d > tol {
                    warnings.push(format!(
                        "environment.gate: end {k} {p:?} lies {} off edge {i} of the room; moved onto it at {:?}",
                        mm(d),
                        snapped[k]
                    ));
                }
            }
            // An end within rounding of its place keeps the coordinates as written.
            let snapped = [0, 1].map(|k| if off[k] <= tol { gate[k] } else { snapped[k] });
            Ok((snapped, i))
        }
        Some((i, _, off)) => Err(invalid(
            FIELD,
            format!(
                "the ends {gate:?} do not lie on one edge of the room: the nearest, edge {i}, is {} away \
                 (at most {} is taken as on it)",
                mm(off[0].max(off[1])),
                mm(SNAP_TOLERANCE_M)
            ),
        )),
        None => Err(invalid(
            FIELD,
            format!("the ends {gate:?} do not lie on one edge of the room"),
        )),
    }
}

/// How far a point may lie off an edge and still count as on it without a warning: relative
/// to the room's size, not to its distance from the origin (a room in UTM coordinates is no
/// less exact).
fn edge_tolerance(vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    let longest = (0..n)
        .map(|i| (v2(vertices[(i + 1) % n]) - v2(vertices[i])).norm())
        .fold(0.0, f64::max);
    1e-9 * longest.max(1e-3)
}

/// θ1, θ2 of STRATEGY.md section 1: the directions in which the boundary leaves each gate end,
/// measured from the axis O1→O2.
fn gate_angles(vertices: &[[f64; 2]], gate: [[f64; 2]; 2], edge: usize) -> (f64, f64) {
    let n = vertices.len();
    let axis = v2(gate[1]) - v2(gate[0]);
    let a = v2(vertices[edge]);
    let b = v2(vertices[(edge + 1) % n]);
    let tol = edge_tolerance(vertices);
    let close = |p: [f64; 2], q: Vec2| (v2(p) - q).norm() <= tol;
    let theta1 = if close(gate[0], a) {
        angle_from(axis, v2(vertices[(edge + n - 1) % n]) - a)
    } else {
        std::f64::consts::PI
    };
    let theta2 = if close(gate[1], b) {
        angle_from(axis, v2(vertices[(edge + 2) % n]) - b)
    } else {
        0.0
    };
    (theta1, theta2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_scenario_has_the_papers_gate_angles() {
        let s = Scenario::paper();
        assert!((s.theta1 - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(s.theta2.abs() < 1e-12);
        assert_eq!(s.gate_edge, 0);
        assert_eq!(s.max_ticks(), 12_000);
        assert!(s.warnings.is_empty());
    }

    #[test]
    fn reversed_gate_is_ordered_counter_clockwise() {
        let text = PAPER_TOML.replace(
            "gate = [[0.0, 0.0], [1.0, 0.0]]",
            "gate = [[1.0, 0.0], [0.0, 0.0]]",
        );
        let s = Scenario::from_toml(&text).expect("valid");
        assert_eq!(s.gate, [[0.0, 0.0], [1.0, 0.0]]);
    }

    #[test]
    fn toml_round_trip() {
        let s = Scenario::paper();
        let again = Scenario::from_toml(&s.to_toml()).expect("round trip");
        assert_eq!(s, again);
    }

    #[test]
    fn a_gate_end_a_fraction_of_a_millimetre_off_is_moved_onto_its_corner() {
        let text = PAPER_TOML.replace(
            "gate = [[0.0, 0.0], [1.0, 0.0]]",
            "gate = [[0.0002, 0.0001], [1.0, 0.0]]",
        );
        let s = Scenario::from_toml(&text).expect("valid");
        assert_eq!(s.gate, [[0.0, 0.0], [1.0, 0.0]]);
        assert!((s.theta1 - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
        assert!(s.warnings[0].contains("0.224 mm"), "{}", s.warnings[0]);
        // The snapped file replays without a warning.
        let again = Scenario::from_toml(&s.to_toml()).expect("round trip");
        assert!(again.warnings.is_empty());
        assert_eq!(again.gate, s.gate);
    }
}
