//! Aircraft profiles (`params/aircraft/<name>.toml`): the nominal and the
//! engine-out models the monitor switches between (the paper's fault models
//! D_j), the safe envelope (its eq. 4) and the flare.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::check::{Checker, ParamError};
use super::load_toml;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftProfile {
    /// Free text for logs and reports.
    pub name: String,
    pub mass_kg: f64,
    pub engine: EngineModel,
    pub engine_out: GlideModel,
    pub envelope: AircraftEnvelope,
    pub dynamics: Dynamics,
    pub flare: Flare,
    pub touchdown: TouchdownLimits,
    #[serde(skip)]
    pub source: PathBuf,
}

/// What a running engine looks like, for the monitor's "what should the
/// throttle give" comparison.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineModel {
    pub cruise_airspeed_mps: f64,
    /// Throttle in level cruise at that airspeed, 0–1.
    pub cruise_throttle_frac: f64,
    pub idle_rpm: f64,
    pub full_throttle_rpm: f64,
    /// Body-x specific force in level cruise, m/s² (small, positive or negative).
    pub cruise_accel_x_mps2: f64,
    /// Time constant of the RPM decay after a failure (the bridge's plant).
    pub spin_down_time_constant_s: f64,
}

/// The engine-out glide: best-glide speed and either a constant glide ratio
/// or a polar (sink against airspeed, wings level).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlideModel {
    pub best_glide_airspeed_mps: f64,
    pub glide_ratio: f64,
    /// Optional polar: airspeeds, ascending, m/s (calibrated/equivalent).
    #[serde(default)]
    pub polar_airspeed_mps: Vec<f64>,
    /// Sink rates at those airspeeds, m/s, positive down.
    #[serde(default)]
    pub polar_sink_mps: Vec<f64>,
    pub stall_speed_mps: f64,
    /// Pitch attitude at best glide, wings level: the pitch loop's feed-forward.
    pub best_glide_pitch_deg: f64,
    /// Angle of attack above zero lift at best glide (C_L / C_Lα): how pitch
    /// attitude maps to airspeed in the bridge's built-in plant.
    pub best_glide_lift_alpha_deg: f64,
    /// Lowest airspeed the autopilot can still hold; defaults to the stall speed.
    pub min_controllable_airspeed_mps: Option<f64>,
    /// Extra sink in turbulence, % of the polar's per m/s of the airspeed's
    /// 1 s roughness (`executive::roughness`); absent = 0, not measured.
    pub turbulence_sink_pct_per_mps: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftEnvelope {
    pub bank_max_deg: f64,
    pub pitch_min_deg: f64,
    pub pitch_max_deg: f64,
    pub roll_rate_max_degps: f64,
    pub airspeed_max_mps: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dynamics {
    /// First-order lag of bank behind the commanded bank.
    pub roll_time_constant_s: f64,
    /// Lag of airspeed behind its target under the autopilot's pitch loop.
    pub airspeed_time_constant_s: f64,
    /// Turn radius the guidance plans with, at best glide.
    pub turn_radius_m: f64,
    /// Dead time before the bank starts to follow a new target (the
    /// bridge's plant; the planner folds it into the lag).
    pub roll_dead_time_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flare {
    pub flare_height_m: f64,
    pub flare_pitch_deg: f64,
    pub touchdown_airspeed_mps: f64,
}

/// What the airframe survives at touchdown (the bridge's "crashed" test).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TouchdownLimits {
    pub sink_max_mps: f64,
    pub bank_max_deg: f64,
    pub pitch_min_deg: f64,
    /// Largest crab (nose against the runway) at contact: the planner calls a
    /// runway whose crosswind needs more infeasible.
    pub crab_max_deg: f64,
}

impl AircraftProfile {
    /// Loads and validates a profile.
    ///
    /// # Errors
    /// Unreadable file, unknown key, wrong type, or a value out of range.
    pub fn load(file: &Path) -> Result<Self, ParamError> {
        let mut profile: AircraftProfile = load_toml(file)?;
        profile.source = file.to_path_buf();
        profile.validate()?;
        Ok(profile)
    }

    /// Lowest airspeed the autopilot can hold in the glide.
    pub fn min_controllable_airspeed_mps(&self) -> f64 {
        self.engine_out
            .min_controllable_airspeed_mps
            .unwrap_or(self.engine_out.stall_speed_mps)
    }

    fn validate(&self) -> Result<(), ParamError> {
        let mut c = Checker::new(&self.source);
        c.range("mass_kg", self.mass_kg, "kg", 0.1, 20_000.0);
        let en = &self.engine;
        c.range(
            "engine.cruise_airspeed_mps",
            en.cruise_airspeed_mps,
            "m/s",
            3.0,
            150.0,
        );
        c.range("engine.idle_rpm", en.idle_rpm, "rpm", 0.0, 30_000.0);
        c.range(
            "engine.full_throttle_rpm",
            en.full_throttle_rpm,
            "rpm",
            100.0,
            60_000.0,
        );
        if en.full_throttle_rpm <= en.idle_rpm {
            c.invalid(
                "engine.full_throttle_rpm",
                en.full_throttle_rpm,
                format!("must exceed engine.idle_rpm ({} rpm)", en.idle_rpm),
            );
        }
        c.range(
            "engine.cruise_accel_x_mps2",
            en.cruise_accel_x_mps2,
            "m/s2",
            -3.0,
            3.0,
        );

        c.range(
            "engine.spin_down_time_constant_s",
            en.spin_down_time_constant_s,
            "s",
            0.02,
            30.0,
        );

        let g = &self.engine_out;
        c.range(
            "engine_out.best_glide_lift_alpha_deg",
            g.best_glide_lift_alpha_deg,
            "deg",
            1.0,
            25.0,
        );
        c.range(
            "engine_out.best_glide_airspeed_mps",
            g.best_glide_airspeed_mps,
            "m/s",
            3.0,
            120.0,
        );
        c.range("engine_out.glide_ratio", g.glide_ratio, "", 1.5, 60.0);
        c.range(
            "engine_out.stall_speed_mps",
            g.stall_speed_mps,
            "m/s",
            2.0,
            100.0,
        );
        if let Some(v) = g.min_controllable_airspeed_mps {
            c.range(
                "engine_out.min_controllable_airspeed_mps",
                v,
                "m/s",
                2.0,
                100.0,
            );
        }
        if let Some(v) = g.turbulence_sink_pct_per_mps {
            c.range(
                "engine_out.turbulence_sink_pct_per_mps",
                v,
                "%/(m/s)",
                0.0,
                20.0,
            );
        }
        if g.best_glide_airspeed_mps <= self.min_controllable_airspeed_mps() {
            c.invalid(
                "engine_out.best_glide_airspeed_mps",
                g.best_glide_airspeed_mps,
                format!(
                    "must exceed the minimum controllable airspeed ({} m/s)",
                    self.min_controllable_airspeed_mps()
                ),
            );
        }
        if g.polar_airspeed_mps.len() != g.polar_sink_mps.len() {
            c.invalid(
                "engine_out.polar_sink_mps",
                format!("{} values", g.polar_sink_mps.len()),
                format!(
                    "needs one sink rate per airspeed in engine_out.polar_airspeed_mps ({} values)",
                    g.polar_airspeed_mps.len()
                ),
            );
        } else if !g.polar_airspeed_mps.is_empty() {
            if g.polar_airspeed_mps.len() < 2 {
                c.invalid(
                    "engine_out.polar_airspeed_mps",
                    "1 value",
                    "a polar needs at least 2 points",
                );
            }
            for (i, v) in g.polar_airspeed_mps.iter().enumerate() {
                c.range(
                    &format!("engine_out.polar_airspeed_mps[{i}]"),
                    *v,
                    "m/s",
                    2.0,
                    150.0,
                );
            }
            for (i, v) in g.polar_sink_mps.iter().enumerate() {
                c.range(
                    &format!("engine_out.polar_sink_mps[{i}]"),
                    *v,
                    "m/s",
                    0.1,
                    30.0,
                );
            }
            if g.polar_airspeed_mps.windows(2).any(|w| w[1] <= w[0]) {
                c.invalid(
                    "engine_out.polar_airspeed_mps",
                    format!("{:?}", g.polar_airspeed_mps),
                    "airspeeds must be strictly ascending",
                );
            }
        }

        let e = &self.envelope;
        c.range("envelope.bank_max_deg", e.bank_max_deg, "deg", 5.0, 75.0);
        c.range("envelope.pitch_min_deg", e.pitch_min_deg, "deg", -60.0, 0.0);
        // Negative allowed: a nose-heavy model may hold nothing above −2°.
        c.range(
            "envelope.pitch_max_deg",
            e.pitch_max_deg,
            "deg",
            -20.0,
            45.0,
        );
        if e.pitch_max_deg <= e.pitch_min_deg {
            c.invalid(
                "envelope.pitch_max_deg",
                e.pitch_max_deg,
                format!(
                    "must exceed envelope.pitch_min_deg ({} deg)",
                    e.pitch_min_deg
                ),
            );
        }
        c.range(
            "envelope.roll_rate_max_degps",
            e.roll_rate_max_degps,
            "deg/s",
            1.0,
            360.0,
        );
        c.range(
            "envelope.airspeed_max_mps",
            e.airspeed_max_mps,
            "m/s",
            3.0,
            300.0,
        );
        if e.airspeed_max_mps <= g.best_glide_airspeed_mps {
            c.invalid(
                "envelope.airspeed_max_mps",
                e.airspeed_max_mps,
                format!(
                    "must exceed engine_out.best_glide_airspeed_mps ({} m/s)",
                    g.best_glide_airspeed_mps
                ),
            );
        }

        let d = &self.dynamics;
        c.range(
            "dynamics.roll_time_constant_s",
            d.roll_time_constant_s,
            "s",
            0.05,
            10.0,
        );
        c.range(
            "dynamics.airspeed_time_constant_s",
            d.airspeed_time_constant_s,
            "s",
            0.1,
            60.0,
        );
        c.range("dynamics.turn_radius_m", d.turn_radius_m, "m", 5.0, 5000.0);
        c.range(
            "dynamics.roll_dead_time_s",
            d.roll_dead_time_s,
            "s",
            0.0,
            1.0,
        );
        if d.roll_dead_time_s >= d.roll_time_constant_s {
            c.invalid(
                "dynamics.roll_dead_time_s",
                d.roll_dead_time_s,
                format!(
                    "must be below dynamics.roll_time_constant_s ({} s), which includes it",
                    d.roll_time_constant_s
                ),
            );
        }

        let f = &self.flare;
        c.range("flare.flare_height_m", f.flare_height_m, "m", 0.5, 50.0);
        c.range(
            "flare.flare_pitch_deg",
            f.flare_pitch_deg,
            "deg",
            -10.0,
            20.0,
        );
        c.range(
            "flare.touchdown_airspeed_mps",
            f.touchdown_airspeed_mps,
            "m/s",
            2.0,
            100.0,
        );

        let t = &self.touchdown;
        c.range("touchdown.sink_max_mps", t.sink_max_mps, "m/s", 0.1, 10.0);
        c.range("touchdown.bank_max_deg", t.bank_max_deg, "deg", 1.0, 45.0);
        c.range("touchdown.crab_max_deg", t.crab_max_deg, "deg", 1.0, 90.0);
        c.range(
            "touchdown.pitch_min_deg",
            t.pitch_min_deg,
            "deg",
            -45.0,
            0.0,
        );
        c.finish()
    }
}
