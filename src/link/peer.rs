//! Which autopilot we talk to: discovery from its HEARTBEAT, filtering of
//! everything else, and heartbeat-loss detection. Pure: time is passed in.

use std::net::SocketAddr;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavType, HEARTBEAT_DATA};
use serde::Serialize;
use tokio::time::Instant;

use super::frame::{Frame, MavMessage};
use super::ids::{ComponentAddr, SystemId};

/// The autopilot software family, which decides mode numbers and the meaning
/// of SET_ATTITUDE_TARGET's type_mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Flavour {
    #[serde(rename = "ardupilot")]
    ArduPilot,
    Px4,
    /// Another autopilot, by its MAV_AUTOPILOT number.
    Other(u8),
}

impl Flavour {
    pub fn from_heartbeat(autopilot: MavAutopilot) -> Self {
        match autopilot {
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Flavour::ArduPilot,
            MavAutopilot::MAV_AUTOPILOT_PX4 => Flavour::Px4,
            other => Flavour::Other(other as u8),
        }
    }
}

/// The autopilot we locked onto.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Autopilot {
    pub addr: ComponentAddr,
    pub flavour: Flavour,
    /// MAV_TYPE of the vehicle (1 = fixed wing).
    pub vehicle_type: u8,
}

/// What changed in our view of the autopilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PeerEvent {
    Discovered(Autopilot),
    HeartbeatLost {
        silent_for: Duration,
    },
    HeartbeatRegained {
        silent_for: Duration,
    },
    /// The autopilot's heartbeat came back from another network address
    /// after it had gone silent (it rebooted, or a router restarted).
    AddressChanged {
        from: SocketAddr,
        to: SocketAddr,
    },
}

/// Counters of frames the tracker turned away.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PeerStats {
    /// Frames from systems or components other than the autopilot.
    pub foreign_frames: u64,
    /// Frames before any autopilot was discovered.
    pub undiscovered_frames: u64,
    /// Frames carrying the autopilot's system and component ids from a
    /// network address other than the one it speaks from.
    pub spoofed_frames: u64,
    /// Times the autopilot was followed to a new address after a loss.
    pub address_changes: u64,
    pub heartbeats: u64,
    pub losses: u64,
}

/// Whether a frame is from the autopilot and may feed the vehicle state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    FromAutopilot,
    Ignored,
}

#[derive(Debug)]
pub struct PeerTracker {
    /// Only this system may be discovered; `None` = the first autopilot heard.
    wanted_system: Option<SystemId>,
    heartbeat_timeout: Duration,
    autopilot: Option<Autopilot>,
    /// Where the autopilot's frames come from (UDP); frames with its ids
    /// from anywhere else are refused.
    autopilot_from: Option<SocketAddr>,
    last_heartbeat: Option<Instant>,
    lost: bool,
    stats: PeerStats,
}

/// MAV_TYPEs that carry an autopilot field but are not vehicles.
fn is_vehicle(t: MavType) -> bool {
    !matches!(
        t,
        MavType::MAV_TYPE_GCS
            | MavType::MAV_TYPE_ONBOARD_CONTROLLER
            | MavType::MAV_TYPE_GIMBAL
            | MavType::MAV_TYPE_CAMERA
            | MavType::MAV_TYPE_ADSB
            | MavType::MAV_TYPE_ANTENNA_TRACKER
            | MavType::MAV_TYPE_SERVO
            | MavType::MAV_TYPE_ODID
            | MavType::MAV_TYPE_FLARM
            | MavType::MAV_TYPE_BATTERY
            | MavType::MAV_TYPE_LOG
            | MavType::MAV_TYPE_OSD
            | MavType::MAV_TYPE_IMU
            | MavType::MAV_TYPE_GPS
            | MavType::MAV_TYPE_WINCH
            | MavType::MAV_TYPE_GENERIC
    )
}

impl PeerTracker {
    /// `wanted_system` 0 means "whichever autopilot speaks first".
    pub fn new(wanted_system: u8, heartbeat_timeout: Duration) -> Self {
        Self {
            wanted_system: (wanted_system != 0).then_some(SystemId(wanted_system)),
            heartbeat_timeout,
            autopilot: None,
            autopilot_from: None,
            last_heartbeat: None,
            lost: false,
            stats: PeerStats::default(),
        }
    }

    pub fn autopilot(&self) -> Option<Autopilot> {
        self.autopilot
    }

    pub fn stats(&self) -> PeerStats {
        self.stats
    }

