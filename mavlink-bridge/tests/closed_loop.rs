//! Closed loop in one process: the daemon's session against the bridge's
//! autopilot face and built-in plant, real MAVLink frames both ways.

use std::path::{Path, PathBuf};

use masc::daemon::Session;
use masc::params::{AircraftProfile, DaemonParams, Scenario, SiteSet};
use masc::report::Outcome;
use mavlink_bridge::inprocess::{fly, LoopRun};
use mavlink_bridge::{Bridge, BridgeOptions, FaceKind};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(scenario: &str, params: &str, face: FaceKind, overrides: &[(&str, &str)]) -> LoopRun {
    let scenario_path = root().join(scenario);
    let scenario = Scenario::load(&scenario_path).unwrap();
    let profile = AircraftProfile::load(&mavlink_bridge::profile_path(
        &scenario_path,
        &scenario.aircraft,
        None,
    ))
    .unwrap();
    let overrides: Vec<(String, String)> = overrides
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let p = DaemonParams::load(&root().join(params), &overrides).unwrap();
    let daemon_profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let sites = SiteSet::load(&scenario_path).unwrap();
    let session = Session::with_aircraft(p, daemon_profile, Some(sites));
    let opts = BridgeOptions {
        face,
        ..BridgeOptions::default()
    };
    fly(Bridge::new(scenario, profile, &opts), session)
}

fn kinds(r: &LoopRun) -> Vec<&'static str> {
    r.events.iter().map(|e| e.event).collect()
}

#[test]
fn arduplane_sitl_plane_from_190_m_lands_on_the_strip() {
    let r = run(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        "params/arduplane-sitl.toml",
        FaceKind::ArduPlane,
        &[],
    );
    println!("{:#?}", r.report);
    println!("{:?}", kinds(&r));
    println!("{:?}", r.face);
    println!("{:?}", r.mode_log);
    assert_eq!(r.report.outcome, Outcome::Landed, "{:#?}", r.report);
}

#[test]
fn px4_sih_thrust_cut_is_flown_through_offboard() {
    let r = run(
        "params/scenarios/px4-sih-loiter-400m.toml",
        "params/px4-sitl.toml",
        FaceKind::Px4,
        &[],
    );
    println!("{:#?}", r.report);
    println!("{:?}", kinds(&r));
    println!("{:?}", r.face);
    println!("{:?}", r.mode_log);
    for e in r.events.iter().filter(|e| e.event != "replanned") {
        println!("{}", serde_json::to_string(e).unwrap());
    }
    assert_eq!(r.report.outcome, Outcome::Landed, "{:#?}", r.report);
}
