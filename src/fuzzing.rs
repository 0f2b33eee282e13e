//! The bodies of the fuzz targets (`fuzz/`) and of their regression test
//! (`tests/fuzz_corpus.rs`), which replays every corpus and crash file on
//! stable Rust. Each takes arbitrary bytes, drives one input edge of the
//! daemon, and panics when an invariant breaks — libFuzzer reports that
//! panic as a crash.
//!
//! Invariants checked: nothing panics; the vehicle state never holds a
//! non-finite number; every frame the daemon sends decodes and carries only
//! finite numbers, with a unit attitude quaternion and thrust in [0, 1]; a
//! loader either refuses or returns something that validates; a plan's
//! feasible sites have finite, positive landing times and finite tracks.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use mavlink::Message;
use tokio::time::Instant;

use crate::daemon::Session;
use crate::link::{FrameDecoder, MavMessage};
use crate::model::GliderState;
use crate::params::{AircraftProfile, DaemonParams, Scenario, SiteSet};
use crate::planner::{self, Setup};
use crate::telemetry::VehicleState;

/// Messages the daemon reads, for the structured half of the frame target:
/// frames of these ids get a valid checksum, so the fuzzer's payloads reach
/// the decoder and the executive instead of dying at the CRC.
const READ_IDS: [u32; 18] = [
    0,     // HEARTBEAT
    26,    // SCALED_IMU
    30,    // ATTITUDE
    31,    // ATTITUDE_QUATERNION
    33,    // GLOBAL_POSITION_INT
    36,    // SERVO_OUTPUT_RAW
    65,    // RC_CHANNELS
    74,    // VFR_HUD
    77,    // COMMAND_ACK
    105,   // HIGHRES_IMU
    116,   // SCALED_IMU2
    168,   // WIND
    226,   // RPM
    231,   // WIND_COV
    242,   // HOME_POSITION
    245,   // EXTENDED_SYS_STATE
    253,   // STATUSTEXT
    11030, // ESC_TELEMETRY_1_TO_4
];

struct Fixture {
    params: DaemonParams,
    profile: AircraftProfile,
    sites: SiteSet,
    setup: Setup,
    scenario: Scenario,
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let params =
            DaemonParams::load_with_env(&root().join("params/masc.toml"), &[], std::iter::empty())
                .expect("shipped params");
        let profile = AircraftProfile::load(&params.aircraft_path()).expect("shipped profile");
        let scenario_path = root().join("params/scenarios/paper-t3-sites.toml");
        let scenario = Scenario::load(&scenario_path).expect("shipped scenario");
        let sites = SiteSet::load(&scenario_path).expect("shipped sites");
        let setup = Setup::engine_out(&params, &profile, scenario.origin.alt_m);
        Fixture {
            params,
            profile,
            sites,
            setup,
            scenario,
        }
    })
}

/// A MAVLink 2 frame with a correct checksum around any payload.
pub fn checksummed_frame(
    seq: u8,
    system: u8,
    component: u8,
    msg_id: u32,
    payload: &[u8],
) -> Vec<u8> {
    let id = msg_id.to_le_bytes();
    let mut f = vec![
        0xFD,
        payload.len() as u8,
        0,
        0,
        seq,
        system,
        component,
        id[0],
        id[1],
        id[2],
    ];
    f.extend_from_slice(payload);
    let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(msg_id));
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

/// Turns fuzz bytes into wire bytes. First byte even: the rest is the byte
/// stream itself (seed it with recordings). Odd: records of
/// `[id selector, source selector, length, payload…]`, each made into a
/// checksummed frame of a message the daemon reads, from the autopilot
/// (1, 1), a stranger (2, 1) or a ground station (255, 190).
pub fn wire_bytes(data: &[u8]) -> Vec<u8> {
    let Some((&mode, rest)) = data.split_first() else {
        return Vec::new();
    };
    if mode % 2 == 0 {
        return rest.to_vec();
    }
    let mut out = Vec::new();
    let mut i = 0;
    let mut seq = 0u8;
    while i + 3 <= rest.len() {
        let id = READ_IDS[usize::from(rest[i]) % READ_IDS.len()];
        let (sys, comp) = match rest[i + 1] % 8 {
            6 => (2, 1),
            7 => (255, 190),
            _ => (1, 1),
        };
        let len = usize::from(rest[i + 2]).min(rest.len() - i - 3);
        let payload = &rest[i + 3..i + 3 + len];
        out.extend(checksummed_frame(seq, sys, comp, id, payload));
        seq = seq.wrapping_add(1);
        i += 3 + len;
    }
    out
}

