//! Path following: the saturated PI of the paper's eq. 6,
//! r_d = (1 − α) W⁻¹ sat( W F_z (z_md − z_d) / (1 − α) ),  W = diag(1/r_max),
//! one channel per tracked variable: course → roll target, airspeed → pitch
//! target. The PI part can never exceed (1 − α)·r_max; the remaining α·r_max
//! is left to the feed-forward, and the sum is clamped to the envelope, so no
//! output ever leaves it. The integrator stops while its output is saturated
//! in the direction of the error (no wind-up).

use serde::Serialize;

use crate::guidance::{GuidanceOutput, Phase};
use crate::units::wrap_pi;

/// Largest bank in the flare as the wheels meet the runway, rad: enough to
/// hold the centreline, small enough that a wing tip stays clear and the
/// touchdown limit is met (the c172p's 10°, with room for the roll
/// response). At 5°, 0.9 m/s² of side
/// force, a gust in the paper's weather 4 (12 % turbulence, built-in
/// model) drifted the flare 2.9 m/s across and it touched down 7.6 m off
/// the centreline, beyond a quarter of the runway's width.
pub const FLARE_BANK_MAX_RAD: f64 = 7.0 * std::f64::consts::PI / 180.0;
/// ... at contact; higher in the flare, this much more per metre of the
/// wheels' height, rad/m, up to the profile's bank limit. The height is the
/// one the wheels will have when the bank is flown, a roll time constant
/// on at the present sink: where the c172p's flare begins (8 m, sinking
/// about 3 m/s, 1 s of roll lag) that is 5 m, and 2.5°/m gives 19.5°. A
/// wing tip 5.5 m out drops 1.8 m at 19°. Why: held to 7° all through the
/// flare, a 7 m/s crosswind gust at 8 m (built-in campaign seed 143,
/// case 16, turbulence 22 %) drifted it from 6 to 26 m beside the
/// centreline, off a 30 m runway (7° turns the track 2°/s); narrowed on the
/// present height instead of the one it is flown at, 1.5°/m touched down
/// at 10° (followed with the 1 s lag at 2.5 m/s) with the limit at 7°.
pub const FLARE_BANK_PER_M_RAD: f64 = 2.5 * std::f64::consts::PI / 180.0;

/// The largest bank in the flare with the wheels `height_m` above the
/// runway when it is flown, rad ([`FLARE_BANK_MAX_RAD`],
/// [`FLARE_BANK_PER_M_RAD`]).
pub fn flare_bank_limit_rad(height_m: f64, bank_max_rad: f64) -> f64 {
    let h = if height_m.is_finite() {
        height_m.max(0.0)
    } else {
        0.0
    };
    (FLARE_BANK_MAX_RAD + FLARE_BANK_PER_M_RAD * h).min(bank_max_rad.max(FLARE_BANK_MAX_RAD))
}

/// Flare: pitch per vertical-speed error (climb target − climb), rad/(m/s).
/// About 3° for each m/s the sink exceeds the flare law's.
const FLARE_KP_RAD_PER_MPS: f64 = 0.05;
/// ... and its integral, rad/(m/s·s).
const FLARE_KI_RAD_PER_MPS_S: f64 = 0.03;

/// The pitch target stays within this of the glide pitch while the held
/// airspeed is within [`PITCH_BAND_LIFT_MPS`] of its target, rad (4°).
pub const PITCH_BAND_RAD: f64 = 4.0 * std::f64::consts::PI / 180.0;
/// A larger airspeed error (the slow-down after the failure, a wind shear)
/// gets the whole pitch envelope, m/s.
pub const PITCH_BAND_LIFT_MPS: f64 = 5.0;
/// Below this height above the runway (before the flare) the band is not
/// lifted for speed errors, m...
pub const SHORT_FINAL_AGL_M: f64 = 40.0;
/// ... only, anywhere, for an airspeed below this multiple of the stall
/// speed: then the nose may go down as far as the envelope allows.
pub const NOSE_DOWN_FREE_BELOW_STALL: f64 = 1.25;

/// The flare's hold-off band, m/s: the pitch limit is the hold-off pitch
/// this far above the hold-off airspeed and the flare pitch at it.
pub const HOLDOFF_BAND_MPS: f64 = 3.0;

