//! The X-Plane backend without X-Plane: every dataref against X-Plane 12.1's
//! own catalogue, and the plant end to end against a fake X-Plane on loopback.

use std::collections::HashMap;
use std::net::UdpSocket;
use std::time::Duration;

use masc::model::weather::WindSample;
use masc::params::{AircraftProfile, Scenario};
use mavlink_bridge::plant::{Demand, PitchDemand, Plant};
use mavlink_bridge::xplane::{Xplane, SUBSCRIBED, WRITTEN};

mod common;

use common::root;

/// name → (type, writable)
fn catalogue() -> HashMap<String, (String, bool)> {
    // X-Plane 12.1's own list, copied from ../shared/xplane/ into the repository.
    let text = std::fs::read_to_string(root().join("tests/data/xplane/DataRefs.txt")).unwrap();
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (f.len() >= 3).then(|| (f[0].to_string(), (f[1].to_string(), f[2] == "y")))
        })
        .collect()
}

/// "name[3]" → ("name", Some(3))
fn split_index(name: &str) -> (&str, Option<usize>) {
    match name.split_once('[') {
        Some((n, rest)) => (n, rest.trim_end_matches(']').parse().ok()),
        None => (name, None),
    }
}

fn check(name: &str, must_write: bool, cat: &HashMap<String, (String, bool)>) {
    let (base, index) = split_index(name);
    let (ty, writable) = cat
        .get(base)
        .unwrap_or_else(|| panic!("{base} is not an X-Plane 12.1 dataref"));
    if must_write {
        assert!(writable, "{base} is read-only");
    }
    let scalar = ["float", "double", "int"];
    match index {
        None => assert!(
            scalar.contains(&ty.as_str()),
            "{base}: {ty} is not a scalar"
        ),
        Some(i) => {
            let size: usize = ty
                .split_once('[')
                .and_then(|(_, n)| n.trim_end_matches(']').parse().ok())
                .unwrap_or_else(|| panic!("{base}: {ty} is not an array"));
            assert!(i < size, "{name}: index outside {ty}");
        }
    }
}

#[test]
fn every_dataref_exists_with_the_assumed_type_and_access() {
    let cat = catalogue();
    assert!(cat.len() > 5000, "the catalogue loaded");
    for name in SUBSCRIBED {
        check(name, false, &cat);
    }
    for name in WRITTEN {
        check(name, true, &cat);
    }
}

/// What the fake X-Plane saw: subscribed indices, and (dataref, value) writes.
type Seen = (Vec<i32>, Vec<(String, f32)>);

/// A fake X-Plane: answers subscriptions with a fixed state, records writes.
fn fake_xplane(sock: UdpSocket, state: Vec<f32>) -> std::thread::JoinHandle<Seen> {
    std::thread::spawn(move || {
        sock.set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let mut subscribed = Vec::new();
        let mut writes = Vec::new();
        let mut peer = None;
        let mut buf = [0u8; 2048];
        let end = std::time::Instant::now() + Duration::from_secs(3);
        while std::time::Instant::now() < end {
            if let Ok((n, from)) = sock.recv_from(&mut buf) {
                peer = Some(from);
                let p = &buf[..n];
                if &p[..5] == b"RREF\0" && n == 413 {
                    let freq = i32::from_le_bytes(p[5..9].try_into().unwrap());
                    let idx = i32::from_le_bytes(p[9..13].try_into().unwrap());
                    if freq > 0 {
                        subscribed.push(idx);
                    }
                } else if &p[..5] == b"DREF\0" && n == 509 {
                    let v = f32::from_le_bytes(p[5..9].try_into().unwrap());
                    let name: String = p[9..]
                        .iter()
                        .take_while(|b| **b != 0)
                        .map(|b| *b as char)
                        .collect();
                    writes.push((name, v));
                }
            }
            if let Some(to) = peer {
                let mut out = b"RREF,".to_vec();
                for (i, v) in state.iter().enumerate() {
                    out.extend_from_slice(&(i as i32).to_le_bytes());
                    out.extend_from_slice(&v.to_le_bytes());
                }
                let _ = sock.send_to(&out, to);
            }
        }
        (subscribed, writes)
    })
}

