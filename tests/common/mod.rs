//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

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
