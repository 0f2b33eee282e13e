//! The daemon's edge: a [`Session`] (pure: frames and ticks in, frames and
//! events out) and [`run`], the async loop that wires it to a [`Link`], the
//! clock, and (through the [`crate::recorder`]'s thread) the events file, the
//! flight log and the state snapshot.

use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavModeFlag, MavSeverity, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::Message;
use serde::Serialize;
use serde_json::json;
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior};

use crate::audit::Audit;
use crate::executive::{Executive, PlanJob, PlanResult};
use crate::link::intervals::{IntervalEvent, IntervalManager};
use crate::link::peer::{PeerEvent, Verdict};
use crate::link::tlog::TlogWriter;
use crate::link::transport::{Link, LinkStats};
use crate::link::{
    ComponentAddr, ComponentId, Frame, FrameEncoder, MavMessage, PeerTracker, SystemId,
};
use crate::params::{AircraftProfile, DaemonParams, SiteSet};
use crate::rally::{RallyField, RallySync, SyncEvent};
use crate::recorder::{self, Recorder, Sinks};
use crate::telemetry::{TelemetryDecoder, TelemetryEvent, VehicleState};

/// How often timers (heartbeat loss, interval requests) are polled.
const POLL_PERIOD: Duration = Duration::from_millis(100);
/// Time the writer task gets to send the hand-back before the loop ends.
const SHUTDOWN_FLUSH: Duration = Duration::from_millis(200);
/// How long the end of a run waits for the disk to take the last records.
const SHUTDOWN_DISK_TIMEOUT: Duration = Duration::from_secs(5);
/// How often the state is logged and the snapshot rewritten.
const REPORT_PERIOD: Duration = Duration::from_secs(1);
/// Link health goes to the log this often.
const HEALTH_LOG_EVERY_REPORTS: u64 = 10;

/// One line of the events file (../shared/INTERFACES.md).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    /// Vehicle time, s since boot; `None` before the vehicle's clock is known.
    pub t_s: Option<f64>,
    pub event: &'static str,
    #[serde(flatten)]
    pub detail: serde_json::Map<String, serde_json::Value>,
}

fn detail(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    match v {
        serde_json::Value::Object(m) => m,
        _ => serde_json::Map::new(),
    }
}

/// The daemon's pure core for this scope: discovery, telemetry
/// requests, vehicle state, link health. No sockets, no clock of its own.
#[derive(Debug)]
pub struct Session {
    params: DaemonParams,
    encoder: FrameEncoder,
    peer: PeerTracker,
    intervals: Option<IntervalManager>,
    telemetry: Option<TelemetryDecoder>,
    /// Engine monitor; `None` when no aircraft profile was given.
    audit: Option<Audit>,
    /// Planning, takeover, streaming, hand-back; built with the audit.
    executive: Option<Executive>,
    /// What the audit and the executive are built from, at discovery and
    /// again for each new flight.
    aircraft: Option<(AircraftProfile, Option<SiteSet>)>,
    /// Plans run inside `on_frame` (tests, replay) or are handed out by
    /// [`Session::take_plan_job`] to run off the loop ([`run`]).
    plan_inline: bool,
    /// The autopilot's rally list, kept in step (`sites.use_rally_points`,
    /// with an aircraft profile); from discovery on.
    rally: Option<RallySync>,
    /// Frames waiting to be sent (the executive's output between calls).
    outbox: Vec<Vec<u8>>,
    events: Vec<Event>,
    statustext_log: LogBudget,
}

/// At most `STATUSTEXT_LOG_PER_S` log lines a second; the rest counted.
#[derive(Debug, Default)]
struct LogBudget {
    window_start: Option<Instant>,
    in_window: u32,
    suppressed: u64,
}

const STATUSTEXT_LOG_PER_S: u32 = 10;

impl LogBudget {
    fn allow(&mut self, now: Instant) -> bool {
        let fresh = self
            .window_start
            .is_none_or(|t| now.saturating_duration_since(t) >= Duration::from_secs(1));
        if fresh {
            self.window_start = Some(now);
            self.in_window = 0;
        }
        self.in_window += 1;
        self.in_window <= STATUSTEXT_LOG_PER_S
    }
}

