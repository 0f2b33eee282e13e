//! The glide flown online: the same guidance and path follower the planner
//! flew in fast time, stepped by the vehicle's clock.

use super::decision::LoiterState;
use crate::control::{AttitudeTarget, PathFollower};
use crate::guidance::{Guidance, GuidanceOutput, LandingGeometry, Leg, Phase};
use crate::model::GliderState;
use crate::planner::{Pattern, Setup, SiteEvaluation};

/// Longest step the path follower integrates; after a longer gap (telemetry
/// lost and back) the step restarts from here rather than winding the
/// integrators up over the gap.
const MAX_STEP_S: f64 = 0.5;

/// The live glide to one site.
#[derive(Debug, Clone)]
pub struct LiveGlide {
    /// Index of the site in the context's candidates.
    pub site: usize,
    pub site_name: String,
    guidance: Guidance,
    follower: PathFollower,
    last_step_t_s: f64,
    last: Option<(GuidanceOutput, AttitudeTarget)>,
    /// Since when the flare has been below the landed height, s.
    low_since_t_s: Option<f64>,
    /// The final's `ApproachMark::ShortFinal` has been given.
    short_final_marked: bool,
    /// When the touchdown was called, s (vehicle time).
    touchdown_t_s: Option<f64>,
}

/// Below the landed height this long, without a break, is a touchdown, s,
/// when the airspeed is still well above the touchdown airspeed. A balloon
/// in the flare is not a touchdown: one seen on the built-in model floated
/// 3 s between 0.3 and 1.2 m at 37 m/s (touchdown airspeed 28), and the
/// daemon, having called it landed at the first 0.3 m, stopped commanding;
/// ArduPlane's attitude lapse then pitched it 20° down at 1 m.
pub const LANDED_CONFIRM_S: f64 = 1.0;
/// At or below this multiple of the touchdown airspeed, the landed height
/// is a touchdown at once: the flare has bled the speed a float needs.
pub const LANDED_AT_ONCE_SPEED_FRAC: f64 = 1.15;
/// After the touchdown is called, the flare's targets are streamed until
/// the aircraft has stayed at the landed height this long without a break,
/// s, or the autopilot says it is on the ground. The call is made from the
/// height of the wheels, and a gust can lift them again: on the built-in
/// model (campaign seed 141, case 92) wheels 0.23 m up at 33 m/s were
/// called a touchdown, the daemon stopped, the wheels rose to 2.1 m, and
/// ArduPlane's 3 s attitude lapse then pitched it 20° down into a 15 m/s
/// crash. ArduPlane's own ON_GROUND comes 8.2 s after contact
/// (`../shared/autopilots/arduplane-sitl.md`), too late to end the hold;
/// 5 s on the ground is a rollout well under way (from 30 m/s, not
/// flying again), and holding the flare's wings-level, nose-up attitude is
/// what a pilot does on the rollout.
pub const ROLLOUT_HOLD_S: f64 = 5.0;

/// The touchdown as far as the daemon can tell (`LiveGlide::touchdown`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Touchdown {
    /// The touchdown was called at this step: say so, once.
    pub called_now: bool,
    /// The landing is over: stop commanding. The autopilot says it is on
    /// the ground, or the aircraft has stayed at the landed height for
    /// [`ROLLOUT_HOLD_S`] since the call.
    pub rolled_out: bool,
}

/// One step's result.
#[derive(Debug, Clone, Copy)]
pub struct GlideStep {
    pub guidance: GuidanceOutput,
    pub target: AttitudeTarget,
    /// The phase changed on this step (from, to).
    pub phase_change: Option<(Phase, Phase)>,
    /// The approach's leg changed on this step (the new one), or the final
    /// passed the point where its S-turns stop (`ApproachMark::ShortFinal`).
    pub approach_mark: Option<ApproachMark>,
}

