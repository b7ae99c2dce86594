//! Pursuit and capture geometry (Algorithms 4.2–4.4, with the rules of STRATEGY.md 4.4).
//!
//! Pure functions of positions and the evader estimate; [`crate::decide`] picks which one a
//! pursuer plays from its role and stage.

use pegsim_geometry::walls::{outside, WallLine};
use pegsim_geometry::{angle_of, unit, Vec2};

use crate::estimate::EvaderEstimate;

/// Step between candidate intercept points Ff past the face point F, metres.
pub const INTERCEPT_STEP: f64 = 0.05;
/// Candidates tried past F before giving up for this control step.
pub const INTERCEPT_CANDIDATES: usize = 400;
/// Tolerance for "at the vertex", as a fraction of D.
pub const VERTEX_TOLERANCE: f64 = 0.15;
/// Gain pulling a tracking pursuer onto its moving target, 1/s.
pub const TRACK_GAIN: f64 = 2.0;

/// Clamp a velocity to the top speed.
pub fn limit(v: Vec2, speed: f64) -> Vec2 {
    let n = v.norm();
    if n > speed {
        v * (speed / n)
    } else {
        v
    }
}

/// Full speed towards `target` (zero when there).
pub fn towards(from: Vec2, target: Vec2, speed: f64) -> Vec2 {
    let d = target - from;
    if d.norm() < 1e-9 {
        Vec2::zeros()
    } else {
        d.normalize() * speed
    }
}

/// Eq. 4: move parallel to the evader, keeping the offset. **[choice]** When the offset has
/// grown past 0.8D (the evader about to leave sensing range), close in as well.
pub fn follow(me: Vec2, evader: &EvaderEstimate, d: f64, speed: f64) -> Vec2 {
    let offset = evader.position - me;
    let closing = if offset.norm() > 0.8 * d {
        offset.normalize() * 0.5 * speed
    } else {
        Vec2::zeros()
    };
    limit(evader.velocity + closing, speed)
}

/// Track a moving point: the evader's velocity as feed-forward plus a pull onto the point.
pub fn track(me: Vec2, target: Vec2, evader: &EvaderEstimate, speed: f64) -> Vec2 {
    limit(evader.velocity + (target - me) * TRACK_GAIN, speed)
}

/// The guard's point S (Algorithm 4.2): on the segment E→C, the point furthest from C that the
/// guard reaches before the evader (equal speeds: on the guard's side of the perpendicular
/// bisector of guard and evader). `None` when no point of the segment qualifies.
pub fn guard_point(guard: Vec2, evader: Vec2, c: Vec2) -> Option<Vec2> {
    // S(t) = C + t·w, w = E − C; d(G,S)² − d(E,S)² = (|a|² − |w|²) + 2t(|w|² − a·w), a = G − C.
    let w = evader - c;
    let a = guard - c;
    let ww = w.norm_squared();
    if a.norm_squared() >= ww {
        return None;
    }
    let slope = ww - a.dot(&w);
    let t = if slope <= 0.0 {
        1.0
    } else {
        (ww - a.norm_squared()) / (2.0 * slope)
    };
    // Strictly inside the qualifying part.
    Some(c + w * (t.min(1.0) * (1.0 - 1e-6)))
}

/// Algorithm 4.3: the first point Ff = F + f·step·(cos θe, sin θe) past the face point
/// F = E + D·(cos θe, sin θe) with d(F,Ff) > d(P,Ff), inside the room as far as known.
pub fn intercept_point(
    me: Vec2,
    evader: &EvaderEstimate,
    d: f64,
    walls: &[WallLine],
    margin: f64,
) -> Option<Vec2> {
    let dir = heading_direction(evader);
    let face = evader.position + dir * d;
    (1..=INTERCEPT_CANDIDATES)
        .map(|f| face + dir * (f as f64 * INTERCEPT_STEP))
        .take_while(|p| !outside(walls, *p, margin))
        .find(|p| (p - face).norm() > (p - me).norm())
}

/// The evader's direction of travel: its velocity if it moves, else its heading.
pub fn heading_direction(evader: &EvaderEstimate) -> Vec2 {
    if evader.velocity.norm() > 1e-6 {
        evader.velocity.normalize()
    } else {
        unit(evader.heading)
    }
}

/// The two free vertices of the equilateral triangle round the evader whose first vertex is
/// in the follower's direction: index 0 at φ + 2π/3, index 1 at φ + 4π/3.
pub fn triangle_vertices(evader: Vec2, follower: Vec2, d: f64) -> [Vec2; 2] {
    let phi = angle_of(follower - evader);
    [
        evader + unit(phi + 2.0 * std::f64::consts::FRAC_PI_3) * d,
        evader + unit(phi + 4.0 * std::f64::consts::FRAC_PI_3) * d,
    ]
}

