//! Decoding into the vehicle state: unit conversions, bad values, and the
//! frames real autopilots sent (../shared/recordings, copied to tests/data).

mod common;

use masc::link::tlog::TlogReader;
use masc::link::{Flavour, MavMessage};
use masc::telemetry::state::{ImuSource, RpmSource, ThrottleSource};
use masc::telemetry::TelemetryDecoder;
use mavlink::dialects::ardupilotmega as m;

fn ardupilot() -> TelemetryDecoder {
    TelemetryDecoder::new(Flavour::ArduPilot, &common::params().telemetry)
}

fn position(t_ms: u32, lat: i32, lon: i32, alt_mm: i32) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(m::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: t_ms,
        lat,
        lon,
        alt: alt_mm,
        relative_alt: alt_mm - 584_000,
        vx: 1234,
        vy: -567,
        vz: 89,
        hdg: 9000,
    })
}

fn home() -> MavMessage {
    MavMessage::HOME_POSITION(m::HOME_POSITION_DATA {
        latitude: -353_632_610,
        longitude: 1_491_652_300,
        altitude: 584_000,
        ..Default::default()
    })
}

#[test]
fn mavlink_integer_units_become_si() {
    let mut d = ardupilot();
    d.apply(&home());
    d.apply(&position(
        10_000,
        -353_632_610 + 8993,
        1_491_652_300,
        774_000,
    ));
    let s = d.state();
    let p = s.position.expect("position").value;
    assert!((p.geodetic.lat_deg() - (-35.363_261 + 0.000_899_3)).abs() < 1e-9);
    assert!((p.geodetic.alt_m - 774.0).abs() < 1e-9);
    assert!((p.alt_rel_home_m - 190.0).abs() < 1e-9);
    // 0.0008993° of latitude is about 99.8 m north of home; 190 m up.
    let ned = p.ned_m.expect("reference from HOME_POSITION");
    assert!((ned.x - 99.75).abs() < 0.2, "{ned:?}");
    assert!(ned.y.abs() < 1e-3);
    assert!((p.height_m.unwrap() - 190.0).abs() < 1e-6);
    let v = s.vel_ned_mps.unwrap().value;
    assert_eq!((v.x, v.y, v.z), (12.34, -5.67, 0.89));
    assert_eq!(s.t_s, Some(10.0));

    d.apply(&MavMessage::VFR_HUD(m::VFR_HUD_DATA {
        airspeed: 21.5,
        groundspeed: 23.0,
        alt: 774.0,
        climb: -1.5,
        heading: 90,
        throttle: 48,
    }));
    let s = d.state();
    assert_eq!(s.airspeed_mps.unwrap().value, 21.5);
    assert_eq!(s.throttle.unwrap().value.frac, 0.48);

    // RAW_IMU and SCALED_IMU2 in milli-g.
    d.apply(&MavMessage::RAW_IMU(m::RAW_IMU_DATA {
        time_usec: 10_050_000,
        xacc: -593,
        yacc: 10,
        zacc: -1000,
        ..Default::default()
    }));
    let a = d.state().accel.unwrap();
    assert_eq!(a.value.source, ImuSource::RawImu);
    assert!((a.value.accel_body_frd_mps2.x - (-0.593 * 9.806_65)).abs() < 1e-9);
    assert!((a.t_s - 10.05).abs() < 1e-9);

    // WIND: direction it blows from; the velocity points the other way.
    d.apply(&MavMessage::WIND(m::WIND_DATA {
        direction: 90.0,
        speed: 5.0,
        speed_z: 0.0,
    }));
    let w = d.state().wind.unwrap().value;
    assert!(
        (w.vel_ned_mps.y + 5.0).abs() < 1e-9,
        "an east wind blows west: {w:?}"
    );
    assert!((w.from_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);

    // SERVO_OUTPUT_RAW on the configured throttle channel (3) wins over VFR_HUD.
    d.apply(&MavMessage::SERVO_OUTPUT_RAW(m::SERVO_OUTPUT_RAW_DATA {
        servo3_raw: 1750,
        ..Default::default()
    }));
    let th = d.state().throttle.unwrap().value;
    assert_eq!(th.source, ThrottleSource::ServoOutput);
    assert!((th.frac - 0.75).abs() < 1e-12);

    // ATTITUDE in radians.
    d.apply(&MavMessage::ATTITUDE(m::ATTITUDE_DATA {
        time_boot_ms: 10_100,
        roll: 0.5,
        pitch: -0.05,
        yaw: 3.0,
        rollspeed: 0.1,
        pitchspeed: 0.0,
        yawspeed: 0.2,
    }));
    let att = d.state().attitude.unwrap().value;
    assert!((att.roll_rad - 0.5).abs() < 1e-7 && (att.yaw_rad - 3.0).abs() < 1e-7);
    let (r, p, y) = att.q_body_to_ned.euler_angles();
    assert!((r - 0.5).abs() < 1e-6 && (p + 0.05).abs() < 1e-6 && (y - 3.0).abs() < 1e-6);
}

#[test]
fn unconfigured_rpm_is_not_a_reading_and_sources_are_recorded() {
    let mut d = ardupilot();
    d.apply(&MavMessage::RPM(m::RPM_DATA {
        rpm1: -1.0,
        rpm2: -1.0,
    }));
    assert!(d.state().engine_rpm.is_none());
    d.apply(&MavMessage::RPM(m::RPM_DATA {
        rpm1: 3283.0,
        rpm2: -1.0,
    }));
    let r = d.state().engine_rpm.unwrap().value;
    assert_eq!((r.rpm, r.source), (3283.0, RpmSource::Rpm));
    assert!(d.state().rpm_sources_seen.contains(&RpmSource::Rpm));
}

#[test]
fn nan_and_infinity_never_reach_the_state() {
    let mut d = ardupilot();
    let good = MavMessage::ATTITUDE(m::ATTITUDE_DATA {
        time_boot_ms: 1000,
        roll: 0.1,
        ..Default::default()
    });
    d.apply(&good);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        d.apply(&MavMessage::ATTITUDE(m::ATTITUDE_DATA {
            time_boot_ms: 1100,
            roll: bad,
            ..Default::default()
        }));
        d.apply(&MavMessage::VFR_HUD(m::VFR_HUD_DATA {
            airspeed: bad,
            ..Default::default()
        }));
        d.apply(&MavMessage::RPM(m::RPM_DATA {
            rpm1: bad,
            rpm2: 0.0,
        }));
        d.apply(&MavMessage::WIND(m::WIND_DATA {
            direction: bad,
            speed: 3.0,
            speed_z: 0.0,
        }));
        d.apply(&MavMessage::HIGHRES_IMU(m::HIGHRES_IMU_DATA {
            time_usec: 2_000_000,
            xacc: bad,
            fields_updated: m::HighresImuUpdatedFlags::all(),
            ..Default::default()
        }));
    }
    let s = d.state();
    assert_eq!(s.attitude.unwrap().value.roll_rad, f64::from(0.1_f32));
    assert!(
        s.airspeed_mps.is_none() && s.engine_rpm.is_none() && s.wind.is_none() && s.accel.is_none()
    );
    // 3 kinds of bad value × 4 messages whose value is NaN (RPM ∞ is out of range).
    assert!(d.stats().rejected_nonfinite >= 12, "{:?}", d.stats());
    assert!(!serde_json::to_string(&s.to_json()).unwrap().contains("NaN"));
}

