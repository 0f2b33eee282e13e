//! The validation campaign: N random engine-out problems nobody tuned for —
//! position, height, heading, failure time, wind from any direction up to
//! 25 kt, turbulence, gusts, shear, one to six sites — each flown closed
//! loop (daemon session + bridge in one process, real MAVLink frames), in
//! parallel, on the built-in plant or JSBSim; then a Markdown summary and
//! SVG plots a person can read at a glance.
//!
//! Every scenario is written out as a scenario file, so a worst case is
//! re-flown with `mavlink-bridge --scenario <that file>` or `masc demo`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use masc::daemon::Session;
use masc::model::weather::{Rng, WindField};
use masc::params::{AircraftProfile, DaemonParams, Scenario, SiteSet};
use masc::report::Outcome;
use plotters::prelude::*;
use rayon::prelude::*;

use crate::inprocess;
use crate::judge;
use crate::world::{Bridge, BridgeOptions, JsbsimTurbulence};

/// Which plant flies the campaign.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Backend {
    Builtin,
    /// JSBSim's c172p, in its own Milspec turbulence or the built-in
    /// model's (fed in as wind): the difference splits the planner's model
    /// error from what turbulence does to the aircraft.
    Jsbsim {
        python: String,
        turbulence: JsbsimTurbulence,
    },
}

impl Backend {
    /// A run of `scenario` on this backend.
    ///
    /// # Errors
    /// JSBSim's helper cannot start.
    pub fn bridge(
        &self,
        scenario: Scenario,
        profile: AircraftProfile,
        mut opts: BridgeOptions,
    ) -> Result<Bridge, String> {
        match self {
            Backend::Builtin => Ok(Bridge::new(scenario, profile, &opts)),
            Backend::Jsbsim { python, turbulence } => {
                opts.jsbsim_turbulence = *turbulence;
                Bridge::jsbsim(scenario, profile, &opts, python).map_err(|e| e.to_string())
            }
        }
    }
}

/// Writes a run's events, one JSON object a line, to
/// `<out_dir>/events/<stem>.jsonl` and, with `flight_log`, its flight log
/// to `<out_dir>/logs/<stem>.csv`.
///
/// # Errors
/// A file cannot be written.
pub fn write_run_files(
    out_dir: &Path,
    stem: &str,
    run: &inprocess::LoopRun,
    flight_log: bool,
) -> Result<(), String> {
    if flight_log {
        let log_file = out_dir.join(LOGS_DIR).join(format!("{stem}.csv"));
        std::fs::write(&log_file, crate::flightlog::to_csv(&run.log))
            .map_err(|e| format!("cannot write {}: {e}", log_file.display()))?;
    }
    let events: String = run
        .events
        .iter()
        .filter_map(|e| serde_json::to_string(e).ok())
        .map(|line| line + "\n")
        .collect();
    let events_file = out_dir.join(EVENTS_DIR).join(format!("{stem}.jsonl"));
    std::fs::write(&events_file, events).map_err(|e| e.to_string())
}

#[derive(Debug, Clone)]
pub struct CampaignArgs {
    pub n: usize,
    pub seed: u64,
    pub backend: Backend,
    /// The autopilot face (ArduPlane publishes RPM, PX4 does not).
    pub face: crate::face::FaceKind,
    /// Stop each case [`DETECTION_ONLY_AFTER_S`] after the failure: only
    /// the detection latency is measured (`detection.md`).
    pub detection_only: bool,
    pub params: PathBuf,
    pub out_dir: PathBuf,
    /// Fly only these case indices (empty: all `n`), to re-fly the failures
    /// a summary lists without flying the rest.
    pub only: Vec<usize>,
    /// Also write each case's [flight log](crate::flightlog) (10 Hz) to
    /// `<out>/logs/campaign-NNN.csv`.
    pub flight_logs: bool,
}

/// One flown scenario.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CaseResult {
    pub index: usize,
    pub seed: u64,
    pub scenario_file: PathBuf,
    /// The scenario's weather: turbulence, %, and steady wind, kt.
    pub turbulence_pct: f64,
    pub wind_kts: f64,
    /// The weather is inside the profile's `[operating_envelope]`.
    pub inside_envelope: bool,
    /// Some site was feasible at the failure.
    pub any_feasible: bool,
    /// Some site was feasible and within the profile's wind limits at the
    /// failure (as the planner saw the wind).
    pub feasible_within_wind_limits: bool,
    /// ... at the failure or at any re-plan before the approach began
    /// (while the site could still change; with `executive.pin_site` every
    /// re-plan is committed, and this is the flag above).
    pub feasible_within_wind_limits_in_glide: bool,
    /// The site chosen at the failure was predicted feasible.
    pub chosen_feasible: bool,
    /// The planner's estimated probability of a safe landing on the site
    /// chosen at the failure (`None` with a single wind sample).
    pub predicted_safe_probability: Option<f64>,
    /// The share of its sample flights that landed safely, before the
    /// calibration (what [`fit_calibration`] fits).
    pub predicted_sample_share: Option<f64>,
    pub intended: Option<String>,
    pub outcome: Outcome,
    pub site: Option<String>,
    pub along_m: Option<f64>,
    pub cross_m: Option<f64>,
    pub heading_err_deg: Option<f64>,
    pub sink_mps: Option<f64>,
    pub touchdown_bank_deg: Option<f64>,
    /// The miss along the intended runway as height, m (see
    /// [`judge::touchdown_height_error_m`]); `None` further than
    /// [`HEIGHT_ERROR_AXIS_M`] from that runway's centreline.
    pub touchdown_height_error_m: Option<f64>,
    /// The energy above the final's path where the final began and where
    /// its S-turns stopped, m (the daemon's `approach_leg` events; `None`
    /// for an approach that did not reach them).
    pub final_energy_above_path_m: Option<f64>,
    pub short_final_energy_above_path_m: Option<f64>,
    /// The ground-level wind (shear included) at the runway landed on, else
    /// the one intended, kt: tailwind (negative: headwind) and crosswind.
    pub ground_tailwind_kts: Option<f64>,
    pub ground_crosswind_kts: Option<f64>,
    pub min_airspeed_over_stall: f64,
    pub max_bank_deg: f64,
    pub predicted_s: Option<f64>,
    pub flown_s: Option<f64>,
    pub detection_s: Option<f64>,
    pub switches: usize,
    /// On a runway, either way, undamaged ([`judge::safe`]).
    pub safe: bool,
    pub why_not_safe: Option<String>,
    /// Met every validation criterion on the intended site ([`judge::precise`]).
    pub precise: bool,
    pub why_not_precise: Option<String>,
}

