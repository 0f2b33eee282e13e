//! The planning model: a 3-DOF point-mass glider over the local tangent
//! plane (../shared/DESIGN.md, "The models"). The planner flies it in fast
//! time; `masc sim` and the bridge's built-in backend fly it as the plant.
//!
//! States: north, east, height, heading ψ (of the air velocity), bank φ,
//! equivalent airspeed V. Bank follows its target with a first-order lag;
//! ψ̇ = g·tan φ / V_true; airspeed follows its target with a lag (the
//! autopilot's pitch loop); sink comes from the polar, raised in a turn by the
//! load factor (sink ∝ n^1.5, n = 1/cos φ), and energy traded when the
//! airspeed changes; ground velocity = air velocity + wind.

pub mod atmosphere;
pub mod weather;

use nalgebra::Vector2;
use serde::Serialize;

use crate::params::aircraft::AircraftProfile;
use crate::units::{wrap_pi, G_MPS2};

/// Sink against equivalent airspeed, wings level, sea-level density.
#[derive(Debug, Clone)]
pub struct Polar {
    airspeed_mps: Vec<f64>,
    sink_mps: Vec<f64>,
    best_glide_mps: f64,
    glide_ratio: f64,
}

impl Polar {
    /// From measured points where the profile has them, else from the glide
    /// ratio and best-glide speed with the classic parabolic drag polar.
    pub fn new(
        best_glide_mps: f64,
        glide_ratio: f64,
        airspeed_mps: &[f64],
        sink_mps: &[f64],
    ) -> Self {
        Self {
            airspeed_mps: airspeed_mps.to_vec(),
            sink_mps: sink_mps.to_vec(),
            best_glide_mps,
            glide_ratio,
        }
    }

    /// Parabolic drag polar: minimum drag at V*, where L/D = E; sink(V) =
    /// V*/(2E)·((V/V*)³ + V*/V).
    fn analytic(&self, v: f64) -> f64 {
        let r = v / self.best_glide_mps;
        self.best_glide_mps / (2.0 * self.glide_ratio) * (r * r * r + 1.0 / r)
    }

    /// Wings-level sink at equivalent airspeed `v_eas`, m/s (positive down,
    /// equivalent units: multiply by √(ρ0/ρ) for the true sink).
    pub fn sink_mps(&self, v_eas: f64) -> f64 {
        let v = v_eas.max(1.0);
        let (vs, ss) = (&self.airspeed_mps, &self.sink_mps);
        if vs.len() < 2 {
            return self.analytic(v);
        }
        let last = vs.len() - 1;
        if v <= vs[0] {
            return ss[0] * self.analytic(v) / self.analytic(vs[0]);
        }
        if v >= vs[last] {
            return ss[last] * self.analytic(v) / self.analytic(vs[last]);
        }
        let i = vs
            .partition_point(|x| *x <= v)
            .saturating_sub(1)
            .min(last - 1);
        let f = (v - vs[i]) / (vs[i + 1] - vs[i]);
        ss[i] + f * (ss[i + 1] - ss[i])
    }

    /// Still-air glide ratio at `v_eas`, wings level.
    pub fn glide_ratio_at(&self, v_eas: f64) -> f64 {
        v_eas / self.sink_mps(v_eas)
    }

    /// This polar with every sink multiplied by `factor` (≥ 1 in turbulence):
    /// the measured points scaled and the glide ratio divided, so the
    /// analytic extension outside them scales the same way.
    pub fn with_sink_factor(&self, factor: f64) -> Self {
        let f = if factor.is_finite() && factor > 0.0 {
            factor
        } else {
            1.0
        };
        Self {
            airspeed_mps: self.airspeed_mps.clone(),
            sink_mps: self.sink_mps.iter().map(|s| s * f).collect(),
            best_glide_mps: self.best_glide_mps,
            glide_ratio: self.glide_ratio / f,
        }
    }
}

