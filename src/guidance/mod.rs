//! Guidance: where to fly. Carrot chasing along the phase DAG
//! Cruise → Loiter → Approach → Flare ([`Phase`]), in course over ground.
//!
//! [`LandingGeometry`] places the approach and the loiter circle for one
//! runway, turn radius and wind; [`Guidance`] flies it. Both are pure and the
//! planner runs exactly this code in fast time. Guidance never fails and never
//! returns NaN: at degenerate geometry it clamps, falls back and sets a flag.

pub mod carrot;

use nalgebra::Vector2;
use serde::Serialize;

use crate::model::flare_climb_mps;
use crate::model::{GliderParams, GliderState};
use crate::units::{wrap_2pi, wrap_pi, G_MPS2};
use carrot::{unit, Carrot};

/// The flight phases, in the only order they may be entered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Cruise,
    Loiter,
    Approach,
    Flare,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Cruise => "cruise",
            Phase::Loiter => "loiter",
            Phase::Approach => "approach",
            Phase::Flare => "flare",
        }
    }
}

/// A runway in the local frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Runway {
    pub threshold_ne_m: Vector2<f64>,
    /// Above the local origin.
    pub height_m: f64,
    /// Direction of landing, true.
    pub heading_rad: f64,
    pub length_m: f64,
    pub width_m: f64,
}

impl Runway {
    pub fn dir(&self) -> Vector2<f64> {
        unit(self.heading_rad)
    }

    /// Unit vector to the right of the landing direction.
    pub fn right(&self) -> Vector2<f64> {
        unit(self.heading_rad + std::f64::consts::FRAC_PI_2)
    }

    /// (along from the threshold, cross right of the centreline), m.
    pub fn along_cross(&self, p: Vector2<f64>) -> (f64, f64) {
        let rel = p - self.threshold_ne_m;
        (rel.dot(&self.dir()), rel.dot(&self.right()))
    }

    pub fn contains(&self, p: Vector2<f64>) -> bool {
        let (a, c) = self.along_cross(p);
        (0.0..=self.length_m).contains(&a) && c.abs() <= self.width_m / 2.0
    }
}

/// Guidance tuning (daemon parameters, SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// Carrot look-ahead δ, m.
    pub lookahead_m: f64,
    /// Loiter lead angle λ (magnitude), rad.
    pub loiter_lead_rad: f64,
    /// Band a transition must clear, m.
    pub hysteresis_m: f64,
    /// Final approach length in turn radii.
    pub final_length_turn_radii: f64,
    /// Where on the runway to touch down, as a fraction of its length.
    pub touchdown_frac: f64,
    /// The final is planned this much steeper than the still-air glide
    /// (0.1 = 10 %) down to where the S-turns stop: the aircraft starts it
    /// high and flies off the excess with S-turns and speed, so sinking air
    /// it did not predict leaves it on the glide path instead of short of
    /// the runway. The parameter's value, or more in rough air
    /// (`Setup::with_margin_for_vertical_air`).
    pub final_slope_margin_frac: f64,
    /// Largest course offset of the S-turns that fly off height on the
    /// final when above its path, rad (0: none).
    pub s_turn_max_rad: f64,
    /// Far above the path (rising air), the S-turns' offset opens beyond
    /// `s_turn_max_rad` up to this, rad (not above `s_turn_max_rad`:
    /// never; see [`S_TURN_WIDE_BAND_M`]).
    pub s_turn_wide_max_rad: f64,
}

/// Why guidance fell back: raised, never fatal.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct GuidanceFlags {
    /// A carrot law met coincident points; it fell back to a safe course.
    pub degenerate_geometry: bool,
    /// The crosswind on the final reaches the airspeed: the approach cannot
    /// be aligned; ground speed along the final was clamped.
    pub cannot_align: bool,
}

/// Approach, loiter circle and cut-off height for one runway in one wind.
///
/// The circle is tangent to the final at its start U, on the aircraft's
/// side. Its far point U' (heading downwind) is where the spiral ends: from
/// there a downwind leg of length D ≥ 0, a half turn and a final of
/// L₀ + D lead to the aim point. D is chosen from the height at U', so any
/// height surplus smaller than one lap is flown off continuously instead of
/// arriving high (the paper's fixed z_a cannot do that).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LandingGeometry {
    pub runway: Runway,
    /// The height the reported position has when the wheels touch the
    /// runway, m: the runway's plus the aircraft's ground clearance. The
    /// glide path, the flare, its law and the landed height are measured
    /// from it (JSBSim's c172p reports its centre of gravity, 1.3 m above
    /// its wheels: measured from the runway, the flare met it with 1.3 m
    /// still to go in its law, 2 s early, at 1.4 m/s instead of 0.5, some
    /// 60 m short of the float the plan aimed short by).
    pub contact_height_m: f64,
    /// Where the glide path meets the runway (before the flare's float).
    pub aim_ne_m: Vector2<f64>,
    /// U: start of the shortest final (the paper's (x_u, y_u)).
    pub approach_start_ne_m: Vector2<f64>,
    /// U': where the circle heads downwind, opposite U.
    pub downwind_start_ne_m: Vector2<f64>,
    pub loiter_center_ne_m: Vector2<f64>,
    pub loiter_radius_m: f64,
    /// +1: clockwise (right turns); −1: counter-clockwise.
    pub turn_sign: f64,
    /// z_a: height (above the origin) at U' for the half turn and the
    /// shortest final, from the glide model and the wind along the runway.
    pub cutoff_height_m: f64,
    /// Height lost per metre of ground track on the final, in this wind,
    /// as planned (the still-air glide's, steeper by the slope margin)...
    pub final_slope: f64,
    /// ... except over its last `short_final_m`, where S-turns no longer
    /// fly off a surplus: steeper only by what speed alone flies off
    /// ([`SPEED_ONLY_MARGIN_FRAC`], or the margin if smaller).
    pub short_final_slope: f64,
    pub short_final_m: f64,
    /// The margins of those two slopes over the still-air glide's (the
    /// live path on the final is re-derived from them in the wind of the
    /// moment).
    pub final_margin_frac: f64,
    pub short_final_margin_frac: f64,
    /// ... on the downwind leg.
    pub downwind_slope: f64,
    /// ... while loitering (or in the half turn).
    pub loiter_slope: f64,
    /// L₀, the shortest final.
    pub final_length_m: f64,
    pub flags: GuidanceFlags,
    /// `runway.dir()` and `runway.right()`, once: every guidance step asks,
    /// and their sines and cosines showed in the planner's profile.
    #[serde(skip)]
    pub runway_dir: Vector2<f64>,
    #[serde(skip)]
    pub runway_right: Vector2<f64>,
}

/// Height above the runway `to_go_m` before the aim point on a final whose
/// last `short_m` descend at `short_slope` and the rest at `slope`.
fn final_path_height(to_go_m: f64, short_m: f64, short_slope: f64, slope: f64) -> f64 {
    to_go_m.min(short_m) * short_slope + (to_go_m - short_m).max(0.0) * slope
}

/// Ground speed along a track of direction `dir` for true airspeed `v_tas`
/// in wind `wind`, crabbing into the crosswind; clamped when the crosswind
/// reaches the airspeed (`true` returned then).
pub fn ground_speed_along(dir: Vector2<f64>, v_tas: f64, wind: Vector2<f64>) -> (f64, bool) {
    let right = Vector2::new(-dir.y, dir.x);
    let w_along = wind.dot(&dir);
    let w_cross = wind.dot(&right);
    let v2 = v_tas * v_tas - w_cross * w_cross;
    let clamped = v2 < 0.04 * v_tas * v_tas;
    let vg = v2.max(0.04 * v_tas * v_tas).sqrt() + w_along;
    (vg.max(0.1 * v_tas), clamped)
}

