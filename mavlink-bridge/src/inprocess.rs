//! The daemon's session and the bridge in one process, exchanging real
//! MAVLink frames (encoded, decoded, both ways) on one simulated clock: the
//! whole takeover, streaming and hand-back path, deterministic and faster
//! than real time. The UDP path is the same code with sockets in between.

use std::time::Duration;

use masc::daemon::{Event, Session};
use masc::link::{FrameDecoder, FrameEncoder, MavMessage};
use masc::report::RunReport;
use tokio::time::Instant;

use crate::face::FaceStats;
use crate::world::Bridge;

/// Session timers (heartbeat loss, retries, the stream guard) are polled
/// this often, as in `masc run`.
const TICK_S: f64 = 0.1;

/// Everything a closed-loop run leaves behind.
#[derive(Debug)]
pub struct LoopRun {
    pub report: RunReport,
    pub events: Vec<Event>,
    pub face: FaceStats,
    pub mode_log: Vec<(f64, String)>,
    /// Every message the daemon sent, with the bridge time it arrived.
    pub sent: Vec<(f64, MavMessage)>,
    /// The autopilot's HEARTBEAT custom_mode as the daemon received it.
    pub heartbeats: Vec<(f64, u32)>,
    /// The run was stopped by the fault hook and the daemon shut down.
    pub stopped_at_s: Option<f64>,
    pub session: Session,
    /// What the daemon's frame decoder threw away.
    pub link_in: masc::link::FrameStats,
    /// The bridge's flight log (empty unless its options asked for one).
    pub log: Vec<crate::flightlog::LogRow>,
}

impl LoopRun {
    /// The site the daemon meant to land on: the last switch's target, else
    /// the site chosen at the failure.
    pub fn intended_site(&self) -> Option<String> {
        let last_switch = self
            .events
            .iter()
            .rev()
            .find(|e| e.event == "site_switched");
        let from = match last_switch {
            Some(e) => &e.detail["to"],
            None => {
                &self
                    .events
                    .iter()
                    .find(|e| e.event == "site_selected")?
                    .detail["site"]
            }
        };
        from.as_str().map(str::to_string)
    }

    /// The landing time the planner predicted when it chose a site at the
    /// failure, and the time flown from that moment to the touchdown (the
    /// bridge's truth), s.
    pub fn landing_times_s(&self) -> (Option<f64>, Option<f64>) {
        let sel = self.events.iter().find(|e| e.event == "site_selected");
        let predicted = sel.and_then(|e| e.detail["predicted_landing_time_s"].as_f64());
        let flown = match (self.report.touchdown.as_ref(), sel.and_then(|e| e.t_s)) {
            // Event times are the face's clock, which runs BOOT_OFFSET_S ahead.
            (Some(td), Some(t_sel)) => Some(td.t_s + crate::BOOT_OFFSET_S - t_sel),
            _ => None,
        };
        (predicted, flown)
    }
}

/// Hooks a test uses to perturb the link.
pub trait LinkFault {
    /// Whether frames from the autopilot at bridge time `t_s` reach the daemon.
    fn uplink(&mut self, _t_s: f64) -> bool {
        true
    }
    /// Stop here and shut the daemon down (its clean hand-back is delivered).
    fn stop(&mut self, _t_s: f64) -> bool {
        false
    }
    /// Changes, drops or adds to what the autopilot sends at `t_s` (a
    /// man in the middle, a glitching sensor, a replay).
    fn tamper(&mut self, _t_s: f64, _msgs: &mut Vec<MavMessage>) {}
    /// Bytes that reach the daemon's link at `t_s` besides the autopilot's
    /// (noise, other systems, forged frames), before the autopilot's.
    fn extra_bytes(&mut self, _t_s: f64) -> Vec<u8> {
        Vec::new()
    }
}

/// A link that never fails.
pub struct Clean;
impl LinkFault for Clean {}

/// Flies `bridge` with `session` until the run ends.
pub fn fly(bridge: Bridge, session: Session) -> LoopRun {
    fly_with(bridge, session, &mut Clean)
}