#[test]
fn a_clock_that_jumps_back_is_a_reboot_and_clears_the_state() {
    let mut d = ardupilot();
    d.apply(&MavMessage::ATTITUDE(m::ATTITUDE_DATA {
        time_boot_ms: 600_000,
        ..Default::default()
    }));
    d.apply(&MavMessage::RPM(m::RPM_DATA {
        rpm1: 3000.0,
        rpm2: -1.0,
    }));
    // Given one old sample between current ones (a replay, a frame delayed
    // in a router), it is refused and nothing is cleared;
    for t_ms in [5_000, 600_050] {
        d.apply(&MavMessage::ATTITUDE(m::ATTITUDE_DATA {
            time_boot_ms: t_ms,
            ..Default::default()
        }));
    }
    assert_eq!(d.stats().reboots, 0);
    assert_eq!(d.stats().out_of_order, 1);
    assert!(d.state().engine_rpm.is_some());
    // when the clock restarts and stays restarted (8 samples, 0.4 s at
    // 20 Hz), it is a reboot.
    for k in 0..8 {
        d.apply(&MavMessage::ATTITUDE(m::ATTITUDE_DATA {
            time_boot_ms: 5_000 + k * 50,
            ..Default::default()
        }));
    }
    assert_eq!(d.stats().reboots, 1);
    assert!((d.state().t_s.unwrap() - 5.35).abs() < 1e-9);
    assert!(
        d.state().engine_rpm.is_none(),
        "nothing from before the reboot survives"
    );
}