/// The highest pitch the flare may ask for at `airspeed_mps`: while there
/// is speed to spend, up to the hold-off pitch, so a downdraft in the flare
/// is met by raising the nose and holding the sink (JSBSim's c172p, flare
/// limited to 4°: touchdowns at 33–35 m/s, 1.4 × stall, 14 of a campaign's
/// runway contacts above 2.5 m/s); as the speed comes down to the hold-off
/// airspeed (about 1.2 × stall), back to the flare pitch, never a stall.
pub fn flare_pitch_limit_rad(c: &ControlConfig, airspeed_mps: f64) -> f64 {
    let lo = c.flare_pitch_rad;
    let hi = c.holdoff_pitch_rad.max(lo);
    if !airspeed_mps.is_finite() {
        return lo;
    }
    let k = ((airspeed_mps - c.holdoff_airspeed_mps) / HOLDOFF_BAND_MPS).clamp(0.0, 1.0);
    lo + k * (hi - lo)
}

/// One saturated PI channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaturatedPi {
    pub kp: f64,
    pub ki: f64,
    /// r_max: the envelope bound of this channel's output (> 0).
    pub limit: f64,
    /// α ∈ [0, 1): the share of the bound kept free of the PI.
    pub alpha: f64,
    integral: f64,
}

impl SaturatedPi {
    pub fn new(kp: f64, ki: f64, limit: f64, alpha: f64) -> Self {
        Self {
            kp,
            ki,
            limit: limit.abs().max(1e-9),
            alpha: alpha.clamp(0.0, 0.95),
            integral: 0.0,
        }
    }

    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// The bound of the PI's own output, (1 − α)·r_max.
    pub fn pi_bound(&self) -> f64 {
        (1.0 - self.alpha) * self.limit
    }

    /// One step with error `err` over `dt_s`. Non-finite input gives 0 and
    /// leaves the integrator as it was.
    pub fn update(&mut self, err: f64, dt_s: f64) -> f64 {
        self.update_within(err, dt_s, f64::NEG_INFINITY, f64::INFINITY)
    }

    /// [`SaturatedPi::update`] with the output also kept within [`lo`, `hi`]
    /// (a tighter limit the caller imposes for the moment), and the
    /// integrator stopped when that limit holds the output in the direction
    /// of the error, as at its own bound.
    pub fn update_within(&mut self, err: f64, dt_s: f64, lo: f64, hi: f64) -> f64 {
        if !err.is_finite() || !dt_s.is_finite() || dt_s < 0.0 {
            return 0.0;
        }
        let bound = self.pi_bound();
        let (lo, hi) = (lo.max(-bound), hi.min(bound));
        let (lo, hi) = if lo <= hi { (lo, hi) } else { (-bound, bound) };
        let unsat = self.kp * err + self.ki * self.integral;
        let saturated_same_way = (unsat >= hi && err > 0.0) || (unsat <= lo && err < 0.0);
        if !saturated_same_way {
            self.integral += err * dt_s;
            // Keep the integral's own contribution inside the bound too.
            if self.ki > 0.0 {
                let i_max = bound / self.ki;
                self.integral = self.integral.clamp(-i_max, i_max);
            }
        }
        // (1 − α) W⁻¹ sat(W u / (1 − α)) = clamp(u, ±(1 − α) r_max).
        (self.kp * err + self.ki * self.integral).clamp(lo, hi)
    }
}

/// Gains and envelope of the path follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlConfig {
    pub course_kp: f64,
    pub course_ki: f64,
    pub speed_kp: f64,
    pub speed_ki: f64,
    pub alpha: f64,
    pub bank_max_rad: f64,
    pub pitch_min_rad: f64,
    pub pitch_max_rad: f64,
    /// Pitch attitude at best glide, wings level (the feed-forward).
    pub glide_pitch_rad: f64,
    pub flare_pitch_rad: f64,
    /// The flare's hold-off: the highest pitch while the airspeed is well
    /// above `holdoff_airspeed_mps` (rad), falling to `flare_pitch_rad` as
    /// it comes down to it.
    pub holdoff_pitch_rad: f64,
    pub holdoff_airspeed_mps: f64,
    pub stall_speed_mps: f64,
    /// The autopilot's roll response (the profile's), s: a bank target is
    /// flown about this much later.
    pub roll_time_constant_s: f64,
}