/// A random scenario, as a scenario file's text (deterministic in `seed`).
pub fn random_scenario(index: usize, seed: u64, aircraft: &str) -> String {
    let mut r = Rng::new(seed);
    let mut u = |a: f64, b: f64| a + (b - a) * r.uniform();
    let terrain = u(0.0, 400.0);
    let height = terrain + u(800.0, 3500.0);
    let bearing = u(0.0, std::f64::consts::TAU);
    let dist = u(2_000.0, 18_000.0);
    let (north, east) = (dist * bearing.cos(), dist * bearing.sin());
    let heading = u(0.0, 360.0);
    let failure_at = u(5.0, 30.0);
    let wind_from = u(0.0, 360.0);
    let wind_kts = u(0.0, 25.0);
    let turbulence = u(0.0, 30.0);
    let gust = u(0.0, 10.0);
    let shear = u(-45.0, 45.0);
    let n_sites = 1 + (u(0.0, 5.999) as usize);
    let mut text = format!(
        "# Campaign case {index}, seed {seed}: drawn at random by mavlink-bridge's campaign.\n\
         name = \"campaign-{index:03}\"\naircraft = \"{aircraft}\"\nduration_s = 2400.0\n\n\
         [origin]\nlat_deg = 40.7\nlon_deg = -74.0\nalt_m = 0.0\n\n[terrain]\nheight_m = {terrain:.1}\n\n\
         [initial]\nnorth_m = {north:.1}\neast_m = {east:.1}\nheight_m = {height:.1}\nheading_deg = {heading:.1}\nairspeed_mps = 50.0\n\n\
         [failure]\nat_s = {failure_at:.1}\nkind = \"stop\"\n\n\
         [weather]\nwind_from_deg = {wind_from:.1}\nwind_speed_kts = {wind_kts:.1}\nturbulence_pct = {turbulence:.1}\n\
         gust_increase_kts = {gust:.1}\nwind_shear_deg = {shear:.1}\nseed = {seed}\n"
    );
    for s in 0..n_sites {
        // Sites scattered within 14 km of the origin, any runway heading;
        // like real strips, each may be landed either way.
        let b = u(0.0, std::f64::consts::TAU);
        let d = u(0.0, 14_000.0);
        let _ = write!(
            text,
            "\n[[site]]\nname = \"site{}\"\nnorth_m = {:.1}\neast_m = {:.1}\nrunway_heading_deg = {:.1}\nlength_m = {:.0}\nwidth_m = 30.0\nreciprocal = true\n",
            s + 1,
            d * b.cos(),
            d * b.sin(),
            u(0.0, 360.0),
            u(900.0, 1600.0)
        );
    }
    text
}

/// Under the output directory: each case's scenario file and its events.
pub const SCENARIOS_DIR: &str = "scenarios";
pub const EVENTS_DIR: &str = "events";
pub const LOGS_DIR: &str = "logs";
/// The flight logs' period, s.
pub const LOG_PERIOD_S: f64 = 0.1;
/// A touchdown's miss along the intended runway counts as a height error
/// only this close to its centreline, m (short, long, or on it): further
/// off, the nearest threshold's "along" says nothing about the energy.
pub const HEIGHT_ERROR_AXIS_M: f64 = 150.0;

/// Parameter overrides the daemon needs behind `face`: PX4 puts the
/// throttle on another output than ArduPlane's SERVO3, so behind PX4 the
/// daemon reads VFR_HUD.throttle, as params/px4-sitl.toml does (reading
/// servo 3 there sees a steady 1500 µs: "50 %" whatever the lever).
pub fn face_overrides(face: crate::face::FaceKind) -> Vec<(String, String)> {
    match face {
        crate::face::FaceKind::ArduPlane => Vec::new(),
        crate::face::FaceKind::Px4 => vec![(
            "telemetry.throttle_servo_channel".to_string(),
            "0".to_string(),
        )],
    }
}

