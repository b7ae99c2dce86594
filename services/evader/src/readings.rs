//! Readings of the paper's Section 3 that the ablation (`pegsim study ablation`) compares.
//!
//! Algorithm 3.1 is printed with symbols lost; two places decide how long an evader survives
//! and can be read more than one way (docs/strategy-notes.md, "Ablation", quotes the
//! sentences):
//! - **Several pursuers seen.** The `paper` evader heads along the bisector of the largest
//!   empty angular gap between the seen pursuers' bearings (STRATEGY.md's reading). The
//!   printed formula, taken literally, is another: the α's are the unsigned angles
//!   ∠P_J(k) E P_J(k+1) between pursuers consecutive in *index* order (and ∠P_J(1) E P_J(|J|)),
//!   and `Turn = (π − max/2) − α_E`, measured from P_index, turns the evader to
//!   `bearing(P_index) ± (π − max/2)`: straight away from the bisector of the widest pair.
//! - **At a wall.** "Evader rotated by the angle θp − θe and moves linearly": the `paper`
//!   evader slides along a wall its heading runs into (rule 4 of STRATEGY.md 4.4, a choice);
//!   read literally, it keeps its heading and the wall stops it.

use pegsim_geometry::{angle_of, cross, wrap_angle, Vec2};

/// Which reading of Section 3 the evader plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reading {
    /// Several pursuers seen: the printed Turn formula instead of the largest-gap bisector.
    pub literal_turn: bool,
    /// Fleeing into a wall: slide along it (rule 4) instead of being stopped by it.
    pub slide_at_walls: bool,
}

impl Reading {
    /// The `paper` evader (STRATEGY.md section 3 as read there).
    pub const PAPER: Reading = Reading {
        literal_turn: false,
        slide_at_walls: true,
    };
    /// `paper-literal-turn`.
    pub const LITERAL_TURN: Reading = Reading {
        literal_turn: true,
        slide_at_walls: true,
    };
    /// `paper-no-slide`.
    pub const NO_SLIDE: Reading = Reading {
        literal_turn: false,
        slide_at_walls: false,
    };
}

/// Algorithm 3.1 with its printed Turn formula read literally (module docs). One pursuer: its
/// heading, as in the `paper` reading. `pursuers` are in index order, as observed.
pub fn literal_turn_heading(evader: Vec2, pursuers: &[(Vec2, f64)]) -> Option<f64> {
    match pursuers {
        [] => None,
        [(_, heading)] => Some(*heading),
        _ => {
            let n = pursuers.len();
            // (k, k+1) for k < |J|, then (1, |J|): the printed loop's pairs.
            let pairs = (0..n - 1)
                .map(|k| (k, k + 1))
                .chain(std::iter::once((0, n - 1)));
            let mut best: Option<(f64, usize, usize)> = None;
            for (i, j) in pairs {
                let (a, b) = (pursuers[i].0 - evader, pursuers[j].0 - evader);
                let angle = wrap_angle(angle_of(b) - angle_of(a)).abs();
                if best.is_none_or(|(m, _, _)| angle > m) {
                    best = Some((angle, i, j));
                }
            }
            let (max, i, j) = best?;
            let (a, b) = (pursuers[i].0 - evader, pursuers[j].0 - evader);
            // The sense in which P_j lies from P_index; away from the pair's bisector.
            let sense = if cross(a, b) >= 0.0 { 1.0 } else { -1.0 };
            Some(wrap_angle(
                angle_of(a) - sense * (std::f64::consts::PI - max / 2.0),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_geometry::unit;

    #[test]
    fn two_pursuers_literal_equals_the_largest_gap_bisector() {
        // With two pursuers both readings flee away from the pair's bisector.
        let ps = [(Vec2::new(1.0, 0.0), 0.0), (Vec2::new(0.0, 1.0), 0.0)];
        let literal = literal_turn_heading(Vec2::zeros(), &ps).expect("a heading");
        let gap = crate::avoidance_heading(Vec2::zeros(), &ps).expect("a heading");
        assert!(
            wrap_angle(literal - gap).abs() < 1e-12,
            "{literal} vs {gap}"
        );
    }

    #[test]
    fn three_pursuers_literal_flees_the_widest_pair_not_the_widest_gap() {
        // Bearings 0, 1, 2 rad in index order: pairs (0,1) = 1, (1,2) = 1, (0,2) = 2; the widest
        // pair is P1–P3, its bisector at 1 rad, so the literal reading heads for 1 + π, into the
        // gap beyond them — here the same as the gap bisector (π + 1).
        let ps = [(unit(0.0), 0.0), (unit(1.0), 0.0), (unit(2.0), 0.0)];
        let h = literal_turn_heading(Vec2::zeros(), &ps).expect("a heading");
        assert!(
            wrap_angle(h - (std::f64::consts::PI + 1.0)).abs() < 1e-12,
            "{h}"
        );
        // Bearings 0, 2, 1 in index order: pairs (0,2) = 2, (2,1) = 1, (0,1) = 1 — the same
        // widest pair; while bearings 0, 2.5, 4 (pairs 2.5, 1.5, 2.28): the widest pair is the
        // first, away from its bisector (1.25 rad) is 1.25 − π, towards the third pursuer's side.
        let ps = [(unit(0.0), 0.0), (unit(2.5), 0.0), (unit(4.0), 0.0)];
        let h = literal_turn_heading(Vec2::zeros(), &ps).expect("a heading");
        assert!(
            wrap_angle(h - (1.25 - std::f64::consts::PI)).abs() < 1e-12,
            "{h}"
        );
        let gap = crate::avoidance_heading(Vec2::zeros(), &ps).expect("a heading");
        assert!(wrap_angle(h - gap).abs() > 0.1, "the readings differ here");
    }
}
