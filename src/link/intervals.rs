//! Asking the autopilot for the telemetry the daemon needs
//! (MAV_CMD_SET_MESSAGE_INTERVAL), checking that it took — by COMMAND_ACK and
//! by the rate actually observed — and asking again when it did not.
//!
//! COMMAND_ACK does not say which message a SET_MESSAGE_INTERVAL was for, so
//! requests go one at a time and an ACK answers the outstanding one. Pure:
//! time is passed in.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavCmd, MavResult, COMMAND_ACK_DATA, COMMAND_LONG_DATA};
use serde::Serialize;
use tokio::time::Instant;

use mavlink::Message;

use super::frame::MavMessage;
use super::peer::{Autopilot, Flavour};
use crate::params::daemon::{LinkParams, TelemetryParams};

/// How many times a stream that arrives too slowly is requested again before
/// it is reported absent (the autopilot may simply not have that sensor).
const MAX_REREQUESTS: u32 = 3;
/// HOME_POSITION changes rarely; its rate is not worth a parameter.
const HOME_POSITION_RATE_HZ: f64 = 0.5;
/// A stream's observed rate is judged over a window holding this many
/// expected arrivals (at least `MIN_RATE_WINDOW_S`, at most
/// `telemetry.rate_check_period_s`): 1 s for a 20 Hz stream, so a rate that
/// someone else on the link changed is noticed within a second or two. That
/// happens behind MAVProxy: every 15 s it sends the autopilot
/// REQUEST_DATA_STREAM(ALL, 4 Hz) on the link it shares with the daemon, and
/// ArduPilot then resets the interval of every message in every stream group
/// (GCS_MAVLINK::handle_request_data_stream) — the daemon's 20 Hz become 4.
const RATE_WINDOW_ARRIVALS: f64 = 20.0;
const MIN_RATE_WINDOW_S: f64 = 1.0;
/// No stream at all has arrived for this long, after streams were flowing:
/// the link is down (or the autopilot gone), not a rate wrong — no stream
/// is judged until they flow again (the link's own timeout says what
/// happened). Streams that never started are still judged (and reported
/// absent). 0.5 s with windows of ≥ 1 s and a tolerance of one half: a
/// stop late in a window leaves it at half its rate or more, an earlier one
/// is quiet by the window's end.
const LINK_QUIET_S: f64 = 0.5;

/// One message stream to request.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StreamSpec {
    pub name: &'static str,
    pub msg_id: u32,
    pub rate_hz: f64,
    /// Optional streams come from sensors an autopilot may lack (RPM, EFI,
    /// ESC): their absence is reported once, not fought.
    pub optional: bool,
}

/// A stream of the named message. The names are literals of this file, all
/// checked by a test to exist in the dialect.
fn spec(name: &'static str, rate_hz: f64, optional: bool) -> StreamSpec {
    StreamSpec {
        name,
        msg_id: MavMessage::message_id_from_name(name).unwrap_or(u32::MAX),
        rate_hz,
        optional,
    }
}

