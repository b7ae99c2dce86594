//! Scenario files as a user writes them, under `tests/scenarios/`.
//!
//! Every file in `valid/` must load, and must survive `to_toml` → `from_toml` unchanged (a file
//! with something snapped into place comes back the same, less the warnings). Every file
//! in `invalid/` must be refused; its first line is `# expect: <fragment>`, and the error's
//! `Display` must contain that fragment. When the fragment is one of the dotted field names that
//! validation reports, the error must be `ScenarioError::Invalid` for exactly that field;
//! otherwise it must be a `ScenarioError::Parse` (TOML syntax, unknown key, wrong type).
//!
//! A TOML parse error quotes the offending source line, and for a missing top-level field that
//! line is the `# expect:` comment itself; so the fragment is looked for in the message with the
//! quoted source lines removed, and in the `from_toml` message (which carries no file path).
//!
//! Over 600 lines on purpose: the file-driven cases and the in-code cases of one reader belong
//! together (they share the expectation parser above them); most of the length is case data.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{
    EvaderStart, EvaderStrategy, PursuerStrategy, Scenario, ScenarioError, SweepKind,
};

/// Fewer invalid cases than this means files went missing: the test would become vacuous.
const MIN_INVALID_CASES: usize = 20;
/// Likewise for the valid cases.
const MIN_VALID_CASES: usize = 10;

/// The dotted field names `Scenario::from_file` reports in `ScenarioError::Invalid`.
const VALIDATED_FIELDS: &[&str] = &[
    "environment.vertices",
    "environment.gate",
    "robots.radius",
    "robots.axle",
    "robots.max_speed",
    "robots.sensing_range",
    "game.dt",
    "game.timeout",
    "game.capture_epsilon",
    "evader.start",
];

/// Cases that must exist by name (so that deleting one is noticed, not just a drop in count).
const REQUIRED_INVALID: &[&str] = &[
    "not_convex",
    "clockwise",
    "gate_not_on_edge",
    "gate_longer_than_6d",
    "gate_narrower_than_robot",
    "nan_vertex",
    "inf_speed",
    "negative_radius",
    "zero_dt",
    "zero_sensing_range",
    "unknown_key_top",
    "unknown_key_in_robots",
    "wrong_type",
    "two_vertices",
    "duplicate_vertex",
    "vertex_2mm_inside",
    "gate_end_2mm_off",
    "evader_start_outside",
    "evader_start_word",
    "unknown_sweep",
    "missing_environment",
    "not_toml",
    "negative_epsilon",
    "unknown_pursuer_strategy",
    "evader_strategy_capitalised",
    "evader_strategy_for_pursuers",
];

const REQUIRED_VALID: &[&str] = &[
    "paper",
    "triangle",
    "hexagon",
    "long_thin",
    "gate_mid_edge",
    "gate_o2_corner",
    "gate_reversed",
    "evader_fixed",
    "sweep_paper",
    "minimal",
    "far_from_origin",
    "strategies_baselines",
    "strategy_improved",
    "hexagon_four_decimals",
    "rotated_room_four_decimals",
    "collinear_vertex_dropped",
    "gate_end_near_corner",
];

const TOL: f64 = 1e-12;

fn case_dir(kind: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("scenarios")
        .join(kind)
}

fn case_path(kind: &str, name: &str) -> PathBuf {
    case_dir(kind).join(format!("{name}.toml"))
}

/// Every `*.toml` in `tests/scenarios/<kind>/`, sorted.
fn case_files(kind: &str) -> Vec<PathBuf> {
    let dir = case_dir(kind);
    let entries =
        std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()));
    let mut files: Vec<PathBuf> = entries
        .map(|entry| {
            entry
                .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
                .path()
        })
        .filter(|p| p.extension().is_some_and(|ext| ext == "toml"))
        .collect();
    files.sort();
    files
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// The fragment on the file's first line, `# expect: <fragment>`.
fn expectation(path: &Path, text: &str) -> String {
    let first = text.lines().next().unwrap_or_default();
    let fragment = first
        .strip_prefix("# expect:")
        .unwrap_or_else(|| {
            panic!(
                "{} must start with `# expect: <fragment>`, got {first:?}",
                path.display()
            )
        })
        .trim();
    assert!(
        !fragment.is_empty(),
        "{}: empty `# expect:` fragment",
        path.display()
    );
    fragment.to_string()
}