/// Whether the triangle is closed (rule 2: a vertex outside the room by more than r counts as
/// held by the wall). `follower` holds the vertex in its own direction when it is at distance
/// D (within tolerance); each free vertex is held by a pursuer within tolerance or by a wall.
pub fn enclosure_complete(
    evader: Vec2,
    follower: Vec2,
    others: &[Vec2],
    d: f64,
    walls: &[WallLine],
    radius: f64,
) -> bool {
    let tol = VERTEX_TOLERANCE * d;
    if ((follower - evader).norm() - d).abs() > tol {
        return false;
    }
    triangle_vertices(evader, follower, d)
        .iter()
        .all(|v| outside(walls, *v, radius) || others.iter().any(|p| (p - v).norm() <= tol))
}

/// Algorithm 4.4 **[reading]**: where the evader's heading ray leaves its Voronoi cell, and the
/// index (into `pursuers`) of the pursuer across that face.
pub fn voronoi_exit(evader: Vec2, dir: Vec2, pursuers: &[Vec2]) -> Option<(Vec2, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, p) in pursuers.iter().enumerate() {
        let q = p - evader;
        let along = dir.dot(&q);
        if along <= 1e-12 {
            continue;
        }
        let t = q.norm_squared() / (2.0 * along);
        if best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, i));
        }
    }
    best.map(|(t, i)| (evader + dir * t, i))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_geometry::walls::WallLine;

    fn est(x: f64, y: f64, vx: f64, vy: f64) -> EvaderEstimate {
        EvaderEstimate {
            position: Vec2::new(x, y),
            heading: pegsim_math::atan2(vy, vx),
            velocity: Vec2::new(vx, vy),
            age: 0,
        }
    }

    #[test]
    fn guard_point_is_equidistant_limit() {
        let c = Vec2::new(0.0, 0.0);
        let e = Vec2::new(4.0, 0.0);
        let g = Vec2::new(1.0, 1.0);
        let s = guard_point(g, e, c).expect("guard is nearer C");
        assert!((s - g).norm() < (s - e).norm());
        // Just past S the evader would be first.
        let beyond = s + (e - c).normalize() * 0.01;
        assert!((beyond - g).norm() > (beyond - e).norm());
    }

    #[test]
    fn guard_further_from_c_than_the_evader_has_no_point() {
        assert!(guard_point(Vec2::new(5.0, 0.0), Vec2::new(1.0, 0.0), Vec2::zeros()).is_none());
    }

    #[test]
    fn intercept_point_is_reached_first_and_lies_ahead() {
        let e = est(0.0, 0.0, 0.5, 0.0);
        let me = Vec2::new(2.0, 1.0);
        let p = intercept_point(me, &e, 1.0, &[], 0.1).expect("a point");
        assert!(p.x > 1.0 && p.y == 0.0);
        assert!((p - Vec2::new(1.0, 0.0)).norm() > (p - me).norm());
    }

    #[test]
    fn intercept_stops_at_known_walls() {
        let e = est(0.0, 0.0, 0.5, 0.0);
        let wall = WallLine {
            normal: [-1.0, 0.0],
            offset: -1.5,
        }; // x ≤ 1.5
        assert!(intercept_point(Vec2::new(5.0, 5.0), &e, 1.0, &[wall], 0.0).is_none());
    }

    #[test]
    fn enclosure_with_a_wall_vertex() {
        let e = Vec2::new(1.0, 0.3);
        let follower = Vec2::new(1.0, 1.3); // φ = 90°
        let v = triangle_vertices(e, follower, 1.0);
        // Vertices at 210° and 330°: y = 0.3 − 0.5 = −0.2, outside a floor at y = 0 by more than r.
        let floor = WallLine {
            normal: [0.0, 1.0],
            offset: 0.0,
        };
        assert!(v.iter().all(|p| p.y < -0.1));
        assert!(enclosure_complete(e, follower, &[], 1.0, &[floor], 0.1));
        assert!(!enclosure_complete(e, follower, &[], 1.0, &[], 0.1));
        assert!(enclosure_complete(e, follower, &v, 1.0, &[], 0.1));
    }

    #[test]
    fn voronoi_exit_is_equidistant() {
        let e = Vec2::zeros();
        let ps = [Vec2::new(2.0, 0.0), Vec2::new(-1.0, 1.0)];
        let (r, i) = voronoi_exit(e, Vec2::new(1.0, 0.0), &ps).expect("exit");
        assert_eq!(i, 0);
        assert!(((r - e).norm() - (r - ps[0]).norm()).abs() < 1e-12);
    }
}
