//! The autopilot face: what ArduPlane or PX4 would do with the daemon's
//! messages, as measured (../shared/autopilots/), and the telemetry they
//! send. It owns the mode, the message intervals, the guided/offboard
//! semantics and the autopilot's own low-level loops; the [`Plant`](crate::plant::Plant) flies.
//!
//! ArduPlane facts reproduced: GUIDED is 15; DO_SET_MODE is ACKed, SET_MODE
//! is not; intervals above 40 Hz are DENIED; SET_ATTITUDE_TARGET only in
//! GUIDED, with the inverted type_mask (bit 7 clear forces roll, pitch *and*
//! yaw as rudder; 0xC4 roll+pitch, 0xC6 roll, 0xC5 pitch); forced values
//! lapse after 3 s and Plane loiters with a −20° pitch transient;
//! GUIDED_CHANGE_HEADING FAILED outside GUIDED; the ±25° bank clamp below
//! AIRSPEED_MIN with STALL_PREVENTION.
//!
//! PX4 facts: OFFBOARD is main mode 6 and needs setpoints streaming for 1 s
//! before the switch (else TEMPORARILY_REJECTED); type_mask 7 follows the
//! quaternion and takes throttle from `thrust`, +64 means throttle 0; OFFBOARD
//! is left for POSCTL 1.5 s after the last setpoint; no RPM, no RAW_IMU; the
//! wind as WIND_COV, not WIND.

use std::collections::BTreeMap;

use masc::link::commands::STATUSTEXT_MAX_BYTES;
use masc::link::{ComponentAddr, Flavour, MavMessage};
use masc::params::scenario::{Manoeuvre, ManoeuvreKind};
use masc::telemetry::mode::{self, arduplane, px4};
use masc::units::{wrap_pi, G_MPS2};
use mavlink::dialects::ardupilotmega::*;
use nalgebra::{Quaternion, UnitQuaternion};

use crate::plant::{Demand, PitchDemand, Truth};

/// Which autopilot the face plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaceKind {
    ArduPlane,
    Px4,
}

/// The autopilot's settings that matter to the daemon (ArduPlane names).
#[derive(Debug, Clone)]
pub struct FaceConfig {
    /// AIRSPEED_MIN, m/s: the bank clamp and the floor TECS defends.
    pub airspeed_min_mps: f64,
    /// STALL_PREVENTION: the ±25° clamp below AIRSPEED_MIN.
    pub stall_prevention: bool,
    /// ROLL_LIMIT_DEG.
    pub roll_limit_rad: f64,
    /// PTCH_LIM_MIN/MAX_DEG.
    pub pitch_min_rad: f64,
    pub pitch_max_rad: f64,
    /// Cruise throttle before the failure, 0–1.
    pub cruise_throttle_frac: f64,
    pub cruise_airspeed_mps: f64,
    /// Vehicle clock at scenario start (the autopilot booted earlier), s.
    pub boot_offset_s: f64,
    /// Test hook: answer the first N requests for the guided mode DENIED.
    pub refuse_guided: u32,
    /// Test hook: ACK the guided mode ACCEPTED but never switch (a mode is
    /// only real once HEARTBEAT shows it).
    pub ack_without_switch: bool,
    /// Test hook: the pilot's RC channel 5 switch goes high (2000 µs) at
    /// this simulated time.
    pub rc5_high_at_s: Option<f64>,
}

/// ArduPlane's forced attitude lapses after this long without a target, s.
const ARDUPLANE_GUIDED_TIMEOUT_S: f64 = 3.0;
/// The transient when it does: pitch −20° for this long, s.
const LAPSE_TRANSIENT_S: f64 = 1.5;
/// PX4: setpoints must have streamed this long before OFFBOARD, s.
const PX4_OFFBOARD_PRIME_S: f64 = 1.0;
/// PX4 leaves OFFBOARD this long after the last setpoint (COM_OF_LOSS_T 1 s
/// plus the 0.4–0.9 s seen before POSCTL showed), s.
const PX4_OFFBOARD_LOSS_S: f64 = 1.5;
/// ArduPlane's scheduler: 40 Hz honoured, 50 Hz denied.
const ARDUPLANE_MAX_RATE_HZ: f64 = 40.0;
/// Streams start at 1 Hz (ArduPlane's default SRn rates; PX4 similar).
const DEFAULT_RATE_HZ: f64 = 1.0;
/// Loiter radius of the autopilot's own loiter, m.
const LOITER_RADIUS_M: f64 = 60.0;
/// How fast the autopilot moves the throttle, per s (ArduPlane's
/// THR_SLEWRATE default, 100 %/s).
const THROTTLE_SLEW_PER_S: f64 = 1.0;
/// Throttle per m/s of airspeed below the cruise speed, the face's TECS.
const TECS_THROTTLE_PER_MPS: f64 = 0.05;

