//! `masc-campaign`: N random engine-out scenarios flown closed loop in
//! parallel, summarised as Markdown and SVG (see `mavlink_bridge::campaign`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use mavlink_bridge::campaign::{self, Backend, CampaignArgs};
use mavlink_bridge::false_alarms::{self, NoFailureArgs};
use mavlink_bridge::FaceKind;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Sim {
    Builtin,
    Jsbsim,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Face {
    Arduplane,
    Px4,
}

#[derive(Debug, Parser)]
#[command(
    name = "masc-campaign",
    version,
    about = "Random engine-out scenarios, flown and summarised"
)]
struct Args {
    /// Number of scenarios.
    #[arg(long, default_value_t = 50)]
    n: usize,
    /// Campaign seed: the same seed draws the same scenarios.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_enum, default_value = "jsbsim")]
    sim: Sim,
    /// JSBSim's turbulence: its own Milspec model, or the built-in model's
    /// (fed in as wind), as `mavlink-bridge --jsbsim-turbulence`.
    #[arg(long, value_enum, default_value = "milspec")]
    jsbsim_turbulence: mavlink_bridge::JsbsimTurbulence,
    #[arg(long, default_value = "params/masc.toml")]
    params: PathBuf,
    /// Where summary.md, results.json, the SVGs and the scenario files go.
    #[arg(long, default_value = "campaign")]
    out: PathBuf,
    /// Python with jsbsim (default: $MASC_PYTHON, the repository's .venv, python3).
    #[arg(long)]
    python: Option<String>,
    /// Fly only this case (repeatable): the same draw as in the full
    /// campaign of this seed, its events in `<out>/events/`.
    #[arg(long = "case")]
    cases: Vec<usize>,
    /// Also write each case's flight log (truth and autopilot demand,
    /// 10 Hz) to `<out>/logs/campaign-NNN.csv`.
    #[arg(long)]
    flight_logs: bool,
    /// Fly the engine running all flight instead (cruise, turns, climbs,
    /// descents, throttle chops, partial power) and count every alarm:
    /// the false-alarm campaign.
    #[arg(long)]
    no_failure: bool,
    /// The autopilot face: ArduPlane publishes RPM, PX4 does not.
    #[arg(long, value_enum, default_value = "arduplane")]
    face: Face,
    /// --no-failure: each flight's simulated length, s.
    #[arg(long, default_value_t = 600.0)]
    duration_s: f64,
    /// Engine-out campaign: stop each case 20 s after the failure and
    /// report the detection latency only.
    #[arg(long)]
    detection_only: bool,
    /// Fly nothing: fit the calibration of the safe-landing estimate
    /// (`planner.calibration_share` / `calibration_probability`) to these
    /// campaigns' results.json (repeatable: campaign directories).
    #[arg(long = "fit-calibration", value_name = "DIR")]
    fit_calibration: Vec<PathBuf>,
}

fn main() -> ExitCode {
    let a = Args::parse();
    if !a.fit_calibration.is_empty() {
        let mut flights = Vec::new();
        for dir in &a.fit_calibration {
            let path = dir.join("results.json");
            let read = std::fs::read_to_string(&path)
                .map_err(|e| e.to_string())
                .and_then(|t| campaign::calibration_flights(&t));
            match read {
                Ok(f) => flights.extend(f),
                Err(e) => {
                    eprintln!("error: {}: {e}", path.display());
                    return ExitCode::FAILURE;
                }
            }
        }
        // A map fitted to nothing would make every site infeasible.
        if flights.is_empty() {
            eprintln!(
                "error: no flight in those campaigns has a predicted probability (flown with planner.wind_samples 1?)"
            );
            return ExitCode::FAILURE;
        }
        println!(
            "{} flights from {} campaigns\n",
            flights.len(),
            a.fit_calibration.len()
        );
        print!(
            "{}",
            campaign::calibration_text(&campaign::fit_calibration(&flights))
        );
        return ExitCode::SUCCESS;
    }
    let backend = match a.sim {
        Sim::Builtin => Backend::Builtin,
        Sim::Jsbsim => Backend::Jsbsim {
            python: mavlink_bridge::python(a.python.as_deref()),
            turbulence: a.jsbsim_turbulence,
        },
    };
    let face = match a.face {
        Face::Arduplane => FaceKind::ArduPlane,
        Face::Px4 => FaceKind::Px4,
    };
    if a.no_failure {
        let args = NoFailureArgs {
            n: a.n,
            seed: a.seed,
            backend,
            face,
            params: a.params,
            out_dir: a.out.clone(),
            duration_s: a.duration_s,
            only: a.cases,
            flight_logs: a.flight_logs,
        };
        return match false_alarms::run(&args) {
            Ok(r) => {
                let failures: usize = r.iter().map(|f| f.failures.len()).sum();
                let suspects: usize = r.iter().map(|f| f.suspects.len()).sum();
                let minutes: f64 = r.iter().map(|f| f.flown_s).sum::<f64>() / 60.0;
                println!(
                    "{minutes:.0} flight-minutes: {failures} engine_failure, {suspects} engine_suspect; summary: {}",
                    a.out.join("summary.md").display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let args = CampaignArgs {
        n: a.n,
        seed: a.seed,
        backend,
        face,
        detection_only: a.detection_only,
        params: a.params,
        out_dir: a.out.clone(),
        only: a.cases,
        flight_logs: a.flight_logs,
    };
    match campaign::run(&args) {
        Ok(results) => {
            let safe = results.iter().filter(|c| c.safe).count();
            let precise = results.iter().filter(|c| c.precise).count();
            println!(
                "{safe}/{n} safe, {precise}/{n} precise; summary: {}",
                a.out.join("summary.md").display(),
                n = results.len(),
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
