//! The glide flown online: the same guidance and path follower the planner
//! flew in fast time, stepped by the vehicle's clock.

use crate::control::{AttitudeTarget, PathFollower};
use crate::guidance::{Guidance, GuidanceOutput, LandingGeometry, Phase};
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
}

/// One step's result.
#[derive(Debug, Clone, Copy)]
pub struct GlideStep {
    pub guidance: GuidanceOutput,
    pub target: AttitudeTarget,
    /// The phase changed on this step (from, to).
    pub phase_change: Option<(Phase, Phase)>,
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
        }
    }

    pub fn phase(&self) -> Phase {
        self.guidance.phase()
    }

    /// Takes over a re-plan's downwind trim for this pattern.
    pub fn set_downwind_trim(&mut self, trim_m: f64) {
        self.guidance.set_downwind_trim(trim_m);
    }

    pub fn margin_m(&self) -> Option<f64> {
        self.guidance.margin_m()
    }

    pub fn geometry(&self) -> &LandingGeometry {
        &self.guidance.geometry
    }

    /// The pattern as flown so far, for the re-plan to continue.
    pub fn pattern(&self) -> Pattern {
        Pattern {
            guidance: self.guidance.clone(),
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
        let g = self.guidance.update(s, wind_ne_mps, &setup.glider);
        let target = self
            .follower
            .update(&g, s.course_rad(), s.airspeed_mps, s.climb_mps, dt);
        self.last = Some((g, target));
        Some(GlideStep {
            guidance: g,
            target,
            phase_change: (g.phase != before).then_some((before, g.phase)),
        })
    }
}
