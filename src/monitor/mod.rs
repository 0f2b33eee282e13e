//! Capability auditing, the first level of MASC: notice that the engine has
//! failed — quickly and without false alarms — and switch to the engine-out
//! model. Pure: samples in, transitions out, time from the samples.
//!
//! Evidence (../shared/DESIGN.md, "Engine-failure detection"):
//! - **RPM** against what the commanded throttle should give: far below it
//!   while the throttle is above idle is the strongest sign.
//! - **Body-x specific force** (what the accelerometer reads along the
//!   fuselage, ≈ (thrust − drag)/m whatever the climb angle): with the engine
//!   out it falls to about −g/(L/D). A zoom climb or a dive does not move it
//!   much; losing thrust does.
//! - **Throttle** as context: a throttle chop gives exactly the same RPM and
//!   acceleration signature as a failure (see the recordings), so nothing is
//!   evidence while the throttle is at idle or has just been pulled back.
//!
//! With an RPM source, a failure needs low RPM *and* an acceleration that
//! does not contradict it (a sensor glitching to 0 while the aircraft keeps
//! its thrust is not a failure), or degraded RPM with low acceleration (a
//! partial failure). Without one, low acceleration alone, persisting longer.

pub mod feed;

use serde::Serialize;

use crate::model::atmosphere::density_kgm3;
use crate::params::aircraft::{RpmMap, DEFAULT_SPOOL_TIME_CONSTANT_S};
use crate::params::daemon::MonitorParams;
use crate::params::AircraftProfile;
use crate::units::G_MPS2;

/// RPM older than this is no longer a reading: the sensor has stopped.
pub const RPM_STALE_S: f64 = 1.0;
/// RPM below this fraction of the expected value counts as degraded (partial
/// thrust), not failed.
pub const RPM_DEGRADED_RATIO: f64 = 0.85;
/// Low-pass time constant of the specific force: turbulence is faster.
pub const ACCEL_FILTER_S: f64 = 0.25;
/// The specific force is "low" when it has lost more than this share of the
/// thrust the throttle should give...
pub const ACCEL_LOW_FRAC: f64 = 0.65;
/// ... and "normal" (contradicting a failure) when it has lost less than this.
pub const ACCEL_NORMAL_FRAC: f64 = 0.2;
/// Acceleration is only evidence when the expected thrust is at least this
/// share of the engine-out deceleration g/(L/D): at low throttle a failure
/// barely changes the specific force. 0.75 (0.78 m/s² on the c172p) makes
/// the "low" drop (65 % of it) three times the accelerometer map's worst
/// miss at throttle ≥ 0.4 (0.16 m/s²); at 0.5 a measured steady point at
/// 40 % throttle and 58 m/s read as a failure without RPM.
pub const ACCEL_MIN_THRUST_FRAC: f64 = 0.75;
/// While the throttle stands more than this below where it was within the
/// last [`THROTTLE_WINDOW_S`] (a cut), and for [`THROTTLE_HOLDOFF_S`] after,
/// the acceleration does not count — at most 2.5 s after a step down: long
/// enough for a throttle report that lags the IMU (VFR_HUD at 10 Hz, a frame
/// lost) to catch up, and no longer. After a cut the expectation is taken
/// at the new throttle at once while the engine's thrust decays with its
/// RPM, so the specific force reads *above* the expectation — no false
/// alarm to hold off. (It was 6 s: in rough air an autopilot's TECS moves
/// the throttle by 0.2 in a second or two, and a failure that followed such
/// a dip went undetected without RPM for 6 s more: 8.2 s worst on seed 3.)
pub const THROTTLE_CUT_FRAC: f64 = 0.15;
pub const THROTTLE_WINDOW_S: f64 = 2.0;
pub const THROTTLE_HOLDOFF_S: f64 = 0.5;