/// Counters a test reads.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaceStats {
    pub attitude_targets: u64,
    /// Targets that arrived outside GUIDED/OFFBOARD (ArduPlane ignores them).
    pub targets_ignored: u64,
    /// Vehicle time the rudder was forced from the quaternion's yaw, s.
    pub rudder_forced_s: f64,
    /// Targets whose mask set "throttle ignored" on PX4 (= throttle 0).
    pub px4_throttle_zeroed: u64,
    pub max_target_gap_s: f64,
    pub forced_lapses: u64,
    pub mode_commands: u64,
    pub set_mode_messages: u64,
    pub heading_commands: u64,
    pub interval_denied: u64,
    /// REQUEST_DATA_STREAM messages (a ground station's stream rates).
    pub data_stream_requests: u64,
    pub max_bank_sp_rad: f64,
    /// Mission protocol, rally list: MISSION_REQUEST_LIST and
    /// MISSION_REQUEST_INT answered, MISSION_ACKs received.
    pub rally_list_requests: u64,
    pub rally_item_requests: u64,
    pub rally_acks: u64,
}

/// A rally point the face keeps: where it is and the ground's elevation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RallyOnBoard {
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub ground_amsl_m: f64,
}

/// (message id, MAV_DATA_STREAM group) of what the ArduPlane face streams,
/// as ArduPlane's GCS_Mavlink.cpp groups them: RAW_SENSORS 1, EXTENDED_STATUS
/// 2, RC_CHANNELS 3, POSITION 6, EXTRA1 10, EXTRA2 11, EXTRA3 12.
const ARDUPLANE_STREAM_GROUPS: [(u32, u8); 11] = [
    (27, 1),     // RAW_IMU
    (116, 1),    // SCALED_IMU2
    (1, 2),      // SYS_STATUS
    (36, 3),     // SERVO_OUTPUT_RAW
    (65, 3),     // RC_CHANNELS
    (33, 6),     // GLOBAL_POSITION_INT
    (30, 10),    // ATTITUDE
    (226, 10),   // RPM
    (11030, 10), // ESC_TELEMETRY_1_TO_4
    (74, 11),    // VFR_HUD
    (168, 12),   // WIND
];

#[derive(Debug, Clone, Copy)]
struct Stream {
    interval_s: f64,
    next_t_s: f64,
}

#[derive(Debug)]
pub struct Face {
    pub kind: FaceKind,
    cfg: FaceConfig,
    me: ComponentAddr,
    custom_mode: u32,
    streams: BTreeMap<u32, Stream>,
    next_heartbeat_t_s: f64,
    // ArduPlane GUIDED.
    forced_roll: Option<(f64, f64)>,
    forced_pitch: Option<(f64, f64)>,
    forced_yaw: bool,
    last_target_t_s: Option<f64>,
    lapse_started_t_s: Option<f64>,
    heading_target: Option<(f64, f64)>,
    loiter_center_ne_m: Option<[f64; 2]>,
    // PX4 OFFBOARD.
    px4_stream_since_t_s: Option<f64>,
    px4_setpoint: Option<(f64, f64, f64)>,
    // The aircraft's own plan before the failure.
    cruise_heading_rad: f64,
    engine_failed: bool,
    /// The throttle commanded (published and flown), 0–1.
    throttle_frac: f64,
    last_demand_t_s: Option<f64>,
    /// The scenario's manoeuvres, flown in AUTO and LOITER while the engine runs.
    manoeuvres: Vec<Manoeuvre>,
    out: Vec<MavMessage>,
    pub stats: FaceStats,
    /// Mode changes, (vehicle time, mode name), for tests.
    pub mode_log: Vec<(f64, String)>,
    home: Option<HOME_POSITION_DATA>,
    /// The rally list served through the mission protocol.
    rally: Vec<RallyOnBoard>,
    landed: bool,
}

impl Face {
    pub fn new(kind: FaceKind, cfg: FaceConfig, cruise_heading_rad: f64) -> Self {
        let custom_mode = match kind {
            FaceKind::ArduPlane => arduplane::AUTO,
            FaceKind::Px4 => px4::custom_mode(px4::MAIN_AUTO, 4), // AUTO.MISSION
        };
        let mut streams = BTreeMap::new();
        let defaults: &[u32] = match kind {
            FaceKind::ArduPlane => &[
                30,    // ATTITUDE
                33,    // GLOBAL_POSITION_INT
                74,    // VFR_HUD
                36,    // SERVO_OUTPUT_RAW
                27,    // RAW_IMU
                116,   // SCALED_IMU2
                226,   // RPM
                168,   // WIND
                1,     // SYS_STATUS
                65,    // RC_CHANNELS
                11030, // ESC_TELEMETRY_1_TO_4
            ],
            FaceKind::Px4 => &[30, 33, 74, 36, 105, 1, 242, 231],
        };
        for &id in defaults {
            streams.insert(
                id,
                Stream {
                    interval_s: 1.0 / DEFAULT_RATE_HZ,
                    next_t_s: 0.0,
                },
            );
        }
        Self {
            kind,
            me: ComponentAddr {
                system: masc::link::SystemId(1),
                component: masc::link::ComponentId(1),
            },
            custom_mode,
            streams,
            next_heartbeat_t_s: 0.0,
            forced_roll: None,
            forced_pitch: None,
            forced_yaw: false,
            last_target_t_s: None,
            lapse_started_t_s: None,
            heading_target: None,
            loiter_center_ne_m: None,
            px4_stream_since_t_s: None,
            px4_setpoint: None,
            cruise_heading_rad,
            engine_failed: false,
            throttle_frac: cfg.cruise_throttle_frac,
            last_demand_t_s: None,
            manoeuvres: Vec::new(),
            out: Vec::new(),
            stats: FaceStats::default(),
            mode_log: Vec::new(),
            home: None,
            rally: Vec::new(),
            landed: false,
            cfg,
        }
    }

