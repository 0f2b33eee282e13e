//! The simulated aircraft behind the face. [`Plant`] is what a backend
//! implements; [`Builtin`] is MASC's own point-mass glider (the planning
//! model, `masc::model`) with what a planning model leaves out but an
//! autopilot sees: a pitch attitude that sets the airspeed, an engine that
//! spins down, a roll dead time, accelerometer readings.

use masc::model::weather::WindSample;
use masc::model::{self, GliderParams, GliderState, ModelInput};
use masc::monitor::EngineExpectation;
use masc::params::AircraftProfile;
use masc::units::{wrap_pi, G_MPS2};

/// What the autopilot's inner loops ask of the airframe on one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    pub bank_sp_rad: f64,
    pub pitch: PitchDemand,
    /// Throttle 0–1 as the autopilot commands it (what SERVO_OUTPUT shows).
    pub throttle_frac: f64,
}

/// How the autopilot drives the elevator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PitchDemand {
    /// A pitch attitude (GUIDED with a forced pitch; OFFBOARD attitude).
    Attitude { pitch_sp_rad: f64 },
    /// Its own energy controller holding height and this airspeed (AUTO,
    /// LOITER, TECS after a forced pitch lapses): with the engine out it
    /// keeps height by bleeding speed, down to the floor.
    HoldHeight { airspeed_sp_mps: f64 },
    /// A pilot gliding at best glide (FBWA and the like after a hand-back).
    Glide,
    /// The elevator holds this airspeed, the throttle sets the climb or
    /// the descent (TECS in a climb or a descent the autopilot flies).
    Speed { airspeed_sp_mps: f64 },
}

/// The truth a face publishes (with its own noise) and a report judges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    pub t_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    /// Above the scenario origin.
    pub height_m: f64,
    /// Ground velocity NED.
    pub vel_ned_mps: [f64; 3],
    pub roll_rad: f64,
    pub pitch_rad: f64,
    /// Heading, (−π, π].
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
    /// Equivalent airspeed.
    pub airspeed_mps: f64,
    pub true_airspeed_mps: f64,
    pub rpm: f64,
    /// Body-x specific force, m/s².
    pub accel_x_mps2: f64,
    /// The wind the aircraft flies in (mean + turbulence), north/east.
    pub wind_ne_mps: [f64; 2],
    /// ... and its vertical part, up positive.
    pub wind_up_mps: f64,
}

/// A simulated airframe.
pub trait Plant {
    /// Advances by `dt_s`.
    fn step(&mut self, demand: &Demand, wind: WindSample, dt_s: f64);
    fn truth(&self) -> Truth;
    /// The engine stops producing thrust (fraction of it left: 0 = none).
    fn fail_engine(&mut self, thrust_fraction: f64);
    /// The engine runs again (a restart, fuel back).
    fn restore_engine(&mut self);
    fn name(&self) -> &'static str;
    /// The throttle of level cruise at the start, when the simulator found
    /// it by trimming (the face then commands and publishes that figure).
    fn cruise_throttle_frac(&self) -> Option<f64> {
        None
    }
    /// Weight on wheels, if the simulator knows (else the world compares
    /// the height with the ground).
    /// The plant makes its own turbulence (JSBSim's Milspec): the wind it
    /// is given then carries the steady wind, shear and gusts only.
    fn own_turbulence(&self) -> bool {
        false
    }
    fn on_ground(&self) -> Option<bool> {
        None
    }
    /// Whether the state is current. False while a simulator that runs on
    /// its own (X-Plane) is silent: the face then publishes nothing but its
    /// heartbeat, as an autopilot with dead sensors would.
    fn fresh(&self) -> bool {
        true
    }
    /// The simulator failed (a dead helper process): the run must end.
    fn broken(&self) -> Option<String> {
        None
    }
}

/// MASC's point-mass glider as a plant.
#[derive(Debug, Clone)]
pub struct Builtin {
    glider: GliderParams,
    /// Pitch loop of the autopilot, as a lag on the pitch attitude, s.
    pitch_tau_s: f64,
    s: GliderState,
    pitch_rad: f64,
    /// Bank targets in flight through the roll dead time.
    roll_delay: std::collections::VecDeque<f64>,
    roll_delay_steps: usize,
    engine_running: bool,
    thrust_fraction: f64,
    cruise_airspeed_mps: f64,
    cruise_throttle_frac: f64,
    /// A healthy engine's RPM: the profile's law, the one the monitor expects.
    engine: EngineExpectation,
    origin_alt_msl_m: f64,
    spin_down_tau_s: f64,
    rpm: f64,
    accel_x_mps2: f64,
    cruise_accel_x_mps2: f64,
    best_glide_pitch_rad: f64,
    best_glide_lift_alpha_rad: f64,
    prev_yaw_rad: f64,
    yaw_rate_radps: f64,
    wind: WindSample,
}

