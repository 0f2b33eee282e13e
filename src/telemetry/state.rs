//! The vehicle-state snapshot: everything the daemon knows about the
//! aircraft, in SI units with frames in the names, each field stamped with the
//! vehicle's own time.

use std::collections::BTreeSet;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use crate::geo::Geodetic;

/// A value and the vehicle time (seconds since the autopilot booted) it
/// describes. Messages that carry no timestamp (VFR_HUD, WIND, RPM, …) are
/// stamped with the latest vehicle time seen, so they are never younger than
/// the data they arrived after.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stamped<T> {
    pub value: T,
    pub t_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Position {
    /// WGS-84 latitude/longitude; altitude above mean sea level.
    pub geodetic: Geodetic,
    /// Height above the autopilot's home, as the autopilot reports it.
    pub alt_rel_home_m: f64,
    /// Tangent-plane NED about the reference (see [`crate::geo`]); `None`
    /// until a reference is known.
    pub ned_m: Option<Vector3<f64>>,
    /// Height above the reference altitude (geodetic, not tangent-plane down).
    pub height_m: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Attitude {
    pub roll_rad: f64,
    pub pitch_rad: f64,
    /// Heading (where the nose points), true, (−π, π].
    pub yaw_rad: f64,
    pub rates_body_frd_radps: Vector3<f64>,
    pub q_body_to_ned: UnitQuaternion<f64>,
}

/// The air mass's motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wind {
    /// Velocity of the air over the ground, NED (where it blows *to*).
    pub vel_ned_mps: Vector3<f64>,
    /// Direction it blows *from*, true, [0, 2π).
    pub from_rad: f64,
    pub speed_horizontal_mps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RpmSource {
    /// ardupilotmega RPM (rpm1).
    Rpm,
    EfiStatus,
    /// ESC_TELEMETRY_1_TO_4, first ESC.
    EscTelemetry,
    /// RAW_RPM (PX4).
    RawRpm,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EngineRpm {
    pub rpm: f64,
    pub source: RpmSource,
}

/// IMUs by preference: a sample from a lower-ranked source is used only when
/// the preferred one has gone stale, so the monitor sees one consistent IMU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuSource {
    HighresImu,
    ScaledImu,
    RawImu,
    ScaledImu2,
    ScaledImu3,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BodyAccel {
    /// Specific force (what an accelerometer reads), body forward-right-down.
    pub accel_body_frd_mps2: Vector3<f64>,
    pub source: ImuSource,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrottleSource {
    VfrHud,
    ServoOutput,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Throttle {
    /// 0 = idle/off, 1 = full.
    pub frac: f64,
    pub source: ThrottleSource,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightMode {
    pub base_mode: u8,
    pub custom_mode: u32,
    pub armed: bool,
    /// Human name for the autopilot's mode number, e.g. "GUIDED", "OFFBOARD".
    pub name: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LandedState {
    Undefined,
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceSource {
    Home,
    Configured,
}

/// The origin of the local frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reference {
    pub origin: Geodetic,
    pub source: ReferenceSource,
}

/// Everything known about the vehicle. `None` = never received (or reset).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct VehicleState {
    /// Latest vehicle time seen, s since boot.
    pub t_s: Option<f64>,
    pub reference: Option<Reference>,
    pub position: Option<Stamped<Position>>,
    pub vel_ned_mps: Option<Stamped<Vector3<f64>>>,
    pub attitude: Option<Stamped<Attitude>>,
    pub airspeed_mps: Option<Stamped<f64>>,
    pub groundspeed_mps: Option<Stamped<f64>>,
    pub climb_mps: Option<Stamped<f64>>,
    pub wind: Option<Stamped<Wind>>,
    pub engine_rpm: Option<Stamped<EngineRpm>>,
    /// Every RPM source heard since start (the monitor's degraded-sensing test).
    pub rpm_sources_seen: BTreeSet<RpmSource>,
    pub accel: Option<Stamped<BodyAccel>>,
    pub throttle: Option<Stamped<Throttle>>,
    /// SERVO_OUTPUT_RAW channels 1–8, µs.
    pub servo_pwm_us: Option<Stamped<[u16; 8]>>,
    pub mode: Option<Stamped<FlightMode>>,
    pub landed_state: Option<Stamped<LandedState>>,
    pub home: Option<Stamped<Geodetic>>,
    /// RC_CHANNELS inputs 1–18, µs (0 = channel not sent); the pilot's switches.
    pub rc_inputs_us: Option<Stamped<[u16; 18]>>,
    pub battery_voltage_v: Option<Stamped<f64>>,
}

impl VehicleState {
    /// Age of a stamped value against the latest vehicle time, s.
    pub fn age_s<T>(&self, v: &Stamped<T>) -> f64 {
        self.t_s.map_or(f64::INFINITY, |now| (now - v.t_s).max(0.0))
    }

    /// Fresh = present and no older than `max_age_s`.
    pub fn fresh<'a, T>(&self, v: &'a Option<Stamped<T>>, max_age_s: f64) -> Option<&'a T> {
        v.as_ref()
            .filter(|s| self.age_s(s) <= max_age_s)
            .map(|s| &s.value)
    }

    /// The snapshot as JSON, with `age_s` added beside every `t_s`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        if let (Some(now), serde_json::Value::Object(map)) = (self.t_s, &mut v) {
            for field in map.values_mut() {
                if let serde_json::Value::Object(inner) = field {
                    if let Some(t) = inner.get("t_s").and_then(serde_json::Value::as_f64) {
                        inner.insert("age_s".into(), serde_json::json!((now - t).max(0.0)));
                    }
                }
            }
        }
        v
    }
}
