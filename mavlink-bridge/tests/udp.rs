//! The two programs as a user runs them: `masc run` and `mavlink-bridge
//! --sim builtin` as separate processes over loopback UDP.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::Value;

mod common;

use common::root;

/// `masc`, built beside this test's binary by `cargo test --workspace`.
fn masc_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(Path::parent).unwrap();
    let bin = dir.join("masc");
    assert!(
        bin.exists(),
        "{} missing: build the workspace (cargo build --workspace)",
        bin.display()
    );
    bin
}

fn terminate(child: &mut Child) -> std::process::ExitStatus {
    mavlink_bridge::terminate(child, Duration::from_secs(10)).expect("masc stops on SIGTERM")
}

struct Flown {
    report: Value,
    events: Vec<Value>,
    bridge_stderr: String,
    tlog_dir: PathBuf,
    /// The daemon's last snapshot (written as it stops).
    snapshot: Value,
    /// The daemon's peak resident memory, kB (VmHWM, read before it stops).
    masc_peak_rss_kb: u64,
    /// The bridge's `--flight-log` CSV.
    flight_log: String,
}

/// Something that talks to the daemon's port while the bridge flies; it
/// gets the port and stops when the flag is set.
type Intruder = fn(u16, &std::sync::atomic::AtomicBool);

fn fly(scenario: &str, params: &str, face: &str, speedup: f64) -> Flown {
    fly_sim(scenario, params, face, speedup, "builtin")
}

fn fly_sim(scenario: &str, params: &str, face: &str, speedup: f64, sim: &str) -> Flown {
    fly_sim_with(scenario, params, face, speedup, sim, None, &[])
}

