//! The monitor on a real flight model: JSBSim's Cessna 172P, engine running
//! and failing (tests/data/jsbsim, made by scripts/jsbsim_fixtures.py).

mod common;

use masc::monitor::{EngineExpectation, Health, Monitor, MonitorInput};
use masc::params::AircraftProfile;

/// Mixture cut / throttle chop time in every fixture.
const EVENT_S: f64 = 10.0;

fn rows(name: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(
        common::root()
            .join("tests/data/jsbsim")
            .join(format!("{name}.csv")),
    )
    .unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect()
}

/// Runs the monitor over a fixture; `with_rpm` false drops the RPM column.
/// Returns the time of Failed, if declared.
fn declared(name: &str, with_rpm: bool) -> Option<f64> {
    let p = common::params();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let mut m = Monitor::new(p.monitor.clone(), EngineExpectation::from_profile(&profile));
    let mut failed = None;
    for r in rows(name) {
        let inp = MonitorInput {
            t_s: r[0],
            rpm: with_rpm.then_some(r[1]),
            throttle_frac: Some(r[2]),
            accel_x_mps2: Some(r[3]),
            airspeed_mps: Some(r[4]),
            armed: true,
            on_ground: false,
            height_agl_m: Some(r[5]),
            // Flown over sea-level ground: the height is the altitude.
            altitude_msl_m: Some(r[5]),
        };
        if let Some(tr) = m.update(&inp) {
            if tr.to == Health::Failed && failed.is_none() {
                failed = Some(tr.t_s);
            }
        }
    }
    failed
}

#[test]
fn jsbsim_mixture_cut_is_declared_within_a_second_with_rpm() {
    for name in ["c172-mixture-cut", "c172-mixture-cut-full-throttle"] {
        let t = declared(name, true).unwrap_or_else(|| panic!("{name}: not declared"));
        let latency = t - EVENT_S;
        println!("{name}: detection latency with RPM {latency:.2} s");
        assert!((0.0..=1.0).contains(&latency), "{name}: {latency} s");
    }
}

#[test]
fn jsbsim_mixture_cut_is_declared_within_three_seconds_without_rpm() {
    for name in ["c172-mixture-cut", "c172-mixture-cut-full-throttle"] {
        let t = declared(name, false).unwrap_or_else(|| panic!("{name}: not declared"));
        let latency = t - EVENT_S;
        println!("{name}: detection latency without RPM {latency:.2} s");
        assert!((0.0..=3.0).contains(&latency), "{name}: {latency} s");
    }
}

#[test]
fn jsbsim_cruise_and_throttle_chop_are_not_failures() {
    for name in ["c172-cruise", "c172-throttle-chop"] {
        for with_rpm in [true, false] {
            assert_eq!(declared(name, with_rpm), None, "{name} (rpm: {with_rpm})");
        }
    }
}
