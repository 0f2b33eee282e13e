//! Latency from telemetry arrival to the attitude target on the wire.
//!
//! `cargo bench -p mavlink-bridge --bench latency`. Two measurements over the
//! ArduPlane SITL 190 m scenario, once the daemon is in control:
//! - in process: `Session::on_frame` on a clock frame (ATTITUDE or
//!   GLOBAL_POSITION_INT) until it returns the encoded SET_ATTITUDE_TARGET —
//!   decode, telemetry, monitor, executive, guidance, control, encode;
//! - over loopback UDP: `masc::daemon::run` with a real udpin link, the
//!   bridge on a plain socket; from the clock frame's send to the target's
//!   arrival (both kernel crossings included, so an upper bound).
//!
//! Prints median, p99 and max. A bench, not a test: the machine is shared.

use std::net::UdpSocket;
use std::path::Path;
use std::time::{Duration, Instant};

use masc::daemon::{Outputs, Session};
use masc::link::transport::{Backoff, Link};
use masc::link::{ConnectionString, FrameDecoder, FrameEncoder, MavMessage};
use masc::params::{AircraftProfile, DaemonParams, Scenario, SiteSet};
use mavlink_bridge::{Bridge, BridgeOptions};

const SCENARIO: &str = "params/scenarios/arduplane-sitl-loiter-190m.toml";

fn root() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn setup(overrides: &[(String, String)]) -> (Bridge, Session) {
    let sp = root().join(SCENARIO);
    let sc = Scenario::load(&sp).unwrap();
    let profile =
        AircraftProfile::load(&root().join("params/aircraft/arduplane-sitl.toml")).unwrap();
    let p = DaemonParams::load(&root().join("params/arduplane-sitl.toml"), overrides).unwrap();
    let sites = SiteSet::load(&sp).unwrap();
    let session = Session::with_aircraft(p, profile.clone(), Some(sites));
    (Bridge::new(sc, profile, &BridgeOptions::default()), session)
}

fn is_clock(m: &MavMessage) -> bool {
    matches!(
        m,
        MavMessage::ATTITUDE(_) | MavMessage::GLOBAL_POSITION_INT(_)
    )
}

fn summary(name: &str, mut v: Vec<f64>) {
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize];
    println!(
        "{name}: {} targets, median {:.1} us, p99 {:.1} us, max {:.1} us",
        v.len(),
        q(0.5) * 1e6,
        q(0.99) * 1e6,
        v[v.len() - 1] * 1e6
    );
}

fn in_process() -> Vec<f64> {
    let (mut bridge, mut session) = setup(&[]);
    let base = tokio::time::Instant::now();
    let mut enc = FrameEncoder::new(bridge.face.addr());
    let mut dec = FrameDecoder::new();
    let mut to_bridge = FrameDecoder::new();
    let mut samples = Vec::new();
    let mut next_tick = 0.0;
    let mut next_hb = 0.0;
    while !bridge.finished() {
        let t = bridge.t_s();
        let now = base + Duration::from_secs_f64(t);
        let mut replies = Vec::new();
        for m in bridge.step() {
            let clock = is_clock(&m);
            dec.push(&enc.encode(&m));
            while let Some(f) = dec.next_frame() {
                let in_control = session.executive().is_some_and(|e| e.in_control());
                let t0 = Instant::now();
                let out = session.on_frame(f, now);
                let dt = t0.elapsed().as_secs_f64();
                let has_target = out
                    .iter()
                    .any(|b| b.len() > 9 && b[0] == 0xFD && b[7..10] == [82, 0, 0]);
                if clock && in_control && has_target {
                    samples.push(dt);
                }
                replies.extend(out);
            }
        }
        if t >= next_tick {
            next_tick += 0.1;
            replies.extend(session.on_tick(now));
        }
        if t >= next_hb {
            next_hb += 1.0;
            replies.push(session.heartbeat());
        }
        for b in replies {
            to_bridge.push(&b);
            while let Some(f) = to_bridge.next_frame() {
                bridge.on_message(&f.message, f.source);
            }
        }
        let _ = session.drain_events();
    }
    samples
}

fn over_udp() -> Vec<f64> {
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (mut bridge, session) = setup(&[]);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let conn: ConnectionString = format!("udpin:127.0.0.1:{port}").parse().unwrap();
    let daemon = rt.spawn(async move {
        let link = Link::spawn(
            conn,
            Backoff {
                min: Duration::from_millis(50),
                max: Duration::from_secs(1),
            },
        );
        let _ = masc::daemon::run(
            session,
            link,
            async {
                let _ = stop_rx.await;
            },
            Outputs::default(),
        )
        .await;
    });
    std::thread::sleep(Duration::from_millis(200));
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.connect(("127.0.0.1", port)).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(1)))
        .unwrap();
    let mut enc = FrameEncoder::new(bridge.face.addr());
    let mut dec = FrameDecoder::new();
    let mut buf = [0u8; 2048];
    let mut samples = Vec::new();
    let mut in_control = false;
    // Paced at 5x real time: the daemon's wall-clock guards stay meaningful.
    let step = Duration::from_secs_f64(mavlink_bridge::plant::STEP_S / 5.0);
    let mut next = Instant::now();
    while !bridge.finished() {
        let mut clock_sent = None;
        for m in bridge.step() {
            let bytes = enc.encode(&m);
            sock.send(&bytes).unwrap();
            if is_clock(&m) && clock_sent.is_none() {
                clock_sent = Some(Instant::now());
            }
        }
        next += step;
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            sock.set_read_timeout(Some(next - now)).unwrap();
            let Ok(n) = sock.recv(&mut buf) else { break };
            let at = Instant::now();
            dec.push(&buf[..n]);
            while let Some(f) = dec.next_frame() {
                if let MavMessage::SET_ATTITUDE_TARGET(_) = f.message {
                    if let (true, Some(t0)) = (in_control, clock_sent.take()) {
                        samples.push(at.duration_since(t0).as_secs_f64());
                    }
                }
                bridge.on_message(&f.message, f.source);
                in_control = bridge.face.mode_name() == "GUIDED";
            }
        }
    }
    let _ = stop_tx.send(());
    let _ = rt.block_on(daemon);
    samples
}

fn main() {
    // `cargo bench` passes --bench; nothing to parse.
    summary("in process (Session::on_frame)", in_process());
    summary("loopback UDP (masc::daemon::run)", over_udp());
}
