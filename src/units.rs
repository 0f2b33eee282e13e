//! Unit constants and angle helpers shared by every layer.
//!
//! SI inside the program; degrees and knots only where a person reads or
//! writes (parameter files, scenario files, logs).

use std::f64::consts::PI;

/// Standard gravity, m/s² (the value MAVLink's milli-g fields are scaled by).
pub const G_MPS2: f64 = 9.806_65;

/// One international knot in m/s.
pub const KTS_TO_MPS: f64 = 1852.0 / 3600.0;

/// Degrees to radians.
#[inline]
pub fn deg_to_rad(deg: f64) -> f64 {
    deg.to_radians()
}

/// Wraps an angle to (−π, π]. Non-finite input is returned unchanged so the
/// caller's own validation sees it.
pub fn wrap_pi(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    // Fast paths for the common case of an angle just past ±π (hot in the
    // planner's loop); the general case below.
    if angle_rad > -PI && angle_rad <= PI {
        return angle_rad;
    }
    if angle_rad > PI && angle_rad <= 3.0 * PI {
        return angle_rad - 2.0 * PI;
    }
    if angle_rad > -3.0 * PI && angle_rad <= -PI {
        return angle_rad + 2.0 * PI;
    }
    let mut a = angle_rad.rem_euclid(2.0 * PI); // [0, 2π)
    if a > PI {
        a -= 2.0 * PI;
    }
    a
}

/// Wraps an angle to [0, 2π), the range of a compass heading.
pub fn wrap_2pi(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let a = angle_rad.rem_euclid(2.0 * PI);
    // rem_euclid can return exactly 2π for tiny negative inputs.
    if a >= 2.0 * PI {
        0.0
    } else {
        a
    }
}

/// The direction a wind blows from, true, [0, 2π), given where the air
/// moves to (`vel_ne_mps`, north and east): the heading that lands into it.
pub fn wind_from_rad(vel_ne_mps: [f64; 2]) -> f64 {
    let [n, e] = vel_ne_mps;
    wrap_2pi((-e).atan2(-n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wind_blowing_east_comes_from_the_west() {
        assert!((wind_from_rad([0.0, 5.0]) - 1.5 * PI).abs() < 1e-12);
        assert!(
            wind_from_rad([-3.0, 0.0]).abs() < 1e-12,
            "blowing south: from the north"
        );
    }

    #[test]
    fn wrap_pi_maps_into_half_open_interval() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12, "−π maps to +π");
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_pi(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
        assert!(wrap_pi(f64::NAN).is_nan());
    }

    #[test]
    fn wrap_2pi_maps_headings() {
        assert!((wrap_2pi(-PI / 2.0) - 1.5 * PI).abs() < 1e-12);
        assert_eq!(wrap_2pi(-1e-18), 0.0);
        assert!((wrap_2pi(2.0 * PI + 0.25) - 0.25).abs() < 1e-12);
    }
}

/// The standard normal quantile Φ⁻¹(p) for p in (0, 1) (Abramowitz and
/// Stegun 26.2.23: error below 4.5·10⁻⁴, ample for sampling); p is kept
/// 10⁻⁹ inside the interval, so the result is always finite.
#[must_use]
pub fn normal_quantile(p: f64) -> f64 {
    let p = if p.is_finite() {
        p.clamp(1e-9, 1.0 - 1e-9)
    } else {
        0.5
    };
    let tail = |q: f64| {
        let t = (-2.0 * q.ln()).sqrt();
        t - (2.515_517 + 0.802_853 * t + 0.010_328 * t * t)
            / (1.0 + 1.432_788 * t + 0.189_269 * t * t + 0.001_308 * t * t * t)
    };
    if p < 0.5 {
        -tail(p)
    } else {
        tail(1.0 - p)
    }
}

#[cfg(test)]
mod normal_quantile_tests {
    use super::normal_quantile;

    #[test]
    fn normal_quantiles_match_the_table() {
        for (p, z) in [(0.5, 0.0), (0.8413, 1.0), (0.975, 1.96), (0.05, -1.645)] {
            assert!(
                (normal_quantile(p) - z).abs() < 2e-3,
                "{p}: {}",
                normal_quantile(p)
            );
        }
        assert!(normal_quantile(0.0).is_finite() && normal_quantile(f64::NAN).abs() < 2e-3);
    }
}
