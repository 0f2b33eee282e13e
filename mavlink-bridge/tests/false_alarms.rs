//! No false alarms: engine-running JSBSim flights in rough air, flown closed
//! loop with the daemon beside the bridge, must raise nothing — no
//! `engine_failure`, no takeover, no attitude target. The flights are the
//! one that took over a healthy aircraft (issue 20) and one the no-failure
//! campaign found (`masc-campaign --no-failure`). Needs Python with jsbsim.

use masc::params::DaemonParams;
use mavlink_bridge::campaign::{face_overrides, Backend};
use mavlink_bridge::false_alarms::fly_file;
use mavlink_bridge::{FaceKind, JsbsimTurbulence};

mod common;

use common::root;

fn fly(scenario: &str, face: FaceKind) -> mavlink_bridge::false_alarms::FlightResult {
    let p = DaemonParams::load(&root().join("params/masc.toml"), &face_overrides(face)).unwrap();
    let backend = Backend::Jsbsim {
        python: mavlink_bridge::python(None),
        turbulence: JsbsimTurbulence::Milspec,
    };
    let (r, run) = fly_file(p, &root().join(scenario), &backend, face, false)
        .expect("JSBSim helper (python with jsbsim: scripts/test.sh makes .venv)");
    // The engine ran all flight, and the flight ran to its end in the air.
    assert_eq!(run.report.failure_t_s, None);
    assert_eq!(run.report.touchdown, None);
    r
}

fn assert_quiet(r: &mavlink_bridge::false_alarms::FlightResult, what: &str) {
    println!(
        "{what}: {:.0} s flown, {} engine_suspect, {} engine_failure, {} takeover",
        r.flown_s,
        r.suspects.len(),
        r.failures.len(),
        r.takeovers
    );
    assert!(r.failures.is_empty(), "{what}: {:?}", r.failures);
    assert_eq!(r.takeovers, 0, "{what}");
    assert_eq!(r.attitude_targets, 0, "{what}");
}

#[test]
fn the_rough_cruise_that_took_over_a_healthy_aircraft_raises_nothing() {
    // Given 12 minutes at 1500 m in 14 kt, 9 kt gusts and Milspec 30 %,
    // with a 45° turn, a full-throttle climb, a chop, an idle descent and
    // partial power, the engine healthy throughout,
    for face in [FaceKind::ArduPlane, FaceKind::Px4] {
        // when the daemon watches it with RPM (ArduPlane) and without (PX4),
        let r = fly("params/scenarios/no-failure/rough-cruise-1500m.toml", face);
        // then it never declares a failure and never takes control; with
        // RPM, not even a suspicion (the map predicts the RPM to 3 %).
        assert_quiet(&r, &format!("{face:?}"));
        assert!(r.flown_s >= 719.0, "{face:?}: {} s", r.flown_s);
        if face == FaceKind::ArduPlane {
            assert!(r.suspects.is_empty(), "{:?}", r.suspects);
        }
    }
}

#[test]
fn the_no_failure_campaigns_px4_descent_false_alarm_stays_fixed() {
    // Given the campaign flight whose idle descent was declared a failure
    // without RPM (seed 21, flight 0),
    let r = fly(
        "params/scenarios/no-failure/px4-descents-seed21-000.toml",
        FaceKind::Px4,
    );
    // then flown again behind the PX4 face it raises no failure.
    assert_quiet(&r, "px4 descents");
}

#[test]
fn behind_px4_a_throttle_servo_that_is_not_the_throttle_is_found_and_ignored() {
    // Given the daemon told to read the throttle from servo 3 (ArduPlane's
    // output; PX4 holds it at 1500 µs whatever the lever) — the setting
    // that gave 538 false failures on seed 21 —
    let p = DaemonParams::load(&root().join("params/masc.toml"), &[]).unwrap();
    assert_eq!(p.telemetry.throttle_servo_channel, 3);
    let backend = Backend::Jsbsim {
        python: mavlink_bridge::python(None),
        turbulence: JsbsimTurbulence::Milspec,
    };
    // when it watches that campaign flight behind the PX4 face,
    let (r, run) = fly_file(
        p,
        &root().join("params/scenarios/no-failure/px4-descents-seed21-000.toml"),
        &backend,
        FaceKind::Px4,
        false,
    )
    .expect("JSBSim helper");
    // then it finds the servo standing still while the throttle moves, says
    // so once, reads VFR_HUD.throttle instead, and raises no failure.
    let found: Vec<_> = run
        .events
        .iter()
        .filter(|e| e.event == "throttle_servo_mismatch")
        .collect();
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].detail["channel"], 3);
    assert_quiet(&r, "px4, servo 3 configured");
}
