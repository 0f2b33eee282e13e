//! From the share of the fast-time sample flights that land safely to the
//! probability of a safe landing: a monotone piecewise-linear map fitted on
//! flown campaigns (`masc-campaign --fit-calibration`).
//!
//! Why: the share is a score, not a probability. The samples stand for the
//! air the plan cannot know (the wind around its estimate, the mean
//! vertical air of the approach), not for what the plan leaves out (the
//! energy the base turn loses or gains, a lateral miss in a gust), and
//! their spread is sized, not measured. On the development campaigns
//! (JSBSim and the built-in plant, seeds 21 and 22, 800 flights) a site at
//! a share of 0.75 landed safely 86–95 % of the time, one at 0.5 50–79 %:
//! the share was under-confident by 10–20 points. Mapped through what those
//! flights did, the figure `masc plan` and `site_selected` report, and that
//! `planner.min_safe_probability` is compared with, is the flown rate.

/// Why a calibration was refused: which of its two lists is at fault.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationError {
    Share(String),
    Probability(String),
}

impl std::fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CalibrationError::Share(why) | CalibrationError::Probability(why) => f.write_str(why),
        }
    }
}

/// A monotone map from the sample share (0–1) to a probability (0–1).
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    share: Vec<f64>,
    probability: Vec<f64>,
}

impl Calibration {
    /// The map through the points (`share[i]`, `probability[i]`): at least
    /// two, the shares rising strictly from 0 to 1, the probabilities in
    /// 0–1 and never falling. `Err` says which list and which rule a point
    /// breaks.
    pub fn new(share: Vec<f64>, probability: Vec<f64>) -> Result<Self, CalibrationError> {
        use CalibrationError::{Probability, Share};
        if share.len() != probability.len() {
            return Err(Probability(format!(
                "{} shares but {} probabilities: one each",
                share.len(),
                probability.len()
            )));
        }
        if share.len() < 2 {
            return Err(Share("at least two points (share 0 and share 1)".into()));
        }
        if share.first() != Some(&0.0) || share.last() != Some(&1.0) {
            return Err(Share("the shares must begin at 0 and end at 1".into()));
        }
        if let Some(i) =
            (1..share.len()).find(|&i| !share[i].is_finite() || share[i] <= share[i - 1])
        {
            return Err(Share(format!(
                "share {} does not rise above the one before it",
                share[i]
            )));
        }
        if let Some(p) = probability.iter().find(|p| !(0.0..=1.0).contains(*p)) {
            return Err(Probability(format!("probability {p} is outside 0–1")));
        }
        if let Some(i) = (1..probability.len()).find(|&i| probability[i] < probability[i - 1]) {
            return Err(Probability(format!(
                "probability {} falls below the one before it: the map must not fall",
                probability[i]
            )));
        }
        Ok(Self { share, probability })
    }

    /// The probability of a safe landing for a sample `share` (clamped to 0–1;
    /// a non-finite share maps to 0: no evidence of a safe landing).
    pub fn probability(&self, share: f64) -> f64 {
        if !share.is_finite() {
            return 0.0;
        }
        let x = share.clamp(0.0, 1.0);
        let i = self
            .share
            .windows(2)
            .position(|w| x <= w[1])
            .unwrap_or(self.share.len() - 2);
        let (x0, x1) = (self.share[i], self.share[i + 1]);
        let (y0, y1) = (self.probability[i], self.probability[i + 1]);
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_interpolates_between_its_points_and_never_falls() {
        // Given the share under-confident by about 15 points in the middle,
        let c = Calibration::new(vec![0.0, 0.5, 1.0], vec![0.0, 0.65, 0.95]).unwrap();
        // when shares are mapped, then the points are met, between them
        // the line, and outside 0–1 the ends;
        assert_eq!(c.probability(0.5), 0.65);
        assert!((c.probability(0.75) - 0.8).abs() < 1e-12);
        assert_eq!(c.probability(1.0), 0.95);
        assert_eq!(c.probability(1.5), 0.95);
        assert_eq!(c.probability(-0.2), 0.0);
        assert_eq!(c.probability(f64::NAN), 0.0);
        let mut last = 0.0;
        for k in 0..=100 {
            let p = c.probability(f64::from(k) / 100.0);
            assert!(p >= last, "{k}: {p} < {last}");
            last = p;
        }
        // and the identity (the SITL files' [0, 1] and [0, 1]) is the share.
        let identity = Calibration::new(vec![0.0, 1.0], vec![0.0, 1.0]).unwrap();
        assert_eq!(identity.probability(0.375), 0.375);
    }

    #[test]
    fn a_map_that_falls_or_leaves_out_an_end_is_refused_with_the_point() {
        let err = |s: Vec<f64>, p: Vec<f64>| Calibration::new(s, p).unwrap_err();
        let falls = err(vec![0.0, 0.5, 1.0], vec![0.0, 0.7, 0.6]);
        assert!(
            matches!(&falls, CalibrationError::Probability(w) if w.contains("0.6") && w.contains("fall")),
            "{falls}"
        );
        let no_end = err(vec![0.0, 0.5], vec![0.0, 0.5]);
        assert!(
            matches!(&no_end, CalibrationError::Share(w) if w.contains("end at 1")),
            "{no_end}"
        );
        let back = err(vec![0.0, 0.6, 0.5, 1.0], vec![0.0; 4]);
        assert!(
            matches!(&back, CalibrationError::Share(w) if w.contains("0.5")),
            "{back}"
        );
        let lengths = err(vec![0.0, 1.0], vec![0.0]);
        assert!(lengths.to_string().contains("one each"), "{lengths}");
        let range = err(vec![0.0, 1.0], vec![0.0, 1.2]);
        assert!(
            matches!(&range, CalibrationError::Probability(w) if w.contains("1.2")),
            "{range}"
        );
    }
}