pub fn fly_with(mut bridge: Bridge, mut session: Session, fault: &mut dyn LinkFault) -> LoopRun {
    let base = Instant::now();
    let at = |t: f64| base + Duration::from_secs_f64(t.max(0.0));
    let mut ap_enc = FrameEncoder::new(bridge.face.addr());
    let mut to_daemon = FrameDecoder::new();
    let mut to_bridge = FrameDecoder::new();
    let mut events = Vec::new();
    let mut sent = Vec::new();
    let mut heartbeats = Vec::new();
    let mut stopped_at_s = None;
    let mut next_tick = 0.0;
    let mut next_hb = 0.0;
    let mut deliver =
        |bytes: Vec<Vec<u8>>, bridge: &mut Bridge, sent: &mut Vec<(f64, MavMessage)>| {
            for b in bytes {
                to_bridge.push(&b);
                while let Some(f) = to_bridge.next_frame() {
                    sent.push((bridge.t_s(), f.message.clone()));
                    bridge.on_message(&f.message, f.source);
                }
            }
        };
    while !bridge.finished() {
        let t = bridge.t_s();
        let now = at(t);
        if fault.stop(t) {
            let out = session.shutdown(now);
            deliver(out, &mut bridge, &mut sent);
            // One more step so the face acts on it.
            let _ = bridge.step();
            events.extend(session.drain_events());
            stopped_at_s = Some(t);
            break;
        }
        let mut msgs = bridge.step();
        fault.tamper(t, &mut msgs);
        let up = fault.uplink(t);
        let extra = fault.extra_bytes(t);
        if !extra.is_empty() {
            to_daemon.push(&extra);
            while let Some(f) = to_daemon.next_frame() {
                let out = session.on_frame(f, now);
                deliver(out, &mut bridge, &mut sent);
            }
        }
        for m in msgs {
            if !up {
                continue;
            }
            if let MavMessage::HEARTBEAT(h) = &m {
                heartbeats.push((t, h.custom_mode));
            }
            to_daemon.push(&ap_enc.encode(&m));
            while let Some(f) = to_daemon.next_frame() {
                let out = session.on_frame(f, now);
                deliver(out, &mut bridge, &mut sent);
            }
        }
        if t >= next_hb {
            next_hb += 1.0;
            let hb = session.heartbeat();
            deliver(vec![hb], &mut bridge, &mut sent);
        }
        if t >= next_tick {
            next_tick += TICK_S;
            let out = session.on_tick(now);
            deliver(out, &mut bridge, &mut sent);
        }
        events.extend(session.drain_events());
    }
    LoopRun {
        report: bridge.report(),
        events,
        face: bridge.face.stats,
        mode_log: bridge.face.mode_log.clone(),
        sent,
        heartbeats,
        stopped_at_s,
        session,
        link_in: to_daemon.stats(),
        log: std::mem::take(&mut bridge.log),
    }
}

/// A bridge and a daemon session from files: the scenario (with its sites
/// and aircraft), and the daemon's parameters with `key=value` overrides.
///
/// # Panics
/// A file that does not load: these are the project's own test inputs.
pub fn from_files(
    scenario_path: &std::path::Path,
    params_path: &std::path::Path,
    opts: &crate::BridgeOptions,
    overrides: &[(&str, &str)],
) -> (Bridge, Session) {
    use masc::params::{AircraftProfile, DaemonParams, Scenario, SiteSet};
    let scenario = Scenario::load(scenario_path).expect("scenario");
    let profile = AircraftProfile::load(&crate::profile_path(
        scenario_path,
        &scenario.aircraft,
        None,
    ))
    .expect("the scenario's aircraft");
    let overrides: Vec<(String, String)> = overrides
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let p = DaemonParams::load(params_path, &overrides).expect("daemon parameters");
    let daemon_profile = AircraftProfile::load(&p.aircraft_path()).expect("daemon profile");
    let sites = SiteSet::load(scenario_path).expect("sites");
    let session = Session::with_aircraft(p, daemon_profile, Some(sites));
    (Bridge::new(scenario, profile, opts), session)
}
