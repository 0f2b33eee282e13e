//! `mavlink-bridge`: plays an ArduPilot-flavoured autopilot in front of a
//! flight simulator (../shared/INTERFACES.md). This release validates its
//! command line and the scenario; the simulator backends arrive with the
//! bridge issue.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use masc::link::ConnectionString;
use masc::params::Scenario;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Sim {
    Jsbsim,
    Xplane,
    Builtin,
}

#[derive(Debug, Parser)]
#[command(
    name = "mavlink-bridge",
    version,
    about = "A simulated aircraft behind an ArduPilot-flavoured MAVLink face"
)]
struct Args {
    #[arg(long, value_enum)]
    sim: Sim,
    #[arg(long)]
    scenario: PathBuf,
    /// Where the daemon is, e.g. udpout:127.0.0.1:14550.
    #[arg(long)]
    mavlink: ConnectionString,
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    #[arg(long)]
    report: Option<PathBuf>,
    #[arg(long)]
    xplane: Option<String>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let scenario = match Scenario::load(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    eprintln!(
        "error: the {:?} backend is not built yet (bridge issue); scenario `{}` is valid, nothing was flown",
        args.sim, scenario.name
    );
    ExitCode::FAILURE
}