#[test]
fn a_lower_priority_imu_is_used_only_when_the_preferred_one_is_stale() {
    let mut d = ardupilot();
    let raw = |t_us: u64, x: i16| {
        MavMessage::RAW_IMU(m::RAW_IMU_DATA {
            time_usec: t_us,
            xacc: x,
            ..Default::default()
        })
    };
    let imu2 = |t_ms: u32, x: i16| {
        MavMessage::SCALED_IMU2(m::SCALED_IMU2_DATA {
            time_boot_ms: t_ms,
            xacc: x,
            ..Default::default()
        })
    };
    d.apply(&raw(1_000_000, -100));
    d.apply(&imu2(1_020, -900));
    assert_eq!(d.state().accel.unwrap().value.source, ImuSource::RawImu);
    d.apply(&imu2(3_000, -900));
    assert_eq!(
        d.state().accel.unwrap().value.source,
        ImuSource::ScaledImu2,
        "RAW_IMU went stale"
    );
}

fn replay(path: &str) -> (Vec<masc::link::tlog::TlogRecord>, masc::link::FrameStats) {
    let bytes =
        std::fs::read(common::root().join("tests/data/recordings").join(path)).expect("recording");
    let mut reader = TlogReader::new(&bytes);
    let records: Vec<_> = reader.by_ref().collect();
    (records, reader.stats())
}

#[test]
fn every_recorded_frame_of_a_known_message_decodes() {
    // Frames pymavlink 2.4.50 reads from each file (it calls the ids 8, 380
    // and 411 of the PX4 files UNKNOWN; our newer dialect knows them).
    for (file, known) in [
        ("arduplane-sitl/engine-failure.tlog", 8561),
        ("arduplane-sitl/failure-recovery.tlog", 6596),
        ("arduplane-sitl/throttle-chop.tlog", 8586),
        ("px4-sih/throttle-limit.tlog", 10622),
        ("px4-sih/thrust-cut.tlog", 9093),
    ] {
        let (records, stats) = replay(file);
        assert_eq!(records.len(), known, "{file}: {stats:?}");
        assert_eq!(stats.bad_crc, 0, "{file}: {stats:?}");
    }
}

#[test]
fn arduplane_recording_decodes_completely_and_shows_the_failure() {
    let (records, stats) = replay("arduplane-sitl/engine-failure.tlog");
    assert!(records.len() > 5_000, "{} records", records.len());
    assert_eq!(stats.bad_crc, 0, "{stats:?}");
    let mut d = ardupilot();
    let mut rpm_before = None;
    let mut min_rpm_after = f64::INFINITY;
    let mut min_xacc_after = f64::INFINITY;
    for r in &records {
        if r.frame.source.system.0 != 1 || r.frame.source.component.0 != 1 {
            continue;
        }
        d.apply(&r.frame.message);
        let s = d.state();
        let Some(t) = s.t_s else { continue };
        if let Some(rpm) = s.engine_rpm {
            if t < 126.0 {
                rpm_before = Some(rpm.value.rpm);
            } else if t > 128.5 {
                min_rpm_after = min_rpm_after.min(rpm.value.rpm);
            }
        }
        if let (Some(a), true) = (s.accel, (126.1..127.0).contains(&t)) {
            min_xacc_after = min_xacc_after.min(a.value.accel_body_frd_mps2.x);
        }
    }
    assert!(rpm_before.unwrap() > 3000.0, "{rpm_before:?}");
    assert!(min_rpm_after < 1.0, "{min_rpm_after}");
    // RAW_IMU xacc −55 → −593 mg at the cut.
    assert!(min_xacc_after < -5.0, "{min_xacc_after}");
    assert_eq!(d.stats().rejected_nonfinite, 0);
    let s = d.state();
    // This recording holds no HOME_POSITION (it was not requested), so there
    // is no local frame: geodetic only.
    assert!(s.home.is_none() && s.position.unwrap().value.ned_m.is_none());
    assert!(s.wind.is_some() && s.landed_state.is_some());
}

