//! What a glide shares from the failure to touchdown: the local frame, the
//! engine-out setup and the candidate runways in that frame; the live state
//! read into the planning model's terms; and a plan request that can run on
//! any thread.

use std::sync::Arc;

use crate::geo::{Geodetic, LocalFrame};
use crate::model::GliderState;
use crate::params::{AircraftProfile, DaemonParams, SiteSet};
use crate::planner::{self, Candidate, Pattern, Plan, Setup};
use crate::rally::RallyField;
use crate::telemetry::VehicleState;

use super::roughness;

/// Fixed at the failure; shared by the live glide and every re-plan.
#[derive(Debug)]
pub struct GlideContext {
    pub frame: LocalFrame,
    pub setup: Setup,
    pub candidates: Vec<Candidate>,
    /// The air's roughness at the failure (`roughness`), m/s; the factor it
    /// put on the sink is `setup.rough_air_sink_factor`.
    pub air_roughness_mps: Option<f64>,
}

impl GlideContext {
    /// The context for a glide from `state`; `None` without a position.
    ///
    /// The local frame is the state's reference, or — with no HOME_POSITION
    /// heard (it is in no default stream) — one at the aircraft, at home's
    /// altitude (altitude less height above home): any origin serves.
    ///
    /// `air_roughness_mps` raises the polar's sink above the pattern by the
    /// profile's `engine_out.turbulence_sink_pct_per_mps`
    /// (`roughness::sink_factor`, [`Setup::in_rough_air`]; 1 without an
    /// estimate), for the whole glide: the plan at the failure is the one
    /// its landing time is judged by, and the downwind leg takes up what
    /// the air does after.
    ///
    /// The candidates are the sites file's and the rally `fields`, each laid
    /// along `wind_ne_mps` (the wind to plan with) and weighed both ways.
    pub fn new(
        params: &DaemonParams,
        profile: &AircraftProfile,
        sites: Option<&SiteSet>,
        fields: &[RallyField],
        wind_ne_mps: [f64; 2],
        state: &VehicleState,
        air_roughness_mps: Option<f64>,
    ) -> Option<Self> {
        let pos = state.position?.value;
        let origin = state.reference.map(|r| r.origin).unwrap_or(Geodetic {
            alt_m: pos.geodetic.alt_m - pos.alt_rel_home_m,
            ..pos.geodetic
        });
        let frame = LocalFrame::new(origin);
        let mut candidates: Vec<Candidate> = Vec::new();
        if let Some(set) = sites {
            let file_frame = set.frame();
            for s in &set.sites {
                candidates.extend(Candidate::all_from_site(s, &frame, file_frame.as_ref()));
            }
        }
        let here = frame.local_from_geodetic(&pos.geodetic);
        let here_ne_m = nalgebra::Vector2::new(here.north_m, here.east_m);
        for f in fields {
            candidates.extend(f.candidates(&frame, wind_ne_mps, here_ne_m));
        }
        let sink_factor = roughness::sink_factor(
            air_roughness_mps,
            profile
                .engine_out
                .turbulence_sink_pct_per_mps
                .unwrap_or(0.0),
        );
        let setup = Setup::engine_out(params, profile, origin.alt_m)
            .in_rough_air(sink_factor)
            .with_vertical_air(
                air_roughness_mps,
                params.planner.vertical_air_per_roughness,
                params.planner.vertical_air_min_mps,
            )
            .with_margin_for_vertical_air(params.planner.vertical_air_margin_sigmas);
        Some(Self {
            setup,
            frame,
            candidates,
            air_roughness_mps,
        })
    }