/// RPM that rose by more than this share of the expected RPM within
/// [`RPM_TREND_WINDOW_S`] is spooling up, not failing.
pub const RPM_RISE_FRAC: f64 = 0.1;
pub const RPM_TREND_WINDOW_S: f64 = 0.5;
/// An unhealthy spell longer than this restarts the recovery count, s.
pub const RECOVERY_RELAPSE_S: f64 = 0.5;

/// The engine's health.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Health {
    Nominal,
    Suspect,
    Failed,
    /// Thrust came back after a failure.
    Recovered,
}

/// The model the planner must use (the paper's D_j).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActiveModel {
    Nominal,
    EngineOut,
}

/// One set of simultaneous readings, in SI, on the vehicle clock. `None`
/// means "not available now" (absent or stale).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MonitorInput {
    pub t_s: f64,
    /// A fresh RPM reading, if one arrived since the last input.
    pub rpm: Option<f64>,
    pub throttle_frac: Option<f64>,
    /// Body-x specific force, m/s².
    pub accel_x_mps2: Option<f64>,
    pub airspeed_mps: Option<f64>,
    pub armed: bool,
    /// The autopilot says the aircraft is on the ground.
    pub on_ground: bool,
    pub height_agl_m: Option<f64>,
    /// Altitude above mean sea level, m: the air's density (ISA).
    pub altitude_msl_m: Option<f64>,
}

/// What the monitor saw when it changed state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Evidence {
    pub rpm: Option<f64>,
    pub expected_rpm: Option<f64>,
    /// The expectation's tolerance, a share of it (the map's accuracy).
    pub rpm_tolerance_frac: Option<f64>,
    pub throttle_frac: Option<f64>,
    /// Filtered body-x specific force.
    pub accel_x_mps2: Option<f64>,
    /// What a healthy engine would give at this throttle and airspeed.
    pub expected_accel_x_mps2: f64,
    pub rpm_low: bool,
    pub rpm_degraded: bool,
    pub accel_low: bool,
    /// No RPM source: decided from acceleration alone.
    pub accel_only: bool,
}

/// A change of health, with its evidence and how sure the monitor is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transition {
    pub t_s: f64,
    pub from: Health,
    pub to: Health,
    /// 0–1: 1.0 when low RPM and low acceleration agree, 0.9 when degraded
    /// RPM (spinning down, or a partial failure) and low acceleration agree,
    /// 0.8 low RPM, 0.7 degraded RPM, with an acceleration that does not
    /// contradict it, 0.6 acceleration only.
    pub confidence: f64,
    pub evidence: Evidence,
    pub model: ActiveModel,
}

/// Notices about the sensors, not the engine.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SensorNotice {
    RpmSourceSeen { t_s: f64 },
    RpmSourceLost { t_s: f64, silent_s: f64 },
}

/// The engine and airframe model the monitor compares against.
///
/// RPM: the profile's measured map (throttle × calibrated airspeed ×
/// density, [`RpmMap`]) or, without one, a straight line from idle to full
/// throttle. Either comes with a tolerance: the expectation's own error,
/// which the thresholds sit below, so that an engine turning what it
/// always turns is never "degraded" (../shared/DESIGN.md).
///
/// Body-x specific force f ≈ T/m − D(V)/m. The drag follows the parabolic
/// polar, D(V)/m = (g/E)·½((V/V*)² + (V*/V)²), with E the glide ratio and V*
/// the best-glide speed; the thrust is linear in throttle, scaled so that the
/// cruise reading (throttle, airspeed, f) of the profile comes out.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineExpectation {
    pub idle_rpm: f64,
    pub full_throttle_rpm: f64,
    pub rpm_map: Option<RpmMap>,
    /// How fast a healthy engine follows the throttle, s.
    pub spool_time_constant_s: f64,
    /// g/E: drag per mass at best glide, the engine-out deceleration.
    pub drag_min_mps2: f64,
    pub best_glide_mps: f64,
    /// Thrust per mass at full throttle, m/s².
    pub thrust_full_mps2: f64,
    pub cruise_airspeed_mps: f64,
}

/// The tolerance of the straight-line RPM law (no measured map), a share.
pub const LINEAR_RPM_TOLERANCE_FRAC: f64 = 0.05;