impl LandingGeometry {
    /// Places the final, the approach start and the loiter circle for `runway`,
    /// as seen from the aircraft at `from` (which picks the circle's side), in
    /// the wind `wind_ne_mps`.
    pub fn new(
        runway: Runway,
        from: &GliderState,
        wind_ne_mps: [f64; 2],
        glider: &GliderParams,
        cfg: &GuidanceConfig,
    ) -> Self {
        let wind = Vector2::new(wind_ne_mps[0], wind_ne_mps[1]);
        let v_eas = glider.best_glide_mps;
        let mut flags = GuidanceFlags::default();

        // Loiter radius: the profile's, or larger where the true airspeed plus
        // wind at the current height would need more than 80 % of the bank limit.
        let h_loiter = from.height_m.max(runway.height_m);
        let v_tas_here = glider.tas(v_eas, h_loiter);
        let v_worst = v_tas_here + wind.norm();
        let r_needed = v_worst * v_worst / (G_MPS2 * (0.8 * glider.bank_max_rad).tan().max(0.05));
        let radius = glider.turn_radius_m.max(r_needed);

        // Final and downwind slopes from the polar and the wind along the runway.
        let v_tas_low = glider.tas(v_eas, runway.height_m);
        let sink_low = glider.sink_tas_mps(v_eas, 0.0, runway.height_m);
        let (vg_final, clamped) = ground_speed_along(runway.dir(), v_tas_low, wind);
        let (vg_down, clamped_down) = ground_speed_along(-runway.dir(), v_tas_low, wind);
        flags.cannot_align = clamped || clamped_down;
        let glide_slope = sink_low / vg_final;
        let margin = cfg.final_slope_margin_frac.max(0.0);
        let final_slope = glide_slope * (1.0 + margin);
        let downwind_slope = sink_low / vg_down;

        // The exponential flare floats past the glide path's ground point: aim
        // short of the touchdown target by that float.
        let sink_td = 0.5_f64.min(0.5 * sink_low);
        let tau = glider.flare_height_m / (sink_low - sink_td).max(0.3);
        let t_flare = tau * (1.0 + glider.flare_height_m / (tau * sink_td)).ln();
        let float_m = (vg_final * t_flare - glider.flare_height_m / glide_slope).max(0.0);
        // With S-turns, the plan's margin is carried down to where they stop.
        let (short_final_m, short_margin) = if cfg.s_turn_max_rad > 0.0 {
            (
                S_TURN_STOP_TURN_RADII * radius,
                margin.min(SPEED_ONLY_MARGIN_FRAC),
            )
        } else {
            (0.0, margin)
        };
        // ... and from there on nothing flies it off in still air (speed
        // alone steepens the glide little, and what it adds floats in the
        // flare): the short final's margin is carried to the ground, where
        // it covers its own share of the short final again. Aim short by it,
        // so that still air touches down at the target and sinking air on
        // the short final eats the margin, not the runway.
        let carried_m = short_margin * short_final_m;
        let target_along = cfg.touchdown_frac * runway.length_m;
        let aim_along = (target_along - float_m - carried_m).clamp(0.0, runway.length_m);
        let aim = runway.threshold_ne_m + aim_along * runway.dir();

        let final_length_m = cfg.final_length_turn_radii * radius;
        let short_final_slope = glide_slope * (1.0 + short_margin);
        let approach_start = aim - final_length_m * runway.dir();
        // Leave the circle on the tangent that joins the final: the centre is
        // one radius beside the approach start, on the side of the aircraft.
        let side = (from.pos_ne_m() - approach_start).dot(&runway.right());
        let turn_sign = if side >= 0.0 { 1.0 } else { -1.0 };
        let center = approach_start + turn_sign * radius * runway.right();
        let downwind_start = approach_start + 2.0 * turn_sign * radius * runway.right();

        let loiter_bank = (v_tas_here * v_tas_here / (G_MPS2 * radius)).atan();
        let loiter_slope = glider.sink_tas_mps(v_eas, loiter_bank, h_loiter) / v_tas_here;
        // z_a from the glide model, not a constant: half a turn and L₀.
        let final_height_m = final_path_height(
            final_length_m,
            short_final_m,
            short_final_slope,
            final_slope,
        );
        let contact_height_m = runway.height_m + glider.ground_clearance_m.max(0.0);
        let cutoff_height_m =
            contact_height_m + final_height_m + std::f64::consts::PI * radius * loiter_slope;
        Self {
            runway,
            contact_height_m,
            aim_ne_m: aim,
            approach_start_ne_m: approach_start,
            downwind_start_ne_m: downwind_start,
            loiter_center_ne_m: center,
            loiter_radius_m: radius,
            turn_sign,
            cutoff_height_m,
            final_slope,
            short_final_slope,
            short_final_m,
            final_margin_frac: margin,
            short_final_margin_frac: short_margin,
            downwind_slope,
            loiter_slope,
            final_length_m,
            flags,
            runway_dir: runway.dir(),
            runway_right: runway.right(),
        }
    }

    /// Arc (radians, in the turn direction, [0, 2π)) on a circle about
    /// `center` from `p`'s angle to `target`'s.
    fn arc(&self, center: Vector2<f64>, p: Vector2<f64>, target: Vector2<f64>) -> f64 {
        // The angle from p's radius to the target's, clockwise positive: one
        // atan2 of the cross and dot products instead of two bearings.
        let (a, b) = (p - center, target - center);
        let cw = (a.x * b.y - a.y * b.x).atan2(a.dot(&b));
        wrap_2pi(self.turn_sign * cw)
    }

    /// Where a straight line from `p` touches the loiter circle so that it
    /// is flown onto in the turn's direction; the centre when `p` is inside
    /// the circle or on it. A cruise aimed at the centre met the circle at
    /// right angles and had to turn 90° against the circle's own turn
    /// (the carrot law then flew it through the middle); along the tangent
    /// the loiter begins as a continuation of the cruise.
    pub fn entry_tangent(&self, p: Vector2<f64>) -> Vector2<f64> {
        let c = self.loiter_center_ne_m;
        let r = self.loiter_radius_m;
        let rel = p - c;
        let d = rel.norm();
        if d.is_nan() || d <= 1.05 * r {
            return c;
        }
        let alpha = (r / d).acos();
        let u = rel / d;
        let rot =
            |a: f64| Vector2::new(u.x * a.cos() - u.y * a.sin(), u.x * a.sin() + u.y * a.cos());
        // Clockwise (turn_sign +1) motion at a point of bearing θ from the
        // centre heads θ + 90°: (−sin θ, cos θ) in (north, east).
        let cw = |t: Vector2<f64>| Vector2::new(-(t.y - c.y), t.x - c.x);
        [alpha, -alpha]
            .map(|a| c + r * rot(a))
            .into_iter()
            .find(|t| self.turn_sign * (t - p).dot(&cw(*t)) > 0.0)
            .unwrap_or(c)
    }

    /// The planned path's height above the runway `to_go_m` before the aim
    /// point along the final (its last `short_final_m` at the short-final
    /// slope, the rest at the final slope).
    pub fn final_path_height_m(&self, to_go_m: f64) -> f64 {
        final_path_height(
            to_go_m.max(0.0),
            self.short_final_m,
            self.short_final_slope,
            self.final_slope,
        )
    }

