//! The fuzz targets' seeds and every crash they ever found, replayed on
//! stable Rust through the same bodies (`masc::fuzzing`) that libFuzzer
//! drives in `fuzz/` (scripts/fuzz.sh). A regression file is a crash that
//! was fixed: it must never panic again.

use std::path::PathBuf;

fn dir(kind: &str, target: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz")
        .join(kind)
        .join(target)
}

fn replay(target: &str, body: fn(&[u8])) {
    let seeds = masc::fuzzing::replay_dir(&dir("corpus", target), body);
    assert!(seeds > 0, "the {target} target has no seed corpus");
    masc::fuzzing::replay_dir(&dir("regressions", target), body);
}

#[test]
fn frame_target_seeds_and_regressions() {
    replay("frames", masc::fuzzing::frames);
}

#[test]
fn params_file_target_seeds_and_regressions() {
    replay("params_file", masc::fuzzing::params_file);
}

#[test]
fn scenario_file_target_seeds_and_regressions() {
    replay("scenario_file", masc::fuzzing::scenario_file);
}

#[test]
fn planner_input_target_seeds_and_regressions() {
    replay("planner_input", masc::fuzzing::planner_input);
}

/// The checks are not vacuous: the recording seed reaches the executive
/// (its engine failure is declared and a plan made) and a forged command
/// is caught by `check_outgoing`.
#[test]
fn the_frame_seed_reaches_a_declared_failure_and_the_checks_can_fail() {
    let bytes = std::fs::read(dir("corpus", "frames").join("arduplane-engine-failure")).unwrap();
    let wire = masc::fuzzing::wire_bytes(&bytes);
    let params = masc::params::DaemonParams::load_with_env(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/masc.toml"),
        &[],
        std::iter::empty(),
    )
    .unwrap();
    let profile = masc::params::AircraftProfile::load(&params.aircraft_path()).unwrap();
    let mut session = masc::daemon::Session::with_aircraft(params, profile, None);
    let mut dec = masc::link::FrameDecoder::new();
    dec.push(&wire);
    let t0 = tokio::time::Instant::now();
    let mut n = 0u64;
    while let Some(f) = dec.next_frame() {
        n += 1;
        session.on_frame(f, t0 + std::time::Duration::from_millis(20 * n));
    }
    let events: Vec<&str> = session.drain_events().iter().map(|e| e.event).collect();
    assert!(events.contains(&"engine_failure"), "{events:?}");

    let mut enc = masc::link::FrameEncoder::new(masc::link::ComponentAddr {
        system: masc::link::SystemId(1),
        component: masc::link::ComponentId(191),
    });
    let bad = enc.encode(&masc::link::MavMessage::SET_ATTITUDE_TARGET(
        mavlink::dialects::ardupilotmega::SET_ATTITUDE_TARGET_DATA {
            q: [f32::NAN, 0.0, 0.0, 0.0],
            ..Default::default()
        },
    ));
    let caught = std::panic::catch_unwind(|| masc::fuzzing::check_outgoing(&[bad]));
    assert!(caught.is_err(), "a NaN attitude target must fail the check");
    let mut state = masc::telemetry::VehicleState::default();
    state.airspeed_mps = Some(masc::telemetry::state::Stamped {
        value: f64::NAN,
        t_s: 1.0,
    });
    let caught = std::panic::catch_unwind(|| masc::fuzzing::check_state(&state));
    assert!(caught.is_err(), "a NaN airspeed must fail the check");
}
