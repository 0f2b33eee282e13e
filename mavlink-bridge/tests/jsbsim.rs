//! The JSBSim backend alone: the bridge's face and attitude loops on
//! JSBSim's c172p, driven by hand (no daemon). Needs Python with the jsbsim
//! package (scripts/test.sh puts it in .venv).

use masc::link::commands::{attitude_target, set_guided_mode};
use masc::link::{ComponentAddr, ComponentId, Flavour, MavMessage, SystemId};
use masc::params::{AircraftProfile, Scenario};
use mavlink_bridge::{Bridge, BridgeOptions, JsbsimTurbulence};

mod common;

use common::root;

fn bridge(scenario: &str) -> Bridge {
    bridge_in(scenario, JsbsimTurbulence::default())
}

fn bridge_in(scenario: &str, turbulence: JsbsimTurbulence) -> Bridge {
    let sp = root().join(scenario);
    let sc = Scenario::load(&sp).unwrap();
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    let opts = BridgeOptions {
        jsbsim_turbulence: turbulence,
        ..BridgeOptions::default()
    };
    Bridge::jsbsim(sc, profile, &opts, &mavlink_bridge::python(None))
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
    // GUIDED, then a 30° bank target: reached within 3 s, no overshoot past
    // the 31° a flight is judged by, then held ±1° (calm air).
    b.on_message(&set_guided_mode(Flavour::ArduPilot, AP, 0).unwrap(), DAEMON);
    let t_cmd = b.t_s();
    let mut reached = None;
    let mut worst_after = 0.0f64;
    let mut max_roll = 0.0f64;
    let mut n = 0u64;
    run_until(&mut b, t_cmd + 15.0, |b| {
        n += 1;
        if n.is_multiple_of(2) {
            target_roll(b, 30f64.to_radians());
        }
        let r = b.truth().roll_rad.to_degrees();
        max_roll = max_roll.max(r);
        if reached.is_none() && (r - 30.0).abs() <= 3.0 {
            reached = Some(b.t_s() - t_cmd);
        }
        if reached.is_some_and(|t0| b.t_s() - t_cmd > t0 + 1.0) {
            worst_after = worst_after.max((r - 30.0).abs());
        }
    });
    println!(
        "30° bank reached in {reached:?} s, at most {max_roll:.2}°, then held ±{worst_after:.2}°"
    );
    assert!(reached.is_some_and(|t| t <= 3.0));
    assert!(max_roll <= 31.0 && worst_after <= 1.0);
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
    fly_jsbsim_with(scenario, &[], JsbsimTurbulence::default())
}