impl Session {
    /// A session that monitors the engine with `profile` and plans over
    /// `sites` once a failure is declared.
    pub fn with_aircraft(
        params: DaemonParams,
        profile: AircraftProfile,
        sites: Option<SiteSet>,
    ) -> Self {
        let mut s = Self::new(params);
        s.aircraft = Some((profile, sites));
        s
    }

    /// A session that only watches the link and the vehicle state.
    pub fn new(params: DaemonParams) -> Self {
        let me = ComponentAddr {
            system: SystemId(params.link.system_id),
            component: ComponentId(params.link.component_id),
        };
        let timeout = Duration::from_secs_f64(params.link.heartbeat_timeout_s);
        Self {
            peer: PeerTracker::new(params.link.autopilot_system_id, timeout),
            encoder: FrameEncoder::new(me),
            intervals: None,
            telemetry: None,
            audit: None,
            executive: None,
            aircraft: None,
            rally: None,
            plan_inline: true,
            outbox: Vec::new(),
            events: Vec::new(),
            statustext_log: LogBudget::default(),
            params,
        }
    }

    /// Signs every frame the session sends.
    pub fn sign_with(&mut self, signing: std::sync::Arc<crate::link::signing::Signing>) {
        self.encoder.sign_with(signing);
    }

    /// Hands plans out through [`Session::take_plan_job`] instead of
    /// computing them inside `on_frame`.
    pub fn plan_in_background(&mut self) {
        self.plan_inline = false;
    }

    /// A plan to run; give its result to [`Session::on_plan`].
    pub fn take_plan_job(&mut self) -> Option<PlanJob> {
        self.executive.as_mut().and_then(Executive::take_plan_job)
    }

    /// A finished plan; returns frames to send.
    pub fn on_plan(&mut self, result: PlanResult, now: Instant) -> Vec<Vec<u8>> {
        if let (Some(ex), Some(tel)) = (self.executive.as_mut(), self.telemetry.as_ref()) {
            ex.on_plan(result, tel.state(), now);
        }
        self.collect_executive(now);
        std::mem::take(&mut self.outbox)
    }

    pub fn executive(&self) -> Option<&Executive> {
        self.executive.as_ref()
    }

    /// The daemon is stopping: hand back cleanly if commanding; returns the
    /// frames to send before the link closes.
    pub fn shutdown(&mut self, now: Instant) -> Vec<Vec<u8>> {
        if let Some(ex) = self.executive.as_mut() {
            ex.shutdown();
        }
        self.collect_executive(now);
        std::mem::take(&mut self.outbox)
    }

    /// Encodes what the executive wants sent, records its notes, and runs
    /// its plan job here when planning inline.
    fn collect_executive(&mut self, now: Instant) {
        let Some(ex) = self.executive.as_mut() else {
            return;
        };
        loop {
            ex.poll_ground(now);
            for m in ex.drain_messages() {
                self.outbox.push(self.encoder.encode(&m));
            }
            let t_s = self.telemetry.as_ref().and_then(|t| t.state().t_s);
            for (kind, fields) in ex.drain_notes() {
                self.events.push(Event {
                    t_s,
                    event: kind,
                    detail: detail(fields),
                });
            }
            if !self.plan_inline {
                break;
            }
            let Some(job) = ex.take_plan_job() else {
                break;
            };
            let result = job.run();
            if let Some(tel) = self.telemetry.as_ref() {
                ex.on_plan(result, tel.state(), now);
            }
        }
    }

    pub fn params(&self) -> &DaemonParams {
        &self.params
    }

    pub fn peer(&self) -> &PeerTracker {
        &self.peer
    }

    /// The vehicle state, once an autopilot has been discovered.
    pub fn state(&self) -> Option<&VehicleState> {
        self.telemetry.as_ref().map(TelemetryDecoder::state)
    }

    fn t_s(&self) -> Option<f64> {
        self.state().and_then(|s| s.t_s)
    }

    fn emit(&mut self, event: &'static str, d: serde_json::Value) {
        let e = Event {
            t_s: self.t_s(),
            event,
            detail: detail(d),
        };
        self.events.push(e);
    }

    pub fn drain_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// Our HEARTBEAT: an onboard controller, not an autopilot.
    pub fn heartbeat(&mut self) -> Vec<u8> {
        self.encoder.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
    }

