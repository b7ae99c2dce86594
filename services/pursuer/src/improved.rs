//! The improved pursuers (`[pursuers] strategy = "improved"`): the paper's sweep, detection,
//! roles and team agreement, but another pursuit once the evader is detected (the measurements
//! behind each change are in docs/strategy-notes.md, "Improved pursuers").
//!
//! - **Guard**: as the paper's (holds the point S between the evader and the nearer inner gate
//!   end), but it never leaves the gate to close the triangle.
//! - **Driver** (the non-guard nearest the evader): drives at the evader with a sideways pull
//!   towards the wall nearest the evader (walls near the gate excepted), so that the evader,
//!   fleeing, is pressed against that wall, where it is slow and caught. The pull fades as the
//!   evader nears the edge of sensing range, so that it is not lost.
//! - **Cutter** (the third): heads for the midpoint of the edge its Voronoi cell shares with the
//!   evader's (Zhou et al. 2016), the cell clipped to the walls the team knows.
//! - No triangle, no Algorithm 4.4: the capture phase, if the team enters it, plays the same.
//! - **Lost** evader (no sighting for [`LOST_TICKS`]): to the last-seen point, then the sweep.

use pegsim_geometry::{closest_on_segment, v2, Vec2};
use pegsim_interfaces::{Role, N_PURSUERS};

use crate::estimate::EvaderEstimate;
use crate::pursuit::{guard_point, limit, towards, TRACK_GAIN};
use crate::voronoi::{region_from_walls, voronoi_target};
use crate::{Ctx, PursuerMemory};

/// Half-width of the square round the evader that stands in for the parts of the room the team
/// has not seen, when the evader's Voronoi cell is clipped (in D).
pub const REGION_HALF: f64 = 3.0;
/// Beyond this distance (in D) the driver's pull towards the wall has faded out entirely...
pub const HERD_FAR: f64 = 0.95;
/// ... over this span (in D) below it.
pub const HERD_FADE: f64 = 0.15;
/// No sighting for this many ticks: the evader is lost.
pub const LOST_TICKS: u64 = 100;

/// The wanted velocity once the evader has been detected.
pub(crate) fn velocity(ctx: &Ctx, mem: &mut PursuerMemory, role: Role, e: &EvaderEstimate) -> Vec2 {
    let d = ctx.d();
    let speed = ctx.speed();
    if e.age > LOST_TICKS {
        let last_seen = mem.track.last.map(|s| (v2(s.position), s.tick));
        return match crate::baselines::greedy_velocity(ctx.obs, last_seen, &mut mem.greedy_reached)
        {
            Some(v) => v,
            None => crate::sweep_velocity(ctx, mem),
        };
    }
    if role == Role::Guard {
        let (a, b) = ctx.frame.inner_ends(ctx.obs.params.radius);
        let c = if (a - e.position).norm() <= (b - e.position).norm() {
            a
        } else {
            b
        };
        let s = guard_point(ctx.here, e.position, c).unwrap_or(c);
        return limit((s - ctx.here) * TRACK_GAIN, speed);
    }
    let positions = ctx.positions();
    let guard = mem.view.holder(Role::Guard);
    let driver = (1..=N_PURSUERS as u8)
        .filter(|&id| Some(id) != guard)
        .filter_map(|id| positions[id as usize - 1].map(|p| (id, (p - e.position).norm())))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        .map(|(id, _)| id);
    let to_evader = e.position - ctx.here;
    if driver == Some(ctx.me) && to_evader.norm() > 1e-9 {
        if let Some(wallward) = herd_direction(ctx, mem, e) {
            let dist = to_evader.norm();
            let pull = ((HERD_FAR * d - dist) / (HERD_FADE * d)).clamp(0.0, 1.0);
            return (to_evader / dist + wallward * pull).normalize() * speed;
        }
        return towards(ctx.here, e.position, speed);
    }
    let mut points = Vec::with_capacity(N_PURSUERS);
    let mut mine = 0;
    for (i, p) in positions.iter().enumerate() {
        if let Some(p) = p {
            if i + 1 == ctx.me as usize {
                mine = points.len();
            }
            points.push(*p);
        }
    }
    let region = region_from_walls(e.position, REGION_HALF * d, &mem.walls);
    if region.len() < 3 {
        return towards(ctx.here, e.position, speed);
    }
    towards(
        ctx.here,
        voronoi_target(e.position, &points, mine, &region),
        speed,
    )
}

/// The unit direction from the evader to the nearest known wall whose nearest point is not
/// within D of the gate (the evader must not be pressed towards the way out).
fn herd_direction(ctx: &Ctx, mem: &PursuerMemory, e: &EvaderEstimate) -> Option<Vec2> {
    let d = ctx.d();
    let (o1, o2) = (ctx.frame.o1, ctx.frame.o2);
    mem.walls
        .iter()
        .filter_map(|w| {
            let n = v2(w.normal);
            let dist = w.distance(e.position);
            let foot = e.position - n * dist;
            let near_gate = (closest_on_segment(foot, o1, o2) - foot).norm() < d;
            (!near_gate && dist > 0.0).then_some((dist, -n))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, towards_wall)| towards_wall)
}