/// Roll and pitch targets for the autopilot, and the airspeed the pitch loop
/// is holding (what the planning model follows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AttitudeTarget {
    pub roll_sp_rad: f64,
    pub pitch_sp_rad: f64,
    pub airspeed_sp_mps: f64,
}

#[derive(Debug, Clone)]
pub struct PathFollower {
    cfg: ControlConfig,
    course: SaturatedPi,
    speed: SaturatedPi,
    flare: SaturatedPi,
    /// The course error last used, rad (unwrapped past ±π while a large
    /// turn is under way; see [`PathFollower::course_error`]).
    last_course_err_rad: f64,
    /// The airspeed the pitch loop holds, low-passed (m/s; `None` before
    /// the first step).
    airspeed_filt_mps: Option<f64>,
    /// (step, filter gain) of the last step: fast time steps with two
    /// sizes, and an exp() per step showed in the planner's profile.
    airspeed_filt_gain: (f64, f64),
    /// The pitch target of the last step before the flare, rad: the
    /// flare's pitch loop starts from it (bumpless).
    last_pitch_sp_rad: Option<f64>,
    /// The pitch the flare's loop adds to, rad (`None` until the flare).
    flare_base_pitch_rad: Option<f64>,
    /// The last step flew a circle (a bank feed-forward).
    in_circle: bool,
    /// The last step flew the final's S-turns.
    s_turning: bool,
}

/// Time constant of the airspeed the pitch loop sees, s. A gust changes
/// the airspeed by 10 m/s in two seconds and gives it back in two more;
/// chased, it pitched a JSBSim c172p 8° up and then 12° down (1.09 × stall
/// in between, and on short final 9 m/s of sink into the flare). A glider
/// pilot holds the attitude through a gust and corrects the speed that
/// stays. The filter is symmetric: answering low speeds at once and high
/// ones late kept the mean airspeed above the target in turbulence, and
/// the paper's weather flights landed up to 6 % sooner than predicted.
pub const AIRSPEED_FILTER_S: f64 = 5.0;
/// Below this multiple of the stall speed the raw airspeed is used: speed
/// lost near the stall is never waited for.
pub const AIRSPEED_RAW_BELOW_STALL: f64 = 1.3;

/// A course error this large (rad) keeps the turn direction already taken
/// when it wraps past ±π.
const TURN_COMMIT_RAD: f64 = 0.8 * std::f64::consts::PI;

impl PathFollower {
    pub fn new(cfg: ControlConfig) -> Self {
        let pitch_span = cfg.pitch_max_rad.min(-cfg.pitch_min_rad).abs().max(1e-3);
        Self {
            course: SaturatedPi::new(cfg.course_kp, cfg.course_ki, cfg.bank_max_rad, cfg.alpha),
            speed: SaturatedPi::new(cfg.speed_kp, cfg.speed_ki, pitch_span, cfg.alpha),
            flare: SaturatedPi::new(
                FLARE_KP_RAD_PER_MPS,
                FLARE_KI_RAD_PER_MPS_S,
                (cfg.pitch_max_rad - cfg.pitch_min_rad).abs().max(1e-3),
                cfg.alpha,
            ),
            cfg,
            last_course_err_rad: 0.0,
            airspeed_filt_mps: None,
            airspeed_filt_gain: (0.0, 0.0),
            last_pitch_sp_rad: None,
            flare_base_pitch_rad: None,
            in_circle: false,
            s_turning: false,
        }
    }

    /// The airspeed the pitch loop steers by: low-passed over
    /// [`AIRSPEED_FILTER_S`]; the raw one when it is lower and near the
    /// stall.
    fn held_airspeed_mps(&mut self, airspeed_mps: f64, dt_s: f64) -> f64 {
        if !airspeed_mps.is_finite() {
            return self.airspeed_filt_mps.unwrap_or(airspeed_mps);
        }
        if self.airspeed_filt_gain.0 != dt_s {
            self.airspeed_filt_gain = (dt_s, 1.0 - (-dt_s.max(0.0) / AIRSPEED_FILTER_S).exp());
        }
        let k = self.airspeed_filt_gain.1;
        let filt = match self.airspeed_filt_mps {
            Some(f) if f.is_finite() => f + (airspeed_mps - f) * k,
            _ => airspeed_mps,
        };
        self.airspeed_filt_mps = Some(filt);
        if airspeed_mps < AIRSPEED_RAW_BELOW_STALL * self.cfg.stall_speed_mps {
            airspeed_mps.min(filt)
        } else {
            filt
        }
    }

