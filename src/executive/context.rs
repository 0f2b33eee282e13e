//! What a glide shares from the failure to touchdown: the local frame, the
//! engine-out setup and the candidate runways in that frame; the live state
//! read into the planning model's terms; and a plan request that can run on
//! any thread.

use std::sync::Arc;

use crate::geo::{Geodetic, LocalFrame};
use crate::model::GliderState;
use crate::params::{AircraftProfile, DaemonParams, SiteSet};
use crate::planner::{self, Candidate, Pattern, Plan, Setup};
use crate::telemetry::VehicleState;

/// Fixed at the failure; shared by the live glide and every re-plan.
#[derive(Debug)]
pub struct GlideContext {
    pub frame: LocalFrame,
    pub setup: Setup,
    pub candidates: Vec<Candidate>,
}

impl GlideContext {
    /// The context for a glide from `state`; `None` without a position.
    ///
    /// The local frame is the state's reference, or — with no HOME_POSITION
    /// heard (it is in no default stream) — one at the aircraft, at home's
    /// altitude (altitude less height above home): any origin serves.
    pub fn new(
        params: &DaemonParams,
        profile: &AircraftProfile,
        sites: &SiteSet,
        state: &VehicleState,
    ) -> Option<Self> {
        let pos = state.position?.value;
        let origin = state.reference.map(|r| r.origin).unwrap_or(Geodetic {
            alt_m: pos.geodetic.alt_m - pos.alt_rel_home_m,
            ..pos.geodetic
        });
        let frame = LocalFrame::new(origin);
        let file_frame = sites.frame();
        let candidates = sites
            .sites
            .iter()
            .flat_map(|s| Candidate::all_from_site(s, &frame, file_frame.as_ref()))
            .collect();
        Some(Self {
            setup: Setup::engine_out(params, profile, origin.alt_m),
            frame,
            candidates,
        })
    }

    /// The live state in the planning model's terms, or `None` when the
    /// position or attitude is missing or older than `stale_after_s`
    /// (vehicle time): stale data never produces a command.
    pub fn glider_state(&self, state: &VehicleState, stale_after_s: f64) -> Option<GliderState> {
        let t_s = state.t_s?;
        let pos = state.fresh(&state.position, stale_after_s)?;
        let att = state.fresh(&state.attitude, stale_after_s)?;
        let vel = state.fresh(&state.vel_ned_mps, stale_after_s)?;
        let local = self.frame.local_from_geodetic(&pos.geodetic);
        // Airspeed (IAS ≈ EAS, what the model's airspeed is) may come slower
        // than position; without it, ground speed less the wind stands in.
        let airspeed_mps = match state.fresh(&state.airspeed_mps, 2.0 * stale_after_s.max(0.5)) {
            Some(v) => *v,
            None => {
                let w = self.wind_ne_mps(state);
                let air = [vel.x - w[0], vel.y - w[1]];
                air[0].hypot(air[1]) / self.setup.glider.tas_factor(local.height_m)
            }
        };
        let s = GliderState {
            t_s,
            north_m: local.north_m,
            east_m: local.east_m,
            height_m: local.height_m,
            heading_rad: att.yaw_rad,
            bank_rad: att.roll_rad,
            airspeed_mps,
            climb_mps: -vel.z,
            vel_ne_mps: [vel.x, vel.y],
        };
        let finite = [
            s.north_m,
            s.east_m,
            s.height_m,
            s.heading_rad,
            s.bank_rad,
            s.airspeed_mps,
            s.climb_mps,
            s.vel_ne_mps[0],
            s.vel_ne_mps[1],
        ]
        .iter()
        .all(|v| v.is_finite());
        finite.then_some(s)
    }

    /// The autopilot's wind estimate (north, east; where it blows to), or
    /// calm when it sends none.
    pub fn wind_ne_mps(&self, state: &VehicleState) -> [f64; 2] {
        state.wind.map_or([0.0, 0.0], |w| {
            [w.value.vel_ned_mps.x, w.value.vel_ned_mps.y]
        })
    }
}

/// Why a plan was asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanReason {
    Failure,
    Periodic,
    PhaseChange,
}

/// A plan to compute: self-contained, so the daemon can run it off its loop
/// (it takes tens to hundreds of milliseconds) and tests can run it inline.
#[derive(Debug, Clone)]
pub struct PlanJob {
    pub context: Arc<GlideContext>,
    pub start: GliderState,
    pub wind_ne_mps: [f64; 2],
    pub reason: PlanReason,
    /// The site being flown and its live pattern (re-plans only).
    pub current: Option<(usize, Pattern)>,
    /// Sequence number: a result is used only if it answers the latest job.
    pub id: u64,
}

/// A finished [`PlanJob`].
#[derive(Debug, Clone)]
pub struct PlanResult {
    pub plan: Plan,
    pub start: GliderState,
    pub reason: PlanReason,
    pub id: u64,
}

impl PlanJob {
    pub fn run(self) -> PlanResult {
        let plan = planner::plan_continuing(
            &self.context.setup,
            &self.start,
            self.wind_ne_mps,
            &self.context.candidates,
            self.current.as_ref().map(|(i, p)| (*i, p)),
        );
        PlanResult {
            plan,
            start: self.start,
            reason: self.reason,
            id: self.id,
        }
    }
}
