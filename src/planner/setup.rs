//! Everything the planner and the path follower need, assembled once from the
//! daemon parameters and the aircraft profile (the engine-out model D_j).

use std::borrow::Cow;

use crate::control::ControlConfig;
use crate::guidance::GuidanceConfig;
use crate::model::GliderParams;
use crate::params::daemon::SiteSelection;
use crate::params::{AircraftProfile, DaemonParams};

/// Airspeed after the failure must stay above this multiple of the stall
/// speed for a landing to count (the validation criterion of the project).
pub const MIN_AIRSPEED_OVER_STALL: f64 = 1.1;
/// The rough air's margin on the final's slope never exceeds the top of
/// `guidance.final_slope_margin_frac`'s range: beyond it the S-turns, which
/// fly off what the air does not take, no longer keep the aircraft on the
/// path.
pub const MAX_ROUGH_AIR_MARGIN_FRAC: f64 = crate::params::daemon::FINAL_SLOPE_MARGIN_MAX_FRAC;

#[derive(Debug, Clone)]
pub struct Setup {
    /// The still-air model: the pattern's geometry, the guidance, and the
    /// fast-time flight from the approach on.
    pub glider: GliderParams,
    /// The factor on `glider`'s sink in fast time before the approach
    /// (cruise, loiter) for the air it is in ([`Setup::in_rough_air`]); 1
    /// in still air.
    pub rough_air_sink_factor: f64,
    pub guidance: GuidanceConfig,
    pub control: ControlConfig,
    pub step_s: f64,
    pub max_glide_time_s: f64,
    pub arrival_margin_min_m: f64,
    /// A touchdown beyond this fraction of the runway is not a landing.
    pub touchdown_max_frac: f64,
    pub selection: SiteSelection,
    pub wind_samples: u32,
    /// Track decimation for reports and plots, s.
    pub record_every_s: f64,
    pub min_airspeed_frac_of_stall: f64,
    /// A site is feasible only if its estimated probability of a safe
    /// landing (`SiteEvaluation::safe_probability`) is at least this.
    pub min_safe_probability: f64,
    /// The share of safe sample flights to that probability.
    pub calibration: super::calibration::Calibration,
    /// σ of the vertical air the samples meet on the base and the final,
    /// m/s (0: still air; set by [`Setup::with_vertical_air`]).
    pub vertical_air_sigma_mps: f64,
    /// Largest crab at touchdown (the profile's), rad.
    pub crab_max_rad: f64,
    /// How the ground-level wind at a runway weighs in the ranking.
    pub runway_wind: RunwayWindRule,
}

/// The wind at a runway as a pilot weighs it: limits (a runway beyond one is
/// taken only when no feasible runway is within them) and the seconds of
/// landing time a knot of tail- or crosswind costs in the ranking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunwayWindRule {
    pub crosswind_max_kts: f64,
    pub tailwind_max_kts: f64,
    pub tailwind_weight_s_per_kt: f64,
    pub crosswind_weight_s_per_kt: f64,
    /// Seconds of landing time a unit of probability of a safe landing
    /// below 1 costs (`planner.risk_weight_s`).
    pub risk_weight_s: f64,
}

impl RunwayWindRule {
    /// Whether a runway's ground wind is within the limits (a wind that is
    /// not a number is not): what [`RunwayWindRule::beyond_limits`] says
    /// `None` to, without the words (the planner's per-site flag).
    pub fn within_limits(&self, tailwind_kts: f64, crosswind_kts: f64) -> bool {
        tailwind_kts <= self.tailwind_max_kts && crosswind_kts <= self.crosswind_max_kts
    }

    /// What of a runway's ground wind (tailwind, negative a headwind, and
    /// crosswind, kt) is beyond the limits, said; `None` within them. A
    /// wind that is not a number is beyond them (nothing is known).
    pub fn beyond_limits(&self, tailwind_kts: f64, crosswind_kts: f64) -> Option<String> {
        let mut over = Vec::new();
        if tailwind_kts.is_nan() || tailwind_kts > self.tailwind_max_kts {
            over.push(format!(
                "tailwind {tailwind_kts:.1} kt beyond the {} kt limit",
                self.tailwind_max_kts
            ));
        }
        if crosswind_kts.is_nan() || crosswind_kts > self.crosswind_max_kts {
            over.push(format!(
                "crosswind {crosswind_kts:.1} kt beyond the {} kt limit",
                self.crosswind_max_kts
            ));
        }
        (!over.is_empty()).then(|| over.join(", "))
    }
}

