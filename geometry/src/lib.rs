//! pegsim-geometry: the plane geometry every pegsim process needs, and the wheel controller.
//!
//! The world uses the polygon queries (ray casts for the range beams, wall clearance); agents use
//! the vector helpers, the wall lines they infer from their own beams, and [`controller`], which
//! turns a wanted velocity into wheel speeds (STRATEGY.md section 5). Nothing here knows the
//! room a priori: a [`Polygon`] is whatever the caller hands in.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod controller;
pub mod polygon;
pub mod scenario;
pub mod walls;

/// A vector or point in the room frame, metres.
pub type Vec2 = nalgebra::Vector2<f64>;

pub use polygon::Polygon;
pub use scenario::LoadScenario;

/// Build a [`Vec2`] from a wire array.
pub fn v2(p: [f64; 2]) -> Vec2 {
    Vec2::new(p[0], p[1])
}

/// A [`Vec2`] as a wire array.
pub fn arr(v: Vec2) -> [f64; 2] {
    [v.x, v.y]
}

/// Wrap an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = pegsim_math::rem(a, std::f64::consts::TAU);
    if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    } else if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    }
    a
}

/// Unit vector at angle `a`.
pub fn unit(a: f64) -> Vec2 {
    let (s, c) = pegsim_math::sin_cos(a);
    Vec2::new(c, s)
}

/// Angle of a vector (atan2).
pub fn angle_of(v: Vec2) -> f64 {
    pegsim_math::atan2(v.y, v.x)
}

/// 2-D cross product (z of the 3-D one).
pub fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Closest point to `p` on the segment a–b.
pub fn closest_on_segment(p: Vec2, a: Vec2, b: Vec2) -> Vec2 {
    let e = b - a;
    let len2 = e.norm_squared();
    if len2 == 0.0 {
        return a;
    }
    let t = ((p - a).dot(&e) / len2).clamp(0.0, 1.0);
    a + e * t
}

/// The part of segment a–b within distance `r` of `c`, if any.
pub fn clip_segment_to_disc(a: Vec2, b: Vec2, c: Vec2, r: f64) -> Option<(Vec2, Vec2)> {
    let d = b - a;
    let f = a - c;
    let qa = d.norm_squared();
    if qa == 0.0 {
        return ((a - c).norm() <= r).then_some((a, a));
    }
    let qb = 2.0 * f.dot(&d);
    let qc = f.norm_squared() - r * r;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t0 = ((-qb - s) / (2.0 * qa)).max(0.0);
    let t1 = ((-qb + s) / (2.0 * qa)).min(1.0);
    (t0 <= t1).then(|| (a + d * t0, a + d * t1))
}

/// Unit vectors of the range-beam ring of a robot at `heading`: beam i at heading + 2πi/N.
/// One sin/cos for the heading, a rotation per beam (the hot path of sensing).
pub fn beam_directions(heading: f64) -> [Vec2; pegsim_interfaces::N_BEAMS] {
    static RING: std::sync::OnceLock<[Vec2; pegsim_interfaces::N_BEAMS]> =
        std::sync::OnceLock::new();
    let ring = RING.get_or_init(|| {
        std::array::from_fn(|i| {
            unit(std::f64::consts::TAU * i as f64 / pegsim_interfaces::N_BEAMS as f64)
        })
    });
    let (s, c) = pegsim_math::sin_cos(heading);
    ring.map(|u| Vec2::new(c * u.x - s * u.y, s * u.x + c * u.y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_stays_in_range() {
        for k in -20..20 {
            let a = wrap_angle(k as f64 * 0.7);
            assert!(a > -std::f64::consts::PI && a <= std::f64::consts::PI);
        }
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn clip_segment_to_disc_keeps_only_the_inner_part() {
        let (p, q) = clip_segment_to_disc(v2([-2.0, 0.0]), v2([2.0, 0.0]), v2([0.0, 0.0]), 1.0)
            .expect("hits");
        assert!((p - v2([-1.0, 0.0])).norm() < 1e-12 && (q - v2([1.0, 0.0])).norm() < 1e-12);
        assert!(
            clip_segment_to_disc(v2([-2.0, 2.0]), v2([2.0, 2.0]), v2([0.0, 0.0]), 1.0).is_none()
        );
    }
}
