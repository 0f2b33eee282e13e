//! The no-failure campaign: random flights with the engine running all the
//! way — cruise, turns up to the autopilot's bank limit, full-throttle
//! climbs, idle descents, throttle chops, partial power — in turbulence and
//! gusts, each flown closed loop with the daemon beside it exactly as in
//! the engine-out campaign. Nothing may be declared: every
//! `engine_suspect`, `engine_failure` and takeover is counted, attributed
//! to the manoeuvre being flown when it came, and its case's scenario file
//! and events kept to re-fly.

use std::fmt::Write as _;
use std::path::PathBuf;

use masc::daemon::Session;
use masc::model::weather::Rng;
use masc::params::scenario::ManoeuvreKind;
use masc::params::{AircraftProfile, DaemonParams, Scenario, SiteSet};

use crate::campaign::{
    fly_cases, make_out_dirs, write_run_files, Backend, LOG_PERIOD_S, SCENARIOS_DIR,
};
use crate::face::FaceKind;
use crate::inprocess;
use crate::world::{BridgeOptions, BOOT_OFFSET_S};

#[derive(Debug, Clone)]
pub struct NoFailureArgs {
    pub n: usize,
    pub seed: u64,
    pub backend: Backend,
    /// ArduPlane (RPM published) or PX4 (no RPM: acceleration only).
    pub face: FaceKind,
    pub params: PathBuf,
    pub out_dir: PathBuf,
    /// Simulated length of each flight, s.
    pub duration_s: f64,
    pub only: Vec<usize>,
    /// Also write each flight's log (10 Hz) to `<out>/logs/no-failure-NNN.csv`.
    pub flight_logs: bool,
}

/// What one flight raised.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FlightResult {
    pub index: usize,
    pub seed: u64,
    pub scenario_file: PathBuf,
    pub turbulence_pct: f64,
    pub wind_kts: f64,
    pub gust_kts: f64,
    /// Simulated seconds flown.
    pub flown_s: f64,
    /// Seconds flown in each manoeuvre kind ("cruise" between them).
    pub seconds_by_manoeuvre: Vec<(String, f64)>,
    pub suspects: Vec<Alarm>,
    pub failures: Vec<Alarm>,
    /// Takeover requests (GUIDED/OFFBOARD asked for).
    pub takeovers: usize,
    /// Attitude targets the face received.
    pub attitude_targets: u64,
}

/// An alarm and what was being flown when it came.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Alarm {
    /// Scenario time, s.
    pub t_s: f64,
    pub manoeuvre: String,
    pub evidence: serde_json::Value,
}

/// The manoeuvre names the summary uses.
fn kind_name(k: Option<ManoeuvreKind>) -> &'static str {
    match k {
        None => "cruise",
        Some(ManoeuvreKind::Turn) => "turn",
        Some(ManoeuvreKind::Climb) => "climb",
        Some(ManoeuvreKind::Descent) => "descent",
        Some(ManoeuvreKind::Throttle) => "throttle",
    }
}

