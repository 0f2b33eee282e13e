//! The daemon core over time: discovery, our heartbeat, interval requests,
//! heartbeat loss and recovery with tokio's paused clock, and a hostile byte
//! stream.

mod common;

use std::time::Duration;

use masc::daemon::{self, Event, Outputs, Session};
use masc::link::frame::encode_v2;
use masc::link::transport::Link;
use masc::link::{FrameDecoder, MavMessage};
use mavlink::dialects::ardupilotmega as m;
use mavlink::MavHeader;
use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;

const ARDUPILOT: m::MavAutopilot = m::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;

async fn next_event(rx: &mut mpsc::UnboundedReceiver<Event>, kind: &str) -> Event {
    loop {
        let e = rx.recv().await.expect("daemon alive");
        if e.event == kind {
            return e;
        }
    }
}

#[tokio::test(start_paused = true)]
async fn heartbeat_loss_and_recovery_are_detected_at_the_configured_timeout() {
    let params = common::params();
    let timeout = Duration::from_secs_f64(params.link.heartbeat_timeout_s);
    let (frames_tx, frames_rx) = mpsc::channel(64);
    let (out_tx, mut out_rx) = mpsc::channel(256);
    let (events_tx, mut events) = mpsc::unbounded_channel();
    let (stop_tx, stop_rx) = oneshot::channel::<()>();
    let daemon = tokio::spawn(daemon::run(
        Session::new(params),
        Link::from_channels(frames_rx, out_tx),
        async {
            let _ = stop_rx.await;
        },
        Outputs {
            events_tx: Some(events_tx),
            ..Outputs::default()
        },
    ));

    // Given an autopilot beating at 1 Hz for 5 s.
    for _ in 0..5 {
        frames_tx
            .send(common::from(1, 1, common::heartbeat(ARDUPILOT, 12, true)))
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
    let connected = next_event(&mut events, "connected").await;
    assert_eq!(connected.detail["flavour"], "ardupilot");
    let last_beat = Instant::now() - Duration::from_secs(1);

    // When it falls silent, then the loss is reported after the timeout and
    // within one poll period of it.
    next_event(&mut events, "link_lost").await;
    let detected_after = Instant::now() - last_beat;
    assert!(detected_after > timeout, "{detected_after:?}");
    assert!(
        detected_after <= timeout + Duration::from_millis(200),
        "{detected_after:?}"
    );

    // When it comes back, then that is reported at once.
    tokio::time::sleep(Duration::from_secs(10)).await;
    let back_at = Instant::now();
    frames_tx
        .send(common::from(1, 1, common::heartbeat(ARDUPILOT, 12, true)))
        .await
        .unwrap();
    let regained = next_event(&mut events, "link_regained").await;
    assert!(Instant::now() - back_at < Duration::from_millis(1));
    assert!(regained.detail["silent_for_s"].as_f64().unwrap() > 10.0);

    stop_tx.send(()).unwrap();
    daemon.await.unwrap().unwrap();

    // Meanwhile we sent our own heartbeat at 1 Hz as an onboard controller,
    // and asked for telemetry with SET_MESSAGE_INTERVAL addressed to 1/1.
    let mut dec = FrameDecoder::new();
    let mut heartbeats = 0;
    let mut requests = Vec::new();
    while let Ok(bytes) = out_rx.try_recv() {
        dec.push(&bytes);
        while let Some(f) = dec.next_frame() {
            assert_eq!((f.source.system.0, f.source.component.0), (1, 191));
            match f.message {
                MavMessage::HEARTBEAT(hb) => {
                    assert_eq!(hb.mavtype, m::MavType::MAV_TYPE_ONBOARD_CONTROLLER);
                    assert_eq!(hb.autopilot, m::MavAutopilot::MAV_AUTOPILOT_INVALID);
                    heartbeats += 1;
                }
                MavMessage::COMMAND_LONG(c) => {
                    assert_eq!(c.command, m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
                    assert_eq!((c.target_system, c.target_component), (1, 1));
                    requests.push(c.param1 as u32);
                }
                other => panic!("unexpected {other:?}"),
            }
        }
    }
    // About 5 + 3 + 10 s of run time at 1 Hz.
    assert!((17..=20).contains(&heartbeats), "{heartbeats} heartbeats");
    assert!(requests.contains(&30), "ATTITUDE requested: {requests:?}");
}

/// A deterministic byte generator (no dependency for one test).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0 >> 33
    }
}

