//! A real peer: pymavlink plays an ArduPilot- or PX4-flavoured autopilot over
//! loopback UDP; `masc run` must discover it, ask for telemetry in frames
//! pymavlink decodes, and report exactly the state pymavlink sent.
//!
//! Needs Python with pymavlink: `.venv/bin/python` (made by scripts/test.sh
//! and .ci/run) or the interpreter named by MASC_PYTHON.

mod common;

use std::path::Path;
use std::process::Command;

use common::{free_udp_port, python, read_jsonl, spawn_masc_udpin, terminate};

use serde_json::Value;

struct Run {
    peer: Value,
    snapshot: Value,
    events: Vec<Value>,
    /// What pymavlink reads back from masc's flight log: (src system, src
    /// component, message type) counts.
    tlog: Value,
}

fn fly(flavour: &str, duration_s: f64, extra: &[&str], foreign: bool) -> Run {
    let dir = std::env::temp_dir().join(format!("masc-pymavlink-{flavour}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let snapshot = dir.join("snapshot.json");
    let events = dir.join("events.jsonl");
    let peer_out = dir.join("peer.json");
    let _ = std::fs::remove_file(&events);
    let port = free_udp_port();
    let tlog_dir = dir.join("tlog");
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "--snapshot".as_ref(),
        snapshot.as_os_str(),
        "--events".as_ref(),
        events.as_os_str(),
        "--tlog-dir".as_ref(),
        tlog_dir.as_os_str(),
    ];
    args.extend(extra.iter().map(std::ffi::OsStr::new));
    let mut masc = spawn_masc_udpin(&common::root().join("params/masc.toml"), port, &args);
    let mut peer_cmd = Command::new(python());
    peer_cmd
        .arg(common::root().join("tests/peers/fake_autopilot.py"))
        .args(["--flavour", flavour, "--port", &port.to_string()])
        .args(["--duration", &duration_s.to_string()])
        .arg("--out")
        .arg(&peer_out);
    if foreign {
        peer_cmd.arg("--foreign");
    }
    let status = peer_cmd.status().expect("start the pymavlink peer");
    assert!(status.success(), "pymavlink peer failed: {status}");
    terminate(&mut masc);
    let read =
        |p: &Path| -> Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let events = read_jsonl(&events);
    // The flight log, read back by pymavlink's own tlog reader.
    let script = r#"
import glob, json, sys
from pymavlink import mavutil
counts = {}
for f in sorted(glob.glob(sys.argv[1] + "/*.tlog")):
    m = mavutil.mavlink_connection(f, dialect="ardupilotmega")
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        k = "%d/%d/%s" % (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type())
        counts[k] = counts.get(k, 0) + 1
print(json.dumps(counts))
"#;
    let out = Command::new(python())
        .arg("-c")
        .arg(script)
        .arg(dir.join("tlog"))
        .output()
        .expect("pymavlink reads the tlog");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tlog: Value = serde_json::from_slice(&out.stdout).expect("counts");
    let run = Run {
        peer: read(&peer_out),
        snapshot: read(&snapshot),
        events,
        tlog,
    };
    let _ = std::fs::remove_dir_all(&dir);
    run
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol,
        "{what}: masc {a} vs sent {b} (tolerance {tol})"
    );
}

/// Checks that masc's heartbeat and interval requests decoded in pymavlink.
fn check_what_masc_sent(run: &Run, expected_streams: &[u32], forbidden: &[u32]) {
    let rx = &run.peer["received"];
    let hbs = rx["heartbeats"].as_array().unwrap();
    assert!(
        hbs.len() >= 3,
        "masc heartbeats seen by pymavlink: {}",
        hbs.len()
    );
    for hb in hbs {
        assert_eq!(hb["src"], serde_json::json!([1, 191]));
        assert_eq!(hb["type"], 18, "MAV_TYPE_ONBOARD_CONTROLLER");
        assert_eq!(hb["autopilot"], 8, "MAV_AUTOPILOT_INVALID");
        assert_eq!(hb["v2"], true, "MAVLink 2 out");
    }
    let reqs = rx["interval_requests"].as_array().unwrap();
    let ids: Vec<u32> = reqs
        .iter()
        .map(|r| r["msg_id"].as_u64().unwrap() as u32)
        .collect();
    for want in expected_streams {
        assert!(
            ids.contains(want),
            "message {want} never requested: {ids:?}"
        );
    }
    for no in forbidden {
        assert!(
            !ids.contains(no),
            "message {no} must not be requested: {ids:?}"
        );
    }
    let p = common::params().telemetry;
    for r in reqs {
        assert_eq!(r["target"], serde_json::json!([1, 1]));
        let interval_us = f(&r["interval_us"]);
        assert!(
            interval_us >= 1e6 / 40.0,
            "never above 40 Hz: {interval_us} us"
        );
        if r["msg_id"] == 30 {
            close(
                interval_us,
                1e6 / p.attitude_rate_hz,
                0.5,
                "ATTITUDE interval",
            );
        }
    }
}