    /// [`LandingGeometry::final_path_height_m`] for the still-air glide
    /// slope `glide_slope` of the moment (the wind has changed since the
    /// pattern was placed: a path kept at the slopes of then was a
    /// tailwind's 20 % too steep, and the S-turns flew the aircraft down to
    /// it and 230 m long).
    pub fn final_path_height_now_m(&self, to_go_m: f64, glide_slope: f64) -> f64 {
        let to_go = to_go_m.max(0.0);
        glide_slope
            * (to_go.min(self.short_final_m) * (1.0 + self.short_final_margin_frac)
                + (to_go - self.short_final_m).max(0.0) * (1.0 + self.final_margin_frac))
    }

    /// Arc from `p` to the downwind start U' on the loiter circle.
    pub fn arc_to_downwind(&self, p: Vector2<f64>) -> f64 {
        self.arc(self.loiter_center_ne_m, p, self.downwind_start_ne_m)
    }

    /// [`LandingGeometry::arc_to_downwind`] as the loiter joins and flies
    /// the circle: up to `window_rad` past U' (the exit window, at most the
    /// carrot's lookahead: 150 m in masc.toml) is at U' (0), where the
    /// downwind leg begins that much late, not a lap away; the arc past U'
    /// is not charged (up to about that arc's height at the loiter's
    /// slope, some 20 m at 150 m). Why: an
    /// aircraft reaching the circle near U' crossed the join ring on either
    /// side of it from one re-plan to the next, and its prediction jumped by
    /// a lap's height (built-in seed 111, case 128: a site's margin +58 m,
    /// then −310 m 5 s later, then +75 m, flown both ways between).
    pub fn arc_to_downwind_joined(&self, p: Vector2<f64>, window_rad: f64) -> f64 {
        let arc = self.arc_to_downwind(p);
        if arc > std::f64::consts::TAU - window_rad {
            0.0
        } else {
            arc
        }
    }

    /// Height lost in one lap of the loiter circle.
    pub fn lap_loss_m(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.loiter_radius_m * self.loiter_slope
    }

    /// Downwind leg that flies off `surplus_m` of height (≥ 0).
    pub fn downwind_for(&self, surplus_m: f64) -> f64 {
        surplus_m.max(0.0) / (self.final_slope + self.downwind_slope)
    }

    /// Height needed with `arc_rad` of the circle still to fly to U'.
    pub fn height_needed_for_arc(&self, arc_rad: f64) -> f64 {
        self.cutoff_height_m + arc_rad * self.loiter_radius_m * self.loiter_slope
    }

    /// Height needed at `p` to glide straight to U and fly the shortest final,
    /// with slope `slope` on the way to U.
    pub fn height_needed_direct(&self, p: Vector2<f64>, slope: f64) -> f64 {
        self.height_needed_joining(
            (p - self.approach_start_ne_m).norm(),
            self.final_length_m,
            slope,
        )
    }

    /// [`LandingGeometry::height_needed_direct`] `dist_m` from a final
    /// joined `join_to_go_m` before the aim point on the extended
    /// centreline.
    pub fn height_needed_joining(&self, dist_m: f64, join_to_go_m: f64, slope: f64) -> f64 {
        self.contact_height_m + self.final_path_height_m(join_to_go_m) + dist_m * slope
    }
}

/// The legs of the approach phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Leg {
    /// Away from the runway, parallel to the final, for `length_m`.
    Downwind { length_m: f64 },
    /// The half turn onto the final, about this centre.
    Base {
        center_ne_m: Vector2<f64>,
        final_start_ne_m: Vector2<f64>,
    },
    /// Straight from where the decision was taken (too low for a pattern)
    /// to where the final is joined, `join_to_go_m` before the aim point on
    /// the extended centreline: U, or beyond it with height to spare
    /// ([`intercept_join_to_go_m`]).
    Intercept {
        from_ne_m: Vector2<f64>,
        join_to_go_m: f64,
    },
    /// Along the extended centreline from this point to the aim point and on.
    Final { start_ne_m: Vector2<f64> },
}

impl Leg {
    pub fn name(&self) -> &'static str {
        match self {
            Leg::Downwind { .. } => "downwind",
            Leg::Base { .. } => "base",
            Leg::Intercept { .. } => "intercept",
            Leg::Final { .. } => "final",
        }
    }
}

/// What guidance asks of the path follower.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GuidanceOutput {
    pub phase: Phase,
    pub course_sp_rad: f64,
    pub airspeed_sp_mps: f64,
    /// Bank feed-forward for circles, rad (0 on straight legs).
    pub bank_ff_rad: f64,
    /// Height above the runway.
    pub height_agl_m: f64,
    /// Rough remaining ground track to the aim point, m.
    pub distance_to_go_m: f64,
    /// In the flare, the vertical speed the exponential flare law asks for
    /// (m/s, up positive); `None` before it.
    pub climb_sp_mps: Option<f64>,
    /// The course is the final's S-turns' this step (a weave commanded
    /// about the centreline, not a line to hold).
    pub s_turning: bool,
    /// On the final before the flare, the energy height above the path its
    /// S-turns and speed hold, m (+ high); `None` elsewhere. For the record:
    /// where on the approach a landing's miss was made.
    pub energy_above_path_m: Option<f64>,
    pub flags: GuidanceFlags,
}

/// The phase machine and its memory.
#[derive(Debug, Clone)]
pub struct Guidance {
    pub geometry: LandingGeometry,
    cfg: GuidanceConfig,
    /// `cfg.loiter_lead_rad` with its sine and cosine (a right-hand circle).
    lead: carrot::Lead,
    phase: Phase,
    leg: Leg,
    /// Start of the cruise line (where guidance began).
    cruise_from: Vector2<f64>,
    /// End of the cruise line: where it touches the loiter circle, flown
    /// onto in the turn's direction (the centre when guidance began inside
    /// the circle).
    cruise_to: Vector2<f64>,
    /// The exit decision is taken once per pass of U'.
    decided_this_pass: bool,
    /// Energy surplus at the first loiter entry or direct approach, m.
    margin_m: Option<f64>,
    /// Added to the downwind leg the surplus asks for (m, may be negative;
    /// the leg never goes below zero). The planner sets it from the height
    /// its fast-time flight of this very pattern begins the final at, so the
    /// final begins on its planned path, margin on board, although the
    /// slopes were computed once, in the wind of the moment (two-way
    /// adaptation; `planner::trimmed_flight`).
    downwind_trim_m: f64,
    /// Where the downwind leg began: (distance along it, energy height), m.
    /// The leg's length then follows the height actually lost on it (see
    /// [`Guidance::downwind_length_m`]).
    downwind_entry: Option<(f64, f64)>,
    /// The side the S-turns on the final are heading to: +1 right, −1 left.
    weave_sign: f64,
    /// The S-turns are over for this final: there was no room left for
    /// another leg out and back ([`Guidance::s_turn_course`]).
    weave_over: bool,
    /// Sinking air measured on the way (m/s, ≥ 0; `set_sinking_air`),
    /// taken to last the rest of the pattern: 0 in the planner's fast-time
    /// flights, which fly still air (and their own samples).
    sinking_air_mps: f64,
    /// Energy height above the final's path where the base turn ended and
    /// the final began, m ([`Guidance::final_entry_excess_m`]).
    final_entry_excess_m: Option<f64>,
    /// The sink rate when the flare began, m/s (`None` before; the flare
    /// law starts from it).
    flare_entry_sink_mps: Option<f64>,
}