/// Makes `out_dir`'s folders for scenario files and events, and for
/// flight logs when they are asked for.
///
/// # Errors
/// A folder cannot be made.
pub fn make_out_dirs(out_dir: &Path, flight_logs: bool) -> Result<(), String> {
    let logs = flight_logs.then_some(LOGS_DIR);
    for dir in [Some(SCENARIOS_DIR), Some(EVENTS_DIR), logs]
        .into_iter()
        .flatten()
    {
        std::fs::create_dir_all(out_dir.join(dir)).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Flies cases `only` (all `0..n` when empty) in parallel with `fly`,
/// printing a progress line per case (`[done/all] <label> i: <say(result)>
/// (elapsed)`); the first error ends the campaign.
///
/// # Errors
/// Whatever `fly` returned for a case that failed.
pub fn fly_cases<T: Send>(
    n: usize,
    only: &[usize],
    label: &str,
    fly: impl Fn(usize) -> Result<T, String> + Sync,
    say: impl Fn(&Result<T, String>) -> String + Sync,
) -> Result<Vec<T>, String> {
    let cases: Vec<usize> = if only.is_empty() {
        (0..n).collect()
    } else {
        only.to_vec()
    };
    let done = AtomicUsize::new(0);
    let t0 = std::time::Instant::now();
    cases
        .par_iter()
        .map(|&i| {
            let r = fly(i);
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            eprintln!(
                "[{d}/{}] {label} {i}: {}, {:.0} s",
                cases.len(),
                say(&r),
                t0.elapsed().as_secs_f64()
            );
            r
        })
        .collect()
}

/// A detection-only case is flown this long past the failure, s.
pub const DETECTION_ONLY_AFTER_S: f64 = 20.0;

/// Ends a run at a given bridge time.
struct StopAt(f64);
impl inprocess::LinkFault for StopAt {
    fn stop(&mut self, t_s: f64) -> bool {
        t_s >= self.0
    }
}

/// Flies one case.
fn fly_case(args: &CampaignArgs, index: usize) -> Result<CaseResult, String> {
    let seed = args.seed.wrapping_mul(1_000_003).wrapping_add(index as u64);
    let p =
        DaemonParams::load(&args.params, &face_overrides(args.face)).map_err(|e| e.to_string())?;
    let profile = AircraftProfile::load(&p.aircraft_path()).map_err(|e| e.to_string())?;
    let aircraft = p.planner.aircraft.clone();
    let file = args
        .out_dir
        .join(SCENARIOS_DIR)
        .join(format!("campaign-{index:03}.toml"));
    std::fs::write(&file, random_scenario(index, seed, &aircraft)).map_err(|e| e.to_string())?;
    let scenario = Scenario::load(&file).map_err(|e| e.to_string())?;
    let sites = SiteSet::load(&file).map_err(|e| e.to_string())?;
    let stall = profile.engine_out.stall_speed_mps;
    let glide_ratio = profile.engine_out.glide_ratio;
    let envelope = profile.operating_envelope.clone();
    let touchdown_frac = p.guidance.touchdown_frac;
    let session = Session::with_aircraft(p, profile.clone(), Some(sites));
    let opts = BridgeOptions {
        face: args.face,
        log_period_s: args.flight_logs.then_some(LOG_PERIOD_S),
        ..BridgeOptions::default()
    };
    let bridge = args.backend.bridge(scenario.clone(), profile, opts)?;
    let run = if args.detection_only {
        let end = scenario.failure_at_s().unwrap_or(0.0) + DETECTION_ONLY_AFTER_S;
        inprocess::fly_with(bridge, session, &mut StopAt(end))
    } else {
        inprocess::fly(bridge, session)
    };
    write_run_files(
        &args.out_dir,
        &format!("campaign-{index:03}"),
        &run,
        args.flight_logs,
    )?;
    let sel = run.events.iter().find(|e| e.event == "site_selected");
    let chosen_feasible = sel.is_some_and(|e| e.detail["feasible"] == true);
    let predicted_safe_probability = sel.and_then(|e| e.detail["safe_probability"].as_f64());
    let predicted_sample_share = sel.and_then(|e| e.detail["sample_safe_share"].as_f64());
    let any_feasible = sel.is_some_and(|e| {
        e.detail["sites"]
            .as_array()
            .is_some_and(|a| a.iter().any(|s| s["feasible"] == true))
    });
    let within_limits_feasible = |e: &masc::daemon::Event| {
        e.detail["sites"].as_array().is_some_and(|a| {
            a.iter()
                .any(|s| s["feasible"] == true && s["within_wind_limits"] == true)
        })
    };
    let feasible_within_wind_limits = sel.is_some_and(within_limits_feasible);
    let feasible_within_wind_limits_in_glide = feasible_within_wind_limits
        || run
            .events
            .iter()
            .filter(|e| e.event == "replanned" && e.detail["committed"] == false)
            .any(within_limits_feasible);
    let intended = run.intended_site();
    let failure_vehicle_s = crate::BOOT_OFFSET_S + scenario.failure_at_s().unwrap_or(0.0);
    let detection_s = run
        .events
        .iter()
        .find(|e| e.event == "engine_failure")
        .and_then(|e| e.t_s)
        .map(|t| t - failure_vehicle_s);
    let (predicted_s, flown_s) = run.landing_times_s();
    let td = run.report.touchdown.clone();
    let site = run.report.site.clone();
    let runways = masc::sim::candidates(&scenario);
    let runway_named = |name: Option<&String>| {
        runways
            .iter()
            .find(|c| Some(&c.name) == name)
            .map(|c| c.runway)
    };
    let touchdown_runway = runway_named(td.as_ref().map(|t| &t.runway));
    let intended_runway = runway_named(intended.as_ref());
    let safe = judge::safe(&run.report, stall);
    let precise = judge::precise(
        &run.report,
        intended.as_deref(),
        touchdown_runway.as_ref(),
        stall,
    );
    // The ground-level wind (the steady wind turned by the shear) along and
    // across the runway landed on, else the one intended.
    let ground_wind = WindField::new(
        &scenario.weather,
        scenario.initial.height_m,
        scenario.terrain.height_m,
    )
    .mean_ne_mps(scenario.terrain.height_m);
    let wind_runway = site.as_ref().and(touchdown_runway).or(intended_runway);
    let (tailwind_kts, crosswind_kts) = wind_runway
        .map(|r| judge::runway_wind_kts(ground_wind, r.heading_rad))
        .unzip();
    let height_error_m = match (&td, intended_runway) {
        (Some(t), Some(r))
            if Some(&t.runway) == intended.as_ref() && t.cross_m.abs() <= HEIGHT_ERROR_AXIS_M =>
        {
            Some(judge::touchdown_height_error_m(
                t.along_m,
                touchdown_frac * r.length_m,
                glide_ratio,
            ))
        }
        _ => None,
    };
    Ok(CaseResult {
        index,
        seed,
        scenario_file: file,
        turbulence_pct: scenario.weather.turbulence_pct,
        wind_kts: scenario.weather.wind_speed_kts,
        inside_envelope: judge::inside_envelope(&envelope, &scenario.weather),
        any_feasible,
        feasible_within_wind_limits,
        feasible_within_wind_limits_in_glide,
        chosen_feasible,
        predicted_safe_probability,
        predicted_sample_share,
        intended,
        outcome: run.report.outcome,
        site,
        along_m: td.as_ref().map(|t| t.along_m),
        cross_m: td.as_ref().map(|t| t.cross_m),
        heading_err_deg: td.as_ref().map(|t| t.heading_err_deg),
        sink_mps: td.as_ref().map(|t| t.sink_mps),
        touchdown_bank_deg: td.as_ref().map(|t| t.bank_deg),
        touchdown_height_error_m: height_error_m,
        final_energy_above_path_m: approach_energy_m(&run.events, "final"),
        short_final_energy_above_path_m: approach_energy_m(&run.events, "short_final"),
        ground_tailwind_kts: tailwind_kts,
        ground_crosswind_kts: crosswind_kts,
        min_airspeed_over_stall: run.report.min_airspeed_mps / stall,
        max_bank_deg: run.report.max_bank_deg,
        predicted_s,
        flown_s,
        detection_s,
        switches: run
            .events
            .iter()
            .filter(|e| e.event == "site_switched")
            .count(),
        safe: safe.holds,
        why_not_safe: safe.reasons(),
        precise: precise.holds,
        why_not_precise: precise.reasons(),
    })
}

/// The energy above the final's path at the last `approach_leg` mark
/// named `leg` (the last: a switch flies a new approach).
fn approach_energy_m(events: &[masc::daemon::Event], leg: &str) -> Option<f64> {
    events
        .iter()
        .rev()
        .find(|e| e.event == "approach_leg" && e.detail["leg"] == leg)
        .and_then(|e| e.detail["energy_above_path_m"].as_f64())
}

/// Where the miss was made: the energy above the final's path where the
/// final began and where its S-turns stopped, and the touchdown height
/// error, by verdict (median and the 10th–90th percentiles, m).
fn approach_energy_table(cases: &[&CaseResult]) -> String {
    let mut s = String::from(
        "| cases | n | final begins | S-turns stop | touchdown height error |\n|---|---|---|---|---|\n",
    );
    let spread = |v: Vec<f64>| -> String {
        let mut v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
        if v.len() < 3 {
            return "—".into();
        }
        v.sort_by(f64::total_cmp);
        let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
        format!("{:+.0} ({:+.0}…{:+.0}) m", q(0.5), q(0.1), q(0.9))
    };
    for name in ["precise", "safe, not precise", "not safe"] {
        let keep = |c: &CaseResult| match name {
            "precise" => c.precise,
            "not safe" => !c.safe,
            _ => c.safe && !c.precise,
        };
        let g: Vec<&CaseResult> = cases.iter().copied().filter(|c| keep(c)).collect();
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} |",
            g.len(),
            spread(
                g.iter()
                    .filter_map(|c| c.final_energy_above_path_m)
                    .collect()
            ),
            spread(
                g.iter()
                    .filter_map(|c| c.short_final_energy_above_path_m)
                    .collect()
            ),
            spread(
                g.iter()
                    .filter_map(|c| c.touchdown_height_error_m)
                    .collect()
            ),
        );
    }
    s.push('\n');
    s
}

