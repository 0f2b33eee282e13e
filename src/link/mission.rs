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
//! - an item out of sequence is dropped: an earlier one (the late answer to
//!   a request sent again) silently, a later one by asking for the expected
//!   item again (counted as a try, so a peer that keeps skipping ends the
//!   download);
//! - a MISSION_ACK with an error, in answer to any request, ends the
//!   download with that error;
//! - a download given up while the autopilot may still be in it is
//!   cancelled with MISSION_ACK MAV_MISSION_OPERATION_CANCELLED (PX4 keeps
//!   a per-link transfer state until its own timeout).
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

/// What a download waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Awaiting {
    Count,
    /// Item `seq` of `count`.
    Item {
        seq: u16,
        count: u16,
    },
}

impl std::fmt::Display for Awaiting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Awaiting::Count => write!(f, "MISSION_COUNT"),
            Awaiting::Item { seq, count } => write!(f, "MISSION_ITEM_INT {seq} of {count}"),
        }
    }
}

/// Why a download ended without a list.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DownloadError {
    #[error("the autopilot answered with MISSION_ACK {result:?} while we waited for {awaiting}")]
    Refused {
        result: MavMissionResult,
        awaiting: Awaiting,
    },
    #[error("no answer to {awaiting} after {tries} tries")]
    NoAnswer { awaiting: Awaiting, tries: u32 },
    #[error("the autopilot reports {count} items, more than the {max} accepted")]
    TooMany { count: u16, max: u16 },
}