impl Setup {
    /// The engine-out setup. The envelope is the tighter of the daemon's and
    /// the profile's; the airspeed floor is the higher of the profile's
    /// minimum controllable airspeed and the daemon's multiple of stall.
    pub fn engine_out(p: &DaemonParams, profile: &AircraftProfile, origin_alt_msl_m: f64) -> Self {
        let bank_max_rad = p
            .envelope
            .bank_max_deg
            .min(profile.envelope.bank_max_deg)
            .to_radians();
        let mut glider = GliderParams::engine_out(profile, bank_max_rad, origin_alt_msl_m);
        glider.min_airspeed_mps = glider
            .min_airspeed_mps
            .max(p.envelope.min_airspeed_over_stall_frac * profile.engine_out.stall_speed_mps);
        glider.touchdown_airspeed_mps = glider.touchdown_airspeed_mps.max(glider.min_airspeed_mps);
        let pitch_min_rad = p
            .envelope
            .pitch_min_deg
            .max(profile.envelope.pitch_min_deg)
            .to_radians();
        let pitch_max_rad = p
            .envelope
            .pitch_max_deg
            .min(profile.envelope.pitch_max_deg)
            .to_radians();
        Self {
            guidance: GuidanceConfig {
                lookahead_m: p.guidance.lookahead_m,
                loiter_lead_rad: p.guidance.loiter_lead_angle_deg.to_radians(),
                hysteresis_m: p.guidance.phase_hysteresis_m,
                final_length_turn_radii: p.guidance.final_length_turn_radii,
                touchdown_frac: p.guidance.touchdown_frac,
                final_slope_margin_frac: p.guidance.final_slope_margin_frac,
                s_turn_max_rad: p.guidance.s_turn_max_deg.to_radians(),
                s_turn_wide_max_rad: p.guidance.s_turn_wide_max_deg.to_radians(),
            },
            control: ControlConfig {
                course_kp: p.control.course_kp_rad_per_rad,
                course_ki: p.control.course_ki_rad_per_rad_s,
                speed_kp: p.control.speed_kp_rad_per_mps,
                speed_ki: p.control.speed_ki_rad_per_mps_s,
                alpha: p.control.antiwindup_alpha,
                bank_max_rad: glider.bank_max_rad,
                pitch_min_rad,
                pitch_max_rad,
                glide_pitch_rad: profile.engine_out.best_glide_pitch_deg.to_radians(),
                flare_pitch_rad: profile.flare.flare_pitch_deg.to_radians(),
                holdoff_pitch_rad: profile
                    .flare
                    .holdoff_pitch_deg
                    .unwrap_or(profile.flare.flare_pitch_deg)
                    .to_radians(),
                holdoff_airspeed_mps: profile.flare.holdoff_airspeed_over_stall
                    * profile.engine_out.stall_speed_mps,
                stall_speed_mps: glider.stall_speed_mps,
                roll_time_constant_s: profile.dynamics.roll_time_constant_s,
            },
            glider,
            rough_air_sink_factor: 1.0,
            step_s: p.planner.step_s,
            max_glide_time_s: p.planner.max_glide_time_s,
            arrival_margin_min_m: p.planner.arrival_margin_min_m,
            touchdown_max_frac: p.planner.touchdown_max_frac,
            selection: p.planner.selection,
            wind_samples: p.planner.wind_samples,
            record_every_s: 1.0,
            min_airspeed_frac_of_stall: MIN_AIRSPEED_OVER_STALL,
            min_safe_probability: p.planner.min_safe_probability,
            calibration: p
                .planner
                .calibration()
                .expect("validated when the parameter file was loaded (params::daemon)"),
            vertical_air_sigma_mps: 0.0,
            crab_max_rad: profile.touchdown.crab_max_deg.to_radians(),
            runway_wind: RunwayWindRule {
                crosswind_max_kts: profile.touchdown.crosswind_max_kts,
                tailwind_max_kts: profile.touchdown.tailwind_max_kts,
                tailwind_weight_s_per_kt: p.planner.tailwind_weight_s_per_kt,
                crosswind_weight_s_per_kt: p.planner.crosswind_weight_s_per_kt,
                risk_weight_s: p.planner.risk_weight_s,
            },
        }
    }

    /// This setup for air that raises the still-air sink by `sink_factor`
    /// (`executive::roughness`) in the cruise and the loiter, where that was
    /// measured (480 s glides at altitude on JSBSim). Not in the approach:
    /// there the live guidance reads the height actually lost on the
    /// downwind leg, and a raised sink on the final as well turned the base
    /// too early — measured on JSBSim, weather 1 of the paper touched down
    /// 510 m along instead of 301 with the factor everywhere.
    pub fn in_rough_air(mut self, sink_factor: f64) -> Self {
        if sink_factor.is_finite() && sink_factor > 0.0 {
            self.rough_air_sink_factor = sink_factor;
        }
        self
    }