/// A point of the approach worth a line in the events: where its energy
/// stood against the plan is where a landing's miss was made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ApproachMark {
    Leg(Leg),
    /// On the final, [`crate::guidance::LandingGeometry::short_final_m`]
    /// from the aim point: from here on speed is all that holds the path.
    ShortFinal,
}

impl ApproachMark {
    pub fn name(&self) -> &'static str {
        match self {
            ApproachMark::Leg(leg) => leg.name(),
            ApproachMark::ShortFinal => "short_final",
        }
    }
}

impl LiveGlide {
    /// Flies the pattern the plan judged for site `site` (its geometry and
    /// downwind trim, so the online glide is the one judged feasible) from
    /// the plan's `start`.
    pub fn new(setup: &Setup, site: usize, judged: &SiteEvaluation, start: &GliderState) -> Self {
        let Pattern { guidance, follower } = judged.pattern(setup, start);
        Self {
            site,
            site_name: judged.site.clone(),
            guidance,
            follower,
            last_step_t_s: start.t_s,
            last: None,
            low_since_t_s: None,
            short_final_marked: false,
            touchdown_t_s: None,
        }
    }

    /// The touchdown, once called (`touched_down`), and whether its rollout
    /// is over; `None` while flying.
    pub fn touchdown(
        &mut self,
        t_s: f64,
        agl_m: f64,
        landed_height_m: f64,
        autopilot_on_ground: bool,
        airspeed_mps: f64,
        touchdown_airspeed_mps: f64,
    ) -> Option<Touchdown> {
        if self.touchdown_t_s.is_none() {
            if !self.touched_down(
                t_s,
                agl_m,
                landed_height_m,
                autopilot_on_ground,
                airspeed_mps,
                touchdown_airspeed_mps,
            ) {
                return None;
            }
            self.touchdown_t_s = Some(t_s);
            // The hold counts from the call.
            self.low_since_t_s = Some(t_s);
            return Some(Touchdown {
                called_now: true,
                rolled_out: autopilot_on_ground,
            });
        }
        let low_for_s = self.low_for_s(t_s, agl_m, landed_height_m);
        Some(Touchdown {
            called_now: false,
            rolled_out: autopilot_on_ground || low_for_s.is_some_and(|s| s >= ROLLOUT_HOLD_S),
        })
    }

    /// How long the wheels have been at or below `landed_height_m` without
    /// a break, s; `None` above it. NaN (no height) counts as not low.
    fn low_for_s(&mut self, t_s: f64, agl_m: f64, landed_height_m: f64) -> Option<f64> {
        if agl_m.is_nan() || agl_m > landed_height_m {
            self.low_since_t_s = None;
            return None;
        }
        Some(t_s - *self.low_since_t_s.get_or_insert(t_s))
    }

    /// When the touchdown was called, s; `None` while flying.
    pub fn touchdown_t_s(&self) -> Option<f64> {
        self.touchdown_t_s
    }

    /// Whether the aircraft is on the ground at `t_s`: the autopilot says
    /// so, or the flare is at or below `landed_height_m` above the runway
    /// at no more than [`LANDED_AT_ONCE_SPEED_FRAC`] × `touchdown_airspeed_mps`,
    /// or has stayed there for [`LANDED_CONFIRM_S`] at any speed. Never
    /// before the flare.
    fn touched_down(
        &mut self,
        t_s: f64,
        agl_m: f64,
        landed_height_m: f64,
        autopilot_on_ground: bool,
        airspeed_mps: f64,
        touchdown_airspeed_mps: f64,
    ) -> bool {
        if self.phase() != Phase::Flare {
            self.low_since_t_s = None;
            return false;
        }
        if autopilot_on_ground {
            return true;
        }
        let Some(low_for_s) = self.low_for_s(t_s, agl_m, landed_height_m) else {
            return false;
        };
        airspeed_mps <= LANDED_AT_ONCE_SPEED_FRAC * touchdown_airspeed_mps
            || low_for_s >= LANDED_CONFIRM_S
    }

