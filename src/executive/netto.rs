//! The vertical air the glide is flying through, measured from its energy
//! ("netto", as glider variometers show it): the rate of the aircraft's
//! energy height against what the still-air polar says it should lose.
//!
//!   w = d/dt (h + V²/2g) + sink_polar(V, bank)
//!
//! with h the height, V the true airspeed and sink_polar the profile's
//! sink at that airspeed and bank (with the rough-air factor the plan
//! already carries, so w is what the plan did not expect). Negative w is
//! sinking air.
//!
//! Why: the air's roughness (`roughness`) sizes how much the air may do; it
//! does not see a slow downdraft. In JSBSim's Milspec turbulence the
//! landings that came up short met −6 / −18 / −21 m of vertical air on the
//! downwind leg, the base and the final (flight-log medians): air sinking
//! at ~1 m/s for a minute, felt in the energy long before the final. The
//! guidance can take the measured sink into the rest of the pattern
//! (`Guidance::set_sinking_air`, `guidance.measured_sink_frac`): a shorter
//! downwind leg, a steeper path on the final. Off in the shipped files: in
//! JSBSim's Milspec the mean of the last 60 s says nothing of the next 90 s
//! (correlation −0.08…0.13 by turbulence level, 40 flights' truth), and
//! legs cut for it met rising air and landed past the end.
//!
//! Over a window of [`WINDOW_S`] (the least-squares slope of the energy
//! height): horizontal gusts swing the airspeed, and so V²/2g, by metres
//! per second within seconds; over 20 s they average out, while a
//! downdraft worth planning around lasts longer than that.

use std::collections::VecDeque;

use crate::model::{GliderParams, GliderState};
use crate::units::G_MPS2;

/// The averaging window, s. JSBSim's Milspec gusts are correlated over
/// ~15 s: over 20 s windows the estimate swung by ±3–5 m/s at 25 %
/// turbulence (seed 21 case 63, replayed from its flight log).
pub const WINDOW_S: f64 = 60.0;
/// No estimate from less than this much of the window, s.
pub const MIN_SPAN_S: f64 = 20.0;
/// Samples are kept this far apart at least, s (telemetry comes at 20 Hz).
const SAMPLE_PERIOD_S: f64 = 0.25;
/// Samples further apart than this are a gap: the window starts again.
const GAP_S: f64 = 2.0;
/// Vertical air beyond this is taken as this, m/s: a glitching airspeed or
/// height is likelier than air that strong near the ground.
pub const MAX_MPS: f64 = 5.0;

#[derive(Debug, Clone, Copy)]
struct Sample {
    t_s: f64,
    /// Height plus V²/2g, m.
    energy_height_m: f64,
    /// The polar's still-air sink at that moment, m/s (positive down).
    sink_polar_mps: f64,
}

/// A running estimate over the last [`WINDOW_S`] of the glide.
#[derive(Debug, Clone, Default)]
pub struct VerticalAir {
    samples: VecDeque<Sample>,
}

impl VerticalAir {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes the glide's state (airspeed EAS, height above the local
    /// origin); non-finite or repeated states are ignored, a gap starts
    /// the window again.
    pub fn update(&mut self, s: &GliderState, glider: &GliderParams) {
        let v_tas = s.airspeed_mps * glider.tas_factor(s.height_m);
        let sink = glider.sink_tas_mps(s.airspeed_mps, s.bank_rad, s.height_m);
        let sample = Sample {
            t_s: s.t_s,
            energy_height_m: s.height_m + v_tas * v_tas / (2.0 * G_MPS2),
            sink_polar_mps: sink,
        };
        if ![sample.t_s, sample.energy_height_m, sample.sink_polar_mps]
            .iter()
            .all(|v| v.is_finite())
        {
            return;
        }
        if let Some(last) = self.samples.back() {
            if s.t_s < last.t_s + SAMPLE_PERIOD_S {
                return;
            }
            if s.t_s - last.t_s > GAP_S {
                self.samples.clear();
            }
        }
        self.samples.push_back(sample);
        while self
            .samples
            .get(1)
            .is_some_and(|x| x.t_s <= s.t_s - WINDOW_S)
        {
            self.samples.pop_front();
        }
    }