impl EngineExpectation {
    pub fn from_profile(p: &AircraftProfile) -> Self {
        let drag_min_mps2 = G_MPS2 / p.engine_out.glide_ratio;
        let best_glide_mps = p.engine_out.best_glide_airspeed_mps;
        let mut e = Self {
            idle_rpm: p.engine.idle_rpm,
            full_throttle_rpm: p.engine.full_throttle_rpm,
            rpm_map: p.engine.rpm_map.clone(),
            spool_time_constant_s: p
                .engine
                .spool_time_constant_s
                .unwrap_or(DEFAULT_SPOOL_TIME_CONSTANT_S),
            drag_min_mps2,
            best_glide_mps,
            thrust_full_mps2: 0.0,
            cruise_airspeed_mps: p.engine.cruise_airspeed_mps,
        };
        let thrust_cruise =
            p.engine.cruise_accel_x_mps2 + e.drag_mps2(p.engine.cruise_airspeed_mps);
        e.thrust_full_mps2 = (thrust_cruise / p.engine.cruise_throttle_frac).max(0.0);
        e
    }

    /// RPM a healthy engine turns, steady, at `throttle_frac`, calibrated
    /// airspeed `airspeed_mps` and density `density_kgm3` (either absent:
    /// the cruise airspeed, the map's reference density), with the
    /// expectation's tolerance as a share of it.
    pub fn rpm_expected(
        &self,
        throttle_frac: f64,
        airspeed_mps: Option<f64>,
        density_kgm3: Option<f64>,
    ) -> (f64, f64) {
        let th = throttle_frac.clamp(0.0, 1.0);
        match &self.rpm_map {
            Some(m) => m.at(
                th,
                airspeed_mps.unwrap_or(self.cruise_airspeed_mps),
                density_kgm3.unwrap_or(m.density_ref_kgm3),
            ),
            None => (
                self.idle_rpm + (self.full_throttle_rpm - self.idle_rpm) * th,
                LINEAR_RPM_TOLERANCE_FRAC,
            ),
        }
    }

    /// [`Self::rpm_expected`] at the cruise airspeed and reference density.
    pub fn rpm_at(&self, throttle_frac: f64) -> f64 {
        self.rpm_expected(throttle_frac, None, None).0
    }

    /// Drag per mass at equivalent airspeed `v_mps`.
    pub fn drag_mps2(&self, v_mps: f64) -> f64 {
        let r = (v_mps / self.best_glide_mps).max(0.2);
        self.drag_min_mps2 * 0.5 * (r * r + 1.0 / (r * r))
    }

    /// Thrust per mass a healthy engine gives at `throttle_frac`.
    pub fn thrust_mps2(&self, throttle_frac: f64) -> f64 {
        self.thrust_full_mps2 * throttle_frac.clamp(0.0, 1.0)
    }

    /// What the engine adds to the body-x specific force at this throttle,
    /// and the specific force with the engine out, m/s²: from the measured
    /// map when it has the accelerometer's readings (healthy minus the
    /// throttle-0 row), else the thrust line and the parabolic drag.
    pub fn accel_split(
        &self,
        throttle_frac: f64,
        airspeed_mps: f64,
        density_kgm3: Option<f64>,
    ) -> (f64, f64) {
        if let Some(m) = &self.rpm_map {
            let rho = density_kgm3.unwrap_or(m.density_ref_kgm3);
            if let (Some(on), Some(out)) = (
                m.accel_x_at(throttle_frac.clamp(0.0, 1.0), airspeed_mps, rho),
                m.accel_x_at(0.0, airspeed_mps, rho),
            ) {
                return ((on - out).max(0.0), out);
            }
        }
        (
            self.thrust_mps2(throttle_frac),
            -self.drag_mps2(airspeed_mps),
        )
    }
}