    /// Handles one received frame; returns frames to send.
    pub fn on_frame(&mut self, frame: Frame, now: Instant) -> Vec<Vec<u8>> {
        let (verdict, event) = self.peer.accept(&frame, now);
        if let Some(e) = event {
            self.on_peer_event(e, now);
        }
        if verdict == Verdict::Ignored {
            return Vec::new();
        }
        let ack_for_us = match &frame.message {
            // target 0 (or an old MAVLink 1 ACK without targets) is a broadcast.
            MavMessage::COMMAND_ACK(ack) => (ack.target_system == 0
                || ack.target_system == self.params.link.system_id)
                .then_some(ack),
            _ => None,
        };
        if let Some(im) = self.intervals.as_mut() {
            im.on_message(frame.message.message_id());
            if let Some(ack) = ack_for_us {
                if let Some(e) = im.on_ack(ack) {
                    self.on_interval_event(e);
                }
            }
        }
        if let Some(r) = self.rally.as_mut() {
            let (out, event) = r.on_message(&frame.message, frame.source, now);
            for m in out {
                self.outbox.push(self.encoder.encode(&m));
            }
            if let Some(e) = event {
                self.on_rally_event(e);
            }
        }
        if let Some(tel) = self.telemetry.as_mut() {
            tel.apply(&frame.message);
            let events = tel.drain_events();
            for e in events {
                self.on_telemetry_event(e, now);
            }
        }
        let mut transition = None;
        if let (Some(audit), Some(tel)) = (self.audit.as_mut(), self.telemetry.as_ref()) {
            let (notes, tr) = audit.on_state(tel.state());
            transition = tr;
            for (kind, fields) in notes {
                self.events.push(Event {
                    t_s: tel.state().t_s,
                    event: kind,
                    detail: detail(fields),
                });
            }
        }
        if let (Some(ex), Some(tel)) = (self.executive.as_mut(), self.telemetry.as_ref()) {
            let state = tel.state();
            match &frame.message {
                MavMessage::HEARTBEAT(_) => {
                    if let Some(m) = &state.mode {
                        ex.on_heartbeat(m.value.custom_mode, &m.value.name);
                    }
                }
                MavMessage::COMMAND_ACK(_) => {
                    if let Some(ack) = ack_for_us {
                        ex.on_ack(ack, now);
                    }
                }
                _ => {}
            }
            if let Some(tr) = &transition {
                ex.on_engine(tr, state);
            }
            if matches!(
                frame.message,
                MavMessage::ATTITUDE(_)
                    | MavMessage::ATTITUDE_QUATERNION(_)
                    | MavMessage::GLOBAL_POSITION_INT(_)
            ) {
                ex.on_clock(state, now);
            }
        }
        self.collect_executive(now);
        let mut out = std::mem::take(&mut self.outbox);
        out.extend(self.poll_intervals(now));
        out
    }

    /// Advances timers; returns frames to send.
    pub fn on_tick(&mut self, now: Instant) -> Vec<Vec<u8>> {
        if let Some(e) = self.peer.poll(now) {
            self.on_peer_event(e, now);
        }
        if let Some(ex) = self.executive.as_mut() {
            ex.on_tick(now);
        }
        self.collect_executive(now);
        let mut out = std::mem::take(&mut self.outbox);
        out.extend(self.poll_intervals(now));
        out
    }