/// The downwind leg never grows past its planned length by more than this,
/// m: the energy correction lengthens a leg when the air rose, within reach
/// of the runway.
const DOWNWIND_STRETCH_MAX_M: f64 = 3000.0;
/// The share of the height rising air gives on the downwind leg that
/// lengthens it (with S-turns to fly off the rest on the final).
const DOWNWIND_GAIN_SPENT_FRAC: f64 = 0.5;
/// Sinking air beyond this is taken as this, m/s: a larger reading is
/// likelier gusts the 60 s window did not average out (it swung ±2.5 m/s
/// at 25 % turbulence, JSBSim Milspec) than air that lasts.
pub const MAX_SINKING_AIR_MPS: f64 = 2.0;

/// S-turns on the final: above the final's path by this much, m, they
/// begin; by [`S_TURN_FULL_M`] more, the course offset is the largest.
/// Speed alone (up to 1.3 × best glide) steepens the c172p's glide by only
/// about 15 % (the polar's drag rises slowly); a 45° offset lengthens the
/// track over the ground by 41 %. Together they fly off the surplus a
/// rough-air margin plans in when the air does not sink after all.
pub const S_TURN_START_M: f64 = 2.0;
/// A proportional band this narrow keeps the aircraft within a few metres
/// of the path while it weaves: with 30 m it rode 30 m above it, landed
/// long in fast time, and the planner's downwind trim then spent the
/// margin the path was meant to carry.
pub const S_TURN_FULL_M: f64 = 10.0;
/// What speed alone (up to 1.3 × best glide) flies off, as a margin on the
/// final's slope: the c172p's glide steepens by about 15 % there.
pub const SPEED_ONLY_MARGIN_FRAC: f64 = 0.1;
/// The S-turns reverse this many turn radii beside the centreline...
pub const S_TURN_HALF_WIDTH_TURN_RADII: f64 = 0.5;
/// ... and stop this many turn radii before the aim point, so that the
/// aircraft is back on the centreline and wings level well before the
/// flare (the carrot brings it back from half a radius off within about
/// two).
pub const S_TURN_STOP_TURN_RADII: f64 = 3.0;

/// Wide S-turns: above the path by more than what opens the usual S-turns
/// fully ([`S_TURN_START_M`] + [`S_TURN_FULL_M`]), every this many metres
/// more open the offset further, to [`GuidanceConfig::s_turn_wide_max_rad`]
/// at one band, and the reversals out to
/// [`S_TURN_WIDE_HALF_WIDTH_TURN_RADII`]. Why: rising air on the final
/// (+2…+6 m/s for 20–40 s in JSBSim's Milspec turbulence at 20 %) put
/// aircraft 100–190 m above the path where the S-turns stop, after weaving
/// at 60° all the way; they crossed the threshold 150 m up and landed past
/// the end. At 60° the weave's reversals (half turns, each carrying the
/// aircraft about two turn radii along) are most of its track; crossing
/// the final nearly at right angles on longer legs, the along-track
/// progress is little more than the reversals': the weave flies off what
/// the air gives. In still air nothing changes: the usual S-turns hold the
/// path within the first band. They open only with room to come back: by
/// the weave left beyond the aircraft's distance from the centreline,
/// faded out over the last turn radius (opened up to the stop, an aircraft
/// 200 m beside the final at 85° had to turn back across it and landed
/// short beside the runway), and on the surplus left after the way back
/// ([`S_TURN_RETURN_TRACK_M_PER_CROSS_M`]), so that they close as they go out.
pub const S_TURN_WIDE_BAND_M: f64 = 30.0;
/// The wide S-turns reverse this many turn radii beside the centreline.
pub const S_TURN_WIDE_HALF_WIDTH_TURN_RADII: f64 = 1.5;
/// The S-turns' way back to the centreline ends this many turn radii
/// before the aim point ([`Guidance::s_turn_course`]).
pub const S_TURN_ALIGNED_TURN_RADII: f64 = 1.0;
/// The surplus that opens them is what is left after the way back to the
/// centreline: this many metres of track without progress per metre
/// beside it (the carrot brings the aircraft back at 70–80°; the wide
/// S-turns' first version, without it, went 865 m out, met sinking air
/// there and came back 95 m below the path: short).
pub const S_TURN_RETURN_TRACK_M_PER_CROSS_M: f64 = 0.8;

/// The height S-turns (and speed) can fly off, as a fraction of the
/// final's height over the part they are flown on: a 45° offset alone
/// lengthens the track by 41 %; the margin is for the reversals.
pub const S_TURN_CAPACITY_FRAC: f64 = 0.35;
/// A straight-in is flown from within this many turn radii of the extended
/// centreline...
pub const STRAIGHT_IN_CROSS_TURN_RADII: f64 = 1.0;
/// ... heading within this of the runway's, rad (45°).
pub const STRAIGHT_IN_COURSE_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// The intercept's final is joined at most this far beyond U, m (as far
/// as the downwind leg stretches, [`DOWNWIND_STRETCH_MAX_M`]).
pub const INTERCEPT_STRETCH_MAX_M: f64 = DOWNWIND_STRETCH_MAX_M;

/// Where on the extended centreline (m before the aim point) the
/// intercept joins the final: the nearest join, `nearest_m` (U; abeam,
/// beside the final's first half), while the direct approach through it
/// (`need_via(join)`, the height needed at the aircraft, the turn onto the
/// final included) needs the energy height on board less the hysteresis,
/// `target_m`, or more; else further out, where it needs just that, up
/// to [`INTERCEPT_STRETCH_MAX_M`] beyond U. Newton steps from the last
/// step's `previous_m` (the need grows with the join's distance by the
/// final's slope, plus the intercept's when the aircraft is on the
/// runway's side of it). Why: an intercept is begun when the aircraft is
/// too low for a pattern, for U, and nothing flew off what it had over the
/// final it then joined, the height the air gave on the way: 19 of 800
/// campaign cases (JSBSim seed 151, built-in 151–153) reached their final
/// from an intercept more than 100 m above its path (JSBSim case 44:
/// 12.5 km from 1180 m, 198–215 m above, landed 787 m along a 1009 m
/// runway), and 6 of them did not land safely. In the planner test, 1 m/s
/// of rising air on a 10 km intercept put trial 1's aircraft 1646 m along
/// a 1200 m runway joined at U, 430 m along joined 2.5 km out. Joined
/// further out, the final takes the height as the downwind leg does in a
/// pattern (two ways: the join comes back in when the air takes it back),
/// and its S-turns have the longer final to fly off the rest.
fn intercept_join_to_go_m(
    target_m: f64,
    nearest_m: f64,
    final_length_m: f64,
    previous_m: f64,
    need_via: impl Fn(f64) -> f64,
) -> f64 {
    const STEP_M: f64 = 10.0;
    let farthest_m = final_length_m + INTERCEPT_STRETCH_MAX_M;
    let need_nearest = need_via(nearest_m);
    if !target_m.is_finite() || need_nearest >= target_m {
        return nearest_m;
    }
    let mut x = if previous_m.is_finite() {
        previous_m.clamp(nearest_m, farthest_m)
    } else {
        nearest_m
    };
    for step in 0..3 {
        let need = if step == 0 && x == nearest_m {
            need_nearest
        } else {
            need_via(x)
        };
        let per_m = (need_via(x + STEP_M) - need) / STEP_M;
        if per_m.is_nan() || per_m <= 1e-4 {
            // Further out buys nothing here (beyond the join on the
            // extended centreline, the intercept shrinks as the final
            // grows): the final's S-turns take the surplus.
            break;
        }
        x = (x + (target_m - need) / per_m).clamp(nearest_m, farthest_m);
    }
    x
}

