//! Carrot chasing (Sujit, Saripalli & Sousa 2014), the paper's Algorithm 2
//! written as intended: θ is an angle, not a norm, and the along-track
//! distance subtracts the cross-track part.
//!
//! Points are (north, east); atan2(v) means atan2(v_east, v_north): measured
//! from north, clockwise, like a heading.

use nalgebra::Vector2;

use crate::units::wrap_pi;

/// Below this, two points are "the same" for guidance purposes, m.
pub const DEGENERATE_M: f64 = 1e-3;

/// Angle of `v` from north, clockwise, (−π, π].
pub fn bearing(v: Vector2<f64>) -> f64 {
    v.y.atan2(v.x)
}

/// Unit vector at bearing `angle_rad`.
pub fn unit(angle_rad: f64) -> Vector2<f64> {
    Vector2::new(angle_rad.cos(), angle_rad.sin())
}

/// Result of a carrot law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carrot {
    /// Desired course over ground, (−π, π].
    pub course_sp_rad: f64,
    pub carrot_ne_m: Vector2<f64>,
    /// Along-track distance of p's projection from the segment start (line law).
    pub along_m: f64,
    /// Signed cross-track distance, right of the track positive (line law).
    pub cross_m: f64,
    /// Inputs were degenerate; the law fell back to something safe.
    pub degenerate: bool,
}

/// How far short of `w_next` the projection of `p` on the segment from
/// `w_i` lies, m (negative once past it); `None` for a segment shorter
/// than a metre, which has no direction to be flown along.
pub fn short_of_end_m(p: Vector2<f64>, w_i: Vector2<f64>, w_next: Vector2<f64>) -> Option<f64> {
    let seg = w_next - w_i;
    let len = seg.norm();
    (len >= 1.0).then(|| len - (p - w_i).dot(&seg) / len)
}

/// Straight segment from `w_i` to `w_next`, aircraft at `p`, look-ahead `delta_m`:
/// ```text
/// R_u = |p − W_i|, θ = atan2(W_{i+1} − W_i), θ_u = atan2(p − W_i), β = θ − θ_u
/// R = √(R_u² − (R_u sin β)²) · sign(cos β)     (along-track distance)
/// s = W_i + (R + δ)(cos θ, sin θ),  χ_d = atan2(s − p)
/// ```
/// The sign on R (lost in the paper's square root) keeps the carrot ahead of
/// an aircraft that is still behind the segment start.
pub fn line(p: Vector2<f64>, w_i: Vector2<f64>, w_next: Vector2<f64>, delta_m: f64) -> Carrot {
    let seg = w_next - w_i;
    let delta_m = delta_m.max(DEGENERATE_M);
    if seg.norm() < DEGENERATE_M {
        // No direction: head straight for the point.
        let to = w_next - p;
        return Carrot {
            course_sp_rad: if to.norm() < DEGENERATE_M {
                0.0
            } else {
                bearing(to)
            },
            carrot_ne_m: w_next,
            along_m: 0.0,
            cross_m: 0.0,
            degenerate: true,
        };
    }
    // R_u cos β and −R_u sin β are the projections of p − W_i on the segment
    // direction and on its right-hand normal: the same quantities as the
    // angle form above, without two atan2 calls per step.
    let u = seg / seg.norm();
    let rel = p - w_i;
    let along_m = rel.dot(&u);
    let cross_m = rel.x * -u.y + rel.y * u.x;
    let carrot = w_i + (along_m + delta_m) * u;
    let to = carrot - p;
    Carrot {
        // θ only when the carrot is on the aircraft: one atan2 per step, not two.
        course_sp_rad: if to.norm() < DEGENERATE_M {
            bearing(seg)
        } else {
            wrap_pi(bearing(to))
        },
        carrot_ne_m: carrot,
        along_m,
        cross_m,
        degenerate: false,
    }
}

/// Circle of centre `o` and radius `r_m`, lead angle `lambda_rad` (positive:
/// clockwise seen from above, i.e. right turns):
/// θ_l = atan2(p − O), s = O + r (cos(θ_l + λ), sin(θ_l + λ)), χ_d = atan2(s − p).
pub fn circle(p: Vector2<f64>, o: Vector2<f64>, r_m: f64, lambda_rad: f64) -> Carrot {
    circle_with_lead(p, o, r_m, Lead::new(lambda_rad))
}

/// A lead angle with its sine and cosine, computed once: guidance flies
/// the same lead every step of a loiter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lead {
    pub rad: f64,
    sin: f64,
    cos: f64,
}

impl Lead {
    pub fn new(rad: f64) -> Self {
        let (sin, cos) = rad.sin_cos();
        Self { rad, sin, cos }
    }

    /// The same lead the other way round (a left-hand circle).
    pub fn mirrored(self) -> Self {
        Self {
            rad: -self.rad,
            sin: -self.sin,
            cos: self.cos,
        }
    }
}

