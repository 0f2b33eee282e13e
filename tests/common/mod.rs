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
