//! The scenario: room, gate, robots, game settings, and the strategy variants.
//!
//! A scenario file is TOML with `deny_unknown_fields` everywhere; only `[environment]` is
//! required, every other table defaults to the paper's values (STRATEGY.md section 1). A file is
//! parsed into [`ScenarioFile`] (the raw schema) and validated once into [`Scenario`]; every
//! rejection names the field and the reason.
//!
//! ```
//! let text = r#"
//! [environment]
//! vertices = [[0,0],[4,0],[4,3],[0,3]]
//! gate = [[1,0],[2,0]]
//! "#;
//! let scenario = pegsim_interfaces::scenario::Scenario::from_toml(text).unwrap();
//! assert_eq!(scenario.vertices.len(), 4);
//! assert_eq!(scenario.theta1, std::f64::consts::PI); // a gate mid-edge
//! ```

use serde::{Deserialize, Serialize};

use crate::world_to_agent::RobotParams;

/// Raw scenario file, as written by a user.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// A name for reports.
    #[serde(default)]
    pub name: Option<String>,
    /// The room and its gate.
    pub environment: EnvironmentSpec,
    /// Robot parameters, shared by all four robots.
    #[serde(default)]
    pub robots: RobotsSpec,
    /// Game settings.
    #[serde(default)]
    pub game: GameSpec,
    /// The evader's start.
    #[serde(default)]
    pub evader: EvaderSpec,
    /// The pursuers' strategy variant.
    #[serde(default)]
    pub pursuers: PursuersSpec,
}

/// `[environment]`: a convex polygon, counter-clockwise, and a gate on one of its edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Vertices `[x, y]` in metres, counter-clockwise.
    #[serde(deserialize_with = "points")]
    pub vertices: Vec<[f64; 2]>,
    /// The gate's two ends, on one edge.
    #[serde(deserialize_with = "gate_ends")]
    pub gate: [[f64; 2]; 2],
}

/// A point must be exactly `[x, y]`: serde's array reader would silently drop a third number.
fn point_from(raw: Vec<f64>) -> Result<[f64; 2], String> {
    match raw.as_slice() {
        [x, y] => Ok([*x, *y]),
        other => Err(format!("a point is [x, y], got {} numbers", other.len())),
    }
}

fn points<'de, D: serde::Deserializer<'de>>(de: D) -> Result<Vec<[f64; 2]>, D::Error> {
    let raw: Vec<Vec<f64>> = Deserialize::deserialize(de)?;
    raw.into_iter()
        .map(point_from)
        .collect::<Result<_, _>>()
        .map_err(serde::de::Error::custom)
}

fn gate_ends<'de, D: serde::Deserializer<'de>>(de: D) -> Result<[[f64; 2]; 2], D::Error> {
    let raw: Vec<Vec<f64>> = Deserialize::deserialize(de)?;
    if raw.len() != 2 {
        return Err(serde::de::Error::custom(format!(
            "the gate is two points [[x, y], [x, y]], got {}",
            raw.len()
        )));
    }
    let mut ends = [[0.0; 2]; 2];
    for (end, p) in ends.iter_mut().zip(raw) {
        *end = point_from(p).map_err(serde::de::Error::custom)?;
    }
    Ok(ends)
}

/// `[robots]`; a key left out takes its default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotsSpec {
    /// Body radius r (m). Default 0.1.
    pub radius: f64,
    /// Axle length L (m). Default 0.2.
    pub axle: f64,
    /// Wheel rim speed limit Vmax (m/s). Default 0.5.
    pub max_speed: f64,
    /// Sensing range D (m). Default 1.0.
    pub sensing_range: f64,
}

impl Default for RobotsSpec {
    fn default() -> Self {
        RobotsSpec {
            radius: 0.1,
            axle: 0.2,
            max_speed: 0.5,
            sensing_range: 1.0,
        }
    }
}

/// `[game]`; a key left out takes its default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GameSpec {
    /// Control step (s). Default 0.01.
    pub dt: f64,
    /// Game time after which the game ends as a timeout (s). Default 120.
    pub timeout: f64,
    /// ε of Eq. 1 (m). Default 0.01.
    pub capture_epsilon: f64,
}