#[test]
fn the_plant_subscribes_decodes_the_state_and_writes_controls_failure_and_wind() {
    let (sc, profile, sock, addr) = t1_and_a_socket();
    // 1 km north of the origin, 3000 m up, banked 10° right, heading 90°.
    let lat = 40.70 + 1000.0 / 111_000.0;
    let state = vec![
        lat as f32, -74.0, 3000.0, 40.0, -2.0, 0.0, 10.0, 2.0, 90.0, 0.0, 0.0, 0.0, 97.0, 52.0,
        2300.0, 0.02, 0.0,
    ];
    let fake = fake_xplane(sock, state);
    let mut x = Xplane::connect(addr, sc.frame(), &profile, 2.0).expect("fake X-Plane answers");
    let d = Demand {
        bank_sp_rad: 20f64.to_radians(),
        pitch: PitchDemand::Attitude { pitch_sp_rad: 0.05 },
        throttle_frac: 0.7,
    };
    let wind = WindSample {
        ne_mps: [-5.0, 0.0],
        up_mps: 0.0,
    };
    for _ in 0..20 {
        x.step(&d, wind, 0.02);
        std::thread::sleep(Duration::from_millis(5));
    }
    x.fail_engine(0.0);
    let t = x.truth();
    drop(x);
    let (subscribed, writes) = fake.join().unwrap();
    // Every state dataref was subscribed, each once at 50 Hz.
    let mut s = subscribed.clone();
    s.sort();
    assert_eq!(s, (0..SUBSCRIBED.len() as i32).collect::<Vec<_>>());
    // The state is decoded into SI and the local frame.
    assert!((t.north_m - 1000.0).abs() < 30.0, "{}", t.north_m);
    assert!((t.height_m - 3000.0).abs() < 1e-3);
    assert!((t.roll_rad.to_degrees() - 10.0).abs() < 1e-3);
    assert!((t.yaw_rad.to_degrees() - 90.0).abs() < 1e-3);
    assert_eq!(
        t.vel_ned_mps,
        [-0.0, 40.0, 2.0],
        "OpenGL x east, y up, z south"
    );
    assert!((t.airspeed_mps - 97.0 * masc::units::KTS_TO_MPS).abs() < 1e-6);
    assert_eq!(t.rpm, 2300.0);
    let written = |n: &str| {
        writes
            .iter()
            .filter(|(w, _)| w == n)
            .map(|(_, v)| *v)
            .collect::<Vec<_>>()
    };
    // Controls overridden and commanded: right roll asked for → right yoke.
    assert_eq!(
        written("sim/operation/override/override_joystick").first(),
        Some(&1.0)
    );
    assert!(written("sim/joystick/yoke_roll_ratio")
        .iter()
        .all(|v| *v > 0.0));
    assert_eq!(written("sim/joystick/yoke_roll_ratio").len(), 20);
    // The failure, and the wind (blowing south: from 0°) as X-Plane wants it: from, kts.
    assert_eq!(written("sim/operation/failures/rel_engfai0"), vec![6.0]);
    let from = written("sim/weather/region/wind_direction_degt[0]");
    assert!(
        (from[0] - 0.0).abs() < 1e-3 || (from[0] - 360.0).abs() < 1e-3,
        "{from:?}"
    );
    let kts = written("sim/weather/region/wind_speed_msc[0]");
    assert!((f64::from(kts[0]) - 5.0 / masc::units::KTS_TO_MPS).abs() < 1e-3);
    // On drop: the controls are given back.
    assert_eq!(
        written("sim/operation/override/override_joystick").last(),
        Some(&0.0)
    );
}

/// One life of a fake X-Plane: what it was asked for between a start and
/// the next restart.
#[derive(Debug, Default)]
struct Life {
    subscribed: Vec<i32>,
    writes: Vec<(String, f32)>,
}

