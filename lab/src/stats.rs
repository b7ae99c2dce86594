//! Statistics over many games: outcome counts, the capture rate with its 95 % Wilson interval,
//! order statistics of the interception time, mean distances. Computed from rows in game-index
//! order, so a merged set of shards gives exactly the figures of one unsharded batch.

use serde::{Deserialize, Serialize};

use pegsim_world::GameSummary;

/// z for a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// Order statistics of a sample (all null when it is empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Spread {
    /// Number of values.
    pub n: usize,
    /// Smallest.
    pub min: Option<f64>,
    /// 10th percentile.
    pub p10: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// Mean.
    pub mean: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
    /// Largest.
    pub max: Option<f64>,
}

/// Quantile q ∈ [0, 1] of sorted values, by linear interpolation between order statistics.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64))
}

impl Spread {
    /// The spread of `values` (taken in the order given for the mean's sum).
    pub fn of(values: &[f64]) -> Spread {
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        Spread {
            n,
            min: sorted.first().copied(),
            p10: quantile(&sorted, 0.1),
            median: quantile(&sorted, 0.5),
            mean: (n > 0).then(|| values.iter().sum::<f64>() / n as f64),
            p90: quantile(&sorted, 0.9),
            max: sorted.last().copied(),
        }
    }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials.
pub fn wilson95(k: usize, n: usize) -> Option<[f64; 2]> {
    if n == 0 {
        return None;
    }
    let n_f = n as f64;
    let p = k as f64 / n_f;
    let z2 = Z95 * Z95;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = Z95 * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt() / denom;
    Some([(centre - half).max(0.0), (centre + half).min(1.0)])
}

/// Mean distance per robot over the pursuit and capture phases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MeanDistances {
    /// Evader.
    pub evader: Option<f64>,
    /// P1, P2, P3.
    pub pursuers: [Option<f64>; 3],
}

/// Figures over a set of games.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Stats {
    /// Games.
    pub runs: usize,
    /// Captured.
    pub captured: usize,
    /// Escaped.
    pub escaped: usize,
    /// Timed out.
    pub timeout: usize,
    /// captured / runs (null for no games).
    pub capture_rate: Option<f64>,
    /// 95 % Wilson interval of the capture rate.
    pub capture_rate_ci95: Option<[f64; 2]>,
    /// From first detection to capture, over captured games.
    pub interception_time_s: Spread,
    /// Whole game time, over captured games.
    pub game_time_s: Spread,
    /// Mean distances over games with a detection.
    pub mean_distance_m: MeanDistances,
}

impl Stats {
    /// Figures over `games`.
    pub fn of<'a>(games: impl IntoIterator<Item = &'a GameSummary>) -> Stats {
        let games: Vec<&GameSummary> = games.into_iter().collect();
        let count = |o: &str| games.iter().filter(|g| g.outcome == o).count();
        let runs = games.len();
        let captured = count("captured");
        let interception: Vec<f64> = games.iter().filter_map(|g| g.interception_time_s).collect();
        let game_time: Vec<f64> = games
            .iter()
            .filter(|g| g.outcome == "captured")
            .map(|g| g.game_time_s)
            .collect();
        let detected: Vec<&&GameSummary> = games
            .iter()
            .filter(|g| g.detection_time_s.is_some())
            .collect();
        let mean = |f: &dyn Fn(&GameSummary) -> f64| {
            (!detected.is_empty())
                .then(|| detected.iter().map(|g| f(g)).sum::<f64>() / detected.len() as f64)
        };
        Stats {
            runs,
            captured,
            escaped: count("escaped"),
            timeout: count("timeout"),
            capture_rate: (runs > 0).then(|| captured as f64 / runs as f64),
            capture_rate_ci95: wilson95(captured, runs),
            interception_time_s: Spread::of(&interception),
            game_time_s: Spread::of(&game_time),
            mean_distance_m: MeanDistances {
                evader: mean(&|g| g.distances_m.evader),
                pursuers: [
                    mean(&|g| g.distances_m.pursuers[0]),
                    mean(&|g| g.distances_m.pursuers[1]),
                    mean(&|g| g.distances_m.pursuers[2]),
                ],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), Some(3.0));
        assert_eq!(quantile(&v, 0.1), Some(1.4));
        assert_eq!(quantile(&[], 0.5), None);
        let s = Spread::of(&[3.0, 1.0, 2.0]);
        assert_eq!(
            (s.min, s.median, s.max, s.mean),
            (Some(1.0), Some(2.0), Some(3.0), Some(2.0))
        );
    }

    #[test]
    fn wilson_interval_matches_a_hand_computation() {
        // 95 of 100: centre (0.95 + 1.92/100)/(1.0384) ≈ 0.9334, half ≈ 0.0447.
        let [lo, hi] = wilson95(95, 100).expect("interval");
        assert!(
            (lo - 0.8883).abs() < 1e-3 && (hi - 0.9785).abs() < 1e-3,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson95(0, 10).expect("interval");
        assert_eq!(lo, 0.0);
        assert!(hi > 0.2 && hi < 0.35);
        assert!(wilson95(0, 0).is_none());
    }
}
