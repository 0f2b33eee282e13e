//! MAVLink messages → [`VehicleState`]. This is the one place where MAVLink's
//! integer units (degE7, mm, cm/s, cdeg, mG, %, µs) become SI.
//!
//! Every value is checked before it is stored: a non-finite or impossible
//! field rejects the sample (counted), so NaN never reaches the state.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use mavlink::dialects::ardupilotmega::{MavLandedState, MavModeFlag};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::Serialize;

use super::mode::mode_name;
use super::state::*;
use crate::geo::{Geodetic, LocalFrame};
use crate::link::{Flavour, MavMessage};
use crate::params::daemon::TelemetryParams;
use crate::units::{wrap_2pi, wrap_pi, G_MPS2};

/// A backwards jump of the vehicle clock larger than this is a reboot.
const REBOOT_BACKSTEP_S: f64 = 2.0;
/// Consecutive samples that far behind the clock that make a reboot (at
/// the 20–50 Hz of attitude and IMU, a few tenths of a second).
const REBOOT_CONFIRM_SAMPLES: u32 = 8;
/// HOME_POSITION moving by more than this re-anchors the local frame.
const HOME_MOVED_M: f64 = 1.0;

/// What the decoder did with what it was given. Monotonic counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct TelemetryStats {
    /// Samples stored in the state.
    pub applied: u64,
    /// Samples with NaN or infinite fields.
    pub rejected_nonfinite: u64,
    /// Samples with physically impossible values.
    pub rejected_out_of_range: u64,
    /// Positions refused as a jump the last position and velocity cannot
    /// explain (a GPS glitch).
    pub rejected_jump: u64,
    /// Samples older than what the state already holds.
    pub out_of_order: u64,
    /// Messages the daemon does not use.
    pub ignored: u64,
    /// Vehicle clock jumped backwards: the autopilot rebooted; state cleared.
    pub reboots: u64,
}

/// Something the decoder noticed that the operator should hear about.
#[derive(Debug, Clone, PartialEq)]
pub enum TelemetryEvent {
    ReferenceSet(Reference),
    ReferenceMoved {
        from: Reference,
        to: Reference,
        moved_m: f64,
    },
    VehicleRebooted {
        from_t_s: f64,
        to_t_s: f64,
    },
    StatusText {
        severity: u8,
        text: String,
    },
    /// A position jumped `jump_m` from where it was predicted: refused
    /// (`believed` false), or, once it persisted past the staleness limit,
    /// taken as the truth.
    PositionJump {
        jump_m: f64,
        believed: bool,
    },
    /// The configured throttle servo stood still while VFR_HUD.throttle moved
    /// (see [`super::throttle_check`]): VFR_HUD.throttle is used from now on.
    ThrottleServoMismatch {
        channel: u8,
        mismatch: super::throttle_check::Mismatch,
    },
}

#[derive(Debug, Clone, Copy)]
enum Reject {
    NonFinite,
    OutOfRange,
    Jump,
}

/// Acceleration allowed between two positions on top of
/// `position_jump_max_m` (2 g: more than this airframe can pull).
const JUMP_ACCEL_MPS2: f64 = 2.0 * G_MPS2;

/// What an autopilot's STATUSTEXT says, safe to put in a log line: up to
/// the first NUL, invalid UTF-8 replaced, control characters (newlines,
/// terminal escapes that could forge or hide log lines) shown as `?`.
pub fn printable_text(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end])
        .chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect()
}

/// Builds and owns the [`VehicleState`].
#[derive(Debug)]
pub struct TelemetryDecoder {
    flavour: Flavour,
    state: VehicleState,
    frame: Option<LocalFrame>,
    configured_origin: Option<Geodetic>,
    stale_after_s: f64,
    position_jump_max_m: f64,
    /// The last position was refused as a jump (so the next believed one
    /// after it is reported).
    in_jump: bool,
    /// Consecutive samples far behind the clock (see [`Self::clock`]).
    reboot_evidence: u32,
    throttle_channel: u8,
    throttle_pwm_min_us: f64,
    throttle_pwm_max_us: f64,
    throttle_check: super::throttle_check::ThrottleCheck,
    stats: TelemetryStats,
    events: Vec<TelemetryEvent>,
}

