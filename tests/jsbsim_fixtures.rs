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

/// The steady points `mavlink-bridge/jsbsim/rpm_map.py` measured, that
/// the profile's `[engine.rpm_map]` was fitted to: (throttle, altitude m,
/// calibrated airspeed, RPM, body-x specific force).
fn map_points() -> Vec<[f64; 5]> {
    let text =
        std::fs::read_to_string(common::root().join("tests/data/jsbsim/rpm-map.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            // throttle,h_sl_m,vc_mps,vt_mps,rho_kgm3,rpm,ax_mps2
            [v[0], v[1], v[2], v[5], v[6]]
        })
        .collect()
}

#[test]
fn the_rpm_map_predicts_every_measured_point_within_its_tolerance() {
    let p = common::params();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let e = EngineExpectation::from_profile(&profile);
    let points = map_points();
    assert!(points.len() >= 200, "{}", points.len());
    let mut worst: f64 = 0.0;
    for [th, alt, v, rpm, _] in points {
        let rho = masc::model::atmosphere::density_kgm3(alt);
        let (x, tol) = e.rpm_expected(th, Some(v), Some(rho));
        let miss = (rpm - x) / x;
        worst = worst.max(miss.abs());
        assert!(
            miss.abs() <= tol + 0.005,
            "throttle {th}, {alt} m, {v} m/s: {rpm} against {x:.0} ± {:.0} %",
            100.0 * tol
        );
    }
    println!("worst miss {:.1} %", 100.0 * worst);
}

#[test]
fn a_healthy_engine_at_every_measured_point_raises_nothing() {
    // Given JSBSim's c172p held steady at each of the 240 measured points
    // (idle to full throttle, 30–58 m/s, 300–3900 m), engine healthy,
    let p = common::params();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    for with_rpm in [true, false] {
        let mut alarms = Vec::new();
        for [th, alt, v, rpm, ax] in map_points() {
            // when the monitor watches it for 20 s (20 Hz),
            let mut m = Monitor::new(p.monitor.clone(), EngineExpectation::from_profile(&profile));
            for k in 0..400 {
                let inp = MonitorInput {
                    t_s: f64::from(k) * 0.05,
                    rpm: with_rpm.then_some(rpm),
                    throttle_frac: Some(th),
                    accel_x_mps2: Some(ax),
                    airspeed_mps: Some(v),
                    armed: true,
                    on_ground: false,
                    height_agl_m: Some(alt),
                    altitude_msl_m: Some(alt),
                };
                if let Some(tr) = m.update(&inp) {
                    alarms.push((th, alt, v, tr.to));
                }
            }
        }
        // then nothing is suspected, let alone declared.
        assert!(alarms.is_empty(), "rpm {with_rpm}: {alarms:?}");
    }
}