/// The streams the daemon needs from an autopilot of this flavour. Message
/// choice follows what each autopilot actually sends (../shared/autopilots/):
/// ArduPlane has RAW_IMU and SCALED_IMU2 but SCALED_IMU/HIGHRES_IMU in no
/// stream group; PX4 refuses RAW_IMU and has HIGHRES_IMU, its wind as
/// WIND_COV (no WIND), and RPM only as RAW_RPM.
pub fn streams_for(flavour: Flavour, t: &TelemetryParams) -> Vec<StreamSpec> {
    let s = spec;
    let mut v = vec![
        s("ATTITUDE", t.attitude_rate_hz, false),
        s("GLOBAL_POSITION_INT", t.position_rate_hz, false),
        s("VFR_HUD", t.vfr_hud_rate_hz, false),
        s("SERVO_OUTPUT_RAW", t.servo_output_rate_hz, false),
        s("SYS_STATUS", t.status_rate_hz, false),
        s("EXTENDED_SYS_STATE", t.status_rate_hz, true),
        s("HOME_POSITION", HOME_POSITION_RATE_HZ, true),
        // The pilot's switches (an RC override switch, if configured).
        s("RC_CHANNELS", t.status_rate_hz, true),
    ];
    match flavour {
        Flavour::ArduPilot => v.extend([
            s("RAW_IMU", t.imu_rate_hz, false),
            s("SCALED_IMU2", t.imu_rate_hz, true),
            s("RPM", t.rpm_rate_hz, true),
            s("WIND", t.wind_rate_hz, true),
            s("ESC_TELEMETRY_1_TO_4", t.rpm_rate_hz, true),
            s("EFI_STATUS", t.rpm_rate_hz, true),
        ]),
        Flavour::Px4 => v.extend([
            s("HIGHRES_IMU", t.imu_rate_hz, false),
            s("SCALED_IMU", t.imu_rate_hz, true),
            s("RAW_RPM", t.rpm_rate_hz, true),
            // PX4's wind estimate (WIND is ArduPilot's).
            s("WIND_COV", t.wind_rate_hz, true),
        ]),
        Flavour::Other(_) => v.extend([
            s("SCALED_IMU", t.imu_rate_hz, true),
            s("HIGHRES_IMU", t.imu_rate_hz, true),
            s("RAW_IMU", t.imu_rate_hz, true),
            s("RAW_RPM", t.rpm_rate_hz, true),
        ]),
    }
    v
}

/// Where one stream's request stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RequestState {
    Queued,
    AwaitingAck,
    Accepted,
    /// The autopilot answered with this MAV_RESULT; not retried.
    Refused(u8),
    /// No ACK (or only "temporarily rejected") after every retry; the rate
    /// check may still find it arriving.
    NoAck,
}

/// A stream's health for logs and the snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct StreamHealth {
    pub name: &'static str,
    pub requested_hz: f64,
    /// Over the last complete check window; `None` before the first.
    pub observed_hz: Option<f64>,
    pub state: RequestState,
    pub absent: bool,
}

/// Something worth telling the operator.
#[derive(Debug, Clone, PartialEq)]
pub enum IntervalEvent {
    Accepted {
        name: &'static str,
    },
    Refused {
        name: &'static str,
        result: MavResult,
    },
    NoAck {
        name: &'static str,
    },
    Rerequested {
        name: &'static str,
        observed_hz: f64,
        requested_hz: f64,
    },
    Absent {
        name: &'static str,
        optional: bool,
    },
    Returned {
        name: &'static str,
        observed_hz: f64,
    },
}

#[derive(Debug)]
struct Stream {
    spec: StreamSpec,
    state: RequestState,
    attempt: u32,
    sent_at: Option<Instant>,
    window_start: Instant,
    window_count: u32,
    observed_hz: Option<f64>,
    rerequests: u32,
    absent: bool,
}

impl Stream {
    /// How long this stream's observed rate is counted before it is judged.
    fn window(&self, longest: Duration) -> Duration {
        let s = (RATE_WINDOW_ARRIVALS / self.spec.rate_hz).clamp(
            MIN_RATE_WINDOW_S,
            longest.as_secs_f64().max(MIN_RATE_WINDOW_S),
        );
        Duration::from_secs_f64(s)
    }
}

#[derive(Debug)]
pub struct IntervalManager {
    target: Autopilot,
    streams: Vec<Stream>,
    ack_timeout: Duration,
    retries: u32,
    /// The longest rate window (`telemetry.rate_check_period_s`).
    check_period: Duration,
    tolerance_frac: f64,
    outstanding: Option<usize>,
    /// Stream messages since the last poll, and when the last poll saw some.
    arrivals_since_poll: u32,
    last_arrivals_at: Option<Instant>,
}

impl IntervalManager {
    pub fn new(target: Autopilot, link: &LinkParams, t: &TelemetryParams, now: Instant) -> Self {
        let streams = streams_for(target.flavour, t)
            .into_iter()
            .map(|spec| Stream {
                spec,
                state: RequestState::Queued,
                attempt: 0,
                sent_at: None,
                window_start: now,
                window_count: 0,
                observed_hz: None,
                rerequests: 0,
                absent: false,
            })
            .collect();
        Self {
            target,
            streams,
            ack_timeout: Duration::from_secs_f64(link.command_ack_timeout_s),
            retries: link.command_retries,
            check_period: Duration::from_secs_f64(t.rate_check_period_s),
            tolerance_frac: t.rate_tolerance_frac,
            outstanding: None,
            arrivals_since_poll: 0,
            last_arrivals_at: None,
        }
    }

