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
    pub operating_envelope: OperatingEnvelope,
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
    /// How fast a healthy engine's RPM follows a throttle change, s (the
    /// propeller's and the engine's inertia); absent = 1 s.
    pub spool_time_constant_s: Option<f64>,
    /// What a healthy engine turns, measured on the aircraft; absent = a
    /// straight line from `idle_rpm` to `full_throttle_rpm` with a 5 %
    /// tolerance (an electric motor's law).
    pub rpm_map: Option<RpmMap>,
}

/// Default [`EngineModel::spool_time_constant_s`], s.
pub const DEFAULT_SPOOL_TIME_CONSTANT_S: f64 = 1.0;

/// The steady RPM of a healthy engine and propeller against throttle,
/// calibrated airspeed and air density, as measured on the aircraft: a
/// fixed-pitch propeller windmills faster the faster it flies, and a
/// piston engine's power changes with the density. A table in throttle ×
/// airspeed at `density_ref_kgm3`, linear in between, held at its edges,
/// plus a density slope per throttle row; `tolerance_frac` says how far
/// the measured points strayed from it, per row.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RpmMap {
    /// Throttle breakpoints, ascending, 0–1.
    pub throttle_frac: Vec<f64>,
    /// Calibrated airspeed breakpoints, ascending, m/s.
    pub airspeed_mps: Vec<f64>,
    /// RPM, one row per throttle breakpoint, one column per airspeed.
    pub rpm: Vec<Vec<f64>>,
    /// Density the table was measured at, kg/m³.
    pub density_ref_kgm3: f64,
    /// RPM per kg/m³ of density above the reference, one per throttle row.
    pub rpm_per_kgm3: Vec<f64>,
    /// Largest relative miss of the table against its measurements, one
    /// per throttle row, 0–0.5.
    pub tolerance_frac: Vec<f64>,
    /// Optional: the body-x specific force of the same steady, wings-level
    /// flights, m/s² (the same grid) — what the accelerometer reads with a
    /// healthy engine, lift's forward tilt at high angle of attack
    /// included; the throttle-0 row is the engine-out reading. Absent: the
    /// thrust line and parabolic drag of [`EngineModel`]'s cruise figures.
    #[serde(default)]
    pub accel_x_mps2: Vec<Vec<f64>>,
    /// Specific force per kg/m³ above the reference density, per row.
    #[serde(default)]
    pub accel_x_per_kgm3: Vec<f64>,
}

impl RpmMap {
    fn validate(&self, c: &mut Checker) {
        let k = "engine.rpm_map";
        ascending_within(
            c,
            &format!("{k}.throttle_frac"),
            &self.throttle_frac,
            0.0,
            1.0,
        );
        ascending_within(
            c,
            &format!("{k}.airspeed_mps"),
            &self.airspeed_mps,
            1.0,
            300.0,
        );
        c.range(
            &format!("{k}.density_ref_kgm3"),
            self.density_ref_kgm3,
            "kg/m3",
            0.3,
            1.5,
        );
        self.check_table(c, "rpm", &self.rpm, "rpm", (0.0, 60_000.0));
        self.check_rows(
            c,
            "rpm_per_kgm3",
            &self.rpm_per_kgm3,
            "rpm/(kg/m3)",
            (-20_000.0, 20_000.0),
        );
        self.check_rows(c, "tolerance_frac", &self.tolerance_frac, "", (0.0, 0.5));
        if !self.accel_x_mps2.is_empty() || !self.accel_x_per_kgm3.is_empty() {
            if self.throttle_frac.first() != Some(&0.0) {
                c.invalid(
                    &format!("{k}.throttle_frac"),
                    format!("{:?}", self.throttle_frac),
                    "must start at 0 when accel_x_mps2 is given (its first row is the engine-out reading)",
                );
            }
            self.check_table(c, "accel_x_mps2", &self.accel_x_mps2, "m/s2", (-10.0, 10.0));
            self.check_rows(
                c,
                "accel_x_per_kgm3",
                &self.accel_x_per_kgm3,
                "(m/s2)/(kg/m3)",
                (-50.0, 50.0),
            );
        }
    }

