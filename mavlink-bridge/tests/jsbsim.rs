//! The JSBSim backend alone: the bridge's face and attitude loops on
//! JSBSim's c172p, driven by hand (no daemon). Needs Python with the jsbsim
//! package (scripts/test.sh puts it in .venv).

use std::path::{Path, PathBuf};

use masc::link::commands::{attitude_target, set_guided_mode};
use masc::link::{ComponentAddr, ComponentId, Flavour, MavMessage, SystemId};
use masc::params::{AircraftProfile, Scenario};
use mavlink_bridge::{Bridge, BridgeOptions};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn bridge(scenario: &str) -> Bridge {
    let sp = root().join(scenario);
    let sc = Scenario::load(&sp).unwrap();
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    Bridge::jsbsim(
        sc,
        profile,
        &BridgeOptions::default(),
        &mavlink_bridge::python(None),
    )
    .expect("JSBSim helper (python with jsbsim: scripts/test.sh makes .venv)")
}

const DAEMON: ComponentAddr = ComponentAddr {
    system: SystemId(1),
    component: ComponentId(191),
};
const AP: ComponentAddr = ComponentAddr {
    system: SystemId(1),
    component: ComponentId(1),
};

fn run_until(b: &mut Bridge, t_s: f64, mut each: impl FnMut(&mut Bridge)) {
    while b.t_s() < t_s - 1e-9 && !b.finished() {
        each(b);
        let _ = b.step();
    }
}

#[test]
fn jsbsim_cruise_failure_guided_bank_ignored_targets_and_lapse() {
    let mut b = bridge("params/scenarios/paper-t1-trial1.toml");
    let t0 = b.truth();
    // Cruise (engine running, AUTO): height ±15 m, heading ±3°, in calm air.
    let (mut dh, mut dpsi) = (0.0f64, 0.0f64);
    let target_roll = |b: &mut Bridge, roll: f64| {
        let ms = (b.t_s() * 1000.0) as u32;
        let m = attitude_target(Flavour::ArduPilot, AP, ms, roll, 0.02, 0.0);
        b.on_message(&m, DAEMON);
    };
    // Targets sent in cruise mode are ignored: the wings stay level.
    run_until(&mut b, 4.9, |b| {
        target_roll(b, 30f64.to_radians());
        let t = b.truth();
        dh = dh.max((t.height_m - t0.height_m).abs());
        dpsi = dpsi.max(masc::units::wrap_pi(t.yaw_rad - t0.yaw_rad).abs());
    });
    println!(
        "cruise: height ±{dh:.1} m, heading ±{:.2}°, roll {:.1}°",
        dpsi.to_degrees(),
        b.truth().roll_rad.to_degrees()
    );
    assert!(dh <= 15.0 && dpsi <= 3f64.to_radians());
    assert!(
        b.truth().roll_rad.abs() < 3f64.to_radians(),
        "targets outside GUIDED ignored"
    );
    let rpm0 = b.truth().rpm;
    let v0 = b.truth().airspeed_mps;
    // The failure at 5 s: RPM falls to windmill or zero, the aircraft slows.
    run_until(&mut b, 13.0, |_| {});
    let t = b.truth();
    println!(
        "after failure: rpm {rpm0:.0} -> {:.0}, airspeed {v0:.1} -> {:.1}",
        t.rpm, t.airspeed_mps
    );
    assert!(t.rpm < 0.5 * rpm0 && t.airspeed_mps < v0 - 2.0);
    // GUIDED, then a 30° bank target: reached within 3 s, held ±3°.
    b.on_message(&set_guided_mode(Flavour::ArduPilot, AP, 0).unwrap(), DAEMON);
    let t_cmd = b.t_s();
    let mut reached = None;
    let mut worst_after = 0.0f64;
    let mut n = 0u64;
    run_until(&mut b, t_cmd + 15.0, |b| {
        n += 1;
        if n.is_multiple_of(2) {
            target_roll(b, 30f64.to_radians());
        }
        let r = b.truth().roll_rad.to_degrees();
        if reached.is_none() && (r - 30.0).abs() <= 3.0 {
            reached = Some(b.t_s() - t_cmd);
        }
        if reached.is_some_and(|t0| b.t_s() - t_cmd > t0 + 1.0) {
            worst_after = worst_after.max((r - 30.0).abs());
        }
    });
    println!("30° bank reached in {reached:?} s, then held ±{worst_after:.2}°");
    assert!(reached.is_some_and(|t| t <= 3.0));
    assert!(worst_after <= 3.0);
    // Targets stop: the forced roll lapses after 3 s (Plane loiters).
    let stop = b.t_s();
    run_until(&mut b, stop + 2.5, |_| {});
    assert!(
        (b.truth().roll_rad.to_degrees() - 30.0).abs() <= 5.0,
        "still forced before 3 s"
    );
    run_until(&mut b, stop + 8.0, |_| {});
    assert_eq!(b.face.stats.forced_lapses, 1);
    println!("after lapse: roll {:.1}°", b.truth().roll_rad.to_degrees());
    let _: Option<MavMessage> = None;
}

fn fly_jsbsim(scenario: &str) -> mavlink_bridge::inprocess::LoopRun {
    fly_jsbsim_with(scenario, &[])
}

fn fly_jsbsim_with(
    scenario: &str,
    overrides: &[(String, String)],
) -> mavlink_bridge::inprocess::LoopRun {
    use masc::daemon::Session;
    use masc::params::{DaemonParams, SiteSet};
    let sp = root().join(scenario);
    let p = DaemonParams::load(&root().join("params/masc.toml"), overrides).unwrap();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let sites = SiteSet::load(&sp).unwrap();
    let session = Session::with_aircraft(p, profile, Some(sites));
    mavlink_bridge::inprocess::fly(bridge(scenario), session)
}

