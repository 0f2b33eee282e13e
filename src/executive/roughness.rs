//! How rough the air is, read from the airspeed the autopilot reports: the
//! RMS of its second difference at a 1 s lag, scaled to the 1 s airspeed
//! change of the turbulence (m/s).
//!
//! Why: in turbulence a glider loses more height than its still-air polar
//! says. Measured on JSBSim's c172p (weather 4 of the paper's Table 2 with
//! the gusts off, 480 s of engine-out glide per flight, 3 seeds per level,
//! air-relative sink against the same flight in still air): the built-in
//! model's turbulence at 6/12/24 % (σ 0.6/1.2/2.4 m/s, correlation 2 s)
//! sank +0.7/+2.0/+5.7 % more, JSBSim's Milspec at the same settings
//! (correlation ~15 s) +0.6/+2.2/+3.9 %. Neither the σ of the wind nor its
//! correlation time orders both; this measure does (0.53/1.06/2.14 and
//! 0.29/0.86/1.27 m/s): extra sink ≈ 2.6 % per m/s of it, residual 0.9 %
//! over 21 flights — the profile's `engine_out.turbulence_sink_pct_per_mps`.
//!
//! Why a second difference: a first difference would count the deliberate
//! slow-down from cruise to best glide (a ramp) as turbulence; a ramp has
//! no second difference. For turbulence of correlation time 2–15 s the
//! second difference's variance is 2.0–2.4 times the first's
//! ([`SECOND_TO_FIRST_VARIANCE`]). The lag is interpolated from the samples
//! around it, so the telemetry rate does not matter (ArduPlane SITL in calm
//! air, VFR_HUD at 10 Hz: 0.05 m/s).

use std::collections::VecDeque;

/// The lag of the differences, s.
pub const LAG_S: f64 = 1.0;
/// Variance of the 1 s second difference over that of the 1 s first
/// difference, for Gauss–Markov turbulence of correlation 2 s (2.4) to 15 s
/// (2.05): the middle.
pub const SECOND_TO_FIRST_VARIANCE: f64 = 2.2;
/// Samples further apart than this are a gap: the differences start again
/// (interpolating across a dropout would invent a smooth airspeed). Above
/// the 1 s of VFR_HUD at 1 Hz, the slowest rate anyone streams it at.
pub const GAP_S: f64 = 1.5;
/// Second differences needed (in seconds of samples) before there is an
/// estimate at all.
pub const MIN_SPAN_S: f64 = 2.0;

/// Averaging time of the estimate, s: the air of the last minute or so is
/// the air of the next minutes (and what 5 s before a failure can give is
/// taken too, noisily: ±50 % measured).
pub const TIME_CONSTANT_S: f64 = 60.0;
/// Roughness beyond this is taken as this, m/s: the relation was measured
/// up to 2.2 m/s; past it, a glitching airspeed is likelier than air that rough.
pub const SIGMA_MAX_MPS: f64 = 3.0;

/// The factor on the still-air sink for air of roughness `sigma_mps`, with
/// the profile's extra sink `pct_per_mps` (% per m/s); 1 without an estimate.
pub fn sink_factor(sigma_mps: Option<f64>, pct_per_mps: f64) -> f64 {
    match sigma_mps {
        Some(s) if s.is_finite() && pct_per_mps.is_finite() => {
            1.0 + pct_per_mps.max(0.0) / 100.0 * s.clamp(0.0, SIGMA_MAX_MPS)
        }
        _ => 1.0,
    }
}

/// The estimate a failure is planned with is the one of this long before
/// it was declared: the monitor declares 0.4–1 s after the engine stops
/// (the campaigns' detection latency, built-in and JSBSim), and the slow-down that begins at the stop is
/// the aircraft, not the air (on the built-in plant it read 0.12 m/s in
/// still air without this).
pub const BEFORE_DECLARATION_S: f64 = 1.0;
/// How far back [`AirRoughness::sigma_mps_as_of`] can look, s.
const HISTORY_S: f64 = 3.0;

/// A running, time-weighted estimate (exponential, time constant `tau_s`).
#[derive(Debug, Clone)]
pub struct AirRoughness {
    tau_s: f64,
    /// Airspeed samples of the last 2·LAG_S and a bit, oldest first.
    recent: VecDeque<(f64, f64)>,
    /// Time-weighted sum of squared second differences and its weight (s).
    sum_sq: f64,
    weight_s: f64,
    /// (t, sum_sq, weight_s) after each sample of the last [`HISTORY_S`].
    history: VecDeque<(f64, f64, f64)>,
}

impl AirRoughness {
    pub fn new(tau_s: f64) -> Self {
        Self {
            tau_s: tau_s.max(1.0),
            recent: VecDeque::new(),
            sum_sq: 0.0,
            weight_s: 0.0,
            history: VecDeque::new(),
        }
    }