fn finite(values: &[f64]) -> Result<(), Reject> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Reject::NonFinite)
    }
}

fn within(ok: bool) -> Result<(), Reject> {
    if ok {
        Ok(())
    } else {
        Err(Reject::OutOfRange)
    }
}

impl TelemetryDecoder {
    pub fn new(flavour: Flavour, t: &TelemetryParams) -> Self {
        let configured_origin = match (t.origin, t.origin_lat_deg, t.origin_lon_deg, t.origin_alt_m)
        {
            (crate::params::daemon::OriginSource::Configured, Some(lat), Some(lon), Some(alt)) => {
                Some(Geodetic::from_deg(lat, lon, alt))
            }
            _ => None,
        };
        let mut d = Self {
            flavour,
            state: VehicleState::default(),
            frame: None,
            configured_origin,
            stale_after_s: t.stale_after_s,
            position_jump_max_m: t.position_jump_max_m,
            in_jump: false,
            reboot_evidence: 0,
            throttle_channel: t.throttle_servo_channel,
            throttle_pwm_min_us: t.throttle_pwm_min_us,
            throttle_pwm_max_us: t.throttle_pwm_max_us,
            throttle_check: super::throttle_check::ThrottleCheck::default(),
            stats: TelemetryStats::default(),
            events: Vec::new(),
        };
        if let Some(origin) = configured_origin {
            d.set_reference(Reference {
                origin,
                source: ReferenceSource::Configured,
            });
        }
        d
    }

    pub fn state(&self) -> &VehicleState {
        &self.state
    }

    pub fn stats(&self) -> TelemetryStats {
        self.stats
    }

    pub fn frame(&self) -> Option<&LocalFrame> {
        self.frame.as_ref()
    }

    pub fn drain_events(&mut self) -> Vec<TelemetryEvent> {
        std::mem::take(&mut self.events)
    }

    /// Applies one message from the autopilot.
    pub fn apply(&mut self, msg: &MavMessage) {
        let result = self.apply_inner(msg);
        match result {
            Ok(true) => self.stats.applied += 1,
            Ok(false) => {}
            Err(Reject::NonFinite) => self.stats.rejected_nonfinite += 1,
            Err(Reject::OutOfRange) => self.stats.rejected_out_of_range += 1,
            Err(Reject::Jump) => self.stats.rejected_jump += 1,
        }
    }

    /// Time stamp for a message without its own.
    fn now_s(&self) -> f64 {
        self.state.t_s.unwrap_or(0.0)
    }

    /// Advances the vehicle clock (older samples are refused field by
    /// field in [`Self::store`]). Returns false for a sample that must not
    /// be stored: one far behind the clock that is not (yet) a reboot.
    fn clock(&mut self, t_s: f64) -> bool {
        match self.state.t_s {
            Some(prev) if t_s < prev - REBOOT_BACKSTEP_S => {
                // A reboot restarts the clock and then every sample is on the
                // new one; a single old sample is a replay or a delayed
                // frame. Believe the reboot only after a run of them with
                // nothing from the current clock in between.
                self.reboot_evidence += 1;
                if self.reboot_evidence < REBOOT_CONFIRM_SAMPLES {
                    self.stats.out_of_order += 1;
                    return false;
                }
                self.reboot_evidence = 0;
                // The autopilot rebooted: nothing we hold describes it any more.
                self.stats.reboots += 1;
                self.events.push(TelemetryEvent::VehicleRebooted {
                    from_t_s: prev,
                    to_t_s: t_s,
                });
                let reference = self.state.reference;
                self.state = VehicleState {
                    reference,
                    ..VehicleState::default()
                };
                self.state.t_s = Some(t_s);
            }
            Some(prev) => {
                self.reboot_evidence = 0;
                self.state.t_s = Some(prev.max(t_s));
            }
            None => {
                self.state.t_s = Some(t_s);
            }
        }
        true
    }

