//! `mavlink-bridge`: plays an ArduPilot- or PX4-flavoured autopilot in front
//! of a flight simulator (../shared/INTERFACES.md): MASC's own point-mass
//! glider (`builtin`), JSBSim's c172p (`jsbsim`), or X-Plane over UDP
//! (`xplane`, real time, never tried against a real X-Plane).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use masc::link::transport::{Backoff, Link};
use masc::link::{ConnectionString, FrameEncoder};
use masc::params::{AircraftProfile, Scenario};
use mavlink_bridge::{profile_path, Bridge, BridgeOptions, FaceKind};
use tokio::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Sim {
    Jsbsim,
    Xplane,
    Builtin,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FaceArg {
    Ardupilot,
    Px4,
}

#[derive(Debug, Parser)]
#[command(
    name = "mavlink-bridge",
    version,
    about = "A simulated aircraft behind an ArduPilot- or PX4-flavoured MAVLink face"
)]
struct Args {
    #[arg(long, value_enum)]
    sim: Sim,
    #[arg(long)]
    scenario: PathBuf,
    /// Where the daemon is, e.g. udpout:127.0.0.1:14550.
    #[arg(long)]
    mavlink: ConnectionString,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Write the run's truth as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write the flown track (truth, 1 Hz) as CSV here: t_s,north_m,east_m,height_m
    /// in the scenario's local frame.
    #[arg(long)]
    track: Option<PathBuf>,
    /// Write the flight log (truth and the autopilot's demand, 10 Hz) as
    /// CSV here; the columns are in `mavlink_bridge::flightlog::CSV_HEADER`.
    #[arg(long)]
    flight_log: Option<PathBuf>,
    /// X-Plane's UDP address (default 127.0.0.1:49000).
    #[arg(long)]
    xplane: Option<String>,
    /// How long to wait for X-Plane to answer at the start, s (it may be
    /// started after the bridge; the subscriptions are re-sent every second).
    #[arg(long, default_value_t = 300.0)]
    xplane_wait_s: f64,
    /// Which autopilot to play.
    #[arg(long, value_enum, default_value = "ardupilot")]
    face: FaceArg,
    /// Directory of aircraft profiles (default: aircraft/ beside the
    /// scenario's directory, else the repository's params/aircraft).
    #[arg(long)]
    aircraft_dir: Option<PathBuf>,
    /// Gaussian noise on the published attitude, position, airspeed, IMU.
    #[arg(long)]
    noise: bool,
    /// JSBSim's turbulence: its own Milspec model, or the built-in model's
    /// (fed in as wind).
    #[arg(long, value_enum, default_value = "milspec")]
    jsbsim_turbulence: mavlink_bridge::JsbsimTurbulence,
    /// ArduPlane AIRSPEED_MIN, m/s (the bank clamp below it).
    #[arg(long, default_value_t = 10.0)]
    airspeed_min: f64,
    /// ArduPlane STALL_PREVENTION 0: no ±25° clamp below AIRSPEED_MIN.
    #[arg(long)]
    no_stall_prevention: bool,
    /// Start the scenario clock at once instead of waiting for the daemon.
    #[arg(long)]
    no_wait: bool,
    /// Give up waiting for the daemon after this long, s.
    #[arg(long, default_value_t = 30.0)]
    wait_timeout: f64,
    /// Python with the `jsbsim` package (default: $MASC_PYTHON, else the
    /// repository's .venv, else python3).
    #[arg(long)]
    python: Option<String>,
    /// Log format: text or json.
    #[arg(long, default_value = "text")]
    log_format: String,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let sub = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    if args.log_format == "json" {
        sub.json().init();
    } else {
        sub.init();
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let scenario = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    if !(0.0..=86_400.0).contains(&args.xplane_wait_s) {
        return Err(format!(
            "--xplane-wait-s {}: must be 0–86400 s",
            args.xplane_wait_s
        ));
    }
    if args.sim == Sim::Xplane && args.speedup != 1.0 {
        return Err("--sim xplane runs in real time: --speedup must be 1".into());
    }
    if !(args.speedup.is_finite() && args.speedup > 0.0 && args.speedup <= 1000.0) {
        return Err(format!(
            "--speedup {}: must be in (0, 1000]; 0 (as fast as possible) needs a lock-stepped peer and the daemon is not one",
            args.speedup
        ));
    }
    let path = profile_path(
        &args.scenario,
        &scenario.aircraft,
        args.aircraft_dir.as_deref(),
    );
    let profile = AircraftProfile::load(&path).map_err(|e| e.to_string())?;
    let opts = BridgeOptions {
        face: match args.face {
            FaceArg::Ardupilot => FaceKind::ArduPlane,
            FaceArg::Px4 => FaceKind::Px4,
        },
        noise: args.noise,
        airspeed_min_mps: args.airspeed_min,
        stall_prevention: !args.no_stall_prevention,
        jsbsim_turbulence: args.jsbsim_turbulence,
        log_period_s: args.flight_log.as_ref().map(|_| 0.1),
        ..BridgeOptions::default()
    };
    let bridge = match args.sim {
        Sim::Jsbsim => {
            let python = mavlink_bridge::python(args.python.as_deref());
            Bridge::jsbsim(scenario, profile, &opts, &python).map_err(|e| e.to_string())?
        }
        Sim::Xplane => {
            let host = args.xplane.as_deref().unwrap_or("127.0.0.1:49000");
            let addr: std::net::SocketAddr = host
                .parse()
                .map_err(|e| format!("--xplane {host}: not HOST:PORT ({e})"))?;
            Bridge::xplane(scenario, profile, &opts, addr, args.xplane_wait_s)
                .map_err(|e| e.to_string())?
        }
        Sim::Builtin => Bridge::new(scenario, profile, &opts),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the runtime: {e}"))?;
    let (report, track, log) = rt.block_on(fly(bridge, &args))?;
    if let Some(p) = &args.flight_log {
        std::fs::write(p, mavlink_bridge::flightlog::to_csv(&log))
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    if let Some(p) = &args.track {
        let mut csv = String::from("t_s,north_m,east_m,height_m\n");
        for [t, n, e, h] in track {
            csv.push_str(&format!("{t:.2},{n:.2},{e:.2},{h:.2}\n"));
        }
        std::fs::write(p, csv).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    if let Some(p) = &args.report {
        std::fs::write(p, &json).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    println!("{json}");
    Ok(())
}

async fn fly(
    mut bridge: Bridge,
    args: &Args,
) -> Result<
    (
        masc::report::RunReport,
        Vec<[f64; 4]>,
        Vec<mavlink_bridge::flightlog::LogRow>,
    ),
    String,
> {
    let backoff = Backoff {
        min: Duration::from_millis(100),
        max: Duration::from_secs(2),
    };
    let mut link = Link::spawn(args.mavlink.clone(), backoff);
    let mut enc = FrameEncoder::new(bridge.face.addr());
    if !args.no_wait {
        // Heartbeats until the daemon answers: its clock should see the
        // whole scenario, engine running, before the failure.
        tracing::info!(mavlink = %args.mavlink, "waiting for the daemon");
        let deadline = Instant::now() + Duration::from_secs_f64(args.wait_timeout);
        let mut hb = tokio::time::interval(Duration::from_millis(500));
        loop {
            tokio::select! {
                f = link.frames.recv() => match f {
                    Some(f) => {
                        bridge.on_message(&f.message, f.source);
                        break;
                    }
                    None => return Err("the link closed".into()),
                },
                _ = hb.tick() => {
                    for m in bridge.step_heartbeat_only() {
                        link.send(enc.encode(&m));
                    }
                }
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "no MAVLink peer within {} s on {}",
                    args.wait_timeout, args.mavlink
                ));
            }
        }
    }
    tracing::info!(speedup = args.speedup, "scenario starts");
    let start = Instant::now();
    let step = Duration::from_secs_f64(mavlink_bridge::plant::STEP_S / args.speedup);
    let mut next = start;
    let mut last_log_s = -10.0;
    while !bridge.finished() {
        while let Ok(f) = link.frames.try_recv() {
            bridge.on_message(&f.message, f.source);
        }
        for m in bridge.step() {
            link.send(enc.encode(&m));
        }
        if bridge.t_s() - last_log_s >= 10.0 {
            last_log_s = bridge.t_s();
            let t = bridge.truth();
            tracing::info!(t_s = bridge.t_s(), mode = %bridge.face.mode_name(), height_m = t.height_m, airspeed_mps = t.airspeed_mps, "bridge");
        }
        next += step;
        let now = Instant::now();
        if next > now {
            tokio::time::sleep_until(next).await;
        } else if now - next > Duration::from_millis(500) {
            // Far behind (a slow machine): do not try to catch up in a burst.
            next = now;
        }
    }
    if let Some(why) = bridge.broken() {
        return Err(format!("the simulator failed: {why}"));
    }
    // A moment for the last frames to leave.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let r = bridge.report();
    tracing::info!(outcome = ?r.outcome, site = ?r.site, "run complete");
    Ok((
        r,
        std::mem::take(&mut bridge.track),
        std::mem::take(&mut bridge.log),
    ))
}
