//! The flight log: the truth next to what the autopilot was asked for, at a
//! fixed period, as CSV — what a person needs to see why a flight went
//! wrong (a bank overshoot, a sink the planner did not expect) without a
//! debugger. Opt-in (`BridgeOptions::log_period_s`): a 10-minute flight at
//! 10 Hz is 6 000 rows.

use std::fmt::Write as _;

use crate::plant::{Demand, PitchDemand, Truth};

/// One row: the truth after a step and the demand that step flew.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRow {
    pub t_s: f64,
    pub mode: String,
    pub truth: Truth,
    /// Height above the ground below the aircraft, m.
    pub height_agl_m: f64,
    pub demand: Demand,
}

/// The CSV header of [`to_csv`]; units in the names, angles in degrees.
pub const CSV_HEADER: &str = "t_s,mode,north_m,east_m,height_m,height_agl_m,airspeed_mps,\
true_airspeed_mps,vel_down_mps,roll_deg,pitch_deg,yaw_deg,wind_north_mps,wind_east_mps,\
wind_up_mps,rpm,bank_sp_deg,pitch_sp_deg,pitch_demand,throttle_frac";

/// Where column `name` of [`CSV_HEADER`] is, counting from 0.
pub fn column(name: &str) -> Option<usize> {
    CSV_HEADER.split(',').position(|c| c == name)
}

/// The rows as CSV. `pitch_sp_deg` is empty when the autopilot holds its
/// own pitch (`pitch_demand` says which: attitude, hold_height, glide).
pub fn to_csv(rows: &[LogRow]) -> String {
    let mut csv = String::with_capacity(160 * (rows.len() + 1));
    csv.push_str(CSV_HEADER);
    csv.push('\n');
    for r in rows {
        let t = &r.truth;
        let (pitch_sp, kind) = match r.demand.pitch {
            PitchDemand::Attitude { pitch_sp_rad } => {
                (format!("{:.2}", pitch_sp_rad.to_degrees()), "attitude")
            }
            PitchDemand::HoldHeight { .. } => (String::new(), "hold_height"),
            PitchDemand::Glide => (String::new(), "glide"),
            PitchDemand::Speed { .. } => (String::new(), "speed"),
        };
        let _ = writeln!(
            csv,
            "{:.2},{},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.0},{:.2},{},{},{:.3}",
            r.t_s,
            r.mode,
            t.north_m,
            t.east_m,
            t.height_m,
            r.height_agl_m,
            t.airspeed_mps,
            t.true_airspeed_mps,
            t.vel_ned_mps[2],
            t.roll_rad.to_degrees(),
            t.pitch_rad.to_degrees(),
            t.yaw_rad.to_degrees(),
            t.wind_ne_mps[0],
            t.wind_ne_mps[1],
            t.wind_up_mps,
            t.rpm,
            r.demand.bank_sp_rad.to_degrees(),
            pitch_sp,
            kind,
            r.demand.throttle_frac,
        );
    }
    csv
}