fn fly_sim_with(
    scenario: &str,
    params: &str,
    face: &str,
    speedup: f64,
    sim: &str,
    intruder: Option<Intruder>,
    bridge_args: &[&str],
) -> Flown {
    // One directory per flight: `cargo test` runs the tests as threads of
    // one process, so the process id alone is shared.
    let stem = Path::new(scenario).file_stem().unwrap().to_string_lossy();
    // The speedup too: the every-run and the ignored paper tests fly the
    // same scenarios, at once under `cargo test -- --include-ignored`.
    let dir = std::env::temp_dir().join(format!(
        "masc-udp-{sim}-{face}-{stem}-{speedup}x-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let events = dir.join("events.jsonl");
    let report = dir.join("report.json");
    let _ = std::fs::remove_file(&events);
    let _ = std::fs::remove_file(&report);
    let port = mavlink_bridge::free_udp_port().unwrap();
    let scenario = root().join(scenario);
    let mut masc = Command::new(masc_bin())
        .args(["run", "--params"])
        .arg(root().join(params))
        .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
        .arg("--sites")
        .arg(&scenario)
        .arg("--events")
        .arg(&events)
        .arg("--tlog-dir")
        .arg(dir.join("tlog"))
        .arg("--snapshot")
        .arg(dir.join("snapshot.json"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let intruding = intruder.map(|f| {
        let stop = std::sync::Arc::clone(&stop);
        std::thread::spawn(move || f(port, &stop))
    });
    let bridge = Command::new(env!("CARGO_BIN_EXE_mavlink-bridge"))
        .args(["--sim", sim, "--face", face, "--scenario"])
        .arg(&scenario)
        .args(["--mavlink", &format!("udpout:127.0.0.1:{port}")])
        .args(["--speedup", &speedup.to_string()])
        .args(bridge_args)
        .arg("--report")
        .arg(&report)
        .arg("--flight-log")
        .arg(dir.join("flight.csv"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    if let Some(h) = intruding {
        h.join().unwrap();
    }
    let masc_peak_rss_kb = mavlink_bridge::proc_status_kb(masc.id(), "VmHWM:");
    let status = terminate(&mut masc);
    let bridge_stderr = String::from_utf8_lossy(&bridge.stderr).to_string();
    assert!(bridge.status.success(), "bridge failed:\n{bridge_stderr}");
    assert!(status.success(), "masc exited with {status}");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let events = std::fs::read_to_string(&events)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let snapshot =
        serde_json::from_str(&std::fs::read_to_string(dir.join("snapshot.json")).unwrap()).unwrap();
    Flown {
        report,
        events,
        bridge_stderr,
        tlog_dir: dir.join("tlog"),
        snapshot,
        masc_peak_rss_kb,
        flight_log: std::fs::read_to_string(dir.join("flight.csv")).unwrap_or_default(),
    }
}

fn kinds(f: &Flown) -> Vec<String> {
    f.events
        .iter()
        .map(|e| e["event"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn arduplane_face_over_udp_takes_over_and_lands() {
    let f = fly(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        "params/arduplane-sitl.toml",
        "ardupilot",
        10.0,
    );
    let k = kinds(&f);
    assert_eq!(
        f.report["outcome"], "landed",
        "{:#}\n{k:?}\n{}",
        f.report, f.bridge_stderr
    );
    assert_eq!(f.report["site"], "strip");
    for kind in [
        "connected",
        "engine_failure",
        "site_selected",
        "takeover",
        "phase",
        "landed",
    ] {
        assert!(k.iter().any(|x| x == kind), "{kind} missing from {k:?}");
    }
    // The daemon's plan ran off its loop: the stream never paused for it.
    let landed = f.events.iter().find(|e| e["event"] == "landed").unwrap();
    assert!(
        landed["max_target_gap_s"].as_f64().unwrap() < 0.5,
        "{landed}"
    );
    // The flight log of the whole closed loop, read back by pymavlink frame
    // for frame: the same frames, in the same order, with the same stamps.
    let ours = masc_reads(&f.tlog_dir);
    let theirs = pymavlink_reads(&f.tlog_dir);
    assert!(ours.len() > 5000, "{} frames", ours.len());
    assert_eq!(ours.len(), theirs.len());
    for (a, b) in ours.iter().zip(&theirs) {
        assert_eq!((a.1, a.2, a.3), (b.1, b.2, b.3));
        assert!(a.0.abs_diff(b.0) <= 1, "{a:?} {b:?}");
    }
    // Both directions are in it: the daemon's targets and the autopilot's telemetry.
    assert!(ours.iter().any(|x| x.1 == 82 && x.2 == 1 && x.3 == 191));
    assert!(ours.iter().any(|x| x.1 == 30 && x.2 == 1 && x.3 == 1));
}

/// (timestamp µs, message id, source system, source component) of every
/// frame, as pymavlink's own tlog reader sees the files of `dir`.
fn pymavlink_reads(dir: &Path) -> Vec<(u64, u32, u8, u8)> {
    let script = r#"
import glob, json, os, sys
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
out = []
for f in sorted(glob.glob(sys.argv[1] + "/*.tlog")):
    m = mavutil.mavlink_connection(f, dialect="ardupilotmega")
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        if msg.get_type() == "BAD_DATA":
            out.append([0, -1, 0, 0])
            continue
        out.append([round(msg._timestamp * 1e6), msg.get_msgId(), msg.get_srcSystem(), msg.get_srcComponent()])
print(json.dumps(out))
"#;
    // The same interpreter the JSBSim helper uses (.venv has pymavlink too).
    let out = Command::new(mavlink_bridge::python(None))
        .args(["-c", script])
        .arg(dir)
        .output()
        .expect("python with pymavlink");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Vec<(u64, i64, u8, u8)> = serde_json::from_slice(&out.stdout).unwrap();
    v.into_iter()
        .map(|(t, id, s, c)| {
            assert!(id >= 0, "pymavlink could not decode a frame masc logged");
            (t, id as u32, s, c)
        })
        .collect()
}

/// The same, read by masc's own reader.
fn masc_reads(dir: &Path) -> Vec<(u64, u32, u8, u8)> {
    use mavlink::Message;
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        for r in masc::link::tlog::TlogReader::new(&bytes) {
            out.push((
                r.wall_us,
                r.frame.message.message_id(),
                r.frame.source.system.0,
                r.frame.source.component.0,
            ));
        }
    }
    out
}

#[test]
fn px4_face_over_udp_takes_offboard_and_lands() {
    let f = fly(
        "params/scenarios/px4-sih-loiter-400m.toml",
        "params/px4-sitl.toml",
        "px4",
        10.0,
    );
    let k = kinds(&f);
    assert_eq!(
        f.report["outcome"], "landed",
        "{:#}\n{k:?}\n{}",
        f.report, f.bridge_stderr
    );
    assert!(k.iter().any(|x| x == "takeover"), "{k:?}");
    // The bridge's flight log: 10 Hz from the start to the touchdown, the
    // OFFBOARD part with the daemon's attitude targets in it.
    let mut lines = f.flight_log.lines();
    assert_eq!(lines.next(), Some(mavlink_bridge::flightlog::CSV_HEADER));
    let col = |name: &str| mavlink_bridge::flightlog::column(name).unwrap();
    let (mode, pitch_sp, pitch_demand) = (col("mode"), col("pitch_sp_deg"), col("pitch_demand"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let t_end: f64 = rows.last().unwrap()[0].parse().unwrap();
    let touchdown = f.report["touchdown"]["t_s"].as_f64().unwrap();
    assert!((t_end - touchdown).abs() <= 0.1, "{t_end} vs {touchdown}");
    assert!(rows.len() as f64 >= 9.0 * t_end, "{} rows", rows.len());
    assert!(rows.iter().any(|r| r[mode] == "OFFBOARD"
        && r[pitch_demand] == "attitude"
        && !r[pitch_sp].is_empty()));
}

#[test]
fn masc_demo_flies_end_to_end_and_draws_the_tracks() {
    let dir = std::env::temp_dir().join(format!("masc-demo-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("landing.svg");
    let _ = std::fs::remove_file(&svg);
    let out = Command::new(masc_bin())
        .current_dir(root())
        .args([
            "demo",
            "--params",
            "params/arduplane-sitl.toml",
            "--scenario",
            "params/scenarios/arduplane-sitl-loiter-120m.toml",
            "--speedup",
            "20",
            "--svg",
        ])
        .arg(&svg)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for line in [
        "ENGINE FAILURE declared",
        "in control: \"GUIDED\"",
        "phase \"approach\"",
        "report (bridge truth): landed on strip",
    ] {
        assert!(stdout.contains(line), "{line} missing:\n{stdout}");
    }
    let drawn = std::fs::read_to_string(&svg).unwrap();
    assert!(
        drawn.contains("<svg") && drawn.contains("flown (bridge truth"),
        "{} bytes",
        drawn.len()
    );
}

/// The report's schema (../shared/INTERFACES.md): every field, its type, its
/// allowed values.
fn check_report_schema(r: &Value) {
    let obj = r.as_object().expect("an object");
    for key in [
        "scenario",
        "backend",
        "outcome",
        "site",
        "failure_t_s",
        "touchdown",
        "min_airspeed_mps",
        "max_bank_deg",
        "max_pitch_deg",
        "min_pitch_deg",
    ] {
        assert!(obj.contains_key(key), "{key} missing: {r:#}");
    }
    assert!(r["scenario"].is_string() && r["backend"].is_string());
    assert!(["landed", "crashed", "timeout"].contains(&r["outcome"].as_str().unwrap()));
    assert!(r["site"].is_null() || r["site"].is_string());
    for key in [
        "failure_t_s",
        "min_airspeed_mps",
        "max_bank_deg",
        "max_pitch_deg",
        "min_pitch_deg",
    ] {
        assert!(
            r[key].as_f64().is_some_and(f64::is_finite),
            "{key}: {}",
            r[key]
        );
    }
    match &r["touchdown"] {
        Value::Null => assert_eq!(r["outcome"], "timeout"),
        td => {
            for key in [
                "t_s",
                "along_m",
                "cross_m",
                "heading_err_deg",
                "sink_mps",
                "airspeed_mps",
                "bank_deg",
            ] {
                assert!(
                    td[key].as_f64().is_some_and(f64::is_finite),
                    "touchdown.{key}: {td}"
                );
            }
        }
    }
}

/// The site the daemon meant to land on (the last switch's, else the one
/// chosen at the failure), from its events file.
fn intended_site(f: &Flown) -> Option<&str> {
    let switch = f
        .events
        .iter()
        .rev()
        .find(|e| e["event"] == "site_switched");
    match switch {
        Some(e) => e["to"].as_str(),
        None => f.events.iter().find(|e| e["event"] == "site_selected")?["site"].as_str(),
    }
}

// The paper's eleven scenarios fly in process, in lockstep, in every run
// (`jsbsim.rs`, the same criteria and prediction goal). Over UDP each
// flight is paced by the wall clock (90–120 s at 8×, 120–160 s at 6×), so
// every run flies three of them, the ones that ask most of the two-process
// path, and all eleven are a command of their own (the README's quick
// start):
//
//     cargo nextest run -p mavlink-bridge --test udp --run-ignored only

/// Over UDP in every run: the paper's trial 3 (the lowest airspeed margin of
/// Table 1 over UDP, 1.07 × stall when the machine was overloaded) and
/// Table 3's choice among four sites, made from telemetry off the wire.
#[test]
fn jsbsim_over_udp_flies_paper_trial_3_and_the_four_sites_within_the_criteria() {
    fly_paper_over_udp(&["paper-t1-trial3", "paper-t3-"], 2, BESIDE_THE_SUITE);
}

/// Over UDP in every run: weather 4, the paper's wind with gusts and shear,
/// whose landing time is the hardest of the eleven to predict (−2.8 %).
/// A test of its own so it flies on the other core.
#[test]
fn jsbsim_over_udp_flies_paper_weather_4_within_the_criteria() {
    fly_paper_over_udp(&["paper-t2-weather4"], 1, BESIDE_THE_SUITE);
}

/// The paper's Table 1 (and Table 3's start) on JSBSim over UDP.
#[test]
#[ignore = "real time, about 9 minutes: run with --run-ignored only"]
fn jsbsim_over_udp_flies_the_paper_tables_1_and_3_within_the_criteria() {
    fly_paper_over_udp(&["paper-t1-", "paper-t3-"], 6, ON_THEIR_OWN);
}

/// The paper's Table 2 (wind, turbulence, gusts, shear) on JSBSim over UDP
/// (a test of its own so the two halves fly on both cores).
#[test]
#[ignore = "real time, about 7 minutes: run with --run-ignored only"]
fn jsbsim_over_udp_flies_the_paper_table_2_within_the_criteria() {
    fly_paper_over_udp(&["paper-t2-"], 5, ON_THEIR_OWN);
}

/// How much faster than real time the paper's flights over UDP go.
///
/// The autopilot's 3 s timeout is simulated time: at N× it is 3/N s of wall
/// time, and the daemon must never pause that long. Beside the rest of the
/// suite on 2 cores its loop was measured pausing for 0.27 s (the disk
/// writes already off it, `masc::recorder`): at 8× that is 2.2 s of the 3;
/// 6× leaves 0.5 s of wall time, and 83 ms for the 0.5 s of vehicle time
/// after which telemetry is stale. At 12× (42 ms) a full suite tripped it
/// twice in one flight, and that flight's flare came in hard.
const BESIDE_THE_SUITE: f64 = 6.0;
/// The same, when the flights have the machine to themselves
/// (`--run-ignored only`): all eleven passed at 8× (0.375 s).
const ON_THEIR_OWN: f64 = 8.0;

/// The paper's scenarios whose file names start with one of `prefixes`
/// (`count` of them) on JSBSim's c172p at `speedup` × real time, the two
/// programs as a user runs them over loopback UDP (the validation issue's
/// integration test), each
/// flight against the criteria and its landing time against the planner's
/// prediction at the failure.
fn fly_paper_over_udp(prefixes: &[&str], count: usize, speedup: f64) {
    let profile =
        masc::params::AircraftProfile::load(&root().join("params/aircraft/cessna172.toml"))
            .unwrap();
    let stall = profile.engine_out.stall_speed_mps;
    let files: Vec<PathBuf> = common::paper_scenarios()
        .into_iter()
        .filter(|f| {
            let name = f.file_name().unwrap().to_string_lossy().to_string();
            prefixes.iter().any(|p| name.starts_with(p))
        })
        .collect();
    assert_eq!(files.len(), count);
    println!("{}", common::PAPER_TABLE_HEADER);
    let mut failures = Vec::new();
    for file in files {
        let sc = masc::params::Scenario::load(&file).unwrap();
        let f = fly_sim_with(
            file.to_str().unwrap(),
            "params/masc.toml",
            "ardupilot",
            speedup,
            "jsbsim",
            None,
            // As the in-process paper test (jsbsim.rs): in JSBSim's own
            // Milspec turbulence weather 1 and 3 land short (the README).
            &["--jsbsim-turbulence", "masc"],
        );
        check_report_schema(&f.report);
        assert_eq!(f.report["backend"], "jsbsim");
        let r = &f.report;
        let td = &r["touchdown"];
        let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        let selected = f.events.iter().find(|e| e["event"] == "site_selected");
        let predicted_s = selected.map_or(f64::NAN, |e| num(&e["predicted_landing_time_s"]));
        let flown_s = num(&td["t_s"]) + mavlink_bridge::BOOT_OFFSET_S
            - selected.map_or(f64::NAN, |e| num(&e["t_s"]));
        let err_pct = 100.0 * (flown_s - predicted_s) / predicted_s;
        println!(
            "{} | {} | {:.0} | {:+.1} | {:+.1} | {:.2} | {:.2} | {:.1} | {:.0} | {:.0} | {:+.1}",
            sc.name,
            r["site"],
            num(&td["along_m"]),
            num(&td["cross_m"]),
            num(&td["heading_err_deg"]),
            num(&td["sink_mps"]),
            num(&r["min_airspeed_mps"]) / stall,
            num(&r["max_bank_deg"]),
            predicted_s,
            flown_s,
            err_pct
        );
        let site = sc
            .sites()
            .into_iter()
            .find(|s| r["site"].as_str() == Some(s.name.as_str()));
        let ok = r["outcome"] == "landed"
            && r["site"].as_str() == intended_site(&f)
            && site.is_some_and(|s| {
                (0.0..=s.length_m / 2.0).contains(&num(&td["along_m"]))
                    && num(&td["cross_m"]).abs() <= s.width_m / 4.0
            })
            && num(&td["heading_err_deg"]).abs() <= 10.0
            && num(&td["sink_mps"]) <= 2.5
            && num(&r["min_airspeed_mps"]) >= 1.1 * stall
            && num(&r["max_bank_deg"]) <= 30.0 + 1.0;
        if !ok {
            failures.push(format!("{}: {r:#}\n{}", sc.name, f.bridge_stderr));
        }
        if err_pct.is_nan() || err_pct.abs() > common::PREDICTION_TOLERANCE_PCT {
            failures.push(format!("{}: prediction {err_pct:+.1} %", sc.name));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// From other addresses, all through the glide: the autopilot's own ids
/// with a pilot's FBWA in the HEARTBEAT (believed, it would end the
/// takeover) and a position 5 km away; and a flood of noise and of valid
/// frames from 16 addresses (twice the peers the link remembers): bursts
/// of 1000 datagrams every 100 ms, as fast as this machine sends them
/// (about 2 500 a second measured here beside the two programs).
fn spoof_and_flood(port: u16, stop: &std::sync::atomic::AtomicBool) {
    use masc::link::{ComponentAddr, ComponentId, FrameEncoder, MavMessage, SystemId};
    use mavlink::dialects::ardupilotmega as m;
    let to = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let sockets: Vec<std::net::UdpSocket> = (0..16)
        .map(|_| std::net::UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    let addr = |system, component| ComponentAddr {
        system: SystemId(system),
        component: ComponentId(component),
    };
    let mut forger = FrameEncoder::new(addr(1, 1));
    let mut crowd = FrameEncoder::new(addr(7, 1));
    let mut rng: u64 = 0x2545_F491_4F6C_DD1D;
    let mut t_ms = 0u32;
    // After the daemon has heard the real autopilot (the bridge's first
    // HEARTBEAT comes at once): the first autopilot heard is the one
    // believed, which is why link.autopilot_system_id and signing exist.
    std::thread::sleep(Duration::from_millis(1000));
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        t_ms += 100;
        let fbwa = forger.encode(&MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
            custom_mode: 5,
            mavtype: m::MavType::MAV_TYPE_FIXED_WING,
            autopilot: m::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: m::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | m::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: m::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }));
        let far = forger.encode(&MavMessage::GLOBAL_POSITION_INT(
            m::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: 3_000_000_000,
                lat: -353_632_610 + 450_000,
                lon: 1_491_652_300,
                alt: 784_000,
                relative_alt: 200_000,
                ..Default::default()
            },
        ));
        let _ = sockets[0].send_to(&fbwa, to);
        let _ = sockets[0].send_to(&far, to);
        for k in 0..1000 {
            let s = &sockets[k % sockets.len()];
            if k % 2 == 0 {
                let mut noise = [0u8; 200];
                for b in noise.iter_mut() {
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    *b = rng as u8;
                }
                let _ = s.send_to(&noise, to);
            } else {
                let f = crowd.encode(&MavMessage::ATTITUDE(m::ATTITUDE_DATA {
                    time_boot_ms: t_ms,
                    roll: 1.0,
                    ..Default::default()
                }));
                let _ = s.send_to(&f, to);
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn forged_autopilot_frames_and_a_flood_from_other_addresses_change_nothing() {
    let f = fly_sim_with(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        "params/arduplane-sitl.toml",
        "ardupilot",
        4.0,
        "builtin",
        Some(spoof_and_flood),
        &[],
    );
    let k = kinds(&f);
    println!("{:#}", f.snapshot["peer"]);
    println!("{:#}", f.snapshot["link"]);
    println!("masc peak RSS {} kB", f.masc_peak_rss_kb);
    // The glide was flown to the end: the forged FBWA never handed back.
    assert_eq!(f.report["outcome"], "landed", "{:#}\n{k:?}", f.report);
    assert_eq!(f.report["site"], "strip");
    assert!(!k.iter().any(|x| x == "handed_back"), "{k:?}");
    assert!(k.iter().any(|x| x == "landed"), "{k:?}");
    let peer = &f.snapshot["peer"];
    assert!(peer["spoofed_frames"].as_u64().unwrap() > 100, "{peer}");
    assert!(peer["foreign_frames"].as_u64().unwrap() > 10_000, "{peer}");
    assert_eq!(peer["address_changes"], 0, "{peer}");
    let link = &f.snapshot["link"];
    assert!(
        link["decoder"]["bytes_skipped"].as_u64().unwrap() > 1_000_000,
        "{link}"
    );
    // Memory stays bounded under the flood (the queues are).
    assert!(f.masc_peak_rss_kb < 150_000, "{} kB", f.masc_peak_rss_kb);
}