/// The plant's own step, s (50 Hz, like ArduPlane's fast loop).
pub const STEP_S: f64 = 0.02;

impl Builtin {
    /// The aircraft of `profile` at `start` with its engine running at
    /// cruise. `bank_limit_rad` is the airframe's (the face clamps further).
    pub fn new(profile: &AircraftProfile, start: GliderState, origin_alt_msl_m: f64) -> Self {
        let mut glider = GliderParams::engine_out(
            profile,
            profile
                .envelope
                .bank_max_deg
                .to_radians()
                .max(60f64.to_radians()),
            origin_alt_msl_m,
        );
        // The airframe is not the envelope: it can be flown outside it.
        glider.bank_max_rad = 70f64.to_radians();
        glider.max_airspeed_mps = profile.envelope.airspeed_max_mps * 1.5;
        glider.stall_speed_mps = profile.engine_out.stall_speed_mps * 0.8;
        // The lag above includes the dead time: what is left after it.
        let dead = profile.dynamics.roll_dead_time_s;
        glider.roll_time_constant_s = (profile.dynamics.roll_time_constant_s - dead).max(0.05);
        let roll_delay_steps = (dead / STEP_S).round() as usize;
        let e = &profile.engine;
        let engine = EngineExpectation::from_profile(profile);
        let rpm = engine.rpm_at(e.cruise_throttle_frac);
        Self {
            pitch_tau_s: 0.3,
            pitch_rad: (e.cruise_accel_x_mps2 / G_MPS2).clamp(-0.5, 0.5).asin(),
            roll_delay: std::iter::repeat_n(start.bank_rad, roll_delay_steps).collect(),
            roll_delay_steps,
            engine_running: true,
            thrust_fraction: 1.0,
            cruise_airspeed_mps: e.cruise_airspeed_mps,
            cruise_throttle_frac: e.cruise_throttle_frac,
            engine,
            origin_alt_msl_m,
            spin_down_tau_s: e.spin_down_time_constant_s,
            rpm,
            accel_x_mps2: e.cruise_accel_x_mps2,
            cruise_accel_x_mps2: e.cruise_accel_x_mps2,
            best_glide_pitch_rad: profile.engine_out.best_glide_pitch_deg.to_radians(),
            best_glide_lift_alpha_rad: profile.engine_out.best_glide_lift_alpha_deg.to_radians(),
            prev_yaw_rad: start.heading_rad,
            yaw_rate_radps: 0.0,
            wind: WindSample::default(),
            s: start,
            glider,
        }
    }

    /// Flight-path angle of the steady glide at `v_eas`, bank `bank_rad`.
    fn glide_gamma_rad(&self, v_eas: f64, bank_rad: f64) -> f64 {
        let sink = self.glider.sink_eas_mps(v_eas, bank_rad);
        -(sink / v_eas.max(1.0)).clamp(-0.99, 0.99).asin()
    }

    /// Angle of attack at `v_eas` and load factor `n`, relative to the body's
    /// pitch reference: lift ∝ (α − α₀)·V², so α − α₀ grows as n·(V*/V)²,
    /// anchored at best glide where pitch = γ* + α* (the profile's pitch).
    fn alpha_rad(&self, v_eas: f64, n: f64) -> f64 {
        let vbg = self.glider.best_glide_mps;
        let alpha_bg = self.best_glide_pitch_rad - self.glide_gamma_rad(vbg, 0.0);
        let alpha_0 = alpha_bg - self.best_glide_lift_alpha_rad;
        alpha_0 + self.best_glide_lift_alpha_rad * n * (vbg / v_eas.max(1.0)).powi(2)
    }

    /// Pitch attitude of the steady glide at `v_eas` in bank `bank_rad`.
    fn steady_pitch_rad(&self, v_eas: f64, bank_rad: f64) -> f64 {
        let n = 1.0 / bank_rad.cos().abs().max(0.3);
        self.glide_gamma_rad(v_eas, bank_rad) + self.alpha_rad(v_eas, n) * bank_rad.cos()
    }