#[test]
fn a_hostile_stream_costs_counts_not_frames() {
    let hdr = |system: u8, seq: u8| MavHeader {
        system_id: u32::from(system),
        component_id: 1,
        sequence: seq,
    };
    let attitude = |t_ms: u32, roll: f32| {
        MavMessage::ATTITUDE(m::ATTITUDE_DATA {
            time_boot_ms: t_ms,
            roll,
            ..Default::default()
        })
    };
    let mut rng = Lcg(42);
    let mut stream = Vec::new();
    let mut sent_valid = 0u64;
    let mut sent_nan = 0u64;
    let mut sent_foreign = 0u64;
    let mut sent_bad_crc = 0u64;
    let mut last_good_roll = 0.0_f32;
    stream.extend(encode_v2(
        hdr(1, 0),
        &common::heartbeat(ARDUPILOT, 12, true),
    ));
    sent_valid += 1;
    for i in 0..2000u32 {
        let roll = (i as f32) * 1e-4;
        match rng.next() % 6 {
            0 => stream.extend((0..rng.next() % 64).map(|_| rng.next() as u8)),
            1 => {
                let f = encode_v2(hdr(1, i as u8), &attitude(1000 + i, roll));
                let cut = 1 + (rng.next() as usize % (f.len() - 1));
                stream.extend(&f[..cut]);
            }
            2 => {
                let mut f = encode_v2(hdr(1, i as u8), &attitude(1000 + i, roll));
                let k = 10 + (rng.next() as usize % 4);
                f[k] ^= 0x5A;
                stream.extend(f);
                sent_bad_crc += 1;
            }
            3 => {
                stream.extend(encode_v2(hdr(2, i as u8), &attitude(1000 + i, 1.0)));
                sent_foreign += 1;
            }
            4 => {
                let bad = [f32::NAN, f32::INFINITY][(rng.next() % 2) as usize];
                stream.extend(encode_v2(hdr(1, i as u8), &attitude(1000 + i, bad)));
                sent_valid += 1;
                sent_nan += 1;
            }
            _ => {
                stream.extend(encode_v2(hdr(1, i as u8), &attitude(1000 + i, roll)));
                sent_valid += 1;
                last_good_roll = roll;
            }
        }
    }
    // Deliver it in random chunk sizes, as a TCP or serial link would.
    let mut session = Session::new(common::params());
    let mut decoder = FrameDecoder::new();
    let now = Instant::now();
    let mut from_autopilot = 0u64;
    let mut foreign = 0u64;
    let mut pos = 0;
    while pos < stream.len() {
        let n = (1 + rng.next() as usize % 300).min(stream.len() - pos);
        decoder.push(&stream[pos..pos + n]);
        pos += n;
        while let Some(f) = decoder.next_frame() {
            if f.source.system.0 == 1 {
                from_autopilot += 1;
            } else {
                foreign += 1;
            }
            session.on_frame(f, now);
        }
    }
    // Truncated frames can hide a following frame only until the resync, so
    // every whole valid frame must come through.
    assert_eq!(from_autopilot, sent_valid, "{:?}", decoder.stats());
    assert_eq!(foreign, sent_foreign);
    assert!(
        decoder.stats().bad_crc >= sent_bad_crc,
        "{:?}",
        decoder.stats()
    );
    assert_eq!(session.peer().stats().foreign_frames, sent_foreign);
    let snapshot = session.snapshot(&Default::default());
    assert!(
        snapshot["telemetry"]["rejected_nonfinite"]
            .as_u64()
            .unwrap()
            >= sent_nan
    );
    let state = session.state().expect("discovered");
    assert_eq!(
        state.attitude.unwrap().value.roll_rad,
        f64::from(last_good_roll)
    );
}
