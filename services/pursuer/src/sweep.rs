//! The sweep phase (Algorithm 4.1): two variants.
//!
//! **Lanes** (the default, [`lanes_step`]): boustrophedon lanes parallel to the gate, one per
//! pursuer per pass. Pursuer i runs the lane at distance `n = (N0 + (i−1)·S)·D` from the gate
//! line, end to end (a leg ends where the boundary is within `STOP·D` ahead), then all three
//! shift `3·S·D` further from the gate, hugging the wall they reached, and run back. The first
//! pass runs both ways (first towards O1's side, then across), so the whole width is crossed.
//! With `S = 1.8` the bands of the three lanes (each ±0.9D) tile the room, the wall-hugging
//! shifts cover the lane ends, and a lane that meets the far wall before its level is run where
//! it stopped; after that the sweep turns round and sweeps back towards the gate. The column of
//! three spans 5.4D, so in a room up to about that deep it is a barrier the evader cannot
//! cross unseen. Its coverage is proven by test on four rooms (`services/pegsim/tests/coverage.rs`).
//!
//! **Paper** ([`zigzag_step`]): the paper's zig-zag as read in STRATEGY.md section 4.1: fan-out
//! along the Eq. 3 headings until P1 and P3 both see the boundary ahead, then turns by βk and
//! β'k, each leg ending when one pursuer sees the boundary ahead.

use pegsim_geometry::walls::{bound_velocity, WallLine};
use pegsim_geometry::{angle_of, unit, v2, wrap_angle, Vec2};
use pegsim_interfaces::{Observation, NO_HIT, N_BEAMS};
use serde::{Deserialize, Serialize};

use crate::frame::GateFrame;
use crate::team::Team;

/// Level of P1's first lane from the gate line, in D.
pub const N0: f64 = 0.5;
/// Lane spacing, in D (below 2 so that neighbouring bands overlap).
pub const S: f64 = 1.8;
/// A leg ends when the boundary is this close ahead, in D.
pub const STOP: f64 = 0.35;
/// Overlap λ between the zig-zag's passes, in D.
pub const LAMBDA: f64 = 0.5;
/// Ticks a zig-zag leg lasts at least before a boundary sighting ends it (the boundary that
/// ended the previous leg is still ahead while the team turns away from it).
pub const MIN_LEG_TICKS: u64 = 100;

/// Distance from `pos` along the unit direction `dir` to the boundary, as far as the pursuer
/// can tell: the nearest known wall line crossed, or the beam nearest that direction.
pub fn range_along(obs: &Observation, walls: &[WallLine], pos: Vec2, dir: Vec2) -> f64 {
    let mut best = f64::INFINITY;
    for w in walls {
        let m = v2(w.normal);
        let md = m.dot(&dir);
        if md < -1e-9 {
            best = best.min(((w.offset - m.dot(&pos)) / md).max(0.0));
        }
    }
    let spacing = std::f64::consts::TAU / N_BEAMS as f64;
    let rel = wrap_angle(angle_of(dir) - obs.pose.heading);
    let i = ((rel / spacing).round() as i64).rem_euclid(N_BEAMS as i64) as usize;
    let range = obs.beams[i];
    if range != NO_HIT && range >= 0.0 {
        best = best.min(range);
    }
    best
}

/// Where a pursuer is in its lanes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LaneStage {
    /// Moving along the gate normal to the lane's level (the first climb, and every shift).
    Shift,
    /// Running the lane.
    Run,
}

/// One pursuer's lane sweep state (kept in its memory block).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneState {
    /// Stage.
    pub stage: LaneStage,
    /// Target level, metres from the gate line.
    pub level: f64,
    /// Direction along the gate axis of the current (or next) leg: +1 or −1.
    pub dir: i8,
    /// +1 while passes move away from the gate, −1 while they come back.
    pub vertical: i8,
    /// The current lane was stopped short of its level by the boundary: the sweep turns round
    /// after it.
    pub clamped: bool,
    /// The first leg (towards O1's side), which is run back along the same lane.
    pub first_leg: bool,
    /// Hug the wall just reached while shifting.
    pub hug: bool,
}

impl LaneState {
    /// The start state of pursuer `me` (1..=3).
    pub fn new(me: u8, d: f64) -> LaneState {
        LaneState {
            stage: LaneStage::Shift,
            level: (N0 + (me as f64 - 1.0) * S) * d,
            dir: -1,
            vertical: 1,
            clamped: false,
            first_leg: true,
            hug: false,
        }
    }
}

/// Below this fraction of full speed along the way it wants to go, a pursuer whose wanted
/// velocity the walls cut down (rule 4) counts as stopped by the boundary.
pub const STUCK: f64 = 0.2;