    /// This setup for air of roughness `sigma_mps` (`executive::roughness`):
    /// the vertical air of the samples the probability of a safe landing is
    /// estimated from has σ `vertical_per_mps` per m/s of it
    /// (`planner.vertical_air_per_roughness`), and at least `floor_mps`
    /// (`planner.vertical_air_min_mps`: the slow vertical motion of the air
    /// near the ground, which a glide's airspeed hardly shows — JSBSim's
    /// Milspec turbulence at 8 % moved the air down by 1 m/s over a 90 s
    /// final while this measure read 0.07 m/s).
    pub fn with_vertical_air(
        mut self,
        sigma_mps: Option<f64>,
        vertical_per_mps: f64,
        floor_mps: f64,
    ) -> Self {
        let sigma = sigma_mps.filter(|s| s.is_finite()).map_or(0.0, |s| {
            s.clamp(0.0, crate::executive::roughness::SIGMA_MAX_MPS)
        });
        self.vertical_air_sigma_mps = (vertical_per_mps.max(0.0) * sigma).max(floor_mps.max(0.0));
        self
    }

    /// This setup with the final's slope margin at least `sigmas` σ of the
    /// vertical air ([`Setup::with_vertical_air`]) as a share of the glide's
    /// sink, up to [`MAX_ROUGH_AIR_MARGIN_FRAC`]: in rough air the final
    /// begins higher. Why: the vertical air cannot be foreseen (JSBSim's
    /// Milspec: the mean of the last 60 s and of the next 90 s correlate by
    /// −0.08…0.13), only sized, and the S-turns keep the margin on board for
    /// as long as the air does not take it; over a 90 s final the mean
    /// vertical air had σ 0.26 / 0.64 / 1.16 m/s at turbulence 0–10 /
    /// 10–20 / ≥ 20 % (40 flights), against a glide sinking 3.7. Call it
    /// after [`Setup::with_vertical_air`], whose σ it sizes from.
    pub fn with_margin_for_vertical_air(mut self, sigmas: f64) -> Self {
        let sink_mps = self.glider.sink_eas_mps(self.glider.best_glide_mps, 0.0);
        if sink_mps > 0.0 && sigmas.is_finite() {
            let m = (sigmas.max(0.0) * self.vertical_air_sigma_mps / sink_mps)
                .min(MAX_ROUGH_AIR_MARGIN_FRAC);
            let g = &mut self.guidance;
            g.final_slope_margin_frac = g.final_slope_margin_frac.max(m);
        }
        self
    }

    /// The model of the cruise and the loiter: `glider` in this air (itself
    /// in still air, without a copy: every fast-time flight asks for it).
    pub fn cruise_glider(&self) -> Cow<'_, GliderParams> {
        if self.rough_air_sink_factor == 1.0 {
            return Cow::Borrowed(&self.glider);
        }
        let mut g = self.glider.clone();
        g.polar = g.polar.with_sink_factor(self.rough_air_sink_factor);
        Cow::Owned(g)
    }
}

/// The shipped `params/masc.toml` and its aircraft profile, for the unit
/// tests.
#[cfg(test)]
pub(crate) fn shipped_files() -> (DaemonParams, AircraftProfile) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = DaemonParams::load(&root.join("params/masc.toml"), &[]).expect("params/masc.toml");
    let profile = AircraftProfile::load(&p.aircraft_path()).expect("its aircraft profile");
    (p, profile)
}

/// The setup of the shipped files ([`shipped_files`]), at sea level: what
/// the unit tests plan and fly with.
#[cfg(test)]
pub(crate) fn shipped() -> Setup {
    let (p, profile) = shipped_files();
    Setup::engine_out(&p, &profile, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rough_air_plans_a_higher_final_up_to_the_cap_and_still_air_keeps_the_fixed_margin() {
        // Given the shipped setup (a 30 % margin on the final's slope, the
        // vertical air at least 0.5 m/s, 0.7 m/s per m/s of roughness),
        let base = shipped();
        let fixed = base.guidance.final_slope_margin_frac;
        let sink = base.glider.sink_eas_mps(base.glider.best_glide_mps, 0.0);
        let margin = |roughness_mps: Option<f64>| {
            base.clone()
                .with_vertical_air(roughness_mps, 0.7, 0.5)
                .with_margin_for_vertical_air(2.0)
                .guidance
                .final_slope_margin_frac
        };
        // when the air is still or smooth (2σ of the 0.5 m/s floor is 27 %
        // of a 3.7 m/s sink), the fixed margin stands;
        assert!(2.0 * 0.5 / sink < fixed);
        assert_eq!(margin(None), fixed);
        assert_eq!(margin(Some(0.3)), fixed);
        // when it is rough (1.0 m/s: σ 0.7 m/s), 2σ of it as a share of the
        // sink;
        let rough = margin(Some(1.0));
        assert!((rough - 2.0 * 0.7 / sink).abs() < 1e-9, "{rough}");
        assert!(rough > fixed);
        // and never past the cap, however rough; 0 σ is the fixed margin.
        assert_eq!(margin(Some(3.0)), MAX_ROUGH_AIR_MARGIN_FRAC);
        let none = base
            .with_vertical_air(Some(3.0), 0.7, 0.5)
            .with_margin_for_vertical_air(0.0);
        assert_eq!(none.guidance.final_slope_margin_frac, fixed);
    }
}
