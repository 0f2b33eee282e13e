//! Helpers shared by the bridge's integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use mavlink_bridge::inprocess::LoopRun;

/// The repository root (the bridge crate sits one level down).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The paper's scenarios (Tables 1–3), sorted: `params/scenarios/paper-t*`.
pub fn paper_scenarios() -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(root().join("params/scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("paper-t")
        })
        .collect();
    files.sort();
    files
}

/// How far the landing time flown may be from the one predicted at the
/// failure, %: the validation issue's goal, for every scenario. Measured
/// in the paper's weather on JSBSim −0.3 … −3.0 % since the plan takes the
/// air's roughness into its sink (`executive::roughness`); without it
/// −0.3 … −4.9 %, and weather 4 once −5.1 % over UDP (the c172p sinks 2 %
/// faster in that turbulence than its still-air polar says).
pub const PREDICTION_TOLERANCE_PCT: f64 = 5.0;

/// The paper-scenario table's header, then one row per flight.
pub const PAPER_TABLE_HEADER: &str = "scenario | site | along m | cross m | heading ° | sink m/s | min V/stall | max bank ° | predicted s | flown s | error %";

/// One flight's row of that table; returns the landing-time prediction
/// error, %.
pub fn paper_table_row(name: &str, r: &LoopRun, stall_mps: f64) -> Option<f64> {
    let td = r.report.touchdown.as_ref()?;
    let (Some(predicted_s), Some(flown_s)) = r.landing_times_s() else {
        return None;
    };
    let err_pct = 100.0 * (flown_s - predicted_s) / predicted_s;
    println!(
        "{} | {:?} | {:.0} | {:+.1} | {:+.1} | {:.2} | {:.2} | {:.1} | {:.0} | {:.0} | {:+.1}",
        name,
        r.report.site,
        td.along_m,
        td.cross_m,
        td.heading_err_deg,
        td.sink_mps,
        r.report.min_airspeed_mps / stall_mps,
        r.report.max_bank_deg,
        predicted_s,
        flown_s,
        err_pct
    );
    Some(err_pct)
}
