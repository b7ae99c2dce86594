//! What every study's tables show about a group of games ([`Figures`]), and the CSV columns
//! taken straight from it ([`Col`]): each study names its columns once, and its header and its
//! cells come from the same list.

use pegsim_world::GameSummary;

use super::csv_opt;
use crate::stats::{wilson95, Spread};

/// Figures over a group of games, beyond [`crate::stats::Stats`]: what every study's table
/// shows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Figures {
    /// Games.
    pub runs: usize,
    /// Captured.
    pub captured: usize,
    /// Escaped.
    pub escaped: usize,
    /// Timed out.
    pub timeout: usize,
    /// Never detected (the sweep never saw the evader).
    pub never_detected: usize,
    /// Escaped without ever being detected (slipped past the sweep).
    pub escaped_unseen: usize,
    /// captured / runs.
    pub capture_rate: Option<f64>,
    /// Wilson 95 % interval of the capture rate.
    pub capture_rate_ci95: Option<[f64; 2]>,
    /// From first detection to capture, over captured games.
    pub interception_time_s: Spread,
    /// Whole game time, over captured games.
    pub game_time_s: Spread,
    /// First detection time, over detected games.
    pub detection_time_s: Spread,
    /// Mean distance in the pursuit and capture phases over captured games: evader, P1..P3.
    pub mean_distance_m: [Option<f64>; 4],
    /// Evader distance / interception time, over captured games with positive time.
    pub evader_speed_m_per_s: Spread,
    /// Games where the sufficient condition held at detection.
    pub held: usize,
    /// ... of which captured.
    pub held_captured: usize,
    /// ... of which escaped (the counterexamples).
    pub held_escaped: usize,
    /// ... of which timed out.
    pub held_timeout: usize,
    /// Games where it did not hold, and of them captured.
    pub not_held: usize,
    /// ... of which captured.
    pub not_held_captured: usize,
}

impl Figures {
    /// Figures over `games`.
    pub fn of<'a>(games: impl IntoIterator<Item = &'a GameSummary>) -> Figures {
        let games: Vec<&GameSummary> = games.into_iter().collect();
        let count = |f: &dyn Fn(&GameSummary) -> bool| games.iter().filter(|g| f(g)).count();
        let captured: Vec<&&GameSummary> =
            games.iter().filter(|g| g.outcome == "captured").collect();
        let runs = games.len();
        let mean = |f: &dyn Fn(&GameSummary) -> f64| {
            (!captured.is_empty())
                .then(|| captured.iter().map(|g| f(g)).sum::<f64>() / captured.len() as f64)
        };
        let held = |g: &GameSummary| g.sufficient_condition == Some(true);
        let not_held = |g: &GameSummary| g.sufficient_condition == Some(false);
        Figures {
            runs,
            captured: captured.len(),
            escaped: count(&|g| g.outcome == "escaped"),
            timeout: count(&|g| g.outcome == "timeout"),
            never_detected: count(&|g| g.detection_time_s.is_none()),
            escaped_unseen: count(&|g| g.outcome == "escaped" && g.detection_time_s.is_none()),
            capture_rate: (runs > 0).then(|| captured.len() as f64 / runs as f64),
            capture_rate_ci95: wilson95(captured.len(), runs),
            interception_time_s: Spread::of(
                &captured
                    .iter()
                    .filter_map(|g| g.interception_time_s)
                    .collect::<Vec<_>>(),
            ),
            game_time_s: Spread::of(&captured.iter().map(|g| g.game_time_s).collect::<Vec<_>>()),
            detection_time_s: Spread::of(
                &games
                    .iter()
                    .filter_map(|g| g.detection_time_s)
                    .collect::<Vec<_>>(),
            ),
            mean_distance_m: [
                mean(&|g| g.distances_m.evader),
                mean(&|g| g.distances_m.pursuers[0]),
                mean(&|g| g.distances_m.pursuers[1]),
                mean(&|g| g.distances_m.pursuers[2]),
            ],
            evader_speed_m_per_s: Spread::of(
                &captured
                    .iter()
                    .filter_map(|g| match g.interception_time_s {
                        Some(t) if t > 0.0 => Some(g.distances_m.evader / t),
                        _ => None,
                    })
                    .collect::<Vec<_>>(),
            ),
            held: count(&held),
            held_captured: count(&|g| held(g) && g.outcome == "captured"),
            held_escaped: count(&|g| held(g) && g.outcome == "escaped"),
            held_timeout: count(&|g| held(g) && g.outcome == "timeout"),
            not_held: count(&not_held),
            not_held_captured: count(&|g| not_held(g) && g.outcome == "captured"),
        }
    }

    /// "97.0 % [95.8, 97.9]".
    pub fn rate_cell(&self) -> String {
        match (self.capture_rate, self.capture_rate_ci95) {
            (Some(r), Some([lo, hi])) => {
                format!("{:.1} % [{:.1}, {:.1}]", 100.0 * r, 100.0 * lo, 100.0 * hi)
            }
            _ => "–".into(),
        }
    }
}