    pub fn phase(&self) -> Phase {
        self.guidance.phase()
    }

    /// Takes over a re-plan's downwind trim for this pattern.
    pub fn set_downwind_trim(&mut self, trim_m: f64) {
        self.guidance.set_downwind_trim(trim_m);
    }

    /// The sinking air measured on the way, m/s ≥ 0
    /// (`Guidance::set_sinking_air`).
    pub fn set_sinking_air(&mut self, sink_mps: f64) {
        self.guidance.set_sinking_air(sink_mps);
    }

    /// In the loiter at `height_m`: its height over what the approach from
    /// the circle needs, and a lap's loss.
    pub fn loiter_state(&self, height_m: f64) -> Option<LoiterState> {
        let g = &self.guidance.geometry;
        (self.phase() == Phase::Loiter && height_m.is_finite()).then(|| LoiterState {
            surplus_m: height_m - g.cutoff_height_m,
            lap_loss_m: g.lap_loss_m(),
        })
    }

    pub fn margin_m(&self) -> Option<f64> {
        self.guidance.margin_m()
    }

    pub fn geometry(&self) -> &LandingGeometry {
        &self.guidance.geometry
    }

    /// The pattern as flown so far, for the re-plan to continue — in still
    /// air, as every fast-time flight (the sinking air measured is the live
    /// glide's correction, not the plan's model).
    pub fn pattern(&self) -> Pattern {
        let mut guidance = self.guidance.clone();
        guidance.set_sinking_air(0.0);
        Pattern {
            guidance,
            follower: self.follower.clone(),
        }
    }

    pub fn last(&self) -> Option<&(GuidanceOutput, AttitudeTarget)> {
        self.last.as_ref()
    }

    /// Time since the last step, s (vehicle time).
    pub fn since_last_step_s(&self, t_s: f64) -> f64 {
        t_s - self.last_step_t_s
    }