    /// Counts an arrival from the autopilot towards the observed rates.
    pub fn on_message(&mut self, msg_id: u32) {
        if let Some(s) = self.streams.iter_mut().find(|s| s.spec.msg_id == msg_id) {
            s.window_count = s.window_count.saturating_add(1);
            self.arrivals_since_poll = self.arrivals_since_poll.saturating_add(1);
        }
    }

    /// Takes a COMMAND_ACK; only one for SET_MESSAGE_INTERVAL matters here.
    pub fn on_ack(&mut self, ack: &COMMAND_ACK_DATA) -> Option<IntervalEvent> {
        if ack.command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
            return None;
        }
        let i = self.outstanding.take()?;
        let s = &mut self.streams[i];
        s.sent_at = None;
        let name = s.spec.name;
        match ack.result {
            MavResult::MAV_RESULT_ACCEPTED => {
                s.state = RequestState::Accepted;
                Some(IntervalEvent::Accepted { name })
            }
            MavResult::MAV_RESULT_IN_PROGRESS => {
                // Still working on it: keep waiting for the final answer.
                self.outstanding = Some(i);
                None
            }
            // Busy: asked again, but no more often than the retries allow.
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED if s.attempt > self.retries => {
                s.state = RequestState::NoAck;
                Some(IntervalEvent::NoAck { name })
            }
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED => {
                s.state = RequestState::Queued;
                None
            }
            result => {
                s.state = RequestState::Refused(result as u8);
                Some(IntervalEvent::Refused { name, result })
            }
        }
    }

    /// Advances timers: returns the next request to send, if any, and events.
    pub fn poll(&mut self, now: Instant) -> (Option<MavMessage>, Vec<IntervalEvent>) {
        let mut events = Vec::new();
        // ACK timeout of the outstanding request.
        if let Some(i) = self.outstanding {
            let s = &mut self.streams[i];
            match s.sent_at {
                // IN_PROGRESS was answered: wait a full timeout again.
                None => s.sent_at = Some(now),
                Some(sent) if now.saturating_duration_since(sent) >= self.ack_timeout => {
                    self.outstanding = None;
                    s.sent_at = None;
                    if s.attempt > self.retries {
                        s.state = RequestState::NoAck;
                        events.push(IntervalEvent::NoAck { name: s.spec.name });
                    } else {
                        s.state = RequestState::Queued;
                    }
                }
                Some(_) => {}
            }
        }
        // Observed-rate windows, each stream its own.
        if self.arrivals_since_poll > 0 {
            self.arrivals_since_poll = 0;
            self.last_arrivals_at = Some(now);
        }
        let link_quiet = self.last_arrivals_at.is_some_and(|t| {
            now.saturating_duration_since(t) > Duration::from_secs_f64(LINK_QUIET_S)
        });
        for s in &mut self.streams {
            if link_quiet || matches!(s.state, RequestState::Queued | RequestState::AwaitingAck) {
                // Judged from the answer on (or from when the link is back),
                // not from before.
                s.window_start = now;
                s.window_count = 0;
                continue;
            }
            let window = now.saturating_duration_since(s.window_start);
            if window < s.window(self.check_period) {
                continue;
            }
            let observed = f64::from(s.window_count) / window.as_secs_f64();
            s.window_start = now;
            s.window_count = 0;
            s.observed_hz = Some(observed);
            if matches!(s.state, RequestState::Refused(_)) {
                continue;
            }
            let low = observed < self.tolerance_frac * s.spec.rate_hz;
            if !low {
                if s.absent {
                    events.push(IntervalEvent::Returned {
                        name: s.spec.name,
                        observed_hz: observed,
                    });
                }
                s.absent = false;
                s.rerequests = 0;
            } else if s.rerequests < MAX_REREQUESTS
                && !(s.spec.optional && observed == 0.0 && s.rerequests >= 1)
            {
                s.rerequests += 1;
                s.state = RequestState::Queued;
                s.attempt = 0;
                events.push(IntervalEvent::Rerequested {
                    name: s.spec.name,
                    observed_hz: observed,
                    requested_hz: s.spec.rate_hz,
                });
            } else if !s.absent {
                s.absent = true;
                events.push(IntervalEvent::Absent {
                    name: s.spec.name,
                    optional: s.spec.optional,
                });
            }
        }
        // Next request, one at a time.
        if self.outstanding.is_none() {
            if let Some(i) = self
                .streams
                .iter()
                .position(|s| s.state == RequestState::Queued)
            {
                let s = &mut self.streams[i];
                s.state = RequestState::AwaitingAck;
                s.attempt += 1;
                s.sent_at = Some(now);
                self.outstanding = Some(i);
                return (Some(self.request(i)), events);
            }
        }
        (None, events)
    }

    /// Asks for everything again (after a reconnect or an autopilot reboot:
    /// intervals are per link and lost on reboot).
    pub fn restart(&mut self, now: Instant) {
        self.outstanding = None;
        for s in &mut self.streams {
            s.state = RequestState::Queued;
            s.attempt = 0;
            s.sent_at = None;
            s.window_start = now;
            s.window_count = 0;
            s.rerequests = 0;
        }
    }

    pub fn health(&self) -> Vec<StreamHealth> {
        self.streams
            .iter()
            .map(|s| StreamHealth {
                name: s.spec.name,
                requested_hz: s.spec.rate_hz,
                observed_hz: s.observed_hz,
                state: s.state,
                absent: s.absent,
            })
            .collect()
    }

    fn request(&self, i: usize) -> MavMessage {
        let s = &self.streams[i];
        let interval_us = (1e6 / s.spec.rate_hz).round();
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: self.target.addr.system.0,
            target_component: self.target.addr.component.0,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            // Confirmation counts retransmissions of the same command.
            confirmation: u8::try_from(s.attempt.saturating_sub(1)).unwrap_or(u8::MAX),
            param1: s.spec.msg_id as f32,
            param2: interval_us as f32,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            // 0: the reply goes to the requester's link.
            param7: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::ids::{ComponentAddr, ComponentId, SystemId};
    use crate::params::DaemonParams;

    fn params() -> DaemonParams {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/masc.toml");
        DaemonParams::load_with_env(&file, &[], std::iter::empty()).expect("shipped params load")
    }

    fn ardupilot() -> Autopilot {
        Autopilot {
            addr: ComponentAddr {
                system: SystemId(1),
                component: ComponentId(1),
            },
            flavour: Flavour::ArduPilot,
            vehicle_type: 1,
        }
    }

    fn ack(result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            result,
            ..Default::default()
        }
    }

    fn requested_id(m: &MavMessage) -> (u32, f32) {
        match m {
            MavMessage::COMMAND_LONG(c) => {
                assert_eq!(c.command, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
                assert_eq!((c.target_system, c.target_component), (1, 1));
                (c.param1 as u32, c.param2)
            }
            other => panic!("not a request: {other:?}"),
        }
    }

    #[test]
    fn every_stream_name_exists_in_the_dialect_and_stays_under_40_hz() {
        let p = params();
        for flavour in [Flavour::ArduPilot, Flavour::Px4, Flavour::Other(8)] {
            for s in streams_for(flavour, &p.telemetry) {
                assert_ne!(s.msg_id, u32::MAX, "{}", s.name);
                assert!(
                    s.rate_hz <= 40.0 && s.rate_hz > 0.0,
                    "{} at {} Hz",
                    s.name,
                    s.rate_hz
                );
            }
        }
        let px4: Vec<_> = streams_for(Flavour::Px4, &p.telemetry)
            .into_iter()
            .map(|s| s.name)
            .collect();
        assert!(!px4.contains(&"RAW_IMU"), "PX4 refuses RAW_IMU");
        assert!(px4.contains(&"HIGHRES_IMU"));
    }

    #[test]
    fn requests_go_one_at_a_time_and_acks_advance_them() {
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        let (first, _) = m.poll(t0);
        let (id, interval_us) = requested_id(&first.expect("a request"));
        assert_eq!(id, 30, "ATTITUDE first");
        assert_eq!(interval_us, 50_000.0, "20 Hz is 50 000 us");
        assert!(
            m.poll(t0).0.is_none(),
            "nothing new while one is outstanding"
        );
        assert_eq!(
            m.on_ack(&ack(MavResult::MAV_RESULT_ACCEPTED)),
            Some(IntervalEvent::Accepted { name: "ATTITUDE" })
        );
        let (second, _) = m.poll(t0);
        assert_eq!(
            requested_id(&second.expect("next")).0,
            33,
            "GLOBAL_POSITION_INT next"
        );
    }

    #[test]
    fn unanswered_requests_are_retried_then_reported() {
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        let timeout = Duration::from_secs_f64(p.link.command_ack_timeout_s);
        let mut t = t0;
        let mut sends = 0;
        let mut events = Vec::new();
        for _ in 0..20 {
            let (msg, ev) = m.poll(t);
            let gave_up = ev.contains(&IntervalEvent::NoAck { name: "ATTITUDE" });
            events.extend(ev);
            if gave_up {
                // (From here the rate check may ask again: not this test.)
                break;
            }
            if let Some(msg) = msg {
                if requested_id(&msg).0 != 30 {
                    break;
                }
                sends += 1;
            }
            t += timeout;
        }
        assert_eq!(sends, 1 + p.link.command_retries, "first try plus retries");
        assert!(events.contains(&IntervalEvent::NoAck { name: "ATTITUDE" }));
    }

    #[test]
    fn a_refusal_is_reported_and_not_retried() {
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        m.poll(t0);
        let ev = m.on_ack(&ack(MavResult::MAV_RESULT_DENIED));
        assert_eq!(
            ev,
            Some(IntervalEvent::Refused {
                name: "ATTITUDE",
                result: MavResult::MAV_RESULT_DENIED
            })
        );
        let (next, _) = m.poll(t0);
        assert_ne!(requested_id(&next.unwrap()).0, 30);
        assert_eq!(
            m.health()[0].state,
            RequestState::Refused(MavResult::MAV_RESULT_DENIED as u8)
        );
    }

    #[test]
    fn a_stream_that_does_not_arrive_is_requested_again_then_called_absent() {
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        // Accept everything.
        let mut t = t0;
        while let (Some(_), _) = m.poll(t) {
            m.on_ack(&ack(MavResult::MAV_RESULT_ACCEPTED));
        }
        let period = Duration::from_secs_f64(p.telemetry.rate_check_period_s);
        let mut events = Vec::new();
        for _ in 0..6 {
            // ATTITUDE arrives at its rate; nothing else does.
            for _ in 0..(p.telemetry.attitude_rate_hz * p.telemetry.rate_check_period_s) as u32 {
                m.on_message(30);
            }
            t += period;
            let (mut msg, ev) = m.poll(t);
            events.extend(ev);
            while msg.is_some() {
                m.on_ack(&ack(MavResult::MAV_RESULT_ACCEPTED));
                msg = m.poll(t).0;
            }
        }
        let rerequested = |n: &str| {
            events
                .iter()
                .filter(|e| matches!(e, IntervalEvent::Rerequested { name, .. } if *name == n))
                .count()
        };
        assert_eq!(rerequested("ATTITUDE"), 0, "arriving at rate: left alone");
        assert_eq!(rerequested("GLOBAL_POSITION_INT"), MAX_REREQUESTS as usize);
        assert!(events.contains(&IntervalEvent::Absent {
            name: "GLOBAL_POSITION_INT",
            optional: false
        }));
        assert_eq!(
            rerequested("RPM"),
            1,
            "optional streams are asked once more, then absent"
        );
        assert!(events.contains(&IntervalEvent::Absent {
            name: "RPM",
            optional: true
        }));
    }

    /// Answers every request the manager sends at `t` with ACCEPTED.
    fn accept_all(m: &mut IntervalManager, t: Instant) {
        while let (Some(_), _) = m.poll(t) {
            m.on_ack(&ack(MavResult::MAV_RESULT_ACCEPTED));
        }
    }

    #[test]
    fn a_rate_someone_else_lowered_is_noticed_within_two_seconds() {
        // Given every stream accepted and arriving at its rate,
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        accept_all(&mut m, t0);
        let rate = p.telemetry.attitude_rate_hz;
        assert!(rate >= 10.0, "the case is a fast stream");
        // when ATTITUDE falls to 4 Hz at 10 s (MAVProxy's REQUEST_DATA_STREAM
        // reset on ArduPilot),
        let step = Duration::from_millis(10);
        let mut t = t0;
        let mut next_arrival = t0;
        let mut rerequested_at = None;
        while t < t0 + Duration::from_secs(14) && rerequested_at.is_none() {
            t += step;
            let hz = if t < t0 + Duration::from_secs(10) {
                rate
            } else {
                4.0
            };
            if t >= next_arrival {
                m.on_message(30);
                next_arrival += Duration::from_secs_f64(1.0 / hz);
            }
            let (_, ev) = m.poll(t);
            if ev.iter().any(|e| {
                matches!(
                    e,
                    IntervalEvent::Rerequested {
                        name: "ATTITUDE",
                        ..
                    }
                )
            }) {
                rerequested_at = Some(t - t0);
            }
        }
        // then it is asked for again within 2 s, not at the next 5 s check.
        let at = rerequested_at.expect("ATTITUDE re-requested").as_secs_f64();
        assert!((10.0..12.0).contains(&at), "re-requested at {at} s");
        assert!(p.telemetry.rate_check_period_s >= 5.0);
    }

    #[test]
    fn a_request_always_temporarily_rejected_is_given_up_after_the_retries() {
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        let mut sends = 0;
        let mut gave_up = false;
        for _ in 0..50 {
            match m.poll(t0).0 {
                Some(msg) if requested_id(&msg).0 == 30 => sends += 1,
                _ => break,
            }
            let ev = m.on_ack(&ack(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
            if ev == Some(IntervalEvent::NoAck { name: "ATTITUDE" }) {
                gave_up = true;
                break;
            }
        }
        assert!(gave_up, "given up after {sends} sends");
        assert_eq!(sends, 1 + p.link.command_retries);
    }

    #[test]
    fn when_everything_stops_at_once_it_is_the_link_not_a_rate() {
        // Given every stream accepted and arriving,
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        accept_all(&mut m, t0);
        let step = Duration::from_millis(50);
        let mut t = t0;
        let mut events = Vec::new();
        for i in 0..200 {
            t += step;
            // when the autopilot goes silent after 5 s (the bridge stopped),
            if i < 100 {
                for spec in streams_for(Flavour::ArduPilot, &p.telemetry) {
                    m.on_message(spec.msg_id);
                }
            }
            events.extend(m.poll(t).1);
        }
        // then nothing is asked again: the link's timeout is what tells.
        assert!(
            !events
                .iter()
                .any(|e| matches!(e, IntervalEvent::Rerequested { .. })),
            "{events:?}"
        );
    }

    #[test]
    fn streams_that_never_start_are_still_reported_absent() {
        // Given an autopilot that accepts every request and sends nothing,
        let p = params();
        let t0 = Instant::now();
        let mut m = IntervalManager::new(ardupilot(), &p.link, &p.telemetry, t0);
        let mut events = Vec::new();
        let mut t = t0;
        for _ in 0..600 {
            let (mut msg, ev) = m.poll(t);
            events.extend(ev);
            while msg.is_some() {
                m.on_ack(&ack(MavResult::MAV_RESULT_ACCEPTED));
                msg = m.poll(t).0;
            }
            t += Duration::from_millis(100);
        }
        // then the required ones are called absent (the link-quiet rule is
        // for streams that stop, not for streams that never came).
        assert!(events.contains(&IntervalEvent::Absent {
            name: "ATTITUDE",
            optional: false
        }));
    }
}
