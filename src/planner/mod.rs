//! The feasibility planner: fly every candidate site in fast time with the
//! planning model and the *same* guidance and control the daemon flies
//! online, judge each landing, rank the feasible ones (the paper's
//! Algorithm 1). Also the reachable footprint, for display.

pub mod calibration;
pub mod setup;

use std::time::Instant;

use nalgebra::Vector2;
use rayon::prelude::*;
use serde::Serialize;

use crate::control::{AttitudeTarget, PathFollower};
use crate::guidance::{Guidance, LandingGeometry, Phase, Runway};
use crate::model::weather::WindSample;
use crate::model::{self, GliderState, ModelInput};
use crate::params::daemon::SiteSelection;
use crate::units::wrap_pi;
pub use setup::Setup;

/// The coarse step is this many fine steps...
const COARSE_STEP_FACTOR: f64 = 8.0;
/// ...but never longer than this, s (the bank lag is 1 s or more).
const COARSE_STEP_MAX_S: f64 = 1.0;
/// Coarse steps only this far above the runway, m; the flare and the last
/// part of the final are flown at the fine step.
const COARSE_ABOVE_AGL_M: f64 = 60.0;
/// Wind samples are flown at this multiple of the planner's step: they only
/// have to say "lands" or "does not" (a test checks they agree with the fine
/// step on the paper's scenarios).
pub const SAMPLE_STEP_FACTOR: f64 = 2.5;

/// A fast-time final that begins within this of its planned path (energy
/// height) needs no downwind trim, m.
const TRIM_TOLERANCE_M: f64 = 3.0;

/// Largest downwind trim either way, m: beyond this the surplus is a lap's
/// business.
const TRIM_MAX_M: f64 = 3000.0;

/// One point of a flown or predicted track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub t_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub height_m: f64,
    pub airspeed_mps: f64,
    pub bank_rad: f64,
    pub phase: Phase,
}

/// Where and how the glider met the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Touchdown {
    pub t_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    /// From the threshold along the runway heading.
    pub along_m: f64,
    /// Right of the centreline positive.
    pub cross_m: f64,
    /// Heading (air velocity) minus runway heading, (−π, π].
    pub heading_err_rad: f64,
    pub sink_mps: f64,
    pub airspeed_mps: f64,
    pub bank_rad: f64,
}

/// A whole closed-loop flight to one runway.
#[derive(Debug, Clone, Serialize)]
pub struct Flight {
    pub track: Vec<TrackPoint>,
    pub touchdown: Option<Touchdown>,
    pub geometry: LandingGeometry,
    /// Height surplus at loiter entry (or direct approach), m.
    pub margin_m: Option<f64>,
    /// Energy height above the final's path where the final began after
    /// the base turn, m ([`Guidance::final_entry_excess_m`]).
    pub final_entry_excess_m: Option<f64>,
    /// After the start, above 10 m over the runway.
    pub min_airspeed_mps: f64,
    pub max_bank_rad: f64,
    pub max_pitch_sp_rad: f64,
    pub min_pitch_sp_rad: f64,
    /// (phase, time entered).
    pub phases: Vec<(Phase, f64)>,
    pub end_t_s: f64,
}

impl Flight {
    /// Seconds flown in each phase, in the DAG's order (cruise, loiter,
    /// approach, flare); a skipped phase has 0. Why one site lands sooner
    /// than another: the spiral sinks faster than the straight glide.
    pub fn phase_durations_s(&self) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (i, &(phase, from_s)) in self.phases.iter().enumerate() {
            let to_s = self.phases.get(i + 1).map_or(self.end_t_s, |p| p.1);
            out[phase as usize] += (to_s - from_s).max(0.0);
        }
        out
    }
}

/// Flies `start` to `runway` until touchdown or `t_max_s`. Guidance and the
/// geometry use `wind_estimate_ne_mps`; the plant flies `plant_wind` (the same
/// steady wind in the planner, the scenario's weather in `masc sim`).
pub fn fly(
    setup: &Setup,
    start: &GliderState,
    runway: Runway,
    wind_estimate: &mut dyn FnMut(f64) -> [f64; 2],
    plant_wind: &mut dyn FnMut(f64, f64, f64) -> WindSample,
    t_max_s: f64,
    record_every_s: f64,
) -> Flight {
    let w0 = wind_estimate(start.height_m);
    let pattern = Pattern::fresh(setup, start, runway, w0);
    fly_pattern(
        setup,
        start,
        pattern,
        wind_estimate,
        plant_wind,
        t_max_s,
        record_every_s,
    )
}

/// A landing pattern in progress: the guidance with its phase memory and the
/// path follower with its integrators. The executive hands its live one to
/// the re-plan, so the site being flown is predicted as it is being flown
/// (from mid-loiter, say), not as a fresh start would fly it.
#[derive(Debug, Clone)]
pub struct Pattern {
    pub guidance: Guidance,
    pub follower: PathFollower,
}

impl Pattern {
    /// A new pattern to `runway` from `start`, placed in the wind `wind_ne_mps`.
    pub fn fresh(
        setup: &Setup,
        start: &GliderState,
        runway: Runway,
        wind_ne_mps: [f64; 2],
    ) -> Self {
        let geometry =
            LandingGeometry::new(runway, start, wind_ne_mps, &setup.glider, &setup.guidance);
        Self {
            guidance: Guidance::new(geometry, start, setup.guidance),
            follower: PathFollower::new(setup.control),
        }
    }
}