    /// Refuses a position the last fresh one and its velocity cannot
    /// explain. Only a fresh predecessor gates: after a gap (or a run of
    /// refused glitches) as long as the staleness limit the new position is
    /// believed, so a real jump (a GPS reset) costs one stale period in
    /// which nothing is commanded, never the aircraft's position for good.
    fn gate_jump(&mut self, ned: Vector3<f64>, t_s: f64) -> Result<(), Reject> {
        let prev = self.state.position.as_ref();
        let prev_ned = prev.and_then(|p| p.value.ned_m);
        let vel = self.state.vel_ned_mps.as_ref();
        let (Some(prev), Some(prev_ned), Some(vel)) = (prev, prev_ned, vel) else {
            return Ok(());
        };
        let dt_s = t_s - prev.t_s;
        if dt_s < 0.0 {
            return Ok(()); // older than what we hold: `store` refuses it
        }
        let jump_m = (ned - (prev_ned + vel.value * dt_s.max(0.0))).norm();
        if (0.0..=self.stale_after_s).contains(&dt_s) {
            let allowed_m = self.position_jump_max_m + 0.5 * JUMP_ACCEL_MPS2 * dt_s * dt_s;
            if jump_m > allowed_m {
                if !self.in_jump {
                    self.events.push(TelemetryEvent::PositionJump {
                        jump_m,
                        believed: false,
                    });
                }
                self.in_jump = true;
                return Err(Reject::Jump);
            }
        } else if self.in_jump {
            self.events.push(TelemetryEvent::PositionJump {
                jump_m,
                believed: true,
            });
        }
        self.in_jump = false;
        Ok(())
    }

    /// Stores `value` at `t_s` unless the field already holds something newer.
    fn store<T>(
        field: &mut Option<Stamped<T>>,
        value: T,
        t_s: f64,
        stats: &mut TelemetryStats,
    ) -> bool {
        if field.as_ref().is_some_and(|old| old.t_s > t_s) {
            stats.out_of_order += 1;
            return false;
        }
        *field = Some(Stamped { value, t_s });
        true
    }