    /// One guidance and control step at the state's time. `None` when the
    /// state is not newer than the last step (a repeated timestamp).
    pub fn step(
        &mut self,
        setup: &Setup,
        s: &GliderState,
        wind_ne_mps: [f64; 2],
    ) -> Option<GlideStep> {
        let dt = s.t_s - self.last_step_t_s;
        if dt <= 0.0 && self.last.is_some() {
            return None;
        }
        let dt = dt.clamp(1e-3, MAX_STEP_S);
        self.last_step_t_s = s.t_s;
        let before = self.guidance.phase();
        let leg_before = self.guidance.leg();
        let g = self.guidance.update(s, wind_ne_mps, &setup.glider);
        let leg = self.guidance.leg();
        let short_final_m = self.guidance.geometry.short_final_m;
        let approach_mark = if g.phase < Phase::Approach {
            None
        } else if std::mem::discriminant(&leg) != std::mem::discriminant(&leg_before)
            || before < Phase::Approach
        {
            Some(ApproachMark::Leg(leg))
        } else {
            // Once per final, on the first step at or inside the point (the
            // step after the final's own mark, for a final joined inside it).
            let at = matches!(leg, Leg::Final { .. })
                && g.phase < Phase::Flare
                && short_final_m > 0.0
                && !self.short_final_marked
                && g.distance_to_go_m <= short_final_m;
            self.short_final_marked |= at;
            at.then_some(ApproachMark::ShortFinal)
        };
        let target = self
            .follower
            .update(&g, s.course_rad(), s.airspeed_mps, s.climb_mps, dt);
        self.last = Some((g, target));
        Some(GlideStep {
            guidance: g,
            target,
            phase_change: (g.phase != before).then_some((before, g.phase)),
            approach_mark,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::Runway;
    use crate::planner::{self, Candidate};
    use nalgebra::Vector2;

    /// On the final of a northbound runway at the origin, `agl_m` up.
    fn on_final(agl_m: f64, t_s: f64) -> GliderState {
        GliderState {
            t_s,
            north_m: -200.0,
            east_m: 0.0,
            height_m: agl_m,
            heading_rad: 0.0,
            bank_rad: 0.0,
            airspeed_mps: 30.0,
            climb_mps: -1.0,
            vel_ne_mps: [30.0, 0.0],
        }
    }

    /// A 30 m wide runway of `length_m` from the origin, heading north.
    fn northbound(length_m: f64) -> Candidate {
        Candidate {
            name: "rwy".into(),
            runway: Runway {
                threshold_ne_m: Vector2::new(0.0, 0.0),
                height_m: 0.0,
                heading_rad: 0.0,
                length_m,
                width_m: 30.0,
            },
            cost_s: 0.0,
        }
    }

    /// A live glide 3 m above a northbound runway on its final, judged
    /// there, not yet stepped.
    fn glide_on_final(setup: &Setup) -> LiveGlide {
        let start = on_final(3.0, 0.0);
        let judged = planner::evaluate(setup, &start, [0.0, 0.0], &northbound(1000.0));
        LiveGlide::new(setup, 0, &judged, &start)
    }

    /// [`glide_on_final`] stepped once: in its flare.
    fn glide_in_flare() -> LiveGlide {
        let setup = planner::setup::shipped();
        let mut g = glide_on_final(&setup);
        g.step(&setup, &on_final(3.0, 0.1), [0.0, 0.0]).unwrap();
        assert_eq!(g.phase(), Phase::Flare);
        g
    }

    #[test]
    fn a_balloon_in_the_flare_is_not_a_touchdown() {
        // Given a live glide in its flare, floating at 37 m/s (touchdown 28),
        // (before the flare, not even the autopilot's word counts)
        let mut before = glide_on_final(&planner::setup::shipped());
        assert!(!before.touched_down(0.0, 0.1, 0.3, true, 30.0, 28.0));
        let mut g = glide_in_flare();
        // when it floats at 0.2 m, rises to 0.9 m and comes back,
        let low = 0.3;
        assert!(!g.touched_down(1.0, 0.2, low, false, 37.0, 28.0));
        assert!(!g.touched_down(1.9, 0.2, low, false, 37.0, 28.0));
        assert!(!g.touched_down(2.1, 0.9, low, false, 37.0, 28.0));
        assert!(!g.touched_down(2.5, 0.2, low, false, 37.0, 28.0));
        assert!(!g.touched_down(3.4, 0.25, low, false, 37.0, 28.0));
        // then only a second below the landed height without a break is
        // the touchdown,
        assert!(g.touched_down(3.5, 0.2, low, false, 37.0, 28.0));
        // and the autopilot's "on ground" is at once.
        let mut g2 = glide_in_flare();
        assert!(g2.touched_down(1.0, 0.8, low, true, 37.0, 28.0));
        assert!(!g2.touched_down(1.1, f64::NAN, low, false, 37.0, 28.0));
        // At the touchdown airspeed the landed height is a touchdown at once.
        let mut g3 = glide_in_flare();
        assert!(!g3.touched_down(1.0, 0.2, low, false, 37.0, 28.0));
        assert!(g3.touched_down(1.1, 0.2, low, false, 30.0, 28.0));
    }

    #[test]
    fn wheels_called_down_and_lifted_again_are_flown_until_they_stay_down() {
        // Given a live glide in its flare, called down at the touchdown
        // airspeed with the wheels 0.2 m up,
        let mut g = glide_in_flare();
        let low = 0.3;
        let down = |called_now, rolled_out| {
            Some(Touchdown {
                called_now,
                rolled_out,
            })
        };
        assert_eq!(g.touchdown(0.9, 0.8, low, false, 30.0, 28.0), None);
        assert_eq!(
            g.touchdown(1.0, 0.2, low, false, 30.0, 28.0),
            down(true, false)
        );
        assert_eq!(g.touchdown_t_s(), Some(1.0));
        // when a gust lifts them to 2.1 m within the hold and they come
        // down again,
        assert_eq!(
            g.touchdown(4.0, 0.2, low, false, 30.0, 28.0),
            down(false, false)
        );
        assert_eq!(
            g.touchdown(5.0, 2.1, low, false, 31.0, 28.0),
            down(false, false)
        );
        assert_eq!(
            g.touchdown(6.0, f64::NAN, low, false, 29.0, 28.0),
            down(false, false)
        );
        assert_eq!(
            g.touchdown(7.0, 0.1, low, false, 25.0, 28.0),
            down(false, false)
        );
        // then the rollout is over only after the hold on the ground without
        // a break (the call is said once),
        assert_eq!(
            g.touchdown(7.0 + ROLLOUT_HOLD_S - 0.1, 0.1, low, false, 15.0, 28.0),
            down(false, false)
        );
        assert_eq!(
            g.touchdown(7.0 + ROLLOUT_HOLD_S, 0.1, low, false, 15.0, 28.0),
            down(false, true)
        );
        // or at once on the autopilot's word.
        let mut g2 = glide_in_flare();
        assert_eq!(
            g2.touchdown(1.0, 0.2, low, false, 30.0, 28.0),
            down(true, false)
        );
        assert_eq!(
            g2.touchdown(1.5, 1.0, low, true, 30.0, 28.0),
            down(false, true)
        );
        let mut g3 = glide_in_flare();
        assert_eq!(
            g3.touchdown(1.0, 0.8, low, true, 37.0, 28.0),
            down(true, true)
        );
    }

    #[test]
    fn the_approach_marks_each_leg_and_the_end_of_the_s_turns_once() {
        // Given a glide judged from 6 km out on the extended centreline of a
        // northbound runway, 700 m up (too low for a pattern: straight to
        // the final's start),
        let setup = planner::setup::shipped();
        let site = northbound(1200.0);
        let at = |t_s: f64| GliderState {
            t_s,
            north_m: -6000.0 + 35.0 * t_s,
            east_m: 0.0,
            height_m: (700.0 - 3.6 * t_s).max(0.0),
            heading_rad: 0.0,
            bank_rad: 0.0,
            airspeed_mps: 35.0,
            climb_mps: -3.6,
            vel_ne_mps: [35.0, 0.0],
        };
        let judged = planner::evaluate(&setup, &at(0.0), [0.0, 0.0], &site);
        let mut g = LiveGlide::new(&setup, 0, &judged, &at(0.0));
        let short_final_m = g.guidance.geometry.short_final_m;
        assert!(short_final_m > 0.0);
        // when it flies the centreline down to the ground,
        let mut marks = Vec::new();
        for k in 1..=2000 {
            let t_s = 0.1 * f64::from(k);
            let step = g.step(&setup, &at(t_s), [0.0, 0.0]).unwrap();
            let out = step.guidance;
            // (the energy above the path is the final's, before the flare)
            let on_final = matches!(g.guidance.leg(), Leg::Final { .. });
            assert_eq!(
                out.energy_above_path_m.is_some(),
                on_final && out.phase == Phase::Approach,
                "{out:?}"
            );
            if let Some(m) = step.approach_mark {
                marks.push((m, out.distance_to_go_m));
            }
            if out.phase == Phase::Flare {
                break;
            }
        }
        // then the approach is marked as it begins (the line to the final's
        // start), as the final begins, and once more where the S-turns
        // stop, short_final_m before the aim.
        assert_eq!(marks.len(), 3, "{marks:?}");
        assert!(
            matches!(marks[0].0, ApproachMark::Leg(Leg::Intercept { .. })),
            "{marks:?}"
        );
        assert!(
            matches!(marks[1].0, ApproachMark::Leg(Leg::Final { .. })),
            "{marks:?}"
        );
        assert_eq!(marks[2].0, ApproachMark::ShortFinal);
        assert!(
            marks[2].1 <= short_final_m && marks[2].1 > short_final_m - 10.0,
            "{marks:?}"
        );
    }
}
