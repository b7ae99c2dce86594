//! The scenario: room, gate, robots, game settings, and the strategy variants.
//!
//! A scenario file is TOML with `deny_unknown_fields` everywhere; only `[environment]` is
//! required, every other table defaults to the paper's values (STRATEGY.md section 1). A file is
//! parsed here into [`ScenarioFile`] (the raw schema), and validated once into [`Scenario`] by
//! `pegsim_geometry::scenario` (where the geometry is; this crate holds data and parsing only);
//! every rejection names the field and the reason.
//!
//! ```
//! let text = r#"
//! [environment]
//! vertices = [[0,0],[4,0],[4,3],[0,3]]
//! gate = [[1,0],[2,0]]
//! "#;
//! let file = pegsim_interfaces::scenario::ScenarioFile::from_toml(text).unwrap();
//! assert_eq!(file.environment.vertices.len(), 4);
//! assert_eq!(file.robots.sensing_range, 1.0); // the paper's default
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

impl ScenarioFile {
    /// Parse TOML text (syntax, keys and types; the values are validated by
    /// `pegsim_geometry::scenario`).
    pub fn from_toml(text: &str) -> Result<ScenarioFile, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string().trim().to_string()))
    }

    /// Read and parse a file; a parse error names the path.
    pub fn load(path: &std::path::Path) -> Result<ScenarioFile, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            kind: e.kind(),
            source: SharedIoError(std::sync::Arc::new(e)),
        })?;
        ScenarioFile::from_toml(&text).map_err(|e| match e {
            ScenarioError::Parse(m) => ScenarioError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }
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
    /// The pursuers' start poses `[x, y, heading]` (Eq. 2, 3), computed by validation.
    pub pursuer_start_poses: [[f64; 3]; 3],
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
    /// What validation moved into place (a gate end or vertex within 1 mm of where it must
    /// lie), each naming the field and the distance; empty for an exact file.
    pub warnings: Vec<String>,
    /// The file this came from (with anything snapped in place), for recordings and replays.
    pub source: ScenarioFile,
}

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// What kind of failure (not found, permission denied, a directory…).
        kind: std::io::ErrorKind,
        /// The OS error.
        #[source]
        source: SharedIoError,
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

/// An `io::Error` that can be cloned and compared, so that [`ScenarioError`] stays `Clone` and
/// `PartialEq` while keeping the operating system's error as its source. Two are equal when
/// they are the same error or have the same kind and message.
#[derive(Debug, Clone)]
pub struct SharedIoError(pub std::sync::Arc<std::io::Error>);

impl std::fmt::Display for SharedIoError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for SharedIoError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.0)
    }
}

impl PartialEq for SharedIoError {
    fn eq(&self, other: &SharedIoError) -> bool {
        std::sync::Arc::ptr_eq(&self.0, &other.0)
            || (self.0.kind() == other.0.kind() && self.0.to_string() == other.0.to_string())
    }
}

impl Scenario {
    /// The scenario as TOML text (parses back into the same [`ScenarioFile`]).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.source).unwrap_or_default()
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
        self.pursuer_start_poses
    }

    /// Number of ticks after which the game times out.
    pub fn max_ticks(&self) -> u64 {
        (self.timeout / self.params.dt).round() as u64
    }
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
    fn paper_file_parses_with_the_papers_values() {
        let file = ScenarioFile::from_toml(PAPER_TOML).expect("parses");
        assert_eq!(file.environment.gate, [[0.0, 0.0], [1.0, 0.0]]);
        assert_eq!(file.game.dt, 0.01);
        assert_eq!(file.pursuers.strategy, PursuerStrategy::Paper);
        assert_eq!(file.evader.strategy, EvaderStrategy::Paper);
        let text = toml::to_string(&file).expect("writes");
        assert!(!text.contains("strategy"), "{text}");
        assert_eq!(ScenarioFile::from_toml(&text).expect("round trip"), file);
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
}