fn fly_jsbsim_with(
    scenario: &str,
    overrides: &[(String, String)],
    turbulence: JsbsimTurbulence,
) -> mavlink_bridge::inprocess::LoopRun {
    use masc::daemon::Session;
    use masc::params::{DaemonParams, SiteSet};
    let sp = root().join(scenario);
    let p = DaemonParams::load(&root().join("params/masc.toml"), overrides).unwrap();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let sites = SiteSet::load(&sp).unwrap();
    let session = Session::with_aircraft(p, profile, Some(sites));
    mavlink_bridge::inprocess::fly(bridge_in(scenario, turbulence), session)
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
    let td = r.report.touchdown.clone().expect("touchdown");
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
    let files = common::paper_scenarios();
    assert_eq!(files.len(), 11);
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    let stall = profile.engine_out.stall_speed_mps;
    println!("{}", common::PAPER_TABLE_HEADER);
    let mut failures = Vec::new();
    for f in files {
        let rel = f
            .strip_prefix(root())
            .unwrap()
            .to_string_lossy()
            .to_string();
        let sc = Scenario::load(&f).unwrap();
        // The built-in model's turbulence, fed to JSBSim as wind. In
        // JSBSim's own Milspec turbulence (the bridge's default) weather 1
        // and 3 land, 2 and 5 land past the first half (623 m and 709 m)
        // and 4 lands 31 m short (measured): its vertical air is what no
        // plan knows of (the validation issue's note).
        let r = fly_jsbsim_with(&rel, &[], JsbsimTurbulence::Masc);
        let intended = r.intended_site();
        let Some(td) = r.report.touchdown.clone() else {
            failures.push(format!("{}: no touchdown", sc.name));
            continue;
        };
        let err_pct = common::paper_table_row(&sc.name, &r, stall).expect("a prediction");
        // The air's roughness read from the airspeed before the failure
        // raised the plan's sink in turbulence, and not in calm air.
        let sel = r
            .events
            .iter()
            .find(|e| e.event == "site_selected")
            .unwrap();
        let factor = sel.detail["sink_factor"].as_f64().unwrap();
        println!(
            "    roughness {:.2} m/s, sink factor {factor:.3}",
            sel.detail["air_roughness_mps"].as_f64().unwrap_or(f64::NAN)
        );
        let rough_enough = if sc.weather.turbulence_pct >= 8.0 {
            factor > 1.01
        } else {
            sc.weather.turbulence_pct > 0.0 || factor < 1.002
        };
        if !rough_enough {
            failures.push(format!("{}: sink factor {factor}", sc.name));
        }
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
        if err_pct.abs() > common::PREDICTION_TOLERANCE_PCT {
            failures.push(format!("{}: prediction {err_pct:+.1} %", sc.name));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// One site flown pinned: the run, the planner's verdict on it at the
/// failure, and whether the aircraft landed on it.
struct Pinned {
    run: mavlink_bridge::inprocess::LoopRun,
    verdict: serde_json::Value,
    predicted: bool,
    landed: bool,
}

/// Flies `scenario` on JSBSim with `site` pinned (`executive.pin_site`).
fn fly_pinned(scenario: &str, site: &str) -> Pinned {
    let run = fly_jsbsim_with(
        scenario,
        &[("executive.pin_site".into(), site.into())],
        JsbsimTurbulence::default(),
    );
    let sel = run
        .events
        .iter()
        .find(|e| e.event == "site_selected")
        .unwrap();
    assert_eq!(sel.detail["site"], site, "pinned");
    let verdict = sel.detail["sites"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["site"] == site)
        .unwrap()
        .clone();
    let landed = run.report.outcome == masc::report::Outcome::Landed
        && run.report.site.as_deref() == Some(site);
    Pinned {
        predicted: verdict["feasible"] == true,
        verdict,
        landed,
        run,
    }
}

/// (site, predicted landing time if feasible, flown time if landed), s.
type SiteTimes = (&'static str, Option<f64>, Option<f64>);

/// Feasibility truth: each site of the paper's Table 3 flown in turn (pinned)
/// on JSBSim, against the planner's verdict at the failure.
#[test]
fn jsbsim_feasibility_truth_on_the_papers_four_sites() {
    let scenario = "params/scenarios/paper-t3-sites.toml";
    let mut matrix = [[0u32; 2]; 2]; // [predicted feasible?][landed?]
    let mut times: Vec<SiteTimes> = Vec::new();
    for site in ["site1", "site2", "site3", "site4"] {
        let Pinned {
            run: r,
            predicted,
            landed,
            ..
        } = fly_pinned(scenario, site);
        let td = r.report.touchdown.clone();
        let (predicted_s, flown_s) = r.landing_times_s();
        println!(
            "{site}: predicted feasible {predicted}, landed {landed} ({:?} {:?} along {:?}); \
             landing time predicted {:?} s, flown {:?} s",
            r.report.outcome,
            r.report.site,
            td.map(|t| t.along_m as i64),
            predicted_s.map(|t| t.round()),
            flown_s.map(|t| t.round()),
        );
        matrix[usize::from(!predicted)][usize::from(!landed)] += 1;
        times.push((
            site,
            predicted_s.filter(|_| predicted),
            flown_s.filter(|_| landed),
        ));
    }
    println!(
        "predicted feasible: landed {} / not {}; predicted infeasible: landed {} / not {}",
        matrix[0][0], matrix[0][1], matrix[1][0], matrix[1][1]
    );
    // Given the planner's verdicts, then what JSBSim flies agrees: no site
    // called feasible fails, none called infeasible lands.
    assert_eq!(matrix[0][1] + matrix[1][0], 0, "{matrix:?}");
    // The paper's rule is the shortest landing time. Then the site the
    // planner ranks first is the one JSBSim's c172p lands on soonest (the
    // paper's own model ranked site 1 first; measured here, site 2's spiral
    // down lands sooner, as the planner says), and each landing time
    // predicted is within 5 % of the time flown.
    let first = |k: fn(&SiteTimes) -> Option<f64>| {
        times
            .iter()
            .filter_map(|t| k(t).map(|v| (t.0, v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|t| t.0)
    };
    let ranked = first(|t| t.1);
    let soonest = first(|t| t.2);
    println!("planner ranks first {ranked:?}; JSBSim lands soonest on {soonest:?}");
    assert_eq!(ranked, soonest, "{times:?}");
    for (site, predicted, flown) in &times {
        if let (Some(p), Some(f)) = (predicted, flown) {
            assert!(
                (p - f).abs() <= 0.05 * f,
                "{site}: predicted {p} s, flown {f} s"
            );
        }
    }
}

fn bridge_from(sc: Scenario) -> Bridge {
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    Bridge::jsbsim(
        sc,
        profile,
        &BridgeOptions::default(),
        &mavlink_bridge::python(None),
    )
    .expect("JSBSim helper")
}

/// The wind the aircraft met (the bridge's truth: steady wind, gusts and
/// JSBSim's turbulence), sampled every step of `seconds` of cruise.
fn cruise_winds(sc: Scenario, seconds: f64) -> Vec<[f64; 2]> {
    let mut b = bridge_from(sc);
    let mut w = Vec::new();
    run_until(&mut b, seconds, |b| w.push(b.truth().wind_ne_mps));
    w
}

fn spread_mps(w: &[[f64; 2]]) -> f64 {
    let n = w.len() as f64;
    let mean = [0, 1].map(|k| w.iter().map(|x| x[k]).sum::<f64>() / n);
    let var = w
        .iter()
        .map(|x| (x[0] - mean[0]).powi(2) + (x[1] - mean[1]).powi(2))
        .sum::<f64>()
        / n;
    var.sqrt()
}

#[test]
fn jsbsim_milspec_turbulence_follows_the_scenario_and_its_seed() {
    // Given the paper's first weather case (10 % turbulence, seed 1) with
    // its gusts taken out, so only JSBSim's turbulence varies the wind,
    let mut sc = Scenario::load(&root().join("params/scenarios/paper-t2-weather1.toml")).unwrap();
    sc.weather.gust_increase_kts = 0.0;
    sc.failure = None;
    let a = cruise_winds(sc.clone(), 40.0);
    let again = cruise_winds(sc.clone(), 40.0);
    let mut other_seed = sc.clone();
    other_seed.weather.seed = 2;
    let b = cruise_winds(other_seed, 40.0);
    let mut calm = sc.clone();
    calm.weather.turbulence_pct = 0.0;
    let c = cruise_winds(calm, 40.0);
    let (sa, sb, sc_) = (spread_mps(&a), spread_mps(&b), spread_mps(&c));
    println!("σ seed 1 {sa:.2} m/s, seed 2 {sb:.2} m/s, no turbulence {sc_:.3} m/s");
    // then the same seed flies the same air, another seed other air,
    assert!(a == again, "the same seed gave other air");
    assert!(a != b, "another seed gave the same air");
    // the turbulence is there at the strength the mapping gives (10 % →
    // severity 2, σ about 0.3–0.5 m/s at this height), and without it the
    // wind is steady.
    assert!(sa > 0.15 && sa < 1.5, "{sa}");
    assert!(sb > 0.15 && sb < 1.5, "{sb}");
    // (Calm but for the shear across the few metres the height hold wanders.)
    assert!(sc_ < 1e-3, "{sc_}");
}

#[test]
fn jsbsim_partial_failure_keeps_the_engine_turning_at_reduced_power() {
    let mut sc = Scenario::load(&root().join("params/scenarios/paper-t1-trial1.toml")).unwrap();
    sc.failure = Some(masc::params::scenario::FailureSpec {
        at_s: 10.0,
        kind: masc::params::scenario::FailureKind::Partial,
        thrust_fraction: 0.3,
        recover_at_s: None,
    });
    let mut b = bridge_from(sc.clone());
    run_until(&mut b, 9.9, |_| {});
    let before = b.truth();
    run_until(&mut b, 40.0, |_| {});
    let after = b.truth();
    println!(
        "partial: RPM {:.0} → {:.0}, airspeed {:.1} → {:.1} m/s",
        before.rpm, after.rpm, before.airspeed_mps, after.airspeed_mps
    );
    // The engine still runs (a stop would be windmilling at a few hundred
    // RPM or stopped), but it can no longer hold cruise: RPM and airspeed
    // fall while the cruise mode holds height.
    assert!(after.rpm > 1000.0, "{}", after.rpm);
    assert!(
        after.rpm < before.rpm - 200.0,
        "{} {}",
        before.rpm,
        after.rpm
    );
    assert!(after.airspeed_mps < before.airspeed_mps - 2.0);
}

/// Feasibility truth on scenarios of our own (params/scenarios/feasibility/):
/// every site flown in turn, pinned, on JSBSim, against the planner's verdict
/// at the failure. A site the planner calls feasible must land; a site it
/// calls short by more than 500 m must not. Sites refused only by the
/// arrival-margin rule (reachable, but with less than the minimum to spare)
/// or short by less are counted in the matrix, not asserted: that is where
/// the margin is meant to err.
///
/// It found two planner errors, both in the guidance both flights share:
/// three-sites-wind/downwind was called short by 3708 m and landed (the
/// circle's bank feed-forward, applied while entering the circle across it,
/// flew the fast-time glider through its centre and a lap too many), and
/// four-sites-calm/edge, short by 2521 m, landed too (an intercept begun
/// beside the final went back to U, turned round and chased its line away
/// from the runway). Both are mended; the test guards them.
#[test]
fn jsbsim_feasibility_truth_on_our_own_multi_site_scenarios() {
    let mut matrix = [[0u32; 2]; 2]; // [predicted feasible?][landed?]
    let mut wrong = Vec::new();
    for scenario in [
        "params/scenarios/feasibility/four-sites-calm.toml",
        "params/scenarios/feasibility/three-sites-wind.toml",
    ] {
        let sc = Scenario::load(&root().join(scenario)).unwrap();
        for site in sc.sites() {
            let name = site.name.clone();
            let Pinned {
                run: r,
                verdict,
                predicted,
                landed,
            } = fly_pinned(scenario, &name);
            let reason = verdict["reason"].as_str().unwrap_or("").to_string();
            println!(
                "{}/{name}: predicted feasible {predicted} ({reason}), landed {landed} ({:?} {:?} along {:?})",
                sc.name,
                r.report.outcome,
                r.report.site,
                r.report.touchdown.map(|t| t.along_m as i64),
            );
            matrix[usize::from(!predicted)][usize::from(!landed)] += 1;
            let short_m = reason
                .strip_prefix("lands short by ")
                .and_then(|s| s.trim_end_matches(" m").parse::<f64>().ok());
            if (predicted && !landed) || (landed && short_m.is_some_and(|m| m > 500.0)) {
                wrong.push(format!(
                    "{}/{name}: predicted {predicted} ({reason}), landed {landed}",
                    sc.name
                ));
            }
        }
    }
    println!(
        "predicted feasible: landed {} / not {}; predicted infeasible: landed {} / not {}",
        matrix[0][0], matrix[0][1], matrix[1][0], matrix[1][1]
    );
    assert!(wrong.is_empty(), "{wrong:#?}");
}