#[test]
fn px4_recording_decodes_with_highres_imu_and_no_rpm() {
    let (records, stats) = replay("px4-sih/thrust-cut.tlog");
    assert!(records.len() > 5_000, "{} records", records.len());
    assert_eq!(stats.bad_crc, 0, "{stats:?}");
    let px4 = records
        .iter()
        .find_map(|r| match &r.frame.message {
            MavMessage::HEARTBEAT(hb) if hb.autopilot == m::MavAutopilot::MAV_AUTOPILOT_PX4 => {
                Some(r.frame.source)
            }
            _ => None,
        })
        .expect("a PX4 heartbeat");
    let mut d = TelemetryDecoder::new(Flavour::Px4, &common::params().telemetry);
    let mut min_xacc = f64::INFINITY;
    for r in records.iter().filter(|r| r.frame.source == px4) {
        d.apply(&r.frame.message);
        if let Some(a) = d.state().accel {
            assert_eq!(a.value.source, ImuSource::HighresImu);
            min_xacc = min_xacc.min(a.value.accel_body_frd_mps2.x);
        }
    }
    let s = d.state();
    assert!(
        s.engine_rpm.is_none() && s.rpm_sources_seen.is_empty(),
        "SIH has no RPM"
    );
    assert!(
        min_xacc < -8.0,
        "HIGHRES_IMU xacc reaches −9.6 m/s²: {min_xacc}"
    );
    assert_eq!(s.mode.as_ref().unwrap().value.name, "AUTO.LOITER");
    assert!(
        s.home.is_some() && s.position.unwrap().value.ned_m.is_some(),
        "PX4 sent HOME_POSITION"
    );
    // PX4's wind comes as WIND_COV (SIH flies in calm air: under 0.3 m/s).
    let w = s.wind.expect("the wind from WIND_COV").value;
    assert!(w.speed_horizontal_mps < 0.3, "{w:?}");
}

