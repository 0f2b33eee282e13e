//! The monitor on what real autopilots sent (../shared/recordings, copied to
//! tests/data): every recording replayed through the real decoding path and
//! the daemon's monitoring and planning path, as `masc replay` runs it.
//! Failures are declared, chops are not, the recovery is seen.

mod common;

use masc::daemon::{Event, Session};
use masc::link::tlog::TlogReader;
use masc::link::MavMessage;
use masc::params::{AircraftProfile, DaemonParams, SiteSet};

fn replay(params: &str, file: &str, sites: Option<&str>) -> Vec<Event> {
    let p = masc::replay::recording_params(
        DaemonParams::load_with_env(
            &common::root().join("params").join(params),
            &[],
            std::iter::empty(),
        )
        .unwrap(),
    );
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let sites = sites.map(|s| SiteSet::load(&common::root().join("params/sites").join(s)).unwrap());
    let bytes = std::fs::read(common::root().join("tests/data/recordings").join(file)).unwrap();
    let mut session = Session::with_aircraft(p, profile, sites);
    masc::replay::replay(&mut session, &bytes).events
}

fn first(events: &[Event], kind: &str) -> Option<Event> {
    events.iter().find(|e| e.event == kind).cloned()
}

/// The shipped daemon parameters for each autopilot.
const ARDUPLANE: &str = "arduplane-sitl.toml";
const PX4: &str = "px4-sitl.toml";
/// SIM_ENGINE_FAIL in the ArduPlane recordings, vehicle time.
const ARDUPLANE_CUT_S: f64 = 126.064;

/// Vehicle time of the PX4 thrust cut: the tlog timestamp of the PARAM_SET
/// (README of the recordings) mapped to the vehicle clock of the frames around it.
fn px4_cut_vehicle_s(file: &str, wall_us: u64) -> f64 {
    let bytes = std::fs::read(common::root().join("tests/data/recordings").join(file)).unwrap();
    let mut last_t = 0.0;
    for r in TlogReader::new(&bytes) {
        if r.wall_us > wall_us {
            break;
        }
        if let MavMessage::ATTITUDE(a) = &r.frame.message {
            last_t = f64::from(a.time_boot_ms) / 1000.0;
        }
    }
    last_t
}

#[test]
fn arduplane_engine_failure_is_declared_within_a_second() {
    let ev = replay(
        ARDUPLANE,
        "arduplane-sitl/engine-failure.tlog",
        Some("arduplane-sitl-cmac.toml"),
    );
    let f = first(&ev, "engine_failure").expect("declared");
    let latency = f.t_s.unwrap() - ARDUPLANE_CUT_S;
    println!("ArduPlane SITL detection latency: {latency:.2} s");
    assert!((0.0..=1.0).contains(&latency), "latency {latency} s");
    assert!(f.detail["confidence"].as_f64().unwrap() >= 0.9);
    assert_eq!(f.detail["model"], "engine_out");
    // Then the planner runs over the sites near home.
    let s = first(&ev, "site_selected").expect("a plan");
    assert_eq!(s.detail["sites"].as_array().unwrap().len(), 2);
    assert!(first(&ev, "rpm_source").is_some());
}

#[test]
fn a_replay_commands_nothing_and_asks_for_no_rally_list() {
    // A recording cannot answer. (The recordings span 6 s of wall clock at
    // SITL's speed-up, less than a rally download takes to time out, so the
    // parameters are what can be checked.)
    let p = DaemonParams::load_with_env(
        &common::root().join("params").join(ARDUPLANE),
        &[],
        std::iter::empty(),
    )
    .unwrap();
    assert!(p.executive.take_control && p.sites.use_rally_points);
    let r = masc::replay::recording_params(p);
    assert!(!r.executive.take_control && !r.sites.use_rally_points);
}

#[test]
fn arduplane_failure_then_recovery() {
    let ev = replay(ARDUPLANE, "arduplane-sitl/failure-recovery.tlog", None);
    let f = first(&ev, "engine_failure").expect("declared");
    let r = first(&ev, "engine_recovered").expect("recovered");
    assert!(f.t_s.unwrap() - ARDUPLANE_CUT_S <= 1.0);
    // Thrust restored at 132.064; 3 s of healthy RPM then.
    let rec = r.t_s.unwrap() - 132.064;
    assert!(
        (3.0..6.0).contains(&rec),
        "recovery seen {rec} s after the restore"
    );
}

#[test]
fn arduplane_throttle_chop_is_not_a_failure() {
    let ev = replay(ARDUPLANE, "arduplane-sitl/throttle-chop.tlog", None);
    assert!(
        ev.iter().all(|e| !e.event.starts_with("engine_")),
        "{:?}",
        ev.iter().map(|e| e.event).collect::<Vec<_>>()
    );
}

#[test]
fn px4_thrust_cut_without_rpm_is_declared_within_three_seconds() {
    let ev = replay(PX4, "px4-sih/thrust-cut.tlog", Some("px4-sitl-home.toml"));
    assert!(
        first(&ev, "degraded_sensing").is_some(),
        "the missing RPM source is said"
    );
    let cut = px4_cut_vehicle_s("px4-sih/thrust-cut.tlog", 1_797_148_580_564_131);
    let f = first(&ev, "engine_failure").expect("declared");
    let latency = f.t_s.unwrap() - cut;
    println!("PX4 SIH detection latency (acceleration only): {latency:.2} s");
    assert!(
        (0.0..=3.0).contains(&latency),
        "latency {latency} s (cut at {cut})"
    );
    assert_eq!(f.detail["evidence"]["accel_only"], true);
    assert!(first(&ev, "site_selected").is_some());
}

#[test]
fn px4_throttle_limit_is_not_a_failure() {
    let ev = replay(PX4, "px4-sih/throttle-limit.tlog", None);
    assert!(
        first(&ev, "engine_failure").is_none(),
        "{:?}",
        ev.iter().map(|e| e.event).collect::<Vec<_>>()
    );
}