    /// A table of the grid: one row per throttle breakpoint, one value per
    /// airspeed, each within `range`.
    fn check_table(
        &self,
        c: &mut Checker,
        key: &str,
        table: &[Vec<f64>],
        unit: &'static str,
        (min, max): (f64, f64),
    ) {
        let key = format!("engine.rpm_map.{key}");
        self.check_count(c, &key, table.len());
        for (i, row) in table.iter().enumerate() {
            if row.len() != self.airspeed_mps.len() {
                c.invalid(
                    &format!("{key}[{i}]"),
                    format!("{} values", row.len()),
                    format!("needs one per airspeed ({})", self.airspeed_mps.len()),
                );
            }
            for &v in row {
                c.range(&format!("{key}[{i}]"), v, unit, min, max);
            }
        }
    }

    /// One value per throttle breakpoint, each within `range`.
    fn check_rows(
        &self,
        c: &mut Checker,
        key: &str,
        rows: &[f64],
        unit: &'static str,
        (min, max): (f64, f64),
    ) {
        let key = format!("engine.rpm_map.{key}");
        self.check_count(c, &key, rows.len());
        for &v in rows {
            c.range(&key, v, unit, min, max);
        }
    }

    fn check_count(&self, c: &mut Checker, key: &str, n: usize) {
        let rows = self.throttle_frac.len();
        if n != rows {
            c.invalid(
                key,
                format!("{n} rows"),
                format!("needs one per throttle breakpoint ({rows})"),
            );
        }
    }

    /// `table` (one of the map's) at `throttle_frac`, `v_mps`, `rho_kgm3`:
    /// linear in airspeed along each row, plus the row's density slope,
    /// then linear between the two rows about the throttle.
    fn lookup(
        &self,
        table: &[Vec<f64>],
        per_kgm3: &[f64],
        throttle_frac: f64,
        v_mps: f64,
        rho_kgm3: f64,
    ) -> f64 {
        let row = |i: usize| {
            interp(&self.airspeed_mps, &table[i], v_mps)
                + per_kgm3[i] * (rho_kgm3 - self.density_ref_kgm3)
        };
        let (i, w) = bracket(&self.throttle_frac, throttle_frac);
        let j = (i + 1).min(self.throttle_frac.len() - 1);
        row(i) * (1.0 - w) + row(j) * w
    }

    /// Body-x specific force of steady flight at `throttle_frac`, `v_mps`,
    /// `rho_kgm3`, if the map has it (a valid map: validated at load).
    pub fn accel_x_at(&self, throttle_frac: f64, v_mps: f64, rho_kgm3: f64) -> Option<f64> {
        (!self.accel_x_mps2.is_empty()).then(|| {
            self.lookup(
                &self.accel_x_mps2,
                &self.accel_x_per_kgm3,
                throttle_frac,
                v_mps,
                rho_kgm3,
            )
        })
    }

    /// RPM and tolerance at `throttle_frac`, calibrated airspeed `v_mps`
    /// and density `rho_kgm3` (a valid map: validated at load).
    pub fn at(&self, throttle_frac: f64, v_mps: f64, rho_kgm3: f64) -> (f64, f64) {
        let rpm = self.lookup(
            &self.rpm,
            &self.rpm_per_kgm3,
            throttle_frac,
            v_mps,
            rho_kgm3,
        );
        let tol = interp(&self.throttle_frac, &self.tolerance_frac, throttle_frac);
        (rpm.max(0.0), tol)
    }
}

/// Index `i` and weight `w` such that `x` lies at `(1 − w)·xs[i] + w·xs[i+1]`,
/// held at the ends.
fn bracket(xs: &[f64], x: f64) -> (usize, f64) {
    if xs.len() < 2 || x <= xs[0] {
        return (0, 0.0);
    }
    let last = xs.len() - 1;
    if x >= xs[last] {
        return (last, 0.0);
    }
    let i = xs
        .partition_point(|&b| b <= x)
        .saturating_sub(1)
        .min(last - 1);
    let w = (x - xs[i]) / (xs[i + 1] - xs[i]);
    (i, w)
}