/// [`fly`] continuing `pattern` from `start`.
pub fn fly_pattern(
    setup: &Setup,
    start: &GliderState,
    pattern: Pattern,
    wind_estimate: &mut dyn FnMut(f64) -> [f64; 2],
    plant_wind: &mut dyn FnMut(f64, f64, f64) -> WindSample,
    t_max_s: f64,
    record_every_s: f64,
) -> Flight {
    let mut fast = FastTime::new(setup, start, pattern, t_max_s, record_every_s);
    fast.run(setup, wind_estimate, plant_wind, None);
    fast.finish()
}

/// A fast-time flight in progress: the aircraft, its pattern and what has
/// been recorded so far.
#[derive(Debug, Clone)]
struct FastTime {
    s: GliderState,
    guidance: Guidance,
    follower: PathFollower,
    flight: Flight,
    next_record: f64,
    t_max_s: f64,
    record_every_s: f64,
    /// A flight that only has to say "lands" or "does not" (a wind
    /// sample) stops, without a touchdown, as soon as the site is
    /// [`beyond_reach`] in this wind before its approach, or the judge is
    /// bound to refuse it ([`refused_whatever_follows`]; in the 100-site
    /// bench that cut the samples' work by a sixth, most of it flown past
    /// an arrival margin already too small).
    give_up_in_wind: Option<[f64; 2]>,
}

/// A flight that may give up checks its reach this often, in steps.
const REACH_CHECK_STEPS: u32 = 20;

/// A flight as it was at the last step before its approach began, where a
/// flight in steady wind resumes with another downwind trim (the trim is
/// first read in the step that begins the approach, so everything before
/// is the same whatever the trim). The track and phases are kept as their
/// lengths: the finished flight holds them.
#[derive(Debug, Clone)]
struct BeforeApproach {
    at: FastTime,
    track_len: usize,
    phases_len: usize,
}

impl BeforeApproach {
    /// `finished` resumed from here with `trim_m`: the same flight up to
    /// here, its pattern about to fly the approach with the new trim.
    fn resume(&self, finished: &Flight, trim_m: f64) -> FastTime {
        let mut at = self.at.clone();
        at.guidance.set_downwind_trim(trim_m);
        at.flight.track = finished.track[..self.track_len].to_vec();
        at.flight.phases = finished.phases[..self.phases_len].to_vec();
        at
    }
}

impl FastTime {
    fn new(
        setup: &Setup,
        start: &GliderState,
        pattern: Pattern,
        t_max_s: f64,
        record_every_s: f64,
    ) -> Self {
        let glider = &setup.glider;
        let mut s = *start;
        // The live bank can be a degree past the envelope (the autopilot's
        // overshoot in turbulence): that is not the plan's doing, and judged
        // as such it made a re-plan abandon a good site. The plan starts inside.
        s.bank_rad = s.bank_rad.clamp(-glider.bank_max_rad, glider.bank_max_rad);
        let Pattern { guidance, follower } = pattern;
        let capacity = ((t_max_s - s.t_s) / record_every_s.max(setup.step_s)).clamp(16.0, 20_000.0);
        let flight = Flight {
            track: Vec::with_capacity(capacity as usize),
            touchdown: None,
            geometry: guidance.geometry,
            margin_m: None,
            final_entry_excess_m: None,
            min_airspeed_mps: f64::INFINITY,
            max_bank_rad: 0.0,
            max_pitch_sp_rad: f64::NEG_INFINITY,
            min_pitch_sp_rad: f64::INFINITY,
            phases: vec![(guidance.phase(), s.t_s)],
            end_t_s: s.t_s,
        };
        Self {
            next_record: s.t_s,
            s,
            guidance,
            follower,
            flight,
            t_max_s,
            record_every_s,
            give_up_in_wind: None,
        }
    }

    /// What resuming needs of this flight now, without its recorded vectors.
    fn before_approach(&self) -> BeforeApproach {
        BeforeApproach {
            at: FastTime {
                s: self.s,
                guidance: self.guidance.clone(),
                follower: self.follower.clone(),
                flight: Flight {
                    track: Vec::new(),
                    phases: Vec::new(),
                    ..self.flight
                },
                ..*self
            },
            track_len: self.flight.track.len(),
            phases_len: self.flight.phases.len(),
        }
    }

