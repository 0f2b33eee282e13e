//! The scenario's weather as a wind field for the plant: steady wind, a
//! direction shear with height, random gusts and turbulence. Deterministic
//! for a given seed, so a run can be repeated exactly.
//!
//! Mapping of the paper's X-Plane settings (Table 2), documented because
//! X-Plane does not publish its own:
//! - turbulence 0–100 %: Gauss–Markov turbulence with σ = 0.1 m/s per percent
//!   horizontally (10 % → 1 m/s) and half that vertically, correlation time 2 s;
//! - gust increase: "1 − cos" gusts along the mean wind, peak amplitude drawn
//!   up to the increase, 6 s long, starting on average every 20 s;
//! - wind shear: the direction turns linearly with height, by the whole shear
//!   angle between the start height and the ground.

use serde::Serialize;

use crate::params::scenario::Weather;
use crate::units::deg_to_rad;

/// Small deterministic generator (xorshift64*), so the plant needs no RNG crate.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        // Avoid the all-zero state and decorrelate small seeds.
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

const TURB_SIGMA_PER_PCT_MPS: f64 = 0.1;
const TURB_CORRELATION_S: f64 = 2.0;
const GUST_DURATION_S: f64 = 6.0;
const GUST_MEAN_INTERVAL_S: f64 = 20.0;

/// The wind the plant flies through.
#[derive(Debug, Clone)]
pub struct WindField {
    from_rad: f64,
    speed_mps: f64,
    shear_rad: f64,
    start_height_m: f64,
    ground_height_m: f64,
    turb_sigma_mps: f64,
    gust_max_mps: f64,
    rng: Rng,
    turb_ne_up_mps: [f64; 3],
    gust: Option<(f64, f64)>, // (start t_s, amplitude m/s)
    next_gust_t_s: f64,
}

/// One sample of the wind: air-mass velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct WindSample {
    pub ne_mps: [f64; 2],
    pub up_mps: f64,
}

impl WindField {
    pub fn new(w: &Weather, start_height_m: f64, ground_height_m: f64) -> Self {
        let mut rng = Rng::new(w.seed);
        let first_gust = GUST_MEAN_INTERVAL_S * (0.5 + rng.uniform());
        Self {
            from_rad: deg_to_rad(w.wind_from_deg),
            speed_mps: w.wind_speed_mps(),
            shear_rad: deg_to_rad(w.wind_shear_deg),
            start_height_m,
            ground_height_m,
            turb_sigma_mps: TURB_SIGMA_PER_PCT_MPS * w.turbulence_pct,
            gust_max_mps: w.gust_increase_kts * crate::units::KTS_TO_MPS,
            rng,
            turb_ne_up_mps: [0.0; 3],
            gust: None,
            next_gust_t_s: first_gust,
        }
    }

    /// Calm air.
    pub fn calm() -> Self {
        Self::new(&Weather::default(), 1000.0, 0.0)
    }

    /// Direction the mean wind blows from at `height_m`, radians.
    pub fn from_rad_at(&self, height_m: f64) -> f64 {
        let span = (self.start_height_m - self.ground_height_m).max(1.0);
        let below_start = ((self.start_height_m - height_m) / span).clamp(0.0, 1.0);
        self.from_rad + self.shear_rad * below_start
    }

    /// The mean (steady + shear) wind at `height_m`: what a good wind
    /// estimator converges to.
    pub fn mean_ne_mps(&self, height_m: f64) -> [f64; 2] {
        let from = self.from_rad_at(height_m);
        [-self.speed_mps * from.cos(), -self.speed_mps * from.sin()]
    }