/// Everything the model needs from the aircraft profile.
#[derive(Debug, Clone)]
pub struct GliderParams {
    pub polar: Polar,
    pub best_glide_mps: f64,
    pub min_airspeed_mps: f64,
    pub max_airspeed_mps: f64,
    pub stall_speed_mps: f64,
    pub bank_max_rad: f64,
    pub roll_rate_max_radps: f64,
    pub roll_time_constant_s: f64,
    pub airspeed_time_constant_s: f64,
    pub turn_radius_m: f64,
    pub flare_height_m: f64,
    /// Height of the reported position above the wheels on the ground, m
    /// (`flare.ground_clearance_m`): the runway's height plus this is
    /// where the wheels touch.
    pub ground_clearance_m: f64,
    pub touchdown_airspeed_mps: f64,
    /// Mean sea level altitude of the local frame's height 0 (for density).
    pub origin_alt_msl_m: f64,
    /// √(ρ0/ρ) every [`TAS_TABLE_STEP_M`] from [`TAS_TABLE_MIN_M`] MSL: the
    /// planner asks for it twice a step, and `powf` was a seventh of its time.
    tas_table: std::sync::Arc<[f64]>,
}

/// Height step of the true-airspeed table, m (interpolation error < 2e-6, relative).
pub const TAS_TABLE_STEP_M: f64 = 50.0;
/// Lowest altitude in the table, m MSL; the top is the tropopause (11 km).
pub const TAS_TABLE_MIN_M: f64 = -1000.0;

fn tas_table() -> std::sync::Arc<[f64]> {
    let n = ((11_000.0 - TAS_TABLE_MIN_M) / TAS_TABLE_STEP_M) as usize + 1;
    (0..n)
        .map(|i| {
            1.0 / atmosphere::density_ratio(TAS_TABLE_MIN_M + i as f64 * TAS_TABLE_STEP_M).sqrt()
        })
        .collect()
}

impl GliderParams {
    /// The engine-out model of `profile`, with the bank limit `bank_max_rad`
    /// (the tighter of profile and daemon envelopes).
    pub fn engine_out(profile: &AircraftProfile, bank_max_rad: f64, origin_alt_msl_m: f64) -> Self {
        let g = &profile.engine_out;
        Self {
            polar: Polar::new(
                g.best_glide_airspeed_mps,
                g.glide_ratio,
                &g.polar_airspeed_mps,
                &g.polar_sink_mps,
            ),
            best_glide_mps: g.best_glide_airspeed_mps,
            min_airspeed_mps: profile.min_controllable_airspeed_mps(),
            max_airspeed_mps: profile.envelope.airspeed_max_mps,
            stall_speed_mps: g.stall_speed_mps,
            bank_max_rad: bank_max_rad.min(profile.envelope.bank_max_deg.to_radians()),
            roll_rate_max_radps: profile.envelope.roll_rate_max_degps.to_radians(),
            roll_time_constant_s: profile.dynamics.roll_time_constant_s,
            airspeed_time_constant_s: profile.dynamics.airspeed_time_constant_s,
            turn_radius_m: profile.dynamics.turn_radius_m,
            flare_height_m: profile.flare.flare_height_m,
            ground_clearance_m: profile.flare.ground_clearance_m,
            touchdown_airspeed_mps: profile.flare.touchdown_airspeed_mps,
            origin_alt_msl_m,
            tas_table: tas_table(),
        }
    }

    /// True over equivalent airspeed, √(ρ0/ρ), at local height `height_m`.
    pub fn tas_factor(&self, height_m: f64) -> f64 {
        let x = (self.origin_alt_msl_m + height_m - TAS_TABLE_MIN_M) / TAS_TABLE_STEP_M;
        let last = self.tas_table.len() - 1;
        if x.is_nan() || x < 0.0 {
            return self.tas_table[0];
        }
        let i = (x as usize).min(last - 1);
        let f = (x - i as f64).min(1.0);
        self.tas_table[i] + f * (self.tas_table[i + 1] - self.tas_table[i])
    }

    /// True airspeed for an equivalent airspeed at local height `height_m`.
    pub fn tas(&self, v_eas: f64, height_m: f64) -> f64 {
        v_eas * self.tas_factor(height_m)
    }

    /// Equivalent sink rate at `v_eas` and bank `bank_rad`: the polar raised
    /// by the load factor, n^1.5 with n = 1/cos φ.
    pub fn sink_eas_mps(&self, v_eas: f64, bank_rad: f64) -> f64 {
        if bank_rad == 0.0 {
            // n = 1 exactly: the same value without a cosine (wings-level
            // sinks are asked for on every guidance step).
            return self.polar.sink_mps(v_eas);
        }
        self.sink_eas_at_cos(v_eas, bank_rad.cos())
    }

    /// [`GliderParams::sink_eas_mps`] with the bank's cosine at hand (the
    /// model step has it); the load factor is capped at 5 g.
    fn sink_eas_at_cos(&self, v_eas: f64, cos_bank: f64) -> f64 {
        let n = 1.0 / cos_bank.abs().max(0.2);
        self.polar.sink_mps(v_eas) * (n * n.sqrt())
    }

