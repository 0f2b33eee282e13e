//! MAVProxy in the loop, as `sim_vehicle.py` runs it: the bridge playing
//! ArduPlane → a real MAVProxy process (`--master`, `--out` to the daemon) →
//! `masc run`, all over loopback UDP. MAVProxy comes from PyPI (`mavproxy`
//! in tests/requirements.txt, installed into .venv by scripts/test.sh).
//!
//! What MAVProxy does on the link that matters here (MAVProxy 1.8.75, read
//! in its source and seen in these runs): it forwards the autopilot's
//! frames to every `--out` and the daemon's frames to the autopilot; its own
//! HEARTBEAT goes to the autopilot only; the daemon's STATUSTEXT goes to the
//! autopilot and is never shown on MAVProxy's console; and every 15 s it
//! sends the autopilot REQUEST_DATA_STREAM(ALL, 4 Hz), which on ArduPilot
//! resets the intervals the daemon asked for on the same link.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use masc::params::{AircraftProfile, Scenario};
// REQUEST_DATA_STREAM is deprecated by MAVLink, and still what MAVProxy sends.
#[allow(deprecated)]
use mavlink::dialects::ardupilotmega::{
    MavDataStream, MavMessage, COMMAND_LONG_DATA, REQUEST_DATA_STREAM_DATA,
};
use mavlink_bridge::{Bridge, BridgeOptions};
use serde_json::Value;

mod common;

use common::root;

fn masc_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().and_then(Path::parent).unwrap().join("masc");
    assert!(
        bin.exists(),
        "{} missing: cargo build --workspace",
        bin.display()
    );
    bin
}

fn python() -> String {
    mavlink_bridge::python(None)
}

#[test]
#[allow(deprecated)]
fn the_arduplane_face_resets_intervals_on_request_data_stream_as_arduplane_does() {
    let sc =
        Scenario::load(&root().join("params/scenarios/arduplane-sitl-loiter-190m.toml")).unwrap();
    let profile =
        AircraftProfile::load(&root().join("params/aircraft/arduplane-sitl.toml")).unwrap();
    let mut bridge = Bridge::new(sc, profile, &BridgeOptions::default());
    let gcs = masc::link::ComponentAddr {
        system: masc::link::SystemId(255),
        component: masc::link::ComponentId(190),
    };
    let count = |bridge: &mut Bridge, id: u32, secs: f64| {
        let steps = (secs / mavlink_bridge::plant::STEP_S).round() as usize;
        (0..steps)
            .map(|_| {
                bridge
                    .step()
                    .iter()
                    .filter(|m| mavlink::Message::message_id(*m) == id)
                    .count()
            })
            .sum::<usize>()
    };
    // Given ATTITUDE asked for at 20 Hz,
    bridge.on_message(
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: 30.0,
            param2: 50_000.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        gcs,
    );
    let at_20 = count(&mut bridge, 30, 2.0);
    // when a ground station asks for all streams at 4 Hz,
    bridge.on_message(
        &MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 4,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_ALL,
            start_stop: 1,
        }),
        gcs,
    );
    let at_4 = count(&mut bridge, 30, 2.0);
    // then ATTITUDE (EXTRA1) and RAW_IMU (RAW_SENSORS) come at 4 Hz.
    assert!((39..=41).contains(&at_20), "{at_20} in 2 s at 20 Hz");
    assert!((7..=9).contains(&at_4), "{at_4} in 2 s after the reset");
    assert!((7..=9).contains(&count(&mut bridge, 27, 2.0)));
    // And a stop request for one group stops only its messages.
    bridge.on_message(
        &MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 0,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA2,
            start_stop: 0,
        }),
        gcs,
    );
    assert_eq!(count(&mut bridge, 74, 2.0), 0, "VFR_HUD (EXTRA2) stopped");
    assert!(
        count(&mut bridge, 30, 2.0) >= 7,
        "ATTITUDE (EXTRA1) still sent"
    );
}

/// The three processes of one run, with MAVProxy's console captured.
struct Loop {
    dir: PathBuf,
    masc: Child,
    mavproxy: Child,
    bridge: Child,
}