    /// Flies until touchdown or `t_max_s`. With `before_approach`, keeps
    /// there the flight as it was at the last step before its approach.
    fn run(
        &mut self,
        setup: &Setup,
        wind_estimate: &mut dyn FnMut(f64) -> [f64; 2],
        plant_wind: &mut dyn FnMut(f64, f64, f64) -> WindSample,
        mut before_approach: Option<&mut BeforeApproach>,
    ) {
        let glider = &setup.glider;
        let cruise_glider = &*setup.cruise_glider();
        let fine = glider.factors(setup.step_s);
        // Far above the runway in the cruise and the spiral nothing is decided
        // within a second: a coarser step there costs no accuracy that matters
        // (a test compares both) and makes the fast-time flight 3× cheaper.
        let coarse = glider.factors(
            (COARSE_STEP_FACTOR * setup.step_s)
                .min(COARSE_STEP_MAX_S)
                .max(setup.step_s),
        );
        let runway = self.flight.geometry.runway;
        let contact_height_m = self.flight.geometry.contact_height_m;
        let verdict_only = self.give_up_in_wind.is_some();
        let mut steps = 0u32;
        while self.s.t_s < self.t_max_s {
            steps = steps.wrapping_add(1);
            // Before the approach the threshold is still ahead; later the
            // aircraft can be past it, over the runway, and still land.
            if let Some(w) = self.give_up_in_wind {
                if steps.is_multiple_of(REACH_CHECK_STEPS)
                    && self.guidance.phase() < Phase::Approach
                    && beyond_reach(setup, &self.s, w, &runway)
                {
                    break;
                }
            }
            if let Some(keep) = before_approach.as_deref_mut() {
                if self.guidance.phase() < Phase::Approach {
                    *keep = self.before_approach();
                }
            }
            let Self {
                s,
                guidance,
                follower,
                flight,
                next_record,
                record_every_s,
                ..
            } = self;
            let wind_est = wind_estimate(s.height_m);
            let g = guidance.update(s, wind_est, glider);
            if g.phase != flight.phases.last().map_or(Phase::Cruise, |p| p.0) {
                flight.phases.push((g.phase, s.t_s));
            }
            let f = if g.phase < Phase::Flare && g.height_agl_m > COARSE_ABOVE_AGL_M {
                &coarse
            } else {
                &fine
            };
            let dt = f.dt_s;
            let target: AttitudeTarget =
                follower.update(&g, s.course_rad(), s.airspeed_mps, s.climb_mps, dt);
            let input = ModelInput {
                bank_sp_rad: target.roll_sp_rad,
                airspeed_sp_mps: target.airspeed_sp_mps,
                flare_climb_mps: g.climb_sp_mps,
            };
            let w = plant_wind(s.t_s, s.height_m, dt);
            if s.t_s >= *next_record {
                flight.track.push(point(s, g.phase));
                *next_record += *record_every_s;
            }
            // The lags are the same in both models; only the sink differs.
            let plant = if g.phase < Phase::Approach {
                cruise_glider
            } else {
                glider
            };
            model::step_with(plant, f, s, &input, w.ne_mps, w.up_mps);
            if s.height_m - runway.height_m > 10.0 {
                flight.min_airspeed_mps = flight.min_airspeed_mps.min(s.airspeed_mps);
            }
            flight.max_bank_rad = flight.max_bank_rad.max(s.bank_rad.abs());
            flight.max_pitch_sp_rad = flight.max_pitch_sp_rad.max(target.pitch_sp_rad);
            flight.min_pitch_sp_rad = flight.min_pitch_sp_rad.min(target.pitch_sp_rad);
            // Contact is the wheels' (the reported position is above them).
            if s.height_m <= contact_height_m {
                let (along_m, cross_m) = runway.along_cross(s.pos_ne_m());
                flight.touchdown = Some(Touchdown {
                    t_s: s.t_s,
                    north_m: s.north_m,
                    east_m: s.east_m,
                    along_m,
                    cross_m,
                    heading_err_rad: wrap_pi(s.heading_rad - runway.heading_rad),
                    sink_mps: -s.climb_mps,
                    airspeed_mps: s.airspeed_mps,
                    bank_rad: s.bank_rad,
                });
                break;
            }
            // A sample, which only has to say "lands safely" or "does not",
            // stops once the envelope is left: nothing after undoes it.
            if verdict_only && envelope_left(setup, flight).is_some() {
                break;
            }
        }
    }

    /// The flight, with its last point.
    fn finish(mut self) -> Flight {
        self.flight
            .track
            .push(point(&self.s, self.guidance.phase()));
        self.flight.margin_m = self.guidance.margin_m();
        self.flight.final_entry_excess_m = self.guidance.final_entry_excess_m();
        self.flight.end_t_s = self.s.t_s;
        self.flight
    }
}

fn point(s: &GliderState, phase: Phase) -> TrackPoint {
    TrackPoint {
        t_s: s.t_s,
        north_m: s.north_m,
        east_m: s.east_m,
        height_m: s.height_m,
        airspeed_mps: s.airspeed_mps,
        bank_rad: s.bank_rad,
        phase,
    }
}

/// Why a site is not feasible.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Infeasible {
    /// Touches down before the threshold (or off to the side before it).
    LandsShort {
        by_m: f64,
    },
    /// Touches down beyond the usable part of the runway
    /// (`planner.touchdown_max_frac`), or past its end.
    OvershootsRunway {
        by_m: f64,
    },
    CannotAlign {
        cross_m: f64,
    },
    EnvelopeViolated {
        what: String,
    },
    MarginTooSmall {
        margin_m: f64,
        min_m: f64,
    },
    /// Crabbed more than the profile's `touchdown.crab_max_deg` at touchdown: the
    /// crosswind is too strong for this runway (the autopilot cannot de-crab
    /// through roll and pitch targets alone).
    CrosswindTooStrong {
        crab_deg: f64,
    },
    /// Lands in the estimated wind, but the estimated probability of a safe
    /// landing is below `planner.min_safe_probability`.
    NotRobust {
        safe_probability: f64,
        /// The share of the sample flights that landed safely, which the
        /// calibration made that probability of.
        sample_safe_share: f64,
    },
    Timeout {
        after_s: f64,
    },
}

impl std::fmt::Display for Infeasible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Infeasible::LandsShort { by_m } => write!(f, "lands short by {by_m:.0} m"),
            Infeasible::OvershootsRunway { by_m } => {
                write!(f, "lands {by_m:.0} m too far along the runway")
            }
            Infeasible::CannotAlign { cross_m } => {
                write!(f, "cannot align: {cross_m:+.0} m off the centreline")
            }
            Infeasible::EnvelopeViolated { what } => write!(f, "envelope violated: {what}"),
            Infeasible::NotRobust {
                safe_probability,
                sample_safe_share,
            } => write!(
                f,
                "a safe landing only {:.0} % likely ({:.0} % of the wind samples)",
                100.0 * safe_probability,
                100.0 * sample_safe_share
            ),
            Infeasible::CrosswindTooStrong { crab_deg } => {
                write!(f, "crosswind: {crab_deg:+.0}° of crab at touchdown")
            }
            Infeasible::MarginTooSmall { margin_m, min_m } => {
                write!(
                    f,
                    "arrival margin {margin_m:.0} m below the minimum {min_m:.0} m"
                )
            }
            Infeasible::Timeout { after_s } => write!(f, "still airborne after {after_s:.0} s"),
        }
    }
}