#[derive(Debug, Clone)]
pub struct Monitor {
    cfg: MonitorParams,
    engine: EngineExpectation,
    health: Health,
    last_t_s: Option<f64>,
    last_rpm: Option<(f64, f64)>, // (t_s, rpm)
    rpm_source: bool,
    accel_filt: Option<f64>,
    /// The throttle a healthy engine would have caught up with by now
    /// (the lever through the spool time constant).
    throttle_spooled: Option<f64>,
    /// The current evidence spell has seen low acceleration at least once.
    accel_low_seen: bool,
    /// (t_s, throttle) history over the last window.
    throttle_hist: std::collections::VecDeque<(f64, f64)>,
    throttle_cut_at: Option<f64>,
    evidence_since: Option<f64>,
    recovery_since: Option<f64>,
    /// Start of the current unhealthy spell during a recovery.
    relapse_since: Option<f64>,
    /// (t_s, rpm) over the last [`RPM_TREND_WINDOW_S`].
    rpm_hist: std::collections::VecDeque<(f64, f64)>,
    notices: Vec<SensorNotice>,
}

impl Monitor {
    pub fn new(cfg: MonitorParams, engine: EngineExpectation) -> Self {
        Self {
            cfg,
            engine,
            health: Health::Nominal,
            last_t_s: None,
            last_rpm: None,
            rpm_source: false,
            accel_filt: None,
            throttle_spooled: None,
            accel_low_seen: false,
            throttle_hist: std::collections::VecDeque::new(),
            throttle_cut_at: None,
            evidence_since: None,
            recovery_since: None,
            relapse_since: None,
            rpm_hist: std::collections::VecDeque::new(),
            notices: Vec::new(),
        }
    }

    pub fn health(&self) -> Health {
        self.health
    }

    /// Whether an RPM source is reporting (fresh within [`RPM_STALE_S`]).
    pub fn has_rpm_source(&self) -> bool {
        self.rpm_source
    }

    pub fn drain_notices(&mut self) -> Vec<SensorNotice> {
        std::mem::take(&mut self.notices)
    }