    /// The airspeed at which a steady glide holds `pitch_rad`: pitch falls
    /// monotonically with speed, so bisection finds it.
    fn airspeed_for_pitch(&self, pitch_rad: f64, bank_rad: f64) -> f64 {
        let (mut lo, mut hi) = (
            0.5 * self.glider.stall_speed_mps,
            self.glider.max_airspeed_mps,
        );
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if self.steady_pitch_rad(mid, bank_rad) > pitch_rad {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

impl Plant for Builtin {
    fn name(&self) -> &'static str {
        "builtin"
    }

    fn fail_engine(&mut self, thrust_fraction: f64) {
        self.engine_running = false;
        self.thrust_fraction = thrust_fraction.clamp(0.0, 1.0);
    }

    fn restore_engine(&mut self) {
        self.engine_running = true;
        self.thrust_fraction = 1.0;
    }

    fn step(&mut self, d: &Demand, wind: WindSample, dt_s: f64) {
        self.wind = wind;
        // Roll: dead time, then the model's lag.
        self.roll_delay.push_back(d.bank_sp_rad);
        let bank_sp = if self.roll_delay.len() > self.roll_delay_steps {
            self.roll_delay.pop_front().unwrap_or(d.bank_sp_rad)
        } else {
            d.bank_sp_rad
        };
        let v_before = self.s.airspeed_mps;
        let thrust = if self.engine_running {
            1.0
        } else {
            self.thrust_fraction * (d.throttle_frac / self.cruise_throttle_frac).min(2.0)
        };
        if self.engine_running {
            // A healthy engine and the autopilot's TECS: level flight at the
            // cruise speed (or whatever airspeed it is asked for).
            // (It does not climb or descend on the throttle: JSBSim does.)
            let v_sp = match d.pitch {
                PitchDemand::HoldHeight { airspeed_sp_mps }
                | PitchDemand::Speed { airspeed_sp_mps } => airspeed_sp_mps,
                _ => self.cruise_airspeed_mps,
            };
            let input = ModelInput {
                bank_sp_rad: bank_sp,
                airspeed_sp_mps: v_sp,
                flare_climb_mps: Some(0.0),
            };
            model::step(&self.glider, &mut self.s, &input, wind.ne_mps, 0.0, dt_s);
            self.pitch_rad = (self.cruise_accel_x_mps2 / G_MPS2).clamp(-0.5, 0.5).asin();
        } else {
            let v_sp = match d.pitch {
                PitchDemand::Attitude { pitch_sp_rad } => {
                    // The pitch attitude lags the target; the airspeed then
                    // settles where a steady glide holds that pitch.
                    let a = 1.0 - (-dt_s / self.pitch_tau_s).exp();
                    self.pitch_rad += (pitch_sp_rad - self.pitch_rad) * a;
                    self.airspeed_for_pitch(self.pitch_rad, self.s.bank_rad)
                }
                // No thrust to hold height: the nose comes up and the speed
                // bleeds towards the floor the autopilot defends.
                PitchDemand::HoldHeight { airspeed_sp_mps } => airspeed_sp_mps,
                PitchDemand::Glide => self.glider.best_glide_mps,
                PitchDemand::Speed { airspeed_sp_mps } => airspeed_sp_mps,
            };
            let climb_thrust = thrust * self.glider.sink_eas_mps(self.s.airspeed_mps, 0.0);
            let input = ModelInput {
                bank_sp_rad: bank_sp,
                airspeed_sp_mps: v_sp,
                flare_climb_mps: None,
            };
            model::step(
                &self.glider,
                &mut self.s,
                &input,
                wind.ne_mps,
                wind.up_mps + climb_thrust,
                dt_s,
            );
            if !matches!(d.pitch, PitchDemand::Attitude { .. }) {
                // Pitch = flight-path angle + angle of attack (banked: the
                // attack angle tilts with the wings).
                let v_tas = self
                    .glider
                    .tas(self.s.airspeed_mps, self.s.height_m)
                    .max(1.0);
                let gamma = ((self.s.climb_mps - wind.up_mps) / v_tas)
                    .clamp(-0.99, 0.99)
                    .asin();
                let n = 1.0 / self.s.bank_rad.cos().abs().max(0.3);
                self.pitch_rad =
                    gamma + self.alpha_rad(self.s.airspeed_mps, n) * self.s.bank_rad.cos();
            }
        }
        // What an accelerometer reads along the body x axis: the along-track
        // acceleration plus gravity's projection, g·sin θ.
        let dv_dt =
            (self.s.airspeed_mps - v_before) * self.glider.tas_factor(self.s.height_m) / dt_s;
        self.accel_x_mps2 = if self.engine_running {
            self.cruise_accel_x_mps2 + dv_dt
        } else {
            dv_dt + G_MPS2 * self.pitch_rad.sin()
        };
        let density =
            masc::model::atmosphere::density_kgm3(self.origin_alt_msl_m + self.s.height_m);
        let healthy_rpm = self
            .engine
            .rpm_expected(d.throttle_frac, Some(self.s.airspeed_mps), Some(density))
            .0;
        let rpm_target = if self.engine_running {
            healthy_rpm
        } else {
            self.thrust_fraction * healthy_rpm
        };
        let tau = if rpm_target < self.rpm {
            if self.engine_running {
                self.engine.spool_time_constant_s
            } else {
                self.spin_down_tau_s
            }
        } else {
            self.engine.spool_time_constant_s
        };
        self.rpm += (rpm_target - self.rpm) * (1.0 - (-dt_s / tau).exp());
        if self.rpm < 1.0 {
            self.rpm = 0.0;
        }
        self.yaw_rate_radps = wrap_pi(self.s.heading_rad - self.prev_yaw_rad) / dt_s;
        self.prev_yaw_rad = self.s.heading_rad;
    }

    fn truth(&self) -> Truth {
        let s = &self.s;
        Truth {
            t_s: s.t_s,
            north_m: s.north_m,
            east_m: s.east_m,
            height_m: s.height_m,
            vel_ned_mps: [s.vel_ne_mps[0], s.vel_ne_mps[1], -s.climb_mps],
            roll_rad: s.bank_rad,
            pitch_rad: self.pitch_rad,
            yaw_rad: s.heading_rad,
            yaw_rate_radps: self.yaw_rate_radps,
            airspeed_mps: s.airspeed_mps,
            true_airspeed_mps: self.glider.tas(s.airspeed_mps, s.height_m),
            rpm: self.rpm,
            accel_x_mps2: self.accel_x_mps2,
            wind_ne_mps: self.wind.ne_mps,
            wind_up_mps: self.wind.up_mps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sitl() -> AircraftProfile {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        AircraftProfile::load(&root.join("params/aircraft/arduplane-sitl.toml")).unwrap()
    }

    fn start(v: f64) -> GliderState {
        GliderState {
            t_s: 0.0,
            north_m: 0.0,
            east_m: 0.0,
            height_m: 300.0,
            heading_rad: 0.0,
            bank_rad: 0.0,
            airspeed_mps: v,
            climb_mps: 0.0,
            vel_ne_mps: [v, 0.0],
        }
    }

    #[test]
    fn the_profile_pitch_holds_best_glide_and_lower_pitch_flies_faster() {
        // Given the SITL plane gliding engine-out (measured: about −2° pitch
        // at 7.5 m/s, −2° to −4° at 7.6–8.1 m/s),
        let p = sitl();
        let mut b = Builtin::new(&p, start(8.0), 584.0);
        b.fail_engine(0.0);
        let v_bg = b.airspeed_for_pitch(p.engine_out.best_glide_pitch_deg.to_radians(), 0.0);
        assert!(
            (v_bg - p.engine_out.best_glide_airspeed_mps).abs() < 0.05,
            "{v_bg}"
        );
        let v_down = b.airspeed_for_pitch((-6f64).to_radians(), 0.0);
        assert!(v_down > v_bg + 0.5, "nose down, faster: {v_down} vs {v_bg}");
        // when a pitch of −3° is held for a minute,
        let d = Demand {
            bank_sp_rad: 0.0,
            pitch: PitchDemand::Attitude {
                pitch_sp_rad: (-3f64).to_radians(),
            },
            throttle_frac: 1.0,
        };
        let calm = WindSample {
            ne_mps: [0.0, 0.0],
            up_mps: 0.0,
        };
        for _ in 0..3000 {
            b.step(&d, calm, STEP_S);
        }
        // then it glides near best glide at the polar's glide ratio (7.8 m/s
        // lies between the polar's 7.6 → 1.15 and 8.1 → 1.27 m/s sink).
        let t = b.truth();
        let ld = t.vel_ned_mps[0] / t.vel_ned_mps[2];
        assert!((t.airspeed_mps - v_bg).abs() < 0.2, "{}", t.airspeed_mps);
        assert!((6.2..6.8).contains(&ld), "L/D {ld}");
        assert_eq!(t.rpm, 0.0);
        // and the accelerometer reads about g·sin(pitch) (measured in SITL).
        assert!((t.accel_x_mps2 - G_MPS2 * t.pitch_rad.sin()).abs() < 0.05);
    }

    #[test]
    fn roll_follows_after_the_dead_time() {
        let p = sitl();
        let mut b = Builtin::new(&p, start(8.0), 584.0);
        b.fail_engine(0.0);
        let d = Demand {
            bank_sp_rad: 30f64.to_radians(),
            pitch: PitchDemand::Glide,
            throttle_frac: 0.0,
        };
        let calm = WindSample {
            ne_mps: [0.0, 0.0],
            up_mps: 0.0,
        };
        let mut t63 = None;
        for i in 1..=100 {
            b.step(&d, calm, STEP_S);
            if t63.is_none() && b.truth().roll_rad >= 0.63 * 30f64.to_radians() {
                t63 = Some(i as f64 * STEP_S);
            }
        }
        // Measured in SITL: 63 % at 0.7 s.
        let t63 = t63.unwrap();
        assert!((0.55..0.85).contains(&t63), "{t63}");
    }
}