/// The message without the source lines a TOML parse error quotes (`  |`, `3 | gate = ...`).
fn without_quoted_source(message: &str) -> String {
    message
        .lines()
        .filter(|line| {
            let rest = line
                .trim_start()
                .trim_start_matches(|c: char| c.is_ascii_digit())
                .trim_start();
            !rest.starts_with('|')
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn load_valid(name: &str) -> Scenario {
    let path = case_path("valid", name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{} should load: {e}", path.display()))
}

fn assert_close(what: &str, got: f64, want: f64) {
    assert!((got - want).abs() <= TOL, "{what}: got {got}, want {want}");
}

#[test]
fn every_valid_file_loads_and_round_trips() {
    let files = case_files("valid");
    assert!(
        files.len() >= MIN_VALID_CASES,
        "only {} valid cases in {}; expected at least {MIN_VALID_CASES}",
        files.len(),
        case_dir("valid").display()
    );
    let mut failures = Vec::new();
    for path in &files {
        let shown = path.display();
        let scenario = match Scenario::load(path) {
            Ok(s) => s,
            Err(e) => {
                failures.push(format!("{shown}: refused: {e}"));
                continue;
            }
        };
        match Scenario::from_toml(&read(path)) {
            Ok(s) if s == scenario => {}
            Ok(s) => failures.push(format!(
                "{shown}: from_toml gives {s:?}, load gives {scenario:?}"
            )),
            Err(e) => failures.push(format!("{shown}: from_toml refuses what load accepts: {e}")),
        }
        // What was snapped is in the source: it replays the same, without a warning.
        let quiet = Scenario {
            warnings: Vec::new(),
            ..scenario.clone()
        };
        let text = scenario.to_toml();
        match Scenario::from_toml(&text) {
            Ok(again) if again == quiet => {}
            Ok(again) => failures.push(format!(
                "{shown}: round trip changed it:\n{scenario:?}\n{again:?}"
            )),
            Err(e) => failures.push(format!("{shown}: to_toml output is refused: {e}\n{text}")),
        }
        match Scenario::from_file(scenario.source.clone()) {
            Ok(again) if again == quiet => {}
            other => failures.push(format!("{shown}: from_file(source) gives {other:?}")),
        }
        // Invariants of a validated scenario.
        let env = &scenario.source.environment;
        if scenario.vertices != env.vertices {
            failures.push(format!("{shown}: vertices changed by validation"));
        }
        let [g0, g1] = env.gate;
        if scenario.gate != [g0, g1] && scenario.gate != [g1, g0] {
            failures.push(format!(
                "{shown}: gate {:?} is not the file's gate {:?}",
                scenario.gate, env.gate
            ));
        }
        if scenario.gate_edge >= scenario.vertices.len() {
            failures.push(format!(
                "{shown}: gate_edge {} out of range",
                scenario.gate_edge
            ));
        }
        for (what, theta) in [("theta1", scenario.theta1), ("theta2", scenario.theta2)] {
            if !(0.0..=PI).contains(&theta) {
                failures.push(format!("{shown}: {what} = {theta} outside [0, pi]"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "valid cases failed:\n{}",
        failures.join("\n")
    );
}

/// Every check an invalid case must pass; the failures, if any.
fn check_invalid(path: &Path) -> Vec<String> {
    let shown = path.display().to_string();
    let text = read(path);
    let expect = expectation(path, &text);
    let mut failures = Vec::new();
    let error = match Scenario::load(path) {
        Ok(s) => {
            return vec![format!(
                "{shown}: accepted, but should be refused ({expect}): {s:?}"
            )]
        }
        Err(e) => e,
    };
    let message = error.to_string();
    if !without_quoted_source(&message).contains(&expect) {
        failures.push(format!(
            "{shown}: message does not contain {expect:?} (outside quoted source): {message}"
        ));
    }
    match &error {
        ScenarioError::Invalid { field, .. } => {
            if field != &expect {
                failures.push(format!(
                    "{shown}: refused for field `{field}`, expected `{expect}`: {message}"
                ));
            }
        }
        ScenarioError::Parse(m) => {
            if VALIDATED_FIELDS.contains(&expect.as_str()) {
                failures.push(format!(
                    "{shown}: parse error, expected a refusal of `{expect}`: {message}"
                ));
            }
            if !m.starts_with(&format!("{shown}: ")) {
                failures.push(format!(
                    "{shown}: parse error from load does not name the file: {message}"
                ));
            }
        }
        ScenarioError::Io { .. } => {
            failures.push(format!("{shown}: unexpected I/O error: {message}"))
        }
    }
    // The same text, without the file, gives the same refusal (minus the path for parse errors).
    match (Scenario::from_toml(&text), &error) {
        (Err(e @ ScenarioError::Invalid { .. }), ScenarioError::Invalid { .. }) if e == error => {}
        (Err(ScenarioError::Parse(m)), ScenarioError::Parse(from_load))
            if from_load.ends_with(&m) =>
        {
            let bare = ScenarioError::Parse(m).to_string();
            if !without_quoted_source(&bare).contains(&expect) {
                failures.push(format!(
                    "{shown}: from_toml message does not contain {expect:?}: {bare}"
                ));
            }
        }
        (other, _) => failures.push(format!(
            "{shown}: from_toml gives {other:?}, load gives {error:?}"
        )),
    }
    failures
}

#[test]
fn every_invalid_file_is_refused_with_its_expected_message() {
    let files = case_files("invalid");
    let checked: Vec<&PathBuf> = files.iter().collect();
    assert!(
        checked.len() >= MIN_INVALID_CASES,
        "only {} invalid cases in {}; expected at least {MIN_INVALID_CASES}",
        checked.len(),
        case_dir("invalid").display()
    );
    let failures: Vec<String> = checked.into_iter().flat_map(|p| check_invalid(p)).collect();
    assert!(
        failures.is_empty(),
        "invalid cases failed:\n{}",
        failures.join("\n")
    );
}

#[test]
fn the_named_cases_are_present() {
    for (kind, names) in [("valid", REQUIRED_VALID), ("invalid", REQUIRED_INVALID)] {
        for name in names {
            let path = case_path(kind, name);
            assert!(path.is_file(), "missing case {}", path.display());
        }
    }
}

#[test]
fn paper_file_is_the_built_in_paper_scenario() {
    let s = load_valid("paper");
    assert_eq!(s, Scenario::paper());
    assert_eq!(s.name, "paper");
    assert_eq!(s.gate_edge, 0);
    assert_close("theta1", s.theta1, FRAC_PI_2);
    assert_eq!(s.theta2, 0.0);
    assert_eq!(s.max_ticks(), 12_000);
    assert_eq!(Scenario::resolve("paper"), Ok(Scenario::paper()));
    let path = case_path("valid", "paper");
    let resolved = Scenario::resolve(path.to_str().expect("utf-8 path"));
    assert_eq!(resolved, Ok(s));
}

#[test]
fn mid_edge_gate_has_straight_angles() {
    let s = load_valid("gate_mid_edge");
    assert_eq!(s.gate, [[2.0, 0.0], [3.0, 0.0]]);
    assert_eq!(s.gate_edge, 0);
    assert_eq!(s.theta1, PI);
    assert_eq!(s.theta2, 0.0);
}

#[test]
fn triangle_corner_gates_have_the_hand_computed_angles() {
    // Triangle (0,0), (4,0), (1,3). At the corner (4,0) the boundary turns towards (1,3): the
    // direction (-3, 3) makes 135° = 3π/4 with the gate axis (1, 0).
    let s = load_valid("triangle");
    assert_eq!(s.name, "triangle");
    assert_eq!(s.gate, [[2.0, 0.0], [4.0, 0.0]]);
    assert_eq!(s.gate_edge, 0);
    assert_eq!(s.theta1, PI);
    assert_close("theta2", s.theta2, 0.75 * PI);

    // The whole edge: at (0,0) the boundary leaves towards (1,3), atan2(3, 1) = atan(3) from the
    // axis (1, 0), i.e. 1.2490457723982544 rad (71.565°).
    let s = load_valid("triangle_full_edge");
    assert_eq!(s.gate, [[0.0, 0.0], [4.0, 0.0]]);
    assert_close("theta1", s.theta1, 1.249_045_772_398_254_4);
    assert_close("theta1", s.theta1, 3.0_f64.atan());
    assert_close("theta2", s.theta2, 0.75 * PI);
}

#[test]
fn hexagon_corner_gate_has_its_interior_angle() {
    let s = load_valid("hexagon");
    assert_eq!(s.vertices.len(), 6);
    assert_eq!(s.gate_edge, 4);
    // At (-1.5, -s) the boundary leaves towards (-3, 0): direction (-1.5, s), 120° from (1, 0).
    assert!(
        (s.theta1 - 2.0 * PI / 3.0).abs() < 1e-9,
        "theta1 = {}",
        s.theta1
    );
    assert_eq!(s.theta2, 0.0);

    let s = load_valid("hexagon_slanted_gate");
    assert_eq!(s.gate_edge, 0);
    assert_eq!(s.theta1, PI);
    assert_eq!(s.theta2, 0.0);
}

#[test]
fn corner_gates_at_o2_and_on_the_closing_edge() {
    let s = load_valid("gate_o2_corner");
    assert_eq!(s.gate, [[5.5, 0.0], [6.5, 0.0]]);
    assert_eq!(s.theta1, PI);
    assert_close("theta2", s.theta2, FRAC_PI_2);

    // Edge 3 runs (0, 5.5) → (0, 0); the file lists (0, 0) first, so the ends are swapped, and O2
    // is vertex 0, whose next vertex (6.5, 0) is found by wrapping around.
    let s = load_valid("gate_last_edge");
    assert_eq!(s.gate_edge, 3);
    assert_eq!(s.gate, [[0.0, 1.0], [0.0, 0.0]]);
    assert_eq!(s.theta1, PI);
    assert_close("theta2", s.theta2, FRAC_PI_2);
}

#[test]
fn reversed_gate_is_reordered_counter_clockwise() {
    let s = load_valid("gate_reversed");
    assert_eq!(s.source.environment.gate, [[1.0, 0.0], [0.0, 0.0]]);
    assert_eq!(s.gate, [[0.0, 0.0], [1.0, 0.0]]);
    let paper = Scenario::paper();
    assert_eq!(
        (s.gate_edge, s.theta1, s.theta2),
        (paper.gate_edge, paper.theta1, paper.theta2)
    );
}

#[test]
fn long_thin_room_takes_a_6d_gate_on_its_short_edge() {
    let s = load_valid("long_thin");
    assert_eq!(s.name, "corridor");
    assert_eq!(s.gate_edge, 3);
    assert_eq!(s.gate, [[0.0, 6.0], [0.0, 0.0]]);
    assert_eq!(s.params.sensing_range, 1.0);
    assert_close("theta1", s.theta1, FRAC_PI_2);
    assert_close("theta2", s.theta2, FRAC_PI_2);
}

#[test]
fn evader_and_pursuer_settings_are_read() {
    let s = load_valid("evader_fixed");
    assert_eq!(
        s.evader_start,
        EvaderStart::Fixed {
            position: [3.25, 4.0],
            heading: -1.5
        }
    );
    assert_eq!(s.sweep, SweepKind::Default);

    let s = load_valid("evader_fixed_at_clearance");
    assert_eq!(
        s.evader_start,
        EvaderStart::Fixed {
            position: [0.125, 2.0],
            heading: 0.0
        }
    );

    let s = load_valid("sweep_paper");
    assert_eq!(s.sweep, SweepKind::Paper);
    assert_eq!(s.evader_start, EvaderStart::Random);
}

#[test]
fn minimal_file_takes_the_paper_defaults() {
    let s = load_valid("minimal");
    let paper = Scenario::paper();
    assert_eq!(s.name, "custom");
    assert_eq!(
        s.vertices,
        vec![[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]
    );
    assert_eq!(s.params, paper.params);
    assert_eq!(s.timeout, paper.timeout);
    assert_eq!(s.max_ticks(), paper.max_ticks());
    assert_eq!(s.evader_start, EvaderStart::Random);
    assert_eq!(s.sweep, SweepKind::Default);
    assert_eq!(s.theta1, PI);
    assert_eq!(s.theta2, 0.0);
}

#[test]
fn room_far_from_the_origin_keeps_its_corner_gate() {
    let s = load_valid("far_from_origin");
    assert_eq!(s.gate_edge, 0);
    assert_close("theta1", s.theta1, FRAC_PI_2);
    assert_eq!(s.theta2, 0.0);
    assert_eq!(
        s.evader_start,
        EvaderStart::Fixed {
            position: [500_003.0, 5_000_002.0],
            heading: 3.0
        }
    );
}

#[test]
fn custom_robots_and_game_are_read() {
    let s = load_valid("custom_robots");
    assert_eq!(s.name, "big robots");
    assert_eq!(s.params.radius, 0.3);
    assert_eq!(s.params.axle, 0.5);
    assert_eq!(s.params.max_speed, 1.25);
    assert_eq!(s.params.sensing_range, 2.0);
    assert_eq!(s.params.dt, 0.05);
    assert_eq!(s.params.capture_epsilon, 0.0);
    assert_eq!(s.timeout, 600.0);
    assert_eq!(s.max_ticks(), 12_000);
    assert_eq!(s.gate, [[104.0, 50.0], [116.0, 50.0]]);
}

#[test]
fn missing_file_is_an_io_error_naming_the_path() {
    let path = case_dir("valid").join("no_such_scenario.toml");
    assert!(!path.exists());
    let error = Scenario::load(&path).expect_err("a missing file cannot load");
    match &error {
        ScenarioError::Io {
            path: named,
            kind,
            source,
        } => {
            assert_eq!(named, &path.display().to_string());
            assert_eq!(*kind, std::io::ErrorKind::NotFound);
            assert!(!source.to_string().is_empty());
            assert!(
                std::error::Error::source(&error).is_some(),
                "the OS error is kept as the source"
            );
        }
        other => panic!("expected ScenarioError::Io, got {other:?}"),
    }
    assert!(
        error.to_string().contains(&path.display().to_string()),
        "{error}"
    );
    assert!(
        Scenario::load(&case_dir("valid")).is_err(),
        "a directory is not a scenario file"
    );
    let resolved = Scenario::resolve(path.to_str().expect("utf-8 path"));
    assert!(
        matches!(resolved, Err(ScenarioError::Io { .. })),
        "{resolved:?}"
    );
}

#[test]
fn strategies_are_read_from_the_file_and_default_to_the_papers() {
    let s = load_valid("strategies_baselines");
    assert_eq!(s.pursuer_strategy, PursuerStrategy::Voronoi);
    assert_eq!(s.evader_strategy, EvaderStrategy::GateAware);
    assert_eq!(s.sweep, SweepKind::Default);
    let s = load_valid("strategy_improved");
    assert_eq!(s.pursuer_strategy, PursuerStrategy::Improved);
    assert_eq!(s.evader_strategy, EvaderStrategy::RandomWalk);
    assert_eq!(s.sweep, SweepKind::Paper);
    let s = load_valid("paper");
    assert_eq!(s.pursuer_strategy, PursuerStrategy::Paper);
    assert_eq!(s.evader_strategy, EvaderStrategy::Paper);
}

/// The gate ends lie on their edge's line to rounding.
fn assert_gate_on_its_edge(s: &Scenario) {
    let n = s.vertices.len();
    let a = s.vertices[s.gate_edge];
    let b = s.vertices[(s.gate_edge + 1) % n];
    for p in s.gate {
        let off = ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]))
            / (b[0] - a[0]).hypot(b[1] - a[1]);
        assert!(
            off.abs() < 1e-12,
            "gate end {p:?} is {off} m off edge {}",
            s.gate_edge
        );
    }
}

#[test]
fn hexagon_typed_to_four_decimals_is_accepted_with_its_gate_moved_onto_the_edge() {
    let s = load_valid("hexagon_four_decimals");
    assert_eq!(s.vertices.len(), 6);
    assert_eq!(s.gate_edge, 0);
    assert_gate_on_its_edge(&s);
    assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
    assert!(
        s.warnings[0].contains("environment.gate: end 0")
            && s.warnings[0].contains("0.012 mm off edge 0"),
        "{}",
        s.warnings[0]
    );
    assert!(
        s.warnings[1].contains("0.025 mm off edge 0"),
        "{}",
        s.warnings[1]
    );
    assert_eq!((s.theta1, s.theta2), (PI, 0.0), "a gate mid-edge");
}

#[test]
fn rotated_room_typed_to_four_decimals_is_accepted_with_its_gate_moved_onto_the_wall() {
    let s = load_valid("rotated_room_four_decimals");
    assert_eq!(s.gate_edge, 0);
    assert_gate_on_its_edge(&s);
    assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
    assert!(s.warnings[0].contains("0.010 mm"), "{}", s.warnings[0]);
    assert!(s.warnings[1].contains("0.030 mm"), "{}", s.warnings[1]);
    // The pursuers start on the gate, inside the room.
    for start in s.pursuer_starts() {
        assert!(
            pegsim_geometry::scenario::min_wall_distance(&s.vertices, [start[0], start[1]])
                >= s.params.radius - 1e-9
        );
    }
}

#[test]
fn a_straight_through_vertex_is_dropped_with_a_warning() {
    let s = load_valid("collinear_vertex_dropped");
    assert_eq!(
        s.vertices,
        vec![[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]]
    );
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    assert!(
        s.warnings[0].starts_with("environment.vertices: vertex 1 [3.0, 0.0] lies 0.000 mm"),
        "{}",
        s.warnings[0]
    );
    assert_eq!(s.theta1, FRAC_PI_2, "the gate's corner is the paper's");
}

#[test]
fn a_gate_end_near_a_corner_is_moved_onto_the_corner() {
    let s = load_valid("gate_end_near_corner");
    assert_eq!(s.gate, [[0.0, 0.0], [1.0, 0.0]]);
    assert_close("theta1", s.theta1, FRAC_PI_2);
    assert!(
        s.warnings[0].contains("0.300 mm off edge 0"),
        "{:?}",
        s.warnings
    );
}

#[test]
fn further_than_a_millimetre_is_refused_saying_by_how_much() {
    let refusal = |name: &str| match Scenario::load(&case_path("invalid", name)) {
        Err(e) => e.to_string(),
        Ok(s) => panic!("{name} accepted: {s:?}"),
    };
    let vertex = refusal("vertex_2mm_inside");
    assert!(
        vertex.contains("vertex 1 [3.0, 0.002], 2.000 mm inside"),
        "{vertex}"
    );
    let gate = refusal("gate_end_2mm_off");
    assert!(
        gate.contains("do not lie on one edge of the room: the nearest, edge 0, is 2.000 mm away"),
        "{gate}"
    );
    let far = refusal("gate_off_edge_far_from_origin");
    assert!(far.contains("4.000 mm away"), "{far}");
}

#[test]
fn exact_files_carry_no_warnings() {
    for name in [
        "paper",
        "hexagon",
        "triangle",
        "far_from_origin",
        "gate_o2_corner",
    ] {
        let s = load_valid(name);
        assert!(s.warnings.is_empty(), "{name}: {:?}", s.warnings);
    }
}
