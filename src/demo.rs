//! `masc demo`: the whole system on one machine, as it runs for real — the
//! bridge's built-in aircraft behind an ArduPilot face in one process, the
//! daemon in this one, MAVLink over loopback UDP between them. Prints the
//! story as it happens and ends with the bridge's report and a plot of the
//! planned and flown tracks.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use tokio::sync::{mpsc, watch};

use crate::daemon::{self, Event, Outputs, Session};
use crate::guidance::Phase;
use crate::link::transport::{Backoff, Link};
use crate::params::{AircraftProfile, DaemonParams, ParamError, Scenario, SiteSet};
use crate::planner::TrackPoint;

#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Params(#[from] ParamError),
    #[error("the bridge binary {} is missing: build the workspace first (cargo build --release --workspace)", .0.display())]
    NoBridge(PathBuf),
    #[error("cannot start {what}: {source}")]
    Spawn {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the bridge failed ({status}); its log: {}", log.display())]
    Bridge {
        status: std::process::ExitStatus,
        log: PathBuf,
    },
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Daemon(#[from] daemon::DaemonError),
    #[error("the bridge's report is not JSON: {0}")]
    Report(serde_json::Error),
    #[error("cannot draw the plot: {0}")]
    Plot(String),
}

/// What the demo flies.
#[derive(Debug, Clone)]
pub struct DemoArgs {
    pub params: PathBuf,
    pub scenario: PathBuf,
    pub speedup: f64,
    pub svg: PathBuf,
}

/// Flies the demo; returns the bridge's report.
///
/// # Errors
/// Bad parameter or scenario files, a missing bridge binary, a bridge that
/// fails, an unwritable plot.
pub fn run(args: &DemoArgs) -> Result<Value, DemoError> {
    let p = DaemonParams::load(&args.params, &[])?;
    let profile = AircraftProfile::load(&p.aircraft_path())?;
    let scenario = Scenario::load(&args.scenario)?;
    let sites = SiteSet::load(&args.scenario)?;
    let bridge_bin = std::env::current_exe()
        .map_err(|source| DemoError::Spawn {
            what: "the demo".into(),
            source,
        })?
        .with_file_name("mavlink-bridge");
    if !bridge_bin.exists() {
        return Err(DemoError::NoBridge(bridge_bin));
    }
    let dir = std::env::temp_dir().join(format!("masc-demo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|source| DemoError::Read {
        path: dir.clone(),
        source,
    })?;
    let (report_path, track_path, log_path) = (
        dir.join("report.json"),
        dir.join("track.csv"),
        dir.join("bridge.log"),
    );
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|source| DemoError::Spawn {
            what: "a UDP port".into(),
            source,
        })?;
    println!(
        "MASC demo: {} ({}), daemon {} ↔ bridge (built-in aircraft, ArduPilot face) over udp 127.0.0.1:{port}, {}× real time",
        scenario.name,
        profile.name,
        args.params.display(),
        args.speedup
    );
    let log = std::fs::File::create(&log_path).map_err(|source| DemoError::Read {
        path: log_path.clone(),
        source,
    })?;
    let mut child = Command::new(&bridge_bin)
        .args(["--sim", "builtin", "--face", "ardupilot", "--scenario"])
        .arg(&args.scenario)
        .args(["--mavlink", &format!("udpout:127.0.0.1:{port}")])
        .args(["--speedup", &args.speedup.to_string()])
        .arg("--report")
        .arg(&report_path)
        .arg("--track")
        .arg(&track_path)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .map_err(|source| DemoError::Spawn {
            what: bridge_bin.display().to_string(),
            source,
        })?;

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|source| DemoError::Spawn {
            what: "the runtime".into(),
            source,
        })?;
    // No failure: the whole track is flown with the engine.
    let failure_at_s = scenario.failure_at_s().unwrap_or(f64::INFINITY);
    let (session, status) = runtime.block_on(async {
        let link = Link::spawn(
            format!("udpin:127.0.0.1:{port}")
                .parse()
                .map_err(|_| DemoError::Plot("bad port".into()))?,
            Backoff {
                min: Duration::from_millis(100),
                max: Duration::from_secs(2),
            },
        );
        let (events_tx, events_rx) = mpsc::unbounded_channel();
        let (status_tx, status_rx) = watch::channel(Value::Null);
        let printer = tokio::spawn(print_progress(events_rx, status_rx));
        let bridge_done = async {
            tokio::task::spawn_blocking(move || child.wait())
                .await
                .ok()
                .and_then(Result::ok)
        };
        let (tx, rx) = tokio::sync::oneshot::channel();
        let shutdown = async move {
            let status = bridge_done.await;
            let _ = tx.send(status);
        };
        let outputs = Outputs {
            events_tx: Some(events_tx),
            status_tx: Some(status_tx),
            ..Outputs::default()
        };
        let session = daemon::run(
            Session::with_aircraft(p.clone(), profile.clone(), Some(sites)),
            link,
            shutdown,
            outputs,
        )
        .await?;
        let _ = printer.await;
        Ok::<_, DemoError>((session, rx.await.ok().flatten()))
    })?;
    match status {
        Some(s) if s.success() => {}
        Some(s) => {
            return Err(DemoError::Bridge {
                status: s,
                log: log_path,
            })
        }
        None => {
            return Err(DemoError::Spawn {
                what: "the bridge (it vanished)".into(),
                source: std::io::Error::other("no exit status"),
            })
        }
    }
    let read = |path: &Path| {
        std::fs::read_to_string(path).map_err(|source| DemoError::Read {
            path: path.to_path_buf(),
            source,
        })
    };
    let report: Value = serde_json::from_str(&read(&report_path)?).map_err(DemoError::Report)?;
    let track = parse_track(&read(&track_path)?);
    draw(
        args,
        &p,
        &profile,
        &scenario,
        &session,
        &track,
        failure_at_s,
    )?;
    Ok(report)
}

