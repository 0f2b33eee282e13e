//! Every file under params/ loads and validates; broken variants are refused
//! with the exact key named.

use std::path::{Path, PathBuf};

use masc::params::{AircraftProfile, DaemonParams, ParamError, Scenario, SiteSet};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).expect("params dir") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            out.extend(toml_files(&path));
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// Writes `text` as `name` in a fresh temporary directory laid out like
/// params/ (with the shipped aircraft profiles beside it).
fn temp_params(name: &str, text: &str) -> (tempdir::Dir, PathBuf) {
    let dir = tempdir::Dir::new();
    let path = dir.path().join(name);
    std::fs::write(&path, text).expect("write");
    (dir, path)
}

mod tempdir {
    use std::path::{Path, PathBuf};
    use std::sync::atomic::{AtomicU32, Ordering};

    static N: AtomicU32 = AtomicU32::new(0);

    pub struct Dir(PathBuf);

    impl Dir {
        pub fn new() -> Self {
            let p = std::env::temp_dir().join(format!(
                "masc-params-test-{}-{}",
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            ));
            std::fs::create_dir_all(&p).expect("mkdir");
            Dir(p)
        }
        pub fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn shipped(rel: &str) -> String {
    std::fs::read_to_string(root().join("params").join(rel)).expect("shipped file")
}

fn load_daemon(text: &str) -> Result<DaemonParams, ParamError> {
    let (_dir, path) = temp_params("masc.toml", text);
    DaemonParams::load_with_env(&path, &[], std::iter::empty())
}

#[test]
fn every_file_under_params_loads_and_validates() {
    let files = toml_files(&root().join("params"));
    assert!(files.len() >= 4, "found {files:?}");
    for f in files {
        let rel = f
            .strip_prefix(root().join("params"))
            .unwrap()
            .to_string_lossy()
            .to_string();
        let result = if rel.starts_with("aircraft/") {
            AircraftProfile::load(&f).map(|_| ())
        } else if rel.starts_with("scenarios/") {
            Scenario::load(&f).map(|_| ())
        } else if rel.starts_with("sites/") {
            SiteSet::load(&f).map(|_| ())
        } else {
            DaemonParams::load_with_env(&f, &[], std::iter::empty()).and_then(|p| {
                AircraftProfile::load(&p.aircraft_path())?;
                if let Some(s) = p.sites_path() {
                    SiteSet::load(&s)?;
                }
                Ok(())
            })
        };
        if let Err(e) = result {
            panic!("{rel} does not validate:\n{e}");
        }
    }
}

#[test]
fn the_paper_scenarios_in_shared_load_too() {
    let shared = root().join("../shared/scenarios");
    if !shared.exists() {
        return; // shared/ is beside the checkout in development and CI
    }
    for f in toml_files(&shared) {
        let s = Scenario::load(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.sites().is_empty());
    }
}

#[test]
fn a_value_out_of_range_names_key_value_unit_and_range() {
    let text =
        shipped("masc.toml").replace("heartbeat_timeout_s = 3.0", "heartbeat_timeout_s = 0.2");
    let err = load_daemon(&text).expect_err("0.2 s is too short");
    let msg = err.to_string();
    assert_eq!(err.keys(), vec!["link.heartbeat_timeout_s"]);
    assert!(
        msg.contains("`link.heartbeat_timeout_s` = 0.2 s is out of range: allowed 1 to 30 s"),
        "{msg}"
    );
}

#[test]
fn a_calibration_that_falls_or_misses_an_end_is_refused_with_the_point() {
    // The shipped file with `key`'s list given instead: refused, naming the
    // key and saying `says`.
    let text = shipped("masc.toml");
    let refused = |key: &str, list: &str, says: &str| {
        let old = text
            .lines()
            .find(|l| l.starts_with(&format!("{key} = ")))
            .expect("a shipped calibration line");
        let err = load_daemon(&text.replace(old, &format!("{key} = {list}")))
            .expect_err("a broken calibration");
        assert_eq!(err.keys(), vec![format!("planner.{key}").as_str()]);
        assert!(err.to_string().contains(says), "{err}");
    };
    // Given the shipped calibration, when its map falls between two shares,
    // then the file is refused naming the key and the point that falls;
    refused(
        "calibration_probability",
        "[0.0, 0.3, 0.2, 0.5, 0.6, 0.7, 0.9, 0.95, 0.95]",
        "probability 0.2 falls",
    );
    // and so is a map whose shares stop short of 1.
    refused(
        "calibration_share",
        "[0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 0.95]",
        "end at 1",
    );
}

#[test]
fn every_out_of_range_value_is_reported_at_once() {
    let text = shipped("masc.toml")
        .replace("attitude_rate_hz = 20.0", "attitude_rate_hz = 50.0")
        .replace("bank_max_deg = 30.0", "bank_max_deg = 80.0");
    let err = load_daemon(&text).expect_err("two bad values");
    assert_eq!(
        err.keys(),
        vec!["telemetry.attitude_rate_hz", "envelope.bank_max_deg"]
    );
}

#[test]
fn rally_field_keys_are_checked_against_each_other_and_by_name() {
    // A margin that leaves no field to land on names the key and why.
    let text = shipped("masc.toml").replace(
        "rally_surface_margin_m = 15.0",
        "rally_surface_margin_m = 24.0",
    );
    let err = load_daemon(&text).expect_err("2 m of width left");
    assert_eq!(err.keys(), vec!["sites.rally_surface_margin_m"]);
    assert!(
        err.to_string().contains("sites.rally_field_width_m"),
        "{err}"
    );
    let text = shipped("masc.toml").replace(
        "rally_altitude = \"elevation\"",
        "rally_altitude = \"ground\"",
    );
    let msg = load_daemon(&text).expect_err("no such meaning").to_string();
    assert!(msg.contains("rally_altitude"), "{msg}");
    let text = shipped("masc.toml").replace("rally_refresh_s = 30.0", "rally_refresh_s = 0.5");
    assert_eq!(
        load_daemon(&text).expect_err("too often").keys(),
        vec!["sites.rally_refresh_s"]
    );
}

#[test]
fn an_unknown_key_is_refused_by_name() {
    let text = shipped("masc.toml").replace("[guidance]\n", "[guidance]\nlookahed_m = 100.0\n");
    let msg = load_daemon(&text).expect_err("typo").to_string();
    assert!(msg.contains("lookahed_m"), "{msg}");
}

#[test]
fn a_wrong_type_is_refused_by_name() {
    let text = shipped("masc.toml").replace("step_s = 0.1", "step_s = \"fast\"");
    let msg = load_daemon(&text)
        .expect_err("string for a number")
        .to_string();
    assert!(msg.contains("planner.step_s"), "{msg}");
}

#[test]
fn a_missing_key_is_refused_by_name() {
    let text = shipped("masc.toml").replace("wind_samples = 8\n", "");
    let msg = load_daemon(&text).expect_err("missing").to_string();
    assert!(msg.contains("wind_samples"), "{msg}");
}

#[test]
fn a_bad_connection_string_is_refused_with_the_reason() {
    let text = shipped("masc.toml").replace(
        "connect = \"udpin:0.0.0.0:14550\"",
        "connect = \"udpin:0.0.0.0\"",
    );
    let msg = load_daemon(&text).expect_err("no port").to_string();
    assert!(
        msg.contains("udpin:0.0.0.0") && msg.contains("link.connect"),
        "{msg}"
    );
}

#[test]
fn environment_then_cli_override_the_file() {
    let (_dir, path) = temp_params("masc.toml", &shipped("masc.toml"));
    let env = vec![
        (
            "MASC__LINK__CONNECT".to_string(),
            "tcpout:127.0.0.1:5762".to_string(),
        ),
        ("MASC__PLANNER__STEP_S".to_string(), "0.05".to_string()),
        ("UNRELATED".to_string(), "x".to_string()),
    ];
    let p = DaemonParams::load_with_env(&path, &[], env.clone()).expect("env layer");
    assert_eq!(p.link.connect.to_string(), "tcpout:127.0.0.1:5762");
    assert_eq!(p.planner.step_s, 0.05);
    let cli = vec![(
        "link.connect".to_string(),
        "udpout:127.0.0.1:14551".to_string(),
    )];
    let p = DaemonParams::load_with_env(&path, &cli, env).expect("cli layer");
    assert_eq!(
        p.link.connect.to_string(),
        "udpout:127.0.0.1:14551",
        "CLI wins over the environment"
    );
    assert_eq!(p.planner.step_s, 0.05);
}

#[test]
fn a_bad_environment_value_is_refused_like_a_bad_file_value() {
    let (_dir, path) = temp_params("masc.toml", &shipped("masc.toml"));
    let env = vec![("MASC__LINK__COMPONENT_ID".to_string(), "0".to_string())];
    let err = DaemonParams::load_with_env(&path, &[], env).expect_err("component 0");
    assert_eq!(err.keys(), vec!["link.component_id"]);
    let env = vec![("MASC__LINK__BOGUS_KEY".to_string(), "1".to_string())];
    let msg = DaemonParams::load_with_env(&path, &[], env)
        .expect_err("unknown")
        .to_string();
    assert!(msg.contains("bogus_key"), "{msg}");
}

#[test]
fn a_configured_origin_needs_its_coordinates() {
    let text = shipped("masc.toml").replace("origin = \"home\"", "origin = \"configured\"");
    let err = load_daemon(&text).expect_err("no coordinates");
    assert_eq!(
        err.keys(),
        vec![
            "telemetry.origin_lat_deg",
            "telemetry.origin_lon_deg",
            "telemetry.origin_alt_m"
        ]
    );
}

#[test]
fn a_missing_file_is_a_read_error_naming_it() {
    let err =
        DaemonParams::load_with_env(Path::new("/nonexistent/masc.toml"), &[], std::iter::empty())
            .expect_err("missing");
    assert!(err.to_string().contains("/nonexistent/masc.toml"), "{err}");
}

#[test]
fn broken_aircraft_profiles_name_the_key() {
    let good = shipped("aircraft/cessna172.toml");
    for (from, to, key) in [
        (
            "glide_ratio = 9.4",
            "glide_ratio = 1.0",
            "engine_out.glide_ratio",
        ),
        (
            "polar_sink_mps = [3.63, 3.72, 3.71]",
            "polar_sink_mps = [3.63, 3.72]",
            "engine_out.polar_sink_mps",
        ),
        (
            "polar_airspeed_mps = [33.4, 35.0, 36.0]",
            "polar_airspeed_mps = [33.4, 36.0, 35.0]",
            "engine_out.polar_airspeed_mps",
        ),
        (
            "best_glide_airspeed_mps = 35.0",
            "best_glide_airspeed_mps = 26.0",
            "engine_out.best_glide_airspeed_mps",
        ),
        (
            "roll_time_constant_s = 1.0",
            "roll_time_constant_s = -1.0",
            "dynamics.roll_time_constant_s",
        ),
        (
            "full_throttle_rpm = 2700.0",
            "full_throttle_rpm = 600.0",
            "engine.full_throttle_rpm",
        ),
        (
            "ground_clearance_m = 1.3",
            "ground_clearance_m = -1.3",
            "flare.ground_clearance_m",
        ),
    ] {
        assert!(good.contains(from), "{from}");
        let (_dir, path) = temp_params("broken.toml", &good.replace(from, to));
        let err = AircraftProfile::load(&path).expect_err(key);
        assert!(err.keys().contains(&key), "{key}: {err}");
    }
    let (_dir, path) = temp_params(
        "broken.toml",
        &good.replace("[flare]\n", "[flare]\nflare_hieght_m = 3.0\n"),
    );
    let msg = AircraftProfile::load(&path).expect_err("typo").to_string();
    assert!(msg.contains("flare_hieght_m"), "{msg}");
}

#[test]
fn broken_scenarios_name_the_key() {
    let good = shipped("scenarios/paper-t2-weather1.toml");
    for (from, to, key) in [
        ("at_s = 5.0", "at_s = -1.0", "failure.at_s"),
        ("height_m = 3000.0", "height_m = 100.0", "initial.height_m"),
        (
            "turbulence_pct = 10.0",
            "turbulence_pct = 150.0",
            "weather.turbulence_pct",
        ),
        (
            "runway_heading_deg = 24.18",
            "runway_heading_deg = 400.0",
            "site[0].runway_heading_deg",
        ),
        ("north_m = 21822.0", "lat_deg = 40.8", "site[0].lat_deg"),
        ("width_m = 30.0", "width_m = 0.5", "site[0].width_m"),
        (
            "kind = \"stop\"",
            "kind = \"stop\"\nthrust_fraction = 0.3",
            "failure.thrust_fraction",
        ),
    ] {
        assert!(good.contains(from), "{from}");
        let (_dir, path) = temp_params("broken.toml", &good.replacen(from, to, 1));
        let err = Scenario::load(&path).expect_err(key);
        assert!(err.keys().contains(&key), "{key}: {err}");
    }
    let (_dir, path) = temp_params(
        "broken.toml",
        &good.replace("[weather]\n", "[weather]\nwind_speed_kt = 3.0\n"),
    );
    let msg = Scenario::load(&path).expect_err("typo").to_string();
    assert!(msg.contains("wind_speed_kt"), "{msg}");
}

#[test]
fn sites_files_local_geodetic_and_from_a_scenario() {
    let sites = SiteSet::load(&root().join("params/sites/example.toml")).expect("example");
    assert_eq!(sites.sites.len(), 2);
    let frame = sites.frame().expect("origin");
    // The geodetic example lies where its coordinates say, in the file's frame.
    let geo = &sites.sites[1];
    let local = geo.threshold_local(&frame, Some(&frame));
    assert!((local.height_m - 140.0).abs() < 1e-6);
    assert!(
        local.north_m > 11_000.0 && local.north_m < 12_500.0,
        "{local:?}"
    );

    let from_scenario =
        SiteSet::load(&root().join("params/scenarios/paper-t3-sites.toml")).expect("scenario");
    assert_eq!(from_scenario.sites.len(), 4);
    assert!(from_scenario.origin.is_some());
}

#[test]
fn broken_sites_files_name_the_key() {
    let base = "[origin]\nlat_deg = 40.7\nlon_deg = -74.0\nalt_m = 0.0\n\n";
    for (body, key) in [
        ("[[site]]\nname = \"a\"\nnorth_m = 1.0\nrunway_heading_deg = 10.0\n", "site[0].east_m"),
        ("[[site]]\nname = \"a\"\nlat_deg = 40.7\nlon_deg = -74.0\nrunway_heading_deg = 10.0\n", "site[0].alt_m"),
        ("[[site]]\nname = \"a\"\nnorth_m = 1.0\neast_m = 1.0\nrunway_heading_deg = 10.0\n[[site]]\nname = \"a\"\nnorth_m = 2.0\neast_m = 1.0\nrunway_heading_deg = 10.0\n", "site[1].name"),
        ("", "site"),
    ] {
        let (_dir, path) = temp_params("sites.toml", &format!("{base}{body}"));
        let err = SiteSet::load(&path).expect_err(key);
        assert!(err.keys().contains(&key), "{key}: {err}");
    }
    // A local site without an origin cannot be placed.
    let (_dir, path) = temp_params(
        "sites.toml",
        "[[site]]\nname = \"a\"\nnorth_m = 1.0\neast_m = 1.0\nrunway_heading_deg = 10.0\n",
    );
    let err = SiteSet::load(&path).expect_err("no origin");
    assert!(err.keys().contains(&"site[0].north_m"), "{err}");
    // Unknown keys inside a site table are refused.
    let (_dir, path) = temp_params("sites.toml", &format!("{base}[[site]]\nname = \"a\"\nnorth_m = 1.0\neast_m = 1.0\nrunway_heading_deg = 10.0\nsurface = \"grass\"\n"));
    let msg = SiteSet::load(&path).expect_err("unknown").to_string();
    assert!(msg.contains("surface"), "{msg}");
    // And unknown top-level tables of a pure sites file too.
    let (_dir, path) = temp_params("sites.toml", &format!("{base}[[sites]]\nname = \"a\"\n"));
    let msg = SiteSet::load(&path).expect_err("typo").to_string();
    assert!(msg.contains("sites"), "{msg}");
}
