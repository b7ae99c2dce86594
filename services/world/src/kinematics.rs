//! Exact differential-drive kinematics: integrate a pose over one step along the arc that
//! constant wheel speeds describe.

use pegsim_geometry::wrap_angle;
use pegsim_interfaces::Pose;

/// Pose after driving `dt` seconds with wheel rim speeds `left`, `right` on an axle `axle`.
///
/// v = (vR + vL)/2, ω = (vR − vL)/L. For ω ≠ 0 the robot turns about its instantaneous centre of
/// curvature at radius v/ω; for ω = 0 it moves straight.
pub fn integrate(pose: Pose, left: f64, right: f64, axle: f64, dt: f64) -> Pose {
    arc_point(pose, left, right, axle, dt, 1.0)
}

/// Pose at fraction `s` ∈ [0, 1] of the step's arc.
///
/// The displacement is the chord of the arc, written in the form that stays exact for tiny
/// turn rates: length v·t·sinc(ωt/2), direction θ + ωt/2. (The textbook form
/// `v/ω·(sin(θ+ωt) − sin θ)` cancels catastrophically as ω → 0.)
pub fn arc_point(pose: Pose, left: f64, right: f64, axle: f64, dt: f64, s: f64) -> Pose {
    let v = (right + left) / 2.0;
    let omega = (right - left) / axle;
    let t = dt * s;
    let half = omega * t / 2.0;
    let sinc = if half.abs() < 1e-4 {
        1.0 - half * half / 6.0
    } else {
        pegsim_math::sin(half) / half
    };
    let chord = v * t * sinc;
    let (sin_dir, cos_dir) = pegsim_math::sin_cos(pose.heading + half);
    Pose {
        x: pose.x + chord * cos_dir,
        y: pose.y + chord * sin_dir,
        heading: wrap_angle(pose.heading + omega * t),
    }
}

/// Length of the path driven in `dt` (|v|·dt): the arc length.
pub fn path_length(left: f64, right: f64, dt: f64) -> f64 {
    ((right + left) / 2.0).abs() * dt
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Against the closed form: rotate the start point about the instantaneous centre of
        /// curvature by ω·dt.
        #[test]
        fn matches_rotation_about_the_centre_of_curvature(
            x in -5.0f64..5.0, y in -5.0f64..5.0, h in -3.1f64..3.1,
            l in -0.5f64..0.5, r in -0.5f64..0.5, dt in 0.001f64..0.5,
        ) {
            prop_assume!((r - l).abs() > 1e-6);
            let axle = 0.2;
            let start = Pose { x, y, heading: h };
            let end = integrate(start, l, r, axle, dt);
            let v = (r + l) / 2.0;
            let w = (r - l) / axle;
            let radius = v / w;
            let (sh, ch) = pegsim_math::sin_cos(h);
            let (cx, cy) = (x - radius * sh, y + radius * ch);
            let a = w * dt;
            let (dx, dy) = (x - cx, y - cy);
            let (sa, ca) = pegsim_math::sin_cos(a);
            let ex = cx + dx * ca - dy * sa;
            let ey = cy + dx * sa + dy * ca;
            prop_assert!((end.x - ex).abs() < 1e-9 && (end.y - ey).abs() < 1e-9);
            prop_assert!((wrap_angle(end.heading - (h + a))).abs() < 1e-9);
        }

        /// Many small steps converge to the one exact step (the arc is the limit).
        #[test]
        fn fine_euler_steps_converge_to_the_arc(l in -0.5f64..0.5, r in -0.5f64..0.5) {
            let axle = 0.2;
            let start = Pose { x: 1.0, y: 2.0, heading: 0.3 };
            let exact = integrate(start, l, r, axle, 1.0);
            let mut p = start;
            let n = 20_000;
            let dt = 1.0 / n as f64;
            for _ in 0..n {
                let v = (r + l) / 2.0;
                let w = (r - l) / axle;
                let (s, c) = pegsim_math::sin_cos(p.heading);
                p = Pose { x: p.x + v * dt * c, y: p.y + v * dt * s, heading: p.heading + w * dt };
            }
            prop_assert!((p.x - exact.x).abs() < 1e-3 && (p.y - exact.y).abs() < 1e-3);
        }
    }

    #[test]
    fn straight_line_when_wheels_match() {
        let end = integrate(
            Pose {
                x: 0.0,
                y: 0.0,
                heading: 0.0,
            },
            0.5,
            0.5,
            0.2,
            2.0,
        );
        assert!((end.x - 1.0).abs() < 1e-12 && end.y.abs() < 1e-12 && end.heading == 0.0);
    }

    #[test]
    fn spin_in_place_keeps_position() {
        let end = integrate(
            Pose {
                x: 1.0,
                y: 1.0,
                heading: 0.0,
            },
            -0.5,
            0.5,
            0.2,
            0.1,
        );
        assert!((end.x - 1.0).abs() < 1e-12 && (end.y - 1.0).abs() < 1e-12);
        assert!((end.heading - 0.5).abs() < 1e-12);
    }
}