    fn poll_intervals(&mut self, now: Instant) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        if !self.peer.is_alive() {
            return out;
        }
        // New downloads wait while a glide is flown (it keeps its
        // candidates, and the link is its own).
        let gliding = self.executive.as_ref().is_some_and(Executive::in_glide);
        if let Some(r) = self.rally.as_mut() {
            let (msgs, event) = r.poll(now, !gliding);
            for m in msgs {
                out.push(self.encoder.encode(&m));
            }
            if let Some(e) = event {
                self.on_rally_event(e);
                self.collect_executive(now);
                out.append(&mut self.outbox);
            }
        }
        if let Some(im) = self.intervals.as_mut() {
            let (msg, events) = im.poll(now);
            if let Some(m) = msg {
                out.push(self.encoder.encode(&m));
            }
            for e in events {
                self.on_interval_event(e);
            }
        }
        out
    }

    fn on_peer_event(&mut self, e: PeerEvent, now: Instant) {
        match e {
            PeerEvent::Discovered(ap) => {
                tracing::info!(autopilot = %ap.addr, flavour = ?ap.flavour, vehicle_type = ap.vehicle_type, "autopilot discovered");
                self.intervals = Some(IntervalManager::new(
                    ap,
                    &self.params.link,
                    &self.params.telemetry,
                    now,
                ));
                self.telemetry = Some(TelemetryDecoder::new(ap.flavour, &self.params.telemetry));
                if let Some((profile, _)) = &self.aircraft {
                    if ap.flavour == crate::link::Flavour::ArduPilot {
                        explain_bank_clamp(&self.params, profile);
                    }
                }
                if self.aircraft.is_some() && self.params.sites.use_rally_points {
                    let me = self.encoder.addr();
                    self.rally = Some(RallySync::new(me, ap.addr, &self.params.sites, now));
                }
                self.start_flight(ap);
                self.emit(
                    "connected",
                    json!({
                        "system_id": ap.addr.system.0,
                        "component_id": ap.addr.component.0,
                        "flavour": ap.flavour,
                        "vehicle_type": ap.vehicle_type,
                    }),
                );
            }
            PeerEvent::HeartbeatLost { silent_for } => {
                tracing::warn!(
                    silent_for_s = silent_for.as_secs_f64(),
                    "autopilot heartbeat lost"
                );
                self.emit(
                    "link_lost",
                    json!({ "silent_for_s": silent_for.as_secs_f64() }),
                );
                if let Some(ex) = self.executive.as_mut() {
                    ex.on_link_lost();
                }
            }
            PeerEvent::AddressChanged { from, to } => {
                tracing::warn!(%from, %to, "autopilot heartbeat back from a new address; following it");
                self.emit(
                    "autopilot_address_changed",
                    json!({ "from": from.to_string(), "to": to.to_string() }),
                );
                if let Some(im) = self.intervals.as_mut() {
                    im.restart(now);
                }
                self.refresh_rally(now);
            }
            PeerEvent::HeartbeatRegained { silent_for } => {
                tracing::info!(
                    silent_for_s = silent_for.as_secs_f64(),
                    "autopilot heartbeat back"
                );
                // It may have rebooted or the link been re-established: intervals
                // are per link and lost on reboot, so ask for everything again.
                if let Some(im) = self.intervals.as_mut() {
                    im.restart(now);
                }
                self.refresh_rally(now);
                self.emit(
                    "link_regained",
                    json!({ "silent_for_s": silent_for.as_secs_f64() }),
                );
            }
        }
    }

    /// A fresh engine monitor and executive for `ap` (at discovery, and
    /// after the autopilot reboots: a new flight).
    fn start_flight(&mut self, ap: crate::link::Autopilot) {
        if let Some((profile, sites)) = &self.aircraft {
            self.audit = Some(Audit::new(self.params.clone(), profile));
            let mut ex = Executive::new(
                self.params.clone(),
                profile.clone(),
                sites.clone(),
                ap.flavour,
                ap.addr,
            );
            if let Some(r) = &self.rally {
                ex.set_rally_points(r.points().to_vec());
            }
            self.executive = Some(ex);
        }
    }

    /// The autopilot rebooted or came back (its rally list may have
    /// changed): download it again now, cancelling one under way.
    fn refresh_rally(&mut self, now: Instant) {
        if let Some(cancel) = self.rally.as_mut().and_then(|r| r.refresh_now(now)) {
            self.outbox.push(self.encoder.encode(&cancel));
        }
    }

    /// A rally download's outcome: a new list goes to the executive (for
    /// the next failure), to the events and to the ground station; a list
    /// that cannot be read is a warning, and the last one read stays.
    fn on_rally_event(&mut self, e: SyncEvent) {
        match e {
            SyncEvent::Loaded {
                points,
                skipped,
                first,
            } => {
                // Home's elevation may not be known yet (HOME_POSITION comes
                // at 0.5 Hz): then the fields are judged at the failure.
                let home_m = self
                    .state()
                    .and_then(crate::executive::context::home_amsl_m);
                let judged: Vec<_> = points
                    .iter()
                    .map(|p| home_m.map(|h| RallyField::from_point(p, h, &self.params.sites)))
                    .collect();
                let listed: Vec<_> = points
                    .iter()
                    .zip(&judged)
                    .map(|(p, field)| {
                        let field = field.as_ref();
                        json!({
                            "site": p.name(),
                            "lat_deg": p.lat_deg,
                            "lon_deg": p.lon_deg,
                            "alt_m": p.alt_m,
                            "alt_ref": p.alt_ref,
                            "elevation_m": field.and_then(|f| f.as_ref().ok()).map(|f| f.centre.alt_m),
                            "refused": field.and_then(|f| f.as_ref().err()).map(ToString::to_string),
                        })
                    })
                    .collect();
                for why in &skipped {
                    tracing::warn!(why = %why, "rally list item skipped");
                }
                let refused: Vec<_> = judged
                    .iter()
                    .flatten()
                    .filter_map(|f| f.as_ref().err())
                    .collect();
                for why in &refused {
                    tracing::warn!(why = %why, "rally point not usable as a landing field");
                }
                let n = points.len();
                let usable = n - refused.len();
                let refused = skipped.len() + refused.len();
                tracing::info!(
                    count = n,
                    refused,
                    changed = !first,
                    "rally points loaded from the autopilot"
                );
                let text = match (first, refused) {
                    (true, 0) => format!("{usable} rally fields loaded"),
                    (false, 0) => format!("rally list changed: {usable} fields"),
                    (_, r) => format!("{usable} rally fields, {r} refused"),
                };
                if let Some(ex) = self.executive.as_mut() {
                    ex.set_rally_points(points);
                    ex.say(MavSeverity::MAV_SEVERITY_INFO, &text);
                }
                let skipped: Vec<String> = skipped.iter().map(ToString::to_string).collect();
                self.emit(
                    "rally_points_loaded",
                    json!({ "count": n, "usable": usable, "changed": !first, "points": listed, "skipped": skipped }),
                );
            }
            SyncEvent::Unavailable {
                error,
                first_of_streak,
            } => {
                tracing::warn!(error = %error, "cannot read the autopilot's rally list; the sites known so far still count");
                if first_of_streak {
                    if let Some(ex) = self.executive.as_mut() {
                        ex.say(MavSeverity::MAV_SEVERITY_WARNING, "rally list unreadable");
                    }
                }
                let kept = self.rally.as_ref().map_or(0, |r| r.points().len());
                self.emit(
                    "rally_points_unavailable",
                    json!({ "why": error.to_string(), "kept": kept }),
                );
            }
        }
    }

    fn on_interval_event(&mut self, e: IntervalEvent) {
        match e {
            IntervalEvent::Accepted { name } => {
                tracing::debug!(stream = name, "message interval accepted")
            }
            IntervalEvent::Refused { name, result } => {
                tracing::warn!(stream = name, result = ?result, "autopilot refused the message interval");
                self.emit(
                    "stream_refused",
                    json!({ "stream": name, "result": format!("{result:?}") }),
                );
            }
            IntervalEvent::NoAck { name } => {
                tracing::warn!(
                    stream = name,
                    "no COMMAND_ACK for the message interval after every retry"
                );
            }
            IntervalEvent::Rerequested {
                name,
                observed_hz,
                requested_hz,
            } => {
                // Behind MAVProxy this is its REQUEST_DATA_STREAM resetting
                // ArduPilot's intervals (see link::intervals): worth a record.
                tracing::info!(
                    stream = name,
                    observed_hz,
                    requested_hz,
                    "stream below its rate; requested again"
                );
                self.emit(
                    "stream_rerequested",
                    json!({ "stream": name, "observed_hz": observed_hz, "requested_hz": requested_hz }),
                );
            }
            IntervalEvent::Absent { name, optional } => {
                if optional {
                    tracing::info!(
                        stream = name,
                        "stream not sent by this autopilot (sensor absent?)"
                    );
                } else {
                    tracing::warn!(stream = name, "required stream is not arriving");
                }
                self.emit(
                    "stream_absent",
                    json!({ "stream": name, "optional": optional }),
                );
            }
            IntervalEvent::Returned { name, observed_hz } => {
                tracing::info!(stream = name, observed_hz, "stream arriving again");
            }
        }
    }

    fn on_telemetry_event(&mut self, e: TelemetryEvent, now: Instant) {
        match e {
            TelemetryEvent::ReferenceSet(r) => {
                tracing::info!(
                    lat_deg = r.origin.lat_deg(),
                    lon_deg = r.origin.lon_deg(),
                    alt_m = r.origin.alt_m,
                    "local frame origin set from HOME_POSITION"
                );
                self.emit("reference_set", json!({ "lat_deg": r.origin.lat_deg(), "lon_deg": r.origin.lon_deg(), "alt_m": r.origin.alt_m }));
            }
            TelemetryEvent::ReferenceMoved { to, moved_m, .. } => {
                tracing::warn!(moved_m, "home moved; local frame re-anchored");
                self.emit("reference_set", json!({ "lat_deg": to.origin.lat_deg(), "lon_deg": to.origin.lon_deg(), "alt_m": to.origin.alt_m, "moved_m": moved_m }));
            }
            TelemetryEvent::VehicleRebooted { from_t_s, to_t_s } => {
                tracing::warn!(
                    from_t_s,
                    to_t_s,
                    "vehicle clock went backwards: autopilot rebooted; state cleared"
                );
                if let Some(im) = self.intervals.as_mut() {
                    im.restart(now);
                }
                self.refresh_rally(now);
                self.emit(
                    "vehicle_rebooted",
                    json!({ "from_t_s": from_t_s, "to_t_s": to_t_s }),
                );
                // Whatever was being flown is over: the autopilot starts in
                // its own mode with none of our targets. Stop (no mode to
                // restore on a fresh autopilot) and watch for a new failure.
                if let Some(ex) = self.executive.as_mut().filter(|ex| ex.in_glide()) {
                    ex.hand_back(crate::executive::HandBack::AutopilotRebooted, false);
                }
                self.collect_executive(now);
                if let Some(ap) = self.peer.autopilot() {
                    self.start_flight(ap);
                }
            }
            TelemetryEvent::StatusText { severity, text } => {
                // An autopilot (or a flood) can send hundreds a second: the
                // log gets a bounded share, the rest is counted.
                if self.statustext_log.allow(now) {
                    tracing::info!(severity, text = %text, "autopilot says");
                } else {
                    self.statustext_log.suppressed += 1;
                }
            }
            TelemetryEvent::PositionJump { jump_m, believed } => {
                if believed {
                    tracing::warn!(jump_m, "position jump persisted; now believed");
                } else {
                    tracing::warn!(
                        jump_m,
                        "position jump refused (GPS glitch?); position goes stale"
                    );
                }
                self.emit(
                    "position_jump",
                    json!({ "jump_m": jump_m, "believed": believed }),
                );
            }
            TelemetryEvent::ThrottleServoMismatch { channel, mismatch } => {
                tracing::warn!(
                    channel,
                    throttle_moved = mismatch.hud_range_frac,
                    servo_moved = mismatch.servo_range_frac,
                    "the throttle servo does not follow the throttle: using VFR_HUD.throttle; set telemetry.throttle_servo_channel to the throttle's output (0 reads VFR_HUD.throttle)"
                );
                self.emit(
                    "throttle_servo_mismatch",
                    json!({
                        "channel": channel,
                        "throttle_moved_frac": mismatch.hud_range_frac,
                        "servo_moved_frac": mismatch.servo_range_frac,
                    }),
                );
            }
        }
    }

    /// Everything worth writing to the snapshot file.
    pub fn snapshot(&self, link: &LinkStats) -> serde_json::Value {
        json!({
            "autopilot": self.peer.autopilot(),
            "heartbeat_alive": self.peer.is_alive(),
            "peer": self.peer.stats(),
            "link": link,
            "telemetry": self.telemetry.as_ref().map(TelemetryDecoder::stats),
            "statustext_not_logged": self.statustext_log.suppressed,
            "streams": self.intervals.as_ref().map(IntervalManager::health),
            "state": self.state().map(VehicleState::to_json),
            "engine": self.audit.as_ref().map(Audit::health),
            "executive": self.executive.as_ref().map(Executive::status),
            "rally": self.rally.as_ref().map(|r| json!({ "points": r.points().len(), "stats": r.stats() })),
        })
    }

    fn log_state(&self) {
        let Some(s) = self.state() else {
            tracing::info!("waiting for an autopilot heartbeat");
            return;
        };
        let pos = s.position.as_ref().map(|p| p.value);
        tracing::info!(
            t_s = s.t_s.unwrap_or(f64::NAN),
            lat_deg = pos.map_or(f64::NAN, |p| p.geodetic.lat_deg()),
            lon_deg = pos.map_or(f64::NAN, |p| p.geodetic.lon_deg()),
            height_m = pos.and_then(|p| p.height_m).unwrap_or(f64::NAN),
            airspeed_mps = s.airspeed_mps.map_or(f64::NAN, |v| v.value),
            rpm = s.engine_rpm.map_or(f64::NAN, |v| v.value.rpm),
            throttle = s.throttle.map_or(f64::NAN, |v| v.value.frac),
            accel_x_mps2 = s.accel.map_or(f64::NAN, |v| v.value.accel_body_frd_mps2.x),
            mode = s.mode.as_ref().map_or("?", |m| m.value.name.as_str()),
            armed = s.mode.as_ref().is_some_and(|m| m.value.armed),
            "vehicle"
        );
    }

    fn log_health(&self, link: &LinkStats) {
        let d = link.decoder;
        tracing::info!(
            frames_ok = d.frames_ok,
            bad_crc = d.bad_crc,
            unknown = d.unknown_message,
            undecodable = d.undecodable,
            truncated = d.truncated,
            bytes_skipped = d.bytes_skipped,
            foreign = self.peer.stats().foreign_frames,
            dropped_inbound = link.dropped_inbound,
            reconnects = link.connects.saturating_sub(1),
            "link health"
        );
        if let Some(im) = &self.intervals {
            for h in im.health() {
                tracing::debug!(stream = h.name, requested_hz = h.requested_hz, observed_hz = h.observed_hz.unwrap_or(f64::NAN), state = ?h.state, "stream");
            }
        }
    }
}