/// One step of the lane sweep: the wanted velocity. `margin` is the wall margin of rule 4,
/// which the caller applies to the result; a shift ends where it would leave nothing of the
/// wanted motion (the boundary reached), and slides along slanted walls until then.
pub fn lanes_step(
    state: &mut LaneState,
    obs: &Observation,
    walls: &[WallLine],
    frame: &GateFrame,
    margin: f64,
) -> Vec2 {
    let d = obs.params.sensing_range;
    let speed = obs.params.max_speed;
    let pos = v2(obs.pose.position());
    let (_, n_cur) = frame.coords(pos);
    if state.stage == LaneStage::Shift {
        let sign = if state.level >= n_cur { 1.0 } else { -1.0 };
        let hug = if state.hug {
            -(state.dir as f64) * 0.5
        } else {
            0.0
        };
        let wanted = (frame.n * sign + frame.u * hug).normalize() * speed;
        let progress = bound_velocity(wanted, pos, walls, margin).dot(&(frame.n * sign));
        if (state.level - n_cur).abs() < 0.05 * d {
            state.stage = LaneStage::Run;
        } else if progress < STUCK * speed {
            state.level = n_cur;
            state.clamped = true;
            state.stage = LaneStage::Run;
        } else {
            return wanted;
        }
    }
    let travel = frame.u * state.dir as f64;
    let correction = (2.0 * (state.level - n_cur) / d).clamp(-1.0, 1.0);
    let wanted = (travel + frame.n * correction).normalize() * speed;
    let progress = bound_velocity(wanted, pos, walls, margin).dot(&travel);
    if range_along(obs, walls, pos, travel) <= STOP * d || progress < STUCK * speed {
        state.dir = -state.dir;
        if state.first_leg {
            state.first_leg = false;
        } else {
            if state.clamped {
                state.vertical = -state.vertical;
                state.clamped = false;
            }
            state.level += state.vertical as f64 * 3.0 * S * d;
            state.stage = LaneStage::Shift;
            state.hug = true;
        }
        return Vec2::zeros();
    }
    wanted
}

/// The zig-zag's state every pursuer shares (carried in team messages).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ZigZagShared {
    /// Leg number: 0 the fan-out, then one per turn.
    pub leg: u32,
    /// Tick at which the current leg began.
    pub leg_start: u64,
    /// The sender saw the boundary within D along its heading this tick.
    pub boundary_ahead: bool,
}

/// β_k of Algorithm 4.1 (unsigned), with h_k as read in STRATEGY.md section 4.1.
pub fn beta(k: u32, d: f64, delta: f64) -> f64 {
    let lambda = LAMBDA * d;
    if k <= 1 {
        let h1 = d;
        std::f64::consts::PI
            - pegsim_math::atan((d + lambda) / h1)
            - (std::f64::consts::FRAC_PI_2 - delta / 6.0)
    } else {
        let hk = (d / pegsim_math::tan(delta / 6.0) + (k as f64 - 1.0) * (d + lambda))
            * pegsim_math::tan(delta / 3.0);
        std::f64::consts::PI - pegsim_math::atan((d + lambda) / hk)
    }
}

/// Total turn of the team's headings at the start of leg `leg`: β1, β'1, β2, β'2, … with
/// β'k = ∓(π − |βk|) and the signs alternating with k. The first turn is clockwise, towards
/// O2's side **[reading]**.
pub fn cumulative_turn(leg: u32, d: f64, delta: f64) -> f64 {
    let mut total = 0.0;
    for l in 1..=leg {
        let k = l.div_ceil(2);
        let sign = if k % 2 == 1 { -1.0 } else { 1.0 };
        let b = beta(k, d, delta);
        total += if l % 2 == 1 {
            sign * b
        } else {
            -sign * (std::f64::consts::PI - b.abs())
        };
    }
    total
}

/// One step of the paper's zig-zag: updates the shared state and returns the wanted velocity.
pub fn zigzag_step(
    shared: &mut ZigZagShared,
    me: u8,
    obs: &Observation,
    team: &Team,
    frame: &GateFrame,
) -> Vec2 {
    let d = obs.params.sensing_range;
    let ahead = obs.beams[0];
    shared.boundary_ahead = ahead != NO_HIT && ahead >= 0.0 && ahead <= d;
    // Adopt the furthest leg any teammate is on.
    for m in &team.mates {
        if m.payload.zigzag.leg > shared.leg {
            shared.leg = m.payload.zigzag.leg;
            shared.leg_start = m.payload.zigzag.leg_start;
        }
    }
    let flag = |id: u8| {
        if id == me {
            shared.boundary_ahead
        } else {
            team.mate(id).is_some_and(|m| {
                m.payload.zigzag.boundary_ahead && m.payload.zigzag.leg == shared.leg
            })
        }
    };
    let leg_over = if shared.leg == 0 {
        flag(1) && flag(3)
    } else {
        obs.tick.saturating_sub(shared.leg_start) >= MIN_LEG_TICKS && shared.boundary_ahead
    };
    if leg_over {
        shared.leg += 1;
        shared.leg_start = obs.tick;
    }
    let delta = frame.theta1 - frame.theta2;
    let own = frame.theta1 - (2.0 * me as f64 - 1.0) * delta / 6.0;
    let heading = frame.axis_angle + own + cumulative_turn(shared.leg, d, delta);
    unit(heading) * obs.params.max_speed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_one_matches_the_formula_in_the_paper_room() {
        // Δ = π/2, D = 1, λ = 0.5: π − atan(1.5) − (π/2 − π/12).
        let b = beta(1, 1.0, std::f64::consts::FRAC_PI_2);
        let expect = std::f64::consts::PI
            - pegsim_math::atan(1.5)
            - (std::f64::consts::FRAC_PI_2 - std::f64::consts::PI / 12.0);
        assert!((b - expect).abs() < 1e-12);
    }

    #[test]
    fn each_zig_and_its_zag_turn_through_a_half_turn_in_total() {
        let delta = std::f64::consts::FRAC_PI_2;
        for k in 1..5u32 {
            let zig =
                cumulative_turn(2 * k - 1, 1.0, delta) - cumulative_turn(2 * k - 2, 1.0, delta);
            let zag = cumulative_turn(2 * k, 1.0, delta) - cumulative_turn(2 * k - 1, 1.0, delta);
            assert!(((zig.abs() + zag.abs()) - std::f64::consts::PI).abs() < 1e-12);
            assert!(zig.signum() != zag.signum());
        }
    }
}