    /// The vertical air over the window, m/s, positive up; `None` before
    /// [`MIN_SPAN_S`] of samples.
    pub fn mps(&self) -> Option<f64> {
        let (first, last) = (self.samples.front()?, self.samples.back()?);
        let span_s = last.t_s - first.t_s;
        if span_s < MIN_SPAN_S {
            return None;
        }
        // The least-squares slope of the energy height, not the difference
        // of its ends: a gust at either end would weigh as much as the
        // whole window.
        let n = self.samples.len() as f64;
        let t_mean = self.samples.iter().map(|x| x.t_s).sum::<f64>() / n;
        let e_mean = self.samples.iter().map(|x| x.energy_height_m).sum::<f64>() / n;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for x in &self.samples {
            let dt = x.t_s - t_mean;
            sxy += dt * (x.energy_height_m - e_mean);
            sxx += dt * dt;
        }
        let energy_rate_mps = sxy / sxx;
        let sink_mps = self.samples.iter().map(|x| x.sink_polar_mps).sum::<f64>() / n;
        let w = energy_rate_mps + sink_mps;
        w.is_finite().then(|| w.clamp(-MAX_MPS, MAX_MPS))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glider() -> GliderParams {
        crate::planner::setup::shipped().glider
    }

    /// A glide at best glide for `duration_s` in air rising at `w_mps`,
    /// with the airspeed swinging by `gust_mps` every few seconds.
    fn glide(g: &GliderParams, w_mps: f64, gust_mps: f64, duration_s: f64) -> VerticalAir {
        let mut va = VerticalAir::new();
        let v = g.best_glide_mps;
        let mut h = 800.0;
        let dt = 0.05;
        let mut t = 0.0;
        while t < duration_s {
            let airspeed = v + gust_mps * (t * 1.3).sin();
            // The height follows the polar's sink and the air; the gust is
            // a horizontal one (no energy of the aircraft's own).
            h += (w_mps - g.sink_tas_mps(v, 0.0, h)) * dt;
            va.update(
                &GliderState {
                    t_s: t,
                    north_m: 0.0,
                    east_m: 0.0,
                    height_m: h,
                    heading_rad: 0.0,
                    bank_rad: 0.0,
                    airspeed_mps: airspeed,
                    climb_mps: 0.0,
                    vel_ne_mps: [v, 0.0],
                },
                g,
            );
            t += dt;
        }
        va
    }

    #[test]
    fn given_still_air_then_about_zero() {
        let g = glider();
        let w = glide(&g, 0.0, 0.0, 70.0).mps().unwrap();
        assert!(w.abs() < 0.05, "{w}");
    }

    #[test]
    fn given_air_sinking_at_one_metre_a_second_then_about_minus_one() {
        let g = glider();
        let w = glide(&g, -1.0, 0.0, 70.0).mps().unwrap();
        assert!((w + 1.0).abs() < 0.05, "{w}");
    }

    #[test]
    fn horizontal_gusts_of_three_metres_a_second_average_out() {
        let g = glider();
        let w = glide(&g, -1.0, 3.0, 90.0).mps().unwrap();
        // With the ends' difference a gust's V·ΔV/g over 20 s would read
        // up to ±0.5 m/s; the regression slope is far less swayed. The
        // polar's sink at the swinging airspeed averages in too.
        assert!((w + 1.0).abs() < 0.15, "{w}");
    }

    #[test]
    fn no_estimate_from_a_few_seconds_and_a_gap_starts_again() {
        let g = glider();
        assert!(glide(&g, 0.0, 0.0, 15.0).mps().is_none());
        let mut va = glide(&g, 0.0, 0.0, 70.0);
        let later = GliderState {
            t_s: 100.0,
            north_m: 0.0,
            east_m: 0.0,
            height_m: 500.0,
            heading_rad: 0.0,
            bank_rad: 0.0,
            airspeed_mps: g.best_glide_mps,
            climb_mps: 0.0,
            vel_ne_mps: [0.0, 0.0],
        };
        va.update(&later, &g);
        assert!(va.mps().is_none(), "a 70 s gap is not 300 m of sink");
    }
}
