//! The commands the executive sends, built per autopilot. The same bits mean
//! different things to ArduPlane and PX4 (../shared/autopilots/), so every
//! builder takes the flavour and the tests pin each documented fact.

use mavlink::dialects::ardupilotmega::{
    AttitudeTargetTypemask, MavCmd, MavFrame, MavSeverity, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    NAMED_VALUE_FLOAT_DATA, SET_ATTITUDE_TARGET_DATA, STATUSTEXT_DATA,
};
use nalgebra::UnitQuaternion;

use super::frame::MavMessage;
use super::ids::ComponentAddr;
use super::peer::Flavour;
use crate::units::wrap_2pi;

/// ArduPlane's GUIDED custom mode.
pub const ARDUPLANE_GUIDED: u32 = 15;
/// PX4's OFFBOARD main mode (custom_mode = 6 << 16).
pub const PX4_MAIN_OFFBOARD: u8 = 6;

/// The SET_ATTITUDE_TARGET type_mask that commands roll and pitch only.
///
/// ArduPlane inverts the mask: with ATTITUDE_IGNORE (128) *clear* it forces
/// roll, pitch and yaw, and applies the yaw as raw rudder (mask 7 pins the
/// rudder to its stop, measured in SITL). 128 | 64 | 4 = 0xC4 forces roll and
/// pitch, leaves yaw and throttle alone. PX4 reads the bits by the spec: 7
/// (body rates ignored) follows the quaternion and takes throttle from
/// `thrust`; adding 64 would mean throttle 0 there, so it is not used.
pub fn roll_pitch_mask(flavour: Flavour) -> AttitudeTargetTypemask {
    match flavour {
        Flavour::ArduPilot => AttitudeTargetTypemask::from_bits_retain(0xC4),
        Flavour::Px4 | Flavour::Other(_) => AttitudeTargetTypemask::from_bits_retain(0x07),
    }
}

/// A roll/pitch attitude target. `heading_rad` fills the quaternion's yaw
/// (the current heading, so nothing turns if an autopilot reads it anyway);
/// `thrust` is 0: the engine is out.
pub fn attitude_target(
    flavour: Flavour,
    to: ComponentAddr,
    time_boot_ms: u32,
    roll_rad: f64,
    pitch_rad: f64,
    heading_rad: f64,
) -> MavMessage {
    let q = UnitQuaternion::from_euler_angles(roll_rad, pitch_rad, heading_rad);
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: 0.0,
        target_system: to.system.0,
        target_component: to.component.0,
        type_mask: roll_pitch_mask(flavour),
        ..Default::default()
    })
}

/// MAV_CMD_DO_SET_MODE into the autopilot's guided mode: ArduPlane GUIDED
/// (param2 15), PX4 OFFBOARD (param2 main mode 6, param3 sub mode 0).
/// `None` for autopilots whose guided mode is not known.
pub fn set_guided_mode(
    flavour: Flavour,
    to: ComponentAddr,
    confirmation: u8,
) -> Option<MavMessage> {
    let guided = match flavour {
        Flavour::ArduPilot => ARDUPLANE_GUIDED,
        Flavour::Px4 => crate::telemetry::mode::px4::custom_mode(PX4_MAIN_OFFBOARD, 0),
        Flavour::Other(_) => return None,
    };
    set_mode(flavour, to, guided, confirmation)
}

/// MAV_CMD_DO_SET_MODE back to a mode read from HEARTBEAT.custom_mode (the
/// hand-back to the mode the autopilot flew before the takeover). ArduPlane
/// takes the mode number in param2; PX4 its main mode in param2 and sub mode
/// in param3.
pub fn set_mode(
    flavour: Flavour,
    to: ComponentAddr,
    custom_mode: u32,
    confirmation: u8,
) -> Option<MavMessage> {
    let (p2, p3) = match flavour {
        Flavour::ArduPilot => (custom_mode as f32, 0.0),
        Flavour::Px4 => (
            f32::from(crate::telemetry::mode::px4::main_mode(custom_mode)),
            f32::from(crate::telemetry::mode::px4::sub_mode(custom_mode)),
        ),
        Flavour::Other(_) => return None,
    };
    Some(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: to.system.0,
        target_component: to.component.0,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        confirmation,
        // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
        param1: 1.0,
        param2: p2,
        param3: p3,
        ..Default::default()
    }))
}

/// A STATUSTEXT for the ground station. MAVLink gives it 50 bytes: longer
/// text is cut at a character boundary, never mid-character.
pub fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    let mut end = text.len().min(STATUSTEXT_MAX_BYTES);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        ..Default::default()
    })
}

/// Bytes in STATUSTEXT.text.
pub const STATUSTEXT_MAX_BYTES: usize = 50;

/// A NAMED_VALUE_FLOAT (name at most 10 characters) at vehicle time.
pub fn named_value(name: &str, value: f64, time_boot_ms: u32) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: value as f32,
        name: name[..name.len().min(10)].into(),
    })
}

/// Whether a HEARTBEAT custom_mode is the guided mode of this autopilot.
pub fn is_guided_mode(flavour: Flavour, custom_mode: u32) -> bool {
    match flavour {
        Flavour::ArduPilot => custom_mode == ARDUPLANE_GUIDED,
        Flavour::Px4 => crate::telemetry::mode::px4::main_mode(custom_mode) == PX4_MAIN_OFFBOARD,
        Flavour::Other(_) => false,
    }
}