#[test]
fn jsbsim_closed_loop_paper_trial1_lands_on_site1() {
    let t0 = std::time::Instant::now();
    let r = fly_jsbsim("params/scenarios/paper-t1-trial1.toml");
    let wall = t0.elapsed().as_secs_f64();
    println!("{}", serde_json::to_string_pretty(&r.report).unwrap());
    for e in r.events.iter().filter(|e| e.event != "replanned") {
        println!(
            "{}",
            serde_json::to_string(e)
                .unwrap()
                .chars()
                .take(300)
                .collect::<String>()
        );
    }
    let td = r.report.touchdown.expect("touchdown");
    println!(
        "simulated {:.0} s in {wall:.1} s wall: {:.0}x",
        td.t_s,
        td.t_s / wall
    );
    assert_eq!(
        r.report.outcome,
        masc::report::Outcome::Landed,
        "{:?}",
        r.report
    );
    assert_eq!(r.report.site.as_deref(), Some("site1"));
}

/// The paper's Tables 1 and 2 on JSBSim, with the validation criteria.
#[test]
fn jsbsim_paper_scenarios_land_within_the_criteria() {
    let mut files: Vec<_> = std::fs::read_dir(root().join("params/scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("paper-t")
        })
        .collect();
    files.sort();
    assert_eq!(files.len(), 11);
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    let stall = profile.engine_out.stall_speed_mps;
    println!("scenario | site | along m | cross m | heading ° | sink m/s | min V/stall | max bank ° | predicted s | flown s | error %");
    let mut failures = Vec::new();
    for f in files {
        let rel = f
            .strip_prefix(root())
            .unwrap()
            .to_string_lossy()
            .to_string();
        let sc = Scenario::load(&f).unwrap();
        let r = fly_jsbsim(&rel);
        let sel = r
            .events
            .iter()
            .find(|e| e.event == "site_selected")
            .unwrap();
        let intended = r.intended_site();
        let predicted_s = sel.detail["predicted_landing_time_s"].as_f64().unwrap();
        let Some(td) = r.report.touchdown else {
            failures.push(format!("{}: no touchdown", sc.name));
            continue;
        };
        let flown_s = td.t_s + 120.0 - sel.t_s.unwrap();
        let err_pct = 100.0 * (flown_s - predicted_s) / predicted_s;
        println!(
            "{} | {:?} | {:.0} | {:+.1} | {:+.1} | {:.2} | {:.2} | {:.1} | {:.0} | {:.0} | {:+.1}",
            sc.name,
            r.report.site,
            td.along_m,
            td.cross_m,
            td.heading_err_deg,
            td.sink_mps,
            r.report.min_airspeed_mps / stall,
            r.report.max_bank_deg,
            predicted_s,
            flown_s,
            err_pct
        );
        let site = sc
            .sites()
            .into_iter()
            .find(|s| Some(&s.name) == r.report.site.as_ref());
        let ok = r.report.outcome == masc::report::Outcome::Landed
            && r.report.site == intended
            && site.as_ref().is_some_and(|s| {
                td.along_m >= 0.0
                    && td.along_m <= s.length_m / 2.0
                    && td.cross_m.abs() <= s.width_m / 4.0
            })
            && td.heading_err_deg.abs() <= 10.0
            && td.sink_mps <= 2.5
            && r.report.min_airspeed_mps >= 1.1 * stall
            && r.report.max_bank_deg <= 30.0 + 1.0;
        if !ok {
            failures.push(format!("{}: {:?}", sc.name, r.report));
        }
        if err_pct.abs() > 5.0 {
            failures.push(format!("{}: prediction {err_pct:+.1} %", sc.name));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Feasibility truth: each site of the paper's Table 3 flown in turn (pinned)
/// on JSBSim, against the planner's verdict at the failure.
#[test]
fn jsbsim_feasibility_truth_on_the_papers_four_sites() {
    let scenario = "params/scenarios/paper-t3-sites.toml";
    let mut matrix = [[0u32; 2]; 2]; // [predicted feasible?][landed?]
    for site in ["site1", "site2", "site3", "site4"] {
        let r = fly_jsbsim_with(scenario, &[("executive.pin_site".into(), site.into())]);
        let sel = r
            .events
            .iter()
            .find(|e| e.event == "site_selected")
            .unwrap();
        let predicted = sel.detail["sites"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["site"] == site)
            .map(|s| s["feasible"] == true)
            .unwrap();
        assert_eq!(sel.detail["site"], site, "pinned");
        let landed = r.report.outcome == masc::report::Outcome::Landed
            && r.report.site.as_deref() == Some(site);
        let td = r.report.touchdown;
        println!(
            "{site}: predicted feasible {predicted}, landed {landed} ({:?} {:?} along {:?})",
            r.report.outcome,
            r.report.site,
            td.map(|t| t.along_m as i64)
        );
        matrix[usize::from(!predicted)][usize::from(!landed)] += 1;
    }
    println!(
        "predicted feasible: landed {} / not {}; predicted infeasible: landed {} / not {}",
        matrix[0][0], matrix[0][1], matrix[1][0], matrix[1][1]
    );
    // Given the planner's verdicts, then what JSBSim flies agrees: no site
    // called feasible fails, none called infeasible lands.
    assert_eq!(matrix[0][1] + matrix[1][0], 0, "{matrix:?}");
}