impl Loop {
    /// `masc run` on its port, MAVProxy between it and the bridge, as
    /// `sim_vehicle.py` puts it (`--master` to the autopilot, `--out` to the
    /// companion), then the bridge.
    fn start(tag: &str, scenario: &str, speedup: f64) -> Self {
        let dir = std::env::temp_dir().join(format!("masc-mavproxy-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let daemon_port = mavlink_bridge::free_udp_port().unwrap();
        let master_port = mavlink_bridge::free_udp_port().unwrap();
        let scenario = root().join(scenario);
        let masc = Command::new(masc_bin())
            .args(["run", "--params"])
            .arg(root().join("params/arduplane-sitl.toml"))
            .args(["--connect", &format!("udpin:127.0.0.1:{daemon_port}")])
            .arg("--sites")
            .arg(&scenario)
            .arg("--events")
            .arg(dir.join("events.jsonl"))
            .arg("--tlog-dir")
            .arg(dir.join("tlog"))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("masc.log")).unwrap())
            .spawn()
            .unwrap();
        let mavproxy = Command::new(python())
            .args(["-m", "MAVProxy.mavproxy"])
            .arg(format!("--master=udpin:127.0.0.1:{master_port}"))
            .arg(format!("--out=udp:127.0.0.1:{daemon_port}"))
            .arg("--no-state")
            .current_dir(&dir)
            .stdin(Stdio::piped())
            .stdout(std::fs::File::create(dir.join("mavproxy.log")).unwrap())
            .stderr(Stdio::null())
            .spawn()
            .expect("MAVProxy (pip install mavproxy into .venv: scripts/test.sh does)");
        // MAVProxy listens before the bridge sends.
        std::thread::sleep(Duration::from_millis(1500));
        let bridge = Command::new(env!("CARGO_BIN_EXE_mavlink-bridge"))
            .args(["--sim", "builtin", "--face", "ardupilot", "--scenario"])
            .arg(&scenario)
            .args(["--mavlink", &format!("udpout:127.0.0.1:{master_port}")])
            .args(["--speedup", &speedup.to_string()])
            .arg("--report")
            .arg(dir.join("report.json"))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("bridge.log")).unwrap())
            .spawn()
            .unwrap();
        Self {
            dir,
            masc,
            mavproxy,
            bridge,
        }
    }

    fn events(&self) -> Vec<Value> {
        std::fs::read_to_string(self.dir.join("events.jsonl"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }

    /// Waits up to `within` for an event of `kind`.
    fn wait_for(&self, kind: &str, within: Duration) -> Option<Value> {
        let end = Instant::now() + within;
        while Instant::now() < end {
            if let Some(e) = self.events().into_iter().find(|e| e["event"] == kind) {
                return Some(e);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }

    /// Types a line at MAVProxy's prompt.
    fn type_into_mavproxy(&mut self, line: &str) {
        let stdin = self.mavproxy.stdin.as_mut().unwrap();
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
    }

    /// Stops everything: the daemon cleanly (SIGTERM), MAVProxy and the bridge.
    fn stop(mut self) -> PathBuf {
        let _ = self.bridge.kill();
        let _ = self.bridge.wait();
        mavlink_bridge::terminate(&mut self.masc, Duration::from_secs(10)).expect("masc stops");
        let _ = self.mavproxy.kill();
        let _ = self.mavproxy.wait();
        self.dir
    }
}

/// From the daemon's tlog (pymavlink's reader): who it heard, when the
/// autopilot's HEARTBEAT first showed FBWA after GUIDED, when the daemon's
/// last attitude target left, ATTITUDE's vehicle times (its `time_boot_ms`,
/// s), and how many STATUSTEXT the daemon sent.
fn read_tlog(dir: &Path) -> Value {
    let script = r#"
import glob, json, sys
from pymavlink import mavutil
heard, fbwa, guided, last_target, attitude, sent_text = {}, None, False, None, [], 0
for f in sorted(glob.glob(sys.argv[1] + '/*.tlog')):
    m = mavutil.mavlink_connection(f)
    while True:
        x = m.recv_match()
        if x is None:
            break
        src = (x.get_srcSystem(), x.get_srcComponent())
        t = x._timestamp
        if src == (1, 191):
            if x.get_type() == 'SET_ATTITUDE_TARGET':
                last_target = t
            if x.get_type() == 'STATUSTEXT':
                sent_text += 1
            continue
        key = '%d/%d' % src
        heard[key] = heard.get(key, 0) + 1
        if x.get_type() == 'HEARTBEAT' and src == (1, 1):
            if x.custom_mode == 15:
                guided = True
            if guided and x.custom_mode == 5 and fbwa is None:
                fbwa = t
        if x.get_type() == 'ATTITUDE':
            attitude.append(x.time_boot_ms / 1000.0)
print(json.dumps({'heard': heard, 'fbwa': fbwa, 'last_target': last_target, 'attitude': attitude, 'sent_text': sent_text}))
"#;
    let out = Command::new(python())
        .args(["-c", script])
        .arg(dir.join("tlog"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn log(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_default()
}

#[test]
fn behind_mavproxy_the_engine_out_glide_lands_and_only_the_autopilot_is_followed() {
    // Speed-up 2: MAVProxy's 4 Hz (vehicle time) then reads 8 Hz on the
    // daemon's wall clock, below half its 20 Hz, as it would at 1×.
    let mut run = Loop::start(
        "land",
        "params/scenarios/arduplane-sitl-loiter-120m.toml",
        2.0,
    );
    let status = {
        let end = Instant::now() + Duration::from_secs(150);
        loop {
            if let Some(s) = run.bridge.try_wait().unwrap() {
                break Some(s);
            }
            if Instant::now() > end {
                break None;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    let events = run.events();
    let dir = run.stop();
    assert!(
        status.is_some_and(|s| s.success()),
        "bridge:\n{}",
        log(&dir, "bridge.log")
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let kinds: Vec<&str> = events.iter().filter_map(|e| e["event"].as_str()).collect();
    assert_eq!(report["outcome"], "landed", "{report:#}\n{kinds:?}");
    assert_eq!(report["site"], "strip");
    // Discovery took the autopilot, 1/1, not MAVProxy (255/230).
    let connected = events.iter().find(|e| e["event"] == "connected").unwrap();
    assert_eq!(
        (
            connected["system_id"].as_u64(),
            connected["component_id"].as_u64()
        ),
        (Some(1), Some(1))
    );
    let tlog = read_tlog(&dir);
    assert!(
        tlog["heard"]
            .as_object()
            .unwrap()
            .keys()
            .all(|k| k == "1/1"),
        "heard {}",
        tlog["heard"]
    );
    // GUIDED soon after the failure (5 s into the scenario, vehicle time
    // from the 120 s boot offset).
    let failure_t_s = mavlink_bridge::BOOT_OFFSET_S + 5.0;
    let takeover = events
        .iter()
        .find(|e| e["event"] == "takeover")
        .expect("takeover");
    let delay_s = takeover["t_s"].as_f64().unwrap() - failure_t_s;
    assert!(delay_s < 1.5, "GUIDED {delay_s:.2} s after the failure");
    eprintln!("GUIDED {delay_s:.2} s after the failure, behind MAVProxy");
    // MAVProxy's stream-rate requests were noticed and undone.
    let mavproxy_log = log(&dir, "mavproxy.log");
    assert!(
        mavproxy_log.contains("Detected vehicle 1:1"),
        "{mavproxy_log}"
    );
    assert!(
        kinds.contains(&"stream_rerequested"),
        "MAVProxy's 4 Hz reset went unnoticed: {kinds:?}"
    );
    // ATTITUDE came faster than 10 Hz (gaps ≤ 100 ms of vehicle time) for
    // all but a second or two after each of MAVProxy's resets, every 15 s;
    // with one 5 s rate window for every stream (this daemon before) it was
    // slow for 36 % of the flight. Vehicle time, from the frames' own
    // `time_boot_ms`, measures the rate the autopilot was asked for: arrival
    // times on the daemon's wall clock also carried how late a loaded
    // machine scheduled MAVProxy and the daemon (16 % on CI, beside the
    // in-process JSBSim tests; by vehicle time 9 % here, idle or beside
    // three busy loops).
    let t: Vec<f64> = tlog["attitude"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    let slow_s: f64 = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|dt| *dt > 0.1 + 1e-6)
        .sum();
    let span_s = t.last().unwrap() - t.first().unwrap();
    eprintln!("ATTITUDE slower than 10 Hz (vehicle) for {slow_s:.1} of {span_s:.1} s");
    assert!(
        slow_s < 0.15 * span_s,
        "ATTITUDE slow for {slow_s:.1} of {span_s:.1} s"
    );
}

#[test]
fn mode_fbwa_typed_into_mavproxy_hands_back_within_one_telemetry_period() {
    let mut run = Loop::start(
        "fbwa",
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        1.0,
    );
    let takeover = run.wait_for("takeover", Duration::from_secs(30));
    assert!(takeover.is_some(), "no takeover: {:?}", run.events());
    std::thread::sleep(Duration::from_secs(3));
    run.type_into_mavproxy("mode FBWA");
    let back = run.wait_for("handed_back", Duration::from_secs(10));
    let dir = run.stop();
    let back =
        back.unwrap_or_else(|| panic!("no hand-back; MAVProxy:\n{}", log(&dir, "mavproxy.log")));
    assert_eq!(back["reason"]["kind"], "mode_changed");
    assert_eq!(back["reason"]["mode"], "FBWA");
    // The daemon's last target left no later than one 20 Hz period (plus
    // loopback scheduling) after the HEARTBEAT that showed FBWA arrived.
    let tlog = read_tlog(&dir);
    let fbwa = tlog["fbwa"]
        .as_f64()
        .expect("a FBWA heartbeat after GUIDED");
    let last = tlog["last_target"].as_f64().expect("targets were sent");
    assert!(
        last <= fbwa + 0.05 + 0.05,
        "last target {last:.3}, FBWA seen {fbwa:.3}"
    );
    eprintln!("last target {:.3} s after the FBWA heartbeat", last - fbwa);
    // MAVProxy showed the mode change; the daemon's STATUSTEXT never reach
    // its console (they go to the autopilot only).
    let console = log(&dir, "mavproxy.log");
    assert!(console.contains("Mode FBWA"), "{console}");
    assert!(tlog["sent_text"].as_u64().unwrap() >= 2, "the daemon spoke");
    assert!(!console.contains("MASC"), "{console}");
}
