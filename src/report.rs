//! The truth of a run (../shared/INTERFACES.md, `--report FILE`), written by
//! the bridge and by `masc sim`.

use serde::Serialize;

use crate::guidance::Runway;
use crate::params::AircraftProfile;
use crate::units::wrap_pi;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Landed,
    Crashed,
    Timeout,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TouchdownReport {
    /// The runway `along_m` and `cross_m` are measured on: the one whose
    /// rectangle holds the touchdown, else the one with the nearest threshold.
    pub runway: String,
    pub t_s: f64,
    pub along_m: f64,
    pub cross_m: f64,
    pub heading_err_deg: f64,
    pub sink_mps: f64,
    pub airspeed_mps: f64,
    pub bank_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    pub scenario: String,
    pub backend: String,
    pub outcome: Outcome,
    /// The runway whose rectangle holds the touchdown point.
    pub site: Option<String>,
    /// When the engine failed, simulated s; `null`: it never did.
    pub failure_t_s: Option<f64>,
    pub touchdown: Option<TouchdownReport>,
    pub min_airspeed_mps: f64,
    pub max_bank_deg: f64,
    pub max_pitch_deg: f64,
    pub min_pitch_deg: f64,
}

/// The ground contact as the report describes it, against every runway.
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    pub t_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub heading_rad: f64,
    pub sink_mps: f64,
    pub airspeed_mps: f64,
    pub bank_rad: f64,
    pub pitch_rad: f64,
}

/// Which runway (if any) holds the contact, and whether the airframe survived.
pub fn judge_contact(
    contact: &Contact,
    runways: &[(String, Runway)],
    profile: &AircraftProfile,
) -> (Outcome, Option<String>, Option<TouchdownReport>) {
    let p = nalgebra::Vector2::new(contact.north_m, contact.east_m);
    // A strip listed both ways is two runways on one rectangle: the one
    // landed on is the one whose direction the aircraft flew.
    let hit = runways
        .iter()
        .filter(|(_, r)| r.contains(p))
        .min_by(|a, b| {
            let ea = wrap_pi(contact.heading_rad - a.1.heading_rad).abs();
            let eb = wrap_pi(contact.heading_rad - b.1.heading_rad).abs();
            ea.total_cmp(&eb)
        });
    // Report against the runway hit, or the nearest one when none was.
    let reference = hit.or_else(|| {
        runways.iter().min_by(|a, b| {
            let da = (a.1.threshold_ne_m - p).norm();
            let db = (b.1.threshold_ne_m - p).norm();
            da.total_cmp(&db)
        })
    });
    let td = reference.map(|(name, r)| {
        let (along_m, cross_m) = r.along_cross(p);
        TouchdownReport {
            runway: name.clone(),
            t_s: contact.t_s,
            along_m,
            cross_m,
            heading_err_deg: wrap_pi(contact.heading_rad - r.heading_rad).to_degrees(),
            sink_mps: contact.sink_mps,
            airspeed_mps: contact.airspeed_mps,
            bank_deg: contact.bank_rad.to_degrees(),
        }
    });
    let t = &profile.touchdown;
    let survived = contact.sink_mps <= t.sink_max_mps
        && contact.bank_rad.abs().to_degrees() <= t.bank_max_deg
        && contact.pitch_rad.to_degrees() >= t.pitch_min_deg;
    let outcome = if hit.is_some() && survived {
        Outcome::Landed
    } else {
        Outcome::Crashed
    };
    (outcome, hit.map(|(n, _)| n.clone()), td)
}
