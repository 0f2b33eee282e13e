//! `mavlink-bridge`: a simulated aircraft behind the MAVLink face of an
//! autopilot (../shared/INTERFACES.md). [`world::Bridge`] is one scenario
//! run; [`face`] is the autopilot (ArduPlane or PX4 semantics, as measured);
//! [`plant`] is the airframe (the built-in point-mass glider).

pub mod campaign;
pub mod face;
pub mod false_alarms;
pub mod flightlog;
pub mod inprocess;
pub mod jsbsim;
pub mod judge;
pub mod loops;
pub mod plant;
pub mod world;
pub mod xplane;

pub use face::{Face, FaceKind};
pub use world::{Bridge, BridgeOptions, JsbsimTurbulence, BOOT_OFFSET_S};

use std::path::{Path, PathBuf};

/// The aircraft profile a scenario names: `--aircraft-dir`, else the first
/// `aircraft/<name>.toml` in the scenario's directory or one above it
/// (params/scenarios/x.toml → params/aircraft), else the repository's
/// `params/aircraft`.
pub fn profile_path(scenario: &Path, name: &str, aircraft_dir: Option<&Path>) -> PathBuf {
    let file = format!("{name}.toml");
    if let Some(d) = aircraft_dir {
        return d.join(file);
    }
    scenario
        .ancestors()
        .skip(1)
        .map(|d| d.join("aircraft").join(&file))
        .find(|p| p.exists())
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../params/aircraft")
                .join(file)
        })
}

/// Asks `child` to stop with SIGTERM (as systemd does) and waits up to
/// `within` for it; `None` if it had to be killed.
pub fn terminate(
    child: &mut std::process::Child,
    within: std::time::Duration,
) -> Option<std::process::ExitStatus> {
    let _ = std::process::Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    let deadline = std::time::Instant::now() + within;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// A UDP port on loopback that was free a moment ago.
///
/// # Errors
/// No socket can be bound on loopback.
pub fn free_udp_port() -> std::io::Result<u16> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// A `kB` line of `/proc/<pid>/status` (`"VmRSS:"`, `"VmHWM:"`); 0 when
/// the process or the line is not there.
pub fn proc_status_kb(pid: u32, key: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// The Python that runs the JSBSim helper: `explicit`, else `$MASC_PYTHON`,
/// else the repository's `.venv/bin/python` (scripts/test.sh makes it with
/// jsbsim), else `python3`.
pub fn python(explicit: Option<&str>) -> String {
    if let Some(p) = explicit {
        return p.to_string();
    }
    if let Ok(p) = std::env::var("MASC_PYTHON") {
        return p;
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if venv.exists() {
        return venv.to_string_lossy().into_owned();
    }
    "python3".into()
}