/// The turbulence bins of the summary's per-turbulence tables: name and
/// [lo, hi) in percent.
const TURBULENCE_BINS: [(&str, f64, f64); 3] = [
    ("0–10 %", 0.0, 10.0),
    ("10–20 %", 10.0, 20.0),
    ("≥ 20 %", 20.0, f64::INFINITY),
];

/// A row of a weather table: its name, the bin [lo, hi) and what is binned
/// (`None`: the case has no such figure and sits in no bin).
type WeatherBin = (&'static str, f64, f64, fn(&CaseResult) -> Option<f64>);

/// "k/n = p %" of the cases that meet `f`.
fn share(cases: &[&CaseResult], f: fn(&CaseResult) -> bool) -> String {
    let k = cases.iter().filter(|c| f(c)).count();
    if cases.is_empty() {
        return "0/0".to_string();
    }
    format!(
        "{k}/{} = {}",
        cases.len(),
        pct(k as f64 / cases.len().max(1) as f64)
    )
}

/// Safe and precise among `cases`, by turbulence, by wind, and by the
/// ground-level cross- and tailwind at the touchdown runway: where the
/// system stops coping.
fn by_weather(cases: &[&CaseResult]) -> String {
    let mut s = String::from("| weather | cases | safe | precise |\n|---|---|---|---|\n");
    let bins: [WeatherBin; 14] = [
        ("turbulence 0–10 %", 0.0, 10.0, |c| Some(c.turbulence_pct)),
        ("turbulence 10–20 %", 10.0, 20.0, |c| {
            Some(c.turbulence_pct)
        }),
        ("turbulence ≥ 20 %", 20.0, f64::INFINITY, |c| {
            Some(c.turbulence_pct)
        }),
        ("wind 0–10 kt", 0.0, 10.0, |c| Some(c.wind_kts)),
        ("wind 10–20 kt", 10.0, 20.0, |c| Some(c.wind_kts)),
        ("wind ≥ 20 kt", 20.0, f64::INFINITY, |c| Some(c.wind_kts)),
        ("ground crosswind 0–5 kt", 0.0, 5.0, |c| {
            c.ground_crosswind_kts
        }),
        ("ground crosswind 5–10 kt", 5.0, 10.0, |c| {
            c.ground_crosswind_kts
        }),
        ("ground crosswind 10–15 kt", 10.0, 15.0, |c| {
            c.ground_crosswind_kts
        }),
        ("ground crosswind ≥ 15 kt", 15.0, f64::INFINITY, |c| {
            c.ground_crosswind_kts
        }),
        ("ground headwind", f64::NEG_INFINITY, 0.0, |c| {
            c.ground_tailwind_kts
        }),
        ("ground tailwind 0–5 kt", 0.0, 5.0, |c| {
            c.ground_tailwind_kts
        }),
        ("ground tailwind 5–10 kt", 5.0, 10.0, |c| {
            c.ground_tailwind_kts
        }),
        ("ground tailwind ≥ 10 kt", 10.0, f64::INFINITY, |c| {
            c.ground_tailwind_kts
        }),
    ];
    for (name, lo, hi, of) in bins {
        let in_bin: Vec<&CaseResult> = cases
            .iter()
            .copied()
            .filter(|c| of(c).is_some_and(|x| (lo..hi).contains(&x)))
            .collect();
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            in_bin.len(),
            share(&in_bin, |c| c.safe),
            share(&in_bin, |c| c.precise)
        );
    }
    s.push('\n');
    s
}

/// Safe and precise among `cases` that switched site at least once and
/// among those that never did, per turbulence bin: whether a change of
/// mind helps or hurts.
fn switches_by_turbulence(cases: &[&CaseResult]) -> String {
    let mut s = String::from(
        "| turbulence | switched: cases | safe | precise | never switched: cases | safe | precise |\n|---|---|---|---|---|---|---|\n",
    );
    for (name, lo, hi) in TURBULENCE_BINS {
        let bin = |switched: bool| -> Vec<&CaseResult> {
            cases
                .iter()
                .copied()
                .filter(|c| (lo..hi).contains(&c.turbulence_pct) && (c.switches > 0) == switched)
                .collect()
        };
        let (sw, never) = (bin(true), bin(false));
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} | {} | {} |",
            sw.len(),
            share(&sw, |c| c.safe),
            share(&sw, |c| c.precise),
            never.len(),
            share(&never, |c| c.safe),
            share(&never, |c| c.precise)
        );
    }
    s.push('\n');
    s
}

