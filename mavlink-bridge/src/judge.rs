//! The campaign's two verdicts on a flown engine-out case, and the weather
//! it was flown in. Pure: a flown report in, verdicts and figures out.
//!
//! - **Safe**: the aircraft is on a runway surface, either way along it,
//!   without damage: contact inside a runway rectangle (any runway, not
//!   only the one intended) that the profile's airframe survives (the
//!   bridge's "landed"), sink ≤ 2.5 m/s and bank ≤ 10° at contact,
//!   airspeed never below 1.1 × stall after the failure, bank never beyond
//!   45°. What a pilot calls a landing one walks away from.
//! - **Precise**: the validation criteria of the paper's scenarios: the
//!   intended runway, the first half of it, within a quarter of its width of
//!   the centreline, heading within 10°, sink ≤ 2.5 m/s, airspeed ≥ 1.1 ×
//!   stall and bank ≤ 31° all along.
//!
//! The operating envelope is the weather alone (the profile's
//! `[operating_envelope]`), so that a case is in or out of it whatever
//! runway the daemon chose.

use masc::guidance::Runway;
use masc::params::aircraft::OperatingEnvelope;
use masc::params::scenario::Weather;
use masc::report::{Outcome, RunReport};

/// Safe: the largest sink rate at contact, m/s.
pub const SAFE_SINK_MAX_MPS: f64 = 2.5;
/// Safe: the largest bank at contact, deg.
pub const SAFE_CONTACT_BANK_MAX_DEG: f64 = 10.0;
/// Safe: the largest bank at any time after the failure, deg.
pub const SAFE_BANK_MAX_DEG: f64 = 45.0;
/// Both: the lowest airspeed after the failure, as a multiple of stall.
pub const STALL_MARGIN: f64 = 1.1;
/// Precise: the largest bank at any time after the failure, deg (the
/// paper's 30° limit and a degree of autopilot overshoot).
pub const PRECISE_BANK_MAX_DEG: f64 = 31.0;
/// Precise: the largest heading error at contact, deg.
pub const PRECISE_HEADING_MAX_DEG: f64 = 10.0;

/// One verdict and the criteria it failed (empty when it holds).
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub holds: bool,
    pub why_not: Vec<String>,
}

impl Verdict {
    fn from(why_not: Vec<String>) -> Self {
        Self {
            holds: why_not.is_empty(),
            why_not,
        }
    }

    /// The failed criteria, `"; "`-joined; `None` when it holds.
    #[must_use]
    pub fn reasons(&self) -> Option<String> {
        (!self.holds).then(|| self.why_not.join("; "))
    }
}

/// Safe, as the module says.
#[must_use]
pub fn safe(report: &RunReport, stall_mps: f64) -> Verdict {
    let mut why = Vec::new();
    match (&report.site, &report.touchdown) {
        (Some(_), Some(td)) => {
            if report.outcome != Outcome::Landed {
                // The profile's own limits (its sink, bank or nose-down
                // pitch at contact) say the airframe broke.
                why.push(format!("{:?} on the runway", report.outcome));
            }
            if td.sink_mps > SAFE_SINK_MAX_MPS {
                why.push(format!("sink {:.2} m/s", td.sink_mps));
            }
            if td.bank_deg.abs() > SAFE_CONTACT_BANK_MAX_DEG {
                why.push(format!("contact bank {:+.1}°", td.bank_deg));
            }
        }
        (None, Some(_)) => why.push("off the runways".to_string()),
        (_, None) => why.push(format!("{:?}", report.outcome)),
    }
    flown_within(report, stall_mps, SAFE_BANK_MAX_DEG, &mut why);
    Verdict::from(why)
}

/// Precise, as the module says; `intended` is the site chosen at the
/// failure, `runway` the one the report's touchdown figures refer to.
#[must_use]
pub fn precise(
    report: &RunReport,
    intended: Option<&str>,
    runway: Option<&Runway>,
    stall_mps: f64,
) -> Verdict {
    let mut why = Vec::new();
    if report.outcome != Outcome::Landed {
        why.push(format!("{:?}", report.outcome));
    }
    if report.site.is_some() && report.site.as_deref() != intended {
        why.push(format!(
            "landed on {:?}, intended {intended:?}",
            report.site
        ));
    }
    if let (Some(td), Some(r)) = (&report.touchdown, runway) {
        if !(0.0..=r.length_m / 2.0).contains(&td.along_m) {
            why.push(format!("along {:.0} m", td.along_m));
        }
        if td.cross_m.abs() > r.width_m / 4.0 {
            why.push(format!("cross {:+.1} m", td.cross_m));
        }
        if td.heading_err_deg.abs() > PRECISE_HEADING_MAX_DEG {
            why.push(format!("heading {:+.1}°", td.heading_err_deg));
        }
        if td.sink_mps > SAFE_SINK_MAX_MPS {
            why.push(format!("sink {:.2} m/s", td.sink_mps));
        }
    }
    flown_within(report, stall_mps, PRECISE_BANK_MAX_DEG, &mut why);
    Verdict::from(why)
}