fn interp(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let (i, w) = bracket(xs, x);
    let j = (i + 1).min(ys.len() - 1);
    ys[i] * (1.0 - w) + ys[j] * w
}

/// Breakpoints strictly ascending within [min, max].
fn ascending_within(c: &mut Checker, key: &str, xs: &[f64], min: f64, max: f64) {
    if xs.is_empty() {
        c.invalid(key, "[]", "needs at least one value");
    }
    for &x in xs {
        c.range(key, x, "", min, max);
    }
    if xs.windows(2).any(|w| w[1] <= w[0]) {
        c.invalid(key, format!("{xs:?}"), "must be strictly ascending");
    }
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
    /// The hold-off: while the airspeed is above `holdoff_airspeed_over_stall`
    /// × stall, the flare may raise the nose up to this, deg, to hold the
    /// sink rate its law asks for (a downdraft in the flare); absent, the
    /// flare pitch is the limit (no hold-off).
    #[serde(default)]
    pub holdoff_pitch_deg: Option<f64>,
    /// The airspeed the hold-off bleeds towards, as a multiple of stall.
    #[serde(default = "default_holdoff_airspeed_over_stall")]
    pub holdoff_airspeed_over_stall: f64,
    /// How high the point whose altitude the autopilot reports stands above
    /// the runway with the aircraft on its wheels, m (absent: 0). The
    /// flare, its float and the landed height are heights of the wheels.
    #[serde(default)]
    pub ground_clearance_m: f64,
}

fn default_holdoff_airspeed_over_stall() -> f64 {
    1.2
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
    /// Maximum demonstrated crosswind, kt: a runway with more at ground
    /// level is taken only when no feasible runway is within the limits.
    pub crosswind_max_kts: f64,
    /// Largest tailwind for a landing, kt (the same rule).
    pub tailwind_max_kts: f64,
}

/// The weather this aircraft is meant to be flown in: the campaign judges
/// cases inside and outside it separately (by the weather alone, whatever
/// runway the daemon chose).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingEnvelope {
    /// Steady wind, kt.
    pub wind_max_kts: f64,
    /// Turbulence intensity, % (the scenario's `weather.turbulence_pct`).
    pub turbulence_max_pct: f64,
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
        if let Some(t) = en.spool_time_constant_s {
            c.range("engine.spool_time_constant_s", t, "s", 0.01, 10.0);
        }
        if let Some(m) = &en.rpm_map {
            m.validate(&mut c);
        }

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
            "flare.ground_clearance_m",
            f.ground_clearance_m,
            "m",
            0.0,
            10.0,
        );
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
        if let Some(h) = f.holdoff_pitch_deg {
            c.range("flare.holdoff_pitch_deg", h, "deg", f.flare_pitch_deg, 20.0);
        }
        c.range(
            "flare.holdoff_airspeed_over_stall",
            f.holdoff_airspeed_over_stall,
            "",
            1.05,
            1.6,
        );

        let t = &self.touchdown;
        c.range("touchdown.sink_max_mps", t.sink_max_mps, "m/s", 0.1, 10.0);
        c.range("touchdown.bank_max_deg", t.bank_max_deg, "deg", 1.0, 45.0);
        c.range("touchdown.crab_max_deg", t.crab_max_deg, "deg", 1.0, 90.0);
        c.range(
            "touchdown.crosswind_max_kts",
            t.crosswind_max_kts,
            "kt",
            0.0,
            60.0,
        );
        c.range(
            "touchdown.tailwind_max_kts",
            t.tailwind_max_kts,
            "kt",
            0.0,
            60.0,
        );
        let o = &self.operating_envelope;
        c.range(
            "operating_envelope.wind_max_kts",
            o.wind_max_kts,
            "kt",
            0.0,
            100.0,
        );
        c.range(
            "operating_envelope.turbulence_max_pct",
            o.turbulence_max_pct,
            "%",
            0.0,
            100.0,
        );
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