/// Predicted probability of a safe landing (the site chosen at the
/// failure) against the flown outcome, by decile of the prediction: a
/// calibrated verdict has the flown safe rate near the predicted one.
fn reliability(cases: &[CaseResult]) -> String {
    let mut s = String::from(
        "| predicted | cases | mean predicted | flown safe | difference |\n|---|---|---|---|---|\n",
    );
    for d in 0..10 {
        let (lo, hi) = (d as f64 / 10.0, (d + 1) as f64 / 10.0);
        let bin: Vec<(f64, bool)> = cases
            .iter()
            .filter_map(|c| Some((c.predicted_safe_probability?, c.safe)))
            .filter(|(p, _)| *p >= lo && (*p < hi || (d == 9 && *p <= 1.0)))
            .collect();
        if bin.is_empty() {
            continue;
        }
        let n = bin.len() as f64;
        let mean_p = bin.iter().map(|b| b.0).sum::<f64>() / n;
        let safe = bin.iter().filter(|b| b.1).count() as f64 / n;
        let _ = writeln!(
            s,
            "| {:.0}–{:.0} % | {} | {} | {} | {:+.0} points |",
            100.0 * lo,
            100.0 * hi,
            bin.len(),
            pct(mean_p),
            pct(safe),
            100.0 * (safe - mean_p)
        );
    }
    s.push('\n');
    s
}

/// Pseudo-flights each share's flown rate is shrunk towards the share
/// with, so that a share few cases had stays near itself.
const CALIBRATION_PRIOR_CASES: f64 = 2.0;

/// One point of a fitted calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationPoint {
    pub share: f64,
    pub cases: usize,
    pub flown_safe: usize,
    /// The probability the share maps to.
    pub probability: f64,
}

/// The calibration (`masc::planner::calibration`) flights support: for
/// each sample share the planner gave the site chosen at the failure
/// (`(share, safe)`, one per flight; the outcome is the flight's, after any
/// switch: what the daemon's policy made of that site), the flown safe
/// rate, shrunk towards the share by
/// `CALIBRATION_PRIOR_CASES` and made monotone by pooling adjacent
/// violators (isotonic regression), with the ends 0 and 1 added where no
/// flight had them (1 at the highest rate fitted: no evidence of more).
pub fn fit_calibration(flights: &[(f64, bool)]) -> Vec<CalibrationPoint> {
    let mut shares: Vec<f64> = flights
        .iter()
        .map(|f| f.0)
        .filter(|s| (0.0..=1.0).contains(s))
        .collect();
    shares.sort_by(f64::total_cmp);
    shares.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    // (points, pooled weight, pooled value) blocks, merged while they fall.
    let mut blocks: Vec<(Vec<CalibrationPoint>, f64, f64)> = Vec::new();
    for share in shares {
        let mine: Vec<bool> = flights
            .iter()
            .filter(|f| (f.0 - share).abs() < 1e-9)
            .map(|f| f.1)
            .collect();
        let safe = mine.iter().filter(|s| **s).count();
        let w = mine.len() as f64 + CALIBRATION_PRIOR_CASES;
        let v = (safe as f64 + CALIBRATION_PRIOR_CASES * share) / w;
        let point = CalibrationPoint {
            share,
            cases: mine.len(),
            flown_safe: safe,
            probability: v,
        };
        blocks.push((vec![point], w, v));
        while blocks.len() > 1 && blocks[blocks.len() - 2].2 > blocks[blocks.len() - 1].2 {
            let (pts, w2, v2) = blocks.pop().expect("two blocks");
            let last = blocks.last_mut().expect("two blocks");
            last.2 = (last.1 * last.2 + w2 * v2) / (last.1 + w2);
            last.1 += w2;
            last.0.extend(pts);
        }
    }
    let mut points: Vec<CalibrationPoint> = blocks
        .into_iter()
        .flat_map(|(pts, _, v)| {
            pts.into_iter().map(move |p| CalibrationPoint {
                probability: v,
                ..p
            })
        })
        .collect();
    if points.first().is_none_or(|p| p.share > 0.0) {
        points.insert(
            0,
            CalibrationPoint {
                share: 0.0,
                cases: 0,
                flown_safe: 0,
                probability: 0.0,
            },
        );
    }
    let top = points.last().map_or(1.0, |p| p.probability);
    if points.last().is_some_and(|p| p.share < 1.0) {
        points.push(CalibrationPoint {
            share: 1.0,
            cases: 0,
            flown_safe: 0,
            probability: top,
        });
    }
    points
}

/// A fitted calibration as a table and as the two `[planner]` lines of a
/// parameter file.
pub fn calibration_text(points: &[CalibrationPoint]) -> String {
    let mut s =
        String::from("| sample share | cases | flown safe | probability |\n|---|---|---|---|\n");
    for p in points {
        let flown = if p.cases == 0 {
            "—".to_string()
        } else {
            pct(p.flown_safe as f64 / p.cases as f64)
        };
        let _ = writeln!(
            s,
            "| {:.3} | {} | {flown} | {:.2} |",
            p.share, p.cases, p.probability
        );
    }
    // The shares in full (campaigns pooled with different sample counts
    // can differ in the fourth digit: rounded, two would print the same and
    // the daemon would refuse the map); the probabilities to three digits.
    let shares: Vec<String> = points.iter().map(|p| format!("{:?}", p.share)).collect();
    let probabilities: Vec<String> = points
        .iter()
        .map(|p| format!("{:.3}", p.probability))
        .collect();
    let _ = writeln!(
        s,
        "\n```toml\ncalibration_share = [{}]\ncalibration_probability = [{}]\n```\n",
        shares.join(", "),
        probabilities.join(", ")
    );
    s
}

/// The (share, safe) pairs of a campaign's `results.json` (a campaign
/// flown before the share was recorded has the probability uncalibrated:
/// it is the share).
pub fn calibration_flights(results_json: &str) -> Result<Vec<(f64, bool)>, String> {
    let v: serde_json::Value = serde_json::from_str(results_json).map_err(|e| e.to_string())?;
    let cases = v.as_array().ok_or("results.json is not a list of cases")?;
    Ok(cases
        .iter()
        .filter_map(|c| {
            let share = c["predicted_sample_share"]
                .as_f64()
                .or_else(|| c["predicted_safe_probability"].as_f64())?;
            Some((share, c["safe"].as_bool()?))
        })
        .collect())
}

