//! `masc-soak`: one long-lived `masc run` against flight after flight of
//! `mavlink-bridge --sim builtin` over loopback UDP, at a speed-up, until a
//! number of simulated hours is flown. Each flight is a new bridge process
//! (a new address and a clock that starts again: the daemon must notice the
//! reboot, follow the new address and start a new flight) with a gap longer
//! than the heartbeat timeout between flights (a lost and regained link).
//! The scenarios rotate through landings, a pilot taking over and an engine
//! that comes back. After every flight the daemon's resident memory and open
//! descriptors are read from /proc; the summary is Markdown.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use serde_json::Value;

#[derive(Debug, Parser)]
#[command(
    name = "masc-soak",
    version,
    about = "Hours of simulated flights against one daemon"
)]
struct Args {
    /// Simulated hours to fly.
    #[arg(long, default_value_t = 2.0)]
    hours: f64,
    /// Bridge speed-up (the daemon's guards are wall-clock: keep it ≤ 10).
    #[arg(long, default_value_t = 10.0)]
    speedup: f64,
    /// Wall seconds between flights (longer than the heartbeat timeout).
    #[arg(long, default_value_t = 3.5)]
    gap_s: f64,
    /// The masc binary (default: beside this one).
    #[arg(long)]
    masc: Option<PathBuf>,
    #[arg(long, default_value = "soak")]
    out: PathBuf,
}

/// All share the CMAC strip the daemon is given.
const SCENARIOS: [&str; 5] = [
    "params/scenarios/arduplane-sitl-loiter-190m.toml",
    "params/scenarios/executive/arduplane-sitl-pilot-takeover.toml",
    "params/scenarios/arduplane-sitl-loiter-400m.toml",
    "params/scenarios/executive/arduplane-sitl-engine-recovers.toml",
    "params/scenarios/arduplane-sitl-loiter-120m.toml",
];

struct Sample {
    flight: usize,
    scenario: String,
    outcome: String,
    sim_s: f64,
    rss_kb: u64,
    fds: usize,
}