/// The limits both verdicts put on the whole glide: the airspeed floor and
/// a largest bank.
fn flown_within(report: &RunReport, stall_mps: f64, bank_max_deg: f64, why: &mut Vec<String>) {
    if report.min_airspeed_mps < STALL_MARGIN * stall_mps {
        why.push(format!("airspeed {:.1} m/s", report.min_airspeed_mps));
    }
    if report.max_bank_deg > bank_max_deg {
        why.push(format!("bank {:.1}°", report.max_bank_deg));
    }
}

/// Whether the weather is inside the operating envelope.
#[must_use]
pub fn inside_envelope(env: &OperatingEnvelope, w: &Weather) -> bool {
    w.wind_speed_kts <= env.wind_max_kts && w.turbulence_pct <= env.turbulence_max_pct
}

/// The wind along and across a runway, kt: the planner's own rule.
pub use masc::planner::runway_wind_kts;

/// The touchdown's miss along the runway expressed as height, m: how much
/// higher (positive) or lower the aircraft was than the height that would
/// have put it on the aimed point, at the glide ratio. The runway's
/// first half is then a window of −aim/ratio to +(length/2 − aim)/ratio.
#[must_use]
pub fn touchdown_height_error_m(along_m: f64, aim_m: f64, glide_ratio: f64) -> f64 {
    (along_m - aim_m) / glide_ratio
}

#[cfg(test)]
mod tests {
    use super::*;
    use masc::report::TouchdownReport;
    use masc::units::KTS_TO_MPS;

    fn report(site: Option<&str>, sink: f64, bank: f64, along: f64) -> RunReport {
        RunReport {
            scenario: "t".into(),
            backend: "builtin".into(),
            outcome: if site.is_some() {
                Outcome::Landed
            } else {
                Outcome::Crashed
            },
            site: site.map(str::to_string),
            failure_t_s: Some(5.0),
            touchdown: Some(TouchdownReport {
                runway: "a".into(),
                t_s: 100.0,
                along_m: along,
                cross_m: 1.0,
                heading_err_deg: 2.0,
                sink_mps: sink,
                airspeed_mps: 30.0,
                bank_deg: bank,
            }),
            min_airspeed_mps: 30.0,
            max_bank_deg: 30.0,
            max_pitch_deg: 5.0,
            min_pitch_deg: -5.0,
        }
    }

    fn runway() -> Runway {
        Runway {
            threshold_ne_m: nalgebra::Vector2::new(0.0, 0.0),
            height_m: 0.0,
            heading_rad: 0.0,
            length_m: 1000.0,
            width_m: 30.0,
        }
    }

    #[test]
    fn a_long_landing_on_another_runway_is_safe_but_not_precise() {
        let mut r = report(Some("b"), 1.2, 2.0, 800.0);
        r.touchdown.as_mut().unwrap().runway = "b".into();
        assert!(safe(&r, 24.7).holds);
        let p = precise(&r, Some("a"), Some(&runway()), 24.7);
        assert!(!p.holds);
        assert_eq!(p.why_not.len(), 2, "{:?}", p.why_not);
    }

    #[test]
    fn a_hard_or_banked_contact_or_one_off_the_runways_is_not_safe() {
        assert!(!safe(&report(Some("a"), 2.6, 0.0, 100.0), 24.7).holds);
        assert!(!safe(&report(Some("a"), 1.0, 11.0, 100.0), 24.7).holds);
        assert_eq!(
            safe(&report(None, 1.0, 0.0, -50.0), 24.7).why_not,
            vec!["off the runways".to_string()]
        );
        let mut slow = report(Some("a"), 1.0, 0.0, 100.0);
        slow.min_airspeed_mps = 27.0;
        assert!(!safe(&slow, 24.7).holds, "27 < 1.1 × 24.7");
        let mut broken = report(Some("a"), 1.0, 0.0, 100.0);
        broken.outcome = Outcome::Crashed; // nose first, say
        assert!(!safe(&broken, 24.7).holds);
    }

    #[test]
    fn wind_components_follow_the_landing_direction() {
        // Wind from the north (blowing south) at 10 kt on runway 36: headwind.
        let w = [-10.0 * KTS_TO_MPS, 0.0];
        let (tail, cross) = runway_wind_kts(w, 0.0);
        assert!((tail + 10.0).abs() < 1e-9 && cross.abs() < 1e-9);
        // The same on runway 18: tailwind; on runway 09: all across.
        assert!((runway_wind_kts(w, std::f64::consts::PI).0 - 10.0).abs() < 1e-9);
        let (tail, cross) = runway_wind_kts(w, std::f64::consts::FRAC_PI_2);
        assert!(tail.abs() < 1e-9 && (cross - 10.0).abs() < 1e-9);
    }

    #[test]
    fn the_envelope_is_the_weather_alone() {
        let env = OperatingEnvelope {
            wind_max_kts: 15.0,
            turbulence_max_pct: 25.0,
        };
        let mut w = Weather {
            wind_speed_kts: 15.0,
            turbulence_pct: 25.0,
            ..Weather::default()
        };
        assert!(inside_envelope(&env, &w));
        w.turbulence_pct = 25.1;
        assert!(!inside_envelope(&env, &w));
    }
}