/// [`circle`] with the lead's sine and cosine given.
pub fn circle_with_lead(p: Vector2<f64>, o: Vector2<f64>, r_m: f64, lead: Lead) -> Carrot {
    let lambda_rad = lead.rad;
    let rel = p - o;
    let d = rel.norm();
    let degenerate = d < DEGENERATE_M || r_m < DEGENERATE_M;
    // At the centre every direction is as good: pick north, flag it.
    let radial = if d < DEGENERATE_M {
        Vector2::new(1.0, 0.0)
    } else {
        rel / d
    };
    let r = r_m.max(DEGENERATE_M);
    // unit(θ_l + λ) as the radial unit vector turned by λ: the same point
    // without an atan2 and a sincos per step.
    let (sin_l, cos_l) = (lead.sin, lead.cos);
    let turned = Vector2::new(
        radial.x * cos_l - radial.y * sin_l,
        radial.x * sin_l + radial.y * cos_l,
    );
    let carrot = o + r * turned;
    let to = carrot - p;
    Carrot {
        course_sp_rad: if to.norm() < DEGENERATE_M {
            wrap_pi(bearing(radial) + lambda_rad.signum() * std::f64::consts::FRAC_PI_2)
        } else {
            bearing(to)
        },
        carrot_ne_m: carrot,
        along_m: 0.0,
        cross_m: d - r,
        degenerate,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn v(n: f64, e: f64) -> Vector2<f64> {
        Vector2::new(n, e)
    }

    #[test]
    fn a_lead_given_once_is_the_lead_computed_each_time() {
        for lambda in [0.3, -0.3, FRAC_PI_2, -1.2] {
            for p in [
                v(500.0, 0.0),
                v(-300.0, 420.0),
                v(0.0, 0.0),
                v(9000.0, -50.0),
            ] {
                let each = circle(p, v(10.0, -20.0), 500.0, lambda);
                let once = circle_with_lead(p, v(10.0, -20.0), 500.0, Lead::new(lambda));
                assert_eq!(each, once);
                let mirrored =
                    circle_with_lead(p, v(10.0, -20.0), 500.0, Lead::new(-lambda).mirrored());
                assert!((mirrored.course_sp_rad - each.course_sp_rad).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn on_the_line_the_carrot_is_straight_ahead() {
        // Given a segment due east and the aircraft on it, then χ_d is east.
        let c = line(v(0.0, 100.0), v(0.0, 0.0), v(0.0, 1000.0), 50.0);
        assert!((c.course_sp_rad - FRAC_PI_2).abs() < 1e-12);
        assert!((c.along_m - 100.0).abs() < 1e-9 && c.cross_m.abs() < 1e-9);
    }

    #[test]
    fn off_the_line_the_course_cuts_back_at_atan_of_cross_over_delta() {
        // Given a segment due north and the aircraft 100 m east of it (right),
        // with δ = 100 m, then χ_d points 45° left of the track.
        let c = line(v(500.0, 100.0), v(0.0, 0.0), v(1000.0, 0.0), 100.0);
        assert!((c.cross_m - 100.0).abs() < 1e-9, "right is positive");
        assert!((c.along_m - 500.0).abs() < 1e-9);
        assert!(
            (c.course_sp_rad + FRAC_PI_4).abs() < 1e-12,
            "{}",
            c.course_sp_rad
        );
        // And 100 m west: 45° right.
        let c = line(v(500.0, -100.0), v(0.0, 0.0), v(1000.0, 0.0), 100.0);
        assert!((c.course_sp_rad - FRAC_PI_4).abs() < 1e-12);
    }

    #[test]
    fn behind_the_start_the_carrot_is_still_ahead() {
        // Given the aircraft 300 m before the start of a northbound segment, then
        // the carrot is at −300 + δ along the track, not +300 + δ.
        let c = line(v(-300.0, 0.0), v(0.0, 0.0), v(1000.0, 0.0), 100.0);
        assert!((c.along_m + 300.0).abs() < 1e-9);
        assert!((c.carrot_ne_m.x + 200.0).abs() < 1e-9);
        assert!(c.course_sp_rad.abs() < 1e-12);
    }

    #[test]
    fn a_zero_length_segment_is_flagged_and_heads_for_the_point() {
        let c = line(v(0.0, 0.0), v(100.0, 100.0), v(100.0, 100.0), 50.0);
        assert!(c.degenerate);
        assert!((c.course_sp_rad - FRAC_PI_4).abs() < 1e-12);
        assert!(c.course_sp_rad.is_finite());
    }

    #[test]
    fn circle_carrot_leads_by_lambda_in_the_turn_direction() {
        // Given the aircraft on a 500 m circle due north of its centre, with a
        // clockwise lead of 90°, the carrot is due east of the centre, and the
        // course to it is south-east (135°).
        let c = circle(v(500.0, 0.0), v(0.0, 0.0), 500.0, FRAC_PI_2);
        assert!((c.carrot_ne_m - v(0.0, 500.0)).norm() < 1e-9);
        assert!((c.course_sp_rad - 3.0 * FRAC_PI_4).abs() < 1e-12);
        // Counter-clockwise: the carrot is due west, course south-west.
        let c = circle(v(500.0, 0.0), v(0.0, 0.0), 500.0, -FRAC_PI_2);
        assert!((c.course_sp_rad + 3.0 * FRAC_PI_4).abs() < 1e-12);
        // Far outside, the course points roughly at the circle.
        let c = circle(v(5000.0, 0.0), v(0.0, 0.0), 500.0, 0.3);
        assert!((c.course_sp_rad.abs() - PI).abs() < 0.2);
    }

    #[test]
    fn at_the_centre_the_circle_law_is_flagged_not_nan() {
        let c = circle(v(0.0, 0.0), v(0.0, 0.0), 500.0, 0.5);
        assert!(c.degenerate && c.course_sp_rad.is_finite());
    }
}