fn open_fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("masc-soak: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(a: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let exe = std::env::current_exe()?;
    let bin_dir = exe.parent().ok_or("no binary directory")?;
    let masc_bin = a.masc.clone().unwrap_or_else(|| bin_dir.join("masc"));
    let bridge_bin = bin_dir.join("mavlink-bridge");
    std::fs::create_dir_all(&a.out)?;
    let port = mavlink_bridge::free_udp_port()?;
    let events_path = a.out.join("events.jsonl");
    let _ = std::fs::remove_file(&events_path);
    let mut masc = Command::new(&masc_bin)
        .args(["run", "--params", "params/arduplane-sitl.toml"])
        .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
        .args(["--sites", SCENARIOS[0]])
        .arg("--events")
        .arg(&events_path)
        .arg("--snapshot")
        .arg(a.out.join("snapshot.json"))
        .arg("--tlog-dir")
        .arg(a.out.join("tlog"))
        .args(["--tlog-max-mb", "8"])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(a.out.join("masc.log"))?)
        .spawn()?;
    let pid = masc.id();
    std::thread::sleep(Duration::from_millis(500));
    let start = Instant::now();
    let first = (mavlink_bridge::proc_status_kb(pid, "VmRSS:"), open_fds(pid));
    let mut samples = Vec::new();
    let mut sim_total_s = 0.0;
    let target_s = a.hours * 3600.0;
    let mut flight = 0;
    while sim_total_s < target_s {
        let scenario = SCENARIOS[flight % SCENARIOS.len()];
        let report_path = a.out.join("report.json");
        let _ = std::fs::remove_file(&report_path);
        let status = Command::new(&bridge_bin)
            .args([
                "--sim",
                "builtin",
                "--face",
                "ardupilot",
                "--scenario",
                scenario,
            ])
            .args(["--mavlink", &format!("udpout:127.0.0.1:{port}")])
            .args(["--speedup", &a.speedup.to_string()])
            .arg("--report")
            .arg(&report_path)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()?;
        if !status.success() {
            return Err(format!("bridge failed on {scenario}: {status}").into());
        }
        let report: Value = serde_json::from_str(&std::fs::read_to_string(&report_path)?)?;
        // A flight with no touchdown (the engine came back) runs to the
        // scenario's end.
        let sim_s = match report["touchdown"]["t_s"].as_f64() {
            Some(t) => t,
            None => masc::params::Scenario::load(Path::new(scenario))?.duration_s,
        };
        sim_total_s += sim_s;
        std::thread::sleep(Duration::from_secs_f64(a.gap_s));
        if let Ok(Some(s)) = masc.try_wait() {
            return Err(format!("masc exited during the soak: {s}").into());
        }
        let s = Sample {
            flight,
            scenario: Path::new(scenario)
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default(),
            outcome: report["outcome"].as_str().unwrap_or("?").to_string(),
            sim_s,
            rss_kb: mavlink_bridge::proc_status_kb(pid, "VmRSS:"),
            fds: open_fds(pid),
        };
        println!(
            "flight {:>3} {:<34} {:<12} {:>6.0} s sim | total {:>5.2} h | RSS {:>6} kB | fds {}",
            s.flight,
            s.scenario,
            s.outcome,
            s.sim_s,
            sim_total_s / 3600.0,
            s.rss_kb,
            s.fds
        );
        samples.push(s);
        flight += 1;
    }
    let peak_kb = mavlink_bridge::proc_status_kb(pid, "VmHWM:");
    mavlink_bridge::terminate(&mut masc, Duration::from_secs(10));
    let events = std::fs::read_to_string(&events_path)?;
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    for line in events.lines() {
        if let Ok(e) = serde_json::from_str::<Value>(line) {
            let mut kind = e["event"].as_str().unwrap_or("?").to_string();
            if kind == "handed_back" {
                let reason = e["reason"]["kind"].as_str().unwrap_or("?");
                kind = format!("handed_back ({reason})");
            }
            *counts.entry(kind).or_default() += 1;
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let mut md = std::fs::File::create(a.out.join("summary.md"))?;
    writeln!(md, "# masc-soak\n")?;
    writeln!(
        md,
        "{} flights, {:.2} simulated hours in {:.1} min of wall time (speed-up {}).\n",
        samples.len(),
        sim_total_s / 3600.0,
        wall_s / 60.0,
        a.speedup
    )?;
    let last = samples.last().map_or((0, 0), |s| (s.rss_kb, s.fds));
    let max_rss = samples.iter().map(|s| s.rss_kb).max().unwrap_or(0);
    let max_fds = samples.iter().map(|s| s.fds).max().unwrap_or(0);
    writeln!(
        md,
        "| daemon | at start | after flight 1 | max after a flight | final | peak (VmHWM) |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|")?;
    let after1 = samples.first().map_or((0, 0), |s| (s.rss_kb, s.fds));
    writeln!(
        md,
        "| RSS, kB | {} | {} | {} | {} | {} |",
        first.0, after1.0, max_rss, last.0, peak_kb
    )?;
    writeln!(
        md,
        "| open descriptors | {} | {} | {} | {} | |\n",
        first.1, after1.1, max_fds, last.1
    )?;
    writeln!(md, "Events over the soak:\n")?;
    for (k, n) in &counts {
        writeln!(md, "- {k}: {n}")?;
    }
    writeln!(
        md,
        "\n| flight | scenario | outcome | simulated s | RSS kB | fds |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|")?;
    for s in &samples {
        writeln!(
            md,
            "| {} | {} | {} | {:.0} | {} | {} |",
            s.flight, s.scenario, s.outcome, s.sim_s, s.rss_kb, s.fds
        )?;
    }
    println!(
        "{} flights, {:.2} simulated h in {:.1} min; RSS start {} kB, final {} kB, peak {} kB; fds start {}, max {}, final {}; summary: {}",
        samples.len(),
        sim_total_s / 3600.0,
        wall_s / 60.0,
        first.0,
        last.0,
        peak_kb,
        first.1,
        max_fds,
        last.1,
        a.out.join("summary.md").display()
    );
    for (k, n) in &counts {
        println!("  {k}: {n}");
    }
    Ok(())
}