impl Default for GameSpec {
    fn default() -> Self {
        GameSpec {
            dt: 0.01,
            timeout: 120.0,
            capture_epsilon: 0.01,
        }
    }
}

/// `[evader]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct EvaderSpec {
    /// `"random"` (default) or `{ x, y, heading }`.
    #[serde(default)]
    pub start: StartSpec,
    /// The evader's strategy (default `"paper"`). Left out of the written TOML when it is the
    /// default, so that the paper scenario's text (and every recording header) stays as it was.
    #[serde(default, skip_serializing_if = "is_default")]
    pub strategy: EvaderStrategy,
}

fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

/// The evader's start as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StartSpec {
    /// The word `"random"`.
    Word(String),
    /// A fixed pose.
    Fixed(FixedStart),
}

impl Default for StartSpec {
    fn default() -> Self {
        StartSpec::Word("random".into())
    }
}

/// A fixed start pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedStart {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub heading: f64,
}

/// `[pursuers]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PursuersSpec {
    /// Sweep variant.
    #[serde(default)]
    pub sweep: SweepKind,
    /// The pursuers' strategy (default `"paper"`); left out of the written TOML when default.
    #[serde(default, skip_serializing_if = "is_default")]
    pub strategy: PursuerStrategy,
}

/// Which sweep the pursuers play.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepKind {
    /// The lane sweep whose coverage is proven by test (the default).
    #[default]
    Default,
    /// The paper-literal zig-zag of Algorithm 4.1, as read in STRATEGY.md.
    Paper,
}

impl SweepKind {
    /// Wire code carried in observations.
    pub fn code(self) -> u8 {
        match self {
            SweepKind::Default => 0,
            SweepKind::Paper => 1,
        }
    }

    /// Decode a wire code; unknown codes play the default sweep.
    pub fn from_code(code: u8) -> SweepKind {
        if code == 1 {
            SweepKind::Paper
        } else {
            SweepKind::Default
        }
    }

    /// Name as written in scenario files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            SweepKind::Default => "default",
            SweepKind::Paper => "paper",
        }
    }
}