    /// True sink rate at `v_eas`, bank `bank_rad`, height `height_m`.
    pub fn sink_tas_mps(&self, v_eas: f64, bank_rad: f64, height_m: f64) -> f64 {
        self.sink_eas_mps(v_eas, bank_rad) * self.tas_factor(height_m)
    }

    /// The lag factors of one step of `dt_s`, computed once per step size.
    pub fn factors(&self, dt_s: f64) -> StepFactors {
        StepFactors {
            dt_s,
            roll_lag: 1.0 - (-dt_s / self.roll_time_constant_s).exp(),
            airspeed_lag: 1.0 - (-dt_s / self.airspeed_time_constant_s).exp(),
        }
    }
}

/// Exact discretisation of the first-order lags for one step size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFactors {
    pub dt_s: f64,
    roll_lag: f64,
    airspeed_lag: f64,
}

/// The glider's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GliderState {
    pub t_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    /// Above the local origin.
    pub height_m: f64,
    /// Direction of the air velocity, true, (−π, π].
    pub heading_rad: f64,
    pub bank_rad: f64,
    /// Equivalent airspeed.
    pub airspeed_mps: f64,
    /// Last step's vertical speed, m/s, positive up.
    pub climb_mps: f64,
    /// Last step's ground velocity (north, east), m/s.
    pub vel_ne_mps: [f64; 2],
}

impl GliderState {
    pub fn pos_ne_m(&self) -> Vector2<f64> {
        Vector2::new(self.north_m, self.east_m)
    }

    /// Course over ground, from the last step's ground velocity.
    pub fn course_rad(&self) -> f64 {
        let [n, e] = self.vel_ne_mps;
        // Below 0.1 m/s over the ground, squared: no hypot in the hot loop.
        if n * n + e * e < 0.01 {
            self.heading_rad
        } else {
            e.atan2(n)
        }
    }

    pub fn groundspeed_mps(&self) -> f64 {
        self.vel_ne_mps[0].hypot(self.vel_ne_mps[1])
    }
}

/// What the autopilot is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelInput {
    pub bank_sp_rad: f64,
    pub airspeed_sp_mps: f64,
    /// In the flare the vertical speed is set by the flare law
    /// ([`flare_climb_mps`]) instead of by the polar.
    pub flare_climb_mps: Option<f64>,
}

/// Advances the glider by `dt_s` in the wind `wind_ne_mps` (air-mass
/// velocity, north/east) with vertical air motion `wind_up_mps`.
pub fn step(
    p: &GliderParams,
    s: &mut GliderState,
    u: &ModelInput,
    wind_ne_mps: [f64; 2],
    wind_up_mps: f64,
    dt_s: f64,
) {
    step_with(p, &p.factors(dt_s), s, u, wind_ne_mps, wind_up_mps);
}

/// [`step`] with the lag factors computed beforehand (the planner's loop).
pub fn step_with(
    p: &GliderParams,
    f: &StepFactors,
    s: &mut GliderState,
    u: &ModelInput,
    wind_ne_mps: [f64; 2],
    wind_up_mps: f64,
) {
    let dt_s = f.dt_s;
    // Bank: first-order lag towards the (clamped) target, rate limited.
    let bank_sp = u.bank_sp_rad.clamp(-p.bank_max_rad, p.bank_max_rad);
    let max_dbank = p.roll_rate_max_radps * dt_s;
    s.bank_rad += ((bank_sp - s.bank_rad) * f.roll_lag).clamp(-max_dbank, max_dbank);

    // Airspeed: the autopilot's pitch loop, as a lag.
    let v_sp = u
        .airspeed_sp_mps
        .clamp(p.stall_speed_mps, p.max_airspeed_mps);
    let v_old = s.airspeed_mps.max(1.0);
    s.airspeed_mps += (v_sp - s.airspeed_mps) * f.airspeed_lag;
    let v = s.airspeed_mps.max(1.0);

    let k_tas = p.tas_factor(s.height_m);
    let v_tas = v * k_tas;
    // One sine and cosine of the bank for the sink and the turn rate.
    let (sin_bank, cos_bank) = s.bank_rad.sin_cos();
    let climb_air = match u.flare_climb_mps {
        Some(climb) => climb,
        None => {
            // Energy: slowing down buys height (V·dV/g), speeding up costs it.
            let dv_tas = (v - v_old) * k_tas;
            -p.sink_eas_at_cos(v, cos_bank) * k_tas - v_tas * dv_tas / (G_MPS2 * dt_s)
        }
    };
    // ψ̇ = g tan φ / V (coordinated turn).
    s.heading_rad = wrap_pi(s.heading_rad + G_MPS2 * (sin_bank / cos_bank) / v_tas * dt_s);
    let v_h = (v_tas * v_tas - climb_air * climb_air).max(0.0).sqrt();
    let (sin_h, cos_h) = s.heading_rad.sin_cos();
    let vn = v_h * cos_h + wind_ne_mps[0];
    let ve = v_h * sin_h + wind_ne_mps[1];
    s.north_m += vn * dt_s;
    s.east_m += ve * dt_s;
    s.climb_mps = climb_air + wind_up_mps;
    s.height_m += s.climb_mps * dt_s;
    s.vel_ne_mps = [vn, ve];
    s.t_s += dt_s;
}