/// ArduPlane's MAV_CMD_GUIDED_CHANGE_HEADING (as COMMAND_INT): hold a course
/// over ground (param1 0), in degrees [0, 360) (param2), with the lateral
/// acceleration limited (param3, m/s²). The second line of defence should the
/// attitude stream lapse; a forced roll wins over it while the stream flows.
pub fn change_course(to: ComponentAddr, course_rad: f64, lateral_accel_mps2: f64) -> MavMessage {
    MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        target_system: to.system.0,
        target_component: to.component.0,
        command: MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        param1: 0.0,
        param2: (wrap_2pi(course_rad).to_degrees() as f32).min(359.999),
        param3: lateral_accel_mps2.max(0.0) as f32,
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::ids::{ComponentId, SystemId};

    fn ap() -> ComponentAddr {
        ComponentAddr {
            system: SystemId(1),
            component: ComponentId(1),
        }
    }

    #[test]
    fn arduplane_gets_0xc4_and_px4_gets_7() {
        // ArduPlane: 0xC4 forces roll and pitch (never yaw as rudder), throttle untouched.
        assert_eq!(roll_pitch_mask(Flavour::ArduPilot).bits(), 0xC4);
        assert_ne!(
            roll_pitch_mask(Flavour::ArduPilot).bits() & 128,
            0,
            "ATTITUDE_IGNORE set: no forced yaw"
        );
        // PX4: attitude followed, thrust from the field; never 64 (throttle 0 there).
        assert_eq!(roll_pitch_mask(Flavour::Px4).bits(), 0x07);
    }

    #[test]
    fn the_quaternion_carries_roll_pitch_and_the_current_heading() {
        let m = attitude_target(Flavour::ArduPilot, ap(), 1234, 0.3, -0.05, 2.0);
        let MavMessage::SET_ATTITUDE_TARGET(t) = m else {
            panic!()
        };
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(t.q[0]),
            f64::from(t.q[1]),
            f64::from(t.q[2]),
            f64::from(t.q[3]),
        ));
        let (r, p, y) = q.euler_angles();
        assert!((r - 0.3).abs() < 1e-6 && (p + 0.05).abs() < 1e-6 && (y - 2.0).abs() < 1e-6);
        assert_eq!(
            (t.target_system, t.target_component, t.time_boot_ms),
            (1, 1, 1234)
        );
        assert_eq!(t.thrust, 0.0);
    }

    #[test]
    fn guided_mode_numbers() {
        let MavMessage::COMMAND_LONG(c) = set_guided_mode(Flavour::ArduPilot, ap(), 0).unwrap()
        else {
            panic!()
        };
        assert_eq!(
            (c.command, c.param1, c.param2),
            (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0)
        );
        let MavMessage::COMMAND_LONG(c) = set_guided_mode(Flavour::Px4, ap(), 2).unwrap() else {
            panic!()
        };
        assert_eq!(
            (c.param1, c.param2, c.param3, c.confirmation),
            (1.0, 6.0, 0.0, 2)
        );
        assert!(set_guided_mode(Flavour::Other(8), ap(), 0).is_none());
        assert!(is_guided_mode(Flavour::ArduPilot, 15) && !is_guided_mode(Flavour::ArduPilot, 12));
        assert!(
            is_guided_mode(Flavour::Px4, 6 << 16)
                && !is_guided_mode(Flavour::Px4, (4 << 16) | (3 << 24))
        );
    }

    #[test]
    fn hand_back_mode_numbers() {
        let MavMessage::COMMAND_LONG(c) = set_mode(Flavour::ArduPilot, ap(), 10, 0).unwrap() else {
            panic!()
        };
        assert_eq!((c.param1, c.param2), (1.0, 10.0), "ArduPlane AUTO");
        // PX4 AUTO.LOITER: main 4, sub 3.
        let MavMessage::COMMAND_LONG(c) =
            set_mode(Flavour::Px4, ap(), (4 << 16) | (3 << 24), 0).unwrap()
        else {
            panic!()
        };
        assert_eq!((c.param2, c.param3), (4.0, 3.0));
    }

    #[test]
    fn statustext_is_cut_to_fifty_bytes_on_a_character_boundary() {
        let long = "MASC: ".to_string() + &"é".repeat(40);
        let MavMessage::STATUSTEXT(t) = statustext(MavSeverity::MAV_SEVERITY_WARNING, &long) else {
            panic!()
        };
        let text = t.text.to_str().unwrap();
        assert!(text.len() <= 50 && text.len() >= 49, "{}", text.len());
        assert!(long.starts_with(text));
    }

    #[test]
    fn course_command_is_degrees_over_ground() {
        let MavMessage::COMMAND_INT(c) = change_course(ap(), -std::f64::consts::FRAC_PI_2, 3.0)
        else {
            panic!()
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING);
        assert_eq!(c.param1, 0.0, "course over ground, not heading");
        assert!((c.param2 - 270.0).abs() < 1e-3);
        assert_eq!(c.param3, 3.0);
    }

    #[test]
    fn every_command_survives_the_wire() {
        use crate::link::frame::{FrameDecoder, FrameEncoder};
        let mut enc = FrameEncoder::new(ComponentAddr {
            system: SystemId(1),
            component: ComponentId(191),
        });
        let mut dec = FrameDecoder::new();
        let msgs = [
            attitude_target(Flavour::ArduPilot, ap(), 1, 0.1, 0.0, 0.0),
            attitude_target(Flavour::Px4, ap(), 2, -0.1, 0.05, 1.0),
            set_guided_mode(Flavour::ArduPilot, ap(), 0).unwrap(),
            change_course(ap(), 1.0, 2.0),
        ];
        for m in &msgs {
            dec.push(&enc.encode(m));
            assert_eq!(dec.next_frame().map(|f| f.message).as_ref(), Some(m));
        }
    }
}