    pub fn flavour(&self) -> Flavour {
        match self.kind {
            FaceKind::ArduPlane => Flavour::ArduPilot,
            FaceKind::Px4 => Flavour::Px4,
        }
    }

    pub fn addr(&self) -> ComponentAddr {
        self.me
    }

    pub fn mode_name(&self) -> String {
        mode::mode_name(self.flavour(), self.custom_mode)
    }

    pub fn custom_mode(&self) -> u32 {
        self.custom_mode
    }

    pub fn set_home(&mut self, home: HOME_POSITION_DATA) {
        self.home = Some(home);
    }

    /// The rally list the autopilot keeps (what a ground station uploaded).
    pub fn set_rally(&mut self, points: Vec<RallyOnBoard>) {
        self.rally = points;
    }

    pub fn engine_failed(&mut self) {
        // Nothing in the autopilot notices: TECS opens the throttle (at its
        // slew rate, see `demand`).
        self.engine_failed = true;
    }

    pub fn engine_restored(&mut self) {
        self.engine_failed = false;
    }

    /// The level-cruise throttle of the plant flown (its trim).
    pub fn set_cruise_throttle(&mut self, frac: f64) {
        self.cfg.cruise_throttle_frac = frac;
        self.throttle_frac = frac;
    }

    /// What the autopilot flies before any failure (the scenario's `[[manoeuvre]]`).
    pub fn set_manoeuvres(&mut self, manoeuvres: Vec<Manoeuvre>) {
        self.manoeuvres = manoeuvres;
    }

    fn manoeuvre_at(&self, t_s: f64) -> Option<Manoeuvre> {
        if self.engine_failed {
            return None;
        }
        // `t_s` is the scenario's clock, as the manoeuvres are.
        self.manoeuvres.iter().find(|m| m.active_at(t_s)).copied()
    }

    pub fn set_landed(&mut self) {
        self.landed = true;
    }

    fn guided(&self) -> bool {
        match self.kind {
            FaceKind::ArduPlane => self.custom_mode == arduplane::GUIDED,
            FaceKind::Px4 => px4::main_mode(self.custom_mode) == px4::MAIN_OFFBOARD,
        }
    }

    fn vehicle_ms(&self, t_s: f64) -> u32 {
        ((t_s + self.cfg.boot_offset_s) * 1000.0) as u32
    }

    /// The custom_mode for a mode name, if this autopilot has it.
    pub fn mode_by_name(&self, name: &str) -> Option<u32> {
        let f = self.flavour();
        match self.kind {
            FaceKind::ArduPlane => (0..32).find(|&m| mode::mode_name(f, m) == name),
            FaceKind::Px4 => (1..=8u8)
                .flat_map(|main| (0..=10u8).map(move |sub| px4::custom_mode(main, sub)))
                .find(|&m| mode::mode_name(f, m) == name),
        }
    }

    /// Changes mode (a command, a pilot, or the autopilot itself).
    pub fn change_mode(&mut self, custom_mode: u32, t_s: f64, truth: &Truth) {
        if custom_mode == self.custom_mode {
            return;
        }
        self.custom_mode = custom_mode;
        self.forced_roll = None;
        self.forced_pitch = None;
        self.forced_yaw = false;
        self.heading_target = None;
        self.lapse_started_t_s = None;
        // GUIDED and LOITER circle where the mode began.
        self.loiter_center_ne_m = Some([truth.north_m, truth.east_m]);
        let name = self.mode_name();
        self.mode_log.push((t_s, name));
    }