/// Airspeed schedule: best glide, plus half the headwind (speed to fly for
/// range), within [V*, 1.3 V*].
fn speed_to_fly(
    glider: &GliderParams,
    carrot: &Carrot,
    p: Vector2<f64>,
    wind: Vector2<f64>,
) -> f64 {
    let to = carrot.carrot_ne_m - p;
    let dir = if to.norm() > 1e-3 {
        to / to.norm()
    } else {
        unit(carrot.course_sp_rad)
    };
    let headwind = -wind.dot(&dir);
    (glider.best_glide_mps + 0.5 * headwind.max(0.0)).min(1.3 * glider.best_glide_mps)
}

impl Guidance {
    pub fn new(geometry: LandingGeometry, start: &GliderState, cfg: GuidanceConfig) -> Self {
        Self {
            leg: Leg::Final {
                start_ne_m: geometry.approach_start_ne_m,
            },
            geometry,
            lead: carrot::Lead::new(cfg.loiter_lead_rad),
            cfg,
            phase: Phase::Cruise,
            cruise_from: start.pos_ne_m(),
            cruise_to: geometry.entry_tangent(start.pos_ne_m()),
            decided_this_pass: false,
            margin_m: None,
            downwind_trim_m: 0.0,
            downwind_entry: None,
            weave_sign: 1.0,
            weave_over: false,
            sinking_air_mps: 0.0,
            final_entry_excess_m: None,
            flare_entry_sink_mps: None,
        }
    }

    /// Energy height above the final's path (the one its S-turns and speed
    /// hold: the still-air glide of the moment with the rough-air margins)
    /// when the final began at the end of the base turn, m; `None` before
    /// that, or for a final not flown from a base turn. The planner trims
    /// the downwind leg to bring it to zero: the margin is then on board
    /// where the final begins, for its S-turns to fly off if the air does
    /// not take it.
    pub fn final_entry_excess_m(&self) -> Option<f64> {
        self.final_entry_excess_m
    }

    /// The downwind leg's length now: the planned one (with the trim), less
    /// what the aircraft lost on the leg beyond the planned slope, in leg
    /// length that buys that height back (each metre of downwind not flown
    /// saves it twice: out, and back on the final). The air's vertical
    /// motion is what no plan knows: in JSBSim's Milspec turbulence at
    /// severity 3 the mean vertical wind over 50 s ranged −1.8…+2.2 m/s
    /// (a glider sinks 3.7), and a fixed pattern landed up to 2.5 km short
    /// or 1 km long. In still air the lost height is the planned one and
    /// the leg is the planned length.
    pub fn downwind_length_m(&self, planned_m: f64, along_m: f64, h_energy_m: f64) -> f64 {
        let g = &self.geometry;
        let Some((along_0, h_0)) = self.downwind_entry else {
            return planned_m;
        };
        let expected = h_0 - (along_m - along_0).max(0.0) * g.downwind_slope;
        let per_m = g.downwind_slope + g.final_slope;
        // Height lost is bought back in full; height gained is spent only
        // in part, the rest carried to the final as reserve (its S-turns fly
        // it off if the air stays kind). Rising air on the downwind leg
        // says nothing of the base and final: on JSBSim a leg lengthened by
        // +1…+2 m/s of rising air met −1 m/s on a 90 s final and landed
        // 190 m short.
        let excess_m = h_energy_m - expected;
        let excess_m = if excess_m > 0.0 && self.cfg.s_turn_max_rad > 0.0 {
            DOWNWIND_GAIN_SPENT_FRAC * excess_m
        } else {
            excess_m
        };
        let corrected = planned_m + excess_m / per_m.max(1e-3);
        if corrected.is_finite() {
            corrected.clamp(0.0, planned_m + DOWNWIND_STRETCH_MAX_M)
        } else {
            planned_m
        }
    }

    pub fn downwind_trim_m(&self) -> f64 {
        self.downwind_trim_m
    }

    /// The air the glide is sinking in, m/s (≥ 0; rising air is not relied
    /// on: it says nothing of the base and final, see
    /// [`Guidance::downwind_length_m`]), measured on the way
    /// (`executive::netto`). Until the base turn the downwind leg is
    /// shortened by the height it would cost over the rest of the pattern;
    /// on the final the path is that much steeper. Non-finite values count
    /// as none.
    pub fn set_sinking_air(&mut self, sink_mps: f64) {
        self.sinking_air_mps = if sink_mps.is_finite() {
            sink_mps.clamp(0.0, MAX_SINKING_AIR_MPS)
        } else {
            0.0
        };
    }

    pub fn sinking_air_mps(&self) -> f64 {
        self.sinking_air_mps
    }

    /// Sets the downwind trim (non-finite values are ignored). It matters
    /// until the base turn begins.
    pub fn set_downwind_trim(&mut self, trim_m: f64) {
        if trim_m.is_finite() {
            self.downwind_trim_m = trim_m;
        }
    }