/// A column of a study's CSV that comes straight from a group's [`Figures`]: every study
/// names its columns once, and the header and the cells are made from the same list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Col {
    /// `games`.
    Games,
    /// `captured`.
    Captured,
    /// `escaped`.
    Escaped,
    /// `timeout`.
    Timeout,
    /// `escaped_unseen`.
    EscapedUnseen,
    /// `capture_rate`.
    CaptureRate,
    /// `ci95_lo`.
    Ci95Lo,
    /// `ci95_hi`.
    Ci95Hi,
    /// `interception_median_s`.
    InterceptionMedian,
    /// `interception_p10_s`.
    InterceptionP10,
    /// `interception_p90_s`.
    InterceptionP90,
    /// `game_time_median_s`.
    GameTimeMedian,
    /// `game_time_p10_s`.
    GameTimeP10,
    /// `game_time_p90_s`.
    GameTimeP90,
    /// `held`.
    Held,
    /// `held_escaped`.
    HeldEscaped,
}

impl Col {
    /// The CSV header of the column.
    pub fn name(self) -> &'static str {
        match self {
            Col::Games => "games",
            Col::Captured => "captured",
            Col::Escaped => "escaped",
            Col::Timeout => "timeout",
            Col::EscapedUnseen => "escaped_unseen",
            Col::CaptureRate => "capture_rate",
            Col::Ci95Lo => "ci95_lo",
            Col::Ci95Hi => "ci95_hi",
            Col::InterceptionMedian => "interception_median_s",
            Col::InterceptionP10 => "interception_p10_s",
            Col::InterceptionP90 => "interception_p90_s",
            Col::GameTimeMedian => "game_time_median_s",
            Col::GameTimeP10 => "game_time_p10_s",
            Col::GameTimeP90 => "game_time_p90_s",
            Col::Held => "held",
            Col::HeldEscaped => "held_escaped",
        }
    }

    /// The headers of `cols`.
    pub fn names(cols: &[Col]) -> Vec<&'static str> {
        cols.iter().map(|c| c.name()).collect()
    }

    /// [`Col::OUTCOMES`] followed by `more`.
    pub fn with_outcomes(more: &[Col]) -> Vec<Col> {
        [Col::OUTCOMES.as_slice(), more].concat()
    }

    /// The outcome counts and the capture rate with its interval.
    pub const OUTCOMES: [Col; 7] = [
        Col::Games,
        Col::Captured,
        Col::Escaped,
        Col::Timeout,
        Col::CaptureRate,
        Col::Ci95Lo,
        Col::Ci95Hi,
    ];
}

impl Figures {
    /// The cells of `cols`, in order.
    pub fn cells(&self, cols: &[Col]) -> Vec<String> {
        cols.iter()
            .map(|c| match c {
                Col::Games => self.runs.to_string(),
                Col::Captured => self.captured.to_string(),
                Col::Escaped => self.escaped.to_string(),
                Col::Timeout => self.timeout.to_string(),
                Col::EscapedUnseen => self.escaped_unseen.to_string(),
                Col::CaptureRate => csv_opt(self.capture_rate),
                Col::Ci95Lo => csv_opt(self.capture_rate_ci95.map(|c| c[0])),
                Col::Ci95Hi => csv_opt(self.capture_rate_ci95.map(|c| c[1])),
                Col::InterceptionMedian => csv_opt(self.interception_time_s.median),
                Col::InterceptionP10 => csv_opt(self.interception_time_s.p10),
                Col::InterceptionP90 => csv_opt(self.interception_time_s.p90),
                Col::GameTimeMedian => csv_opt(self.game_time_s.median),
                Col::GameTimeP10 => csv_opt(self.game_time_s.p10),
                Col::GameTimeP90 => csv_opt(self.game_time_s.p90),
                Col::Held => self.held.to_string(),
                Col::HeldEscaped => self.held_escaped.to_string(),
            })
            .collect()
    }
}