/// A random engine-running flight, as a scenario file's text
/// (deterministic in `seed`): cruise at 800–3500 m above the ground, wind
/// up to 25 kt, turbulence up to 30 %, gusts up to 10 kt, and after 20 s
/// a manoeuvre every 20–60 s of cruise: a turn at 15–45° either way, a
/// full-throttle climb, an idle (0–15 %) descent, a chop to idle in level
/// flight, or partial power (35–70 %) in level flight.
pub fn random_flight(index: usize, seed: u64, aircraft: &str, duration_s: f64) -> String {
    let mut r = Rng::new(seed);
    let mut u = |a: f64, b: f64| a + (b - a) * r.uniform();
    let terrain = u(0.0, 400.0);
    let height = terrain + u(800.0, 3500.0);
    let heading = u(0.0, 360.0);
    let wind_from = u(0.0, 360.0);
    let wind_kts = u(0.0, 25.0);
    let turbulence = u(0.0, 30.0);
    let gust = u(0.0, 10.0);
    let shear = u(-45.0, 45.0);
    let airspeed = u(40.0, 55.0);
    let mut text = format!(
        "# No-failure case {index}, seed {seed}: drawn at random by mavlink-bridge's\n\
         # no-failure campaign. The engine runs all flight: nothing may be declared.\n\
         name = \"no-failure-{index:03}\"\naircraft = \"{aircraft}\"\nduration_s = {duration_s:.1}\n\n\
         [origin]\nlat_deg = 40.7\nlon_deg = -74.0\nalt_m = 0.0\n\n[terrain]\nheight_m = {terrain:.1}\n\n\
         [initial]\nnorth_m = 0.0\neast_m = 0.0\nheight_m = {height:.1}\nheading_deg = {heading:.1}\nairspeed_mps = {airspeed:.1}\n\n\
         [weather]\nwind_from_deg = {wind_from:.1}\nwind_speed_kts = {wind_kts:.1}\nturbulence_pct = {turbulence:.1}\n\
         gust_increase_kts = {gust:.1}\nwind_shear_deg = {shear:.1}\nseed = {seed}\n\n\
         # A site, so that a false declaration would plan, take over and fly.\n\
         [[site]]\nname = \"strip\"\nnorth_m = 3000.0\neast_m = 0.0\nrunway_heading_deg = 0.0\nlength_m = 1200.0\nwidth_m = 30.0\nreciprocal = true\n"
    );
    // The height the descents may use: keep 400 m above the ground.
    let mut height_left = height - terrain - 400.0;
    let mut t = 20.0;
    loop {
        let kind = (u(0.0, 4.999)) as usize;
        let dur = match kind {
            0 => u(20.0, 60.0),
            1 | 2 => u(30.0, 60.0),
            _ => u(10.0, 40.0),
        };
        if t + dur > duration_s - 5.0 {
            break;
        }
        let body = match kind {
            0 => {
                let side = if u(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
                format!("kind = \"turn\"\nbank_deg = {:.1}\n", side * u(15.0, 45.0))
            }
            1 => "kind = \"climb\"\nthrottle_frac = 1.0\n".to_string(),
            2 if height_left > 300.0 => {
                height_left -= 300.0;
                format!("kind = \"descent\"\nthrottle_frac = {:.2}\n", u(0.0, 0.15))
            }
            2 | 3 => "kind = \"throttle\"\nthrottle_frac = 0.0\n".to_string(),
            _ => format!("kind = \"throttle\"\nthrottle_frac = {:.2}\n", u(0.35, 0.7)),
        };
        let _ = write!(
            text,
            "\n[[manoeuvre]]\nat_s = {t:.1}\nduration_s = {dur:.1}\n{body}"
        );
        t += dur + u(20.0, 60.0);
    }
    text
}

fn fly_one(args: &NoFailureArgs, index: usize) -> Result<FlightResult, String> {
    let seed = args
        .seed
        .wrapping_mul(1_000_003)
        .wrapping_add(index as u64)
        .wrapping_add(0x5eed_0000);
    let p = DaemonParams::load(&args.params, &crate::campaign::face_overrides(args.face))
        .map_err(|e| e.to_string())?;
    let file = args
        .out_dir
        .join(SCENARIOS_DIR)
        .join(format!("no-failure-{index:03}.toml"));
    let text = random_flight(index, seed, &p.planner.aircraft, args.duration_s);
    std::fs::write(&file, text).map_err(|e| e.to_string())?;
    let (r, run) = fly_file(p, &file, &args.backend, args.face, args.flight_logs)?;
    // (Its seed is the scenario's weather seed, which `random_flight` made `seed`.)
    let r = FlightResult { index, ..r };
    write_run_files(
        &args.out_dir,
        &format!("no-failure-{index:03}"),
        &run,
        args.flight_logs,
    )?;
    Ok(r)
}

/// Flies one engine-running scenario file closed loop with the daemon
/// (parameters `p`) beside it; what it raised, and the run itself.
///
/// # Errors
/// The scenario or its sites cannot be read, or JSBSim cannot start.
pub fn fly_file(
    p: DaemonParams,
    file: &std::path::Path,
    backend: &Backend,
    face: FaceKind,
    flight_log: bool,
) -> Result<(FlightResult, inprocess::LoopRun), String> {
    let profile = AircraftProfile::load(&p.aircraft_path()).map_err(|e| e.to_string())?;
    let scenario = Scenario::load(file).map_err(|e| e.to_string())?;
    let sites = SiteSet::load(file).map_err(|e| e.to_string())?;
    let session = Session::with_aircraft(p, profile.clone(), Some(sites));
    let opts = BridgeOptions {
        face,
        log_period_s: flight_log.then_some(LOG_PERIOD_S),
        ..BridgeOptions::default()
    };
    let bridge = backend.bridge(scenario.clone(), profile, opts)?;
    let run = inprocess::fly(bridge, session);

    let manoeuvre_at = |t_s: f64| {
        kind_name(
            scenario
                .manoeuvres
                .iter()
                .find(|m| m.active_at(t_s))
                .map(|m| m.kind),
        )
    };
    let alarms = |name: &str| -> Vec<Alarm> {
        run.events
            .iter()
            .filter(|e| e.event == name)
            .map(|e| {
                let t_s = e.t_s.map_or(f64::NAN, |t| t - BOOT_OFFSET_S);
                Alarm {
                    t_s,
                    manoeuvre: manoeuvre_at(t_s).to_string(),
                    evidence: serde_json::Value::Object(e.detail.clone()),
                }
            })
            .collect()
    };
    // The whole flight, unless it ended on the ground.
    let flown_s = run
        .report
        .touchdown
        .as_ref()
        .map_or(scenario.duration_s, |t| t.t_s);
    let mut seconds: Vec<(String, f64)> = Vec::new();
    let mut add = |k: &str, s: f64| match seconds.iter_mut().find(|(n, _)| n == k) {
        Some((_, v)) => *v += s,
        None => seconds.push((k.to_string(), s)),
    };
    let mut in_manoeuvres = 0.0;
    for m in &scenario.manoeuvres {
        let s = (m.at_s + m.duration_s).min(flown_s) - m.at_s.min(flown_s);
        add(kind_name(Some(m.kind)), s);
        in_manoeuvres += s;
    }
    add("cruise", flown_s - in_manoeuvres);
    let r = FlightResult {
        index: 0,
        seed: scenario.weather.seed,
        scenario_file: file.to_path_buf(),
        turbulence_pct: scenario.weather.turbulence_pct,
        wind_kts: scenario.weather.wind_speed_kts,
        gust_kts: scenario.weather.gust_increase_kts,
        flown_s,
        seconds_by_manoeuvre: seconds,
        suspects: alarms("engine_suspect"),
        failures: alarms("engine_failure"),
        takeovers: run
            .events
            .iter()
            .filter(|e| e.event == "takeover_requested")
            .count(),
        attitude_targets: run.face.attitude_targets,
    };
    Ok((r, run))
}

/// Flies the no-failure campaign; writes `summary.md` and `results.json`
/// into `out_dir`.
///
/// # Errors
/// A case that cannot be set up, or an unwritable output directory.
pub fn run(args: &NoFailureArgs) -> Result<Vec<FlightResult>, String> {
    make_out_dirs(&args.out_dir, args.flight_logs)?;
    let t0 = std::time::Instant::now();
    let mut results = fly_cases(
        args.n,
        &args.only,
        "flight",
        |i| fly_one(args, i),
        |r| match r {
            Ok(f) => format!(
                "{} suspect, {} failure, {} takeover",
                f.suspects.len(),
                f.failures.len(),
                f.takeovers
            ),
            Err(e) => format!("error: {e}"),
        },
    )?;
    results.sort_by_key(|f| f.index);
    std::fs::write(
        args.out_dir.join("results.json"),
        serde_json::to_string_pretty(&results).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    std::fs::write(
        args.out_dir.join("summary.md"),
        summary(args, &results, t0.elapsed().as_secs_f64()),
    )
    .map_err(|e| e.to_string())?;
    Ok(results)
}

fn summary(args: &NoFailureArgs, r: &[FlightResult], wall_s: f64) -> String {
    let mut s = String::new();
    let minutes: f64 = r.iter().map(|f| f.flown_s).sum::<f64>() / 60.0;
    let count = |f: &dyn Fn(&FlightResult) -> usize| r.iter().map(f).sum::<usize>();
    let face = match args.face {
        FaceKind::ArduPlane => "ArduPlane face (RPM published)",
        FaceKind::Px4 => "PX4 face (no RPM: acceleration only)",
    };
    let _ = writeln!(
        s,
        "# No-failure campaign: {} flights, engine running all flight\n\n\
         Seed {}, {face}, {:.1} flight-minutes, {:.0} s wall.\n\n\
         **engine_failure: {}; takeovers: {}; attitude targets sent: {}; engine_suspect: {}.**\n",
        r.len(),
        args.seed,
        minutes,
        wall_s,
        count(&|f| f.failures.len()),
        count(&|f| f.takeovers),
        r.iter().map(|f| f.attitude_targets).sum::<u64>(),
        count(&|f| f.suspects.len()),
    );
    let _ = writeln!(
        s,
        "| turbulence | flights | flight-minutes | engine_suspect | engine_failure | takeovers |\n|---|---|---|---|---|---|"
    );
    for (lo, hi) in [(0.0, 10.0), (10.0, 20.0), (20.0, f64::INFINITY)] {
        let bin: Vec<&FlightResult> = r
            .iter()
            .filter(|f| (lo..hi).contains(&f.turbulence_pct))
            .collect();
        let _ = writeln!(
            s,
            "| {lo:.0}–{} % | {} | {:.1} | {} | {} | {} |",
            if hi.is_finite() {
                format!("{hi:.0}")
            } else {
                "30".into()
            },
            bin.len(),
            bin.iter().map(|f| f.flown_s).sum::<f64>() / 60.0,
            bin.iter().map(|f| f.suspects.len()).sum::<usize>(),
            bin.iter().map(|f| f.failures.len()).sum::<usize>(),
            bin.iter().map(|f| f.takeovers).sum::<usize>(),
        );
    }
    let _ = writeln!(
        s,
        "\n| manoeuvre | flight-minutes | engine_suspect | engine_failure |\n|---|---|---|---|"
    );
    for k in ["cruise", "turn", "climb", "descent", "throttle"] {
        let mins: f64 = r
            .iter()
            .flat_map(|f| f.seconds_by_manoeuvre.iter())
            .filter(|(n, _)| n == k)
            .map(|(_, v)| v)
            .sum::<f64>()
            / 60.0;
        let n = |alarms: fn(&FlightResult) -> &Vec<Alarm>| {
            r.iter()
                .flat_map(|f| alarms(f).iter())
                .filter(|a| a.manoeuvre == k)
                .count()
        };
        let _ = writeln!(
            s,
            "| {k} | {mins:.1} | {} | {} |",
            n(|f| &f.suspects),
            n(|f| &f.failures)
        );
    }
    let alarmed: Vec<&FlightResult> = r
        .iter()
        .filter(|f| !f.suspects.is_empty() || !f.failures.is_empty() || f.takeovers > 0)
        .collect();
    if !alarmed.is_empty() {
        let _ = writeln!(
            s,
            "\n## Flights that raised anything\n\nRe-fly one with `masc-campaign --no-failure --seed {} --case N`; its events are in `events/no-failure-NNN.jsonl`.\n\n| flight | turbulence | first alarm | manoeuvre | file |\n|---|---|---|---|---|",
            args.seed
        );
        for f in alarmed {
            let first = f.failures.first().or(f.suspects.first());
            let _ = writeln!(
                s,
                "| {} | {:.1} % | {} | {} | {} |",
                f.index,
                f.turbulence_pct,
                first.map_or("-".into(), |a| format!("{:.1} s", a.t_s)),
                first.map_or("-", |a| a.manoeuvre.as_str()),
                f.scenario_file.display()
            );
        }
    }
    s
}