/// Every number in the vehicle state is finite (checked field by field:
/// serde would turn a NaN into a null, so the JSON cannot tell).
pub fn check_state(state: &VehicleState) {
    let finite = |v: &[f64], what: &str| assert!(v.iter().all(|x| x.is_finite()), "{what}: {v:?}");
    finite(&[state.t_s.unwrap_or(0.0)], "clock");
    if let Some(p) = &state.position {
        let g = p.value.geodetic;
        finite(
            &[
                g.lat_deg(),
                g.lon_deg(),
                g.alt_m,
                p.value.alt_rel_home_m,
                p.t_s,
            ],
            "position",
        );
        if let Some(n) = p.value.ned_m {
            finite(n.as_slice(), "position ned");
        }
    }
    if let Some(a) = &state.attitude {
        let a = &a.value;
        finite(&[a.roll_rad, a.pitch_rad, a.yaw_rad], "attitude");
        finite(a.rates_body_frd_radps.as_slice(), "body rates");
    }
    if let Some(v) = &state.vel_ned_mps {
        finite(v.value.as_slice(), "velocity");
    }
    for (v, what) in [
        (&state.airspeed_mps, "airspeed"),
        (&state.groundspeed_mps, "groundspeed"),
        (&state.climb_mps, "climb"),
        (&state.battery_voltage_v, "battery"),
    ] {
        if let Some(v) = v {
            finite(&[v.value, v.t_s], what);
        }
    }
    if let Some(w) = &state.wind {
        finite(w.value.vel_ned_mps.as_slice(), "wind");
        finite(&[w.value.from_rad, w.value.speed_horizontal_mps], "wind");
    }
    if let Some(r) = &state.engine_rpm {
        finite(&[r.value.rpm], "rpm");
    }
    if let Some(a) = &state.accel {
        finite(a.value.accel_body_frd_mps2.as_slice(), "accel");
    }
    if let Some(t) = &state.throttle {
        finite(&[t.value.frac], "throttle");
    }
}

/// Every frame the daemon sends decodes, and what it commands is finite
/// and well formed.
pub fn check_outgoing(frames: &[Vec<u8>]) {
    let mut dec = FrameDecoder::new();
    for bytes in frames {
        dec.push(bytes);
        let frame = dec
            .next_frame()
            .unwrap_or_else(|| panic!("the daemon sent a frame it cannot decode: {bytes:02x?}"));
        match &frame.message {
            MavMessage::SET_ATTITUDE_TARGET(t) => {
                let q = t.q.map(f64::from);
                assert!(q.iter().all(|x| x.is_finite()), "target q {q:?}");
                let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() < 1e-3, "target q not unit: {q:?}");
                assert!((0.0..=1.0).contains(&t.thrust), "thrust {}", t.thrust);
                for r in [t.body_roll_rate, t.body_pitch_rate, t.body_yaw_rate] {
                    assert!(r.is_finite(), "body rate {r}");
                }
            }
            MavMessage::COMMAND_INT(c) => {
                for p in [c.param1, c.param2, c.param3, c.param4, c.z] {
                    assert!(p.is_finite(), "COMMAND_INT {c:?}");
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                for p in [c.param1, c.param2, c.param3, c.param4] {
                    assert!(p.is_finite(), "COMMAND_LONG {c:?}");
                }
            }
            MavMessage::NAMED_VALUE_FLOAT(v) => assert!(v.value.is_finite(), "{v:?}"),
            _ => {}
        }
    }
}

/// Bytes from the autopilot's link into a full session (engine monitor,
/// executive, planner inline), one frame every 20 ms of session time and
/// a timer tick every 5 frames.
pub fn frames(data: &[u8]) {
    let f = fixture();
    let mut session =
        Session::with_aircraft(f.params.clone(), f.profile.clone(), Some(f.sites.clone()));
    let mut dec = FrameDecoder::new();
    let t0 = Instant::now();
    let wire = wire_bytes(data);
    let mut n: u64 = 0;
    // Datagram-sized pieces: the decoder must cope with frames split
    // across pushes.
    for chunk in wire.chunks(263) {
        dec.push(chunk);
        while let Some(frame) = dec.next_frame() {
            n += 1;
            let now = t0 + Duration::from_millis(20 * n);
            let out = session.on_frame(frame, now);
            check_outgoing(&out);
            if let Some(s) = session.state() {
                check_state(s);
            }
            if n.is_multiple_of(5) {
                check_outgoing(&session.on_tick(now));
            }
        }
    }
    let stats = dec.stats();
    assert!(stats.frames_ok == n, "{stats:?} vs {n} delivered");
}