/// The touchdown height error's mean and standard deviation per
/// turbulence bin, over the touchdowns on the intended runway's axis.
fn height_error_by_turbulence(cases: &[&CaseResult]) -> String {
    let mut s = String::from("| turbulence | touchdowns | mean | σ |\n|---|---|---|---|\n");
    for (name, lo, hi) in TURBULENCE_BINS {
        let e: Vec<f64> = cases
            .iter()
            .filter(|c| (lo..hi).contains(&c.turbulence_pct))
            .filter_map(|c| c.touchdown_height_error_m)
            .collect();
        let n = e.len() as f64;
        let mean = e.iter().sum::<f64>() / n.max(1.0);
        let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
        if e.len() < 2 {
            let _ = writeln!(s, "| {name} | {} | — | — |", e.len());
        } else {
            let _ = writeln!(s, "| {name} | {} | {mean:+.0} m | {sd:.0} m |", e.len());
        }
    }
    s.push('\n');
    s
}

/// How many of `cases` failed each criterion of a verdict (a case may fail
/// several), from its `"; "`-joined reasons.
fn failure_reasons(cases: &[&CaseResult], why: fn(&CaseResult) -> Option<&str>) -> String {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for c in cases {
        for w in why(c).into_iter().flat_map(|w| w.split("; ")) {
            let kind = w.split_whitespace().next().unwrap_or(w).to_string();
            match counts.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, n)) => *n += 1,
                None => counts.push((kind, 1)),
            }
        }
    }
    counts.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    let mut s = String::from("| criterion | cases |\n|---|---|\n");
    for (kind, n) in counts {
        let _ = writeln!(s, "| {kind} | {n} |");
    }
    s.push('\n');
    s
}

/// Wilson score interval for `k` successes in `n`, 95 %.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n, z) = (k as f64, n as f64, 1.96_f64);
    let p = k / n;
    let c = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let h = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt() / (1.0 + z * z / n);
    (c - h, c + h)
}