    /// The live state in the planning model's terms, or `None` when the
    /// position or attitude is missing or older than `stale_after_s`
    /// (vehicle time): stale data never produces a command.
    pub fn glider_state(&self, state: &VehicleState, stale_after_s: f64) -> Option<GliderState> {
        let t_s = state.t_s?;
        let pos = state.fresh(&state.position, stale_after_s)?;
        let att = state.fresh(&state.attitude, stale_after_s)?;
        let vel = state.fresh(&state.vel_ned_mps, stale_after_s)?;
        let local = self.frame.local_from_geodetic(&pos.geodetic);
        // Airspeed (IAS ≈ EAS, what the model's airspeed is) may come slower
        // than position; without it, ground speed less the wind stands in.
        let airspeed_mps = match state.fresh(&state.airspeed_mps, 2.0 * stale_after_s.max(0.5)) {
            Some(v) => *v,
            None => {
                let w = reported_wind_ne_mps(state);
                let air = [vel.x - w[0], vel.y - w[1]];
                air[0].hypot(air[1]) / self.setup.glider.tas_factor(local.height_m)
            }
        };
        let s = GliderState {
            t_s,
            north_m: local.north_m,
            east_m: local.east_m,
            height_m: local.height_m,
            heading_rad: att.yaw_rad,
            bank_rad: att.roll_rad,
            airspeed_mps,
            climb_mps: -vel.z,
            vel_ne_mps: [vel.x, vel.y],
        };
        let finite = [
            s.north_m,
            s.east_m,
            s.height_m,
            s.heading_rad,
            s.bank_rad,
            s.airspeed_mps,
            s.climb_mps,
            s.vel_ne_mps[0],
            s.vel_ne_mps[1],
        ]
        .iter()
        .all(|v| v.is_finite());
        finite.then_some(s)
    }
}

/// The autopilot's wind estimate (north, east; where it blows to), or calm
/// when it sends none.
pub fn reported_wind_ne_mps(state: &VehicleState) -> [f64; 2] {
    state.wind.map_or([0.0, 0.0], |w| {
        [w.value.vel_ned_mps.x, w.value.vel_ned_mps.y]
    })
}

/// Home's elevation, AMSL: HOME_POSITION's, else the position's altitude
/// less its height above home (both in GLOBAL_POSITION_INT).
pub fn home_amsl_m(state: &VehicleState) -> Option<f64> {
    state.home.map(|h| h.value.alt_m).or_else(|| {
        state
            .position
            .map(|p| p.value.geodetic.alt_m - p.value.alt_rel_home_m)
    })
}

/// A running mean of the wind estimate in vehicle time (first-order,
/// time constant `tau_s`). The planner wants the wind of the minutes ahead;
/// in turbulence the estimate of the moment swings by metres per second
/// from one re-plan to the next, and so did every prediction made from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindMean {
    tau_s: f64,
    mean_ne_mps: Option<[f64; 2]>,
    last_t_s: f64,
}

impl WindMean {
    pub fn new(tau_s: f64) -> Self {
        Self {
            tau_s: tau_s.max(0.0),
            mean_ne_mps: None,
            last_t_s: f64::NEG_INFINITY,
        }
    }

    /// Takes a sample stamped `t_s`; repeated or older stamps are ignored,
    /// and a clock far behind (a reboot) starts the mean again.
    pub fn update(&mut self, wind_ne_mps: [f64; 2], t_s: f64) {
        if !(wind_ne_mps[0].is_finite() && wind_ne_mps[1].is_finite() && t_s.is_finite()) {
            return;
        }
        if t_s < self.last_t_s - 10.0 {
            self.mean_ne_mps = None;
        } else if t_s <= self.last_t_s {
            return;
        }
        let dt_s = t_s - self.last_t_s;
        self.last_t_s = t_s;
        self.mean_ne_mps = Some(match self.mean_ne_mps {
            Some(m) if self.tau_s > 0.0 => {
                let a = 1.0 - (-dt_s / self.tau_s).exp();
                [
                    m[0] + a * (wind_ne_mps[0] - m[0]),
                    m[1] + a * (wind_ne_mps[1] - m[1]),
                ]
            }
            _ => wind_ne_mps,
        });
    }

    /// The mean so far, or `None` before the first sample.
    pub fn mean_ne_mps(&self) -> Option<[f64; 2]> {
        self.mean_ne_mps
    }
}

/// Why a plan was asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanReason {
    Failure,
    Periodic,
    PhaseChange,
}

/// A plan to compute: self-contained, so the daemon can run it off its loop
/// (it takes tens to hundreds of milliseconds) and tests can run it inline.
#[derive(Debug, Clone)]
pub struct PlanJob {
    pub context: Arc<GlideContext>,
    pub start: GliderState,
    pub wind_ne_mps: [f64; 2],
    pub reason: PlanReason,
    /// The site being flown and its live pattern (re-plans only).
    pub current: Option<(usize, Pattern)>,
    /// Sequence number: a result is used only if it answers the latest job.
    pub id: u64,
}