/// A strategy enum: its names as written in scenario files and on the command line, and its
/// wire code in observations (an unknown code plays the default, variant 0).
macro_rules! strategy_enum {
    ($(#[$meta:meta])* $name:ident, $what:literal {
        $($(#[$vmeta:meta])* $variant:ident = $code:literal => $text:literal),+ $(,)?
    }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant),+
        }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// Wire code carried in observations.
            pub fn code(self) -> u8 {
                match self {
                    $($name::$variant => $code),+
                }
            }

            /// Decode a wire code; an unknown code plays the default.
            pub fn from_code(code: u8) -> $name {
                match code {
                    $($code => $name::$variant,)+
                    _ => $name::default(),
                }
            }

            /// Name as written in scenario files and on the command line.
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }

            /// The names, for error messages: `"a", "b", "c"`.
            pub fn names() -> String {
                $name::ALL
                    .iter()
                    .map(|v| format!("\"{}\"", v.as_str()))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        }

        impl std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<$name, String> {
                $name::ALL
                    .iter()
                    .copied()
                    .find(|v| v.as_str() == s)
                    .ok_or_else(|| format!(
                        "unknown {} strategy {s:?}; expected one of {}",
                        $what,
                        $name::names()
                    ))
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

strategy_enum! {
    /// Which strategy the pursuers play (`[pursuers] strategy`, `--pursuers`).
    PursuerStrategy, "pursuer" {
        /// The paper's sweep → pursuit → capture (Sec. 4), with the scenario's sweep.
        #[default]
        Paper = 0 => "paper",
        /// The paper's strategy with the changes of docs/strategy-notes.md ("Improved").
        Improved = 1 => "improved",
        /// Baseline: omniscient Voronoi pursuit (Zhou et al. 2016); the world grants full
        /// information (every robot's pose and the room).
        Voronoi = 2 => "voronoi",
        /// Baseline: all three pursuers guard the gate.
        GateGuard = 3 => "gate-guard",
        /// Baseline: straight at the evader when seen or last seen, otherwise the sweep.
        Greedy = 4 => "greedy",
        /// A reading of the paper's pursuit (ablation): every pursuer at most as fast as the
        /// evader (|V_p| = |V_e|) in the pursuit and capture phases.
        PaperMatched = 5 => "paper-matched",
        /// A reading of the paper's pursuit (ablation): |V_p| = |V_e| in the capture phase only
        /// (Algorithm 4.4, steps 2-3, as printed).
        PaperMatchedCapture = 6 => "paper-matched-capture",
    }
}

strategy_enum! {
    /// Which strategy the evader plays (`[evader] strategy`, `--evader`).
    EvaderStrategy, "evader" {
        /// The paper's evader (Sec. 3): it does not know the gate.
        #[default]
        Paper = 0 => "paper",
        /// Baseline: a seeded random walk (a new heading every few seconds, bouncing off walls).
        RandomWalk = 1 => "random-walk",
        /// Baseline: knows the gate from the start (the world grants it) and heads for it,
        /// avoiding pursuers.
        GateAware = 2 => "gate-aware",
        /// A reading of Sec. 3 (ablation): Algorithm 3.1's printed Turn formula, literally.
        PaperLiteralTurn = 3 => "paper-literal-turn",
        /// A reading of Sec. 3 (ablation): fleeing into a wall, the wall stops it (no sliding).
        PaperNoSlide = 4 => "paper-no-slide",
        /// The strongest gate-aware evader found against the paper-literal pursuers.
        AdversaryPaper = 10 => "adversary-paper",
        /// The strongest gate-aware evader found against `paper` with the default sweep.
        AdversaryDefault = 11 => "adversary-default",
        /// The strongest gate-aware evader found against `improved`.
        AdversaryImproved = 12 => "adversary-improved",
        /// The strongest gate-aware evader found against `voronoi`.
        AdversaryVoronoi = 13 => "adversary-voronoi",
    }
}

impl PursuerStrategy {
    /// Whether the world grants this strategy full information (every robot, the room).
    pub fn omniscient(self) -> bool {
        self == PursuerStrategy::Voronoi
    }
}

impl EvaderStrategy {
    /// Whether the world tells the evader where the gate is.
    pub fn knows_gate(self) -> bool {
        matches!(
            self,
            EvaderStrategy::GateAware
                | EvaderStrategy::AdversaryPaper
                | EvaderStrategy::AdversaryDefault
                | EvaderStrategy::AdversaryImproved
                | EvaderStrategy::AdversaryVoronoi
        )
    }
}

/// The evader's start, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EvaderStart {
    /// Uniform over the room (at least r from the walls and D from every pursuer), random heading.
    Random,
    /// A fixed pose.
    Fixed {
        /// Position.
        position: [f64; 2],
        /// Heading.
        heading: f64,
    },
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name for reports.
    pub name: String,
    /// Room vertices, counter-clockwise, strictly convex.
    pub vertices: Vec<[f64; 2]>,
    /// Gate ends O1, O2, ordered so that O1→O2 runs counter-clockwise.
    pub gate: [[f64; 2]; 2],
    /// Index i of the edge (vertices i → i+1) that holds the gate.
    pub gate_edge: usize,
    /// θ1 (STRATEGY.md section 1).
    pub theta1: f64,
    /// θ2.
    pub theta2: f64,
    /// Robot parameters and control step.
    pub params: RobotParams,
    /// Timeout in game seconds.
    pub timeout: f64,
    /// The evader's start.
    pub evader_start: EvaderStart,
    /// The pursuers' sweep.
    pub sweep: SweepKind,
    /// The pursuers' strategy.
    pub pursuer_strategy: PursuerStrategy,
    /// The evader's strategy.
    pub evader_strategy: EvaderStrategy,
    /// The raw file this came from, for recordings and replays.
    pub source: ScenarioFile,
}

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {path}: {reason}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        reason: String,
    },
    /// Not valid TOML, or a key or type the schema does not have.
    #[error("scenario is not valid: {0}")]
    Parse(String),
    /// A field whose value is refused.
    #[error("scenario field `{field}`: {reason}")]
    Invalid {
        /// Dotted path of the field, e.g. `environment.gate`.
        field: String,
        /// Why.
        reason: String,
    },
}