/// Judges a flight: `None` when it landed on the runway within the envelope.
pub fn judge(setup: &Setup, flight: &Flight, runway: &Runway) -> Option<Infeasible> {
    let Some(td) = flight.touchdown else {
        return Some(Infeasible::Timeout {
            after_s: flight.end_t_s - flight.track.first().map_or(0.0, |p| p.t_s),
        });
    };
    if let Some(v) = envelope_left(setup, flight) {
        return Some(v);
    }
    if td.along_m < 0.0 {
        return Some(Infeasible::LandsShort { by_m: -td.along_m });
    }
    let usable_m = setup.touchdown_max_frac * runway.length_m;
    if td.along_m > usable_m {
        return Some(Infeasible::OvershootsRunway {
            by_m: td.along_m - usable_m,
        });
    }
    if td.cross_m.abs() > runway.width_m / 2.0 {
        return Some(Infeasible::CannotAlign {
            cross_m: td.cross_m,
        });
    }
    if td.heading_err_rad.abs() > setup.crab_max_rad {
        return Some(Infeasible::CrosswindTooStrong {
            crab_deg: td.heading_err_rad.to_degrees(),
        });
    }
    margin_too_small(setup, flight.margin_m)
}

/// The envelope left so far in `flight` (what a later part of the flight
/// cannot undo).
fn envelope_left(setup: &Setup, flight: &Flight) -> Option<Infeasible> {
    let min_v = setup.min_airspeed_frac_of_stall * setup.glider.stall_speed_mps;
    if flight.min_airspeed_mps < min_v - 1e-6 {
        return Some(Infeasible::EnvelopeViolated {
            what: format!(
                "airspeed {:.1} m/s below {:.1} m/s",
                flight.min_airspeed_mps, min_v
            ),
        });
    }
    if flight.max_bank_rad > setup.glider.bank_max_rad + 1e-6 {
        return Some(Infeasible::EnvelopeViolated {
            what: format!("bank {:.1}°", flight.max_bank_rad.to_degrees()),
        });
    }
    None
}

/// The arrival margin (set once, at the loiter entry or the direct final)
/// below the minimum.
fn margin_too_small(setup: &Setup, margin_m: Option<f64>) -> Option<Infeasible> {
    let m = margin_m?;
    (m < setup.arrival_margin_min_m).then_some(Infeasible::MarginTooSmall {
        margin_m: m,
        min_m: setup.arrival_margin_min_m,
    })
}

/// Whether a sample's flight lands safely: on the runway (anywhere along
/// it, within its width) without leaving the envelope. The planning
/// criteria (the first part of the runway, the arrival margin, the crab)
/// are the nominal flight's; a sample asks only what the campaign's
/// `judge::safe` asks of a landing.
pub fn lands_safely(setup: &Setup, flight: &Flight, runway: &Runway) -> bool {
    let Some(td) = flight.touchdown else {
        return false;
    };
    envelope_left(setup, flight).is_none()
        && (0.0..=runway.length_m).contains(&td.along_m)
        && td.cross_m.abs() <= runway.width_m / 2.0
}

/// A site to evaluate: its runway and ranking cost.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub name: String,
    pub runway: Runway,
    pub cost_s: f64,
}

impl Candidate {
    /// The site's runway in `frame`; `file_frame` is the frame of the file
    /// that defined it (needed for local sites).
    pub fn from_site(
        site: &crate::params::Site,
        frame: &crate::geo::LocalFrame,
        file_frame: Option<&crate::geo::LocalFrame>,
    ) -> Self {
        let t = site.threshold_local(frame, file_frame);
        Self {
            name: site.name.clone(),
            runway: Runway {
                threshold_ne_m: Vector2::new(t.north_m, t.east_m),
                height_m: t.height_m,
                heading_rad: site.runway_heading_rad,
                length_m: site.length_m,
                width_m: site.width_m,
            },
            cost_s: site.cost_s,
        }
    }

    /// A field (open ground with no runway of its own, a rally point's)
    /// centred on `centre_ne_m`, laid along `heading_rad`: landed that way
    /// (`name`) and the other ("`<name> (reverse)`"), as a strip landable
    /// both ways.
    pub fn both_ways_on_field(
        name: &str,
        centre_ne_m: Vector2<f64>,
        height_m: f64,
        heading_rad: f64,
        length_m: f64,
        width_m: f64,
    ) -> [Self; 2] {
        let dir = crate::guidance::carrot::unit(heading_rad);
        let forward = Self {
            name: name.to_string(),
            runway: Runway {
                threshold_ne_m: centre_ne_m - 0.5 * length_m * dir,
                height_m,
                heading_rad: crate::units::wrap_2pi(heading_rad),
                length_m,
                width_m,
            },
            cost_s: 0.0,
        };
        let reverse = forward.reversed();
        [forward, reverse]
    }

    /// The same strip landed from its far end ("<name> (reverse)").
    fn reversed(&self) -> Self {
        let r = self.runway;
        Self {
            name: format!("{} (reverse)", self.name),
            runway: Runway {
                threshold_ne_m: r.threshold_ne_m + r.length_m * r.dir(),
                heading_rad: crate::units::wrap_2pi(r.heading_rad + std::f64::consts::PI),
                ..r
            },
            cost_s: self.cost_s,
        }
    }

