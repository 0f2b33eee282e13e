//! Downloading a list from the autopilot with the MAVLink mission protocol
//! (<https://mavlink.io/en/services/mission.html>, "Download a Mission"):
//! MISSION_REQUEST_LIST → MISSION_COUNT, then MISSION_REQUEST_INT(i) →
//! MISSION_ITEM_INT(i) for every item in order, then our MISSION_ACK.
//!
//! Used for the rally list (mission_type RALLY): ArduPilot's own legacy
//! RALLY_POINT messages are compiled out by default
//! (../shared/autopilots/arduplane-sitl.md), so this is the way. Only ever
//! a download: nothing is uploaded or changed on the autopilot.
//!
//! The protocol's exceptions, handled as the specification says:
//! - an unanswered request is sent again after `timeout`, at most `retries`
//!   times, then the download fails (a timeout is not an error);
//! - an item out of sequence is dropped and the expected one re-requested;
//! - a MISSION_ACK with an error, in answer to any request, ends the
//!   download with that error.
//!
//! Pure: messages and the time come in, messages and outcomes go out.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavMissionResult, MavMissionType, MISSION_ACK_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};
use tokio::time::Instant;

use super::frame::MavMessage;
use super::ids::ComponentAddr;

/// Longest list accepted: more items than any autopilot stores (ArduPilot
/// keeps at most 255 rally points), so a corrupt count cannot start a
/// download of 65535 requests.
pub const MAX_ITEMS: u16 = 1000;

/// Why a download ended without a list.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DownloadError {
    #[error(
        "the autopilot answered with MISSION_ACK {result:?} while we waited for {waiting_for}"
    )]
    Refused {
        result: MavMissionResult,
        waiting_for: String,
    },
    #[error("no answer to {waiting_for} after {tries} tries")]
    NoAnswer { waiting_for: String, tries: u32 },
    #[error("the autopilot reports {count} items, more than the {max} accepted")]
    TooMany { count: u16, max: u16 },
}

/// What a message or a tick did to the download.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every item, in sequence order; the ACK that completes the protocol
    /// is in the messages to send.
    Done {
        items: Vec<MISSION_ITEM_INT_DATA>,
        /// The plan's id on the autopilot (MISSION_COUNT.opaque_id; 0 when
        /// the autopilot does not keep one).
        opaque_id: u32,
    },
    Failed(DownloadError),
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Idle,
    /// MISSION_REQUEST_LIST sent; waiting for MISSION_COUNT.
    AwaitCount,
    /// MISSION_REQUEST_INT(`items.len()`) sent; waiting for that item.
    AwaitItem {
        count: u16,
        opaque_id: u32,
        items: Vec<MISSION_ITEM_INT_DATA>,
    },
}

/// One download at a time of one mission type from one autopilot.
#[derive(Debug, Clone)]
pub struct Download {
    me: ComponentAddr,
    autopilot: ComponentAddr,
    mission_type: MavMissionType,
    timeout: Duration,
    retries: u32,
    state: State,
    /// When the outstanding request was last sent, and how often it has been.
    sent_at: Option<Instant>,
    tries: u32,
    /// Requests sent again after a timeout, over the download's life.
    pub resent: u64,
}

impl Download {
    pub fn new(
        me: ComponentAddr,
        autopilot: ComponentAddr,
        mission_type: MavMissionType,
        timeout: Duration,
        retries: u32,
    ) -> Self {
        Self {
            me,
            autopilot,
            mission_type,
            timeout,
            retries,
            state: State::Idle,
            sent_at: None,
            tries: 0,
            resent: 0,
        }
    }

    pub fn in_progress(&self) -> bool {
        self.state != State::Idle
    }

    /// Starts (or restarts) a download; returns MISSION_REQUEST_LIST.
    pub fn start(&mut self, now: Instant) -> MavMessage {
        self.state = State::AwaitCount;
        self.tries = 1;
        self.sent_at = Some(now);
        self.request()
    }

    /// Stops a download in progress without a word to the autopilot (it
    /// keeps no state for a download).
    pub fn abandon(&mut self) {
        self.state = State::Idle;
        self.sent_at = None;
    }