    /// Whether a trim still changes the pattern: the base turn has not begun.
    pub fn trim_pending(&self) -> bool {
        self.phase < Phase::Approach || matches!(self.leg, Leg::Downwind { .. })
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn leg(&self) -> Leg {
        self.leg
    }

    /// Energy surplus when the loiter was entered (or the approach begun
    /// without one), m of height; `None` before that.
    pub fn margin_m(&self) -> Option<f64> {
        self.margin_m
    }

    fn start_pattern(&mut self, downwind_m: f64) {
        self.phase = Phase::Approach;
        self.leg = Leg::Downwind {
            length_m: downwind_m,
        };
    }

    /// How far before a turn's end point its exit is taken, rad of the
    /// circle: the carrot's lookahead, within 0.05–0.5.
    fn exit_window_rad(&self, g: &LandingGeometry) -> f64 {
        (self.cfg.lookahead_m / g.loiter_radius_m).clamp(0.05, 0.5)
    }

    fn start_direct_final(&mut self, from: Vector2<f64>) {
        self.phase = Phase::Approach;
        self.leg = if self.beside_final(from) {
            Leg::Final {
                start_ne_m: self.geometry.approach_start_ne_m,
            }
        } else {
            Leg::Intercept {
                from_ne_m: from,
                join_to_go_m: self.geometry.final_length_m,
            }
        };
    }

    /// Whether `p` is beside the first half of the final, within two turn
    /// radii of it: from there the final's own line joins it sooner than U
    /// does. An aircraft cutting across from the loiter circle (which
    /// touches the final at U) is there, often heading away from U: going
    /// back to U cost it a turn of 200° or more and, in fast time, 1 km of
    /// its glide.
    fn beside_final(&self, p: Vector2<f64>) -> bool {
        let g = &self.geometry;
        let (along, cross) = (
            (p - g.approach_start_ne_m).dot(&g.runway_dir),
            (p - g.approach_start_ne_m).dot(&g.runway_right),
        );
        (0.0..=0.5 * g.final_length_m).contains(&along) && cross.abs() <= 2.0 * g.loiter_radius_m
    }

    /// Where a straight-in final begins for an aircraft at `p` flying
    /// `course_rad` with `surplus_m` of height over the direct approach:
    /// the point of the extended centreline abeam of it, when it is there
    /// already (at or before U, within [`STRAIGHT_IN_CROSS_TURN_RADII`] of
    /// the line, heading within [`STRAIGHT_IN_COURSE_RAD`] of the runway's)
    /// and the surplus is within what the final's S-turns can fly off
    /// ([`S_TURN_CAPACITY_FRAC`] of the height of its part before they
    /// stop). Else `None`: the loiter circle beside U takes the surplus.
    /// Why: flown to the circle, an aircraft arriving along the centreline
    /// turned away from the runway at U and cut back across (trial 1's
    /// glider 5 km out on the centreline, 150 m high: 586 m short).
    fn straight_in(
        &self,
        p: Vector2<f64>,
        course_rad: f64,
        surplus_m: f64,
    ) -> Option<Vector2<f64>> {
        let g = &self.geometry;
        let rel = p - g.aim_ne_m;
        let along = rel.dot(&g.runway_dir);
        let cross = rel.dot(&g.runway_right);
        let to_go = -along;
        let aligned = to_go >= g.final_length_m
            && cross.abs() <= STRAIGHT_IN_CROSS_TURN_RADII * g.loiter_radius_m
            && wrap_pi(course_rad - g.runway.heading_rad).abs() <= STRAIGHT_IN_COURSE_RAD;
        if !aligned || self.cfg.s_turn_max_rad <= 0.0 {
            return None;
        }
        let weave_m = (to_go - g.short_final_m).max(0.0);
        let capacity_m = S_TURN_CAPACITY_FRAC * weave_m * g.final_slope;
        (surplus_m <= capacity_m).then(|| g.aim_ne_m + along * g.runway_dir)
    }

    /// The course of the S-turns on the final when `high_m` above its path
    /// with `to_go_m` to the aim point; `None` when none are flown (not
    /// high enough, too close, or turned off). The offset grows with the
    /// height to fly off, and far above the path beyond the usual largest
    /// ([`S_TURN_WIDE_BAND_M`]); the turn reverses half a turn radius
    /// beside the centreline, further out when wide.
    fn s_turn_course(
        &mut self,
        p: Vector2<f64>,
        high_m: f64,
        to_go_m: f64,
        wind_ne_mps: Vector2<f64>,
        airspeed_tas_mps: f64,
    ) -> Option<f64> {
        let g = &self.geometry;
        let max = self.cfg.s_turn_max_rad;
        if self.weave_over || max <= 0.0 || high_m <= S_TURN_START_M || to_go_m <= g.short_final_m {
            return None;
        }
        let cross = (p - g.aim_ne_m).dot(&g.runway_right);
        let wide = self.cfg.s_turn_wide_max_rad;
        let wide_share = if wide > max {
            let weave_left_m = to_go_m - g.short_final_m;
            // Coming back from beside the final costs height: the carrot
            // turns the aircraft back nearly square to the centreline, so
            // most of the way back is track without progress.
            let return_m = S_TURN_RETURN_TRACK_M_PER_CROSS_M * cross.abs() * g.final_slope;
            let beyond_m = high_m - S_TURN_START_M - S_TURN_FULL_M - return_m;
            let opening = (beyond_m / S_TURN_WIDE_BAND_M).clamp(0.0, 1.0);
            let room = ((weave_left_m - cross.abs()) / g.loiter_radius_m).clamp(0.0, 1.0);
            opening * room
        } else {
            0.0
        };
        let half_width = (S_TURN_HALF_WIDTH_TURN_RADII
            + wide_share * (S_TURN_WIDE_HALF_WIDTH_TURN_RADII - S_TURN_HALF_WIDTH_TURN_RADII))
            * g.loiter_radius_m;
        let offset = (max + wide_share * (wide - max))
            * ((high_m - S_TURN_START_M) / S_TURN_FULL_M).clamp(0.0, 1.0);
        // The way back has to fit before the aircraft is to be lined up
        // ([`S_TURN_ALIGNED_TURN_RADII`] before the aim point, inside the
        // short final, before the flare): from a leg heading out at
        // `offset`, the half turn back (2 r sin θ along), the leg back
        // across (|cross| / tan θ) and the turn onto the centreline
        // (r sin θ). Heading out, the turn back begins as soon as that no
        // longer fits; heading out with no room even for a leg from the
        // centreline, the S-turns are over and the carrot lines the
        // aircraft up. Why: reversing only at the half width, a last leg
        // began 300 m before the stop; the aircraft was 155 m beside the
        // final there, heading 46° away, went out to 310 m, and came back
        // banked 24° down to 13 m above the runway, landing 30 m short and
        // 13 m beside it (built-in campaign seed 142, case 15: turbulence
        // 24 %). Lined up at the stop instead, the end of the weave was
        // lost: trial 1 in still air landed 216 m past its target.
        let r = g.loiter_radius_m;
        let to_line_up_m = to_go_m - S_TURN_ALIGNED_TURN_RADII * r;
        // A tailwind carries the aircraft along for as long as all that
        // takes (the turns, 3θ r / V, and the leg back, |cross| / V sin θ):
        // in 12 m/s of it, reversing on the still-air distance, a weave was
        // still 290 m out 1.5 km before the aim point and came back across
        // the centreline twice below 100 m (built-in seed 141, case 28). A
        // headwind shortens it: on the still-air distance, paper weather 1
        // (7 m/s of headwind on the final) cut its weave early and landed
        // 670 m along instead of 428.
        let tailwind_mps = wind_ne_mps.dot(&g.runway_dir);
        let v = airspeed_tas_mps.max(1.0);
        let (sin, tan) = (offset.sin(), offset.tan().max(1e-3));
        let way_back_m = |cross_m: f64| {
            let air_m = 3.0 * r * sin + cross_m.abs() / tan;
            let time_s = (3.0 * offset * r + cross_m.abs() / sin.max(1e-3)) / v;
            (air_m + tailwind_mps * time_s).max(0.0)
        };
        // (On the centreline, within a metre, counts as heading out.)
        let heading_out = self.weave_sign * cross >= -1.0;
        if heading_out && way_back_m(0.0) >= to_line_up_m {
            self.weave_over = true;
            return None;
        }
        if self.weave_sign * cross >= half_width
            || (heading_out && way_back_m(cross) >= to_line_up_m)
        {
            self.weave_sign = -self.weave_sign;
        }
        Some(wrap_2pi(g.runway.heading_rad + self.weave_sign * offset))
    }

    /// One guidance step from the aircraft state and the wind estimate.
    pub fn update(
        &mut self,
        s: &GliderState,
        wind_ne_mps: [f64; 2],
        glider: &GliderParams,
    ) -> GuidanceOutput {
        let g = self.geometry;
        let p = if s.north_m.is_finite() && s.east_m.is_finite() {
            s.pos_ne_m()
        } else {
            g.aim_ne_m
        };
        let wind = Vector2::new(wind_ne_mps[0], wind_ne_mps[1]);
        let wind = if wind.x.is_finite() && wind.y.is_finite() {
            wind
        } else {
            Vector2::zeros()
        };
        let h = if s.height_m.is_finite() {
            s.height_m
        } else {
            g.contact_height_m
        };
        // The wheels' height above the runway (see `contact_height_m`).
        let agl = h - g.contact_height_m;
        // Energy height: speed above best glide is height the glider can still
        // trade ((V² − V*²)/2g in true airspeed); it counts for the decisions.
        // One density evaluation per update: true airspeeds at this height.
        let k_tas = glider.tas_factor(h);
        let v_now = k_tas
            * if s.airspeed_mps.is_finite() {
                s.airspeed_mps
            } else {
                glider.best_glide_mps
            };
        let v_tas = k_tas * glider.best_glide_mps;
        let h_energy = h + ((v_now * v_now - v_tas * v_tas) / (2.0 * G_MPS2)).clamp(-50.0, 500.0);
        let hyst = self.cfg.hysteresis_m;
        let dir = g.runway_dir;
        // Height needed to glide straight to a final joined `join_to_go_m`
        // before the aim point and down that final, and the cosine of the
        // heading change onto it there (one distance and direction for
        // both; the angle itself only where it is asked for); at U:
        // the direct approach, which the cruise and the loiter ask for, and
        // the intercept with the turn (computed when they do).
        let need_and_turn_cos_via = |join_to_go_m: f64| {
            let to_start = g.aim_ne_m - join_to_go_m * dir - p;
            let dist_m = to_start.norm();
            let cruise_dir = if dist_m > 1.0 { to_start / dist_m } else { dir };
            let (vg_direct, _) = ground_speed_along(cruise_dir, v_tas, wind);
            let direct_slope = glider.sink_eas_mps(glider.best_glide_mps, 0.0) * k_tas / vg_direct;
            (
                g.height_needed_joining(dist_m, join_to_go_m, direct_slope),
                cruise_dir.dot(&dir),
            )
        };
        let need_direct = || need_and_turn_cos_via(g.final_length_m).0;
        // ... with the turn onto the final (at the loiter's radius and
        // slope), which a join further out asks up to a half turn of: it
        // is placed with it.
        let need_joining = |join_to_go_m: f64| {
            let (need_m, turn_cos) = need_and_turn_cos_via(join_to_go_m);
            need_m + turn_cos.clamp(-1.0, 1.0).acos() * g.loiter_radius_m * g.loiter_slope
        };

        // Transitions: forward only, each with its hysteresis band.
        if self.phase < Phase::Flare && agl <= glider.flare_height_m {
            self.phase = Phase::Flare;
            self.flare_entry_sink_mps = s.climb_mps.is_finite().then_some(-s.climb_mps);
        }
        if self.phase == Phase::Cruise {
            // At the circle, or at the end of the cruise line (which a gust
            // can push the aircraft past a little wide of the circle).
            let line_done = carrot::short_of_end_m(p, self.cruise_from, self.cruise_to)
                .is_some_and(|short| short <= 0.0);
            let near_circle =
                (p - g.loiter_center_ne_m).norm() <= g.loiter_radius_m + hyst || line_done;
            let need_direct = need_direct();
            if h_energy <= need_direct + hyst {
                // Too low for a pattern: straight for the final.
                self.margin_m.get_or_insert(h_energy - need_direct);
                self.start_direct_final(p);
            } else if let Some(start) = self.straight_in(p, s.course_rad(), h_energy - need_direct)
            {
                // On the extended centreline with a surplus the final's
                // S-turns can fly off: a straight-in, not a circle beside it.
                self.margin_m.get_or_insert(h_energy - need_direct);
                self.phase = Phase::Approach;
                self.leg = Leg::Final { start_ne_m: start };
            } else if near_circle {
                let arc = g.arc_to_downwind_joined(p, self.exit_window_rad(&g));
                self.margin_m
                    .get_or_insert(h_energy - g.height_needed_for_arc(arc));
                self.phase = Phase::Loiter;
            }
        }
        // The arc to U' while loitering, for the exit decision and the
        // distance to go (one atan2 per step: the planner's hot loop).
        let mut loiter_arc = None;
        if self.phase == Phase::Loiter {
            let window = self.exit_window_rad(&g);
            let arc = g.arc_to_downwind_joined(p, window);
            loiter_arc = Some(arc);
            let need_on_circle = g.height_needed_for_arc(arc);
            if arc > std::f64::consts::PI {
                self.decided_this_pass = false;
            }
            if h + hyst < need_on_circle && h + hyst < need_direct() {
                // Cannot afford the way round: cut across to the final.
                // (Cutting across as soon as the way round is beyond reach
                // was tried: on JSBSim seed 121 it undid "one more lap"
                // decisions in sinking air and arrived a lap high, decisive
                // switches 5 -> 18 of 100 cases.)
                self.start_direct_final(p);
            } else if arc <= window && !self.decided_this_pass {
                self.decided_this_pass = true;
                let surplus = h - g.cutoff_height_m;
                if surplus <= g.lap_loss_m() + hyst {
                    self.start_pattern(g.downwind_for(surplus));
                }
            }
        }

        // The final's path height above the origin `to_go` before the aim
        // point, at the still-air glide slope of the moment (this wind) and
        // in the air it is sinking in (`set_sinking_air`), with the planned
        // margins.
        let sinking_air_mps = self.sinking_air_mps;
        let final_path_now = |to_go: f64| {
            let (vg, _) = ground_speed_along(dir, v_tas, wind);
            let slope =
                (glider.sink_eas_mps(glider.best_glide_mps, 0.0) * k_tas + sinking_air_mps) / vg;
            g.contact_height_m + g.final_path_height_now_m(to_go, slope)
        };

        // Legs of the approach.
        let mut downwind_now_m = 0.0;
        if self.phase >= Phase::Approach {
            match self.leg {
                Leg::Downwind { length_m } => {
                    let planned = (length_m + self.downwind_trim_m).max(0.0);
                    let along = (p - g.downwind_start_ne_m).dot(&(-dir));
                    self.downwind_entry.get_or_insert((along, h_energy));
                    // What the measured sinking air will take over the rest
                    // of the pattern (the leg left, the base, the final), if
                    // it lasts: the leg is shortened for it now, while there
                    // is still a leg to shorten.
                    let rest_m = (planned - along).max(0.0)
                        + std::f64::consts::PI * g.loiter_radius_m
                        + g.final_length_m;
                    let debt_m = self.sinking_air_mps * rest_m / v_tas.max(1.0);
                    downwind_now_m = self.downwind_length_m(planned, along, h_energy - debt_m);
                    if along >= downwind_now_m {
                        // The base turn begins abeam of here (a leg cut
                        // short by sinking air turns at once).
                        let at = along.max(0.0);
                        self.leg = Leg::Base {
                            center_ne_m: g.loiter_center_ne_m - at * dir,
                            final_start_ne_m: g.approach_start_ne_m - at * dir,
                        };
                    }
                }
                Leg::Base {
                    center_ne_m,
                    final_start_ne_m,
                } => {
                    let arc = g.arc(center_ne_m, p, final_start_ne_m);
                    let window = self.exit_window_rad(&g);
                    if arc <= window || arc >= 1.5 * std::f64::consts::PI {
                        self.leg = Leg::Final {
                            start_ne_m: final_start_ne_m,
                        };
                        let to_go = (g.aim_ne_m - p).dot(&dir).max(0.0);
                        self.final_entry_excess_m = Some(h_energy - final_path_now(to_go));
                    }
                }
                Leg::Intercept {
                    from_ne_m,
                    join_to_go_m,
                } => {
                    // Beside the first half of the final, the final's own
                    // line joins it sooner than U does: abeam is nearest.
                    let beside = self.beside_final(p);
                    let nearest_m = if beside {
                        (g.aim_ne_m - p).dot(&dir)
                    } else {
                        g.final_length_m
                    };
                    let join_m = intercept_join_to_go_m(
                        h_energy - hyst,
                        nearest_m,
                        g.final_length_m,
                        join_to_go_m,
                        need_joining,
                    );
                    self.leg = Leg::Intercept {
                        from_ne_m,
                        join_to_go_m: join_m,
                    };
                    // On to the final once the join is within a look-ahead,
                    // abeam, or the intercept line is flown to its end: an
                    // aircraft that turned round onto it can pass U wide,
                    // and the line's carrot runs on past U (it flew away
                    // from the runway until the ground).
                    let join = g.aim_ne_m - join_m * dir;
                    let abeam = beside && join_m <= nearest_m;
                    let line_done = || {
                        carrot::short_of_end_m(p, from_ne_m, join)
                            .is_none_or(|short| short <= self.cfg.lookahead_m)
                    };
                    if abeam {
                        self.leg = Leg::Final {
                            start_ne_m: g.approach_start_ne_m,
                        };
                    } else if (join - p).norm() <= self.cfg.lookahead_m || line_done() {
                        self.leg = Leg::Final { start_ne_m: join };
                    }
                }
                Leg::Final { .. } => {}
            }
        }

        let mut flags = g.flags;
        let circle_ff = |center_dist_vg: f64| {
            let vg = center_dist_vg.max(0.5 * v_tas);
            g.turn_sign * (vg * vg / (G_MPS2 * g.loiter_radius_m)).atan()
        };
        let to_aim_along = (g.aim_ne_m - p).dot(&dir);
        let lead = if g.turn_sign < 0.0 {
            self.lead.mirrored()
        } else {
            self.lead
        };
        let mut s_turning = false;
        let mut energy_above_path_m = None;
        let (carrot, bank_ff, airspeed_sp, to_go): (Carrot, f64, f64, f64) =
            match (self.phase, self.leg) {
                (Phase::Cruise, _) => {
                    let c = carrot::line(p, self.cruise_from, self.cruise_to, self.cfg.lookahead_m);
                    let to_go = (g.loiter_center_ne_m - p).norm() + g.final_length_m;
                    (c, 0.0, speed_to_fly(glider, &c, p, wind), to_go)
                }
                (Phase::Loiter, _) => {
                    let c =
                        carrot::circle_with_lead(p, g.loiter_center_ne_m, g.loiter_radius_m, lead);
                    let to_go = loiter_arc.unwrap_or_else(|| g.arc_to_downwind(p))
                        * g.loiter_radius_m
                        + std::f64::consts::PI * g.loiter_radius_m
                        + g.final_length_m;
                    (
                        c,
                        circle_ff(s.groundspeed_mps()),
                        glider.best_glide_mps,
                        to_go,
                    )
                }
                (_, Leg::Downwind { .. }) => {
                    let length_m = downwind_now_m;
                    let end = g.downwind_start_ne_m - length_m * dir;
                    let c = carrot::line(p, g.downwind_start_ne_m, end, self.cfg.lookahead_m);
                    let to_go = (end - p).norm()
                        + std::f64::consts::PI * g.loiter_radius_m
                        + g.final_length_m
                        + length_m;
                    (c, 0.0, glider.best_glide_mps, to_go)
                }
                (
                    _,
                    Leg::Base {
                        center_ne_m,
                        final_start_ne_m,
                    },
                ) => {
                    let c = carrot::circle_with_lead(p, center_ne_m, g.loiter_radius_m, lead);
                    let to_go = g.arc(center_ne_m, p, final_start_ne_m) * g.loiter_radius_m
                        + to_aim_along.max(0.0);
                    (
                        c,
                        circle_ff(s.groundspeed_mps()),
                        glider.best_glide_mps,
                        to_go,
                    )
                }
                (
                    _,
                    Leg::Intercept {
                        from_ne_m,
                        join_to_go_m,
                    },
                ) => {
                    let join = g.aim_ne_m - join_to_go_m * dir;
                    let c = carrot::line(p, from_ne_m, join, self.cfg.lookahead_m);
                    let to_go = (join - p).norm() + join_to_go_m;
                    (c, 0.0, speed_to_fly(glider, &c, p, wind), to_go)
                }
                (_, Leg::Final { start_ne_m }) => {
                    let mut c = carrot::line(p, start_ne_m, g.aim_ne_m, self.cfg.lookahead_m);
                    let to_go = to_aim_along.max(0.0);
                    // Above the glide path fly faster (a steeper glide); below it,
                    // best glide is all there is.
                    let high_m = h - final_path_now(to_go);
                    let v = if self.phase == Phase::Flare {
                        glider.touchdown_airspeed_mps
                    } else {
                        (speed_to_fly(glider, &c, p, wind) + 0.05 * high_m.max(0.0))
                            .min(1.3 * glider.best_glide_mps)
                    };
                    if self.phase != Phase::Flare {
                        energy_above_path_m = Some(h_energy - final_path_now(to_go));
                        if let Some(course) = self.s_turn_course(p, high_m, to_go, wind, v_tas) {
                            c.course_sp_rad = course;
                            s_turning = true;
                        }
                    }
                    (c, 0.0, v, to_go)
                }
            };
        flags.degenerate_geometry |= carrot.degenerate;
        let course = if carrot.course_sp_rad.is_finite() {
            carrot.course_sp_rad
        } else {
            g.runway.heading_rad
        };
        // The circle's bank feed-forward holds a circle the aircraft is
        // flying along; while it still captures it (heading across it, or
        // the wrong way) the feed-forward fought the course loop: entering
        // a clockwise circle heading for its centre, 25° of right bank
        // against 24° of left from the loop flew it straight through the
        // middle, where the arc to U' is noise (the fast-time and the live
        // flight then took different laps). Weighted by the alignment.
        // cos(course error) as the dot product of the carrot direction and
        // the ground velocity: no trigonometry in the hot loop.
        let bank_ff = if bank_ff == 0.0 {
            0.0
        } else {
            let to = carrot.carrot_ne_m - p;
            let v = Vector2::new(s.vel_ne_mps[0], s.vel_ne_mps[1]);
            let align = if to.norm() > carrot::DEGENERATE_M && v.norm() >= 0.1 {
                to.dot(&v) / (to.norm() * v.norm())
            } else {
                // No carrot direction or no ground velocity: the angles.
                wrap_pi(course - s.course_rad()).cos()
            };
            bank_ff
                * if align.is_finite() {
                    align.max(0.0)
                } else {
                    0.0
                }
        };
        GuidanceOutput {
            phase: self.phase,
            course_sp_rad: course,
            airspeed_sp_mps: airspeed_sp.clamp(glider.min_airspeed_mps, glider.max_airspeed_mps),
            bank_ff_rad: if bank_ff.is_finite() && self.phase != Phase::Flare {
                bank_ff
            } else {
                0.0
            },
            height_agl_m: agl,
            distance_to_go_m: if to_go.is_finite() { to_go } else { 0.0 },
            climb_sp_mps: (self.phase == Phase::Flare).then(|| {
                let glide_sink = glider.sink_tas_mps(glider.best_glide_mps, 0.0, g.runway.height_m);
                let sink_td = 0.5_f64.min(0.5 * glide_sink);
                // The law starts from the sink the flare began with, when
                // it is less than the glide's: started from the glide's,
                // it asked an aircraft sinking 2.5 m/s (a path held, a
                // gust) for 3.7, pitched it 5° nose down at 8 m, and the
                // sink it then built did not come off before the ground
                // (JSBSim, 2.7–2.8 m/s at contact). Not below half the
                // glide's: a gust's reading is no reason for a steep flare.
                let entry_sink = self
                    .flare_entry_sink_mps
                    .map_or(glide_sink, |v| v.clamp(0.5 * glide_sink, glide_sink));
                flare_climb_mps(agl, glider.flare_height_m, entry_sink, sink_td)
            }),
            s_turning,
            energy_above_path_m: energy_above_path_m.filter(|m| m.is_finite()),
            flags,
        }
    }
}

#[cfg(test)]
mod tests;