    fn apply_inner(&mut self, msg: &MavMessage) -> Result<bool, Reject> {
        use MavMessage as M;
        match msg {
            M::HEARTBEAT(hb) => {
                let armed = hb
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                let mode = FlightMode {
                    base_mode: hb.base_mode.bits(),
                    custom_mode: hb.custom_mode,
                    armed,
                    name: mode_name(self.flavour, hb.custom_mode),
                };
                let t = self.now_s();
                Ok(Self::store(&mut self.state.mode, mode, t, &mut self.stats))
            }
            M::GLOBAL_POSITION_INT(p) => {
                let lat_deg = f64::from(p.lat) * 1e-7;
                let lon_deg = f64::from(p.lon) * 1e-7;
                within(lat_deg.abs() <= 90.0 && lon_deg.abs() <= 180.0)?;
                within(!(p.lat == 0 && p.lon == 0))?; // no fix yet
                let t = f64::from(p.time_boot_ms) * 1e-3;
                let geodetic = Geodetic::from_deg(lat_deg, lon_deg, f64::from(p.alt) * 1e-3);
                let vel = Vector3::new(f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)) * 1e-2;
                let local = self.frame.map(|f| {
                    (
                        f.ned_from_geodetic(&geodetic),
                        f.local_from_geodetic(&geodetic),
                    )
                });
                if let Some((ned, _)) = local {
                    self.gate_jump(ned, t)?;
                }
                if !self.clock(t) {
                    return Ok(false);
                }
                let position = Position {
                    geodetic,
                    alt_rel_home_m: f64::from(p.relative_alt) * 1e-3,
                    ned_m: local.map(|l| l.0),
                    height_m: local.map(|l| l.1.height_m),
                };
                let stored = Self::store(&mut self.state.position, position, t, &mut self.stats);
                if stored {
                    self.state.vel_ned_mps = Some(Stamped { value: vel, t_s: t });
                }
                Ok(stored)
            }
            M::ATTITUDE(a) => {
                let v = [
                    a.roll,
                    a.pitch,
                    a.yaw,
                    a.rollspeed,
                    a.pitchspeed,
                    a.yawspeed,
                ]
                .map(f64::from);
                finite(&v)?;
                // f32 rounding puts ±π a hair outside the f64 interval: allow 1 mrad.
                const EPS_RAD: f64 = 1e-3;
                within(
                    v[0].abs() <= PI + EPS_RAD
                        && v[1].abs() <= FRAC_PI_2 + EPS_RAD
                        && v[2].abs() <= TAU + EPS_RAD,
                )?;
                within(v[3..].iter().all(|r| r.abs() < 50.0))?;
                let q = UnitQuaternion::from_euler_angles(v[0], v[1], v[2]);
                Ok(self.attitude(
                    a.time_boot_ms,
                    (v[0], v[1], v[2]),
                    q,
                    Vector3::new(v[3], v[4], v[5]),
                ))
            }
            M::ATTITUDE_QUATERNION(a) => {
                let v = [
                    a.q1,
                    a.q2,
                    a.q3,
                    a.q4,
                    a.rollspeed,
                    a.pitchspeed,
                    a.yawspeed,
                ]
                .map(f64::from);
                finite(&v)?;
                let q = Quaternion::new(v[0], v[1], v[2], v[3]);
                within((0.9..=1.1).contains(&q.norm()))?;
                within(v[4..].iter().all(|r| r.abs() < 50.0))?;
                let q = UnitQuaternion::from_quaternion(q);
                Ok(self.attitude(
                    a.time_boot_ms,
                    q.euler_angles(),
                    q,
                    Vector3::new(v[4], v[5], v[6]),
                ))
            }
            M::VFR_HUD(h) => {
                let v = [h.airspeed, h.groundspeed, h.climb].map(f64::from);
                finite(&v)?;
                within(
                    v[0] >= 0.0
                        && v[0] < 400.0
                        && v[1] >= 0.0
                        && v[1] < 400.0
                        && v[2].abs() < 200.0,
                )?;
                within(h.throttle <= 100)?;
                let t = self.now_s();
                let s = &mut self.stats;
                Self::store(&mut self.state.airspeed_mps, v[0], t, s);
                Self::store(&mut self.state.groundspeed_mps, v[1], t, s);
                Self::store(&mut self.state.climb_mps, v[2], t, s);
                let throttle = Throttle {
                    frac: f64::from(h.throttle) / 100.0,
                    source: ThrottleSource::VfrHud,
                };
                if self.throttle_channel > 0 {
                    if let Some(mismatch) = self.throttle_check.on_hud(t, throttle.frac) {
                        self.events.push(TelemetryEvent::ThrottleServoMismatch {
                            channel: self.throttle_channel,
                            mismatch,
                        });
                    }
                }
                // The servo output, when configured (and not found to stand
                // still while the throttle moves), is the more direct measure.
                let servo_fresh = self.throttle_check.servo_disowned().is_none()
                    && self.state.throttle.as_ref().is_some_and(|old| {
                        old.value.source == ThrottleSource::ServoOutput
                            && t - old.t_s <= self.stale_after_s
                    });
                if !servo_fresh {
                    self.state.throttle = Some(Stamped {
                        value: throttle,
                        t_s: t,
                    });
                }
                Ok(true)
            }
            M::WIND(w) => {
                let v = [w.direction, w.speed, w.speed_z].map(f64::from);
                finite(&v)?;
                within(v[1] >= 0.0 && v[1] < 150.0 && v[2].abs() < 50.0)?;
                let from_rad = wrap_2pi(v[0].to_radians());
                // ArduPilot's speed is the 3-D length; keep the horizontal part.
                let horizontal = (v[1] * v[1] - v[2] * v[2]).max(0.0).sqrt();
                let wind = Wind {
                    vel_ned_mps: Vector3::new(
                        -horizontal * from_rad.cos(),
                        -horizontal * from_rad.sin(),
                        v[2],
                    ),
                    from_rad,
                    speed_horizontal_mps: horizontal,
                };
                let t = self.now_s();
                Ok(Self::store(&mut self.state.wind, wind, t, &mut self.stats))
            }
            // PX4's estimate (ArduPilot sends WIND): the air's velocity,
            // north, east, down, where it blows to; NaN while it has none.
            M::WIND_COV(w) => {
                let v = [w.wind_x, w.wind_y, w.wind_z].map(f64::from);
                // NaN is PX4's "no estimate yet", not a bad frame: not
                // counted as one (an infinity still is).
                if v.iter().any(|x| x.is_nan()) {
                    return Ok(false);
                }
                finite(&v)?;
                within(v[0].hypot(v[1]) < 150.0 && v[2].abs() < 50.0)?;
                let wind = Wind {
                    vel_ned_mps: Vector3::new(v[0], v[1], v[2]),
                    from_rad: crate::units::wind_from_rad([v[0], v[1]]),
                    speed_horizontal_mps: v[0].hypot(v[1]),
                };
                let t = self.now_s();
                Ok(Self::store(&mut self.state.wind, wind, t, &mut self.stats))
            }
            M::RPM(r) => self.rpm(f64::from(r.rpm1), RpmSource::Rpm),
            M::EFI_STATUS(e) => self.rpm(f64::from(e.rpm), RpmSource::EfiStatus),
            // ArduPilot sends this at 1 Hz even with no ESC telemetry, all zeros:
            // that is "no ESC", not "0 RPM".
            M::ESC_TELEMETRY_1_TO_4(e) if e.count[0] == 0 && e.voltage[0] == 0 && e.rpm[0] == 0 => {
                Ok(false)
            }
            M::ESC_TELEMETRY_1_TO_4(e) => self.rpm(f64::from(e.rpm[0]), RpmSource::EscTelemetry),
            M::RAW_RPM(r) if r.index == 0 => self.rpm(f64::from(r.frequency), RpmSource::RawRpm),
            M::SCALED_IMU(i) => self.accel_milli_g(
                i.time_boot_ms,
                [i.xacc, i.yacc, i.zacc],
                ImuSource::ScaledImu,
            ),
            M::SCALED_IMU2(i) => self.accel_milli_g(
                i.time_boot_ms,
                [i.xacc, i.yacc, i.zacc],
                ImuSource::ScaledImu2,
            ),
            M::SCALED_IMU3(i) => self.accel_milli_g(
                i.time_boot_ms,
                [i.xacc, i.yacc, i.zacc],
                ImuSource::ScaledImu3,
            ),
            // RAW_IMU's units are the sender's: ArduPilot scales it to mG like
            // SCALED_IMU; others' raw counts are meaningless without calibration.
            M::RAW_IMU(i) if self.flavour == Flavour::ArduPilot => {
                let t_ms = u32::try_from(i.time_usec / 1000).unwrap_or(u32::MAX);
                self.accel_milli_g(t_ms, [i.xacc, i.yacc, i.zacc], ImuSource::RawImu)
            }
            M::HIGHRES_IMU(i) => {
                const ACCEL_BITS: u16 = 0b111;
                if i.fields_updated.bits() & ACCEL_BITS == 0 {
                    return Ok(false);
                }
                let a = [i.xacc, i.yacc, i.zacc].map(f64::from);
                finite(&a)?;
                let t = i.time_usec as f64 * 1e-6;
                self.accel(t, Vector3::new(a[0], a[1], a[2]), ImuSource::HighresImu)
            }
            M::SERVO_OUTPUT_RAW(s) if s.port == 0 => {
                let pwm = [
                    s.servo1_raw,
                    s.servo2_raw,
                    s.servo3_raw,
                    s.servo4_raw,
                    s.servo5_raw,
                    s.servo6_raw,
                    s.servo7_raw,
                    s.servo8_raw,
                ];
                let t = self.now_s();
                Self::store(&mut self.state.servo_pwm_us, pwm, t, &mut self.stats);
                if let Some(ch) = usize::from(self.throttle_channel).checked_sub(1) {
                    let us = f64::from(pwm[ch]);
                    // 0 means "output disabled": no throttle information.
                    if us > 0.0 {
                        let frac = ((us - self.throttle_pwm_min_us)
                            / (self.throttle_pwm_max_us - self.throttle_pwm_min_us))
                            .clamp(0.0, 1.0);
                        if let Some(mismatch) = self.throttle_check.on_servo(t, frac) {
                            self.events.push(TelemetryEvent::ThrottleServoMismatch {
                                channel: self.throttle_channel,
                                mismatch,
                            });
                        }
                        if self.throttle_check.servo_disowned().is_none() {
                            self.state.throttle = Some(Stamped {
                                value: Throttle {
                                    frac,
                                    source: ThrottleSource::ServoOutput,
                                },
                                t_s: t,
                            });
                        }
                    }
                }
                Ok(true)
            }
            M::RC_CHANNELS(r) => {
                let mut ch = [
                    r.chan1_raw,
                    r.chan2_raw,
                    r.chan3_raw,
                    r.chan4_raw,
                    r.chan5_raw,
                    r.chan6_raw,
                    r.chan7_raw,
                    r.chan8_raw,
                    r.chan9_raw,
                    r.chan10_raw,
                    r.chan11_raw,
                    r.chan12_raw,
                    r.chan13_raw,
                    r.chan14_raw,
                    r.chan15_raw,
                    r.chan16_raw,
                    r.chan17_raw,
                    r.chan18_raw,
                ];
                // Channels beyond chancount, and UINT16_MAX ("unused"), carry nothing.
                for (i, c) in ch.iter_mut().enumerate() {
                    if i >= usize::from(r.chancount) || *c == u16::MAX {
                        *c = 0;
                    }
                }
                let t = f64::from(r.time_boot_ms) / 1000.0;
                if !self.clock(t) {
                    return Ok(false);
                }
                Ok(Self::store(
                    &mut self.state.rc_inputs_us,
                    ch,
                    t,
                    &mut self.stats,
                ))
            }
            M::EXTENDED_SYS_STATE(e) => {
                let landed = match e.landed_state {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
                    MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
                    MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::Takeoff,
                    MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
                    MavLandedState::MAV_LANDED_STATE_UNDEFINED => LandedState::Undefined,
                };
                let t = self.now_s();
                Ok(Self::store(
                    &mut self.state.landed_state,
                    landed,
                    t,
                    &mut self.stats,
                ))
            }
            M::HOME_POSITION(h) => {
                let lat_deg = f64::from(h.latitude) * 1e-7;
                let lon_deg = f64::from(h.longitude) * 1e-7;
                within(
                    lat_deg.abs() <= 90.0
                        && lon_deg.abs() <= 180.0
                        && !(h.latitude == 0 && h.longitude == 0),
                )?;
                let home = Geodetic::from_deg(lat_deg, lon_deg, f64::from(h.altitude) * 1e-3);
                let t = self.now_s();
                Self::store(&mut self.state.home, home, t, &mut self.stats);
                if self.configured_origin.is_none() {
                    let new = Reference {
                        origin: home,
                        source: ReferenceSource::Home,
                    };
                    match self.state.reference {
                        None => {
                            self.set_reference(new);
                            self.events.push(TelemetryEvent::ReferenceSet(new));
                        }
                        Some(old) => {
                            let moved_m = (old.origin.to_ecef_m() - home.to_ecef_m()).norm();
                            if moved_m > HOME_MOVED_M {
                                self.set_reference(new);
                                self.events.push(TelemetryEvent::ReferenceMoved {
                                    from: old,
                                    to: new,
                                    moved_m,
                                });
                            }
                        }
                    }
                }
                Ok(true)
            }
            M::SYS_STATUS(s) => {
                if s.voltage_battery == u16::MAX {
                    return Ok(false);
                }
                let t = self.now_s();
                let v = f64::from(s.voltage_battery) * 1e-3;
                Ok(Self::store(
                    &mut self.state.battery_voltage_v,
                    v,
                    t,
                    &mut self.stats,
                ))
            }
            M::STATUSTEXT(s) => {
                let text = printable_text(&s.text[..]);
                self.events.push(TelemetryEvent::StatusText {
                    severity: s.severity as u8,
                    text,
                });
                Ok(false)
            }
            _ => {
                self.stats.ignored += 1;
                Ok(false)
            }
        }
    }

    fn set_reference(&mut self, r: Reference) {
        self.state.reference = Some(r);
        self.frame = Some(LocalFrame::new(r.origin));
        // Re-express the held position in the new frame.
        if let (Some(p), Some(f)) = (self.state.position.as_mut(), self.frame.as_ref()) {
            p.value.ned_m = Some(f.ned_from_geodetic(&p.value.geodetic));
            p.value.height_m = Some(f.local_from_geodetic(&p.value.geodetic).height_m);
        }
    }

    /// Stores an attitude from either ATTITUDE or ATTITUDE_QUATERNION; the
    /// Euler angles are the sender's own where it sent them.
    fn attitude(
        &mut self,
        time_boot_ms: u32,
        (roll_rad, pitch_rad, yaw_rad): (f64, f64, f64),
        q: UnitQuaternion<f64>,
        rates_body_frd_radps: Vector3<f64>,
    ) -> bool {
        let att = Attitude {
            roll_rad,
            pitch_rad,
            yaw_rad: wrap_pi(yaw_rad),
            rates_body_frd_radps,
            q_body_to_ned: q,
        };
        let t = f64::from(time_boot_ms) * 1e-3;
        if !self.clock(t) {
            return false;
        }
        Self::store(&mut self.state.attitude, att, t, &mut self.stats)
    }

    fn rpm(&mut self, rpm: f64, source: RpmSource) -> Result<bool, Reject> {
        finite(&[rpm])?;
        // ArduPilot reports −1 for an RPM instance that is not configured.
        if rpm < 0.0 {
            return Ok(false);
        }
        within(rpm < 100_000.0)?;
        self.state.rpm_sources_seen.insert(source);
        let t = self.now_s();
        // One engine, several possible sources: keep to the preferred one
        // while it is fresh, so readings of different sensors never mix.
        if let Some(cur) = &self.state.engine_rpm {
            if source > cur.value.source && t - cur.t_s <= self.stale_after_s {
                return Ok(false);
            }
        }
        Ok(Self::store(
            &mut self.state.engine_rpm,
            EngineRpm { rpm, source },
            t,
            &mut self.stats,
        ))
    }

    fn accel_milli_g(
        &mut self,
        t_ms: u32,
        milli_g: [i16; 3],
        source: ImuSource,
    ) -> Result<bool, Reject> {
        let a = milli_g.map(|v| f64::from(v) * G_MPS2 * 1e-3);
        self.accel(
            f64::from(t_ms) * 1e-3,
            Vector3::new(a[0], a[1], a[2]),
            source,
        )
    }

    fn accel(&mut self, t_s: f64, accel: Vector3<f64>, source: ImuSource) -> Result<bool, Reject> {
        within(accel.norm() < 50.0 * G_MPS2)?;
        within(t_s.is_finite())?;
        // Keep to the preferred IMU while it is fresh.
        if let Some(cur) = &self.state.accel {
            let cur_fresh = t_s - cur.t_s <= self.stale_after_s;
            if source > cur.value.source && cur_fresh {
                return Ok(false);
            }
        }
        if !self.clock(t_s) {
            return Ok(false);
        }
        let value = BodyAccel {
            accel_body_frd_mps2: accel,
            source,
        };
        Ok(Self::store(
            &mut self.state.accel,
            value,
            t_s,
            &mut self.stats,
        ))
    }
}