    /// The course error to steer by. Near ±π the wrapped error flips sign
    /// with a degree of course, and so did the turn: the glider reversing
    /// onto a final banked left, then right, then left, and a 0.4 s and a
    /// 0.1 s fast-time step flew the same pattern to touchdowns 3 km apart.
    /// A turn already under way is kept until the error is below π again
    /// (ArduPilot's L1 controller does the same against "indecision").
    fn course_error(&mut self, course_sp_rad: f64, course_rad: f64) -> f64 {
        let raw = wrap_pi(course_sp_rad - course_rad);
        let last = self.last_course_err_rad;
        let err = if raw.abs() > TURN_COMMIT_RAD
            && last.abs() > std::f64::consts::FRAC_PI_2
            && raw.signum() != last.signum()
        {
            raw - std::f64::consts::TAU * raw.signum()
        } else {
            raw
        };
        if err.is_finite() {
            self.last_course_err_rad = err;
        }
        err
    }

    /// One control step: `course_rad` over ground, `airspeed_mps` and
    /// `climb_mps` (vertical speed, up positive) measured.
    pub fn update(
        &mut self,
        g: &GuidanceOutput,
        course_rad: f64,
        airspeed_mps: f64,
        climb_mps: f64,
        dt_s: f64,
    ) -> AttitudeTarget {
        let course_err = self.course_error(g.course_sp_rad, course_rad);
        let held_airspeed_mps = self.held_airspeed_mps(airspeed_mps, dt_s);
        let c = &self.cfg;
        if g.phase == Phase::Flare {
            // Wings level by contact: the bank that holds the centreline
            // against gusts narrows as the wheels come down. Pitch follows
            // the flare law's vertical speed (the sink shrinks as the height
            // does), from the glide pitch up to the profile's flare pitch
            // at most.
            let sink_mps = if climb_mps.is_finite() {
                (-climb_mps).max(0.0)
            } else {
                0.0
            };
            let flown_at_m = g.height_agl_m - sink_mps * c.roll_time_constant_s.max(0.0);
            let limit = flare_bank_limit_rad(flown_at_m, c.bank_max_rad);
            let bank = (self.course.update(course_err, dt_s)).clamp(-limit, limit);
            self.speed.reset();
            let climb_err = g.climb_sp_mps.unwrap_or(climb_mps) - climb_mps;
            // From the attitude the approach ended with, not the glide's:
            // an aircraft held 2° above it on short final was pitched
            // nose down by that much as the flare began. Never from below
            // the glide's: a flare is no dive (PX4's SIH plane, down to
            // −30° on its short final, 20° below its glide pitch, began its
            // flare there and struck at 4 m/s).
            let base = *self.flare_base_pitch_rad.get_or_insert(
                self.last_pitch_sp_rad
                    .unwrap_or(c.glide_pitch_rad)
                    .max(c.glide_pitch_rad),
            );
            let pitch = base + self.flare.update(climb_err, dt_s);
            let top =
                flare_pitch_limit_rad(c, airspeed_mps).clamp(c.pitch_min_rad, c.pitch_max_rad);
            return AttitudeTarget {
                roll_sp_rad: if bank.is_finite() { bank } else { 0.0 },
                pitch_sp_rad: if pitch.is_finite() {
                    pitch.clamp(c.pitch_min_rad, top)
                } else {
                    top
                },
                airspeed_sp_mps: g.airspeed_sp_mps,
            };
        }
        // Leaving a circle (the loiter, the base turn) the course integrator
        // starts again: what it learnt there is the circle's (the wind's drift
        // round it, the feed-forward's error), and carried onto the final it
        // was degrees of bank held against the carrot: JSBSim's paper weather
        // 3 closed 11 m of cross-track error by 3 m in 350 m and touched down
        // 7.7 m off the centreline. So too when the S-turns end: through
        // their reversals (100° of course change at 60°) it learnt errors of
        // tens of degrees the weave itself asked for, and the short final
        // after them began with a bias that left the aircraft oscillating
        // about the centreline to the ground (JSBSim, in nearly still air:
        // touchdowns 8–10 m off it).
        if (self.in_circle && g.bank_ff_rad == 0.0) || (self.s_turning && !g.s_turning) {
            self.course.reset();
        }
        self.in_circle = g.bank_ff_rad != 0.0;
        self.s_turning = g.s_turning;
        let roll = g.bank_ff_rad + self.course.update(course_err, dt_s);
        // Too fast → pitch up. A gust (10 m/s in two seconds, and back) had the airspeed loop
        // pitch 8° up, climb, and then 12° down: 1.09 × stall at the top,
        // and on short final 9 m/s of sink into the flare (the paper's
        // weather 4 on JSBSim). Within the band the speed a gust brings is
        // kept, not traded for a climb and a dive; the band is the PI's
        // limit of the moment, so its integrator does not wind up there.
        let speed_err = held_airspeed_mps - g.airspeed_sp_mps;
        let short_final = g.height_agl_m < SHORT_FINAL_AGL_M;
        let near_stall = airspeed_mps < NOSE_DOWN_FREE_BELOW_STALL * c.stall_speed_mps;
        let hi = if !short_final && speed_err > PITCH_BAND_LIFT_MPS {
            c.pitch_max_rad
        } else {
            c.glide_pitch_rad + PITCH_BAND_RAD
        };
        let lo = if near_stall || (!short_final && speed_err < -PITCH_BAND_LIFT_MPS) {
            c.pitch_min_rad
        } else {
            c.glide_pitch_rad - PITCH_BAND_RAD
        };
        let pitch = c.glide_pitch_rad
            + self.speed.update_within(
                speed_err,
                dt_s,
                lo - c.glide_pitch_rad,
                hi - c.glide_pitch_rad,
            );
        let finite_or = |x: f64, d: f64| if x.is_finite() { x } else { d };
        let pitch_sp_rad =
            finite_or(pitch, c.glide_pitch_rad).clamp(c.pitch_min_rad, c.pitch_max_rad);
        self.last_pitch_sp_rad = Some(pitch_sp_rad);
        AttitudeTarget {
            roll_sp_rad: finite_or(roll, 0.0).clamp(-c.bank_max_rad, c.bank_max_rad),
            pitch_sp_rad,
            airspeed_sp_mps: g.airspeed_sp_mps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_errors_give_the_plain_pi() {
        // Given kp 2, ki 0.5, limit 1, α 0.2, when the error is 0.1 for 1 s,
        // then the output is kp·e + ki·∫e = 0.2 + 0.05.
        let mut pi = SaturatedPi::new(2.0, 0.5, 1.0, 0.2);
        let mut out = 0.0;
        for _ in 0..10 {
            out = pi.update(0.1, 0.1);
        }
        assert!((out - (0.2 + 0.5 * 0.1 * 1.0)).abs() < 1e-9, "{out}");
    }

    #[test]
    fn output_saturates_at_one_minus_alpha_of_the_bound() {
        let mut pi = SaturatedPi::new(10.0, 1.0, 0.5, 0.2);
        let out = pi.update(3.0, 0.1);
        assert!((out - 0.4).abs() < 1e-12, "(1 − 0.2)·0.5: {out}");
        assert!((pi.update(-3.0, 0.1) + 0.4).abs() < 1e-12);
    }

    #[test]
    fn no_windup_while_saturated() {
        // Given a large error held for a minute (saturated), when the error
        // reverses, then the output leaves saturation at once.
        let mut pi = SaturatedPi::new(1.0, 0.5, 0.5, 0.2);
        for _ in 0..600 {
            pi.update(5.0, 0.1);
        }
        assert!(
            pi.integral() < 1.0,
            "integral stayed bounded: {}",
            pi.integral()
        );
        let out = pi.update(-0.2, 0.1);
        assert!(out < 0.4, "recovers immediately: {out}");
    }

    fn follower() -> PathFollower {
        PathFollower::new(ControlConfig {
            course_kp: 1.0,
            course_ki: 0.0,
            speed_kp: 0.1,
            speed_ki: 0.0,
            alpha: 0.2,
            bank_max_rad: 0.5,
            pitch_min_rad: -0.3,
            pitch_max_rad: 0.3,
            glide_pitch_rad: -0.05,
            flare_pitch_rad: 0.1,
            holdoff_pitch_rad: 0.1,
            holdoff_airspeed_mps: 0.0,
            stall_speed_mps: 25.0,
            roll_time_constant_s: 1.0,
        })
    }

    #[test]
    fn in_a_downdraft_the_flare_holds_off_while_there_is_speed_and_never_below_it() {
        // Given the c172p-like follower (flare pitch 4°, hold-off up to 9°
        // down to 1.2 × a 25 m/s stall = 30 m/s),
        let mut cfg = follower().cfg;
        cfg.flare_pitch_rad = 4f64.to_radians();
        cfg.holdoff_pitch_rad = 9f64.to_radians();
        cfg.holdoff_airspeed_mps = 30.0;
        let flare = GuidanceOutput {
            phase: Phase::Flare,
            climb_sp_mps: Some(-1.0),
            height_agl_m: 3.0,
            airspeed_sp_mps: 28.0,
            ..cruise(0.0)
        };
        // when a 2 m/s downdraft has it sinking at 3 m/s for two seconds
        // against the flare law's 1 m/s,
        let pitch_after = |airspeed_mps: f64| {
            let mut f = PathFollower::new(cfg);
            let mut t = AttitudeTarget {
                roll_sp_rad: 0.0,
                pitch_sp_rad: 0.0,
                airspeed_sp_mps: 0.0,
            };
            for _ in 0..40 {
                t = f.update(&flare, 0.0, airspeed_mps, -3.0, 0.05);
            }
            t.pitch_sp_rad.to_degrees()
        };
        // then at 1.4 × stall the nose comes up past the flare pitch, to
        // the hold-off's 9° at most,
        let fast = pitch_after(35.0);
        assert!(fast > 4.5 && fast <= 9.0 + 1e-9, "{fast}");
        // and at the hold-off airspeed it stays at the flare pitch: the
        // hold-off never trades the last of the speed for a stall.
        let slow = pitch_after(30.0);
        assert!((slow - 4.0).abs() < 1e-9, "{slow}");
        // In between, in between.
        let mid = pitch_after(31.5);
        assert!(mid > slow && mid < fast, "{mid}");
        // A profile without a hold-off keeps the flare pitch as the limit.
        cfg.holdoff_pitch_rad = cfg.flare_pitch_rad;
        assert!((flare_pitch_limit_rad(&cfg, 40.0) - cfg.flare_pitch_rad).abs() < 1e-12);
    }

    #[test]
    fn leaving_a_circle_or_the_s_turns_the_course_integrator_starts_again() {
        let mut cfg = follower().cfg;
        cfg.course_ki = 0.05;
        let straight = cruise(0.0);
        let circle = GuidanceOutput {
            bank_ff_rad: 0.3,
            ..cruise(0.0)
        };
        // The bank on a straight leg on its course after a minute of
        // `first` flown 3° off its course.
        let after = |first: &GuidanceOutput| {
            let mut f = PathFollower::new(cfg);
            for _ in 0..1200 {
                f.update(first, -3f64.to_radians(), 35.0, -3.7, 0.05);
            }
            f.update(&straight, 0.0, 35.0, -3.7, 0.05).roll_sp_rad
        };
        // Given a minute on a circle (the feed-forward banking it), when the
        // straight leg begins, then the wings are level: what the circle
        // taught is not carried onto the final;
        assert!(after(&circle).abs() < 1e-9, "{}", after(&circle));
        // so too after a minute of the final's S-turns, their weave ended;
        let weave = GuidanceOutput {
            s_turning: true,
            ..cruise(0.0)
        };
        assert!(after(&weave).abs() < 1e-9, "{}", after(&weave));
        // and a steady offset on a straight leg is still trimmed out.
        assert!(after(&straight) > 0.05, "{}", after(&straight));
    }

    #[test]
    fn the_flare_banks_against_a_drift_up_high_and_is_wings_level_by_contact() {
        // Given a follower in the flare whose course is 60° off its target
        // (a crosswind gust has it drifting off the centreline), the
        // profile's bank limit 0.5 rad (28.6°),
        let bank_at = |height_m: f64| {
            let mut f = follower();
            let flare = GuidanceOutput {
                phase: Phase::Flare,
                climb_sp_mps: Some(-1.0),
                height_agl_m: height_m,
                ..cruise(0.0)
            };
            f.update(&flare, 60f64.to_radians(), 30.0, -1.0, 0.05)
                .roll_sp_rad
                .abs()
                .to_degrees()
        };
        // when the wheels are 6 m up, sinking 1 m/s (5 m up a roll time
        // constant on), it banks 19.5° against it; 3 m up, 12°; 1 m up and
        // on the runway (or with no height) 7°,
        for (h, deg) in [
            (6.0, 19.5),
            (3.0, 12.0),
            (1.0, 7.0),
            (0.0, 7.0),
            (f64::NAN, 7.0),
        ] {
            assert!((bank_at(h) - deg).abs() < 1e-3, "{h} m: {:.2}°", bank_at(h));
        }
        // and the limit is never beyond the profile's.
        assert_eq!(flare_bank_limit_rad(30.0, 0.3), 0.3);
    }

    #[test]
    fn the_flare_begins_from_the_attitude_the_approach_ended_with() {
        // Given a follower that held the nose 2° above the glide pitch on
        // short final (too fast: the speed loop raised it),
        let mut f = follower();
        let short_final = GuidanceOutput {
            height_agl_m: 10.0,
            airspeed_sp_mps: 30.0,
            ..cruise(0.0)
        };
        let mut last = 0.0;
        for _ in 0..200 {
            last = f.update(&short_final, 0.0, 38.0, -2.5, 0.05).pitch_sp_rad;
        }
        assert!(last > f.cfg.glide_pitch_rad + 0.01, "the case: {last}");
        // when the flare begins sinking as its law asks,
        let flare = GuidanceOutput {
            phase: Phase::Flare,
            climb_sp_mps: Some(-2.5),
            height_agl_m: 8.0,
            ..short_final
        };
        let first = f.update(&flare, 0.0, 38.0, -2.5, 0.05).pitch_sp_rad;
        // then the pitch target goes on from where it was, not back down to
        // the glide pitch (the nose-down that began JSBSim's hard landings),
        assert!((first - last).abs() < 1e-3, "{first} after {last}");
        // A new follower (no approach flown) starts from the glide pitch,
        let mut fresh = follower();
        let p = fresh.update(&flare, 0.0, 38.0, -2.5, 0.05).pitch_sp_rad;
        assert!((p - fresh.cfg.glide_pitch_rad).abs() < 1e-3, "{p}");
        // and so does one whose approach ended nose down below it (too
        // slow: the speed loop lowered it): a flare never begins in a dive.
        let mut slow = follower();
        let mut below = 0.0;
        for _ in 0..200 {
            below = slow
                .update(&short_final, 0.0, 22.0, -2.5, 0.05)
                .pitch_sp_rad;
        }
        assert!(below < slow.cfg.glide_pitch_rad - 0.01, "the case: {below}");
        let p = slow.update(&flare, 0.0, 22.0, -2.5, 0.05).pitch_sp_rad;
        assert!((p - slow.cfg.glide_pitch_rad).abs() < 1e-3, "{p}");
    }

    fn cruise(course_sp_rad: f64) -> GuidanceOutput {
        GuidanceOutput {
            phase: Phase::Cruise,
            course_sp_rad,
            airspeed_sp_mps: 35.0,
            bank_ff_rad: 0.0,
            height_agl_m: 500.0,
            distance_to_go_m: 1000.0,
            climb_sp_mps: None,
            s_turning: false,
            energy_above_path_m: None,
            flags: Default::default(),
        }
    }

    #[test]
    fn a_reversal_keeps_the_turn_it_began() {
        // Given a follower turning left onto a course 170° to its left,
        let mut f = follower();
        let deg = |d: f64| d.to_radians();
        let left = f.update(&cruise(deg(-170.0)), 0.0, 35.0, 0.0, 0.1);
        assert!(left.roll_sp_rad < 0.0, "{left:?}");
        // when the wrapped error flips to 175° on the right,
        // then it goes on turning left;
        let still = f.update(&cruise(deg(175.0)), 0.0, 35.0, 0.0, 0.1);
        assert!(still.roll_sp_rad < 0.0, "{still:?}");
        // and once the error is well inside ±π again, it steers by it.
        let right = f.update(&cruise(deg(100.0)), 0.0, 35.0, 0.0, 0.1);
        assert!(right.roll_sp_rad > 0.0, "{right:?}");
        // A fresh follower given 175° turns right: the shorter way.
        let fresh = follower().update(&cruise(deg(175.0)), 0.0, 35.0, 0.0, 0.1);
        assert!(fresh.roll_sp_rad > 0.0, "{fresh:?}");
    }

    #[test]
    fn a_gust_moves_the_pitch_only_within_a_band() {
        let band = PITCH_BAND_RAD;
        let pitch = |agl_m: f64, airspeed_mps: f64| {
            let mut f = follower();
            let g = GuidanceOutput {
                height_agl_m: agl_m,
                ..cruise(0.0)
            };
            f.update(&g, 0.0, airspeed_mps, 0.0, 0.1).pitch_sp_rad
        };
        // Given the target 35 m/s and kp 0.1 rad per m/s: 3 m/s over it
        // asks 0.3 rad, the band gives 4°;
        assert!((pitch(300.0, 38.0) - (-0.05 + band)).abs() < 1e-12);
        assert!((pitch(300.0, 32.0) - (-0.05 - band)).abs() < 1e-12);
        // 8 m/s off the target high up, the whole error is answered;
        assert!(pitch(300.0, 43.0) > -0.05 + band + 0.1);
        assert!(pitch(300.0, 27.0) < -0.05 - band - 0.1);
        // on short final, the band holds even then,
        assert!((pitch(20.0, 43.0) - (-0.05 + band)).abs() < 1e-12);
        assert!((pitch(20.0, 32.0) - (-0.05 - band)).abs() < 1e-12);
        // unless the airspeed is near the stall: then the nose goes down.
        assert!(pitch(20.0, 30.0) < -0.05 - band - 0.1);
    }

    #[test]
    fn the_pitch_loop_rides_out_a_gust_and_answers_the_speed_that_stays() {
        // Given a follower settled at its target,
        let mut f = follower();
        let g = cruise(0.0);
        for _ in 0..100 {
            f.update(&g, 0.0, 35.0, 0.0, 0.1);
        }
        // when a 2 s gust brings 6 m/s, then the pitch moves by less than
        // a third of what the raw error asks (kp · 6 = 0.6 rad)...
        let mut top = f64::MIN;
        for _ in 0..20 {
            top = top.max(f.update(&g, 0.0, 41.0, 0.0, 0.1).pitch_sp_rad);
        }
        assert!(top - (-0.05) < 0.2, "{top}");
        // ... and a speed that stays 6 m/s high is answered in full.
        let mut last = 0.0;
        for _ in 0..300 {
            last = f.update(&g, 0.0, 41.0, 0.0, 0.1).pitch_sp_rad;
        }
        assert!(last - (-0.05) > 0.2, "{last}");
    }

    #[test]
    fn a_tighter_limit_of_the_moment_stops_the_integrator_too() {
        // Given a PI held at +0.1 by a caller's limit (its own bound 0.4),
        let mut pi = SaturatedPi::new(1.0, 0.5, 0.5, 0.2);
        for _ in 0..600 {
            assert!((pi.update_within(0.3, 0.1, -0.1, 0.1) - 0.1).abs() < 1e-12);
        }
        // then the integrator did not wind up behind it, and a reversed
        // error is answered at once.
        assert!(pi.integral().abs() < 1e-9, "{}", pi.integral());
        assert!(pi.update_within(-0.05, 0.1, -0.1, 0.1) < 0.0);
    }

    #[test]
    fn non_finite_input_is_refused() {
        let mut pi = SaturatedPi::new(1.0, 1.0, 1.0, 0.0);
        assert_eq!(pi.update(f64::NAN, 0.1), 0.0);
        assert_eq!(pi.update(1.0, f64::INFINITY), 0.0);
        assert_eq!(pi.integral(), 0.0);
    }
}