    /// The site as a candidate, and, for a site that may be landed the other
    /// way, the same strip from its far end ("`<name> (reverse)`").
    pub fn all_from_site(
        site: &crate::params::Site,
        frame: &crate::geo::LocalFrame,
        file_frame: Option<&crate::geo::LocalFrame>,
    ) -> Vec<Self> {
        let forward = Self::from_site(site, frame, file_frame);
        if !site.reciprocal {
            return vec![forward];
        }
        let reverse = forward.reversed();
        vec![forward, reverse]
    }
}

/// The planner's verdict on one site.
#[derive(Debug, Clone, Serialize)]
pub struct SiteEvaluation {
    pub site: String,
    pub feasible: bool,
    pub reason: Option<String>,
    pub infeasible: Option<Infeasible>,
    /// Predicted time from the start state to touchdown, s.
    pub landing_time_s: Option<f64>,
    pub arrival_margin_m: Option<f64>,
    pub touchdown: Option<Touchdown>,
    /// The estimated probability of a safe landing: the share of the
    /// flights in the wind and vertical-air samples around the estimate
    /// that land on the runway within the envelope (`sample_safe_share`),
    /// through the calibration (`planner::calibration`); `None` with one
    /// sample.
    pub safe_probability: Option<f64>,
    /// That share itself, before the calibration.
    pub sample_safe_share: Option<f64>,
    /// The downwind trim the fast-time flight was flown with (see
    /// [`trimmed_flight`]); the glide flown online takes it over.
    pub downwind_trim_m: f64,
    /// The wind estimate along the landing direction at the runway, kt:
    /// positive a tailwind, negative a headwind.
    pub tailwind_kts: f64,
    /// The wind estimate across the runway, kt (unsigned).
    pub crosswind_kts: f64,
    /// Both within the profile's `touchdown.tailwind_max_kts` and
    /// `crosswind_max_kts`.
    pub within_wind_limits: bool,
    pub compute_time_s: f64,
    #[serde(skip)]
    pub flight: Flight,
}

/// The ranked result.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    pub evaluations: Vec<SiteEvaluation>,
    /// Index into `evaluations` of the chosen site.
    pub chosen: Option<usize>,
    pub compute_time_s: f64,
}

impl SiteEvaluation {
    /// The pattern this evaluation judged, to be flown from `start` (the
    /// plan's start): its geometry and its downwind trim.
    pub fn pattern(&self, setup: &Setup, start: &GliderState) -> Pattern {
        let mut p = Pattern {
            guidance: Guidance::new(self.flight.geometry, start, setup.guidance),
            follower: PathFollower::new(setup.control),
        };
        p.guidance.set_downwind_trim(self.downwind_trim_m);
        p
    }
}

impl Plan {
    pub fn chosen(&self) -> Option<&SiteEvaluation> {
        self.chosen.map(|i| &self.evaluations[i])
    }
}

/// [`fly`] in the planner's steady `wind`, known exactly, for up to
/// `max_s` from the start.
pub fn fly_steady(
    setup: &Setup,
    start: &GliderState,
    runway: Runway,
    wind: [f64; 2],
    max_s: f64,
    record_every_s: f64,
) -> Flight {
    let mut plant = move |_, _, _| WindSample {
        ne_mps: wind,
        up_mps: 0.0,
    };
    fly(
        setup,
        start,
        runway,
        &mut |_| wind,
        &mut plant,
        start.t_s + max_s,
        record_every_s,
    )
}

/// [`fly_steady`] continuing `pattern`, for a wind sample: it stops,
/// without a touchdown, once the site is beyond reach from where it is.
fn fly_steady_pattern(
    setup: &Setup,
    start: &GliderState,
    pattern: &Pattern,
    wind: [f64; 2],
    up_mps_at_height: impl Fn(f64) -> f64,
    max_s: f64,
    record_every_s: f64,
) -> Flight {
    let mut plant = move |_, h: f64, _| WindSample {
        ne_mps: wind,
        up_mps: up_mps_at_height(h),
    };
    let mut fast = FastTime::new(
        setup,
        start,
        pattern.clone(),
        start.t_s + max_s,
        record_every_s,
    );
    fast.give_up_in_wind = Some(wind);
    fast.run(setup, &mut |_| wind, &mut plant, None);
    fast.finish()
}

