//! Hostile input while the daemon flies a glide: everything below reaches
//! its link during one engine-out landing (ArduPlane face, built-in plant,
//! in process so every window is on the same simulated clock), and the
//! landing must still happen, on the site, with no command built on bad
//! data. The UDP-only cases (forged source address, flood) are in udp.rs.

use std::collections::VecDeque;

use masc::fuzzing::checksummed_frame;
use masc::link::{ComponentAddr, ComponentId, FrameEncoder, MavMessage, SystemId};
use mavlink::dialects::ardupilotmega as m;
use mavlink_bridge::inprocess::{fly_with, from_files, LinkFault, LoopRun};
use mavlink_bridge::{BridgeOptions, FaceKind};

mod common;

use common::root;

/// Windows of bridge time (s) in which each kind of trouble is sent.
const GLITCH: (f64, f64) = (20.0, 20.25);
const NAN_BLIP: (f64, f64) = (30.0, 30.25);
const NAN_LONG: (f64, f64) = (40.0, 42.0);
const REPLAY: (f64, f64) = (50.0, 52.0);
const BACKSTEP: (f64, f64) = (60.0, 61.0);
const STATUSTEXT_FLOOD: (f64, f64) = (70.0, 72.0);

fn within(t: f64, w: (f64, f64)) -> bool {
    (w.0..w.1).contains(&t)
}

struct Hostile {
    rng: u64,
    /// What the autopilot sent 10 s ago, for the replay.
    history: VecDeque<(f64, MavMessage)>,
    stranger: FrameEncoder,
    next_stranger_s: f64,
    next_forged_s: f64,
}

impl Hostile {
    fn new() -> Self {
        Self {
            rng: 0x9E37_79B9_7F4A_7C15,
            history: VecDeque::new(),
            stranger: FrameEncoder::new(ComponentAddr {
                system: SystemId(2),
                component: ComponentId(1),
            }),
            next_stranger_s: 0.0,
            next_forged_s: 0.0,
        }
    }

    fn next(&mut self) -> u64 {
        // xorshift64: deterministic noise.
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        self.rng
    }
}

impl LinkFault for Hostile {
    fn tamper(&mut self, t: f64, msgs: &mut Vec<MavMessage>) {
        for msg in msgs.iter() {
            self.history.push_back((t, msg.clone()));
        }
        while self.history.front().is_some_and(|(t0, _)| t - t0 > 10.0) {
            self.history.pop_front();
        }
        for msg in msgs.iter_mut() {
            match msg {
                // A GPS glitch: 300 m north for a quarter of a second.
                MavMessage::GLOBAL_POSITION_INT(p) if within(t, GLITCH) => p.lat += 27_000,
                // NaN attitude: briefly, then for two seconds.
                MavMessage::ATTITUDE(a) if within(t, NAN_BLIP) || within(t, NAN_LONG) => {
                    a.roll = f32::NAN;
                    a.yaw = f32::INFINITY;
                }
                _ => {}
            }
        }
        if within(t, REPLAY) {
            // Frames from 10 s ago, interleaved with the live ones.
            let old: Vec<MavMessage> = self
                .history
                .iter()
                .take_while(|(t0, _)| t - t0 >= 9.9)
                .filter(|(_, m)| {
                    matches!(
                        m,
                        MavMessage::GLOBAL_POSITION_INT(_)
                            | MavMessage::ATTITUDE(_)
                            | MavMessage::VFR_HUD(_)
                    )
                })
                .map(|(_, m)| m.clone())
                .collect();
            msgs.extend(old);
        }
        if within(t, BACKSTEP) {
            // A clock one second behind (within the reboot threshold).
            let mut extra = Vec::new();
            for msg in msgs.iter() {
                if let MavMessage::ATTITUDE(a) = msg {
                    let mut back = a.clone();
                    back.time_boot_ms = back.time_boot_ms.saturating_sub(1000);
                    back.roll = 1.2; // would be a 69° bank if believed
                    extra.push(MavMessage::ATTITUDE(back));
                }
            }
            msgs.extend(extra);
        }
        if within(t, STATUSTEXT_FLOOD) {
            for _ in 0..20 {
                let mut text = [b'X'; 50]; // no NUL: the full 50 bytes
                text[..10].copy_from_slice(b"\x1b[31mFAKE\n");
                msgs.push(MavMessage::STATUSTEXT(m::STATUSTEXT_DATA {
                    severity: m::MavSeverity::MAV_SEVERITY_EMERGENCY,
                    text: text.into(),
                    id: 0,
                    chunk_seq: 0,
                }));
            }
        }
    }

