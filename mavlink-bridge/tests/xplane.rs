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
    let sc = Scenario::load(&root().join("params/scenarios/paper-t1-trial1.toml")).unwrap();
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap();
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