    /// Advances gusts and turbulence by `dt_s` and returns the wind at `height_m`.
    pub fn sample(&mut self, t_s: f64, height_m: f64, dt_s: f64) -> WindSample {
        let mean = self.mean_ne_mps(height_m);
        // Gauss–Markov: x ← a x + σ √(1 − a²) n.
        if self.turb_sigma_mps > 0.0 {
            let a = (-dt_s / TURB_CORRELATION_S).exp();
            let b = (1.0 - a * a).sqrt();
            for (i, x) in self.turb_ne_up_mps.iter_mut().enumerate() {
                let sigma = if i == 2 {
                    0.5 * self.turb_sigma_mps
                } else {
                    self.turb_sigma_mps
                };
                *x = a * *x + sigma * b * self.rng.normal();
            }
        }
        let mut gust_mps = 0.0;
        if self.gust_max_mps > 0.0 {
            if self.gust.is_none() && t_s >= self.next_gust_t_s {
                self.gust = Some((t_s, self.gust_max_mps * (0.5 + 0.5 * self.rng.uniform())));
            }
            if let Some((t0, amp)) = self.gust {
                let phase = (t_s - t0) / GUST_DURATION_S;
                if phase >= 1.0 {
                    self.gust = None;
                    self.next_gust_t_s = t_s + GUST_MEAN_INTERVAL_S * 2.0 * self.rng.uniform();
                } else {
                    gust_mps = 0.5 * amp * (1.0 - (2.0 * std::f64::consts::PI * phase).cos());
                }
            }
        }
        let speed = self.speed_mps.max(1e-9);
        let along = [mean[0] / speed, mean[1] / speed];
        let (gn, ge) = if self.speed_mps > 0.0 {
            (along[0] * gust_mps, along[1] * gust_mps)
        } else {
            (gust_mps, 0.0)
        };
        WindSample {
            ne_mps: [
                mean[0] + self.turb_ne_up_mps[0] + gn,
                mean[1] + self.turb_ne_up_mps[1] + ge,
            ],
            up_mps: self.turb_ne_up_mps[2],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weather(from: f64, kts: f64, shear: f64, turb: f64, gust: f64) -> Weather {
        Weather {
            wind_from_deg: from,
            wind_speed_kts: kts,
            turbulence_pct: turb,
            gust_increase_kts: gust,
            wind_shear_deg: shear,
            seed: 7,
        }
    }

    #[test]
    fn a_north_wind_blows_south_and_shear_turns_it_near_the_ground() {
        let f = WindField::new(&weather(0.0, 10.0, 90.0, 0.0, 0.0), 3000.0, 0.0);
        let top = f.mean_ne_mps(3000.0);
        assert!((top[0] + 10.0 * crate::units::KTS_TO_MPS).abs() < 1e-9 && top[1].abs() < 1e-9);
        let ground = f.mean_ne_mps(0.0);
        assert!(
            ground[0].abs() < 1e-9,
            "from the east at the ground: {ground:?}"
        );
        assert!((ground[1] + 10.0 * crate::units::KTS_TO_MPS).abs() < 1e-9);
    }

    #[test]
    fn turbulence_has_the_documented_spread_and_is_repeatable() {
        let w = weather(0.0, 0.0, 0.0, 10.0, 0.0);
        let mut a = WindField::new(&w, 1000.0, 0.0);
        let mut b = WindField::new(&w, 1000.0, 0.0);
        let n = 20_000;
        let mut sum2 = 0.0;
        for i in 0..n {
            let s = a.sample(i as f64 * 0.1, 500.0, 0.1);
            assert_eq!(s, b.sample(i as f64 * 0.1, 500.0, 0.1));
            sum2 += s.ne_mps[0] * s.ne_mps[0];
        }
        let sigma = (sum2 / n as f64).sqrt();
        assert!((sigma - 1.0).abs() < 0.25, "σ = {sigma}");
    }

    #[test]
    fn gusts_never_exceed_the_increase() {
        let w = weather(90.0, 10.0, 0.0, 0.0, 10.0);
        let mut f = WindField::new(&w, 1000.0, 0.0);
        let steady = 10.0 * crate::units::KTS_TO_MPS;
        let mut peak: f64 = 0.0;
        for i in 0..6000 {
            let s = f.sample(i as f64 * 0.1, 500.0, 0.1);
            peak = peak.max(s.ne_mps[0].hypot(s.ne_mps[1]) - steady);
        }
        assert!(
            peak > 0.5 * steady && peak <= 10.0 * crate::units::KTS_TO_MPS + 1e-9,
            "peak gust {peak}"
        );
    }
}