    fn extra_bytes(&mut self, t: f64) -> Vec<u8> {
        let mut out = Vec::new();
        // Line noise all the way: 48 random bytes per step, start markers
        // included.
        for _ in 0..6 {
            out.extend_from_slice(&self.next().to_le_bytes());
        }
        if t >= 10.0 && t >= self.next_stranger_s {
            self.next_stranger_s = t + 0.1;
            // A second autopilot on the same link: a PX4 plane in MANUAL
            // with its own (wild) position, 10 Hz.
            out.extend(
                self.stranger
                    .encode(&MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
                        custom_mode: 1 << 16,
                        mavtype: m::MavType::MAV_TYPE_FIXED_WING,
                        autopilot: m::MavAutopilot::MAV_AUTOPILOT_PX4,
                        base_mode: m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
                        system_status: m::MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    })),
            );
            out.extend(self.stranger.encode(&MavMessage::GLOBAL_POSITION_INT(
                m::GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: 4_000_000_000,
                    lat: 450_000_000,
                    lon: 70_000_000,
                    alt: 10_000_000,
                    relative_alt: 9_000_000,
                    ..Default::default()
                },
            )));
        }
        if t >= 10.0 && t >= self.next_forged_s {
            self.next_forged_s = t + 1.0;
            // With the autopilot's own ids: a frame with an unknown message
            // id, a STATUSTEXT whose payload claims 255 bytes, and one
            // with a broken checksum.
            out.extend(checksummed_frame(0, 1, 1, 0xABCDE, &[0x55; 40]));
            let mut long = vec![4u8];
            long.extend(std::iter::repeat_n(b'L', 254));
            out.extend(checksummed_frame(1, 1, 1, 253, &long));
            let mut broken = checksummed_frame(2, 1, 1, 0, &[0; 9]);
            let n = broken.len();
            broken[n - 1] ^= 0xFF;
            out.extend(broken);
        }
        out
    }
}

fn sent_targets(r: &LoopRun) -> Vec<(f64, [f32; 4])> {
    r.sent
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::SET_ATTITUDE_TARGET(a) => Some((*t, a.q)),
            _ => None,
        })
        .collect()
}

#[test]
fn a_glide_under_hostile_input_lands_and_nothing_is_built_on_bad_data() {
    let (bridge, session) = from_files(
        &root().join("params/scenarios/arduplane-sitl-loiter-400m.toml"),
        &root().join("params/arduplane-sitl.toml"),
        &BridgeOptions {
            face: FaceKind::ArduPlane,
            ..BridgeOptions::default()
        },
        &[],
    );
    let mut hostile = Hostile::new();
    let r = fly_with(bridge, session, &mut hostile);
    let kinds: Vec<&str> = r.events.iter().map(|e| e.event).collect();
    let snapshot = r.session.snapshot(&Default::default());
    println!("{:#}", snapshot["telemetry"]);
    println!("{:#}", snapshot["peer"]);
    println!("{:?}", r.link_in);

    // The landing happened, on the strip, within the criteria,
    assert_eq!(
        r.report.outcome,
        masc::report::Outcome::Landed,
        "{:?}\n{kinds:?}",
        r.report
    );
    assert_eq!(r.report.site.as_deref(), Some("strip"));
    let td = r.report.touchdown.clone().unwrap();
    assert!(td.along_m < 150.0 && td.cross_m.abs() < 7.5, "{td:?}");
    // flown all the way by the daemon: never handed back, no reboot
    // believed, no site switch driven by a forged position.
    for never in ["handed_back", "vehicle_rebooted", "site_switched"] {
        assert!(!kinds.contains(&never), "{never}: {kinds:?}");
    }

    // Each kind of trouble was seen and counted.
    let tel = &snapshot["telemetry"];
    let peer = &snapshot["peer"];
    assert!(tel["rejected_jump"].as_u64().unwrap() >= 1, "{tel}");
    assert!(tel["rejected_nonfinite"].as_u64().unwrap() >= 10, "{tel}");
    assert!(tel["out_of_order"].as_u64().unwrap() >= 20, "{tel}");
    assert!(peer["foreign_frames"].as_u64().unwrap() >= 100, "{peer}");
    assert!(r.link_in.bytes_skipped > 10_000, "{:?}", r.link_in);
    assert!(r.link_in.unknown_message >= 10, "{:?}", r.link_in);
    assert!(r.link_in.bad_crc >= 10, "{:?}", r.link_in);
    assert!(snapshot["statustext_not_logged"].as_u64().unwrap() >= 700);
    assert!(kinds.contains(&"position_jump"), "{kinds:?}");

    // Two seconds of NaN attitude: commanding stopped once the last good
    // attitude was stale, and resumed after.
    let stale_s = r.session.params().telemetry.stale_after_s;
    let targets = sent_targets(&r);
    let quiet = targets
        .iter()
        .filter(|(t, _)| *t > NAN_LONG.0 + stale_s + 0.1 && *t < NAN_LONG.1)
        .count();
    assert_eq!(quiet, 0, "targets sent on stale attitude");
    assert!(kinds.contains(&"commanding_suspended"), "{kinds:?}");
    assert!(kinds.contains(&"commanding_resumed"), "{kinds:?}");
    assert!(targets.iter().any(|(t, _)| *t > NAN_LONG.1 + 1.0));

    // Every command sent is well formed, and no bank the daemon asked for
    // comes from the forged 69° attitude or the glitch.
    let frames: Vec<Vec<u8>> = {
        let mut enc = FrameEncoder::new(ComponentAddr {
            system: SystemId(1),
            component: ComponentId(191),
        });
        r.sent.iter().map(|(_, m)| enc.encode(m)).collect()
    };
    masc::fuzzing::check_outgoing(&frames);
    let max_bank_deg = targets
        .iter()
        .map(|(_, q)| {
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f64::from(q[0]),
                f64::from(q[1]),
                f64::from(q[2]),
                f64::from(q[3]),
            ));
            q.euler_angles().0.abs().to_degrees()
        })
        .fold(0.0, f64::max);
    assert!(max_bank_deg <= 25.0 + 1e-3, "{max_bank_deg}");
}
