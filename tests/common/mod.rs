//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use masc::link::{ComponentAddr, ComponentId, Frame, MavMessage, SystemId};
use masc::params::DaemonParams;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::MavlinkVersion;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn params() -> DaemonParams {
    DaemonParams::load_with_env(&root().join("params/masc.toml"), &[], std::iter::empty())
        .expect("shipped params")
}

pub fn from(system: u8, component: u8, message: MavMessage) -> Frame {
    Frame {
        version: MavlinkVersion::V2,
        sequence: 0,
        source: ComponentAddr {
            system: SystemId(system),
            component: ComponentId(component),
        },
        signed: false,
        raw: Vec::new(),
        message,
        from: None,
    }
}

pub fn heartbeat(autopilot: MavAutopilot, custom_mode: u32, armed: bool) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot,
        base_mode: if armed {
            MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        } else {
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        },
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Python with pymavlink: `.venv/bin/python` (made by scripts/test.sh and
/// .ci/run) or the interpreter named by MASC_PYTHON.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("MASC_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = root().join(".venv/bin/python");
    assert!(
        venv.exists(),
        "no Python with pymavlink: run scripts/test.sh (it makes .venv) or set MASC_PYTHON"
    );
    venv
}

pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// SIGTERM, then wait up to 10 s: masc hands back, writes its last snapshot
/// and exits cleanly.
pub fn terminate(child: &mut Child) {
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            assert!(status.success(), "masc exited with {status}");
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    panic!("masc did not stop on SIGTERM");
}

/// Starts `masc run --params PARAMS --connect udpin:127.0.0.1:PORT ARGS…`
/// (output discarded) and waits, up to 5 s, until it holds the port: a
/// peer that sends earlier is not heard. The probe bind can beat masc to
/// the port for an instant; masc retries a failed bind (`link::transport`).
pub fn spawn_masc_udpin(params: &std::path::Path, port: u16, args: &[&std::ffi::OsStr]) -> Child {
    let child = Command::new(env!("CARGO_BIN_EXE_masc"))
        .args(["run", "--params"])
        .arg(params)
        .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start masc");
    let bound_by = Instant::now() + Duration::from_secs(5);
    while std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok() && Instant::now() < bound_by {
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// The lines of a JSON-lines file (masc's events), each parsed; none when
/// the file was never written.
pub fn read_jsonl(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).expect("a line of JSON"))
        .collect()
}
