//! The bridge's own low-level loops for the simulators that fly surfaces
//! (JSBSim, X-Plane): roll and pitch targets from the autopilot face into
//! aileron, elevator and rudder, as an autopilot's attitude controller does;
//! plus the autopilot's own height hold (AUTO, LOITER) and a pilot's glide.
//! Commands are normalised, −1..1; positive elevator pitches the nose down
//! (JSBSim's convention), positive aileron rolls right.

use masc::params::AircraftProfile;
use masc::units::G_MPS2;

use crate::plant::{Demand, PitchDemand};

/// Gains of the bridge's attitude loops for the c172p (normalised surface
/// per radian, per rad/s).
/// Roll: bank error → roll-rate target (1/s), limited (rad/s) as ArduPlane's
/// roll controller limits it (the angle gain is ArduPlane's default time
/// constant, 0.5 s); rate error → aileron (per rad/s), plus its integral
/// (per rad) as ArduPlane's RLL_RATE_I, integrated only within
/// [`ROLL_INTEGRAL_BAND_RAD`] of the target so a rate-limited roll-in does
/// not wind it up. Measured on 100 campaign cases in Milspec turbulence
/// (seed 1): with rate gain 1.5 and no integral the c172p held 1.5–2° past
/// a steady 30° target and gusts took it to 34.5° (37 of 58 cases past
/// 31°); an integral alone wound up and overshot (51); the integral in the
/// band with rate gain 4: 2 cases, 31.3° at most.
pub const ROLL_ANGLE_K: f64 = 2.0;
pub const ROLL_RATE_MAX_RADPS: f64 = 0.35;
pub const ROLL_RATE_K: f64 = 4.0;
pub const ROLL_RATE_KI: f64 = 5.0;
/// The integral's share of the aileron, at most (ArduPlane's RLL_RATE_IMAX).
pub const ROLL_INTEGRAL_MAX: f64 = 0.3;
pub const ROLL_INTEGRAL_BAND_RAD: f64 = 4.0 * std::f64::consts::PI / 180.0;
pub const PITCH_KP: f64 = 3.0;
pub const PITCH_KI: f64 = 1.0;
pub const PITCH_KD: f64 = 1.2;
pub const YAW_K_BETA: f64 = 4.0;
pub const YAW_K_R: f64 = 0.6;
/// Height hold (AUTO, LOITER): pitch per metre of error and per m/s of climb.
pub const HOLD_K_H: f64 = 0.004;
pub const HOLD_K_VZ: f64 = 0.03;
/// Airspeed by pitch when the engine cannot help, rad per m/s.
pub const SPEED_K: f64 = 0.02;
/// With the engine running, height is held down to this far below the
/// airspeed asked for, m/s; below it speed comes first.
pub const HOLD_SPEED_MARGIN_MPS: f64 = 5.0;

/// What the loops measure.
#[derive(Debug, Clone, Copy)]
pub struct LoopState {
    pub roll_rad: f64,
    pub pitch_rad: f64,
    /// Body rates p, q, r.
    pub rates_radps: [f64; 3],
    pub beta_rad: f64,
    pub height_m: f64,
    pub climb_mps: f64,
    pub airspeed_mps: f64,
    pub true_airspeed_mps: f64,
    pub engine_running: bool,
}

#[derive(Debug, Clone)]
pub struct AttitudeLoops {
    /// Throttle of level cruise (the simulator's trim, or the profile's).
    pub cruise_throttle: f64,
    /// Pitch of level cruise (the trim), rad.
    pub pitch_trim_rad: f64,
    best_glide_mps: f64,
    best_glide_pitch_rad: f64,
    pitch_integral: f64,
    roll_integral: f64,
    hold_height_m: Option<f64>,
}