/// A fake X-Plane that is not running for `start_after`, then answers (only
/// what it was asked for since it started, at 50 Hz, as X-Plane does),
/// restarts at `restart_at` (forgets every subscription and override) and is
/// down for `down_for`; it stops at `end`. All times from its start.
fn fake_xplane_that_comes_and_goes(
    sock: UdpSocket,
    state: Vec<f32>,
    start_after: Duration,
    restart_at: Duration,
    down_for: Duration,
    end: Duration,
) -> std::thread::JoinHandle<Vec<Life>> {
    std::thread::spawn(move || {
        sock.set_read_timeout(Some(Duration::from_millis(5)))
            .unwrap();
        let t0 = std::time::Instant::now();
        let mut lives = vec![Life::default()];
        let mut peer = None;
        let mut next_answer = t0;
        let mut buf = [0u8; 2048];
        while t0.elapsed() < end {
            let t = t0.elapsed();
            let got = sock.recv_from(&mut buf).ok();
            let alive = t >= start_after && !(t >= restart_at && t < restart_at + down_for);
            if t >= restart_at + down_for && lives.len() == 1 {
                lives.push(Life::default());
            }
            if !alive {
                continue; // not listening: whatever was sent is lost
            }
            let life = lives.last_mut().unwrap();
            if let Some((n, from)) = got {
                peer = Some(from);
                let p = &buf[..n];
                if &p[..5] == b"RREF\0" && n == 413 {
                    let freq = i32::from_le_bytes(p[5..9].try_into().unwrap());
                    let idx = i32::from_le_bytes(p[9..13].try_into().unwrap());
                    if freq > 0 && !life.subscribed.contains(&idx) {
                        life.subscribed.push(idx);
                    }
                } else if &p[..5] == b"DREF\0" && n == 509 {
                    let v = f32::from_le_bytes(p[5..9].try_into().unwrap());
                    let name = p[9..].iter().take_while(|b| **b != 0).map(|b| *b as char);
                    life.writes.push((name.collect(), v));
                }
            }
            if let (Some(to), true) = (peer, std::time::Instant::now() >= next_answer) {
                next_answer += Duration::from_millis(20);
                if !life.subscribed.is_empty() {
                    let mut out = b"RREF,".to_vec();
                    for &i in &life.subscribed {
                        out.extend_from_slice(&i.to_le_bytes());
                        out.extend_from_slice(&state[i as usize].to_le_bytes());
                    }
                    let _ = sock.send_to(&out, to);
                }
            }
        }
        lives
    })
}

/// The paper's first scenario, its aircraft, and the fake X-Plane's socket.
fn t1_and_a_socket() -> (Scenario, AircraftProfile, UdpSocket, std::net::SocketAddr) {
    let sc = Scenario::load(&root().join("params/scenarios/paper-t1-trial1.toml")).unwrap();
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap();
    (sc, profile, sock, addr)
}

fn level_state() -> Vec<f32> {
    vec![
        40.70, -74.0, 3000.0, 40.0, 0.0, 0.0, 0.0, 2.0, 90.0, 0.0, 0.0, 0.0, 97.0, 52.0, 2300.0,
        0.02, 0.0,
    ]
}