    /// Feeds one set of readings; returns the transition it caused, if any.
    pub fn update(&mut self, inp: &MonitorInput) -> Option<Transition> {
        let t = inp.t_s;
        if !t.is_finite() {
            return None;
        }
        let dt = match self.last_t_s {
            Some(prev) if t < prev => return None, // out of order: ignore
            Some(prev) => (t - prev).min(1.0),
            None => 0.0,
        };
        self.last_t_s = Some(t);

        // RPM: fresh readings, and whether the source is alive.
        if let Some(r) = inp.rpm.filter(|r| r.is_finite() && *r >= 0.0) {
            if !self.rpm_source {
                self.rpm_source = true;
                self.notices.push(SensorNotice::RpmSourceSeen { t_s: t });
            }
            self.last_rpm = Some((t, r));
            self.rpm_hist.push_back((t, r));
        }
        while self
            .rpm_hist
            .front()
            .is_some_and(|(ts, _)| t - ts > RPM_TREND_WINDOW_S)
        {
            self.rpm_hist.pop_front();
        }
        if let Some((tr, _)) = self.last_rpm {
            if self.rpm_source && t - tr > RPM_STALE_S {
                self.rpm_source = false;
                self.notices.push(SensorNotice::RpmSourceLost {
                    t_s: t,
                    silent_s: t - tr,
                });
            }
        }
        let rpm = self.last_rpm.filter(|_| self.rpm_source).map(|(_, r)| r);

        // Specific force, low-passed against turbulence.
        if let Some(a) = inp.accel_x_mps2.filter(|a| a.is_finite()) {
            self.accel_filt = Some(match self.accel_filt {
                Some(f) => f + (a - f) * (1.0 - (-dt / ACCEL_FILTER_S).exp()),
                None => a,
            });
        }

        // Throttle context: a recent cut makes deceleration expected.
        let throttle = inp
            .throttle_frac
            .filter(|x| x.is_finite())
            .map(|x| x.clamp(0.0, 1.0));
        if let Some(th) = throttle {
            self.throttle_hist.push_back((t, th));
            while self
                .throttle_hist
                .front()
                .is_some_and(|(ts, _)| t - ts > THROTTLE_WINDOW_S)
            {
                self.throttle_hist.pop_front();
            }
            let max_recent = self
                .throttle_hist
                .iter()
                .map(|(_, x)| *x)
                .fold(th, f64::max);
            if max_recent - th > THROTTLE_CUT_FRAC {
                self.throttle_cut_at = Some(t);
            }
        }
        let cut_recently = self
            .throttle_cut_at
            .is_some_and(|tc| t - tc < THROTTLE_HOLDOFF_S);
        let above_idle = throttle.is_some_and(|th| th > self.cfg.throttle_idle_frac);
        // What the engine should deliver now: after the lever goes up it
        // takes the spool time constant to get there (JSBSim's c172p: 63 %
        // of a 0.5 → 1.0 step in 1.3 s); after it comes down, at once (the
        // lower expectation is the one that cannot false-alarm).
        if let Some(th) = throttle {
            let a = 1.0 - (-dt / self.engine.spool_time_constant_s).exp();
            let spooled = self.throttle_spooled.map_or(th, |s| s + (th - s) * a);
            self.throttle_spooled = Some(spooled);
        }
        let throttle_eff = throttle.map(|th| self.throttle_spooled.map_or(th, |s| s.min(th)));

        let airspeed = inp.airspeed_mps.filter(|v| v.is_finite() && *v > 1.0);
        let density = inp
            .altitude_msl_m
            .filter(|h| h.is_finite())
            .map(density_kgm3);
        let expectation = throttle_eff.map(|th| self.engine.rpm_expected(th, airspeed, density));
        let expected_rpm = expectation.map(|(x, _)| x);
        // The lowest a healthy engine turns here, by the map's own accuracy:
        // the thresholds are shares of it.
        let healthy_floor_rpm = expectation.map(|(x, tol)| x * (1.0 - tol));
        let e = &self.engine;
        // An engine spooling up after the throttle was opened has low RPM too,
        // but rising: that is not evidence.
        let rpm_min_recent = self
            .rpm_hist
            .iter()
            .map(|(_, r)| *r)
            .fold(f64::INFINITY, f64::min);
        let rpm_rising = matches!((rpm, expected_rpm), (Some(r), Some(x)) if r > rpm_min_recent + RPM_RISE_FRAC * x);
        let rpm_low = above_idle
            && !rpm_rising
            && matches!((rpm, healthy_floor_rpm), (Some(r), Some(x)) if r < self.cfg.rpm_ratio_failed * x);
        let rpm_degraded = above_idle
            && !rpm_rising
            && matches!((rpm, healthy_floor_rpm), (Some(r), Some(x)) if r < RPM_DEGRADED_RATIO * x);
        // Thrust the throttle should be giving, and how much of it the
        // specific force shows (f − f_engine_out at this airspeed).
        let v = airspeed.unwrap_or(e.cruise_airspeed_mps);
        // No throttle reading: no thrust expected (the split at 0 is none).
        let (thrust_expected, engine_out_accel) =
            e.accel_split(throttle_eff.unwrap_or(0.0), v, density);
        let thrust_seen = self.accel_filt.map(|a| a - engine_out_accel);
        let accel_usable = above_idle
            && !cut_recently
            && thrust_expected >= ACCEL_MIN_THRUST_FRAC * e.drag_min_mps2;
        let accel_low =
            accel_usable && thrust_seen.is_some_and(|t| t < ACCEL_LOW_FRAC * thrust_expected);
        let accel_normal =
            thrust_seen.is_some_and(|t| t >= (1.0 - ACCEL_NORMAL_FRAC) * thrust_expected);
        let accel_only = !self.rpm_source;
        let evidence = Evidence {
            rpm,
            expected_rpm,
            rpm_tolerance_frac: expectation.map(|(_, tol)| tol),
            throttle_frac: throttle,
            accel_x_mps2: self.accel_filt,
            expected_accel_x_mps2: thrust_expected + engine_out_accel,
            rpm_low,
            rpm_degraded,
            accel_low,
            accel_only,
        };
        // A spell of evidence: RPM below what this engine turns here, and an
        // acceleration that never contradicts it (a sensor reading 0 while
        // the aircraft keeps its thrust is not a failure). It becomes a
        // failure once it has lasted the persistence; low acceleration at
        // any moment of the spell raises the confidence. Turbulence moves
        // the specific force about (a gust is seconds long, the filter
        // 0.25 s), so agreement is asked of the spell, not of every sample,
        // while the RPM — which the map predicts to a few per cent — must
        // hold all along.
        let (spell, confidence, persistence) = if self.rpm_source {
            let spell = (rpm_low || rpm_degraded) && !accel_normal;
            if spell && accel_low {
                self.accel_low_seen = true;
            }
            let confidence = match (rpm_low, self.accel_low_seen) {
                (true, true) => 1.0,
                // A propeller still spinning down, or a partial failure.
                (false, true) => 0.9,
                // Nothing to confirm it (no IMU, or thrust too small to
                // see) but nothing against it either: RPM alone, far gone
                // or 15 % below the lowest a healthy engine turns here (the
                // map is good to 3 % at cruise power: 0 suspicions in 1096
                // flight-minutes of the no-failure campaign). Waiting for
                // the acceleration to agree cost seconds after a failure:
                // a decelerating aircraft pitching up to hold height reads
                // more specific force than a steady glide at that speed.
                (true, false) => 0.8,
                (false, false) => 0.7,
            };
            (spell, confidence, self.cfg.failed_persistence_s)
        } else {
            (accel_low, 0.6, self.cfg.accel_only_persistence_s)
        };
        if !spell {
            self.accel_low_seen = false;
        }

        // Never while disarmed, on the ground, or in the last metres.
        let inhibited = !inp.armed
            || inp.on_ground
            || inp
                .height_agl_m
                .is_some_and(|h| h < self.cfg.min_height_above_ground_m);

        let from = self.health;
        match self.health {
            Health::Nominal | Health::Suspect | Health::Recovered => {
                if spell && !inhibited {
                    let since = *self.evidence_since.get_or_insert(t);
                    let held = t - since;
                    if held >= persistence {
                        self.health = Health::Failed;
                        self.recovery_since = None;
                    } else if held >= self.cfg.suspect_persistence_s
                        && self.health != Health::Suspect
                    {
                        self.health = Health::Suspect;
                    }
                } else {
                    self.evidence_since = None;
                    if self.health == Health::Suspect {
                        self.health = Health::Nominal;
                    }
                }
            }
            Health::Failed => {
                // Back when RPM (or, without RPM, the acceleration) is healthy
                // again with the throttle up, for long enough.
                let healthy = if self.rpm_source {
                    above_idle
                        && matches!((rpm, healthy_floor_rpm), (Some(r), Some(x)) if r >= RPM_DEGRADED_RATIO * x)
                } else {
                    above_idle && accel_normal
                };
                if healthy {
                    self.relapse_since = None;
                    let since = *self.recovery_since.get_or_insert(t);
                    if t - since >= self.cfg.recovery_persistence_s {
                        self.health = Health::Recovered;
                        self.evidence_since = None;
                    }
                } else {
                    // A single bad sample (a throttle step the RPM has not
                    // caught up with) does not restart the count; a relapse does.
                    let relapse = *self.relapse_since.get_or_insert(t);
                    if t - relapse > RECOVERY_RELAPSE_S {
                        self.recovery_since = None;
                    }
                }
            }
        }
        (self.health != from).then(|| Transition {
            t_s: t,
            from,
            to: self.health,
            confidence: if self.health == Health::Failed {
                confidence
            } else {
                1.0
            },
            evidence,
            model: if self.health == Health::Failed {
                ActiveModel::EngineOut
            } else {
                ActiveModel::Nominal
            },
        })
    }
}

#[cfg(test)]
mod tests;