    /// Takes the airspeed `airspeed_mps` stamped `t_s` (vehicle time).
    /// Repeated or older stamps are ignored; a clock far behind (a reboot)
    /// starts again; non-finite values are ignored.
    pub fn update(&mut self, airspeed_mps: f64, t_s: f64) {
        if !(airspeed_mps.is_finite() && t_s.is_finite()) {
            return;
        }
        if let Some(&(last_t, _)) = self.recent.back() {
            if t_s < last_t - 10.0 {
                *self = Self::new(self.tau_s);
            } else if t_s <= last_t {
                return;
            } else if t_s - last_t > GAP_S {
                self.recent.clear();
            }
        }
        let dt_s = self.recent.back().map_or(0.0, |&(last_t, _)| t_s - last_t);
        self.recent.push_back((t_s, airspeed_mps));
        while self
            .recent
            .get(1)
            .is_some_and(|&(t, _)| t <= t_s - 2.0 * LAG_S)
        {
            self.recent.pop_front();
        }
        let (Some(v1), Some(v2)) = (self.at(t_s - LAG_S), self.at(t_s - 2.0 * LAG_S)) else {
            return;
        };
        let d2 = airspeed_mps - 2.0 * v1 + v2;
        let keep = (-dt_s / self.tau_s).exp();
        self.sum_sq = keep * self.sum_sq + d2 * d2 * dt_s;
        self.weight_s = keep * self.weight_s + dt_s;
        self.history.push_back((t_s, self.sum_sq, self.weight_s));
        while self
            .history
            .get(1)
            .is_some_and(|&(t, _, _)| t <= t_s - HISTORY_S)
        {
            self.history.pop_front();
        }
    }

    /// The airspeed at `t_s`, interpolated between the samples around it.
    fn at(&self, t_s: f64) -> Option<f64> {
        let i = self.recent.iter().position(|&(t, _)| t >= t_s)?;
        let (t1, v1) = self.recent[i];
        if i == 0 {
            return (t1 == t_s).then_some(v1);
        }
        let (t0, v0) = self.recent[i - 1];
        Some(v0 + (v1 - v0) * (t_s - t0) / (t1 - t0))
    }

    /// The 1 s airspeed change of the turbulence, RMS, m/s; `None` until
    /// [`MIN_SPAN_S`] of differences are in.
    pub fn sigma_mps(&self) -> Option<f64> {
        Self::sigma(self.sum_sq, self.weight_s)
    }

    /// [`AirRoughness::sigma_mps`] as it was at `t_s` (the newest sample at
    /// or before it, up to `HISTORY_S` back; `None` before that).
    pub fn sigma_mps_as_of(&self, t_s: f64) -> Option<f64> {
        let &(_, sum_sq, weight_s) = self.history.iter().rev().find(|h| h.0 <= t_s)?;
        Self::sigma(sum_sq, weight_s)
    }

