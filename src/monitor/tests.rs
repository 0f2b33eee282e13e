//! Scenario tests over synthetic time series that drive the vehicle clock.
//! Each series is generated from a small physical story (thrust, drag,
//! throttle, RPM), sampled at 20 Hz like the telemetry the daemon requests.

use super::*;
use crate::params::{AircraftProfile, DaemonParams};
use crate::units::G_MPS2;

fn setup() -> (MonitorParams, EngineExpectation) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = DaemonParams::load_with_env(&root.join("params/masc.toml"), &[], std::iter::empty())
        .unwrap();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    (p.monitor, EngineExpectation::from_profile(&profile))
}

/// A flight story: at each time, the throttle, the thrust fraction the engine
/// really gives, the airspeed, and extra specific force (turbulence, gusts).
struct Story<'a> {
    duration_s: f64,
    throttle: &'a dyn Fn(f64) -> f64,
    thrust_frac: &'a dyn Fn(f64) -> f64,
    airspeed: &'a dyn Fn(f64) -> f64,
    accel_extra: &'a dyn Fn(f64) -> f64,
    /// RPM as measured (after the sensor), from the true RPM.
    rpm_sensor: &'a dyn Fn(f64, f64) -> Option<f64>,
    height_agl: &'a dyn Fn(f64) -> f64,
    on_ground: &'a dyn Fn(f64) -> bool,
}

impl Default for Story<'_> {
    fn default() -> Self {
        Self {
            duration_s: 30.0,
            throttle: &|_| 0.75,
            thrust_frac: &|_| 1.0,
            airspeed: &|_| 46.3,
            accel_extra: &|_| 0.0,
            rpm_sensor: &|_, rpm| Some(rpm),
            height_agl: &|_| 1500.0,
            on_ground: &|_| false,
        }
    }
}

/// Runs the story; returns (time of Failed, transitions).
fn fly(story: &Story) -> (Option<f64>, Vec<Transition>) {
    let (cfg, e) = setup();
    let mut m = Monitor::new(cfg, e.clone());
    let mut out = Vec::new();
    let mut rpm_lag = e.rpm_at((story.throttle)(0.0)) * (story.thrust_frac)(0.0).sqrt();
    let dt = 0.05;
    let mut t = 0.0;
    while t < story.duration_s {
        let th = (story.throttle)(t);
        let k = (story.thrust_frac)(t);
        let v = (story.airspeed)(t);
        // Thrust ∝ RPM²: the RPM of a thrust fraction k is √k of the healthy
        // RPM; the propeller spins down with a 1.5 s time constant.
        let rpm_true_target = e.rpm_expected(th, Some(v), None).0 * k.sqrt();
        rpm_lag += (rpm_true_target - rpm_lag) * (1.0 - (-dt / 1.5f64).exp());
        let f = e.thrust_mps2(th) * k - e.drag_mps2(v) + (story.accel_extra)(t);
        let inp = MonitorInput {
            t_s: t,
            rpm: (story.rpm_sensor)(t, rpm_lag),
            throttle_frac: Some(th),
            accel_x_mps2: Some(f),
            airspeed_mps: Some(v),
            armed: true,
            on_ground: (story.on_ground)(t),
            height_agl_m: Some((story.height_agl)(t)),
            altitude_msl_m: None,
        };
        if let Some(tr) = m.update(&inp) {
            out.push(tr);
        }
        t += dt;
    }
    let failed = out
        .iter()
        .find(|tr| tr.to == Health::Failed)
        .map(|tr| tr.t_s);
    if let Some(t) = failed {
        // Figures for the notes: `cargo test monitor -- --nocapture`.
        println!(
            "declared at {t:.2} s (latency {:.2} s after {FAIL_AT} s)",
            t - FAIL_AT
        );
    }
    (failed, out)
}

/// Deterministic pseudo-random numbers for turbulence.
fn noise(t: f64, seed: f64) -> f64 {
    ((t * 12.9898 + seed * 78.233).sin() * 43_758.545).fract() * 2.0 - 1.0
}

const FAIL_AT: f64 = 10.0;

#[test]
fn a_clean_failure_at_cruise_power_is_declared_within_a_second() {
    // Given cruise at 75 %, when the engine stops at 10 s (the autopilot then
    // opens the throttle, as ArduPlane's TECS does), then Failed within 1 s.
    let story = Story {
        throttle: &|t| if t < FAIL_AT { 0.75 } else { 1.0 },
        thrust_frac: &|t| if t < FAIL_AT { 1.0 } else { 0.0 },
        airspeed: &|t| {
            if t < FAIL_AT {
                46.3
            } else {
                (46.3 - 1.0 * (t - FAIL_AT)).max(35.0)
            }
        },
        ..Story::default()
    };
    let (failed, trs) = fly(&story);
    let latency = failed.expect("declared") - FAIL_AT;
    assert!(latency <= 1.0, "latency {latency} s");
    let tr = trs.iter().find(|t| t.to == Health::Failed).unwrap();
    assert_eq!(tr.model, ActiveModel::EngineOut);
    assert!(tr.confidence >= 0.9, "RPM and acceleration agree: {tr:?}");
    assert!(tr.evidence.accel_low && tr.evidence.rpm_degraded);
}

