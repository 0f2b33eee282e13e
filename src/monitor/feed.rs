//! From the vehicle-state snapshot to the monitor's inputs: what is fresh,
//! on the vehicle clock.

use super::MonitorInput;
use crate::telemetry::state::LandedState;
use crate::telemetry::VehicleState;

/// Remembers which RPM reading was already handed to the monitor.
#[derive(Debug, Clone, Default)]
pub struct MonitorFeed {
    last_rpm_t_s: Option<f64>,
    last_t_s: Option<f64>,
}

impl MonitorFeed {
    pub fn new() -> Self {
        Self::default()
    }

    /// The monitor input for the snapshot, or `None` when the vehicle clock
    /// has not moved since the last one. Values older than `stale_after_s`
    /// are left out; height above ground is the autopilot's height above home
    /// (flat ground at home, as SITL flies it) unless `ground_height_m` gives
    /// the ground in the local frame.
    pub fn input(
        &mut self,
        s: &VehicleState,
        stale_after_s: f64,
        ground_height_m: Option<f64>,
    ) -> Option<MonitorInput> {
        let t = s.t_s?;
        if self.last_t_s.is_some_and(|prev| t <= prev) {
            return None;
        }
        self.last_t_s = Some(t);
        let rpm = s
            .engine_rpm
            .filter(|r| self.last_rpm_t_s.is_none_or(|lt| r.t_s > lt));
        if let Some(r) = rpm {
            self.last_rpm_t_s = Some(r.t_s);
        }
        let pos = s.fresh(&s.position, stale_after_s.max(1.0));
        let height_agl_m = pos.map(|p| match (ground_height_m, p.height_m) {
            (Some(g), Some(h)) => h - g,
            _ => p.alt_rel_home_m,
        });
        Some(MonitorInput {
            t_s: t,
            rpm: rpm.map(|r| r.value.rpm),
            throttle_frac: s.fresh(&s.throttle, stale_after_s).map(|th| th.frac),
            accel_x_mps2: s
                .fresh(&s.accel, stale_after_s)
                .map(|a| a.accel_body_frd_mps2.x),
            airspeed_mps: s.fresh(&s.airspeed_mps, stale_after_s).copied(),
            armed: s.mode.as_ref().is_some_and(|m| m.value.armed),
            on_ground: s
                .landed_state
                .is_some_and(|l| l.value == LandedState::OnGround),
            height_agl_m,
            altitude_msl_m: pos.map(|p| p.geodetic.alt_m),
        })
    }
}