fn invalid(field: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn norm(a: [f64; 2]) -> f64 {
    dot(a, a).sqrt()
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

/// Angle of `v` measured from `axis`, in [0, 2π).
fn angle_from(axis: [f64; 2], v: [f64; 2]) -> f64 {
    let a = cross(axis, v).atan2(dot(axis, v));
    if a < 0.0 {
        a + std::f64::consts::TAU
    } else {
        a
    }
}

impl Scenario {
    /// The built-in scenario `paper` (STRATEGY.md section 1).
    pub fn paper() -> Scenario {
        Scenario::from_toml(PAPER_TOML).expect("the built-in paper scenario is valid")
    }

    /// Parse and validate TOML text.
    pub fn from_toml(text: &str) -> Result<Scenario, ScenarioError> {
        let file: ScenarioFile = toml::from_str(text)
            .map_err(|e| ScenarioError::Parse(e.to_string().trim().to_string()))?;
        Scenario::from_file(file)
    }

    /// Read, parse and validate a file.
    pub fn load(path: &std::path::Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Scenario::from_toml(&text).map_err(|e| match e {
            ScenarioError::Parse(m) => ScenarioError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// `paper` for the built-in scenario, otherwise a path to a TOML file.
    pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if name_or_path == "paper" {
            Ok(Scenario::paper())
        } else {
            Scenario::load(std::path::Path::new(name_or_path))
        }
    }

    /// The scenario as TOML text (round-trips through [`Scenario::from_toml`]).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.source).unwrap_or_default()
    }

    /// Validate a raw file.
    pub fn from_file(file: ScenarioFile) -> Result<Scenario, ScenarioError> {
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

        let vertices = file.environment.vertices.clone();
        validate_polygon(&vertices)?;
        let (gate, gate_edge) =
            validate_gate(&vertices, file.environment.gate, radius, sensing_range)?;
        let (theta1, theta2) = gate_angles(&vertices, gate, gate_edge);
        for (k, start) in pursuer_starts(gate, theta1, theta2, radius)
            .iter()
            .enumerate()
        {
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
                let clearance = min_wall_distance(&vertices, p);
                if clearance < radius {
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

        Ok(Scenario {
            name: file.name.clone().unwrap_or_else(|| "custom".to_string()),
            vertices,
            gate,
            gate_edge,
            theta1,
            theta2,
            params: RobotParams {
                radius,
                axle,
                max_speed,
                sensing_range,
                dt,
                capture_epsilon: game.capture_epsilon,
            },
            timeout,
            evader_start,
            sweep: file.pursuers.sweep,
            pursuer_strategy: file.pursuers.strategy,
            evader_strategy: file.evader.strategy,
            source: file,
        })
    }

    /// Set the sweep (the validated field and the raw source, which recordings and batch
    /// files carry).
    pub fn set_sweep(&mut self, sweep: SweepKind) {
        self.sweep = sweep;
        self.source.pursuers.sweep = sweep;
    }

    /// Set the pursuers' strategy (validated field and source).
    pub fn set_pursuer_strategy(&mut self, strategy: PursuerStrategy) {
        self.pursuer_strategy = strategy;
        self.source.pursuers.strategy = strategy;
    }

    /// Set the evader's strategy (validated field and source).
    pub fn set_evader_strategy(&mut self, strategy: EvaderStrategy) {
        self.evader_strategy = strategy;
        self.source.evader.strategy = strategy;
    }

    /// The pursuers' start poses `[x, y, heading]` (Eq. 2, 3).
    pub fn pursuer_starts(&self) -> [[f64; 3]; 3] {
        pursuer_starts(self.gate, self.theta1, self.theta2, self.params.radius)
    }

    /// Number of ticks after which the game times out.
    pub fn max_ticks(&self) -> u64 {
        (self.timeout / self.params.dt).round() as u64
    }
}

/// The pursuers' start poses `[x, y, heading]` (Eq. 2, 3): P_i at (2i−1)/6 of the way from O1
/// to O2, moved r inwards so that its body stands on the gate, heading θ1 − (2i−1)(θ1−θ2)/6
/// from the gate axis (room-frame heading in (−π, π]).
pub fn pursuer_starts(gate: [[f64; 2]; 2], theta1: f64, theta2: f64, radius: f64) -> [[f64; 3]; 3] {
    let along = sub(gate[1], gate[0]);
    let len = norm(along);
    let axis = [along[0] / len, along[1] / len];
    let inward = [-axis[1], axis[0]];
    let axis_angle = axis[1].atan2(axis[0]);
    let mut starts = [[0.0; 3]; 3];
    for (k, start) in starts.iter_mut().enumerate() {
        let f = (2.0 * (k + 1) as f64 - 1.0) / 6.0;
        let heading = axis_angle + theta1 - (2.0 * (k + 1) as f64 - 1.0) * (theta1 - theta2) / 6.0;
        *start = [
            gate[0][0] + along[0] * f + inward[0] * radius,
            gate[0][1] + along[1] * f + inward[1] * radius,
            heading.sin().atan2(heading.cos()),
        ];
    }
    starts
}

/// Signed distance from `p` to the line of edge i (positive inside a counter-clockwise polygon),
/// minimised over the edges: the clearance from the walls (negative outside).
pub fn min_wall_distance(vertices: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let a = vertices[i];
            let b = vertices[(i + 1) % n];
            let e = sub(b, a);
            cross(e, sub(p, a)) / norm(e)
        })
        .fold(f64::INFINITY, f64::min)
}

fn validate_polygon(vertices: &[[f64; 2]]) -> Result<(), ScenarioError> {
    const FIELD: &str = "environment.vertices";
    if vertices.len() < 3 {
        return Err(invalid(
            FIELD,
            format!("need at least 3 vertices, got {}", vertices.len()),
        ));
    }
    if vertices.len() > crate::truth::MAX_TRUTH_VERTICES {
        return Err(invalid(
            FIELD,
            format!(
                "at most {} vertices, got {}",
                crate::truth::MAX_TRUTH_VERTICES,
                vertices.len()
            ),
        ));
    }
    for (i, v) in vertices.iter().enumerate() {
        if !(v[0].is_finite() && v[1].is_finite()) {
            return Err(invalid(
                FIELD,
                format!("vertex {i} is not a finite point: {v:?}"),
            ));
        }
    }
    let n = vertices.len();
    let mut area2 = 0.0;
    for i in 0..n {
        let a = vertices[i];
        let b = vertices[(i + 1) % n];
        if norm(sub(b, a)) < 1e-9 {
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
    for i in 0..n {
        let prev = vertices[(i + n - 1) % n];
        let here = vertices[i];
        let next = vertices[(i + 1) % n];
        let turn = cross(sub(here, prev), sub(next, here))
            / (norm(sub(here, prev)) * norm(sub(next, here)));
        if turn <= 1e-9 {
            return Err(invalid(
                FIELD,
                format!("the room is not strictly convex: the boundary turns clockwise or runs straight at vertex {i} {here:?}"),
            ));
        }
    }
    // A convex polygon whose every turn is left can still wind around twice.
    let mut total = 0.0;
    for i in 0..n {
        let prev = vertices[(i + n - 1) % n];
        let here = vertices[i];
        let next = vertices[(i + 1) % n];
        total += angle_from(sub(here, prev), sub(next, here));
    }
    if (total - std::f64::consts::TAU).abs() > 1e-6 {
        return Err(invalid(
            FIELD,
            "the boundary winds around more than once: not a simple convex polygon",
        ));
    }
    Ok(())
}

fn validate_gate(
    vertices: &[[f64; 2]],
    gate: [[f64; 2]; 2],
    radius: f64,
    sensing_range: f64,
) -> Result<([[f64; 2]; 2], usize), ScenarioError> {
    const FIELD: &str = "environment.gate";
    if !gate.iter().all(|p| p[0].is_finite() && p[1].is_finite()) {
        return Err(invalid(
            FIELD,
            format!("ends must be finite points, got {gate:?}"),
        ));
    }
    let length = norm(sub(gate[1], gate[0]));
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
    let n = vertices.len();
    let tol = edge_tolerance(vertices);
    for i in 0..n {
        let a = vertices[i];
        let b = vertices[(i + 1) % n];
        let e = sub(b, a);
        let len = norm(e);
        let on_edge = |p: [f64; 2]| {
            let t = dot(sub(p, a), e) / (len * len);
            (cross(e, sub(p, a)) / len).abs() <= tol && t >= -tol / len && t <= 1.0 + tol / len
        };
        if on_edge(gate[0]) && on_edge(gate[1]) {
            // Order the ends the boundary's way (counter-clockwise): O1 nearer vertex i.
            let t0 = dot(sub(gate[0], a), e);
            let t1 = dot(sub(gate[1], a), e);
            let ordered = if t0 <= t1 { gate } else { [gate[1], gate[0]] };
            return Ok((ordered, i));
        }
    }
    Err(invalid(
        FIELD,
        format!("the ends {gate:?} do not lie on one edge of the room"),
    ))
}

/// How far a point may lie off an edge and still count as on it: relative to the room's size,
/// not to its distance from the origin (a room in UTM coordinates is no less exact).
fn edge_tolerance(vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    let longest = (0..n)
        .map(|i| norm(sub(vertices[(i + 1) % n], vertices[i])))
        .fold(0.0, f64::max);
    1e-9 * longest.max(1e-3)
}

/// θ1, θ2 of STRATEGY.md section 1: the directions in which the boundary leaves each gate end,
/// measured from the axis O1→O2.
fn gate_angles(vertices: &[[f64; 2]], gate: [[f64; 2]; 2], edge: usize) -> (f64, f64) {
    let n = vertices.len();
    let axis = sub(gate[1], gate[0]);
    let a = vertices[edge];
    let b = vertices[(edge + 1) % n];
    let tol = edge_tolerance(vertices);
    let close = |p: [f64; 2], q: [f64; 2]| norm(sub(p, q)) <= tol;
    let theta1 = if close(gate[0], a) {
        angle_from(axis, sub(vertices[(edge + n - 1) % n], a))
    } else {
        std::f64::consts::PI
    };
    let theta2 = if close(gate[1], b) {
        angle_from(axis, sub(vertices[(edge + 2) % n], b))
    } else {
        0.0
    };
    (theta1, theta2)
}

/// The built-in `paper` scenario: the paper's Sec. 5 room, gate at a corner on the 6.5 m edge.
pub const PAPER_TOML: &str = r#"name = "paper"

[environment]
vertices = [[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]]
gate = [[0.0, 0.0], [1.0, 0.0]]

[robots]
radius = 0.1
axle = 0.2
max_speed = 0.5
sensing_range = 1.0

[game]
dt = 0.01
timeout = 120.0
capture_epsilon = 0.01

[evader]
start = "random"

[pursuers]
sweep = "default"
"#;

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
    fn default_strategies_are_left_out_of_the_written_toml() {
        let s = Scenario::paper();
        assert_eq!(s.pursuer_strategy, PursuerStrategy::Paper);
        assert_eq!(s.evader_strategy, EvaderStrategy::Paper);
        assert!(!s.to_toml().contains("strategy"), "{}", s.to_toml());
        let mut t = s.clone();
        t.set_pursuer_strategy(PursuerStrategy::GateGuard);
        t.set_evader_strategy(EvaderStrategy::RandomWalk);
        let again = Scenario::from_toml(&t.to_toml()).expect("round trip");
        assert_eq!(again.pursuer_strategy, PursuerStrategy::GateGuard);
        assert_eq!(again.evader_strategy, EvaderStrategy::RandomWalk);
    }

    #[test]
    fn strategy_names_and_codes_round_trip() {
        for &p in PursuerStrategy::ALL {
            assert_eq!(p.as_str().parse::<PursuerStrategy>(), Ok(p));
            assert_eq!(PursuerStrategy::from_code(p.code()), p);
        }
        for &e in EvaderStrategy::ALL {
            assert_eq!(e.as_str().parse::<EvaderStrategy>(), Ok(e));
            assert_eq!(EvaderStrategy::from_code(e.code()), e);
        }
        let Err(err) = "zigzag".parse::<PursuerStrategy>() else {
            panic!("zigzag is no pursuer strategy");
        };
        assert!(
            err.contains("\"zigzag\"") && err.contains("\"gate-guard\""),
            "{err}"
        );
    }

    #[test]
    fn toml_round_trip() {
        let s = Scenario::paper();
        let again = Scenario::from_toml(&s.to_toml()).expect("round trip");
        assert_eq!(s, again);
    }
}