/// The bridge's CSV track as track points (phase unknown: not plotted).
fn parse_track(csv: &str) -> Vec<TrackPoint> {
    csv.lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
            (v.len() == 4).then(|| TrackPoint {
                t_s: v[0],
                north_m: v[1],
                east_m: v[2],
                height_m: v[3],
                airspeed_mps: 0.0,
                bank_rad: 0.0,
                phase: Phase::Cruise,
            })
        })
        .collect()
}

/// The plan made at the failure (daemon's frame: heights above home, which
/// the bridge puts on the terrain below the scenario origin) and the flown
/// track (scenario frame), drawn in the scenario frame.
fn draw(
    args: &DemoArgs,
    p: &DaemonParams,
    profile: &AircraftProfile,
    scenario: &Scenario,
    session: &Session,
    track: &[TrackPoint],
    failure_at_s: f64,
) -> Result<(), DemoError> {
    let Some(first) = session.executive().and_then(|e| e.first_plan()) else {
        println!("(no plan was made: nothing to plot)");
        return Ok(());
    };
    let dz = scenario.terrain.height_m;
    let mut plan = first.plan.clone();
    for e in &mut plan.evaluations {
        for t in &mut e.flight.track {
            t.height_m += dz;
        }
    }
    let mut start = first.start;
    start.height_m += dz;
    let split = track.partition_point(|t| t.t_s < failure_at_s);
    let setup = crate::planner::Setup::engine_out(p, profile, scenario.origin.alt_m);
    let data = crate::plot::PlotData {
        start: &start,
        plan: &plan,
        cruise: &track[..split],
        flown: &track[split..],
        flown_label: "flown (bridge truth, over MAVLink)",
    };
    crate::plot::draw(&args.svg, scenario, &setup, &data).map_err(DemoError::Plot)?;
    println!("plot: {}", args.svg.display());
    Ok(())
}

/// Prints the story from the events, and a status line every few seconds.
async fn print_progress(
    mut events: mpsc::UnboundedReceiver<Event>,
    mut status: watch::Receiver<Value>,
) {
    let mut tick = tokio::time::interval(Duration::from_secs(3));
    loop {
        tokio::select! {
            e = events.recv() => match e {
                Some(e) => print_event(&e),
                None => break,
            },
            _ = tick.tick() => {
                let s = status.borrow_and_update().clone();
                print_status(&s);
            }
        }
    }
}

fn print_event(e: &Event) {
    let t = e.t_s.map_or("      ".to_string(), |t| format!("{t:6.1}"));
    let d = &e.detail;
    let line = match e.event {
        "connected" => format!("connected to the autopilot ({})", d["flavour"]),
        "rally_points_loaded" => format!(
            "{} rally points read from the autopilot (mission protocol): landing fields too",
            d["count"]
        ),
        "rally_points_unavailable" => format!("the autopilot's rally list: {}", d["why"]),
        "engine_failure" => format!(
            "ENGINE FAILURE declared (confidence {}, rpm {})",
            d["confidence"], d["evidence"]["rpm"]
        ),
        "site_selected" => format!(
            "site {} chosen: predicted landing in {:.0} s, margin {:.0} m ({})",
            d["site"],
            d["predicted_landing_time_s"].as_f64().unwrap_or(f64::NAN),
            d["arrival_margin_m"].as_f64().unwrap_or(f64::NAN),
            d["why"]
        ),
        "takeover" => format!("in control: {} confirmed by HEARTBEAT", d["mode"]),
        "phase" => format!("phase {} (site {})", d["phase"], d["site"]),
        "site_switched" => format!("switched {} → {}: {}", d["from"], d["to"], d["why"]),
        "handed_back" => format!("handed back: {}", d["reason"]),
        "landed" => format!("landed on {} (daemon's view)", d["site"]),
        "takeover_refused" => format!("mode change refused: {}", d["result"]),
        _ => return,
    };
    println!("[t {t} s] {line}");
}

fn print_status(s: &Value) {
    let ex = &s["executive"];
    if ex.is_null() || ex["stage"] != "gliding" {
        return;
    }
    let st = &s["state"];
    println!(
        "          {} {:>8}  height {:6.0} m  to go {:6.2} km  airspeed {:4.1} m/s",
        st["mode"]["value"]["name"].as_str().unwrap_or("?"),
        ex["phase"].as_str().unwrap_or("?"),
        ex["height_agl_m"].as_f64().unwrap_or(f64::NAN),
        ex["distance_to_go_m"].as_f64().unwrap_or(f64::NAN) / 1000.0,
        st["airspeed_mps"]["value"].as_f64().unwrap_or(f64::NAN),
    );
}
