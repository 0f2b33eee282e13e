//! `masc`: the engine-out landing daemon and its tools.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

use masc::daemon::{self, Outputs, Session};
use masc::link::transport::{Backoff, Link};
use masc::params::{AircraftProfile, DaemonParams, ParamError, Scenario, SiteSet};

#[derive(Debug, Parser)]
#[command(
    name = "masc",
    version,
    about = "Engine-out glide landing for fixed-wing aircraft, over MAVLink"
)]
struct Cli {
    /// Log format: human-readable text or one JSON object a line.
    #[arg(long, value_enum, default_value_t = LogFormat::Human, global = true)]
    log_format: LogFormat,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum LogFormat {
    Human,
    Json,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon against an autopilot.
    Run {
        #[arg(long)]
        params: PathBuf,
        /// Overrides link.connect, e.g. udpin:0.0.0.0:14550.
        #[arg(long)]
        connect: Option<String>,
        /// Sites file, or a scenario file whose sites to use.
        #[arg(long)]
        sites: Option<PathBuf>,
        /// Append events (one JSON object a line) to this file.
        #[arg(long)]
        events: Option<PathBuf>,
        /// Rewrite this file every second with the vehicle state and link health (JSON).
        #[arg(long)]
        snapshot: Option<PathBuf>,
        /// Record every frame in and out as .tlog files in this directory.
        #[arg(long)]
        tlog_dir: Option<PathBuf>,
        /// Start a new .tlog file past this size, MB.
        #[arg(long, default_value_t = 64)]
        tlog_max_mb: u64,
        /// Parameter override, `section.key=value`; may be repeated.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Evaluate every site of a scenario from its failure state.
    Plan {
        #[arg(long)]
        params: PathBuf,
        #[arg(long)]
        scenario: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Fly a scenario closed-loop on the built-in model.
    Sim {
        #[arg(long)]
        params: PathBuf,
        #[arg(long)]
        scenario: PathBuf,
        #[arg(long)]
        json: bool,
        #[arg(long)]
        svg: Option<PathBuf>,
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Run the monitoring and planning path over a recorded flight (.tlog) at
    /// the vehicle's clock; sends nothing, writes the same events as `run`.
    Replay {
        #[arg(long)]
        params: PathBuf,
        #[arg(long)]
        tlog: PathBuf,
        #[arg(long)]
        sites: Option<PathBuf>,
        #[arg(long)]
        events: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Fly an engine-out landing end to end: the bridge's built-in aircraft
    /// and this daemon over loopback UDP; progress, the report and a plot.
    Demo {
        #[arg(long, default_value = "params/masc.toml")]
        params: PathBuf,
        #[arg(long, default_value = "params/scenarios/paper-t1-trial1.toml")]
        scenario: PathBuf,
        /// Simulated seconds per wall second.
        #[arg(long, default_value_t = 25.0)]
        speedup: f64,
        /// Where to draw the planned and flown tracks.
        #[arg(long, default_value = "landing.svg")]
        svg: PathBuf,
    },
    /// Write a sites file from OurAirports' runways.csv: one site per runway
    /// end whose landing threshold lies near a point. Skipped rows are listed
    /// on stderr with their line, then a summary.
    Sites {
        /// OurAirports' runways.csv (https://ourairports.com/data/).
        #[arg(long = "ourairports", value_name = "RUNWAYS_CSV")]
        ourairports: PathBuf,
        /// OurAirports' airports.csv: airport names, the elevation of ends
        /// that have none, closed airports.
        #[arg(long, value_name = "AIRPORTS_CSV")]
        airports: Option<PathBuf>,
        /// Centre of the area, degrees, e.g. 40.70,-74.00.
        #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
        near: String,
        /// Keep runway ends whose landing threshold lies within this
        /// great-circle distance of --near, km.
        #[arg(long)]
        radius_km: f64,
        /// Drop runway ends with less length available for landing (after a
        /// displaced threshold), m.
        #[arg(long)]
        min_length_m: Option<f64>,
        /// Accepted surfaces: comma-separated word prefixes, matched
        /// case-insensitively (replaces the default set; * = any but water).
        #[arg(long, value_name = "LIST")]
        surface: Option<String>,
        /// Write the sites file here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a parameter file (and the profile and sites it names).
    Check {
        #[arg(long)]
        params: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
}

#[derive(Debug, thiserror::Error)]
enum CliError {
    #[error(transparent)]
    Params(#[from] ParamError),
    #[error("bad override `{0}`: expected section.key=value")]
    Override(String),
    #[error(transparent)]
    Daemon(#[from] daemon::DaemonError),
    #[error("cannot start the runtime: {0}")]
    Runtime(#[source] std::io::Error),
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot draw the plot: {0}")]
    Plot(String),
    #[error(transparent)]
    Demo(#[from] masc::demo::DemoError),
    #[error(transparent)]
    Signing(#[from] masc::link::signing::SigningError),
    #[error(transparent)]
    Sites(#[from] masc::airports::SitesError),
    #[error("{}: no [[site]] to plan over: its [[rally]] points are the autopilot's, downloaded by the daemon in flight — fly it through the bridge (masc demo --scenario …)", .0.display())]
    OnlyRally(PathBuf),
}

fn parse_overrides(raw: &[String]) -> Result<Vec<(String, String)>, CliError> {
    raw.iter()
        .map(|kv| match kv.split_once('=') {
            Some((k, v)) if !k.trim().is_empty() => {
                Ok((k.trim().to_string(), v.trim().to_string()))
            }
            _ => Err(CliError::Override(kv.clone())),
        })
        .collect()
}

fn init_logging(format: LogFormat, default_level: &str) {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_env("MASC_LOG").unwrap_or_else(|_| EnvFilter::new(default_level));
    // Colours only for a person at a terminal, never into a log file.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Human => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}

/// Loads the parameter file and what it names, reporting every problem.
fn load_all(
    params: &Path,
    overrides: &[(String, String)],
    sites: Option<&Path>,
) -> Result<(DaemonParams, AircraftProfile, Option<SiteSet>), ParamError> {
    let p = DaemonParams::load(params, overrides)?;
    let aircraft = AircraftProfile::load(&p.aircraft_path())?;
    let sites_path = sites.map(Path::to_path_buf).or_else(|| p.sites_path());
    let sites = sites_path.as_deref().map(SiteSet::load).transpose()?;
    Ok((p, aircraft, sites))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The demo tells its story on stdout; the daemon's log would drown it.
    let level = if matches!(cli.command, Command::Demo { .. }) {
        "error"
    } else {
        "info"
    };
    init_logging(cli.log_format, level);
    match real_main(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut msg = format!("error: {e}");
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                msg.push_str(&format!("\n  caused by: {s}"));
                source = s.source();
            }
            eprintln!("{msg}");
            ExitCode::FAILURE
        }
    }
}

fn real_main(command: Command) -> Result<(), CliError> {
    match command {
        Command::Check { params, overrides } => {
            let overrides = parse_overrides(&overrides)?;
            let (p, aircraft, sites) = load_all(&params, &overrides, None)?;
            println!("{}: ok", params.display());
            println!(
                "  link: {} as {}/{}",
                p.link.connect, p.link.system_id, p.link.component_id
            );
            println!(
                "  aircraft: {} ({})",
                aircraft.name,
                p.aircraft_path().display()
            );
            match sites {
                Some(s) => println!("  sites: {} from {}", s.sites.len(), s.source.display()),
                None => println!("  sites: none named (give them to `masc run --sites`)"),
            }
            Ok(())
        }
        Command::Run {
            params,
            connect,
            sites,
            events,
            snapshot,
            tlog_dir,
            tlog_max_mb,
            overrides,
        } => {
            let mut overrides = parse_overrides(&overrides)?;
            if let Some(c) = connect {
                overrides.push(("link.connect".into(), c));
            }
            let (p, aircraft, sites) = load_all(&params, &overrides, sites.as_deref())?;
            tracing::info!(link = %p.link.connect, aircraft = %aircraft.name, sites = sites.as_ref().map_or(0, |s| s.sites.len()), "masc starting");
            let tlog = match &tlog_dir {
                Some(dir) => Some(
                    masc::link::tlog::TlogWriter::create(dir, tlog_max_mb.saturating_mul(1 << 20))
                        .map_err(|source| CliError::Write {
                            path: dir.clone(),
                            source,
                        })?,
                ),
                None => None,
            };
            // Refused at start when the key is missing, open to others or
            // malformed; never logged.
            let signing = match p.signing_key_path() {
                Some(path) => {
                    let s = masc::link::signing::Signing::load(
                        &path,
                        p.link.signing_link_id,
                        p.link.signing_required,
                    )?;
                    tracing::info!(
                        required = p.link.signing_required,
                        "MAVLink 2 signing on: our frames are signed"
                    );
                    Some(std::sync::Arc::new(s))
                }
                None => None,
            };
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .map_err(CliError::Runtime)?;
            runtime.block_on(async move {
                let backoff = Backoff {
                    min: std::time::Duration::from_secs_f64(p.link.reconnect_backoff_min_s),
                    max: std::time::Duration::from_secs_f64(p.link.reconnect_backoff_max_s),
                };
                let link = Link::spawn_signed(p.link.connect.clone(), backoff, signing.clone());
                let outputs = Outputs {
                    events_file: events,
                    snapshot_file: snapshot,
                    events_tx: None,
                    tlog,
                    status_tx: None,
                };
                let mut session = Session::with_aircraft(p, aircraft, sites);
                if let Some(s) = signing {
                    session.sign_with(s);
                }
                daemon::run(session, link, shutdown_signal(), outputs)
                    .await
                    .map(drop)
            })?;
            tracing::info!("masc stopped");
            Ok(())
        }
        Command::Replay {
            params,
            tlog,
            sites,
            events,
            overrides,
        } => {
            let overrides = parse_overrides(&overrides)?;
            let (p, aircraft, sites) = load_all(&params, &overrides, sites.as_deref())?;
            let p = masc::replay::recording_params(p);
            let bytes = std::fs::read(&tlog).map_err(|source| CliError::Read {
                path: tlog.clone(),
                source,
            })?;
            let mut session = Session::with_aircraft(p, aircraft, sites);
            let result = masc::replay::replay(&mut session, &bytes);
            let mut lines = String::new();
            for e in &result.events {
                lines.push_str(&serde_json::to_string(e).unwrap_or_default());
                lines.push('\n');
                let t = e.t_s.map_or("       -".to_string(), |t| format!("{t:8.2}"));
                println!("{t}  {}", e.event);
            }
            if let Some(path) = &events {
                use std::io::Write;
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(path)
                    .and_then(|mut f| f.write_all(lines.as_bytes()))
                    .map_err(|source| CliError::Write {
                        path: path.clone(),
                        source,
                    })?;
            }
            println!(
                "{} records replayed, {} events",
                result.records,
                result.events.len()
            );
            Ok(())
        }
        Command::Plan {
            params,
            scenario,
            json,
        } => {
            let (setup, scenario, _profile) = load_scenario_setup(&params, &scenario)?;
            let (start, plan) = masc::sim::plan_scenario(&setup, &scenario);
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&plan_json(&plan)).unwrap_or_default()
                );
            } else {
                print_plan(&scenario, &start, &plan);
            }
            Ok(())
        }
        Command::Demo {
            params,
            scenario,
            speedup,
            svg,
        } => {
            let report = masc::demo::run(&masc::demo::DemoArgs {
                params,
                scenario,
                speedup,
                svg,
            })?;
            let td = &report["touchdown"];
            println!(
                "\nreport (bridge truth): {} on {} — {:.0} m along, {:+.1} m across, heading error {:+.1}°, sink {:.2} m/s; min airspeed {:.1} m/s, max bank {:.1}°",
                report["outcome"].as_str().unwrap_or("?"),
                report["site"].as_str().unwrap_or("no runway"),
                td["along_m"].as_f64().unwrap_or(f64::NAN),
                td["cross_m"].as_f64().unwrap_or(f64::NAN),
                td["heading_err_deg"].as_f64().unwrap_or(f64::NAN),
                td["sink_mps"].as_f64().unwrap_or(f64::NAN),
                report["min_airspeed_mps"].as_f64().unwrap_or(f64::NAN),
                report["max_bank_deg"].as_f64().unwrap_or(f64::NAN),
            );
            println!(
                "{}",
                serde_json::to_string_pretty(&report).unwrap_or_default()
            );
            Ok(())
        }
        Command::Sites {
            ourairports,
            airports,
            near,
            radius_km,
            min_length_m,
            surface,
            out,
        } => {
            let filter = masc::airports::Filter::from_cli(
                &near,
                radius_km,
                min_length_m,
                surface.as_deref(),
            )?;
            write_sites(&ourairports, airports.as_deref(), &filter, out.as_deref())
        }
        Command::Sim {
            params,
            scenario,
            json,
            svg,
            report,
        } => {
            let (setup, scenario, profile) = load_scenario_setup(&params, &scenario)?;
            let run = masc::sim::simulate(&setup, &scenario, &profile);
            let body = serde_json::to_string_pretty(&run.report).unwrap_or_default();
            if let Some(path) = &report {
                std::fs::write(path, &body).map_err(|source| CliError::Write {
                    path: path.clone(),
                    source,
                })?;
            }
            if let Some(path) = &svg {
                masc::plot::draw(path, &scenario, &setup, &(&run).into())
                    .map_err(CliError::Plot)?;
            }
            if json {
                println!("{body}");
            } else {
                print_plan(&scenario, &run.start, &run.plan);
                print_report(&run.report);
            }
            Ok(())
        }
    }
}

/// `masc sites`: OurAirports' CSV files → a sites file, the skipped rows
/// and a summary on stderr.
fn write_sites(
    runways: &Path,
    airports: Option<&Path>,
    filter: &masc::airports::Filter,
    out: Option<&Path>,
) -> Result<(), CliError> {
    use masc::airports as db;
    let read = |path: &Path| {
        std::fs::read_to_string(path).map_err(|source| CliError::Read {
            path: path.to_path_buf(),
            source,
        })
    };
    let airports_db = match airports {
        Some(path) => {
            let name = path.display().to_string();
            let parsed = db::parse_airports(&read(path)?, &name)?;
            report_skips(&name, &parsed.skips);
            Some(parsed)
        }
        None => None,
    };
    let runways_name = runways.display().to_string();
    let ex = db::extract_sites(&read(runways)?, &runways_name, airports_db.as_ref(), filter)?;
    report_skips(&runways_name, &ex.skips);
    for w in ex.warnings() {
        eprintln!("{runways_name}: {w}; warning");
    }
    ex.require_sites()?;
    // A clock before 1970 only spoils the header's date.
    let unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let text = db::render_toml(
        &ex,
        &db::Provenance {
            runways_file: runways_name.clone(),
            airports_file: airports.map(|p| p.display().to_string()),
            generated_utc: db::format_utc(unix_s),
        },
    );
    let target = match out {
        Some(path) => {
            // Written beside the target (a rename is atomic within one file
            // system) and renamed over it only once `SiteSet::load` takes it:
            // `masc run --sites` never finds a file that fails, and an old
            // target stays untouched until the new one is proven.
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
            let written = std::fs::write(&tmp, &text)
                .map_err(|source| CliError::Write {
                    path: tmp.clone(),
                    source,
                })
                .and_then(|()| Ok(SiteSet::load(&tmp)?))
                .and_then(|_| {
                    std::fs::rename(&tmp, path).map_err(|source| CliError::Write {
                        path: path.to_path_buf(),
                        source,
                    })
                });
            if written.is_err() {
                // Best effort: the error that matters is the one returned.
                let _ = std::fs::remove_file(&tmp);
            }
            written?;
            path.display().to_string()
        }
        None => {
            print!("{text}");
            "stdout".to_string()
        }
    };
    eprintln!(
        "masc sites: {} sites written to {target} from {} rows of {runways_name}; skipped: {}",
        ex.sites.len(),
        ex.rows,
        ex.summary()
    );
    Ok(())
}

/// One stderr line per skipped row or runway end (`file: line N: what: why`),
/// at most [`masc::airports::LISTED_PER_REASON`] per reason; ends outside the
/// radius are only counted in the summary.
fn report_skips(file: &str, skips: &[masc::airports::Skip]) {
    let mut listed: std::collections::BTreeMap<&str, usize> = Default::default();
    for s in skips.iter().filter(|s| s.reason.listed()) {
        let n = listed.entry(s.reason.kind()).or_default();
        *n += 1;
        if *n <= masc::airports::LISTED_PER_REASON {
            eprintln!("{file}: {s}; skipped");
        }
    }
    for (kind, n) in listed {
        if n > masc::airports::LISTED_PER_REASON {
            eprintln!(
                "{file}: … and {} more skipped: {kind}",
                n - masc::airports::LISTED_PER_REASON
            );
        }
    }
}

/// Parameters, the scenario and its aircraft profile, assembled for flying.
fn load_scenario_setup(
    params: &Path,
    scenario: &Path,
) -> Result<(masc::planner::Setup, Scenario, AircraftProfile), CliError> {
    let p = DaemonParams::load(params, &[])?;
    let path = scenario;
    let scenario = Scenario::load(path)?;
    if scenario.sites.is_empty() {
        return Err(CliError::OnlyRally(path.to_path_buf()));
    }
    // The scenario names its aircraft; the profile lives beside the parameters.
    let profile_path = p.profile_path(&scenario.aircraft);
    let profile = AircraftProfile::load(&profile_path)?;
    let setup = masc::planner::Setup::engine_out(&p, &profile, scenario.origin.alt_m);
    Ok((setup, scenario, profile))
}

fn plan_json(plan: &masc::planner::Plan) -> serde_json::Value {
    let sites: Vec<_> = plan
        .evaluations
        .iter()
        .map(|e| {
            serde_json::json!({
                "site": e.site,
                "feasible": e.feasible,
                "landing_time_s": e.landing_time_s,
                "arrival_margin_m": e.arrival_margin_m,
                "reason": e.reason,
                "safe_probability": e.safe_probability,
                "sample_safe_share": e.sample_safe_share,
                "tailwind_kts": e.tailwind_kts,
                "crosswind_kts": e.crosswind_kts,
                "within_wind_limits": e.within_wind_limits,
                "touchdown": e.touchdown,
                "phase_durations_s": phase_durations_json(&e.flight),
                "compute_time_s": e.compute_time_s,
            })
        })
        .collect();
    serde_json::json!({
        "sites": sites,
        "chosen": plan.chosen().map(|e| e.site.clone()),
        "compute_time_s": plan.compute_time_s,
    })
}

fn phase_durations_json(f: &masc::planner::Flight) -> serde_json::Value {
    let [cruise, loiter, approach, flare] = f.phase_durations_s();
    serde_json::json!({
        "cruise": cruise, "loiter": loiter, "approach": approach, "flare": flare,
    })
}

fn print_plan(scenario: &Scenario, start: &masc::model::GliderState, plan: &masc::planner::Plan) {
    println!(
        "{}: engine out at t = {:.1} s, {:.0} m above the origin, heading {:.0}°",
        scenario.name,
        start.t_s,
        start.height_m,
        start.heading_rad.to_degrees().rem_euclid(360.0)
    );
    // The seconds in the cruise, the spiral and the approach with flare say
    // why one site lands sooner than another.
    println!(
        "{:<16} {:>8} {:>10} {:>22} {:>10} {:>9} {:>10} {:>9}  reason",
        "site",
        "feasible",
        "landing_s",
        "cruise/loiter/approach",
        "margin_m",
        "p_safe",
        "tail/x_kt",
        "cpu_ms"
    );
    for e in &plan.evaluations {
        let num = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.0}"));
        let [cruise, loiter, approach, flare] = e.flight.phase_durations_s();
        println!(
            "{:<16} {:>8} {:>10} {:>22} {:>10} {:>9} {:>10} {:>9.2}  {}",
            e.site,
            if e.feasible { "yes" } else { "no" },
            num(e.landing_time_s),
            format!("{cruise:.0}/{loiter:.0}/{:.0}", approach + flare),
            num(e.arrival_margin_m),
            e.safe_probability
                .map_or("-".to_string(), |f| format!("{:.0}%", 100.0 * f)),
            format!(
                "{:+.0}/{:.0}{}",
                e.tailwind_kts,
                e.crosswind_kts,
                if e.within_wind_limits { "" } else { "!" }
            ),
            e.compute_time_s * 1e3,
            e.reason.as_deref().unwrap_or(""),
        );
    }
    match plan.chosen() {
        Some(c) => println!(
            "chosen: {} (landing in {:.0} s)",
            c.site,
            c.landing_time_s.unwrap_or(f64::NAN)
        ),
        None => println!("chosen: none feasible"),
    }
}

fn print_report(r: &masc::report::RunReport) {
    match &r.touchdown {
        Some(t) => println!(
            "outcome: {:?} on {} at t = {:.1} s: {:.0} m along, {:+.1} m across, heading error {:+.1}°, sink {:.2} m/s, airspeed {:.1} m/s; min airspeed {:.1} m/s, max bank {:.1}°",
            r.outcome,
            r.site.as_deref().unwrap_or("no runway"),
            t.t_s,
            t.along_m,
            t.cross_m,
            t.heading_err_deg,
            t.sink_mps,
            t.airspeed_mps,
            r.min_airspeed_mps,
            r.max_bank_deg
        ),
        None => println!("outcome: {:?}", r.outcome),
    }
}

/// Completes on SIGINT or SIGTERM.
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {},
                    _ = term.recv() => {},
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    tracing::info!("shutdown requested");
}
