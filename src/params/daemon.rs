//! The daemon's parameter file (`params/masc.toml`), loaded in layers: the
//! file, then environment variables `MASC__SECTION__KEY`, then command-line
//! overrides `section.key=value`. Every key is documented in the shipped file.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::check::{from_config, Checker, ParamError};
use crate::link::ConnectionString;

/// The top of `guidance.final_slope_margin_frac`'s range (and of the margin
/// rough air may raise it to, `planner::setup::MAX_ROUGH_AIR_MARGIN_FRAC`).
pub const FINAL_SLOPE_MARGIN_MAX_FRAC: f64 = 0.5;

/// All daemon parameters, in SI units (degrees only where a person types them).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonParams {
    pub link: LinkParams,
    pub telemetry: TelemetryParams,
    pub monitor: MonitorParams,
    pub envelope: EnvelopeParams,
    pub guidance: GuidanceParams,
    pub control: ControlParams,
    pub planner: PlannerParams,
    pub executive: ExecutiveParams,
    pub sites: SitesParams,
    /// Where the file was read from; relative paths inside it resolve here.
    #[serde(skip)]
    pub source: PathBuf,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    pub connect: ConnectionString,
    pub system_id: u8,
    pub component_id: u8,
    /// 0 = follow the first autopilot heard.
    pub autopilot_system_id: u8,
    pub heartbeat_rate_hz: f64,
    pub heartbeat_timeout_s: f64,
    pub reconnect_backoff_min_s: f64,
    pub reconnect_backoff_max_s: f64,
    pub command_ack_timeout_s: f64,
    pub command_retries: u32,
    /// MAVLink 2 signing key file (32 bytes raw or 64 hex digits, mode 600),
    /// relative to this file; "" = no signing.
    pub signing_key_file: String,
    /// With a key: refuse unsigned frames (and frames signed otherwise).
    pub signing_required: bool,
    /// Link id in our signatures.
    pub signing_link_id: u8,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TelemetryParams {
    pub attitude_rate_hz: f64,
    pub position_rate_hz: f64,
    pub imu_rate_hz: f64,
    pub rpm_rate_hz: f64,
    pub vfr_hud_rate_hz: f64,
    pub wind_rate_hz: f64,
    pub servo_output_rate_hz: f64,
    pub status_rate_hz: f64,
    pub rate_check_period_s: f64,
    pub rate_tolerance_frac: f64,
    pub stale_after_s: f64,
    pub position_jump_max_m: f64,
    /// "home" (the autopilot's HOME_POSITION) or "configured".
    pub origin: OriginSource,
    pub origin_lat_deg: Option<f64>,
    pub origin_lon_deg: Option<f64>,
    pub origin_alt_m: Option<f64>,
    /// Output channel (1–8) that drives the throttle; 0 = none (use VFR_HUD).
    pub throttle_servo_channel: u8,
    pub throttle_pwm_min_us: f64,
    pub throttle_pwm_max_us: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OriginSource {
    Home,
    Configured,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonitorParams {
    pub rpm_ratio_failed: f64,
    pub throttle_idle_frac: f64,
    pub suspect_persistence_s: f64,
    pub failed_persistence_s: f64,
    pub accel_only_persistence_s: f64,
    pub recovery_persistence_s: f64,
    pub min_height_above_ground_m: f64,
    pub on_recovery: RecoveryAction,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecoveryAction {
    HandBack,
    ContinueGlide,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeParams {
    pub bank_max_deg: f64,
    pub pitch_min_deg: f64,
    pub pitch_max_deg: f64,
    pub min_airspeed_over_stall_frac: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GuidanceParams {
    pub lookahead_m: f64,
    pub loiter_lead_angle_deg: f64,
    pub phase_hysteresis_m: f64,
    pub final_length_turn_radii: f64,
    pub touchdown_frac: f64,
    pub final_slope_margin_frac: f64,
    pub s_turn_max_deg: f64,
    pub s_turn_wide_max_deg: f64,
    /// The share of the sinking air measured in the glide
    /// (`executive::netto`) that the rest of the pattern is flown for
    /// (0: none, the still-air pattern; 1: all of it).
    pub measured_sink_frac: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    pub setpoint_rate_hz: f64,
    pub course_kp_rad_per_rad: f64,
    pub course_ki_rad_per_rad_s: f64,
    pub speed_kp_rad_per_mps: f64,
    pub speed_ki_rad_per_mps_s: f64,
    pub antiwindup_alpha: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerParams {
    /// Profile name: `aircraft/<name>.toml` next to this file.
    pub aircraft: String,
    /// Sites file, relative to this file; empty = none (give one with --sites).
    pub sites_file: String,
    pub step_s: f64,
    pub replan_period_s: f64,
    /// Time constant of the running mean of the autopilot's wind estimate
    /// that the planner and guidance use, s (0 = the latest estimate).
    pub wind_mean_time_constant_s: f64,
    pub arrival_margin_min_m: f64,
    pub touchdown_max_frac: f64,
    pub max_glide_time_s: f64,
    pub selection: SiteSelection,
    pub wind_samples: u32,
    pub min_safe_probability: f64,
    /// The calibration of the safe-landing estimate (`planner::calibration`):
    /// sample shares (0 to 1, rising) ...
    pub calibration_share: Vec<f64>,
    /// ... and the probabilities they map to (0–1, never falling).
    pub calibration_probability: Vec<f64>,
    pub vertical_air_per_roughness: f64,
    pub vertical_air_min_mps: f64,
    /// The final's slope margin is at least this many σ of the vertical air
    /// the probability samples meet (`vertical_air_per_roughness` × the
    /// roughness, at least `vertical_air_min_mps`), as a share of the
    /// glide's sink (up to 0.5).
    pub vertical_air_margin_sigmas: f64,
    pub risk_weight_s: f64,
    /// Ranking: seconds of landing time one knot of ground-level tailwind
    /// at the runway costs (a knot of headwind earns as much).
    pub tailwind_weight_s_per_kt: f64,
    /// Ranking: seconds one knot of crosswind costs.
    pub crosswind_weight_s_per_kt: f64,
}

impl PlannerParams {
    /// The calibration of the safe-landing estimate these keys describe.
    pub fn calibration(
        &self,
    ) -> Result<
        crate::planner::calibration::Calibration,
        crate::planner::calibration::CalibrationError,
    > {
        crate::planner::calibration::Calibration::new(
            self.calibration_share.clone(),
            self.calibration_probability.clone(),
        )
    }
}

/// The executive: when and how the daemon takes and gives back control.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecutiveParams {
    /// false = advise only: plan and report, never command.
    pub take_control: bool,
    /// PX4: setpoints streamed this long before the OFFBOARD switch, s.
    pub prime_setpoints_s: f64,
    /// A mode change not seen in HEARTBEAT within this long is sent again, s.
    pub mode_confirm_timeout_s: f64,
    /// Mode-change attempts (refused or unconfirmed) before giving up.
    pub takeover_attempts: u32,
    /// While in control, the last target is sent again when telemetry has
    /// produced none for this long, s (far below the autopilot's timeout).
    pub stream_gap_max_s: f64,
    /// Site flown when none is feasible; "" = the one with the best margin.
    pub fallback_site: String,
    /// Fly this site whatever the plan says, never switch ("" = plan).
    /// For validation flights (the planner's verdict against the outcome).
    pub pin_site: String,
    /// RC channel (1–18) of the pilot's override switch; 0 = none.
    pub rc_override_channel: u8,
    /// PWM at or above which that switch means "pilot has control", µs.
    pub rc_override_pwm_us: f64,
    /// On a clean hand-back (shutdown, engine recovered) ask the autopilot
    /// to return to the mode it was in before the takeover.
    pub restore_mode_on_hand_back: bool,
    /// Least time between two STATUSTEXTs to the ground station, s.
    pub statustext_interval_s: f64,
    /// NAMED_VALUE_FLOAT (margin, phase) period, s.
    pub named_value_period_s: f64,
    /// ArduPlane: MAV_CMD_GUIDED_CHANGE_HEADING toward the carrot this often, s.
    pub heading_command_period_s: f64,
    /// Landed at or below this height above the runway at about the touchdown
    /// airspeed, or held there 1 s at any speed (`LiveGlide::touchdown`), m.
    pub landed_height_m: f64,
    /// The site flown is left only when infeasible in this many re-plans
    /// running (`executive::decision`).
    pub abandon_after_replans: u32,
    /// ... or at once when it misses by this much, m.
    pub abandon_at_once_miss_m: f64,
    /// A site left earlier is taken again once feasible this many re-plans running.
    pub take_back_after_replans: u32,
    /// Any other site is switched to only once feasible this many re-plans
    /// running (`executive::decision`).
    pub switch_to_after_replans: u32,
    /// ... and, against a site infeasible on its estimated probability of a
    /// safe landing alone, with one at least this much higher.
    pub switch_probability_gain: f64,
}

/// Candidate sites kept on the autopilot: its rally points, downloaded
/// with the MAVLink mission protocol (`link::mission`) and flown as
/// landing fields (`rally`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SitesParams {
    /// Download the autopilot's rally points and plan over them too.
    pub use_rally_points: bool,
    /// The list is downloaded again this long after the last attempt, s.
    pub rally_refresh_s: f64,
    /// A request of the mission protocol unanswered this long is sent
    /// again, s (the protocol recommends 1.5 s).
    pub rally_request_timeout_s: f64,
    /// Re-sends of one request before the download is given up.
    pub rally_retries: u32,
    /// A rally field's length, m: the open ground the point marks, centred
    /// on it; the landing direction is the planner's (into the wind).
    pub rally_field_length_m: f64,
    /// A rally field's width, m.
    pub rally_field_width_m: f64,
    /// Ground kept clear of the field's edges on every side (fences,
    /// ditches, rough margins), m: the usable surface is the field less this.
    pub rally_surface_margin_m: f64,
    /// What a rally point's altitude means.
    pub rally_altitude: RallyAltitude,
    /// A field whose elevation differs from home's by more than this is
    /// refused, m: with `rally_altitude = "elevation"` its altitude is
    /// almost surely a loiter altitude (or an AMSL 0 meant as "on the
    /// ground"), not the ground's elevation.
    pub rally_max_from_home_m: f64,
}

/// What a rally point's altitude is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RallyAltitude {
    /// The ground's elevation, in the item's frame (AMSL, or above home).
    Elevation,
    /// The altitude the autopilot's RTL loiters at (ArduPilot's and PX4's
    /// meaning); the ground is taken at home's elevation (flat terrain).
    Loiter,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SiteSelection {
    ShortestTime,
    LargestMargin,
}

impl DaemonParams {
    /// Loads `file`, then `MASC__SECTION__KEY` environment variables, then
    /// `overrides` (`section.key=value`), and validates the result.
    ///
    /// # Errors
    /// The file cannot be read or parsed, a key is unknown or of the wrong type,
    /// or a value is out of range (all such values are reported together).
    pub fn load(file: &Path, overrides: &[(String, String)]) -> Result<Self, ParamError> {
        Self::load_with_env(file, overrides, std::env::vars())
    }

    /// [`DaemonParams::load`] with the environment given explicitly (tests).
    ///
    /// # Errors
    /// As [`DaemonParams::load`].
    pub fn load_with_env(
        file: &Path,
        overrides: &[(String, String)],
        env: impl IntoIterator<Item = (String, String)>,
    ) -> Result<Self, ParamError> {
        let env: config::Map<String, String> = env
            .into_iter()
            .filter(|(k, _)| k.starts_with("MASC__"))
            .collect();
        let mut builder = config::Config::builder()
            .add_source(config::File::from(file).format(config::FileFormat::Toml))
            .add_source(
                config::Environment::with_prefix("MASC")
                    .prefix_separator("__")
                    .separator("__")
                    .try_parsing(true)
                    .source(Some(env)),
            );
        for (key, value) in overrides {
            builder = builder
                .set_override(key.as_str(), value.as_str())
                .map_err(|e| from_config(file, e))?;
        }
        let merged = builder.build().map_err(|e| from_config(file, e))?;
        let mut params: DaemonParams =
            merged.try_deserialize().map_err(|e| from_config(file, e))?;
        params.source = file.to_path_buf();
        params.validate()?;
        Ok(params)
    }

    /// Directory that relative paths in the file are resolved against.
    pub fn base_dir(&self) -> &Path {
        self.source.parent().unwrap_or_else(|| Path::new("."))
    }

    /// Path of the aircraft profile this file names.
    pub fn aircraft_path(&self) -> PathBuf {
        self.profile_path(&self.planner.aircraft)
    }

    /// Path of the profile `name`: `aircraft/<name>.toml` next to this file
    /// (a scenario names its own aircraft).
    pub fn profile_path(&self, name: &str) -> PathBuf {
        self.base_dir()
            .join("aircraft")
            .join(format!("{name}.toml"))
    }

    /// Path of the signing key file, if one is named.
    pub fn signing_key_path(&self) -> Option<PathBuf> {
        (!self.link.signing_key_file.is_empty())
            .then(|| self.base_dir().join(&self.link.signing_key_file))
    }

    /// Path of the sites file, if one is named.
    pub fn sites_path(&self) -> Option<PathBuf> {
        (!self.planner.sites_file.is_empty())
            .then(|| self.base_dir().join(&self.planner.sites_file))
    }

    fn validate(&self) -> Result<(), ParamError> {
        let mut c = Checker::new(&self.source);
        let l = &self.link;
        c.range_int("link.system_id", l.system_id.into(), "", 1, 255);
        c.range_int("link.component_id", l.component_id.into(), "", 1, 255);
        c.range(
            "link.heartbeat_rate_hz",
            l.heartbeat_rate_hz,
            "Hz",
            0.2,
            10.0,
        );
        c.range(
            "link.heartbeat_timeout_s",
            l.heartbeat_timeout_s,
            "s",
            1.0,
            30.0,
        );
        c.range(
            "link.reconnect_backoff_min_s",
            l.reconnect_backoff_min_s,
            "s",
            0.05,
            10.0,
        );
        c.range(
            "link.reconnect_backoff_max_s",
            l.reconnect_backoff_max_s,
            "s",
            0.05,
            120.0,
        );
        if l.reconnect_backoff_max_s < l.reconnect_backoff_min_s {
            c.invalid(
                "link.reconnect_backoff_max_s",
                l.reconnect_backoff_max_s,
                format!(
                    "must be at least link.reconnect_backoff_min_s ({} s)",
                    l.reconnect_backoff_min_s
                ),
            );
        }
        c.range(
            "link.command_ack_timeout_s",
            l.command_ack_timeout_s,
            "s",
            0.05,
            10.0,
        );
        c.range_int("link.command_retries", l.command_retries.into(), "", 0, 20);
        if l.signing_required && l.signing_key_file.is_empty() {
            c.invalid(
                "link.signing_required",
                "true",
                "needs link.signing_key_file",
            );
        }

        let t = &self.telemetry;
        // ArduPlane refuses intervals above its 50 Hz scheduler (measured: 50 Hz
        // DENIED, 40 Hz honoured), so 40 Hz is the ceiling for every stream.
        for (key, v) in [
            ("telemetry.attitude_rate_hz", t.attitude_rate_hz),
            ("telemetry.position_rate_hz", t.position_rate_hz),
            ("telemetry.imu_rate_hz", t.imu_rate_hz),
            ("telemetry.rpm_rate_hz", t.rpm_rate_hz),
            ("telemetry.vfr_hud_rate_hz", t.vfr_hud_rate_hz),
            ("telemetry.wind_rate_hz", t.wind_rate_hz),
            ("telemetry.servo_output_rate_hz", t.servo_output_rate_hz),
            ("telemetry.status_rate_hz", t.status_rate_hz),
        ] {
            c.range(key, v, "Hz", 0.5, 40.0);
        }
        c.range(
            "telemetry.rate_check_period_s",
            t.rate_check_period_s,
            "s",
            1.0,
            60.0,
        );
        c.range(
            "telemetry.rate_tolerance_frac",
            t.rate_tolerance_frac,
            "",
            0.1,
            1.0,
        );
        c.range("telemetry.stale_after_s", t.stale_after_s, "s", 0.05, 5.0);
        c.range(
            "telemetry.position_jump_max_m",
            t.position_jump_max_m,
            "m",
            5.0,
            1000.0,
        );
        match t.origin {
            OriginSource::Configured => {
                for (key, v) in [
                    ("telemetry.origin_lat_deg", t.origin_lat_deg),
                    ("telemetry.origin_lon_deg", t.origin_lon_deg),
                    ("telemetry.origin_alt_m", t.origin_alt_m),
                ] {
                    if v.is_none() {
                        c.invalid(
                            key,
                            "(absent)",
                            "required when telemetry.origin = \"configured\"",
                        );
                    }
                }
            }
            OriginSource::Home => {}
        }
        if let Some(v) = t.origin_lat_deg {
            c.range("telemetry.origin_lat_deg", v, "deg", -90.0, 90.0);
        }
        if let Some(v) = t.origin_lon_deg {
            c.range("telemetry.origin_lon_deg", v, "deg", -180.0, 180.0);
        }
        if let Some(v) = t.origin_alt_m {
            c.range("telemetry.origin_alt_m", v, "m", -500.0, 9000.0);
        }
        c.range_int(
            "telemetry.throttle_servo_channel",
            t.throttle_servo_channel.into(),
            "",
            0,
            8,
        );
        c.range(
            "telemetry.throttle_pwm_min_us",
            t.throttle_pwm_min_us,
            "us",
            500.0,
            2500.0,
        );
        c.range(
            "telemetry.throttle_pwm_max_us",
            t.throttle_pwm_max_us,
            "us",
            500.0,
            2500.0,
        );
        if t.throttle_pwm_max_us <= t.throttle_pwm_min_us {
            c.invalid(
                "telemetry.throttle_pwm_max_us",
                t.throttle_pwm_max_us,
                format!(
                    "must exceed telemetry.throttle_pwm_min_us ({} us)",
                    t.throttle_pwm_min_us
                ),
            );
        }

        let m = &self.monitor;
        c.range(
            "monitor.rpm_ratio_failed",
            m.rpm_ratio_failed,
            "",
            0.01,
            0.9,
        );
        c.range(
            "monitor.throttle_idle_frac",
            m.throttle_idle_frac,
            "",
            0.0,
            0.5,
        );
        c.range(
            "monitor.suspect_persistence_s",
            m.suspect_persistence_s,
            "s",
            0.0,
            5.0,
        );
        c.range(
            "monitor.failed_persistence_s",
            m.failed_persistence_s,
            "s",
            0.1,
            10.0,
        );
        c.range(
            "monitor.accel_only_persistence_s",
            m.accel_only_persistence_s,
            "s",
            0.5,
            20.0,
        );
        c.range(
            "monitor.recovery_persistence_s",
            m.recovery_persistence_s,
            "s",
            0.5,
            30.0,
        );
        c.range(
            "monitor.min_height_above_ground_m",
            m.min_height_above_ground_m,
            "m",
            0.0,
            500.0,
        );

        let e = &self.envelope;
        c.range("envelope.bank_max_deg", e.bank_max_deg, "deg", 5.0, 60.0);
        c.range("envelope.pitch_min_deg", e.pitch_min_deg, "deg", -45.0, 0.0);
        c.range("envelope.pitch_max_deg", e.pitch_max_deg, "deg", 0.0, 30.0);
        c.range(
            "envelope.min_airspeed_over_stall_frac",
            e.min_airspeed_over_stall_frac,
            "",
            1.05,
            2.0,
        );

        let g = &self.guidance;
        c.range("guidance.lookahead_m", g.lookahead_m, "m", 5.0, 2000.0);
        c.range(
            "guidance.loiter_lead_angle_deg",
            g.loiter_lead_angle_deg,
            "deg",
            5.0,
            90.0,
        );
        c.range(
            "guidance.final_slope_margin_frac",
            g.final_slope_margin_frac,
            "",
            0.0,
            FINAL_SLOPE_MARGIN_MAX_FRAC,
        );
        c.range(
            "guidance.s_turn_max_deg",
            g.s_turn_max_deg,
            "deg",
            0.0,
            60.0,
        );
        c.range(
            "guidance.s_turn_wide_max_deg",
            g.s_turn_wide_max_deg,
            "deg",
            0.0,
            89.0,
        );
        c.range(
            "guidance.measured_sink_frac",
            g.measured_sink_frac,
            "",
            0.0,
            1.0,
        );
        c.range(
            "guidance.phase_hysteresis_m",
            g.phase_hysteresis_m,
            "m",
            0.0,
            200.0,
        );

        let k = &self.control;
        c.range(
            "control.setpoint_rate_hz",
            k.setpoint_rate_hz,
            "Hz",
            10.0,
            50.0,
        );
        c.range(
            "control.course_kp_rad_per_rad",
            k.course_kp_rad_per_rad,
            "rad/rad",
            0.0,
            10.0,
        );
        c.range(
            "control.course_ki_rad_per_rad_s",
            k.course_ki_rad_per_rad_s,
            "rad/(rad s)",
            0.0,
            5.0,
        );
        c.range(
            "control.speed_kp_rad_per_mps",
            k.speed_kp_rad_per_mps,
            "rad/(m/s)",
            0.0,
            1.0,
        );
        c.range(
            "control.speed_ki_rad_per_mps_s",
            k.speed_ki_rad_per_mps_s,
            "rad/(m/s s)",
            0.0,
            1.0,
        );
        c.range(
            "control.antiwindup_alpha",
            k.antiwindup_alpha,
            "",
            0.0,
            0.95,
        );

        let p = &self.planner;
        c.profile_name("planner.aircraft", &p.aircraft);
        c.range("planner.step_s", p.step_s, "s", 0.01, 1.0);
        c.range(
            "planner.replan_period_s",
            p.replan_period_s,
            "s",
            0.5,
            120.0,
        );
        c.range(
            "planner.wind_mean_time_constant_s",
            p.wind_mean_time_constant_s,
            "s",
            0.0,
            300.0,
        );
        c.range(
            "planner.arrival_margin_min_m",
            p.arrival_margin_min_m,
            "m",
            0.0,
            1000.0,
        );
        c.range(
            "planner.touchdown_max_frac",
            p.touchdown_max_frac,
            "",
            0.1,
            1.0,
        );
        c.range(
            "planner.max_glide_time_s",
            p.max_glide_time_s,
            "s",
            60.0,
            7200.0,
        );
        c.range_int("planner.wind_samples", p.wind_samples.into(), "", 1, 256);
        c.range(
            "planner.min_safe_probability",
            p.min_safe_probability,
            "",
            0.0,
            1.0,
        );
        use crate::planner::calibration::CalibrationError;
        match p.calibration() {
            Ok(_) => {}
            Err(CalibrationError::Share(why)) => c.invalid(
                "planner.calibration_share",
                format!("{:?}", p.calibration_share),
                why,
            ),
            Err(CalibrationError::Probability(why)) => c.invalid(
                "planner.calibration_probability",
                format!(
                    "{:?} at shares {:?}",
                    p.calibration_probability, p.calibration_share
                ),
                why,
            ),
        }
        c.range(
            "planner.vertical_air_per_roughness",
            p.vertical_air_per_roughness,
            "m/s per m/s",
            0.0,
            3.0,
        );
        c.range(
            "planner.vertical_air_min_mps",
            p.vertical_air_min_mps,
            "m/s",
            0.0,
            3.0,
        );
        c.range(
            "planner.vertical_air_margin_sigmas",
            p.vertical_air_margin_sigmas,
            "",
            0.0,
            4.0,
        );
        c.range("planner.risk_weight_s", p.risk_weight_s, "s", 0.0, 3600.0);
        c.range(
            "planner.tailwind_weight_s_per_kt",
            p.tailwind_weight_s_per_kt,
            "s/kt",
            0.0,
            300.0,
        );
        c.range(
            "planner.crosswind_weight_s_per_kt",
            p.crosswind_weight_s_per_kt,
            "s/kt",
            0.0,
            300.0,
        );

        let x = &self.executive;
        c.range(
            "executive.prime_setpoints_s",
            x.prime_setpoints_s,
            "s",
            1.0,
            5.0,
        );
        c.range(
            "executive.mode_confirm_timeout_s",
            x.mode_confirm_timeout_s,
            "s",
            0.5,
            10.0,
        );
        c.range_int(
            "executive.takeover_attempts",
            x.takeover_attempts.into(),
            "",
            1,
            20,
        );
        // PX4 leaves OFFBOARD 1 s after the last setpoint: the guard must
        // fire well inside that.
        c.range(
            "executive.stream_gap_max_s",
            x.stream_gap_max_s,
            "s",
            0.05,
            0.5,
        );
        c.range_int(
            "executive.rc_override_channel",
            x.rc_override_channel.into(),
            "",
            0,
            18,
        );
        c.range(
            "executive.rc_override_pwm_us",
            x.rc_override_pwm_us,
            "us",
            800.0,
            2200.0,
        );
        c.range(
            "executive.statustext_interval_s",
            x.statustext_interval_s,
            "s",
            0.1,
            10.0,
        );
        c.range(
            "executive.named_value_period_s",
            x.named_value_period_s,
            "s",
            0.1,
            10.0,
        );
        c.range(
            "executive.heading_command_period_s",
            x.heading_command_period_s,
            "s",
            0.2,
            2.5,
        );
        c.range(
            "executive.landed_height_m",
            x.landed_height_m,
            "m",
            0.05,
            5.0,
        );
        c.range_int(
            "executive.abandon_after_replans",
            x.abandon_after_replans.into(),
            "",
            1,
            20,
        );
        c.range(
            "executive.abandon_at_once_miss_m",
            x.abandon_at_once_miss_m,
            "m",
            0.0,
            10_000.0,
        );
        c.range_int(
            "executive.take_back_after_replans",
            x.take_back_after_replans.into(),
            "",
            1,
            20,
        );
        c.range_int(
            "executive.switch_to_after_replans",
            x.switch_to_after_replans.into(),
            "",
            1,
            20,
        );
        c.range(
            "executive.switch_probability_gain",
            x.switch_probability_gain,
            "",
            0.0,
            1.0,
        );
        let r = &self.sites;
        c.range("sites.rally_refresh_s", r.rally_refresh_s, "s", 2.0, 3600.0);
        c.range(
            "sites.rally_request_timeout_s",
            r.rally_request_timeout_s,
            "s",
            0.1,
            10.0,
        );
        c.range_int("sites.rally_retries", r.rally_retries.into(), "", 0, 20);
        c.range(
            "sites.rally_field_length_m",
            r.rally_field_length_m,
            "m",
            50.0,
            5000.0,
        );
        c.range(
            "sites.rally_field_width_m",
            r.rally_field_width_m,
            "m",
            10.0,
            1000.0,
        );
        c.range(
            "sites.rally_surface_margin_m",
            r.rally_surface_margin_m,
            "m",
            0.0,
            200.0,
        );
        // The usable surface must remain a field a landing fits on.
        for (key, size_m, least_m) in [
            ("width", r.rally_field_width_m, 5.0),
            ("length", r.rally_field_length_m, 40.0),
        ] {
            if size_m - 2.0 * r.rally_surface_margin_m < least_m {
                c.invalid(
                    "sites.rally_surface_margin_m",
                    r.rally_surface_margin_m,
                    format!(
                        "leaves less than {least_m} m of the {size_m} m field {key} (sites.rally_field_{key}_m)"
                    ),
                );
            }
        }
        c.range(
            "sites.rally_max_from_home_m",
            r.rally_max_from_home_m,
            "m",
            0.0,
            5000.0,
        );
        c.finish()
    }
}