    /// The network address the autopilot speaks from (UDP links).
    pub fn autopilot_from(&self) -> Option<SocketAddr> {
        self.autopilot_from
    }

    /// The heartbeat is current (discovered and not lost).
    pub fn is_alive(&self) -> bool {
        self.autopilot.is_some() && !self.lost
    }

    /// Time since the last autopilot heartbeat.
    pub fn silence(&self, now: Instant) -> Option<Duration> {
        self.last_heartbeat
            .map(|t| now.saturating_duration_since(t))
    }

    /// Classifies one frame, discovering the autopilot from its first
    /// HEARTBEAT and noticing a heartbeat that returns after a loss.
    pub fn accept(&mut self, frame: &Frame, now: Instant) -> (Verdict, Option<PeerEvent>) {
        let Some(ap) = self.autopilot else {
            if let MavMessage::HEARTBEAT(hb) = &frame.message {
                if let Some(ap) = self.discover(frame, hb) {
                    self.autopilot = Some(ap);
                    self.autopilot_from = frame.from;
                    self.last_heartbeat = Some(now);
                    self.stats.heartbeats += 1;
                    return (Verdict::FromAutopilot, Some(PeerEvent::Discovered(ap)));
                }
            }
            self.stats.undiscovered_frames += 1;
            return (Verdict::Ignored, None);
        };
        if frame.source != ap.addr {
            self.stats.foreign_frames += 1;
            return (Verdict::Ignored, None);
        }
        let mut event = None;
        if let (Some(bound), Some(from)) = (self.autopilot_from, frame.from) {
            if from != bound {
                // Anyone on the network can write the autopilot's ids into a
                // frame; only its own address is believed. The one exception
                // is a heartbeat after the autopilot went silent: it may have
                // rebooted onto a new port, and a silent autopilot is not
                // being listened to anyway.
                let is_heartbeat = matches!(frame.message, MavMessage::HEARTBEAT(_));
                if !(self.lost && is_heartbeat) {
                    self.stats.spoofed_frames += 1;
                    return (Verdict::Ignored, None);
                }
                self.autopilot_from = Some(from);
                self.stats.address_changes += 1;
                event = Some(PeerEvent::AddressChanged {
                    from: bound,
                    to: from,
                });
            }
        }
        if let MavMessage::HEARTBEAT(_) = frame.message {
            self.stats.heartbeats += 1;
            if self.lost {
                self.lost = false;
                event = event.or(Some(PeerEvent::HeartbeatRegained {
                    silent_for: self.silence(now).unwrap_or_default(),
                }));
            }
            self.last_heartbeat = Some(now);
        }
        (Verdict::FromAutopilot, event)
    }

    /// Checks for heartbeat loss; call it periodically.
    pub fn poll(&mut self, now: Instant) -> Option<PeerEvent> {
        let silent_for = self.silence(now)?;
        if !self.lost && silent_for > self.heartbeat_timeout {
            self.lost = true;
            self.stats.losses += 1;
            return Some(PeerEvent::HeartbeatLost { silent_for });
        }
        None
    }