#[test]
fn a_failure_at_low_throttle_is_declared() {
    let story = Story {
        throttle: &|_| 0.3,
        thrust_frac: &|t| if t < FAIL_AT { 1.0 } else { 0.0 },
        airspeed: &|_| 38.0,
        ..Story::default()
    };
    let latency = fly(&story).0.expect("declared") - FAIL_AT;
    assert!(latency <= 1.5, "latency {latency} s");
}

#[test]
fn a_partial_failure_to_30_percent_thrust_is_declared() {
    let story = Story {
        thrust_frac: &|t| if t < FAIL_AT { 1.0 } else { 0.3 },
        ..Story::default()
    };
    let (failed, trs) = fly(&story);
    assert!(failed.expect("declared") - FAIL_AT <= 2.0);
    assert!(trs
        .iter()
        .any(|t| t.to == Health::Failed && t.evidence.rpm_degraded && !t.evidence.rpm_low));
}

#[test]
fn single_rpm_dropouts_to_zero_are_not_a_failure() {
    let story = Story {
        rpm_sensor: &|t, rpm| {
            if ((t * 20.0).round() as i64) % 37 == 0 {
                Some(0.0)
            } else {
                Some(rpm)
            }
        },
        ..Story::default()
    };
    assert_eq!(fly(&story).1, vec![]);
}

#[test]
fn an_rpm_sensor_that_dies_is_a_sensor_fault_not_a_failure() {
    let (cfg, e) = setup();
    let mut m = Monitor::new(cfg, e.clone());
    let mut t = 0.0;
    while t < 30.0 {
        let inp = MonitorInput {
            t_s: t,
            rpm: (t < 10.0).then_some(e.rpm_at(0.75)),
            throttle_frac: Some(0.75),
            accel_x_mps2: Some(e.thrust_mps2(0.75) - e.drag_mps2(46.3)),
            airspeed_mps: Some(46.3),
            armed: true,
            on_ground: false,
            height_agl_m: Some(1000.0),
            altitude_msl_m: None,
        };
        assert_eq!(m.update(&inp), None, "no transition at {t}");
        t += 0.05;
    }
    let notices = m.drain_notices();
    assert!(
        matches!(
            notices.as_slice(),
            [
                SensorNotice::RpmSourceSeen { .. },
                SensorNotice::RpmSourceLost { .. }
            ]
        ),
        "{notices:?}"
    );
    assert!(!m.has_rpm_source());
}

#[test]
fn a_throttle_chop_to_idle_for_a_descent_is_not_a_failure() {
    let story = Story {
        throttle: &|t| {
            if (FAIL_AT..20.0).contains(&t) {
                0.0
            } else {
                0.75
            }
        },
        airspeed: &|t| {
            if (FAIL_AT..20.0).contains(&t) {
                (46.3 - (t - FAIL_AT)).max(38.0)
            } else {
                46.3
            }
        },
        ..Story::default()
    };
    assert_eq!(fly(&story).1, vec![]);
}

#[test]
fn a_partial_throttle_reduction_is_not_a_failure() {
    let story = Story {
        throttle: &|t| if t < FAIL_AT { 0.75 } else { 0.4 },
        airspeed: &|t| {
            if t < FAIL_AT {
                46.3
            } else {
                (46.3 - 0.8 * (t - FAIL_AT)).max(38.0)
            }
        },
        // The aircraft slows: drag falls, the thrust deficit fades.
        ..Story::default()
    };
    assert_eq!(fly(&story).1, vec![]);
}

#[test]
fn a_dive_and_pull_up_are_not_a_failure() {
    // Speed 46 → 65 m/s in the dive, back in the pull-up: drag changes a lot,
    // thrust does not.
    let story = Story {
        airspeed: &|t| {
            46.3 + 19.0 * ((t - 5.0).clamp(0.0, 20.0) * std::f64::consts::PI / 20.0).sin()
        },
        ..Story::default()
    };
    assert_eq!(fly(&story).1, vec![]);
}

#[test]
fn moderate_and_severe_turbulence_are_not_a_failure() {
    for (sigma_g, seed) in [(0.1, 1.0), (0.3, 2.0)] {
        let accel = move |t: f64| sigma_g * G_MPS2 * noise(t, seed);
        let story = Story {
            accel_extra: &accel,
            duration_s: 120.0,
            ..Story::default()
        };
        let trs = fly(&story).1;
        assert!(
            trs.iter().all(|t| t.to != Health::Failed),
            "σ {sigma_g} g: {trs:?}"
        );
    }
}

