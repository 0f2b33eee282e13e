//! The daemon's capability audit: vehicle state → engine monitor → health
//! transitions with their evidence (the executive plans on a failure).
//! Shared by `masc run` and `masc replay`; pure apart from its inputs.

use serde_json::json;

use crate::monitor::feed::MonitorFeed;
use crate::monitor::{EngineExpectation, Health, Monitor, SensorNotice, Transition};
use crate::params::{AircraftProfile, DaemonParams};
use crate::telemetry::VehicleState;

/// Vehicle time after discovery at which a missing RPM source is announced.
const RPM_GRACE_S: f64 = 5.0;

/// One thing worth an event line: its kind and its fields.
pub type Note = (&'static str, serde_json::Value);

#[derive(Debug)]
pub struct Audit {
    params: DaemonParams,
    monitor: Monitor,
    feed: MonitorFeed,
    first_t_s: Option<f64>,
    said_degraded: bool,
}

impl Audit {
    pub fn new(params: DaemonParams, profile: &AircraftProfile) -> Self {
        let monitor = Monitor::new(
            params.monitor.clone(),
            EngineExpectation::from_profile(profile),
        );
        Self {
            params,
            monitor,
            feed: MonitorFeed::new(),
            first_t_s: None,
            said_degraded: false,
        }
    }

    pub fn health(&self) -> Health {
        self.monitor.health()
    }

    /// Feeds the latest state; returns the notes for the events file and
    /// the health transition, if any (the executive acts on it).
    pub fn on_state(&mut self, state: &VehicleState) -> (Vec<Note>, Option<Transition>) {
        let mut notes = Vec::new();
        let Some(inp) = self
            .feed
            .input(state, self.params.telemetry.stale_after_s, None)
        else {
            return (notes, None);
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
        if let Some(tr) = &transition {
            notes.extend(self.on_transition(tr));
        }
        (notes, transition)
    }

    fn on_transition(&mut self, tr: &Transition) -> Vec<Note> {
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
}