#[test]
fn x_plane_started_late_and_restarted_mid_flight_is_heard_again_with_overrides_and_failure() {
    // Given X-Plane starts 1.5 s after the bridge, and restarts 2 s later
    // (down 1.2 s), after the engine has failed.
    let (sc, profile, sock, addr) = t1_and_a_socket();
    let fake = fake_xplane_that_comes_and_goes(
        sock,
        level_state(),
        Duration::from_millis(1500),
        Duration::from_millis(3500),
        Duration::from_millis(1200),
        Duration::from_millis(7500),
    );
    // When the bridge connects (waiting up to 5 s) and flies for 5 s.
    let t0 = std::time::Instant::now();
    let mut x =
        Xplane::connect(addr, sc.frame(), &profile, 5.0).expect("X-Plane heard once started");
    let waited_s = t0.elapsed().as_secs_f64();
    assert!(
        (1.5..3.0).contains(&waited_s),
        "connected after {waited_s} s"
    );
    assert!(
        x.subscriptions_sent >= 2,
        "re-subscribed while X-Plane was not running"
    );
    let d = Demand {
        bank_sp_rad: 0.0,
        pitch: PitchDemand::Attitude { pitch_sp_rad: 0.0 },
        throttle_frac: 0.0,
    };
    let wind = WindSample {
        ne_mps: [0.0, 0.0],
        up_mps: 0.0,
    };
    x.fail_engine(0.0);
    let mut fresh = Vec::new(); // (s since start, answering)
    while t0.elapsed() < Duration::from_millis(7000) {
        x.step(&d, wind, 0.02);
        fresh.push((t0.elapsed().as_secs_f64(), x.fresh()));
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(x);
    let lives = fake.join().unwrap();
    // Then: fresh before the restart, stale within SILENT_AFTER_S (+ one
    // step) of it, fresh again within a resubscription period of its return.
    let at = |s: f64| fresh.iter().find(|(t, _)| *t >= s).unwrap().1;
    assert!(at(3.3), "fresh before the restart");
    let silent = mavlink_bridge::xplane::SILENT_AFTER_S;
    let resub = mavlink_bridge::xplane::RESUBSCRIBE_EVERY_S;
    assert!(!at(3.5 + silent + 0.1), "stale while X-Plane is down");
    assert!(!at(4.6), "still stale just before it is back");
    assert!(
        at(4.7 + resub + 0.2),
        "fresh again after the restart: {fresh:?}"
    );
    // The restarted X-Plane was asked for everything again: every dataref,
    // the control overrides and the engine's failure.
    assert_eq!(lives.len(), 2);
    let mut s = lives[1].subscribed.clone();
    s.sort();
    assert_eq!(s, (0..SUBSCRIBED.len() as i32).collect::<Vec<_>>());
    let written = |n: &str| lives[1].writes.iter().any(|(w, v)| w == n && *v != 0.0);
    assert!(
        written(WRITTEN[0]) && written(WRITTEN[1]),
        "overrides re-sent"
    );
    assert!(
        written("sim/operation/failures/rel_engfai0"),
        "failure re-sent"
    );
    assert!(
        written("sim/weather/region/wind_altitude_msl_m[0]"),
        "weather re-sent"
    );
}

#[test]
fn while_x_plane_is_silent_the_face_sends_only_its_heartbeat_and_says_why() {
    use mavlink::dialects::ardupilotmega::MavMessage;
    use mavlink_bridge::world::{Bridge, BridgeOptions};
    let (sc, profile, sock, addr) = t1_and_a_socket();
    // Up at once, restarts at 1.5 s for 2.5 s.
    let fake = fake_xplane_that_comes_and_goes(
        sock,
        level_state(),
        Duration::ZERO,
        Duration::from_millis(1500),
        Duration::from_millis(2500),
        Duration::from_millis(6500),
    );
    let t0 = std::time::Instant::now();
    let mut bridge =
        Bridge::xplane(sc, profile, &BridgeOptions::default(), addr, 2.0).expect("answers");
    // (s since start, message names) per step, paced in real time; the
    // face streams at 1 Hz by default.
    let mut steps: Vec<(f64, Vec<String>)> = Vec::new();
    while t0.elapsed() < Duration::from_millis(6000) {
        let names = bridge
            .step()
            .iter()
            .map(|m| match m {
                MavMessage::STATUSTEXT(t) => {
                    format!("STATUSTEXT {}", t.text.to_str().unwrap_or(""))
                }
                m => format!("{:?}", m).split('(').next().unwrap().to_string(),
            })
            .collect();
        steps.push((t0.elapsed().as_secs_f64(), names));
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(bridge);
    fake.join().unwrap();
    let state = |names: &Vec<String>| names.iter().any(|n| n == "ATTITUDE");
    let between = |a: f64, b: f64| steps.iter().filter(move |(t, _)| *t >= a && *t < b);
    assert!(
        between(0.0, 1.4).any(|(_, n)| state(n)),
        "state before the restart"
    );
    // Stale from SILENT_AFTER_S after the restart to its return at 4 s.
    let gap: Vec<_> = between(1.5 + 0.7, 3.9).collect();
    assert!(!gap.is_empty());
    for (t, names) in &gap {
        assert!(
            names
                .iter()
                .all(|n| n == "HEARTBEAT" || n.starts_with("STATUSTEXT")),
            "at {t:.2} s, X-Plane down: {names:?}"
        );
    }
    assert!(
        gap.iter().any(|(_, n)| n.iter().any(|n| n == "HEARTBEAT")),
        "the link stays up"
    );
    let said = |what: &str| {
        steps
            .iter()
            .any(|(_, n)| n.iter().any(|n| n.contains(what)))
    };
    assert!(said("simulator silent"));
    assert!(said("simulator answers again"));
    assert!(
        between(4.0, 6.0).any(|(_, n)| state(n)),
        "state again after the restart"
    );
}