#[test]
fn a_gusty_headwind_deceleration_is_not_a_failure() {
    // A 10 kt gust on the nose: airspeed jumps, the aircraft decelerates
    // (specific force −1.5 m/s² for 3 s) while the engine is fine.
    let accel = |t: f64| {
        if (FAIL_AT..13.0).contains(&t) {
            -1.5
        } else {
            0.0
        }
    };
    let airspeed = |t: f64| {
        if (FAIL_AT..13.0).contains(&t) {
            51.0 - 1.5 * (t - FAIL_AT)
        } else {
            46.3
        }
    };
    let story = Story {
        accel_extra: &accel,
        airspeed: &airspeed,
        ..Story::default()
    };
    assert!(fly(&story).0.is_none());
}

#[test]
fn a_touchdown_and_rollout_are_not_a_failure() {
    // Engine to idle in the flare, wheels on at 20 s, rollout braking.
    let story = Story {
        throttle: &|t| if t < 15.0 { 0.3 } else { 0.0 },
        airspeed: &|t| {
            if t < 20.0 {
                30.0
            } else {
                (30.0 - 3.0 * (t - 20.0)).max(0.0)
            }
        },
        accel_extra: &|t| if t >= 20.0 { -3.0 } else { 0.0 },
        height_agl: &|t| (200.0 - 10.0 * t).max(0.0),
        on_ground: &|t| t >= 20.0,
        ..Story::default()
    };
    assert!(fly(&story).0.is_none());
}

#[test]
fn without_rpm_acceleration_alone_declares_with_longer_persistence() {
    let story = Story {
        throttle: &|t| if t < FAIL_AT { 0.75 } else { 1.0 },
        thrust_frac: &|t| if t < FAIL_AT { 1.0 } else { 0.0 },
        rpm_sensor: &|_, _| None,
        ..Story::default()
    };
    let (failed, trs) = fly(&story);
    let latency = failed.expect("declared") - FAIL_AT;
    assert!(latency <= 3.0, "latency {latency} s");
    assert!(
        latency >= 2.0,
        "the longer persistence applies: {latency} s"
    );
    let tr = trs.iter().find(|t| t.to == Health::Failed).unwrap();
    assert!(tr.evidence.accel_only && tr.confidence < 0.7);
}

#[test]
fn without_rpm_a_tecs_throttle_dip_just_before_the_failure_does_not_delay_it() {
    // Given rough air: TECS pulls the throttle from 0.85 to 0.65 in the
    // second before the engine stops (seed 3, case 62), then opens it fully,
    let story = Story {
        throttle: &|t| {
            if t < FAIL_AT - 1.0 {
                0.85
            } else if t < FAIL_AT + 0.3 {
                0.65
            } else {
                1.0
            }
        },
        thrust_frac: &|t| if t < FAIL_AT { 1.0 } else { 0.0 },
        rpm_sensor: &|_, _| None,
        ..Story::default()
    };
    // then the acceleration alone still declares within 3 s (it took 6 s
    // more while a throttle dip held the acceleration off for 6 s),
    let latency = fly(&story).0.expect("declared") - FAIL_AT;
    assert!(latency <= 3.0, "latency {latency} s");
    // and the same dip with the engine healthy raises nothing.
    let healthy = Story {
        thrust_frac: &|_| 1.0,
        ..story
    };
    assert_eq!(fly(&healthy).1, vec![]);
}

#[test]
fn never_while_disarmed_or_low() {
    let story = Story {
        thrust_frac: &|t| if t < FAIL_AT { 1.0 } else { 0.0 },
        height_agl: &|_| 5.0,
        ..Story::default()
    };
    assert!(fly(&story).0.is_none(), "in the last metres");
}

#[test]
fn a_recovery_is_seen_after_the_persistence() {
    let story = Story {
        throttle: &|t| if t < FAIL_AT { 0.75 } else { 1.0 },
        thrust_frac: &|t| {
            if (FAIL_AT..16.0).contains(&t) {
                0.0
            } else {
                1.0
            }
        },
        ..Story::default()
    };
    let trs = fly(&story).1;
    let kinds: Vec<Health> = trs.iter().map(|t| t.to).collect();
    assert!(
        kinds.contains(&Health::Failed) && kinds.last() == Some(&Health::Recovered),
        "{kinds:?}"
    );
    let rec = trs.iter().find(|t| t.to == Health::Recovered).unwrap();
    assert!(
        rec.t_s >= 16.0 + 3.0 && rec.t_s <= 16.0 + 6.0,
        "recovered at {}",
        rec.t_s
    );
}