    /// The request the current state waits on an answer to.
    fn request(&self) -> MavMessage {
        let (ts, tc) = (self.autopilot.system.0, self.autopilot.component.0);
        match &self.state {
            State::AwaitItem { items, .. } => {
                MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    // The count is capped at MAX_ITEMS, far below u16::MAX.
                    seq: items.len() as u16,
                    target_system: ts,
                    target_component: tc,
                    mission_type: self.mission_type,
                })
            }
            _ => MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: ts,
                target_component: tc,
                mission_type: self.mission_type,
            }),
        }
    }

    fn waiting_for(&self) -> String {
        match &self.state {
            State::AwaitItem { items, count, .. } => {
                format!("MISSION_ITEM_INT {} of {count}", items.len())
            }
            _ => "MISSION_COUNT".into(),
        }
    }

    fn ack(&self, result: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: self.autopilot.system.0,
            target_component: self.autopilot.component.0,
            mavtype: result,
            mission_type: self.mission_type,
            opaque_id: 0,
        })
    }

    /// Whether a message of the protocol is addressed to us: the autopilot
    /// answers the requester (a ground station downloading at the same
    /// time on a shared link gets its own answers, not ours).
    fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        target_system == self.me.system.0
            && (target_component == self.me.component.0 || target_component == 0)
    }

    /// Sends the next request (or ends the download) after progress.
    fn advance(&mut self, now: Instant, out: &mut Vec<MavMessage>) -> Option<Outcome> {
        if let State::AwaitItem {
            count,
            opaque_id,
            items,
        } = &mut self.state
        {
            if items.len() == usize::from(*count) {
                let done = Outcome::Done {
                    items: std::mem::take(items),
                    opaque_id: *opaque_id,
                };
                out.push(self.ack(MavMissionResult::MAV_MISSION_ACCEPTED));
                self.abandon();
                return Some(done);
            }
        }
        self.tries = 1;
        self.sent_at = Some(now);
        out.push(self.request());
        None
    }

    /// A message from the autopilot (`from`); returns what to send and, when
    /// the download ended, how.
    pub fn on_message(
        &mut self,
        msg: &MavMessage,
        from: ComponentAddr,
        now: Instant,
    ) -> (Vec<MavMessage>, Option<Outcome>) {
        let mut out = Vec::new();
        if self.state == State::Idle || from != self.autopilot {
            return (out, None);
        }
        match msg {
            MavMessage::MISSION_COUNT(c)
                if c.mission_type == self.mission_type
                    && self.for_us(c.target_system, c.target_component) =>
            {
                if self.state != State::AwaitCount {
                    // A late duplicate of the count: the download goes on.
                    return (out, None);
                }
                if c.count > MAX_ITEMS {
                    self.abandon();
                    out.push(self.ack(MavMissionResult::MAV_MISSION_NO_SPACE));
                    let e = DownloadError::TooMany {
                        count: c.count,
                        max: MAX_ITEMS,
                    };
                    return (out, Some(Outcome::Failed(e)));
                }
                self.state = State::AwaitItem {
                    count: c.count,
                    opaque_id: c.opaque_id,
                    items: Vec::with_capacity(usize::from(c.count)),
                };
                let done = self.advance(now, &mut out);
                (out, done)
            }
            MavMessage::MISSION_ITEM_INT(item)
                if item.mission_type == self.mission_type
                    && self.for_us(item.target_system, item.target_component) =>
            {
                let State::AwaitItem { items, .. } = &mut self.state else {
                    return (out, None);
                };
                if usize::from(item.seq) != items.len() {
                    // Out of sequence (a late answer to a re-sent request):
                    // dropped; the expected item is asked for again at once.
                    out.push(self.request());
                    self.sent_at = Some(now);
                    return (out, None);
                }
                items.push(item.clone());
                let done = self.advance(now, &mut out);
                (out, done)
            }
            MavMessage::MISSION_ACK(a)
                if a.mission_type == self.mission_type
                    && self.for_us(a.target_system, a.target_component)
                    && a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                let e = DownloadError::Refused {
                    result: a.mavtype,
                    waiting_for: self.waiting_for(),
                };
                self.abandon();
                (out, Some(Outcome::Failed(e)))
            }
            _ => (out, None),
        }
    }

    /// Advances the clock: re-sends an unanswered request, or gives up.
    pub fn poll(&mut self, now: Instant) -> (Vec<MavMessage>, Option<Outcome>) {
        let mut out = Vec::new();
        let Some(sent_at) = self.sent_at else {
            return (out, None);
        };
        if self.state == State::Idle || now.saturating_duration_since(sent_at) < self.timeout {
            return (out, None);
        }
        if self.tries > self.retries {
            let e = DownloadError::NoAnswer {
                waiting_for: self.waiting_for(),
                tries: self.tries,
            };
            self.abandon();
            return (out, Some(Outcome::Failed(e)));
        }
        self.tries += 1;
        self.resent += 1;
        self.sent_at = Some(now);
        out.push(self.request());
        (out, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::ids::{ComponentId, SystemId};
    use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MISSION_COUNT_DATA};

    const ME: ComponentAddr = ComponentAddr {
        system: SystemId(245),
        component: ComponentId(191),
    };
    const AP: ComponentAddr = ComponentAddr {
        system: SystemId(1),
        component: ComponentId(1),
    };
    const RALLY: MavMissionType = MavMissionType::MAV_MISSION_TYPE_RALLY;

    fn download() -> Download {
        Download::new(ME, AP, RALLY, Duration::from_millis(1500), 2)
    }

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: ME.system.0,
            target_component: ME.component.0,
            mission_type: RALLY,
            opaque_id: 7,
        })
    }

    fn item(seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            x: -353_632_610 + i32::from(seq),
            y: 1_491_652_300,
            z: 0.0,
            command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            target_system: ME.system.0,
            target_component: ME.component.0,
            mission_type: RALLY,
            ..Default::default()
        })
    }

    fn requested_seq(out: &[MavMessage]) -> Option<u16> {
        out.iter().find_map(|m| match m {
            MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
            _ => None,
        })
    }

    #[test]
    fn given_two_items_when_they_arrive_in_order_then_the_list_and_an_ack() {
        let t0 = Instant::now();
        let mut d = download();
        let MavMessage::MISSION_REQUEST_LIST(r) = d.start(t0) else {
            panic!("starts with MISSION_REQUEST_LIST")
        };
        assert_eq!((r.target_system, r.mission_type), (1, RALLY));
        let (out, done) = d.on_message(&count(2), AP, t0);
        assert_eq!((requested_seq(&out), done), (Some(0), None));
        let (out, _) = d.on_message(&item(0), AP, t0);
        assert_eq!(requested_seq(&out), Some(1));
        let (out, done) = d.on_message(&item(1), AP, t0);
        let Some(Outcome::Done { items, opaque_id }) = done else {
            panic!("done after the last item: {done:?}")
        };
        assert_eq!((items.len(), items[1].seq, opaque_id), (2, 1, 7));
        assert!(matches!(&out[..], [MavMessage::MISSION_ACK(a)]
            if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED && a.mission_type == RALLY));
        assert!(!d.in_progress());
    }

    #[test]
    fn given_an_empty_list_then_done_at_once() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        let (out, done) = d.on_message(&count(0), AP, t0);
        assert!(matches!(done, Some(Outcome::Done { items, .. }) if items.is_empty()));
        assert!(matches!(&out[..], [MavMessage::MISSION_ACK(_)]));
    }

    #[test]
    fn given_a_lost_item_when_the_timeout_passes_then_it_is_requested_again() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        d.on_message(&count(2), AP, t0);
        d.on_message(&item(0), AP, t0);
        // Item 1 never comes.
        let (out, _) = d.poll(t0 + Duration::from_millis(1000));
        assert!(out.is_empty(), "not before the timeout");
        let (out, done) = d.poll(t0 + Duration::from_millis(1600));
        assert_eq!((requested_seq(&out), done), (Some(1), None));
        assert_eq!(d.resent, 1);
        let (_, done) = d.on_message(&item(1), AP, t0 + Duration::from_millis(1700));
        assert!(matches!(done, Some(Outcome::Done { items, .. }) if items.len() == 2));
    }

    #[test]
    fn given_no_answer_when_every_retry_is_spent_then_it_fails() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        let mut t = t0;
        let mut sent = 0;
        let outcome = loop {
            t += Duration::from_millis(1600);
            let (out, done) = d.poll(t);
            sent += out.len();
            if let Some(o) = done {
                break o;
            }
        };
        assert_eq!(sent, 2, "two retries");
        assert!(matches!(
            outcome,
            Outcome::Failed(DownloadError::NoAnswer { tries: 3, .. })
        ));
        assert!(!d.in_progress());
    }

    #[test]
    fn given_an_item_out_of_sequence_then_it_is_dropped_and_the_expected_one_asked_for() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        d.on_message(&count(3), AP, t0);
        let (out, done) = d.on_message(&item(1), AP, t0);
        assert_eq!((requested_seq(&out), done), (Some(0), None));
    }

    #[test]
    fn given_an_error_ack_then_the_download_ends_with_it() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        d.on_message(&count(2), AP, t0);
        let nack = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: ME.system.0,
            target_component: 0,
            mavtype: MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            mission_type: RALLY,
            opaque_id: 0,
        });
        let (_, done) = d.on_message(&nack, AP, t0);
        assert_eq!(
            done,
            Some(Outcome::Failed(DownloadError::Refused {
                result: MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                waiting_for: "MISSION_ITEM_INT 0 of 2".into()
            }))
        );
        // Nothing is re-sent after an error.
        assert!(d.poll(t0 + Duration::from_secs(5)).0.is_empty());
    }

    #[test]
    fn answers_to_another_requester_or_from_another_system_are_ignored() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        let MavMessage::MISSION_COUNT(mut c) = count(2) else {
            unreachable!()
        };
        c.target_system = 255; // the ground station's download
        let (out, done) = d.on_message(&MavMessage::MISSION_COUNT(c), AP, t0);
        assert!(out.is_empty() && done.is_none());
        let other = ComponentAddr {
            system: SystemId(2),
            component: ComponentId(1),
        };
        let (out, done) = d.on_message(&count(2), other, t0);
        assert!(out.is_empty() && done.is_none());
        // A mission (not rally) count is not ours either.
        let MavMessage::MISSION_COUNT(mut c) = count(2) else {
            unreachable!()
        };
        c.mission_type = MavMissionType::MAV_MISSION_TYPE_MISSION;
        assert!(d
            .on_message(&MavMessage::MISSION_COUNT(c), AP, t0)
            .1
            .is_none());
        assert!(d.in_progress());
    }

    #[test]
    fn a_corrupt_count_is_refused_not_downloaded() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        let (out, done) = d.on_message(&count(60_000), AP, t0);
        assert!(matches!(
            done,
            Some(Outcome::Failed(DownloadError::TooMany { .. }))
        ));
        assert!(matches!(&out[..], [MavMessage::MISSION_ACK(_)]));
    }
}