    fn discover(&self, frame: &Frame, hb: &HEARTBEAT_DATA) -> Option<Autopilot> {
        if hb.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID || !is_vehicle(hb.mavtype) {
            return None;
        }
        if self.wanted_system.is_some_and(|s| s != frame.source.system) {
            return None;
        }
        Some(Autopilot {
            addr: frame.source,
            flavour: Flavour::from_heartbeat(hb.autopilot),
            vehicle_type: hb.mavtype as u8,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::ids::ComponentId;
    use mavlink::dialects::ardupilotmega::{MavModeFlag, MavState};
    use mavlink::MavlinkVersion;

    fn heartbeat(system: u8, component: u8, autopilot: MavAutopilot, mavtype: MavType) -> Frame {
        Frame {
            version: MavlinkVersion::V2,
            sequence: 0,
            source: ComponentAddr {
                system: SystemId(system),
                component: ComponentId(component),
            },
            signed: false,
            raw: Vec::new(),
            from: None,
            message: MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype,
                autopilot,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
        }
    }

    #[test]
    fn ground_stations_and_companions_are_not_autopilots() {
        let t0 = Instant::now();
        let mut p = PeerTracker::new(0, Duration::from_secs(3));
        let gcs = heartbeat(
            255,
            190,
            MavAutopilot::MAV_AUTOPILOT_INVALID,
            MavType::MAV_TYPE_GCS,
        );
        assert_eq!(p.accept(&gcs, t0).0, Verdict::Ignored);
        let cam = heartbeat(
            1,
            100,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            MavType::MAV_TYPE_CAMERA,
        );
        assert_eq!(p.accept(&cam, t0).0, Verdict::Ignored);
        let plane = heartbeat(
            1,
            1,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            MavType::MAV_TYPE_FIXED_WING,
        );
        let (v, ev) = p.accept(&plane, t0);
        assert_eq!(v, Verdict::FromAutopilot);
        assert!(matches!(
            ev,
            Some(PeerEvent::Discovered(Autopilot {
                flavour: Flavour::ArduPilot,
                ..
            }))
        ));
        // Another vehicle on the same network is ignored from now on.
        let other = heartbeat(
            2,
            1,
            MavAutopilot::MAV_AUTOPILOT_PX4,
            MavType::MAV_TYPE_FIXED_WING,
        );
        assert_eq!(p.accept(&other, t0).0, Verdict::Ignored);
        assert_eq!(p.stats().foreign_frames, 1);
    }

    #[test]
    fn a_configured_system_id_is_the_only_one_discovered() {
        let t0 = Instant::now();
        let mut p = PeerTracker::new(7, Duration::from_secs(3));
        let first = heartbeat(
            1,
            1,
            MavAutopilot::MAV_AUTOPILOT_PX4,
            MavType::MAV_TYPE_FIXED_WING,
        );
        assert_eq!(p.accept(&first, t0).0, Verdict::Ignored);
        let wanted = heartbeat(
            7,
            1,
            MavAutopilot::MAV_AUTOPILOT_PX4,
            MavType::MAV_TYPE_FIXED_WING,
        );
        let (_, ev) = p.accept(&wanted, t0);
        assert!(matches!(
            ev,
            Some(PeerEvent::Discovered(Autopilot {
                flavour: Flavour::Px4,
                ..
            }))
        ));
    }

    #[test]
    fn loss_and_regain_at_the_timeout() {
        let t0 = Instant::now();
        let timeout = Duration::from_secs(3);
        let mut p = PeerTracker::new(0, timeout);
        let hb = heartbeat(
            1,
            1,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            MavType::MAV_TYPE_FIXED_WING,
        );
        p.accept(&hb, t0);
        assert_eq!(
            p.poll(t0 + timeout),
            None,
            "exactly at the timeout is not yet lost"
        );
        let lost = p.poll(t0 + timeout + Duration::from_millis(1));
        assert!(matches!(lost, Some(PeerEvent::HeartbeatLost { .. })));
        assert_eq!(p.poll(t0 + timeout * 2), None, "loss is reported once");
        let (_, ev) = p.accept(&hb, t0 + timeout * 3);
        assert!(matches!(ev, Some(PeerEvent::HeartbeatRegained { .. })));
        assert!(p.is_alive());
    }

    #[test]
    fn the_autopilots_ids_from_another_address_are_refused_until_it_falls_silent() {
        let t0 = Instant::now();
        let timeout = Duration::from_secs(3);
        let mut p = PeerTracker::new(0, timeout);
        let at = |port: u16| Some(SocketAddr::from(([127, 0, 0, 1], port)));
        let mut hb = heartbeat(
            1,
            1,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            MavType::MAV_TYPE_FIXED_WING,
        );
        hb.from = at(14550);
        p.accept(&hb, t0);
        assert_eq!(p.autopilot_from(), at(14550));

        // Given a frame with the autopilot's ids from another port,
        let mut forged = hb.clone();
        forged.from = at(40000);
        // then it is refused and counted, heartbeat or not.
        assert_eq!(p.accept(&forged, t0).0, Verdict::Ignored);
        assert_eq!(p.stats().spoofed_frames, 1);
        assert_eq!(p.accept(&hb, t0).0, Verdict::FromAutopilot);

        // When the autopilot falls silent and comes back from a new port
        // (a reboot), its heartbeat is followed there.
        assert!(p.poll(t0 + timeout * 2).is_some());
        let (v, ev) = p.accept(&forged, t0 + timeout * 2);
        assert_eq!(v, Verdict::FromAutopilot);
        assert!(matches!(ev, Some(PeerEvent::AddressChanged { .. })));
        assert_eq!(p.autopilot_from(), at(40000));
        // And the old address is now the stranger.
        assert_eq!(p.accept(&hb, t0 + timeout * 2).0, Verdict::Ignored);
        assert_eq!(p.stats().address_changes, 1);
    }
}