impl AttitudeLoops {
    pub fn new(profile: &AircraftProfile) -> Self {
        Self {
            cruise_throttle: profile.engine.cruise_throttle_frac,
            pitch_trim_rad: 0.0,
            best_glide_mps: profile.engine_out.best_glide_airspeed_mps,
            best_glide_pitch_rad: profile.engine_out.best_glide_pitch_deg.to_radians(),
            pitch_integral: 0.0,
            roll_integral: 0.0,
            hold_height_m: None,
        }
    }

    /// One step: ([aileron, elevator, rudder], throttle).
    pub fn surfaces(&mut self, d: &Demand, t: &LoopState, dt_s: f64) -> ([f64; 3], f64) {
        let pitch_sp = match d.pitch {
            PitchDemand::Attitude { pitch_sp_rad } => {
                self.hold_height_m = None;
                pitch_sp_rad
            }
            PitchDemand::HoldHeight { airspeed_sp_mps } => {
                let h0 = *self.hold_height_m.get_or_insert(t.height_m);
                // Below the airspeed asked for (no thrust, or too little: a
                // chop to idle) the nose comes down and trades height for
                // speed, as TECS does when the throttle cannot help.
                let floor = if t.engine_running {
                    airspeed_sp_mps - HOLD_SPEED_MARGIN_MPS
                } else {
                    airspeed_sp_mps
                };
                let base = self.pitch_trim_rad + SPEED_K * (t.airspeed_mps - floor).min(0.0);
                base + HOLD_K_H * (h0 - t.height_m) - HOLD_K_VZ * t.climb_mps
            }
            PitchDemand::Glide => {
                self.hold_height_m = None;
                self.best_glide_pitch_rad + SPEED_K * (t.airspeed_mps - self.best_glide_mps)
            }
            PitchDemand::Speed { airspeed_sp_mps } => {
                // From level-cruise trim: more power than level flight needs
                // makes speed, which the nose turns into climb.
                self.hold_height_m = None;
                self.pitch_trim_rad + SPEED_K * (t.airspeed_mps - airspeed_sp_mps)
            }
        }
        .clamp((-25f64).to_radians(), 20f64.to_radians());
        let [p, q, r] = t.rates_radps;
        let rate_sp = (ROLL_ANGLE_K * (d.bank_sp_rad - t.roll_rad))
            .clamp(-ROLL_RATE_MAX_RADPS, ROLL_RATE_MAX_RADPS);
        let rate_err = rate_sp - p;
        if (d.bank_sp_rad - t.roll_rad).abs() < ROLL_INTEGRAL_BAND_RAD {
            self.roll_integral = (self.roll_integral + ROLL_RATE_KI * rate_err * dt_s)
                .clamp(-ROLL_INTEGRAL_MAX, ROLL_INTEGRAL_MAX);
        }
        let aileron = (ROLL_RATE_K * rate_err + self.roll_integral).clamp(-1.0, 1.0);
        let e = pitch_sp - t.pitch_rad;
        if e.abs() < 0.3 {
            self.pitch_integral = (self.pitch_integral + e * dt_s).clamp(-0.3, 0.3);
        }
        let elevator =
            -(PITCH_KP * e + PITCH_KI * self.pitch_integral - PITCH_KD * q).clamp(-1.0, 1.0);
        // Coordinated turn: the yaw rate of a level turn at this bank, and no sideslip.
        let r_turn = G_MPS2 * t.roll_rad.tan() / t.true_airspeed_mps.max(5.0);
        let rudder = (-YAW_K_BETA * t.beta_rad + YAW_K_R * (r_turn - r)).clamp(-1.0, 1.0);
        // The autopilot's own modes fly the throttle it commands (the face
        // publishes that same figure); a pitch target or a pilot's glide
        // with a running engine never more than cruise.
        let throttle = if t.engine_running {
            match d.pitch {
                PitchDemand::HoldHeight { .. } | PitchDemand::Speed { .. } => d.throttle_frac,
                _ => d.throttle_frac.min(self.cruise_throttle),
            }
        } else {
            d.throttle_frac
        };
        ([aileron, elevator, rudder], throttle)
    }
}