/// Flies `pattern` in the steady `wind`, and where the final begins off its
/// planned path while the downwind leg can still change, once more with the
/// downwind trim corrected by that excess: the better of the two flights and
/// its pattern.
///
/// The surplus at U' is flown off with slopes computed once, when the
/// pattern was placed; what the fast-time flight of the whole remaining
/// pattern says is better. What the trim aims at is the energy where the
/// final begins, on the final's path with its rough-air margin, not
/// the touchdown point: on the final the S-turns hold the aircraft on that
/// path, so a longer leg moves the touchdown hardly at all and only spends
/// the margin. Aimed at the touchdown, the trim had grown to 250–300 m and
/// brought the final in on the still-air glide, with none of its margin
/// (JSBSim seed 51: of the 14 short landings inside the envelope whose final
/// the flight log shows, 13 began it at or below the still-air glide). A leg
/// longer by d brings the final in lower by d·(final + downwind slope), whence the
/// gain; a secant step follows. The trim may shorten the leg too (never
/// below none): a pattern that would arrive low turns in early. With the
/// S-turns turned off the touchdown is aimed at, as before.
pub fn trimmed_flight(
    setup: &Setup,
    start: &GliderState,
    pattern: Pattern,
    wind: [f64; 2],
) -> (Pattern, Flight) {
    let t_max_s = start.t_s + setup.max_glide_time_s;
    let record_every_s = setup.record_every_s;
    let steady = |f: &mut FastTime, keep: Option<&mut BeforeApproach>| {
        let mut plant = |_, _, _| WindSample {
            ne_mps: wind,
            up_mps: 0.0,
        };
        f.run(setup, &mut |_| wind, &mut plant, keep);
    };
    let mut fast = FastTime::new(setup, start, pattern.clone(), t_max_s, record_every_s);
    let mut keep = fast.before_approach();
    steady(&mut fast, Some(&mut keep));
    let first = fast.finish();
    // Another trim changes nothing before the approach: the same flight is
    // resumed there, and only the approach is flown again.
    let fly_trimmed = |trim_m: f64| {
        let mut p = pattern.clone();
        p.guidance.set_downwind_trim(trim_m);
        let mut f = keep.resume(&first, trim_m);
        steady(&mut f, None);
        (p, f.finish())
    };
    let g = &first.geometry;
    // Without S-turns nothing on the final flies a surplus off: there the
    // touchdown's miss is what the leg must correct (as height on the
    // final's slope), and a short one is not hidden by cutting the leg.
    let s_turns = setup.guidance.s_turn_max_rad > 0.0;
    let target_m = setup.guidance.touchdown_frac * g.runway.length_m;
    let final_slope = g.final_slope;
    let excess = |f: &Flight| {
        if s_turns {
            f.final_entry_excess_m
        } else {
            f.touchdown.map(|t| (t.along_m - target_m) * final_slope)
        }
    };
    let trim_min_m = if s_turns { -TRIM_MAX_M } else { 0.0 };
    let trim_0 = pattern.guidance.downwind_trim_m();
    let Some(excess_0) = excess(&first) else {
        return (pattern, first);
    };
    let gain = 1.0 / (g.final_slope + g.downwind_slope).max(1e-6);
    let trim_1 = (trim_0 + excess_0 * gain).clamp(trim_min_m, TRIM_MAX_M);
    // Within the tolerance, past the base turn, or the same trim (the same
    // flight).
    if excess_0.abs() <= TRIM_TOLERANCE_M || !pattern.guidance.trim_pending() || trim_1 == trim_0 {
        return (pattern, first);
    }
    let second = fly_trimmed(trim_1);
    let Some(excess_1) = excess(&second.1) else {
        return (pattern, first);
    };
    let best_m = excess_1.abs().min(excess_0.abs());
    // The gain is a small-angle estimate (the base turn moves with the leg's
    // end, and a leg cut to nothing cuts no more): one secant step between
    // the two flights corrects what it got wrong.
    let slope = (excess_1 - excess_0) / (trim_1 - trim_0);
    let third = (best_m > TRIM_TOLERANCE_M && (trim_1 - trim_0).abs() > 1.0 && slope < -1e-3)
        .then(|| fly_trimmed((trim_1 - excess_1 / slope).clamp(trim_min_m, TRIM_MAX_M)))
        .filter(|t| excess(&t.1).is_some_and(|m| m.abs() < best_m));
    match third {
        Some(third) => third,
        None if excess_1.abs() < excess_0.abs() => second,
        None => (pattern, first),
    }
}

/// Evaluates one site from `start` in the steady `wind` (north/east, m/s).
pub fn evaluate(
    setup: &Setup,
    start: &GliderState,
    wind: [f64; 2],
    c: &Candidate,
) -> SiteEvaluation {
    evaluate_from(setup, start, wind, c, None)
}

/// [`evaluate`], continuing `pattern` when it is the site being flown.
pub fn evaluate_from(
    setup: &Setup,
    start: &GliderState,
    wind: [f64; 2],
    c: &Candidate,
    pattern: Option<&Pattern>,
) -> SiteEvaluation {
    let t0 = Instant::now();
    let pattern = pattern
        .cloned()
        .unwrap_or_else(|| Pattern::fresh(setup, start, c.runway, wind));
    let (pattern, flight) = trimmed_flight(setup, start, pattern, wind);
    let verdict = judge(setup, &flight, &c.runway);
    let sample_safe_share = (setup.wind_samples > 1).then(|| {
        let mut sampler = setup.clone();
        sampler.step_s = setup.step_s * SAMPLE_STEP_FACTOR;
        // Below the height the pattern's base and final begin at, a
        // sample's vertical air acts: above it, the loiter and the downwind
        // leg absorb what the air takes (they follow the height).
        let geometry = &pattern.guidance.geometry;
        let approach_top_m = geometry.cutoff_height_m;
        let ok = wind_samples(wind, setup.wind_samples)
            .zip(vertical_air_samples(
                setup.vertical_air_sigma_mps,
                setup.wind_samples,
            ))
            .filter(|(w, up)| {
                if beyond_reach(setup, start, *w, &c.runway) {
                    return false;
                }
                let f = fly_steady_pattern(
                    &sampler,
                    start,
                    &pattern,
                    *w,
                    |h| if h <= approach_top_m { *up } else { 0.0 },
                    setup.max_glide_time_s,
                    f64::INFINITY,
                );
                lands_safely(&sampler, &f, &c.runway)
            })
            .count();
        ok as f64 / setup.wind_samples as f64
    });
    let safe_probability = sample_safe_share.map(|share| setup.calibration.probability(share));
    // Feasible: the nominal flight lands within every planning criterion,
    // and the estimated probability of a safe landing — the share of the
    // flights in the wind and vertical-air samples around the estimate that
    // land on the runway within the envelope, through the calibration —
    // reaches the minimum (the estimate is not the air the aircraft will
    // meet on the way down).
    let verdict = match (verdict, safe_probability.zip(sample_safe_share)) {
        (None, Some((p, share))) if p < setup.min_safe_probability => Some(Infeasible::NotRobust {
            safe_probability: p,
            sample_safe_share: share,
        }),
        (v, _) => v,
    };
    let (tailwind_kts, crosswind_kts) = runway_wind_kts(wind, c.runway.heading_rad);
    let rule = &setup.runway_wind;
    SiteEvaluation {
        tailwind_kts,
        crosswind_kts,
        within_wind_limits: rule.within_limits(tailwind_kts, crosswind_kts),
        site: c.name.clone(),
        feasible: verdict.is_none(),
        reason: verdict.as_ref().map(ToString::to_string),
        infeasible: verdict,
        landing_time_s: flight.touchdown.map(|t| t.t_s - start.t_s),
        arrival_margin_m: flight.margin_m,
        touchdown: flight.touchdown,
        safe_probability,
        sample_safe_share,
        downwind_trim_m: pattern.guidance.downwind_trim_m(),
        compute_time_s: t0.elapsed().as_secs_f64(),
        flight,
    }
}