/// Writes `text` where a loader can read it (one file per process: the
/// fuzzer runs one input at a time).
fn scratch(name: &str, text: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("masc-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(name);
    std::fs::write(&path, text).expect("scratch file");
    path
}

/// The daemon's parameter file loader: refuses with an error, or returns
/// parameters that validate again from their own values.
pub fn params_file(data: &[u8]) {
    let path = scratch("masc.toml", data);
    if let Ok(p) = DaemonParams::load_with_env(&path, &[], std::iter::empty()) {
        // What was accepted must be usable: paths resolve, setup builds.
        let _ = p.aircraft_path();
        let _ = p.sites_path();
        let _ = Setup::engine_out(&p, &fixture().profile, 0.0);
    }
}

/// Scenario, sites and aircraft profile loaders on the same bytes.
pub fn scenario_file(data: &[u8]) {
    let path = scratch("scenario.toml", data);
    if let Ok(s) = Scenario::load(&path) {
        let frame = s.frame();
        for site in s.sites() {
            let c = planner::Candidate::from_site(&site, &frame, Some(&frame));
            assert!(c.runway.heading_rad.is_finite(), "{site:?}");
        }
        assert!(s.initial_heading_rad().is_finite());
    }
    if let Ok(sites) = SiteSet::load(&path) {
        let _ = sites.frame();
    }
    if let Ok(p) = AircraftProfile::load(&path) {
        let _ = Setup::engine_out(&fixture().params, &p, 0.0);
        assert!(p.min_controllable_airspeed_mps().is_finite());
    }
}

/// Reads the `k`-th f64 of `data` (little-endian, zero-padded), mapped to
/// a finite value in `[lo, hi]`.
fn number(data: &[u8], k: usize, lo: f64, hi: f64) -> f64 {
    let mut b = [0u8; 8];
    for (j, x) in b.iter_mut().enumerate() {
        *x = data.get(k * 8 + j).copied().unwrap_or(0);
    }
    let u = u64::from_le_bytes(b) as f64 / u64::MAX as f64;
    lo + u * (hi - lo)
}

/// The planner from an arbitrary (but finite, as the telemetry decoder
/// guarantees) state and wind, over the paper's four sites.
pub fn planner_input(data: &[u8]) {
    let f = fixture();
    let start = GliderState {
        t_s: number(data, 0, 0.0, 1e5),
        north_m: number(data, 1, -60_000.0, 60_000.0),
        east_m: number(data, 2, -60_000.0, 60_000.0),
        height_m: number(data, 3, -500.0, 6_000.0),
        heading_rad: number(data, 4, -10.0, 10.0),
        bank_rad: number(data, 5, -1.6, 1.6),
        airspeed_mps: number(data, 6, 0.0, 120.0),
        climb_mps: number(data, 7, -60.0, 60.0),
        vel_ne_mps: [
            number(data, 8, -150.0, 150.0),
            number(data, 9, -150.0, 150.0),
        ],
    };
    let wind = [number(data, 10, -40.0, 40.0), number(data, 11, -40.0, 40.0)];
    let candidates = crate::sim::candidates(&f.scenario);
    let plan = planner::plan(&f.setup, &start, wind, &candidates);
    check_plan(&plan, &start);
}

fn check_plan(plan: &planner::Plan, start: &GliderState) {
    for e in &plan.evaluations {
        if e.feasible {
            let t = e
                .landing_time_s
                .expect("a feasible site has a landing time");
            assert!(
                t.is_finite() && t > 0.0,
                "{}: landing time {t} from {start:?}",
                e.site
            );
            let m = e.arrival_margin_m.expect("a feasible site has a margin");
            assert!(m.is_finite(), "{}: margin {m}", e.site);
        }
        for p in &e.flight.track {
            assert!(
                [p.north_m, p.east_m, p.height_m]
                    .iter()
                    .all(|x| x.is_finite()),
                "{}: non-finite track point from {start:?}",
                e.site
            );
        }
    }
    if let Some(c) = plan.chosen() {
        assert!(c.feasible || plan.evaluations.iter().all(|e| !e.feasible));
    }
}

/// Runs `target` on every file under `dir` (the corpus replay of the
/// regression test); returns how many ran.
pub fn replay_dir(dir: &Path, target: fn(&[u8])) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    let mut files: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    files.sort();
    for path in files.into_iter().filter(|p| p.is_file()) {
        let bytes = std::fs::read(&path).expect("corpus file");
        target(&bytes);
        n += 1;
    }
    n
}