/// A finished [`PlanJob`].
#[derive(Debug, Clone)]
pub struct PlanResult {
    pub plan: Plan,
    pub start: GliderState,
    pub reason: PlanReason,
    pub id: u64,
}

impl PlanJob {
    pub fn run(self) -> PlanResult {
        let plan = planner::plan_continuing(
            &self.context.setup,
            &self.start,
            self.wind_ne_mps,
            &self.context.candidates,
            self.current.as_ref().map(|(i, p)| (*i, p)),
        );
        PlanResult {
            plan,
            start: self.start,
            reason: self.reason,
            id: self.id,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{GlideContext, WindMean};
    use crate::geo::Geodetic;
    use crate::telemetry::state::{Position, Stamped, VehicleState};

    #[test]
    fn the_glide_is_planned_with_a_final_margin_sized_to_the_air_measured_before_the_failure() {
        // Given the shipped parameters (a 30 % margin, 2σ of the vertical
        // air) and an aircraft whose position is known,
        let (p, profile) = crate::planner::setup::shipped_files();
        let state = VehicleState {
            position: Some(Stamped {
                value: Position {
                    geodetic: Geodetic {
                        lat_rad: 0.7,
                        lon_rad: -1.3,
                        alt_m: 1500.0,
                    },
                    alt_rel_home_m: 1000.0,
                    ned_m: None,
                    height_m: None,
                },
                t_s: 10.0,
            }),
            ..VehicleState::default()
        };
        let margin = |roughness_mps: Option<f64>| {
            GlideContext::new(&p, &profile, None, &[], [0.0; 2], &state, roughness_mps)
                .expect("a context")
                .setup
                .guidance
                .final_slope_margin_frac
        };
        // when the air was smooth or not measured, the glide is planned
        // with the fixed margin; when it was rough (1.5 m/s), with a larger
        // one, at most the cap.
        let fixed = p.guidance.final_slope_margin_frac;
        assert_eq!(margin(None), fixed);
        assert_eq!(margin(Some(0.2)), fixed);
        let rough = margin(Some(1.5));
        assert!(rough > fixed + 0.1, "{rough}");
        assert!(rough <= crate::planner::setup::MAX_ROUGH_AIR_MARGIN_FRAC);
    }

    #[test]
    fn the_wind_mean_follows_slowly_and_ignores_what_is_not_news() {
        // Given a steady 5 m/s from the north for a minute at 5 Hz,
        let mut m = WindMean::new(20.0);
        assert_eq!(m.mean_ne_mps(), None);
        let mut t = 100.0;
        for _ in 0..300 {
            m.update([-5.0, 0.0], t);
            t += 0.2;
        }
        assert!((m.mean_ne_mps().unwrap()[0] + 5.0).abs() < 1e-9);
        // when a 1 s gust of 10 m/s more arrives, then the mean moves by the
        // first-order share 1 − e^(−1/20) ≈ 4.9 % of it,
        for _ in 0..5 {
            m.update([-15.0, 0.0], t);
            t += 0.2;
        }
        let moved = -5.0 - m.mean_ne_mps().unwrap()[0];
        assert!(
            (moved - 10.0 * (1.0 - (-1.0_f64 / 20.0).exp())).abs() < 0.05,
            "{moved}"
        );
        // a repeated or older stamp and a NaN change nothing,
        let before = m.mean_ne_mps();
        m.update([30.0, 30.0], t - 0.2);
        m.update([f64::NAN, 0.0], t + 1.0);
        assert_eq!(m.mean_ne_mps(), before);
        // and a clock far behind (the autopilot rebooted) starts afresh.
        m.update([2.0, 1.0], 3.0);
        assert_eq!(m.mean_ne_mps(), Some([2.0, 1.0]));
        // A time constant of zero is the latest estimate.
        let mut latest = WindMean::new(0.0);
        latest.update([1.0, 0.0], 1.0);
        latest.update([4.0, 2.0], 1.2);
        assert_eq!(latest.mean_ne_mps(), Some([4.0, 2.0]));
    }
}