/// A site is certainly out of reach when even the best glide over the
/// ground towards it, at any airspeed in the envelope and in this wind,
/// straight from here with no turn, cannot cover the distance to the
/// threshold with the energy height on board. Such wind samples need not be
/// flown.
pub fn beyond_reach(setup: &Setup, start: &GliderState, wind: [f64; 2], runway: &Runway) -> bool {
    let g = &setup.glider;
    let to = runway.threshold_ne_m - start.pos_ne_m();
    let dist = to.norm();
    if dist < 1.0 {
        return false;
    }
    let dir = to / dist;
    let w_along = wind[0] * dir.x + wind[1] * dir.y;
    let w_cross = -wind[0] * dir.y + wind[1] * dir.x;
    // Thinner air at the top makes true speeds larger for the same glide
    // angle; the lowest density on the way (the start) bounds the tailwind gain.
    let k = g.tas_factor(start.height_m.max(runway.height_m));
    let v_best = k * g.best_glide_mps;
    let v_now = k * start.airspeed_mps.max(0.0);
    let energy_h = start.height_m - runway.height_m
        + ((v_now * v_now - v_best * v_best) / (2.0 * crate::units::G_MPS2)).max(0.0);
    if energy_h <= 0.0 {
        return true;
    }
    let best_ratio = (0..=16)
        .map(|i| {
            let v = g.min_airspeed_mps
                + (g.max_airspeed_mps - g.min_airspeed_mps) * f64::from(i) / 16.0;
            let v_tas = k * v;
            let vg = (v_tas * v_tas - w_cross * w_cross).max(0.0).sqrt() + w_along;
            vg / (k * g.sink_eas_mps(v, 0.0))
        })
        .fold(f64::MIN, f64::max);
    dist > energy_h * best_ratio
}

/// Deterministic wind samples around `wind`: speed ±30 % and direction
/// ±30° on a low-discrepancy pattern, plus at least 2 m/s of spread for a
/// calm estimate (an estimator's error does not vanish in calm air).
pub fn wind_samples(wind: [f64; 2], k: u32) -> impl Iterator<Item = [f64; 2]> {
    let speed = wind[0].hypot(wind[1]);
    let to = wind[1].atan2(wind[0]);
    (0..k).map(move |i| {
        // Golden-ratio sequence for the direction, van der Corput for speed.
        let a = (i as f64 * 0.618_033_988_75).fract() * 2.0 - 1.0;
        let mut b = 0.0;
        let (mut n, mut f) = (i + 1, 0.5);
        while n > 0 {
            b += f * f64::from(n & 1);
            n >>= 1;
            f *= 0.5;
        }
        let b = 2.0 * b - 1.0;
        let sp = (speed * (1.0 + 0.3 * b) + 2.0 * b.abs()).max(0.0);
        let dir = to + a * 30f64.to_radians();
        [sp * dir.cos(), sp * dir.sin()]
    })
}

/// Deterministic vertical-air samples, m/s (up positive), one per wind
/// sample: the normal quantiles at (j + ½)/k of standard deviation
/// `sigma_mps`, stratified so that any k has zero mean, in the order of a
/// van der Corput sequence of base 3 (the wind samples use base 2 and the
/// golden ratio, so the two do not line up). All zero for `sigma_mps` 0.
pub fn vertical_air_samples(sigma_mps: f64, k: u32) -> impl Iterator<Item = f64> {
    let sigma = if sigma_mps.is_finite() {
        sigma_mps.max(0.0)
    } else {
        0.0
    };
    let vdc3 = |i: u32| {
        let (mut n, mut f, mut u) = (i + 1, 1.0 / 3.0, 0.0);
        while n > 0 {
            u += f * f64::from(n % 3);
            n /= 3;
            f /= 3.0;
        }
        u
    };
    // Sample i takes the stratum of its rank in the sequence.
    let mut order: Vec<u32> = (0..k).collect();
    order.sort_by(|&a, &b| vdc3(a).total_cmp(&vdc3(b)));
    let mut rank = vec![0u32; k as usize];
    for (j, &i) in order.iter().enumerate() {
        rank[i as usize] = j as u32;
    }
    rank.into_iter().map(move |j| {
        sigma * crate::units::normal_quantile((f64::from(j) + 0.5) / f64::from(k.max(1)))
    })
}

/// Evaluates every site in parallel and ranks the feasible ones.
pub fn plan(setup: &Setup, start: &GliderState, wind: [f64; 2], candidates: &[Candidate]) -> Plan {
    plan_continuing(setup, start, wind, candidates, None)
}