    fn sigma(sum_sq: f64, weight_s: f64) -> Option<f64> {
        (weight_s >= MIN_SPAN_S).then(|| (sum_sq / weight_s / SECOND_TO_FIRST_VARIANCE).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::weather::Rng;

    /// Feeds `f(t)` at `rate_hz` for `seconds`.
    fn fed(rate_hz: f64, seconds: f64, mut f: impl FnMut(f64) -> f64) -> AirRoughness {
        let mut r = AirRoughness::new(60.0);
        let n = (seconds * rate_hz) as usize;
        for k in 0..=n {
            let t = k as f64 / rate_hz;
            r.update(f(t), t);
        }
        r
    }

    /// Gauss–Markov airspeed about 35 m/s: σ, correlation time τ, sampled at
    /// `rate_hz` (generated at 50 Hz).
    fn gauss_markov(sigma: f64, tau_s: f64, rate_hz: f64, seconds: f64) -> AirRoughness {
        let mut rng = Rng::new(11);
        let dt = 0.02;
        let a = (-dt / tau_s).exp();
        let mut x = 0.0;
        let mut r = AirRoughness::new(1e9);
        let every = (1.0 / (rate_hz * dt)).round() as usize;
        for k in 0..(seconds / dt) as usize {
            x = a * x + sigma * (1.0 - a * a).sqrt() * rng.normal();
            if k % every == 0 {
                r.update(35.0 + x, k as f64 * dt);
            }
        }
        r
    }

    #[test]
    fn steady_air_and_a_steady_slow_down_read_as_smooth() {
        // Given a constant airspeed, and the post-failure slow-down (a ramp
        // of 0.8 m/s per second)
        let still = fed(10.0, 30.0, |_| 35.0);
        let ramp = fed(10.0, 30.0, |t| 50.0 - 0.8 * t);
        // Then neither is rough (a first difference would call the ramp 0.8 m/s)
        assert!(still.sigma_mps().unwrap() < 1e-9);
        assert!(ramp.sigma_mps().unwrap() < 1e-9, "{:?}", ramp.sigma_mps());
    }

    #[test]
    fn gauss_markov_turbulence_reads_as_its_one_second_change() {
        // Given turbulence of σ 1.2 m/s with correlation 2 s and 15 s, at
        // 10 Hz and at 1 Hz
        for (tau, rate) in [(2.0, 10.0), (2.0, 1.0), (15.0, 10.0)] {
            let r = gauss_markov(1.2, tau, rate, 4000.0);
            // Then the estimate is the RMS 1 s change, σ·√(2(1 − e^(−1/τ)))
            let expected = 1.2 * (2.0 * (1.0 - (-1.0f64 / tau).exp())).sqrt();
            let got = r.sigma_mps().unwrap();
            assert!(
                (got / expected - 1.0).abs() < 0.08,
                "τ {tau} s at {rate} Hz: {got:.3} against {expected:.3}"
            );
        }
    }

    #[test]
    fn stronger_turbulence_reads_rougher_in_proportion() {
        let weak = gauss_markov(0.6, 2.0, 10.0, 2000.0).sigma_mps().unwrap();
        let strong = gauss_markov(2.4, 2.0, 10.0, 2000.0).sigma_mps().unwrap();
        assert!((strong / weak - 4.0).abs() < 0.2, "{weak} {strong}");
    }

    #[test]
    fn nothing_is_said_before_two_seconds_of_differences() {
        // Given 3 s of samples (the first second difference comes at 2 s)
        let r = fed(10.0, 3.0, |t| 35.0 + (3.0 * t).sin());
        assert_eq!(r.sigma_mps(), None);
        // When 2 s more come, then there is an estimate
        let r = fed(10.0, 5.0, |t| 35.0 + (3.0 * t).sin());
        assert!(r.sigma_mps().unwrap() > 0.1);
    }

    #[test]
    fn a_dropout_is_not_bridged_and_bad_samples_are_ignored() {
        // Given steady air with a 5 s telemetry gap in which the airspeed
        // stepped by 10 m/s (differences across it would be a 10 m/s jolt)
        let mut r = AirRoughness::new(60.0);
        for k in 0..=100 {
            r.update(35.0, k as f64 * 0.1);
        }
        for k in 150..=300 {
            r.update(45.0, k as f64 * 0.1);
        }
        r.update(f64::NAN, 30.1);
        r.update(1e9, f64::INFINITY);
        r.update(35.0, 20.0); // older stamp: ignored
        assert!(r.sigma_mps().unwrap() < 1e-9, "{:?}", r.sigma_mps());
    }

    #[test]
    fn the_sink_factor_grows_with_roughness_up_to_a_cap() {
        assert_eq!(sink_factor(None, 2.6), 1.0);
        assert_eq!(sink_factor(Some(0.0), 2.6), 1.0);
        assert!((sink_factor(Some(1.0), 2.6) - 1.026).abs() < 1e-12);
        assert!((sink_factor(Some(50.0), 2.6) - (1.0 + 0.026 * SIGMA_MAX_MPS)).abs() < 1e-12);
        assert_eq!(sink_factor(Some(f64::NAN), 2.6), 1.0);
        assert_eq!(sink_factor(Some(1.0), 0.0), 1.0);
    }

    #[test]
    fn the_estimate_before_the_declaration_leaves_out_the_slow_down() {
        // Given 20 s of steady air, then the engine stops at 20 s and the
        // airspeed decays towards best glide (τ 6 s), declared at 20.5 s
        let v = |t: f64| {
            if t < 20.0 {
                46.0
            } else {
                35.0 + 11.0 * (-(t - 20.0) / 6.0).exp()
            }
        };
        let r = fed(10.0, 20.5, v);
        // Then now the onset of the slow-down reads as rough air ...
        assert!(r.sigma_mps().unwrap() > 0.03, "{:?}", r.sigma_mps());
        // ... but not as of a second before the declaration
        let before = r.sigma_mps_as_of(20.5 - BEFORE_DECLARATION_S).unwrap();
        assert!(before < 1e-9, "{before}");
        // And nothing is known from before the history or the first sample
        assert_eq!(r.sigma_mps_as_of(10.0), None);
        assert_eq!(AirRoughness::new(60.0).sigma_mps_as_of(0.0), None);
    }

    #[test]
    fn a_reboot_starts_again() {
        let mut r = fed(10.0, 60.0, |t| 35.0 + 2.0 * (2.0 * t).sin());
        assert!(r.sigma_mps().unwrap() > 1.0);
        for k in 0..=100 {
            r.update(35.0, k as f64 * 0.1);
        }
        assert!(r.sigma_mps().unwrap() < 1e-9);
    }
}