/// ArduPlane with STALL_PREVENTION 1 clamps every bank, a forced one too,
/// to ±25° below AIRSPEED_MIN: say at start-up what this profile plans with
/// and which autopilot parameter decides it.
fn explain_bank_clamp(params: &DaemonParams, profile: &AircraftProfile) {
    let bank_deg = params
        .envelope
        .bank_max_deg
        .min(profile.envelope.bank_max_deg);
    if bank_deg <= 25.0 + 1e-6 {
        tracing::info!(bank_max_deg = bank_deg, "planning within ArduPlane's 25° stall-prevention bank clamp; to bank more set STALL_PREVENTION 0 (or lower AIRSPEED_MIN) and raise envelope.bank_max_deg in the aircraft profile");
    } else {
        tracing::warn!(bank_max_deg = bank_deg, best_glide_mps = profile.engine_out.best_glide_airspeed_mps, "this profile plans with more than 25° of bank: ArduPlane clamps forced bank to 25° below AIRSPEED_MIN when STALL_PREVENTION is 1 — check that best glide is above AIRSPEED_MIN or set STALL_PREVENTION 0, or the turns will be wider than planned");
    }
}

/// Where `run` writes what it sees.
#[derive(Debug, Default)]
pub struct Outputs {
    /// Events file, one JSON object a line (appended).
    pub events_file: Option<PathBuf>,
    /// Rewritten every second with the whole state.
    pub snapshot_file: Option<PathBuf>,
    /// In-process observers (tests).
    pub events_tx: Option<mpsc::UnboundedSender<Event>>,
    /// Flight log: every frame in and out, as a rotated `.tlog`.
    pub tlog: Option<TlogWriter>,
    /// The snapshot, every second, for an in-process observer (the demo).
    pub status_tx: Option<tokio::sync::watch::Sender<serde_json::Value>>,
}

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("cannot open the events file {}: {source}", path.display())]
    EventsFile {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Runs the session over `link` until `shutdown` completes or the link task
/// ends; returns the session as it ended (after its hand-back).
///
/// # Errors
/// The events file cannot be opened.
pub async fn run(
    mut session: Session,
    mut link: Link,
    shutdown: impl std::future::Future<Output = ()>,
    mut outputs: Outputs,
) -> Result<Session, DaemonError> {
    let events_file = match &outputs.events_file {
        Some(path) => Some(
            File::options()
                .create(true)
                .append(true)
                .open(path)
                .map_err(|source| DaemonError::EventsFile {
                    path: path.clone(),
                    source,
                })?,
        ),
        None => None,
    };
    // Every disk write goes through the recorder's thread: the loop below
    // never waits on the disk (`recorder`, the stall it was built for).
    let recorder = Recorder::start(
        Sinks {
            events: events_file.map(|f| Box::new(f) as Box<dyn Write + Send>),
            tlog: outputs.tlog.take(),
            snapshot: outputs.snapshot_file.clone(),
        },
        recorder::CAPACITY,
    );
    let mut heartbeat = tokio::time::interval(Duration::from_secs_f64(
        1.0 / session.params.link.heartbeat_rate_hz,
    ));
    heartbeat.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut poll = tokio::time::interval(POLL_PERIOD);
    poll.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut report = tokio::time::interval(REPORT_PERIOD);
    report.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut reports: u64 = 0;
    // systemd (Type=notify): ready once the loop runs; the watchdog is pinged
    // from this loop only, so a hung loop stops the pings and gets restarted.
    // Both are no-ops outside systemd.
    let _ = sd_notify::notify(
        false,
        &[
            sd_notify::NotifyState::Ready,
            sd_notify::NotifyState::Status("monitoring"),
        ],
    );
    let mut watchdog_usec = 0u64;
    let mut watchdog = sd_notify::watchdog_enabled(false, &mut watchdog_usec).then(|| {
        let mut w = tokio::time::interval(Duration::from_micros((watchdog_usec / 2).max(1000)));
        w.set_missed_tick_behavior(MissedTickBehavior::Delay);
        w
    });
    // Plans take tens to hundreds of milliseconds: they run on the blocking
    // pool while the loop keeps streaming; results come back here.
    session.plan_in_background();
    let (plans_tx, mut plans_rx) = mpsc::unbounded_channel::<PlanResult>();
    let mut pinned = None;
    tokio::pin!(shutdown);
    loop {
        let out = tokio::select! {
            () = &mut shutdown => break,
            Some(result) = plans_rx.recv() => session.on_plan(result, Instant::now()),
            frame = link.frames.recv() => match frame {
                Some(f) => {
                    recorder.frame(&f.raw);
                    session.on_frame(f, Instant::now())
                }
                None => break,
            },
            _ = heartbeat.tick() => vec![session.heartbeat()],
            _ = async { match watchdog.as_mut() { Some(w) => { w.tick().await; } None => std::future::pending::<()>().await } } => {
                let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
                Vec::new()
            }
            _ = poll.tick() => session.on_tick(Instant::now()),
            _ = report.tick() => {
                reports += 1;
                session.log_state();
                let stats = link.stats();
                if reports.is_multiple_of(HEALTH_LOG_EVERY_REPORTS) {
                    session.log_health(&stats);
                }
                if recorder.wants_snapshot() || outputs.status_tx.is_some() {
                    let body = session.snapshot(&stats);
                    if let Some(tx) = &outputs.status_tx {
                        let _ = tx.send(body.clone());
                    }
                    recorder.snapshot(body);
                }
                Vec::new()
            }
        };
        if session.peer().autopilot_from() != pinned {
            pinned = session.peer().autopilot_from();
            link.pin_peer(pinned);
        }
        for bytes in out {
            recorder.frame(&bytes);
            link.send(bytes);
        }
        if let Some(job) = session.take_plan_job() {
            let tx = plans_tx.clone();
            tokio::task::spawn_blocking(move || {
                // The loop may have ended: then nobody needs the plan.
                let _ = tx.send(job.run());
            });
        }
        write_events(&mut session, &recorder, &outputs);
    }
    // A clean hand-back (the autopilot gets its old mode back) before the
    // link goes; the writer task gets a moment to put it on the wire.
    let last = session.shutdown(Instant::now());
    let handing_back = !last.is_empty();
    for bytes in last {
        recorder.frame(&bytes);
        link.send(bytes);
    }
    write_events(&mut session, &recorder, &outputs);
    if handing_back {
        tokio::time::sleep(SHUTDOWN_FLUSH).await;
    }
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
    if recorder.wants_snapshot() {
        recorder.snapshot(session.snapshot(&link.stats()));
    }
    // The hand-back is on the wire; what is left is the record of it.
    let _ = tokio::task::spawn_blocking(move || recorder.finish(SHUTDOWN_DISK_TIMEOUT)).await;
    Ok(session)
}

/// Hands the session's new events to the recorder and the observers.
fn write_events(session: &mut Session, recorder: &Recorder, outputs: &Outputs) {
    for e in session.drain_events() {
        recorder.event(&e);
        if let Some(tx) = &outputs.events_tx {
            // A test that stopped listening is not the daemon's problem.
            let _ = tx.send(e);
        }
    }
}