/// [`plan`] in flight: candidate `current.0` is the site being flown and is
/// predicted by continuing its live pattern `current.1`.
pub fn plan_continuing(
    setup: &Setup,
    start: &GliderState,
    wind: [f64; 2],
    candidates: &[Candidate],
    current: Option<(usize, &Pattern)>,
) -> Plan {
    let t0 = Instant::now();
    let evaluations: Vec<SiteEvaluation> = candidates
        .par_iter()
        .enumerate()
        .map(|(i, c)| {
            let pattern = current.and_then(|(ci, p)| (ci == i).then_some(p));
            evaluate_from(setup, start, wind, c, pattern)
        })
        .collect();
    let chosen = rank(setup, &evaluations, candidates, |_| true);
    Plan {
        evaluations,
        chosen,
        compute_time_s: t0.elapsed().as_secs_f64(),
    }
}

/// The wind `wind_ne_mps` (where the air goes, m/s) along and across a
/// runway landed towards `heading_rad`, kt: (tailwind, crosswind), the
/// tailwind negative for a headwind, the crosswind unsigned.
#[must_use]
pub fn runway_wind_kts(wind_ne_mps: [f64; 2], heading_rad: f64) -> (f64, f64) {
    let (s, c) = heading_rad.sin_cos();
    let along = wind_ne_mps[0] * c + wind_ne_mps[1] * s;
    let across = -wind_ne_mps[0] * s + wind_ne_mps[1] * c;
    (
        along / crate::units::KTS_TO_MPS,
        across.abs() / crate::units::KTS_TO_MPS,
    )
}

/// The best feasible site among those `allowed`, by the setup's selection
/// rule (shortest landing time plus the site's cost, or largest margin),
/// with the runway's wind weighed as a pilot weighs it: every knot of
/// tailwind and of crosswind costs `runway_wind`'s seconds (a headwind earns
/// them), as does every unit of probability of a safe landing short of 1
/// (`risk_weight_s`), and a runway beyond the wind limits only competes when
/// no feasible allowed runway is within them.
pub fn rank(
    setup: &Setup,
    evaluations: &[SiteEvaluation],
    candidates: &[Candidate],
    allowed: impl Fn(usize) -> bool,
) -> Option<usize> {
    let rule = &setup.runway_wind;
    let score = |i: usize| -> f64 {
        let e = &evaluations[i];
        let cost_s = candidates.get(i).map_or(0.0, |c| c.cost_s);
        let wind_s = rule.tailwind_weight_s_per_kt * e.tailwind_kts
            + rule.crosswind_weight_s_per_kt * e.crosswind_kts
            + rule.risk_weight_s * (1.0 - e.safe_probability.unwrap_or(1.0));
        match setup.selection {
            SiteSelection::ShortestTime => {
                e.landing_time_s.unwrap_or(f64::INFINITY) + cost_s + wind_s
            }
            // Larger margin first; the cost turns seconds into metres at the glide's sink rate.
            SiteSelection::LargestMargin => {
                -e.arrival_margin_m.unwrap_or(f64::NEG_INFINITY) + (cost_s + wind_s) * 4.0
            }
        }
    };
    let feasible: Vec<usize> = (0..evaluations.len())
        .filter(|&i| evaluations[i].feasible && allowed(i))
        .collect();
    let within: Vec<usize> = feasible
        .iter()
        .copied()
        .filter(|&i| evaluations[i].within_wind_limits)
        .collect();
    let pool = if within.is_empty() { feasible } else { within };
    pool.into_iter()
        .min_by(|&a, &b| score(a).total_cmp(&score(b)))
}

/// The ground points reachable from `start` in the steady `wind`: for each of
/// `rays` courses, turn onto it and glide straight at the speed to fly until
/// the ground (`ground_height_m`). A polygon, (north, east), for display.
pub fn footprint(
    setup: &Setup,
    start: &GliderState,
    wind: [f64; 2],
    ground_height_m: f64,
    rays: usize,
) -> Vec<[f64; 2]> {
    // A straight glide at altitude: the model of the cruise, in this air.
    let glider = &*setup.cruise_glider();
    let dt = (setup.step_s * 5.0).min(1.0);
    (0..rays.max(3))
        .into_par_iter()
        .map(|i| {
            let course = wrap_pi(i as f64 * 2.0 * std::f64::consts::PI / rays.max(3) as f64);
            let mut s = *start;
            let mut follower = PathFollower::new(setup.control);
            let wind_v = Vector2::new(wind[0], wind[1]);
            let headwind = -wind_v.dot(&Vector2::new(course.cos(), course.sin()));
            let v_sp =
                (glider.best_glide_mps + 0.5 * headwind.max(0.0)).min(1.3 * glider.best_glide_mps);
            let t_max = s.t_s + setup.max_glide_time_s;
            while s.height_m > ground_height_m && s.t_s < t_max {
                let g = crate::guidance::GuidanceOutput {
                    phase: Phase::Cruise,
                    course_sp_rad: course,
                    airspeed_sp_mps: v_sp,
                    bank_ff_rad: 0.0,
                    height_agl_m: s.height_m - ground_height_m,
                    distance_to_go_m: 0.0,
                    climb_sp_mps: None,
                    s_turning: false,
                    energy_above_path_m: None,
                    flags: Default::default(),
                };
                let t = follower.update(&g, s.course_rad(), s.airspeed_mps, s.climb_mps, dt);
                let input = ModelInput {
                    bank_sp_rad: t.roll_sp_rad,
                    airspeed_sp_mps: t.airspeed_sp_mps,
                    flare_climb_mps: None,
                };
                model::step(glider, &mut s, &input, wind, 0.0, dt);
            }
            [s.north_m, s.east_m]
        })
        .collect()
}