#[test]
fn wind_cov_is_the_airs_velocity_where_it_blows_to_and_nan_is_no_estimate() {
    let mut d = TelemetryDecoder::new(Flavour::Px4, &common::params().telemetry);
    let cov = |x: f32, y: f32| {
        MavMessage::WIND_COV(m::WIND_COV_DATA {
            time_usec: 36_732_000,
            wind_x: x,
            wind_y: y,
            var_horiz: 0.6,
            ..Default::default()
        })
    };
    // Air moving west (negative east) at 5 m/s: a wind from the east.
    d.apply(&cov(0.0, -5.0));
    let w = d.state().wind.unwrap().value;
    assert!((w.vel_ned_mps.y + 5.0).abs() < 1e-6 && w.vel_ned_mps.x.abs() < 1e-9);
    assert!((w.from_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert!((w.speed_horizontal_mps - 5.0).abs() < 1e-6);
    // PX4 sends NaN while it has no estimate: refused, the last one stays.
    d.apply(&cov(f32::NAN, f32::NAN));
    assert!((d.state().wind.unwrap().value.vel_ned_mps.y + 5.0).abs() < 1e-6);
    assert_eq!(
        d.stats().rejected_nonfinite,
        0,
        "no estimate is not a bad frame"
    );
}

#[test]
fn an_all_zero_esc_telemetry_is_no_esc_and_never_displaces_the_rpm_sensor() {
    let mut d = ardupilot();
    d.apply(&MavMessage::RPM(m::RPM_DATA {
        rpm1: 3400.0,
        rpm2: -1.0,
    }));
    d.apply(&MavMessage::ESC_TELEMETRY_1_TO_4(
        m::ESC_TELEMETRY_1_TO_4_DATA::default(),
    ));
    assert_eq!(d.state().engine_rpm.unwrap().value.rpm, 3400.0);
    assert!(!d
        .state()
        .rpm_sources_seen
        .contains(&RpmSource::EscTelemetry));
    // A real ESC reading is a lower-priority source: used only when RPM is stale.
    let esc = MavMessage::ESC_TELEMETRY_1_TO_4(m::ESC_TELEMETRY_1_TO_4_DATA {
        rpm: [3300, 0, 0, 0],
        voltage: [1200, 0, 0, 0],
        count: [5, 0, 0, 0],
        ..Default::default()
    });
    d.apply(&esc);
    assert_eq!(d.state().engine_rpm.unwrap().value.source, RpmSource::Rpm);
}

/// A position moving north at `vn_mps` from home, `t_ms` after boot, with
/// `offset_north_m` added (the glitch).
fn moving_north(t_ms: u32, vn_mps: f64, offset_north_m: f64) -> MavMessage {
    // 1e-7 degree of latitude is about 0.0111 m.
    let north_m = vn_mps * f64::from(t_ms) * 1e-3 + offset_north_m;
    MavMessage::GLOBAL_POSITION_INT(m::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: t_ms,
        lat: -353_632_610 + (north_m / 0.011_132) as i32,
        lon: 1_491_652_300,
        alt: 774_000,
        relative_alt: 190_000,
        vx: (vn_mps * 100.0) as i16,
        vy: 0,
        vz: 0,
        hdg: 0,
    })
}

#[test]
fn a_gps_glitch_is_refused_and_a_jump_that_persists_is_believed_after_the_stale_limit() {
    // Given an aircraft flying north at 30 m/s, positions at 10 Hz,
    let mut d = ardupilot();
    d.apply(&home());
    for k in 0..20 {
        d.apply(&moving_north(10_000 + k * 100, 30.0, 0.0));
    }
    let before = d.state().position.unwrap();
    assert_eq!(d.stats().rejected_jump, 0, "smooth flight is never a jump");
    d.drain_events();

    // when one position lands 200 m ahead of the prediction,
    d.apply(&moving_north(12_000, 30.0, 200.0));
    // then it is refused, the old position kept (and so left to go stale),
    assert_eq!(d.stats().rejected_jump, 1);
    assert_eq!(d.state().position.unwrap(), before);
    let events = d.drain_events();
    assert!(
        matches!(events.as_slice(), [masc::telemetry::TelemetryEvent::PositionJump { believed: false, jump_m }] if (*jump_m - 200.0).abs() < 5.0),
        "{events:?}"
    );
    // and a good position after it is taken at once.
    d.apply(&moving_north(12_100, 30.0, 0.0));
    assert_eq!(d.stats().rejected_jump, 1);
    assert!(d.state().position.unwrap().t_s > before.t_s);

    // When the jump persists (a GPS reset to a new solution),
    let stale_after_s = common::params().telemetry.stale_after_s;
    let mut t_ms = 12_200;
    while f64::from(t_ms - 12_100) * 1e-3 <= stale_after_s {
        d.apply(&moving_north(t_ms, 30.0, 500.0));
        t_ms += 100;
    }
    let refused = d.stats().rejected_jump;
    assert!(refused >= 5, "{refused}");
    d.apply(&moving_north(t_ms, 30.0, 500.0));
    // then once the last believed position is stale, the new one is believed.
    assert_eq!(d.stats().rejected_jump, refused);
    let p = d.state().position.unwrap();
    assert_eq!(p.t_s, f64::from(t_ms) * 1e-3);
    let events = d.drain_events();
    assert!(
        events.iter().any(|e| matches!(
            e,
            masc::telemetry::TelemetryEvent::PositionJump { believed: true, .. }
        )),
        "{events:?}"
    );
}

#[test]
fn statustext_is_cut_at_nul_and_cannot_forge_log_lines() {
    let mut d = ardupilot();
    let mut text = [b'A'; 50];
    text[..11].copy_from_slice(b"ok\nFAKE\x1b[2J");
    d.apply(&MavMessage::STATUSTEXT(m::STATUSTEXT_DATA {
        severity: m::MavSeverity::MAV_SEVERITY_INFO,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    }));
    let mut bad_utf8 = [0u8; 50];
    bad_utf8[..4].copy_from_slice(&[b'h', 0xFF, b'i', 0]);
    bad_utf8[5] = b'X'; // after the NUL: not part of the text
    d.apply(&MavMessage::STATUSTEXT(m::STATUSTEXT_DATA {
        severity: m::MavSeverity::MAV_SEVERITY_INFO,
        text: bad_utf8.into(),
        id: 0,
        chunk_seq: 0,
    }));
    let texts: Vec<String> = d
        .drain_events()
        .into_iter()
        .filter_map(|e| match e {
            masc::telemetry::TelemetryEvent::StatusText { text, .. } => Some(text),
            _ => None,
        })
        .collect();
    assert_eq!(texts.len(), 2);
    assert!(texts[0].starts_with("ok?FAKE?[2J"), "{:?}", texts[0]);
    assert_eq!(texts[0].chars().count(), 50);
    assert_eq!(texts[1], "h\u{FFFD}i");
}