    fn ack(&mut self, command: MavCmd, result: MavResult, to: ComponentAddr) {
        self.out.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            target_system: to.system.0,
            target_component: to.component.0,
            ..Default::default()
        }));
    }

    fn say(&mut self, severity: MavSeverity, text: &str) {
        let end = text.len().min(STATUSTEXT_MAX_BYTES);
        self.out.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text[..end].into(),
            ..Default::default()
        }));
    }

    /// A message from the daemon (or anyone) at vehicle time `t_s`.
    pub fn on_message(&mut self, msg: &MavMessage, from: ComponentAddr, t_s: f64, truth: &Truth) {
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                self.on_command(c.command, [c.param1, c.param2, c.param3], from, t_s, truth)
            }
            MavMessage::COMMAND_INT(c) => {
                self.on_command(c.command, [c.param1, c.param2, c.param3], from, t_s, truth)
            }
            // Deprecated by MAVLink, still sent by ground stations and honoured
            // by both autopilots: a face must answer it as they do.
            #[allow(deprecated)]
            MavMessage::SET_MODE(m) => {
                self.stats.set_mode_messages += 1;
                // ArduPlane switches but sends no ACK at all (measured).
                let ok = match self.kind {
                    FaceKind::ArduPlane => {
                        !mode::mode_name(Flavour::ArduPilot, m.custom_mode).starts_with("MODE_")
                    }
                    FaceKind::Px4 => self.px4_mode_allowed(m.custom_mode, t_s),
                };
                if ok {
                    self.change_mode(m.custom_mode, t_s, truth);
                }
            }
            MavMessage::SET_ATTITUDE_TARGET(a) => self.on_attitude_target(a, t_s),
            MavMessage::MISSION_REQUEST_LIST(r) if r.target_system == self.me.system.0 => {
                self.on_mission_request_list(r.mission_type, from)
            }
            MavMessage::MISSION_REQUEST_INT(r) if r.target_system == self.me.system.0 => {
                self.on_mission_request(r.seq, r.mission_type, from)
            }
            MavMessage::MISSION_ACK(a)
                if a.target_system == self.me.system.0
                    && a.mission_type == MavMissionType::MAV_MISSION_TYPE_RALLY =>
            {
                self.stats.rally_acks += 1;
            }
            // Deprecated too, and what MAVProxy sends every 15 s (4 Hz, all
            // streams). PX4 ignores it.
            #[allow(deprecated)]
            MavMessage::REQUEST_DATA_STREAM(r) if self.kind == FaceKind::ArduPlane => self
                .on_request_data_stream(
                    r.req_stream_id as u8,
                    r.req_message_rate,
                    r.start_stop,
                    t_s,
                ),
            _ => {}
        }
    }

    /// The mission protocol's download, answered to the requester: the
    /// count of the list asked for (the rally list; no mission or fence is
    /// kept here, so those count 0).
    fn on_mission_request_list(&mut self, mission_type: MavMissionType, from: ComponentAddr) {
        let rally = mission_type == MavMissionType::MAV_MISSION_TYPE_RALLY;
        if rally {
            self.stats.rally_list_requests += 1;
        }
        self.out.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            // A scenario's list is far shorter than u16::MAX (ArduPilot keeps 255 at most).
            count: if rally {
                u16::try_from(self.rally.len()).unwrap_or(u16::MAX)
            } else {
                0
            },
            target_system: from.system.0,
            target_component: from.component.0,
            mission_type,
            opaque_id: 0,
        }));
    }

    /// One item of the rally list, in the frame the autopilot keeps it in:
    /// ArduPlane answers MAV_FRAME_GLOBAL_RELATIVE_ALT with whole metres
    /// above home (AP_Rally stores an int16; MissionItemProtocol_Rally);
    /// PX4 keeps the frame a ground station uploaded, here MAV_FRAME_GLOBAL
    /// (above mean sea level). A sequence beyond the list is answered
    /// MAV_MISSION_INVALID_SEQUENCE, as both do.
    fn on_mission_request(&mut self, seq: u16, mission_type: MavMissionType, from: ComponentAddr) {
        let point = (mission_type == MavMissionType::MAV_MISSION_TYPE_RALLY)
            .then(|| self.rally.get(usize::from(seq)))
            .flatten()
            .copied();
        let Some(p) = point else {
            self.out.push(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: from.system.0,
                target_component: from.component.0,
                mavtype: MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                mission_type,
                opaque_id: 0,
            }));
            return;
        };
        self.stats.rally_item_requests += 1;
        // The bridge sets home before it flies (`Bridge::new`).
        let home_amsl_m = self
            .home
            .as_ref()
            .map_or(0.0, |h| f64::from(h.altitude) * 1e-3);
        let (frame, z) = match self.kind {
            FaceKind::ArduPlane => (
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                (p.ground_amsl_m - home_amsl_m).round() as f32,
            ),
            FaceKind::Px4 => (MavFrame::MAV_FRAME_GLOBAL, p.ground_amsl_m as f32),
        };
        self.out
            .push(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq,
                x: p.lat_e7,
                y: p.lon_e7,
                z,
                command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
                frame,
                target_system: from.system.0,
                target_component: from.component.0,
                mission_type,
                autocontinue: 0,
                current: 0,
                ..Default::default()
            }));
    }

    /// As ArduPlane's GCS_MAVLINK::handle_request_data_stream: the rate of a
    /// stream group (or of all, id 0) is set, and the interval of every
    /// message in it is reset to that rate — whatever SET_MESSAGE_INTERVAL
    /// asked for before (0 Hz, or start_stop 0, stops them).
    fn on_request_data_stream(&mut self, group: u8, rate_hz: u16, start_stop: u8, t_s: f64) {
        self.stats.data_stream_requests += 1;
        let rate_hz = match start_stop {
            0 => 0.0,
            1 => f64::from(rate_hz),
            _ => return,
        };
        for (id, g) in ARDUPLANE_STREAM_GROUPS {
            if group != 0 && group != g {
                continue;
            }
            if rate_hz > 0.0 {
                self.streams.insert(
                    id,
                    Stream {
                        interval_s: 1.0 / rate_hz.min(ARDUPLANE_MAX_RATE_HZ),
                        next_t_s: t_s,
                    },
                );
            } else {
                self.streams.remove(&id);
            }
        }
    }

    fn px4_mode_allowed(&self, custom_mode: u32, t_s: f64) -> bool {
        if px4::main_mode(custom_mode) != px4::MAIN_OFFBOARD {
            return true;
        }
        self.px4_stream_since_t_s
            .is_some_and(|since| t_s - since >= PX4_OFFBOARD_PRIME_S)
            && self.last_target_t_s.is_some_and(|last| t_s - last < 0.5)
    }

    fn on_command(
        &mut self,
        cmd: MavCmd,
        p: [f32; 3],
        from: ComponentAddr,
        t_s: f64,
        truth: &Truth,
    ) {
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                self.stats.mode_commands += 1;
                let target = match self.kind {
                    FaceKind::ArduPlane => {
                        let m = p[1] as u32;
                        self.mode_by_name(&mode::mode_name(Flavour::ArduPilot, m))
                    }
                    FaceKind::Px4 => {
                        let m = px4::custom_mode(p[1] as u8, p[2] as u8);
                        (!mode::mode_name(Flavour::Px4, m).starts_with("MODE_")).then_some(m)
                    }
                };
                let guided_asked = target.is_some_and(|m| match self.kind {
                    FaceKind::ArduPlane => m == arduplane::GUIDED,
                    FaceKind::Px4 => px4::main_mode(m) == px4::MAIN_OFFBOARD,
                });
                if guided_asked && self.cfg.refuse_guided > 0 {
                    self.cfg.refuse_guided -= 1;
                    self.ack(cmd, MavResult::MAV_RESULT_DENIED, from);
                    return;
                }
                if guided_asked && self.cfg.ack_without_switch {
                    self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, from);
                    return;
                }
                match target {
                    None => self.ack(cmd, MavResult::MAV_RESULT_FAILED, from),
                    Some(m) if self.kind == FaceKind::Px4 && !self.px4_mode_allowed(m, t_s) => {
                        self.ack(cmd, MavResult::MAV_RESULT_TEMPORARILY_REJECTED, from)
                    }
                    Some(m) => {
                        self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, from);
                        self.change_mode(m, t_s, truth);
                    }
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = p[0] as u32;
                let interval_us = p[1];
                let refused_here = self.kind == FaceKind::Px4 && id == 27; // RAW_IMU
                if refused_here {
                    self.stats.interval_denied += 1;
                    self.ack(cmd, MavResult::MAV_RESULT_DENIED, from);
                    return;
                }
                if interval_us < 0.0 {
                    self.streams.remove(&id);
                    self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, from);
                    return;
                }
                let interval_s = if interval_us == 0.0 {
                    1.0 / DEFAULT_RATE_HZ
                } else {
                    f64::from(interval_us) * 1e-6
                };
                if self.kind == FaceKind::ArduPlane
                    && 1.0 / interval_s > ARDUPLANE_MAX_RATE_HZ + 1e-6
                {
                    self.stats.interval_denied += 1;
                    self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "Requested interval too short",
                    );
                    self.ack(cmd, MavResult::MAV_RESULT_DENIED, from);
                    return;
                }
                self.streams.insert(
                    id,
                    Stream {
                        interval_s,
                        next_t_s: t_s,
                    },
                );
                self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, from);
            }
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING if self.kind == FaceKind::ArduPlane => {
                if self.guided() {
                    self.stats.heading_commands += 1;
                    self.heading_target = Some((f64::from(p[1]).to_radians(), f64::from(p[2])));
                    self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, from);
                } else {
                    self.ack(cmd, MavResult::MAV_RESULT_FAILED, from);
                }
            }
            _ => self.ack(cmd, MavResult::MAV_RESULT_UNSUPPORTED, from),
        }
    }

    fn on_attitude_target(&mut self, a: &SET_ATTITUDE_TARGET_DATA, t_s: f64) {
        self.stats.attitude_targets += 1;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            f64::from(a.q[0]),
            f64::from(a.q[1]),
            f64::from(a.q[2]),
            f64::from(a.q[3]),
        ));
        let (roll, pitch, _yaw) = q.euler_angles();
        let mask = a.type_mask.bits();
        if !roll.is_finite() || !pitch.is_finite() {
            return;
        }
        if self.kind == FaceKind::Px4 {
            // PX4 records the stream whatever the mode (it is what lets
            // OFFBOARD be entered).
            if self.last_target_t_s.is_none_or(|last| t_s - last > 0.5) {
                self.px4_stream_since_t_s = Some(t_s);
            }
        }
        if let Some(last) = self.last_target_t_s {
            if self.guided() {
                self.stats.max_target_gap_s = self.stats.max_target_gap_s.max(t_s - last);
            }
        }
        self.last_target_t_s = Some(t_s);
        match self.kind {
            FaceKind::ArduPlane => {
                if !self.guided() {
                    // Silently ignored outside GUIDED.
                    self.stats.targets_ignored += 1;
                    return;
                }
                let attitude_ignored = mask & 128 != 0;
                let force_roll = !attitude_ignored || mask & 1 == 0;
                let force_pitch = !attitude_ignored || mask & 2 == 0;
                self.forced_yaw = !attitude_ignored || mask & 4 == 0;
                if force_roll {
                    self.forced_roll = Some((roll, t_s));
                }
                if force_pitch {
                    self.forced_pitch = Some((pitch, t_s));
                }
                self.lapse_started_t_s = None;
            }
            FaceKind::Px4 => {
                if !self.guided() {
                    self.stats.targets_ignored += 1;
                }
                let thrust = if mask & 64 != 0 {
                    self.stats.px4_throttle_zeroed += 1;
                    0.0
                } else if mask & 32 != 0 {
                    f64::from(a.thrust_body[0])
                } else {
                    f64::from(a.thrust)
                };
                if mask & 128 == 0 {
                    self.px4_setpoint = Some((roll, pitch, thrust.clamp(0.0, 1.0)));
                }
            }
        }
    }

    /// The bank ArduPlane allows at `airspeed_mps` (STALL_PREVENTION).
    fn bank_limit_rad(&self, airspeed_mps: f64) -> f64 {
        let mut lim = self.cfg.roll_limit_rad;
        if self.cfg.stall_prevention && self.kind == FaceKind::ArduPlane {
            let v_min = self.cfg.airspeed_min_mps;
            let clamp = if airspeed_mps < v_min {
                25f64.to_radians()
            } else {
                ((v_min / airspeed_mps).powi(2))
                    .clamp(0.0, 1.0)
                    .acos()
                    .max(25f64.to_radians())
            };
            lim = lim.min(clamp);
        }
        lim
    }

    /// The autopilot's own loops: what the airframe is asked for now.
    pub fn demand(&mut self, t_s: f64, truth: &Truth) -> Demand {
        let course = truth.vel_ned_mps[1].atan2(truth.vel_ned_mps[0]);
        let hold = if self.engine_failed {
            PitchDemand::HoldHeight {
                airspeed_sp_mps: self.cfg.airspeed_min_mps,
            }
        } else {
            PitchDemand::HoldHeight {
                airspeed_sp_mps: self.cfg.cruise_airspeed_mps,
            }
        };
        let heading_hold = |target: f64, max_bank: f64| {
            (1.5 * wrap_pi(target - course)).clamp(-max_bank, max_bank)
        };
        let loiter = |center: Option<[f64; 2]>| {
            let c = center.unwrap_or([truth.north_m, truth.east_m]);
            let (dn, de) = (truth.north_m - c[0], truth.east_m - c[1]);
            let r = dn.hypot(de).max(1.0);
            // Tangent (clockwise) plus a pull back to the radius.
            let tangent = de.atan2(dn) + std::f64::consts::FRAC_PI_2;
            let target = tangent + ((r - LOITER_RADIUS_M) / LOITER_RADIUS_M).clamp(-1.0, 1.0) * 0.8;
            (1.5 * wrap_pi(target - course)).clamp(-0.44, 0.44)
        };
        let guided = self.guided();
        // The mode's own bank and pitch, and the scenario's manoeuvre when
        // the autopilot flies its own plan (AUTO, LOITER).
        let (bank, pitch, manoeuvre) = match self.kind {
            FaceKind::ArduPlane if guided => {
                let fresh = |f: Option<(f64, f64)>| {
                    f.filter(|(_, at)| t_s - at < ARDUPLANE_GUIDED_TIMEOUT_S)
                        .map(|(v, _)| v)
                };
                let roll = fresh(self.forced_roll);
                let pitch = fresh(self.forced_pitch);
                let had_forced = self.forced_roll.is_some() || self.forced_pitch.is_some();
                if roll.is_none()
                    && pitch.is_none()
                    && had_forced
                    && self.lapse_started_t_s.is_none()
                {
                    self.lapse_started_t_s = Some(t_s);
                    self.stats.forced_lapses += 1;
                    // Plane falls back to loitering at the guided waypoint.
                    self.heading_target = None;
                    self.forced_roll = None;
                    self.forced_pitch = None;
                }
                let bank = match (roll, self.heading_target) {
                    (Some(r), _) => r,
                    (None, Some((course_sp, lat_accel))) => {
                        heading_hold(course_sp, (lat_accel / G_MPS2).atan())
                    }
                    (None, None) => loiter(self.loiter_center_ne_m),
                };
                let in_transient = self
                    .lapse_started_t_s
                    .is_some_and(|t0| t_s - t0 < LAPSE_TRANSIENT_S);
                let pitch = match pitch {
                    Some(p) => PitchDemand::Attitude {
                        pitch_sp_rad: p.clamp(self.cfg.pitch_min_rad, self.cfg.pitch_max_rad),
                    },
                    None if in_transient => PitchDemand::Attitude {
                        pitch_sp_rad: (-20f64).to_radians(),
                    },
                    None => hold,
                };
                (bank, pitch, None)
            }
            FaceKind::Px4 if guided => {
                if self
                    .last_target_t_s
                    .is_none_or(|last| t_s - last > PX4_OFFBOARD_LOSS_S)
                {
                    // Offboard lost: PX4 falls back to position control.
                    let m = px4::custom_mode(px4::MAIN_POSCTL, 0);
                    self.change_mode(m, t_s, truth);
                    (0.0, PitchDemand::Glide, None)
                } else if let Some((r, p, thrust)) = self.px4_setpoint {
                    self.throttle_frac = thrust;
                    (r, PitchDemand::Attitude { pitch_sp_rad: p }, None)
                } else {
                    (0.0, hold, None)
                }
            }
            _ => {
                let name = self.mode_name();
                match name.as_str() {
                    "AUTO" | "AUTO.MISSION" | "CRUISE" | "FBWB" => (
                        heading_hold(self.cruise_heading_rad, 0.5),
                        hold,
                        self.manoeuvre_at(t_s),
                    ),
                    "LOITER" | "RTL" | "AUTO.LOITER" | "AUTO.RTL" | "CIRCLE" => (
                        loiter(self.loiter_center_ne_m),
                        hold,
                        self.manoeuvre_at(t_s),
                    ),
                    // A pilot flying: wings level at best glide.
                    _ => (0.0, PitchDemand::Glide, None),
                }
            }
        };
        // A manoeuvre's throttle replaces the cruise throttle below.
        let (mut bank, pitch, throttle_sp) = match manoeuvre {
            None => (bank, pitch, None),
            Some(m) => {
                let speed = PitchDemand::Speed {
                    airspeed_sp_mps: self.cfg.cruise_airspeed_mps,
                };
                match m.kind {
                    ManoeuvreKind::Turn => (m.bank_deg.to_radians(), pitch, None),
                    ManoeuvreKind::Climb | ManoeuvreKind::Descent => (bank, speed, m.throttle()),
                    ManoeuvreKind::Throttle => (bank, pitch, m.throttle()),
                }
            }
        };
        let limit = self.bank_limit_rad(truth.airspeed_mps);
        bank = bank.clamp(-limit, limit);
        if guided && self.kind == FaceKind::ArduPlane && self.forced_yaw {
            self.stats.rudder_forced_s += crate::plant::STEP_S;
        }
        self.stats.max_bank_sp_rad = self.stats.max_bank_sp_rad.max(bank.abs());
        let dt_s = self
            .last_demand_t_s
            .map_or(0.0, |t0| (t_s - t0).clamp(0.0, 1.0));
        self.last_demand_t_s = Some(t_s);
        if !(self.kind == FaceKind::Px4 && guided) {
            // OFFBOARD sets the thrust itself; everywhere else the
            // autopilot's energy controller moves the lever at its slew rate.
            let target = if self.engine_failed {
                1.0
            } else {
                // TECS: the cruise throttle, trimmed on the airspeed error.
                throttle_sp.unwrap_or_else(|| {
                    let speed_err = self.cfg.cruise_airspeed_mps - truth.airspeed_mps;
                    (self.cfg.cruise_throttle_frac + TECS_THROTTLE_PER_MPS * speed_err)
                        .clamp(0.0, 1.0)
                })
            };
            let step = THROTTLE_SLEW_PER_S * dt_s;
            self.throttle_frac += (target - self.throttle_frac).clamp(-step, step);
        }
        Demand {
            bank_sp_rad: bank,
            pitch,
            throttle_frac: self.throttle_frac,
        }
    }

    /// While the simulator's state is stale: the heartbeat when due and
    /// anything queued, no state (the streams resume when it is fresh).
    pub fn telemetry_without_state(&mut self, t_s: f64) -> Vec<MavMessage> {
        let mut out = std::mem::take(&mut self.out);
        if t_s >= self.next_heartbeat_t_s {
            self.next_heartbeat_t_s += 1.0;
            out.push(self.heartbeat());
        }
        out
    }

    /// The simulator's state went stale or came back: said as an autopilot
    /// says a sensor problem, so the daemon's log shows why state stopped.
    pub fn simulator_fresh(&mut self, fresh: bool) {
        if fresh {
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                "SIM simulator answers again",
            );
        } else {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "SIM simulator silent: no state sent",
            );
        }
    }

    /// Telemetry due at `t_s`, plus anything queued (ACKs, STATUSTEXT).
    pub fn telemetry(&mut self, t_s: f64, truth: &Truth, pos: &Published) -> Vec<MavMessage> {
        let mut out = self.telemetry_without_state(t_s);
        let due: Vec<u32> = self
            .streams
            .iter_mut()
            .filter_map(|(id, s)| {
                (t_s + 1e-9 >= s.next_t_s).then(|| {
                    s.next_t_s += s.interval_s;
                    if s.next_t_s < t_s {
                        s.next_t_s = t_s + s.interval_s;
                    }
                    *id
                })
            })
            .collect();
        for id in due {
            if let Some(m) = self.message(id, t_s, truth, pos) {
                out.push(m);
            }
        }
        out
    }

    pub fn heartbeat(&self) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.custom_mode,
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: match self.kind {
                FaceKind::ArduPlane => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                FaceKind::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
            },
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn message(&self, id: u32, t_s: f64, t: &Truth, p: &Published) -> Option<MavMessage> {
        let ms = self.vehicle_ms(t_s);
        let us = u64::from(ms) * 1000;
        let throttle_pwm = (1000.0 + 1000.0 * self.throttle_frac).round() as u16;
        let mg = |a: f64| (a / G_MPS2 * 1000.0).round() as i16;
        // Specific force: x from the plant, z about −g·cos(pitch)cos(roll).
        let az = -G_MPS2 * t.pitch_rad.cos() * t.roll_rad.cos();
        Some(match id {
            30 => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: p.roll_rad as f32,
                pitch: p.pitch_rad as f32,
                yaw: p.yaw_rad as f32,
                rollspeed: 0.0,
                pitchspeed: 0.0,
                yawspeed: t.yaw_rate_radps as f32,
            }),
            33 => MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat: (p.lat_deg * 1e7).round() as i32,
                lon: (p.lon_deg * 1e7).round() as i32,
                alt: (p.alt_msl_m * 1000.0).round() as i32,
                relative_alt: (p.alt_rel_home_m * 1000.0).round() as i32,
                vx: (t.vel_ned_mps[0] * 100.0).round() as i16,
                vy: (t.vel_ned_mps[1] * 100.0).round() as i16,
                vz: (t.vel_ned_mps[2] * 100.0).round() as i16,
                hdg: (masc::units::wrap_2pi(t.yaw_rad).to_degrees() * 100.0).round() as u16 % 36000,
            }),
            74 => MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: p.airspeed_mps as f32,
                groundspeed: t.vel_ned_mps[0].hypot(t.vel_ned_mps[1]) as f32,
                heading: (masc::units::wrap_2pi(t.yaw_rad).to_degrees().round() as i16) % 360,
                throttle: (self.throttle_frac * 100.0).round() as u16,
                alt: p.alt_msl_m as f32,
                climb: -t.vel_ned_mps[2] as f32,
            }),
            36 => {
                let mut s = SERVO_OUTPUT_RAW_DATA {
                    time_usec: us as u32,
                    servo1_raw: 1500,
                    servo2_raw: 1500,
                    servo3_raw: 1500,
                    servo4_raw: 1500,
                    ..Default::default()
                };
                match self.kind {
                    FaceKind::ArduPlane => s.servo3_raw = throttle_pwm,
                    FaceKind::Px4 => s.servo4_raw = throttle_pwm,
                }
                MavMessage::SERVO_OUTPUT_RAW(s)
            }
            27 if self.kind == FaceKind::ArduPlane => MavMessage::RAW_IMU(RAW_IMU_DATA {
                time_usec: us,
                xacc: mg(p.accel_x_mps2),
                yacc: 0,
                zacc: mg(az),
                ..Default::default()
            }),
            116 if self.kind == FaceKind::ArduPlane => MavMessage::SCALED_IMU2(SCALED_IMU2_DATA {
                time_boot_ms: ms,
                xacc: mg(p.accel_x_mps2),
                yacc: 0,
                zacc: mg(az),
                ..Default::default()
            }),
            105 => MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                time_usec: us,
                xacc: p.accel_x_mps2 as f32,
                yacc: 0.0,
                zacc: az as f32,
                fields_updated: HighresImuUpdatedFlags::from_bits_retain(0x07),
                ..Default::default()
            }),
            26 => MavMessage::SCALED_IMU(SCALED_IMU_DATA {
                time_boot_ms: ms,
                xacc: mg(p.accel_x_mps2),
                zacc: mg(az),
                ..Default::default()
            }),
            226 if self.kind == FaceKind::ArduPlane => MavMessage::RPM(RPM_DATA {
                rpm1: t.rpm as f32,
                rpm2: -1.0,
            }),
            168 if self.kind == FaceKind::ArduPlane => {
                let [wn, we] = t.wind_ne_mps;
                let speed = wn.hypot(we);
                let from = if speed > 0.01 {
                    masc::units::wind_from_rad([wn, we]).to_degrees()
                } else {
                    0.0
                };
                MavMessage::WIND(WIND_DATA {
                    direction: from as f32,
                    speed: speed as f32,
                    speed_z: 0.0,
                })
            }
            // PX4's wind estimate (recorded from PX4 SIH at 10 Hz,
            // ../shared/recordings/px4-sih): the air's velocity, north and
            // east, where it blows to.
            231 if self.kind == FaceKind::Px4 => {
                let [wn, we] = t.wind_ne_mps;
                MavMessage::WIND_COV(WIND_COV_DATA {
                    time_usec: u64::from(ms) * 1000,
                    wind_x: wn as f32,
                    wind_y: we as f32,
                    wind_z: 0.0,
                    var_horiz: 0.2,
                    var_vert: 0.0,
                    wind_alt: 0.0,
                    horiz_accuracy: 0.0,
                    vert_accuracy: 0.0,
                })
            }
            1 => MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                voltage_battery: 12600,
                battery_remaining: 80,
                ..Default::default()
            }),
            65 => MavMessage::RC_CHANNELS(RC_CHANNELS_DATA {
                time_boot_ms: ms,
                chancount: 8,
                chan1_raw: 1500,
                chan2_raw: 1500,
                chan3_raw: 1000,
                chan4_raw: 1500,
                chan5_raw: if self.cfg.rc5_high_at_s.is_some_and(|at| t_s >= at) {
                    2000
                } else {
                    1000
                },
                chan6_raw: 1000,
                chan7_raw: 1000,
                chan8_raw: 1000,
                rssi: 255,
                ..Default::default()
            }),
            11030 if self.kind == FaceKind::ArduPlane => {
                MavMessage::ESC_TELEMETRY_1_TO_4(ESC_TELEMETRY_1_TO_4_DATA::default())
            }
            242 => MavMessage::HOME_POSITION(self.home.clone()?),
            245 => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if self.landed {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                } else {
                    MavLandedState::MAV_LANDED_STATE_IN_AIR
                },
            }),
            _ => return None,
        })
    }
}

/// The truth as published: positions in the autopilot's terms, with noise.
#[derive(Debug, Clone, Copy, Default)]
pub struct Published {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_msl_m: f64,
    pub alt_rel_home_m: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    pub airspeed_mps: f64,
    pub accel_x_mps2: f64,
}