/// Vertical speed of the exponential flare at `height_agl_m` above the
/// runway: ḣ = −(h/τ + sink_td), τ chosen so that at the flare height it
/// matches the glide sink `sink_glide_mps`.
pub fn flare_climb_mps(
    height_agl_m: f64,
    flare_height_m: f64,
    sink_glide_mps: f64,
    sink_touchdown_mps: f64,
) -> f64 {
    let tau_s = flare_height_m / (sink_glide_mps - sink_touchdown_mps).max(0.3);
    -(height_agl_m.max(0.0) / tau_s + sink_touchdown_mps)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cessna() -> GliderParams {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/aircraft/cessna172.toml");
        let profile = AircraftProfile::load(&path).expect("profile");
        GliderParams::engine_out(&profile, 30f64.to_radians(), 0.0)
    }

    fn level(height_m: f64, v: f64) -> GliderState {
        GliderState {
            t_s: 0.0,
            north_m: 0.0,
            east_m: 0.0,
            height_m,
            heading_rad: 0.0,
            bank_rad: 0.0,
            airspeed_mps: v,
            climb_mps: 0.0,
            vel_ne_mps: [v, 0.0],
        }
    }

    #[test]
    fn the_tas_table_matches_the_atmosphere() {
        let p = cessna();
        for h in [-999.0, -10.0, 0.0, 137.0, 1234.5, 3000.0, 8888.0, 10_999.0] {
            let exact = atmosphere::tas_from_eas(1.0, h);
            assert!(
                (p.tas_factor(h) - exact).abs() < 2e-6,
                "{h}: {} vs {exact}",
                p.tas_factor(h)
            );
        }
        assert!(p.tas_factor(f64::NAN).is_finite() && p.tas_factor(50_000.0).is_finite());
    }

    #[test]
    fn polar_interpolates_points_and_extrapolates_smoothly() {
        let p = Polar::new(35.0, 9.4, &[33.4, 35.0, 36.0], &[3.63, 3.72, 3.71]);
        assert!((p.sink_mps(35.0) - 3.72).abs() < 1e-12);
        assert!((p.sink_mps(34.2) - (3.63 + 0.5 * 0.09)).abs() < 1e-9);
        // Far outside the points the parabolic shape takes over, and sink grows.
        assert!(p.sink_mps(50.0) > p.sink_mps(36.0) * 1.5);
        // Below best glide the sink still falls towards minimum sink (≈ 0.76 V*),
        // but the glide ratio gets worse.
        assert!(p.sink_mps(28.0) < p.sink_mps(33.4));
        assert!(p.glide_ratio_at(28.0) < p.glide_ratio_at(35.0));
        let analytic = Polar::new(7.5, 7.3, &[], &[]);
        assert!(
            (analytic.glide_ratio_at(7.5) - 7.3).abs() < 1e-9,
            "L/D max at best glide"
        );
        assert!(analytic.glide_ratio_at(9.0) < 7.3 && analytic.glide_ratio_at(6.5) < 7.3);
    }

    #[test]
    fn a_polar_for_turbulence_sinks_more_by_its_factor_everywhere() {
        // Given the measured polar and a purely analytic one, each with
        // sinks 3 % higher
        for p in [
            Polar::new(35.0, 9.4, &[33.4, 35.0, 36.0], &[3.63, 3.72, 3.71]),
            Polar::new(7.5, 7.3, &[], &[]),
        ] {
            let rough = p.with_sink_factor(1.03);
            // Then at every speed, on the points and off them, sink is 3 % up
            for v in [20.0, 33.4, 34.2, 36.0, 50.0, 7.5] {
                let ratio = rough.sink_mps(v) / p.sink_mps(v);
                assert!((ratio - 1.03).abs() < 1e-12, "{v}: {ratio}");
            }
        }
        // And nonsense leaves the polar alone
        let p = Polar::new(7.5, 7.3, &[], &[]);
        for bad in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
            assert_eq!(p.with_sink_factor(bad).sink_mps(7.5), p.sink_mps(7.5));
        }
    }

    #[test]
    fn wings_level_glide_matches_the_polar_in_still_air() {
        // Given best glide at sea level, when gliding 60 s wings level, then
        // distance / height lost is the polar's glide ratio.
        let p = GliderParams {
            origin_alt_msl_m: 0.0,
            ..cessna()
        };
        let mut s = level(500.0, 35.0);
        let u = ModelInput {
            bank_sp_rad: 0.0,
            airspeed_sp_mps: 35.0,
            flare_climb_mps: None,
        };
        for _ in 0..600 {
            step(&p, &mut s, &u, [0.0, 0.0], 0.0, 0.1);
        }
        let ratio = s.north_m / (500.0 - s.height_m);
        // Horizontal over vertical: √(V² − w²)/w. Density changes the speeds,
        // not the ratio.
        let expected = (35.0f64 * 35.0 - 3.72 * 3.72).sqrt() / 3.72;
        assert!((ratio - expected).abs() < 0.01, "L/D {ratio} vs {expected}");
    }

    #[test]
    fn a_turn_at_30_degrees_follows_g_tan_phi_over_v_and_sinks_more() {
        let p = GliderParams {
            origin_alt_msl_m: 0.0,
            ..cessna()
        };
        let mut s = level(100.0, 35.0);
        s.bank_rad = 30f64.to_radians();
        let u = ModelInput {
            bank_sp_rad: 30f64.to_radians(),
            airspeed_sp_mps: 35.0,
            flare_climb_mps: None,
        };
        step(&p, &mut s, &u, [0.0, 0.0], 0.0, 0.01);
        let v_tas = p.tas(35.0, 100.0);
        let expected_rate = G_MPS2 * 30f64.to_radians().tan() / v_tas;
        assert!((s.heading_rad / 0.01 - expected_rate).abs() < 1e-3);
        // n = 1.155, n^1.5 = 1.241.
        let wings_level = p.sink_tas_mps(35.0, 0.0, 100.0);
        assert!(
            (-s.climb_mps / wings_level - 1.2408).abs() < 2e-3,
            "{}",
            -s.climb_mps / wings_level
        );
    }

    #[test]
    fn wind_adds_to_the_ground_track() {
        let p = cessna();
        let mut s = level(1000.0, 35.0);
        let u = ModelInput {
            bank_sp_rad: 0.0,
            airspeed_sp_mps: 35.0,
            flare_climb_mps: None,
        };
        step(&p, &mut s, &u, [0.0, 10.0], 0.0, 1.0);
        assert!((s.east_m - 10.0).abs() < 1e-9);
        assert!((s.course_rad() - (10.0f64).atan2(s.vel_ne_mps[0])).abs() < 1e-12);
    }

    #[test]
    fn bank_lags_and_respects_the_roll_rate_limit() {
        let p = cessna();
        let mut s = level(1000.0, 35.0);
        let u = ModelInput {
            bank_sp_rad: 1.0,
            airspeed_sp_mps: 35.0,
            flare_climb_mps: None,
        };
        step(&p, &mut s, &u, [0.0, 0.0], 0.0, 0.1);
        assert!(s.bank_rad <= p.roll_rate_max_radps * 0.1 + 1e-12);
        for _ in 0..200 {
            step(&p, &mut s, &u, [0.0, 0.0], 0.0, 0.1);
        }
        assert!(
            (s.bank_rad - p.bank_max_rad).abs() < 1e-6,
            "clamped to the envelope"
        );
    }

    #[test]
    fn the_flare_law_is_continuous_and_reaches_the_touchdown_sink() {
        let at_top = flare_climb_mps(8.0, 8.0, 3.7, 0.5);
        assert!((at_top + 3.7).abs() < 1e-9);
        assert!((flare_climb_mps(0.0, 8.0, 3.7, 0.5) + 0.5).abs() < 1e-9);
    }
}
