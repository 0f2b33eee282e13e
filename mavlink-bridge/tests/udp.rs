//! The two programs as a user runs them: `masc run` and `mavlink-bridge
//! --sim builtin` as separate processes over loopback UDP.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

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

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn terminate(child: &mut Child) -> std::process::ExitStatus {
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(Some(s)) = child.try_wait() {
            return s;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    panic!("masc did not stop on SIGTERM");
}

struct Flown {
    report: Value,
    events: Vec<Value>,
    bridge_stderr: String,
}

fn fly(scenario: &str, params: &str, face: &str, speedup: f64) -> Flown {
    let dir = std::env::temp_dir().join(format!("masc-udp-{}-{}", face, std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let events = dir.join("events.jsonl");
    let report = dir.join("report.json");
    let _ = std::fs::remove_file(&events);
    let _ = std::fs::remove_file(&report);
    let port = free_udp_port();
    let scenario = root().join(scenario);
    let mut masc = Command::new(masc_bin())
        .args(["run", "--params"])
        .arg(root().join(params))
        .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
        .arg("--sites")
        .arg(&scenario)
        .arg("--events")
        .arg(&events)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let bridge = Command::new(env!("CARGO_BIN_EXE_mavlink-bridge"))
        .args(["--sim", "builtin", "--face", face, "--scenario"])
        .arg(&scenario)
        .args(["--mavlink", &format!("udpout:127.0.0.1:{port}")])
        .args(["--speedup", &speedup.to_string()])
        .arg("--report")
        .arg(&report)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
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
    Flown {
        report,
        events,
        bridge_stderr,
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