/// What a message or a tick did to the download.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every item, in sequence order; the ACK that completes the protocol
    /// is in the messages to send.
    Done(Vec<MISSION_ITEM_INT_DATA>),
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
    /// Requests sent again (after a timeout or a skipped item), over every
    /// download of this value's life.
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

    /// Starts a download; returns MISSION_REQUEST_LIST.
    pub fn start(&mut self, now: Instant) -> MavMessage {
        self.state = State::AwaitCount;
        self.tries = 1;
        self.sent_at = Some(now);
        self.request()
    }

    /// Stops a download; returns the MISSION_ACK that cancels it when one
    /// was in progress (the autopilot may be holding its side open).
    pub fn abandon(&mut self) -> Option<MavMessage> {
        let cancel = self
            .in_progress()
            .then(|| self.ack(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED));
        self.reset();
        cancel
    }

    fn reset(&mut self) {
        self.state = State::Idle;
        self.sent_at = None;
    }

    /// The request the current state waits on an answer to.
    fn request(&self) -> MavMessage {
        let (ts, tc) = (self.autopilot.system.0, self.autopilot.component.0);
        match self.awaiting() {
            Awaiting::Item { seq, .. } => {
                MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    seq,
                    target_system: ts,
                    target_component: tc,
                    mission_type: self.mission_type,
                })
            }
            Awaiting::Count => MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: ts,
                target_component: tc,
                mission_type: self.mission_type,
            }),
        }
    }

    fn awaiting(&self) -> Awaiting {
        match &self.state {
            State::AwaitItem { items, count } => Awaiting::Item {
                // At most MAX_ITEMS items, far below u16::MAX.
                seq: items.len() as u16,
                count: *count,
            },
            _ => Awaiting::Count,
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

    /// The outstanding request once more, as a try; `Some` (and the
    /// download over) when the tries are spent.
    fn try_again(&mut self, now: Instant, out: &mut Vec<MavMessage>) -> Option<Outcome> {
        if self.tries > self.retries {
            let e = DownloadError::NoAnswer {
                awaiting: self.awaiting(),
                tries: self.tries,
            };
            out.extend(self.abandon());
            return Some(Outcome::Failed(e));
        }
        self.tries += 1;
        self.resent += 1;
        self.sent_at = Some(now);
        out.push(self.request());
        None
    }

    /// After progress: the next request, or the list and our ACK.
    fn advance(&mut self, now: Instant, out: &mut Vec<MavMessage>) -> Option<Outcome> {
        if let State::AwaitItem { count, items } = &mut self.state {
            if items.len() == usize::from(*count) {
                let done = Outcome::Done(std::mem::take(items));
                out.push(self.ack(MavMissionResult::MAV_MISSION_ACCEPTED));
                self.reset();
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
        let done = match msg {
            MavMessage::MISSION_COUNT(c)
                if c.mission_type == self.mission_type
                    && self.for_us(c.target_system, c.target_component) =>
            {
                if self.state != State::AwaitCount {
                    // A late duplicate of the count: the download goes on.
                    return (out, None);
                }
                if c.count > MAX_ITEMS {
                    self.reset();
                    out.push(self.ack(MavMissionResult::MAV_MISSION_NO_SPACE));
                    let e = DownloadError::TooMany {
                        count: c.count,
                        max: MAX_ITEMS,
                    };
                    return (out, Some(Outcome::Failed(e)));
                }
                self.state = State::AwaitItem {
                    count: c.count,
                    items: Vec::with_capacity(usize::from(c.count)),
                };
                self.advance(now, &mut out)
            }
            MavMessage::MISSION_ITEM_INT(item)
                if item.mission_type == self.mission_type
                    && self.for_us(item.target_system, item.target_component) =>
            {
                let State::AwaitItem { items, .. } = &mut self.state else {
                    return (out, None);
                };
                let expected = items.len();
                match usize::from(item.seq).cmp(&expected) {
                    std::cmp::Ordering::Equal => {
                        items.push(item.clone());
                        self.advance(now, &mut out)
                    }
                    // The late answer to a request sent again: its twin
                    // already came. Asking again would double every request
                    // from here on.
                    std::cmp::Ordering::Less => None,
                    // Skipped ahead: the expected item is asked for again at
                    // once, as a try (so a peer that keeps skipping ends it).
                    std::cmp::Ordering::Greater => self.try_again(now, &mut out),
                }
            }
            MavMessage::MISSION_ACK(a)
                if a.mission_type == self.mission_type
                    && self.for_us(a.target_system, a.target_component)
                    && a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                // An error ends the operation on both sides: nothing to cancel.
                let e = DownloadError::Refused {
                    result: a.mavtype,
                    awaiting: self.awaiting(),
                };
                self.reset();
                Some(Outcome::Failed(e))
            }
            _ => None,
        };
        (out, done)
    }

    /// Advances the clock: re-sends an unanswered request, or gives up.
    pub fn poll(&mut self, now: Instant) -> (Vec<MavMessage>, Option<Outcome>) {
        let mut out = Vec::new();
        let due = self
            .sent_at
            .is_some_and(|t| now.saturating_duration_since(t) >= self.timeout);
        if !self.in_progress() || !due {
            return (out, None);
        }
        let done = self.try_again(now, &mut out);
        (out, done)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::ids::test_addrs::{AP, ME};
    use crate::link::ids::{ComponentId, SystemId};
    use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MISSION_COUNT_DATA};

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
        let Some(Outcome::Done(items)) = done else {
            panic!("done after the last item: {done:?}")
        };
        assert_eq!((items.len(), items[1].seq), (2, 1));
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
        assert!(matches!(done, Some(Outcome::Done(items)) if items.is_empty()));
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
        let (out, done) = d.on_message(&item(1), AP, t0 + Duration::from_millis(1700));
        assert!(matches!(done, Some(Outcome::Done(items)) if items.len() == 2));
        assert!(matches!(&out[..], [MavMessage::MISSION_ACK(_)]));
    }

    #[test]
    fn given_a_duplicate_of_an_item_already_received_then_it_is_dropped_silently() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        d.on_message(&count(3), AP, t0);
        d.on_message(&item(0), AP, t0);
        // The late answer to a request for item 0 sent again.
        let (out, done) = d.on_message(&item(0), AP, t0);
        assert!(out.is_empty() && done.is_none(), "{out:?}");
        assert!(d.in_progress());
    }

    #[test]
    fn given_a_peer_that_keeps_skipping_items_then_the_download_ends() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        d.on_message(&count(3), AP, t0);
        let mut outcome = None;
        for _ in 0..10 {
            if let (_, Some(o)) = d.on_message(&item(2), AP, t0) {
                outcome = Some(o);
                break;
            }
        }
        assert!(
            matches!(
                outcome,
                Some(Outcome::Failed(DownloadError::NoAnswer { .. }))
            ),
            "{outcome:?}"
        );
    }

    #[test]
    fn a_download_given_up_midway_is_cancelled_and_an_idle_one_is_not() {
        let t0 = Instant::now();
        let mut d = download();
        assert!(d.abandon().is_none());
        d.start(t0);
        let cancel = d.abandon();
        assert!(
            matches!(&cancel, Some(MavMessage::MISSION_ACK(a))
                if a.mavtype == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED),
            "{cancel:?}"
        );
        assert!(!d.in_progress());
    }

    #[test]
    fn given_no_answer_when_every_retry_is_spent_then_it_fails_and_cancels() {
        let t0 = Instant::now();
        let mut d = download();
        d.start(t0);
        let mut t = t0;
        let mut sent = Vec::new();
        let mut outcome = None;
        for _ in 0..10 {
            t += Duration::from_millis(1600);
            let (out, done) = d.poll(t);
            sent.extend(out);
            if done.is_some() {
                outcome = done;
                break;
            }
        }
        let resent = sent
            .iter()
            .filter(|m| matches!(m, MavMessage::MISSION_REQUEST_LIST(_)))
            .count();
        assert_eq!(resent, 2, "two retries");
        assert!(
            matches!(sent.last(), Some(MavMessage::MISSION_ACK(a))
                if a.mavtype == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED),
            "given up: cancelled"
        );
        assert!(matches!(
            outcome,
            Some(Outcome::Failed(DownloadError::NoAnswer { tries: 3, .. }))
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
                awaiting: Awaiting::Item { seq: 0, count: 2 }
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