/// Flies the campaign, writes `summary.md`, `results.json`, `touchdowns.svg`
/// and `prediction.svg` into `out_dir`; returns the results.
///
/// # Errors
/// A case that cannot be set up (bad parameters, no JSBSim), or an
/// unwritable output directory.
pub fn run(args: &CampaignArgs) -> Result<Vec<CaseResult>, String> {
    make_out_dirs(&args.out_dir, args.flight_logs)?;
    let ok = AtomicUsize::new(0);
    let t0 = std::time::Instant::now();
    let mut results = fly_cases(
        args.n,
        &args.only,
        "case",
        |i| fly_case(args, i),
        |r| {
            if r.as_ref().is_ok_and(|c| c.safe) {
                ok.fetch_add(1, Ordering::Relaxed);
            }
            let what = match r {
                Ok(c) if c.precise => "safe, precise".to_string(),
                Ok(c) if c.safe => format!(
                    "safe; not precise: {}",
                    c.why_not_precise.as_deref().unwrap_or_default()
                ),
                Ok(c) => format!(
                    "not safe: {}",
                    c.why_not_safe.as_deref().unwrap_or_default()
                ),
                Err(e) => format!("error: {e}"),
            };
            format!("{what}  ({} safe)", ok.load(Ordering::Relaxed))
        },
    )?;
    results.sort_by_key(|c| c.index);
    let wall_s = t0.elapsed().as_secs_f64();
    std::fs::write(
        args.out_dir.join("results.json"),
        serde_json::to_string_pretty(&results).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    if args.detection_only {
        std::fs::write(
            args.out_dir.join("detection.md"),
            detection_summary(args, &results),
        )
        .map_err(|e| e.to_string())?;
        return Ok(results);
    }
    draw_touchdowns(&args.out_dir.join("touchdowns.svg"), &results)?;
    draw_prediction(&args.out_dir.join("prediction.svg"), &results)?;
    std::fs::write(
        args.out_dir.join("summary.md"),
        summary(args, &results, wall_s),
    )
    .map_err(|e| e.to_string())?;
    Ok(results)
}

/// The detection latencies of a detection-only campaign.
fn detection_summary(args: &CampaignArgs, r: &[CaseResult]) -> String {
    let lat: Vec<f64> = r.iter().filter_map(|c| c.detection_s).collect();
    let missed: Vec<usize> = r
        .iter()
        .filter(|c| c.detection_s.is_none())
        .map(|c| c.index)
        .collect();
    let mut worst: Vec<&CaseResult> = r.iter().filter(|c| c.detection_s.is_some()).collect();
    worst.sort_by(|a, b| {
        let key = |c: &&CaseResult| c.detection_s.unwrap_or(f64::NAN);
        key(b).total_cmp(&key(a))
    });
    let mut s = format!(
        "# Detection latency: {} engine-out cases, seed {}, {} face\n\n\
         Declared in {} of {} ({} not within {DETECTION_ONLY_AFTER_S} s: {missed:?}).\n\
         Latency from the engine stop to `engine_failure`: median {:.2} s, p95 {:.2} s, worst {:.2} s.\n\n\
         | case | latency | turbulence | file |\n|---|---|---|---|\n",
        r.len(),
        args.seed,
        match args.face {
            crate::face::FaceKind::ArduPlane => "ArduPlane (RPM)",
            crate::face::FaceKind::Px4 => "PX4 (no RPM)",
        },
        lat.len(),
        r.len(),
        missed.len(),
        quantile(lat.clone(), 0.5),
        quantile(lat.clone(), 0.95),
        quantile(lat, 1.0),
    );
    for c in worst.iter().take(5) {
        let _ = writeln!(
            s,
            "| {} | {:.2} s | {:.1} % | {} |",
            c.index,
            c.detection_s.unwrap_or(f64::NAN),
            c.turbulence_pct,
            c.scenario_file.display()
        );
    }
    s
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn summary(args: &CampaignArgs, r: &[CaseResult], wall_s: f64) -> String {
    let mut s = String::new();
    let backend = match &args.backend {
        Backend::Builtin => "built-in",
        Backend::Jsbsim {
            turbulence: JsbsimTurbulence::Milspec,
            ..
        } => "JSBSim c172p (Milspec turbulence)",
        Backend::Jsbsim {
            turbulence: JsbsimTurbulence::Masc,
            ..
        } => "JSBSim c172p (the built-in model's turbulence)",
    };
    let _ = writeln!(
        s,
        "# MASC campaign: {} random scenarios on {backend}\n",
        r.len()
    );
    let _ = writeln!(
        s,
        "Seed {}, parameters `{}`, {:.0} s wall. Each case: the daemon's session and the bridge (ArduPilot face) in one process, real MAVLink frames; scenario files in `scenarios/`.\n",
        args.seed,
        args.params.display(),
        wall_s
    );
    let reachable: Vec<&CaseResult> = r.iter().filter(|c| c.any_feasible).collect();
    // The campaign's profile, once: its envelope and wind limits label the tables.
    let profile = DaemonParams::load(&args.params, &face_overrides(args.face))
        .ok()
        .and_then(|p| AircraftProfile::load(&p.aircraft_path()).ok());
    let envelope = profile.as_ref().map_or_else(
        || "the profile's operating envelope".to_string(),
        |p| {
            format!(
                "wind ≤ {} kt, turbulence ≤ {} %",
                p.operating_envelope.wind_max_kts, p.operating_envelope.turbulence_max_pct
            )
        },
    );
    let _ = writeln!(
        s,
        "Each case is judged twice. **Safe**: contact on a runway surface (any, either way), sink ≤ {} m/s and bank ≤ {}° at contact, airspeed never below {} × stall, bank never beyond {}°. **Precise**: the intended runway's first half, within a quarter of its width, heading ≤ {}°, sink ≤ {} m/s, airspeed ≥ {} × stall, bank ≤ {}° all along. The operating envelope is the weather alone: {envelope}.\n",
        judge::SAFE_SINK_MAX_MPS,
        judge::SAFE_CONTACT_BANK_MAX_DEG,
        judge::STALL_MARGIN,
        judge::SAFE_BANK_MAX_DEG,
        judge::PRECISE_HEADING_MAX_DEG,
        judge::SAFE_SINK_MAX_MPS,
        judge::STALL_MARGIN,
        judge::PRECISE_BANK_MAX_DEG,
    );
    let _ = writeln!(
        s,
        "| cases | n | safe (95 % Wilson) | precise (95 % Wilson) |\n|---|---|---|---|"
    );
    let inside: Vec<&CaseResult> = reachable
        .iter()
        .copied()
        .filter(|c| c.inside_envelope)
        .collect();
    let outside: Vec<&CaseResult> = reachable
        .iter()
        .copied()
        .filter(|c| !c.inside_envelope)
        .collect();
    let infeasible: Vec<&CaseResult> = r.iter().filter(|c| !c.any_feasible).collect();
    for (name, cases) in [
        ("feasible at the failure, inside the envelope", &inside),
        ("feasible at the failure, outside the envelope", &outside),
        ("**all feasible at the failure**", &reachable),
        ("no site feasible at the failure", &infeasible),
    ] {
        let with_ci = |f: fn(&CaseResult) -> bool| {
            let k = cases.iter().filter(|c| f(c)).count();
            let (lo, hi) = wilson(k, cases.len());
            format!("{} ({}–{})", share(cases, f), pct(lo), pct(hi))
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            cases.len(),
            with_ci(|c| c.safe),
            with_ci(|c| c.precise)
        );
    }
    s.push('\n');
    let none = r.len() - reachable.len();
    let none_landed = r
        .iter()
        .filter(|c| !c.any_feasible && c.outcome == Outcome::Landed && c.site.is_some())
        .count();
    let _ = writeln!(
        s,
        "No site feasible at the failure: {none} cases (flown to the nearest miss anyway; {none_landed} of them still landed on a runway).\n"
    );
    // Confusion: chosen site predicted feasible × landed on it.
    let count = |f: &dyn Fn(&CaseResult) -> bool| r.iter().filter(|c| f(c)).count();
    let landed_on =
        |c: &CaseResult| c.outcome == Outcome::Landed && c.site.is_some() && c.site == c.intended;
    let _ = writeln!(
        s,
        "| chosen site | landed on it | did not | landed safely (anywhere) |\n|---|---|---|---|"
    );
    for (name, feasible) in [
        ("predicted feasible", true),
        ("predicted infeasible", false),
    ] {
        let of: Vec<&CaseResult> = r.iter().filter(|c| c.chosen_feasible == feasible).collect();
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            count(&|c| c.chosen_feasible == feasible && landed_on(c)),
            count(&|c| c.chosen_feasible == feasible && !landed_on(c)),
            share(&of, |c| c.safe)
        );
    }
    s.push('\n');
    let sinks: Vec<f64> = r
        .iter()
        .filter(|c| c.outcome == Outcome::Landed)
        .filter_map(|c| c.sink_mps)
        .collect();
    let _ = writeln!(
        s,
        "**Touchdown sink** (landed, {} cases): median {:.2} m/s, 95th percentile {:.2} m/s, above 2.5 m/s: {}.\n",
        sinks.len(),
        quantile(sinks.clone(), 0.5),
        quantile(sinks.clone(), 0.95),
        sinks.iter().filter(|&&x| x > 2.5).count()
    );
    let errs: Vec<f64> = r
        .iter()
        .filter_map(|c| Some(100.0 * (c.flown_s? - c.predicted_s?) / c.predicted_s?))
        .filter(|x| x.is_finite())
        .collect();
    let abs: Vec<f64> = errs.iter().map(|x| x.abs()).collect();
    let det: Vec<f64> = r.iter().filter_map(|c| c.detection_s).collect();
    let _ = writeln!(
        s,
        "**Landing-time prediction** (at the failure, against flown; {} cases): median error {:+.1} %, median |error| {:.1} %, 95th percentile |error| {:.1} %, within 5 %: {}.\n",
        errs.len(),
        quantile(errs.clone(), 0.5),
        quantile(abs.clone(), 0.5),
        quantile(abs.clone(), 0.95),
        pct(abs.iter().filter(|x| **x <= 5.0).count() as f64 / abs.len().max(1) as f64)
    );
    let _ = writeln!(
        s,
        "**Detection latency** (engine failure declared after the cut): median {:.2} s, max {:.2} s.\n",
        quantile(det.clone(), 0.5),
        quantile(det, 1.0)
    );
    let _ = writeln!(s, "Plots: `touchdowns.svg` (along/across the runway), `prediction.svg` (error distribution).\n");
    let tail_max = profile.as_ref().map(|p| p.touchdown.tailwind_max_kts);
    if let Some(limit) = tail_max {
        // Landed with the ground tailwind above the limit, where `when` says
        // a site within the limits was feasible.
        let downwind = |when: fn(&CaseResult) -> bool| -> String {
            let cases: Vec<String> = r
                .iter()
                .filter(|c| {
                    c.outcome == Outcome::Landed
                        && when(c)
                        && c.ground_tailwind_kts.is_some_and(|t| t > limit)
                })
                .map(|c| c.index.to_string())
                .collect();
            if cases.is_empty() {
                "0 cases".to_string()
            } else {
                format!("{} cases ({})", cases.len(), cases.join(", "))
            }
        };
        let _ = writeln!(
            s,
            "**Landed with a ground tailwind above the profile's {limit} kt** while a site within the wind limits was feasible: at the failure {}; at the failure or a re-plan before the approach {}.\n",
            downwind(|c| c.feasible_within_wind_limits),
            downwind(|c| c.feasible_within_wind_limits_in_glide)
        );
    }
    let _ = writeln!(s, "## By weather\n\nCases feasible at the failure; the ground wind is the steady wind turned by the shear, at the runway landed on (else the one intended).\n");
    s.push_str(&by_weather(&reachable));
    let _ = writeln!(s, "**Reliability of the verdict** (every case with an estimate: the probability of a safe landing the planner gave the site chosen at the failure, by decile, against the flown safe rate):\n");
    s.push_str(&reliability(r));
    let flights: Vec<(f64, bool)> = r
        .iter()
        .filter_map(|c| Some((c.predicted_sample_share?, c.safe)))
        .collect();
    if !flights.is_empty() {
        let _ = writeln!(s, "**Calibration these flights support** (`planner.calibration_share` / `calibration_probability`: the flown safe rate by the share of the sample flights that landed safely; pool campaigns with `masc-campaign --fit-calibration DIR …`):\n");
        s.push_str(&calibration_text(&fit_calibration(&flights)));
    }
    let switched = reachable.iter().filter(|c| c.switches > 0).count();
    let _ = writeln!(s, "**Site switches** (cases feasible at the failure; {switched} of {} switched at least once, {} switches in all):\n", reachable.len(), reachable.iter().map(|c| c.switches).sum::<usize>());
    s.push_str(&switches_by_turbulence(&reachable));
    let _ = writeln!(s, "**Touchdown height error** (the miss along the intended runway from its aimed point, divided by the glide ratio: the height the aircraft had too much (+) or too little; touchdowns within 150 m of that runway's centreline, on it or short or long of it):\n");
    s.push_str(&height_error_by_turbulence(&reachable));
    let _ = writeln!(s, "**Where the miss was made** (cases feasible at the failure, inside the envelope: the energy above the final's path — the one its S-turns and speed hold — where the final began and where the S-turns stopped, from the `approach_leg` events; median and 10th–90th percentiles; + is high):\n");
    s.push_str(&approach_energy_table(&inside));
    let _ = writeln!(
        s,
        "**Why not safe** (cases feasible at the failure; a case may fail several criteria):\n"
    );
    s.push_str(&failure_reasons(&reachable, |c| c.why_not_safe.as_deref()));
    let _ = writeln!(s, "**Why not precise** (the same cases):\n");
    s.push_str(&failure_reasons(&reachable, |c| {
        c.why_not_precise.as_deref()
    }));
    // Unsafe before merely imprecise, feasible before infeasible.
    let mut worst: Vec<&CaseResult> = r.iter().filter(|c| !c.precise).collect();
    worst.sort_by_key(|c| (c.safe, !c.any_feasible));
    let sim = match &args.backend {
        Backend::Builtin => "builtin",
        Backend::Jsbsim {
            turbulence: JsbsimTurbulence::Milspec,
            ..
        } => "jsbsim",
        Backend::Jsbsim {
            turbulence: JsbsimTurbulence::Masc,
            ..
        } => "jsbsim --jsbsim-turbulence masc",
    };
    let _ = writeln!(s, "## Failed cases\n\nNot precise, the unsafe first. Re-fly one with `masc-campaign --seed {} --sim {sim} --case N` (the same draw; every case's events are in `events/campaign-NNN.jsonl`), or fly its scenario file with `mavlink-bridge` and `masc run`.\n\n| case | seed | feasible at failure | in envelope | outcome | not safe | not precise | file |\n|---|---|---|---|---|---|---|---|", args.seed);
    for c in worst.iter().take(30) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:?} | {} | {} | `{}` |",
            c.index,
            c.seed,
            c.any_feasible,
            c.inside_envelope,
            c.outcome,
            c.why_not_safe.as_deref().unwrap_or(""),
            c.why_not_precise.as_deref().unwrap_or(""),
            c.scenario_file.display()
        );
    }
    s
}

