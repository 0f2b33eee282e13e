//! The daemon's monitoring and planning path: vehicle state → engine monitor
//! → (on a failure) the engine-out model and a plan over the candidate sites.
//! Shared by `masc run` and `masc replay`; pure apart from its inputs.

use serde_json::json;

use crate::model::GliderState;
use crate::monitor::feed::MonitorFeed;
use crate::monitor::{EngineExpectation, Health, Monitor, SensorNotice, Transition};
use crate::params::{AircraftProfile, DaemonParams, SiteSet};
use crate::planner::{self, Candidate, Plan, Setup};
use crate::telemetry::VehicleState;

/// Vehicle time after discovery at which a missing RPM source is announced.
const RPM_GRACE_S: f64 = 5.0;

/// One thing worth an event line: its kind and its fields.
pub type Note = (&'static str, serde_json::Value);

#[derive(Debug)]
pub struct Audit {
    params: DaemonParams,
    profile: AircraftProfile,
    sites: Option<SiteSet>,
    monitor: Monitor,
    feed: MonitorFeed,
    first_t_s: Option<f64>,
    said_degraded: bool,
    last_plan: Option<Plan>,
}

impl Audit {
    pub fn new(params: DaemonParams, profile: AircraftProfile, sites: Option<SiteSet>) -> Self {
        let monitor = Monitor::new(
            params.monitor.clone(),
            EngineExpectation::from_profile(&profile),
        );
        Self {
            params,
            profile,
            sites,
            monitor,
            feed: MonitorFeed::new(),
            first_t_s: None,
            said_degraded: false,
            last_plan: None,
        }
    }

    pub fn health(&self) -> Health {
        self.monitor.health()
    }

    pub fn last_plan(&self) -> Option<&Plan> {
        self.last_plan.as_ref()
    }

    /// Feeds the latest state; returns the notes for the events file.
    pub fn on_state(&mut self, state: &VehicleState) -> Vec<Note> {
        let mut notes = Vec::new();
        let Some(inp) = self
            .feed
            .input(state, self.params.telemetry.stale_after_s, None)
        else {
            return notes;
        };
        let first = *self.first_t_s.get_or_insert(inp.t_s);
        let transition = self.monitor.update(&inp);
        for n in self.monitor.drain_notices() {
            match n {
                SensorNotice::RpmSourceSeen { .. } => {
                    tracing::info!("engine monitor: RPM source present, full detection");
                    notes.push(("rpm_source", json!({ "available": true })));
                }
                SensorNotice::RpmSourceLost { silent_s, .. } => {
                    tracing::warn!(silent_s, "engine monitor: RPM source stopped reporting (a sensor fault, not an engine failure); acceleration-only detection");
                    notes.push((
                        "rpm_source",
                        json!({ "available": false, "silent_s": silent_s }),
                    ));
                }
            }
        }
        if !self.said_degraded && !self.monitor.has_rpm_source() && inp.t_s - first >= RPM_GRACE_S {
            self.said_degraded = true;
            let p = self.params.monitor.accel_only_persistence_s;
            tracing::warn!(persistence_s = p, "engine monitor: no RPM source; detecting from acceleration and throttle only, with the longer persistence");
            notes.push((
                "degraded_sensing",
                json!({ "rpm": false, "persistence_s": p }),
            ));
        }
        if let Some(tr) = transition {
            notes.extend(self.on_transition(&tr, state));
        }
        notes
    }

    fn on_transition(&mut self, tr: &Transition, state: &VehicleState) -> Vec<Note> {
        let mut notes = Vec::new();
        let fields = json!({
            "from": tr.from,
            "to": tr.to,
            "confidence": tr.confidence,
            "evidence": tr.evidence,
            "model": tr.model,
        });
        match tr.to {
            Health::Failed => {
                tracing::warn!(confidence = tr.confidence, rpm = ?tr.evidence.rpm, accel_x_mps2 = ?tr.evidence.accel_x_mps2, "ENGINE FAILURE declared; switching to the engine-out model");
                notes.push(("engine_failure", fields));
                if let Some(n) = self.plan(state) {
                    notes.push(n);
                }
            }
            Health::Recovered => {
                tracing::info!("engine recovered");
                notes.push(("engine_recovered", fields));
            }
            Health::Suspect => {
                tracing::info!("engine suspect");
                notes.push(("engine_suspect", fields));
            }
            Health::Nominal => notes.push(("engine_nominal", fields)),
        }
        notes
    }

    /// Plans over the candidate sites from the current state, in the
    /// engine-out model; `None` without sites, a local frame or a position.
    fn plan(&mut self, state: &VehicleState) -> Option<Note> {
        let sites = self.sites.as_ref()?;
        let pos = state.position?.value;
        // The local frame of the state, or — with no HOME_POSITION heard (it is
        // in no default stream) — one at the aircraft, at home's altitude
        // (altitude less height above home): any origin serves the planner.
        let origin = state
            .reference
            .map(|r| r.origin)
            .unwrap_or(crate::geo::Geodetic {
                alt_m: pos.geodetic.alt_m - pos.alt_rel_home_m,
                ..pos.geodetic
            });
        let frame = crate::geo::LocalFrame::new(origin);
        let ned = frame.ned_from_geodetic(&pos.geodetic);
        let height_m = frame.local_from_geodetic(&pos.geodetic).height_m;
        let file_frame = sites.frame();
        let candidates: Vec<Candidate> = sites
            .sites
            .iter()
            .map(|s| Candidate::from_site(s, &frame, file_frame.as_ref()))
            .collect();
        let setup = Setup::engine_out(&self.params, &self.profile, origin.alt_m);
        let vel = state
            .vel_ned_mps
            .map_or([0.0, 0.0], |v| [v.value.x, v.value.y]);
        let heading = state
            .attitude
            .map_or(vel[1].atan2(vel[0]), |a| a.value.yaw_rad);
        let start = GliderState {
            t_s: state.t_s.unwrap_or(0.0),
            north_m: ned.x,
            east_m: ned.y,
            height_m,
            heading_rad: heading,
            bank_rad: state.attitude.map_or(0.0, |a| a.value.roll_rad),
            airspeed_mps: state
                .airspeed_mps
                .map_or(setup.glider.best_glide_mps, |v| v.value),
            climb_mps: 0.0,
            vel_ne_mps: vel,
        };
        let wind = state.wind.map_or([0.0, 0.0], |w| {
            [w.value.vel_ned_mps.x, w.value.vel_ned_mps.y]
        });
        let plan = planner::plan(&setup, &start, wind, &candidates);
        let sites_json: Vec<_> = plan
            .evaluations
            .iter()
            .map(|e| json!({ "site": e.site, "feasible": e.feasible, "landing_time_s": e.landing_time_s, "arrival_margin_m": e.arrival_margin_m, "reason": e.reason }))
            .collect();
        let chosen = plan.chosen().map(|e| (e.site.clone(), e.landing_time_s));
        match &chosen {
            Some((site, t)) => {
                tracing::warn!(site = %site, landing_time_s = t.unwrap_or(f64::NAN), "landing site selected")
            }
            None => tracing::warn!("no landing site is feasible"),
        }
        let note = (
            "site_selected",
            json!({
                "site": chosen.as_ref().map(|c| c.0.clone()),
                "predicted_landing_time_s": chosen.and_then(|c| c.1),
                "sites": sites_json,
                "compute_time_s": plan.compute_time_s,
            }),
        );
        self.last_plan = Some(plan);
        Some(note)
    }
}
