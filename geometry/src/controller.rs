//! From a wanted velocity to wheel speeds (STRATEGY.md section 5).

use pegsim_interfaces::RobotParams;

use crate::{angle_of, wrap_angle, Vec2};

/// Proportional gain on the heading error, 1/s.
pub const HEADING_GAIN: f64 = 6.0;

/// Wheel speeds [left, right] that steer a robot at `heading` toward the wanted velocity.
///
/// e = wrap(angle(v_wanted) − θ); ω = clamp(k·e, ±2Vmax/L); v = |v_wanted|·max(cos e, 0);
/// vR = v + ωL/2, vL = v − ωL/2, both scaled down together so that neither exceeds Vmax.
pub fn wheel_speeds(wanted: Vec2, heading: f64, params: &RobotParams) -> [f64; 2] {
    let speed = wanted.norm().min(params.max_speed);
    if !speed.is_finite() || speed < 1e-9 {
        return [0.0, 0.0];
    }
    let error = wrap_angle(angle_of(wanted) - heading);
    let omega_max = 2.0 * params.max_speed / params.axle;
    let omega = (HEADING_GAIN * error).clamp(-omega_max, omega_max);
    let v = speed * pegsim_math::cos(error).max(0.0);
    let right = v + omega * params.axle / 2.0;
    let left = v - omega * params.axle / 2.0;
    let peak = left.abs().max(right.abs());
    if peak > params.max_speed {
        let s = params.max_speed / peak;
        [left * s, right * s]
    } else {
        [left, right]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unit;
    use proptest::prelude::*;

    fn params() -> RobotParams {
        RobotParams {
            radius: 0.1,
            axle: 0.2,
            max_speed: 0.5,
            sensing_range: 1.0,
            dt: 0.01,
            capture_epsilon: 0.01,
        }
    }

    #[test]
    fn straight_ahead_is_full_speed_on_both_wheels() {
        let [l, r] = wheel_speeds(Vec2::new(1.0, 0.0), 0.0, &params());
        assert!((l - 0.5).abs() < 1e-12 && (r - 0.5).abs() < 1e-12);
    }

    #[test]
    fn behind_turns_in_place() {
        let [l, r] = wheel_speeds(Vec2::new(-1.0, 0.01), 0.0, &params());
        assert!((l + r).abs() < 1e-9, "no forward motion while facing away");
        assert!(r > 0.0, "turns left toward +y");
    }

    proptest! {
        #[test]
        fn wheel_limits_never_exceeded(x in -10.0f64..10.0, y in -10.0f64..10.0, h in -4.0f64..4.0) {
            let p = params();
            let [l, r] = wheel_speeds(Vec2::new(x, y), h, &p);
            prop_assert!(l.abs() <= p.max_speed + 1e-12 && r.abs() <= p.max_speed + 1e-12);
            let _ = unit(h);
        }
    }
}