fn draw_touchdowns(path: &Path, r: &[CaseResult]) -> Result<(), String> {
    let root = SVGBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "touchdowns: along and across the runway",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(-200.0..1200.0, -20.0..20.0)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("along from the threshold (m)")
        .y_desc("right of the centreline (m)")
        .draw()
        .map_err(|e| e.to_string())?;
    let pts = |ok: bool| {
        r.iter()
            .filter(move |c| c.precise == ok)
            .filter_map(|c| {
                Some((
                    c.along_m?.clamp(-199.0, 1199.0),
                    c.cross_m?.clamp(-19.5, 19.5),
                ))
            })
            .collect::<Vec<_>>()
    };
    chart
        .draw_series(
            pts(true)
                .into_iter()
                .map(|p| Circle::new(p, 3, GREEN.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("precise")
        .legend(|(x, y)| Circle::new((x, y), 3, GREEN.filled()));
    chart
        .draw_series(
            pts(false)
                .into_iter()
                .map(|p| Circle::new(p, 3, RED.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("not precise")
        .legend(|(x, y)| Circle::new((x, y), 3, RED.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

fn draw_prediction(path: &Path, r: &[CaseResult]) -> Result<(), String> {
    let errs: Vec<f64> = r
        .iter()
        .filter_map(|c| Some(100.0 * (c.flown_s? - c.predicted_s?) / c.predicted_s?))
        .filter(|x| x.is_finite())
        .collect();
    let mut bins = [0u32; 20]; // −10 % … +10 %, 1 % wide (outside clamped)
    for e in &errs {
        let i = ((e + 10.0).floor() as i64).clamp(0, 19) as usize;
        bins[i] += 1;
    }
    let top = f64::from(*bins.iter().max().unwrap_or(&1)).max(1.0);
    let root = SVGBackend::new(path, (900, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "landing time: flown against predicted at the failure",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(40)
        .build_cartesian_2d(-10.0..10.0, 0.0..top * 1.1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("error (%), outside ±10 % in the end bins")
        .y_desc("cases")
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(bins.iter().enumerate().map(|(i, n)| {
            let x0 = i as f64 - 10.0;
            Rectangle::new(
                [(x0 + 0.05, 0.0), (x0 + 0.95, f64::from(*n))],
                BLUE.filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}