/// Checks the snapshot against what pymavlink sent.
fn check_state(run: &Run, px4: bool) {
    let sent = &run.peer["sent"];
    let snap = &run.snapshot;
    assert_eq!(snap["autopilot"]["addr"]["system"], 1);
    assert_eq!(
        snap["autopilot"]["flavour"],
        if px4 { "px4" } else { "ardupilot" }
    );
    let s = &snap["state"];
    let pos = &s["position"]["value"];
    close(
        f(&pos["geodetic"]["lat_rad"]).to_degrees(),
        f(&sent["lat_e7"]) * 1e-7,
        1e-7,
        "latitude deg",
    );
    close(
        f(&pos["geodetic"]["lon_rad"]).to_degrees(),
        f(&sent["lon_e7"]) * 1e-7,
        1e-7,
        "longitude deg",
    );
    close(
        f(&pos["geodetic"]["alt_m"]),
        f(&sent["alt_mm"]) * 1e-3,
        1e-6,
        "altitude m",
    );
    close(f(&pos["height_m"]), 190.0, 1e-6, "height above home");
    let ned = pos["ned_m"]
        .as_array()
        .expect("NED once HOME_POSITION arrived");
    close(f(&ned[0]), 99.75, 0.2, "north of home m");
    let vel = s["vel_ned_mps"]["value"].as_array().unwrap();
    close(f(&vel[0]), f(&sent["vx_cms"]) / 100.0, 1e-9, "vn");
    close(f(&vel[1]), f(&sent["vy_cms"]) / 100.0, 1e-9, "ve");
    let att = &s["attitude"]["value"];
    close(f(&att["roll_rad"]), f(&sent["roll_rad"]), 1e-4, "roll");
    close(f(&att["pitch_rad"]), f(&sent["pitch_rad"]), 1e-4, "pitch");
    close(f(&att["yaw_rad"]), f(&sent["yaw_rad"]), 1e-4, "yaw");
    close(
        f(&s["airspeed_mps"]["value"]),
        f(&sent["airspeed_mps"]),
        1e-5,
        "airspeed",
    );
    close(
        f(&s["climb_mps"]["value"]),
        f(&sent["climb_mps"]),
        1e-5,
        "climb",
    );
    assert_eq!(s["landed_state"]["value"], "in_air");
    assert_eq!(s["mode"]["value"]["armed"], true);
    assert!(
        f(&s["attitude"]["age_s"]) < 0.5,
        "fresh at the end of the run"
    );
    if px4 {
        assert_eq!(s["mode"]["value"]["name"], "AUTO.LOITER");
        close(
            f(&s["accel"]["value"]["accel_body_frd_mps2"][0]),
            f(&sent["highres_xacc_mps2"]),
            1e-5,
            "xacc",
        );
        assert_eq!(s["accel"]["value"]["source"], "highres_imu");
        assert!(s["engine_rpm"].is_null(), "no RPM source on PX4 SIH");
    } else {
        assert_eq!(s["mode"]["value"]["name"], "LOITER");
        close(
            f(&s["accel"]["value"]["accel_body_frd_mps2"][0]),
            f(&sent["xacc_mg"]) * 9.806_65e-3,
            1e-9,
            "xacc",
        );
        close(
            f(&s["engine_rpm"]["value"]["rpm"]),
            f(&sent["rpm"]),
            1e-3,
            "rpm",
        );
        close(
            f(&s["wind"]["value"]["from_rad"]).to_degrees(),
            f(&sent["wind_from_deg"]),
            1e-4,
            "wind from",
        );
        close(
            f(&s["wind"]["value"]["speed_horizontal_mps"]),
            f(&sent["wind_speed_mps"]),
            1e-5,
            "wind speed",
        );
        // Throttle from SERVO3 (1480 us in 1000–2000) wins over VFR_HUD's 48 %.
        close(f(&s["throttle"]["value"]["frac"]), 0.48, 1e-9, "throttle");
        assert_eq!(s["throttle"]["value"]["source"], "servo_output");
    }
    let link = &snap["link"]["decoder"];
    assert_eq!(link["bad_crc"], 0);
    assert!(
        run.events.iter().any(|e| e["event"] == "connected"),
        "{:?}",
        run.events
    );
}

#[test]
fn ardupilot_flavoured_pymavlink_peer() {
    let run = fly("ardupilot", 4.0, &[], true);
    // ATTITUDE, GLOBAL_POSITION_INT, VFR_HUD, RAW_IMU, RPM, WIND.
    check_what_masc_sent(&run, &[30, 33, 74, 27, 226, 168], &[105]);
    check_state(&run, false);
    // The flight log holds both directions, readable by pymavlink.
    let count = |k: &str| run.tlog[k].as_u64().unwrap_or(0);
    assert!(count("1/191/HEARTBEAT") >= 3, "{}", run.tlog);
    assert!(count("1/191/COMMAND_LONG") >= 6, "{}", run.tlog);
    assert!(count("1/1/ATTITUDE") > 40, "{}", run.tlog);
    assert!(
        count("2/1/HEARTBEAT") >= 1,
        "foreign frames are logged too: {}",
        run.tlog
    );
    // The second vehicle (system 2) never reached the state.
    let foreign = run.snapshot["peer"]["foreign_frames"].as_u64().unwrap();
    assert!(foreign > 20, "system 2 frames ignored: {foreign}");
}

#[test]
fn px4_flavoured_pymavlink_peer() {
    // A short rate-check period so RAW_RPM (accepted, never sent, as on SIH)
    // is found absent within the run.
    let run = fly(
        "px4",
        6.5,
        &["--set", "telemetry.rate_check_period_s=2"],
        false,
    );
    check_what_masc_sent(&run, &[30, 33, 74, 105], &[27, 226, 168]);
    check_state(&run, true);
    assert!(
        run.events
            .iter()
            .any(|e| e["event"] == "stream_absent" && e["stream"] == "RAW_RPM"),
        "RAW_RPM reported absent: {:?}",
        run.events
    );
}
