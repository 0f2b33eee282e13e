//! Autopilot mode numbers and their names.

use crate::link::Flavour;

/// ArduPlane's custom_mode numbers that the daemon acts on.
pub mod arduplane {
    pub const MANUAL: u32 = 0;
    pub const FBWA: u32 = 5;
    pub const AUTO: u32 = 10;
    pub const RTL: u32 = 11;
    pub const LOITER: u32 = 12;
    pub const TAKEOFF: u32 = 13;
    pub const GUIDED: u32 = 15;
}

/// PX4's custom_mode packs the main mode in bits 16–23, the sub mode in 24–31.
pub mod px4 {
    pub const MAIN_POSCTL: u8 = 3;
    pub const MAIN_AUTO: u8 = 4;
    pub const MAIN_OFFBOARD: u8 = 6;

    pub fn main_mode(custom_mode: u32) -> u8 {
        ((custom_mode >> 16) & 0xFF) as u8
    }

    pub fn sub_mode(custom_mode: u32) -> u8 {
        ((custom_mode >> 24) & 0xFF) as u8
    }

    pub fn custom_mode(main: u8, sub: u8) -> u32 {
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }
}

/// A readable name for the mode, e.g. "GUIDED" or "AUTO.LOITER".
pub fn mode_name(flavour: Flavour, custom_mode: u32) -> String {
    match flavour {
        Flavour::ArduPilot => match custom_mode {
            0 => "MANUAL",
            1 => "CIRCLE",
            2 => "STABILIZE",
            3 => "TRAINING",
            4 => "ACRO",
            5 => "FBWA",
            6 => "FBWB",
            7 => "CRUISE",
            8 => "AUTOTUNE",
            10 => "AUTO",
            11 => "RTL",
            12 => "LOITER",
            13 => "TAKEOFF",
            14 => "AVOID_ADSB",
            15 => "GUIDED",
            17 => "QSTABILIZE",
            18 => "QHOVER",
            19 => "QLOITER",
            20 => "QLAND",
            21 => "QRTL",
            22 => "QAUTOTUNE",
            23 => "QACRO",
            24 => "THERMAL",
            25 => "LOITER_ALT_QLAND",
            _ => return format!("MODE_{custom_mode}"),
        }
        .to_string(),
        Flavour::Px4 => {
            let main = px4::main_mode(custom_mode);
            let sub = px4::sub_mode(custom_mode);
            match (main, sub) {
                (1, _) => "MANUAL".into(),
                (2, _) => "ALTCTL".into(),
                (3, _) => "POSCTL".into(),
                (4, s) => match s {
                    1 => "AUTO.READY".into(),
                    2 => "AUTO.TAKEOFF".into(),
                    3 => "AUTO.LOITER".into(),
                    4 => "AUTO.MISSION".into(),
                    5 => "AUTO.RTL".into(),
                    6 => "AUTO.LAND".into(),
                    _ => format!("AUTO.{s}"),
                },
                (5, _) => "ACRO".into(),
                (6, _) => "OFFBOARD".into(),
                (7, _) => "STABILIZED".into(),
                (m, s) => format!("PX4_{m}.{s}"),
            }
        }
        Flavour::Other(_) => format!("MODE_{custom_mode}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_autopilot_encoding() {
        assert_eq!(mode_name(Flavour::ArduPilot, arduplane::GUIDED), "GUIDED");
        assert_eq!(mode_name(Flavour::Px4, 0x0006_0000), "OFFBOARD");
        assert_eq!(
            mode_name(Flavour::Px4, px4::custom_mode(px4::MAIN_AUTO, 3)),
            "AUTO.LOITER"
        );
        assert_eq!(px4::custom_mode(px4::MAIN_OFFBOARD, 0), 6 << 16);
        assert_eq!(mode_name(Flavour::ArduPilot, 99), "MODE_99");
    }
}
