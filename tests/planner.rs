//! The planner and the closed loop on the paper's scenarios and on our own.

mod common;

use masc::guidance::Runway;
use masc::model::GliderState;
use masc::params::{AircraftProfile, Scenario};
use masc::planner::{Infeasible, Setup};
use masc::report::Outcome;

/// The scenario's aircraft flown with its own daemon parameters where the
/// project ships them (params/<aircraft>.toml), else params/masc.toml.
fn setup_for(scenario: &Scenario) -> (Setup, AircraftProfile) {
    let own = common::root()
        .join("params")
        .join(format!("{}.toml", scenario.aircraft));
    let p = if own.exists() {
        masc::params::DaemonParams::load_with_env(&own, &[], std::iter::empty()).unwrap()
    } else {
        common::params()
    };
    let profile = AircraftProfile::load(&p.profile_path(&scenario.aircraft)).unwrap();
    (
        Setup::engine_out(&p, &profile, scenario.origin.alt_m),
        profile,
    )
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(&common::root().join("params/scenarios").join(name)).unwrap()
}

/// `pattern` flown from `start` in the steady `wind`, known exactly, for up
/// to `max_s`, whole (none of the wind samples' early stops).
fn fly_whole_in(
    setup: &Setup,
    start: &GliderState,
    pattern: masc::planner::Pattern,
    wind: [f64; 2],
    max_s: f64,
) -> masc::planner::Flight {
    masc::planner::fly_pattern(
        setup,
        start,
        pattern,
        &mut |_| wind,
        &mut |_, _, _| masc::model::weather::WindSample {
            ne_mps: wind,
            up_mps: 0.0,
        },
        start.t_s + max_s,
        f64::INFINITY,
    )
}

/// A 1200 × 30 m runway 140 m up, `r_m` from `start` at bearing `a_rad`,
/// heading `heading_rad`.
fn runway_around(start: &GliderState, r_m: f64, a_rad: f64, heading_rad: f64) -> Runway {
    Runway {
        threshold_ne_m: nalgebra::Vector2::new(
            start.north_m + r_m * a_rad.cos(),
            start.east_m + r_m * a_rad.sin(),
        ),
        height_m: 140.0,
        heading_rad,
        length_m: 1200.0,
        width_m: 30.0,
    }
}

#[test]
fn paper_table_3_sites_one_and_two_reachable_three_and_four_not() {
    let sc = scenario("paper-t3-sites.toml");
    let (setup, _) = setup_for(&sc);
    let (_, plan) = masc::sim::plan_scenario(&setup, &sc);
    let by = |n: &str| plan.evaluations.iter().find(|e| e.site == n).unwrap();
    assert!(by("site1").feasible, "{:?}", by("site1").reason);
    assert!(by("site2").feasible, "{:?}", by("site2").reason);
    assert!(matches!(
        by("site3").infeasible,
        Some(Infeasible::LandsShort { .. })
    ));
    // Site 4 is ~26 km from 2765 m of height: L/D 9.4 reaches 26.0 km in still
    // air before any turn to line up, so this profile lands short of it.
    assert!(
        matches!(by("site4").infeasible, Some(Infeasible::LandsShort { .. })),
        "{:?}",
        by("site4").reason
    );
    // Both reachable sites take 10–11 minutes, dominated by the height to lose.
    for s in ["site1", "site2"] {
        let t = by(s).landing_time_s.unwrap();
        assert!((600.0..700.0).contains(&t), "{s}: {t} s");
    }
    // Why: both lose the same height, and site 2's flight spends more of
    // it in the spiral, which sinks faster than the straight glide.
    let phases = |s: &str| by(s).flight.phase_durations_s();
    for s in ["site1", "site2"] {
        let total: f64 = phases(s).iter().sum();
        let t = by(s).landing_time_s.unwrap();
        assert!(
            (total - t).abs() < 1e-6,
            "{s}: phases {total} s, landing {t} s"
        );
    }
    let ([cruise_1, loiter_1, ..], [cruise_2, loiter_2, ..]) = (phases("site1"), phases("site2"));
    assert!(
        loiter_2 > loiter_1 + 60.0 && cruise_2 < cruise_1 - 60.0,
        "site1 cruise {cruise_1} s loiter {loiter_1} s; site2 {cruise_2} s, {loiter_2} s"
    );
    let chosen = plan.chosen().unwrap();
    assert_eq!(
        chosen.site, "site2",
        "site2's spiral descends faster than site1's cruise: shortest time"
    );
}

#[test]
fn rough_air_sinks_faster_above_the_pattern_and_keeps_the_still_air_pattern() {
    // Given the paper's first trial planned in still air and in air that
    // raises the sink by 3 % (roughness 1.15 m/s on the c172p's 2.6 %/(m/s))
    let sc = scenario("paper-t1-trial1.toml");
    let (still, _) = setup_for(&sc);
    let rough = still.clone().in_rough_air(1.03);
    let (_, calm_plan) = masc::sim::plan_scenario(&still, &sc);
    let (_, rough_plan) = masc::sim::plan_scenario(&rough, &sc);
    let (c, r) = (calm_plan.chosen().unwrap(), rough_plan.chosen().unwrap());
    let (tc, tr) = (c.landing_time_s.unwrap(), r.landing_time_s.unwrap());
    let approach_s = |e: &masc::planner::SiteEvaluation| {
        let at = |ph| e.flight.phases.iter().find(|p| p.0 == ph).map(|p| p.1);
        e.flight.end_t_s - at(masc::guidance::Phase::Approach).unwrap()
    };
    // Then it lands 1.5–3.5 % sooner: in the spiral the aircraft loses its
    // height faster, leaves the circle on the same lap (the laps take the
    // same time) but lower, and flies a downwind leg that much shorter ...
    let sooner = 1.0 - tr / tc;
    assert!((0.015..0.035).contains(&sooner), "{tc} s → {tr} s");
    assert!(
        approach_s(r) < approach_s(c) - 5.0,
        "{} {}",
        approach_s(c),
        approach_s(r)
    );
    // ... on the still-air pattern: the same approach start.
    let start = |e: &masc::planner::SiteEvaluation| e.flight.geometry.approach_start_ne_m;
    assert!((start(c) - start(r)).norm() < 1e-9);
    // And nonsense factors are refused
    assert_eq!(
        still.clone().in_rough_air(f64::NAN).rough_air_sink_factor,
        1.0
    );
    assert_eq!(still.in_rough_air(-2.0).rough_air_sink_factor, 1.0);
}

#[test]
fn site_four_follows_the_glide_ratio() {
    // Given a better glider (L/D 11.5 instead of 9.4), then site 4 is reachable:
    // the verdict comes from the profile, not from the site.
    let sc = scenario("paper-t3-sites.toml");
    let (mut setup, _) = setup_for(&sc);
    let better = masc::model::Polar::new(35.0, 11.5, &[], &[]);
    setup.glider.polar = better;
    // The nominal glide only: the robustness check is another question.
    setup.min_safe_probability = 0.0;
    let (_, plan) = masc::sim::plan_scenario(&setup, &sc);
    let site4 = plan.evaluations.iter().find(|e| e.site == "site4").unwrap();
    assert!(site4.feasible, "{:?}", site4.reason);
    // And below, flown straight in, it lands short by less the better the
    // glide: the shortfall follows the glide ratio (1606, 1184, 539 m).
    let mut last_short_m = f64::INFINITY;
    for ld in [9.4, 9.6, 9.8] {
        setup.glider.polar = masc::model::Polar::new(35.0, ld, &[], &[]);
        let (_, plan) = masc::sim::plan_scenario(&setup, &sc);
        let site4 = plan.evaluations.iter().find(|e| e.site == "site4").unwrap();
        let Some(Infeasible::LandsShort { by_m }) = site4.infeasible else {
            panic!("L/D {ld}: {:?}", site4.reason);
        };
        assert!(by_m < last_short_m - 200.0, "L/D {ld}: short by {by_m} m");
        last_short_m = by_m;
    }
}

#[test]
fn sim_lands_every_scenario_on_its_site_within_the_criteria() {
    let dir = common::root().join("params/scenarios");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        // scenarios/executive/ needs the daemon's live re-planning, a pilot
        // or an engine restart: flown through the bridge (mavlink-bridge/tests).
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(files.len() >= 14);
    for f in files {
        let sc = Scenario::load(&f).unwrap();
        if sc.sites.is_empty() {
            // Rally points only: the daemon downloads them from the
            // autopilot in flight (flown through the bridge, closed_loop.rs).
            assert!(!sc.rally.is_empty(), "{}", sc.name);
            continue;
        }
        let (setup, profile) = setup_for(&sc);
        let run = masc::sim::simulate(&setup, &sc, &profile);
        let r = &run.report;
        let chosen = run.plan.chosen().map(|e| e.site.clone());
        assert_eq!(r.outcome, Outcome::Landed, "{}: {r:?}", sc.name);
        assert_eq!(r.site, chosen, "{}: landed where it planned", sc.name);
        let site = sc
            .sites()
            .into_iter()
            .find(|s| Some(&s.name) == r.site.as_ref())
            .unwrap();
        let td = r.touchdown.as_ref().unwrap();
        assert!(
            td.along_m >= 0.0 && td.along_m <= site.length_m / 2.0,
            "{}: first half: {td:?}",
            sc.name
        );
        assert!(
            td.cross_m.abs() <= site.width_m / 4.0,
            "{}: centreline: {td:?}",
            sc.name
        );
        assert!(
            td.heading_err_deg.abs() <= 5.0,
            "{}: heading: {td:?}",
            sc.name
        );
        assert!(td.sink_mps <= 2.5, "{}: sink: {td:?}", sc.name);
        assert!(
            r.max_bank_deg <= 30.0 + 1e-6,
            "{}: bank {}",
            sc.name,
            r.max_bank_deg
        );
        assert!(
            r.min_airspeed_mps >= 1.1 * profile.engine_out.stall_speed_mps,
            "{}: airspeed",
            sc.name
        );
    }
}

#[test]
fn the_footprint_surrounds_the_start_and_stretches_downwind() {
    let sc = scenario("paper-t1-trial1.toml");
    let (setup, _) = setup_for(&sc);
    let mut start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
    start.airspeed_mps = setup.glider.best_glide_mps;
    let calm = masc::planner::footprint(&setup, &start, [0.0, 0.0], 140.0, 36);
    let windy = masc::planner::footprint(&setup, &start, [0.0, 10.0], 140.0, 36);
    assert_eq!(calm.len(), 36);
    let reach = |pts: &[[f64; 2]]| {
        pts.iter()
            .map(|p| (p[0] - start.north_m).hypot(p[1] - start.east_m))
            .collect::<Vec<_>>()
    };
    let r = reach(&calm);
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    // 2860 m of height at L/D ≈ 9.4 (true airspeed, so the same in metres): ~26 km.
    assert!((22_000.0..28_000.0).contains(&mean), "mean reach {mean}");
    let east_reach = windy
        .iter()
        .map(|p| p[1] - start.east_m)
        .fold(f64::MIN, f64::max);
    let west_reach = windy
        .iter()
        .map(|p| start.east_m - p[1])
        .fold(f64::MIN, f64::max);
    assert!(
        east_reach > west_reach + 5_000.0,
        "a 10 m/s wind to the east stretches it east"
    );
}

#[test]
fn the_planner_step_converges() {
    // Given the same site flown at the planner's step (0.1 s, coarse 0.4 s
    // high up) and at a quarter of it, then the predictions agree.
    let sc = scenario("paper-t1-trial1.toml");
    let (coarse, _) = setup_for(&sc);
    let mut fine = coarse.clone();
    fine.step_s = coarse.step_s / 4.0;
    let (_, a) = masc::sim::plan_scenario(&coarse, &sc);
    let (_, b) = masc::sim::plan_scenario(&fine, &sc);
    let (a, b) = (&a.evaluations[0], &b.evaluations[0]);
    let (ta, tb) = (a.landing_time_s.unwrap(), b.landing_time_s.unwrap());
    assert!((ta - tb).abs() / tb < 0.01, "landing time {ta} vs {tb}");
    let (da, db) = (a.touchdown.unwrap(), b.touchdown.unwrap());
    assert!(
        (da.along_m - db.along_m).abs() < 40.0,
        "touchdown {} vs {}",
        da.along_m,
        db.along_m
    );
    assert!((da.cross_m - db.cross_m).abs() < 5.0);
}

#[test]
fn wind_samples_at_their_coarser_step_agree_with_the_planner_step() {
    let mut agree = 0;
    let mut total = 0;
    for name in [
        "paper-t3-sites.toml",
        "paper-t1-trial2.toml",
        "paper-t1-trial5.toml",
        "paper-t2-weather1.toml",
    ] {
        let sc = scenario(name);
        let (mut setup, _) = setup_for(&sc);
        // Wind samples count a touchdown anywhere on the runway (as
        // evaluate does); the usable part is the nominal flight's test.
        setup.touchdown_max_frac = 1.0;
        let mut sampler = setup.clone();
        sampler.step_s *= masc::planner::SAMPLE_STEP_FACTOR;
        let weather = masc::model::weather::WindField::new(
            &sc.weather,
            sc.initial.height_m,
            sc.terrain.height_m,
        );
        let start = masc::sim::state_at_failure(&sc, &weather);
        for c in masc::sim::candidates(&sc) {
            for w in masc::planner::wind_samples(weather.mean_ne_mps(start.height_m), 16) {
                let lands = |s: &Setup| {
                    let f =
                        masc::planner::fly_steady(s, &start, c.runway, w, 1800.0, f64::INFINITY);
                    masc::planner::judge(s, &f, &c.runway).is_none()
                };
                total += 1;
                if lands(&setup) == lands(&sampler) {
                    agree += 1;
                }
            }
        }
    }
    println!("wind samples: {agree} of {total} agree with the planner step");
    assert!(
        agree as f64 >= 0.9 * total as f64,
        "{agree} of {total} agree"
    );
}

#[test]
fn the_reach_bound_never_prunes_a_site_that_can_be_reached() {
    let sc = scenario("paper-t1-trial1.toml");
    let (setup, _) = setup_for(&sc);
    let start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
    let mut pruned = 0;
    for i in 0..60 {
        let a = i as f64 * 2.399_963;
        let runway = runway_around(&start, 15_000.0 + 400.0 * i as f64, a, a);
        for w in [[0.0, 0.0], [8.0 * a.cos(), 8.0 * a.sin()], [-8.0, 3.0]] {
            if masc::planner::beyond_reach(&setup, &start, w, &runway) {
                pruned += 1;
                let f = masc::planner::fly_steady(&setup, &start, runway, w, 1800.0, f64::INFINITY);
                assert!(
                    masc::planner::judge(&setup, &f, &runway).is_some(),
                    "pruned but reachable: {runway:?} in {w:?}"
                );
            }
        }
    }
    assert!(pruned > 10, "the bound does prune far sites: {pruned}");
}

#[test]
fn sim_draws_an_svg_with_every_site() {
    let sc = scenario("paper-t3-sites.toml");
    let (setup, profile) = setup_for(&sc);
    let run = masc::sim::simulate(&setup, &sc, &profile);
    let path = std::env::temp_dir().join(format!("masc-plot-{}.svg", std::process::id()));
    masc::plot::draw(&path, &sc, &setup, &(&run).into()).expect("drawn");
    let svg = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(svg.starts_with("<svg"));
    for site in [
        "site1",
        "site2",
        "site3",
        "site4",
        "reachable footprint",
        "height against distance to go",
    ] {
        assert!(svg.contains(site), "{site} missing from the plot");
    }
}

/// paper-t1-trial1 with its site turned to face a strong tailwind, once as
/// a one-way strip and once landable both ways.
fn tailwind_case(reciprocal: bool) -> Scenario {
    let text =
        std::fs::read_to_string(common::root().join("params/scenarios/paper-t1-trial1.toml"))
            .unwrap();
    let dir = std::env::temp_dir().join(format!("masc-recip-{}-{reciprocal}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut sc: String = text
        .lines()
        .filter(|l| !l.starts_with("[weather]"))
        .map(|l| format!("{l}\n"))
        .collect();
    sc = sc.replace("runway_heading_deg = 24.17", "runway_heading_deg = 204.17");
    if reciprocal {
        sc = sc.replace("[[site]]\n", "[[site]]\nreciprocal = true\n");
    }
    // 15 kt from the south-west: a tailwind landing toward 204°.
    sc.push_str("\n[weather]\nwind_from_deg = 204.0\nwind_speed_kts = 15.0\n");
    let f = dir.join("tailwind.toml");
    std::fs::write(&f, sc).unwrap();
    Scenario::load(&f).unwrap()
}

#[test]
fn a_strip_landable_both_ways_is_landed_into_the_wind() {
    // Given a strip pointed into a 15 kt tailwind,
    let one_way = tailwind_case(false);
    let both = tailwind_case(true);
    let (setup, profile) = setup_for(&both);
    // when it may also be landed the other way,
    let (_, plan) = masc::sim::plan_scenario(&setup, &both);
    let names: Vec<&str> = plan.evaluations.iter().map(|e| e.site.as_str()).collect();
    assert_eq!(names, ["site1", "site1 (reverse)"]);
    // then the planner weighs both and the flight lands the way it chose,
    // judged against that direction's threshold.
    let chosen = plan.chosen().expect("a feasible direction").site.clone();
    assert_eq!(chosen, "site1 (reverse)", "into the wind");
    let run = masc::sim::simulate(&setup, &both, &profile);
    assert_eq!(run.report.outcome, Outcome::Landed, "{:?}", run.report);
    assert_eq!(run.report.site.as_deref(), Some(chosen.as_str()));
    let td = run.report.touchdown.unwrap();
    assert!(td.heading_err_deg.abs() < 10.0, "{td:?}");
    assert!((0.0..=600.0).contains(&td.along_m), "{td:?}");
    // and the one-way strip has only its own direction.
    let (_, plan) = masc::sim::plan_scenario(&setup, &one_way);
    assert_eq!(plan.evaluations.len(), 1);
    println!(
        "one way: {:?}; both ways chose {chosen}, landed {:.0} m along",
        plan.evaluations[0].reason, td.along_m
    );
}

#[test]
fn a_touchdown_beyond_the_usable_part_of_the_runway_is_not_a_landing() {
    let sc = scenario("paper-t1-trial1.toml");
    let (mut setup, _) = setup_for(&sc);
    let (_, plan) = masc::sim::plan_scenario(&setup, &sc);
    let along = plan.evaluations[0].touchdown.unwrap().along_m;
    assert!(plan.evaluations[0].feasible);
    // Given the same flight, when only a runway fraction short of its
    // touchdown counts as usable, then it is judged too long.
    setup.touchdown_max_frac = 0.9 * along / 1200.0;
    let (_, plan) = masc::sim::plan_scenario(&setup, &sc);
    assert!(
        matches!(
            plan.evaluations[0].infeasible,
            Some(Infeasible::OvershootsRunway { .. })
        ),
        "{:?}",
        plan.evaluations[0].reason
    );
}

#[test]
fn the_downwind_trim_brings_the_final_in_on_its_path_with_its_margin() {
    // Given trial 1's start and site, and a pattern placed in calm air but
    // flown in a 7 m/s wind along the runway or against it (the estimate of
    // the moment was wrong when the slopes were computed: the final begins
    // high in the tailwind, low in the headwind),
    let sc = scenario("paper-t1-trial1.toml");
    let (with_s_turns, _) = setup_for(&sc);
    let start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
    let runway = masc::sim::candidates(&sc)[0].runway;
    let along_wind = [
        7.0 * runway.heading_rad.cos(),
        7.0 * runway.heading_rad.sin(),
    ];
    let target_m = with_s_turns.guidance.touchdown_frac * runway.length_m;
    let mut without = with_s_turns.clone();
    without.guidance.s_turn_max_rad = 0.0;
    for (setup, s_turns) in [(&with_s_turns, true), (&without, false)] {
        for (wind, tail) in [
            (along_wind, true),
            ([-along_wind[0], -along_wind[1]], false),
        ] {
            let placed = masc::planner::Pattern::fresh(setup, &start, runway, [0.0, 0.0]);
            let untrimmed = fly_whole_in(setup, &start, placed.clone(), wind, 1800.0);
            // when the planner trims the downwind leg from its fast-time flight,
            let (trimmed_pattern, trimmed) =
                masc::planner::trimmed_flight(setup, &start, placed, wind);
            let miss = |f: &masc::planner::Flight| f.touchdown.unwrap().along_m - target_m;
            let excess = |f: &masc::planner::Flight| f.final_entry_excess_m.unwrap();
            let trim = trimmed_pattern.guidance.downwind_trim_m();
            println!(
                "S-turns {s_turns}, wind {wind:.1?}: final begins {:+.0} m → {:+.0} m off its path, touchdown {:+.0} m → {:+.0} m from the aimed point (trim {trim:+.0} m)",
                excess(&untrimmed),
                excess(&trimmed),
                miss(&untrimmed),
                miss(&trimmed),
            );
            if s_turns {
                // then with S-turns the final begins on its path, the
                // margin on board: the leg is longer where it would begin
                // high, shorter where it would begin low (turned in early),
                assert!(excess(&untrimmed).abs() > 20.0, "a case that needs a trim");
                assert!(excess(&trimmed).abs() < 5.0);
                assert_eq!(trim > 0.0, tail);
                // and the S-turns fly the margin off: a touchdown in the
                // runway's first half;
                let along = trimmed.touchdown.unwrap().along_m;
                assert!(
                    (0.0..=0.5 * runway.length_m).contains(&along),
                    "{along:.0} m"
                );
            } else if miss(&untrimmed) > 0.0 {
                // without them a long touchdown comes to the aimed point by
                // the trim (the surplus is flown off on a longer downwind leg),
                assert!(miss(&trimmed).abs() < 60.0);
            } else {
                // and a short one is not hidden by cutting the pattern
                // shorter: the planner reports it.
                assert_eq!(trim, 0.0);
                assert_eq!(miss(&trimmed), miss(&untrimmed));
            }
        }
    }
}

#[test]
fn the_trimmed_flight_is_the_flight_its_pattern_flies_from_the_start() {
    // The planner re-flies only the approach with another trim (the same
    // flight is resumed where the approach begins). Given trial 1 in a wind
    // the pattern was not placed in, when the returned pattern is flown
    // whole from the start, then it is the same flight, point for point.
    let sc = scenario("paper-t1-trial1.toml");
    let (setup, _) = setup_for(&sc);
    let start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
    let runway = masc::sim::candidates(&sc)[0].runway;
    let wind = [
        7.0 * runway.heading_rad.cos(),
        7.0 * runway.heading_rad.sin(),
    ];
    let placed = masc::planner::Pattern::fresh(&setup, &start, runway, [0.0, 0.0]);
    let (pattern, trimmed) = masc::planner::trimmed_flight(&setup, &start, placed, wind);
    assert!(pattern.guidance.downwind_trim_m() > 0.0, "a trimmed case");
    let whole = masc::planner::fly_pattern(
        &setup,
        &start,
        pattern,
        &mut |_| wind,
        &mut |_, _, _| masc::model::weather::WindSample {
            ne_mps: wind,
            up_mps: 0.0,
        },
        start.t_s + setup.max_glide_time_s,
        setup.record_every_s,
    );
    assert_eq!(whole.touchdown, trimmed.touchdown);
    assert_eq!(whole.track, trimmed.track);
    assert_eq!(whole.phases, trimmed.phases);
    assert_eq!(whole.max_bank_rad, trimmed.max_bank_rad);
}

#[test]
fn a_wind_sample_that_stops_early_is_counted_as_its_whole_flight() {
    // Given sites 2–27 km around the paper's trial 1 start in a 6 m/s wind,
    // each evaluated with 32 samples of wind and of vertical air on the
    // base and final (σ 0.8 m/s), which stop once the site is out of reach
    // or the envelope is left,
    let sc = scenario("paper-t1-trial1.toml");
    let (mut setup, _) = setup_for(&sc);
    setup.wind_samples = 32;
    setup.vertical_air_sigma_mps = 0.8;
    let start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
    let wind = [-5.5, -2.4];
    let mut sampler = setup.clone();
    sampler.step_s *= masc::planner::SAMPLE_STEP_FACTOR;
    let ups: Vec<f64> = masc::planner::vertical_air_samples(0.8, 32).collect();
    let mut partial = 0;
    for i in 0..24 {
        let a = i as f64 * 2.399_963;
        let heading = (i as f64 * 1.1) % std::f64::consts::TAU;
        let c = masc::planner::Candidate {
            name: format!("s{i}"),
            runway: runway_around(&start, 2_000.0 + 1_100.0 * i as f64, a, heading),
            cost_s: 0.0,
        };
        let e = masc::planner::evaluate(&setup, &start, wind, &c);
        // when every sample is flown whole with the evaluated pattern and
        // judged as a safe landing,
        let fresh = masc::planner::Pattern::fresh(&setup, &start, c.runway, wind);
        let (pattern, _) = masc::planner::trimmed_flight(&setup, &start, fresh, wind);
        let top_m = pattern.guidance.geometry.cutoff_height_m;
        let mut lands = 0;
        for (w, up) in masc::planner::wind_samples(wind, 32).zip(ups.iter().copied()) {
            let f = masc::planner::fly_pattern(
                &sampler,
                &start,
                pattern.clone(),
                &mut |_| w,
                &mut |_, h, _| masc::model::weather::WindSample {
                    ne_mps: w,
                    up_mps: if h <= top_m { up } else { 0.0 },
                },
                start.t_s + setup.max_glide_time_s,
                f64::INFINITY,
            );
            if masc::planner::lands_safely(&sampler, &f, &c.runway) {
                lands += 1;
            }
        }
        // then the share that lands is the evaluation's sample share, and
        // its probability that share through the calibration.
        let p = e.sample_safe_share.unwrap();
        assert_eq!(
            e.safe_probability,
            Some(setup.calibration.probability(p)),
            "{}",
            c.name
        );
        assert_eq!(
            lands as f64 / 32.0,
            p,
            "{}: {lands} of 32 land whole",
            c.name
        );
        partial += usize::from(p > 0.0 && p < 1.0);
    }
    // The early stops were exercised on sites that split their samples.
    assert!(partial >= 3, "{partial} sites with a split verdict");
}

#[test]
fn the_vertical_air_samples_are_normal_quantiles_that_lower_the_probability() {
    // The samples' vertical air: zero mean, the σ asked for, none in still air.
    let ups: Vec<f64> = masc::planner::vertical_air_samples(1.0, 243).collect();
    let mean = ups.iter().sum::<f64>() / 243.0;
    let sd = (ups.iter().map(|u| (u - mean).powi(2)).sum::<f64>() / 242.0).sqrt();
    assert!(mean.abs() < 0.01 && (sd - 1.0).abs() < 0.05, "{mean} {sd}");
    assert!(masc::planner::vertical_air_samples(0.0, 8).all(|u| u == 0.0));
    // Given a site the still-air samples all land on, when the samples
    // meet rough air's vertical motion on the base and final, then fewer of
    // them land: the probability reflects the air.
    let sc = scenario("paper-t1-trial1.toml");
    let (mut setup, _) = setup_for(&sc);
    setup.wind_samples = 16;
    let (_, calm) = masc::sim::plan_scenario(&setup, &sc);
    let p_calm = calm.evaluations[0].sample_safe_share.unwrap();
    setup.vertical_air_sigma_mps = 2.0;
    let (_, rough) = masc::sim::plan_scenario(&setup, &sc);
    let p_rough = rough.evaluations[0].sample_safe_share.unwrap();
    println!(
        "{}: p_safe {p_calm} in still air, {p_rough} at σ 2 m/s",
        calm.evaluations[0].site
    );
    assert_eq!(p_calm, 1.0);
    assert!(p_rough < p_calm);
}

#[test]
fn the_ranking_weighs_the_runway_wind_as_a_pilot_does() {
    // Given the strip landable both ways in 15 kt along it (site1 lands
    // with it behind, the reverse into it), both feasible,
    let both = tailwind_case(true);
    let (setup, _) = setup_for(&both);
    let (_, plan) = masc::sim::plan_scenario(&setup, &both);
    let mut e = plan.evaluations.clone();
    assert!(e.iter().all(|e| e.feasible), "{e:?}");
    assert!((e[0].tailwind_kts - 15.0).abs() < 0.5 && (e[1].tailwind_kts + 15.0).abs() < 0.5);
    assert!(!e[0].within_wind_limits && e[1].within_wind_limits);
    let said = |t: f64, c: f64| setup.runway_wind.beyond_limits(t, c);
    assert_eq!(
        said(e[0].tailwind_kts, e[0].crosswind_kts).as_deref(),
        Some(
            format!(
                "tailwind {:.1} kt beyond the 10 kt limit",
                e[0].tailwind_kts
            )
            .as_str()
        )
    );
    assert_eq!(said(e[1].tailwind_kts, e[1].crosswind_kts), None);
    assert_eq!(
        said(12.0, 20.0).as_deref(),
        Some("tailwind 12.0 kt beyond the 10 kt limit, crosswind 20.0 kt beyond the 15 kt limit")
    );
    assert_eq!(said(-3.0, 14.9), None);
    assert!(
        said(f64::NAN, 0.0).is_some(),
        "an unknown wind is not within the limits"
    );
    let rank = |e: &[masc::planner::SiteEvaluation]| {
        masc::planner::rank(&setup, e, &[], |_| true).map(|i| e[i].site.clone())
    };
    // when the downwind direction lands 60 s sooner, it is still into the wind;
    e[0].landing_time_s = Some(600.0);
    e[1].landing_time_s = Some(660.0);
    assert_eq!(rank(&e).as_deref(), Some("site1 (reverse)"));
    // within the limits both ways (8 kt along), the weights alone decide:
    // 8 kt of headwind against 8 of tailwind outweighs 60 s,
    e[0].tailwind_kts = 8.0;
    e[1].tailwind_kts = -8.0;
    e[0].within_wind_limits = true;
    e[1].within_wind_limits = true;
    assert_eq!(rank(&e).as_deref(), Some("site1 (reverse)"));
    // but not 300 s (8 s/kt × 16 kt = 128 s);
    e[1].landing_time_s = Some(900.0);
    assert_eq!(rank(&e).as_deref(), Some("site1"));
    e[1].landing_time_s = Some(660.0);
    // a runway beyond the crosswind limit loses to one within it, however
    // much sooner it lands;
    e[0].tailwind_kts = 0.0;
    e[0].crosswind_kts = 20.0;
    e[0].within_wind_limits = false;
    e[1].tailwind_kts = 0.0;
    e[1].crosswind_kts = 5.0;
    e[1].within_wind_limits = true;
    e[0].landing_time_s = Some(300.0);
    assert_eq!(rank(&e).as_deref(), Some("site1 (reverse)"));
    // and when no feasible runway is within the limits, the best beyond
    // them is still taken (a landing beats none).
    e[1].within_wind_limits = false;
    assert_eq!(rank(&e).as_deref(), Some("site1"));
    e[0].feasible = false;
    assert_eq!(rank(&e).as_deref(), Some("site1 (reverse)"));
}

/// A 1200 × 30 m runway at the origin, heading north, at sea level.
fn northbound_runway() -> Runway {
    Runway {
        threshold_ne_m: nalgebra::Vector2::new(0.0, 0.0),
        height_m: 0.0,
        heading_rad: 0.0,
        length_m: 1200.0,
        width_m: 30.0,
    }
}

/// Trial 1's aircraft 5 km out on the extended centreline of a 1200 m
/// runway at the origin (heading north), `above_m` above its glide path.
fn straight_in_high(setup: &Setup, above_m: f64) -> (GliderState, Runway) {
    let runway = northbound_runway();
    let g = &setup.glider;
    let path_m = 5_000.0 * g.sink_eas_mps(g.best_glide_mps, 0.0) / g.best_glide_mps;
    let start = GliderState {
        t_s: 0.0,
        north_m: -5_000.0,
        east_m: 0.0,
        height_m: path_m + above_m,
        heading_rad: 0.0,
        bank_rad: 0.0,
        airspeed_mps: g.best_glide_mps,
        climb_mps: -3.7,
        vel_ne_mps: [g.best_glide_mps, 0.0],
    };
    (start, runway)
}

#[test]
fn a_straight_in_with_surplus_is_flown_as_one_with_s_turns_and_lands_in_the_first_half() {
    // Given the aircraft 5 km out on the extended centreline, 150 m above
    // its glide path in still air (a surplus just over a lap's loss),
    let sc = scenario("paper-t1-trial1.toml");
    let (setup, _) = setup_for(&sc);
    let (start, runway) = straight_in_high(&setup, 150.0);
    let along = |s: &Setup| {
        let c = masc::planner::Candidate {
            name: "rwy".into(),
            runway,
            cost_s: 0.0,
        };
        masc::planner::evaluate(s, &start, [0.0, 0.0], &c)
    };
    // when it is planned and flown with S-turns allowed,
    let e = along(&setup);
    let td = e.touchdown.expect("lands");
    let max_cross_m = e
        .flight
        .track
        .iter()
        .map(|p| p.east_m.abs())
        .fold(0.0, f64::max);
    println!(
        "S-turns: {:?} along {:.0} m, cross {:.1} m, widest {max_cross_m:.0} m off the centreline, feasible {} ({:?})",
        e.flight.phases, td.along_m, td.cross_m, e.feasible, e.reason
    );
    // then it is flown as a straight-in, the surplus flown off in S-turns
    // beside the centreline, and it touches down in the runway's first
    // half, on the centreline, aligned;
    assert!(max_cross_m > 50.0, "it weaved");
    assert!(td.along_m > 0.0 && td.along_m < 0.5 * runway.length_m);
    assert!(td.cross_m.abs() < 7.5 && td.heading_err_rad.abs() < 5f64.to_radians());
    assert!(e.feasible, "{:?}", e.reason);
    // Without S-turns (`guidance.s_turn_max_deg = 0`) there is no
    // straight-in: the aircraft flies to the circle beside the final's
    // start, turns away from the runway there and cuts back: short.
    let mut straight = setup.clone();
    straight.guidance.s_turn_max_rad = 0.0;
    let e0 = along(&straight);
    println!("without: {:?} ({:?})", e0.flight.phases, e0.reason);
    assert!(!e0.feasible);
}

#[test]
fn rising_air_on_the_final_is_flown_off_in_wider_s_turns_and_lands_on_the_runway() {
    // Given the aircraft 5 km out on the extended centreline, 150 m above
    // its glide path in still air (a surplus the usual S-turns fly off), and
    // air rising at 1.5 m/s over the final until the S-turns stop (none
    // after: nothing flies that off; its sink is 3.7 m/s),
    let sc = scenario("paper-t1-trial1.toml");
    let (setup, _) = setup_for(&sc);
    let (start, runway) = straight_in_high(&setup, 150.0);
    let fly = |s: &Setup, up_mps: f64| {
        let pattern = masc::planner::Pattern::fresh(s, &start, runway, [0.0, 0.0]);
        let g = pattern.guidance.geometry;
        let stop_m = g.contact_height_m + g.final_path_height_m(g.short_final_m);
        masc::planner::fly_pattern(
            s,
            &start,
            pattern,
            &mut |_| [0.0, 0.0],
            &mut |_, h, _| masc::model::weather::WindSample {
                ne_mps: [0.0, 0.0],
                up_mps: if h > stop_m { up_mps } else { 0.0 },
            },
            start.t_s + 1800.0,
            1.0,
        )
    };
    let mut usual = setup.clone();
    usual.guidance.s_turn_wide_max_rad = 0.0;
    let touchdown = |s: &Setup, up_mps: f64| {
        let f = fly(s, up_mps);
        let widest_m = f.track.iter().map(|p| p.east_m.abs()).fold(0.0, f64::max);
        let td = f.touchdown.expect("lands");
        println!(
            "{up_mps} m/s, wide S-turns up to {:.0}°: along {:.0} m, cross {:.1} m, heading {:+.1}°, widest {widest_m:.0} m off the centreline",
            s.guidance.s_turn_wide_max_rad.to_degrees(),
            td.along_m,
            td.cross_m,
            td.heading_err_rad.to_degrees()
        );
        (td, widest_m)
    };
    // when it is flown with the wide S-turns (masc.toml's 85°),
    let (wide, wide_m) = touchdown(&setup, 1.5);
    let (narrow, narrow_m) = touchdown(&usual, 1.5);
    // then they cross the final further out and fly off what the air gave:
    // a touchdown on the runway, on the centreline, aligned;
    let radius_m = masc::planner::Pattern::fresh(&setup, &start, runway, [0.0, 0.0])
        .guidance
        .geometry
        .loiter_radius_m;
    assert!(
        wide_m > 1.2 * radius_m && wide_m > narrow_m,
        "{wide_m:.0} m against {narrow_m:.0} m (turn radius {radius_m:.0} m)"
    );
    assert!(
        wide.along_m > 0.0 && wide.along_m < runway.length_m,
        "{:.0} m",
        wide.along_m
    );
    assert!(wide.cross_m.abs() < 7.5 && wide.heading_err_rad.abs() < 5f64.to_radians());
    // weaving at 60° at most, it lands past the runway's end;
    assert!(narrow.along_m > runway.length_m, "{:.0} m", narrow.along_m);
    // and in still air the two fly the same (the usual S-turns hold the path).
    let (still_wide, _) = touchdown(&setup, 0.0);
    let (still_narrow, _) = touchdown(&usual, 0.0);
    assert_eq!(still_wide.along_m, still_narrow.along_m);
}

#[test]
fn in_still_air_the_margin_carried_past_the_s_turns_lands_at_the_target_not_beyond() {
    // Given the paper's trials, each planned in still air from its failure,
    // with the final's rough-air margin (S-turns fly it off, but not on the
    // short final after them: nothing does, and it is carried to the ground),
    for name in [
        "paper-t1-trial1.toml",
        "paper-t1-trial2.toml",
        "paper-t1-trial3.toml",
    ] {
        let sc = scenario(name);
        let (setup, _) = setup_for(&sc);
        let start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
        let runway = masc::sim::candidates(&sc)[0].runway;
        let placed = masc::planner::Pattern::fresh(&setup, &start, runway, [0.0, 0.0]);
        let geometry = placed.guidance.geometry;
        // when the planner flies the pattern, trimmed,
        let (_, flight) = masc::planner::trimmed_flight(&setup, &start, placed, [0.0, 0.0]);
        let target_m = setup.guidance.touchdown_frac * runway.length_m;
        let along = flight.touchdown.expect("lands").along_m;
        let (aim_m, _) = runway.along_cross(geometry.aim_ne_m);
        println!(
            "{name}: aim {aim_m:.0} m, target {target_m:.0} m, touchdown {along:.0} m; short final {:.0} m",
            geometry.short_final_m
        );
        // then the aim point lies short of the target by the flare's float
        // and the margin carried, and the touchdown comes between the aim
        // point and the target (within 60 m: the float is a model's), not
        // a margin's worth beyond it (the S-turns' last return to the
        // centreline flies off part of what was to be carried: trial 2
        // touches down 140 m short of the target, 90 m past the aim point).
        let carried_m = geometry.short_final_margin_frac * geometry.short_final_m;
        assert!(aim_m < target_m - carried_m, "{aim_m:.0} m");
        assert!(
            (aim_m..=target_m + 60.0).contains(&along),
            "{along:.0} m against {aim_m:.0}–{target_m:.0} m"
        );
    }
}

#[test]
fn the_ground_clearance_moves_the_contact_up_and_leaves_the_landing_where_it_was() {
    // Given trial 1 planned in still air with the c172p's ground clearance
    // (its reported position 1.3 m above its wheels) and with none,
    let sc = scenario("paper-t1-trial1.toml");
    let (with, _) = setup_for(&sc);
    assert!(with.glider.ground_clearance_m > 1.0);
    let mut without = with.clone();
    without.glider.ground_clearance_m = 0.0;
    let start = masc::sim::state_at_failure(&sc, &masc::model::weather::WindField::calm());
    let runway = masc::sim::candidates(&sc)[0].runway;
    let land = |setup: &Setup| {
        let placed = masc::planner::Pattern::fresh(setup, &start, runway, [0.0, 0.0]);
        let (_, flight) = masc::planner::trimmed_flight(setup, &start, placed, [0.0, 0.0]);
        flight.touchdown.expect("lands")
    };
    // when each is flown in fast time to contact,
    let (a, b) = (land(&with), land(&without));
    println!(
        "clearance: along {:.0} m, sink {:.2} m/s; none: along {:.0} m, sink {:.2} m/s",
        a.along_m, a.sink_mps, b.along_m, b.sink_mps
    );
    // then the wheels meet the runway where and as the flare planned it:
    // the flare and the contact both moved up by the clearance (had only
    // the flare, it would float the last 1.3 m at the touchdown sink, some
    // 90 m further; had only the contact, it would meet the runway 2 s
    // early at 1.0 m/s).
    assert!((a.along_m - b.along_m).abs() < 20.0);
    assert!((a.sink_mps - b.sink_mps).abs() < 0.1);
}

#[test]
fn height_the_air_gives_on_an_intercept_is_flown_off_on_a_final_joined_further_out() {
    // Given trial 1's aircraft 10 km south-east of a runway (north, at the
    // origin) with just the height a direct approach needs (too low for a
    // pattern: it intercepts the final's start U),
    let sc = scenario("paper-t1-trial1.toml");
    let (setup, _) = setup_for(&sc);
    let runway = northbound_runway();
    let g = &setup.glider;
    let mut start = GliderState {
        t_s: 0.0,
        north_m: -7000.0,
        east_m: 7000.0,
        height_m: 1500.0,
        heading_rad: -0.75 * std::f64::consts::PI,
        bank_rad: 0.0,
        airspeed_mps: g.best_glide_mps,
        climb_mps: -3.7,
        vel_ne_mps: [-0.7 * g.best_glide_mps, -0.7 * g.best_glide_mps],
    };
    let slope = g.sink_eas_mps(g.best_glide_mps, 0.0) / g.best_glide_mps;
    let mut u_out_m = 0.0;
    for _ in 0..3 {
        let geo = masc::guidance::LandingGeometry::new(
            runway,
            &start,
            [0.0, 0.0],
            &setup.glider,
            &setup.guidance,
        );
        start.height_m = geo.height_needed_direct(start.pos_ne_m(), slope) - 5.0;
        u_out_m = -geo.approach_start_ne_m.x;
    }
    // when the air rises 1 m/s under it while it is above 600 m, and
    // nothing after (the estimate says still air),
    let rising = |_t: f64, h: f64, _dt: f64| masc::model::weather::WindSample {
        ne_mps: [0.0, 0.0],
        up_mps: if h > 600.0 { 1.0 } else { 0.0 },
    };
    let pattern = masc::planner::Pattern::fresh(&setup, &start, runway, [0.0, 0.0]);
    let f = masc::planner::fly_pattern(
        &setup,
        &start,
        pattern,
        &mut |_| [0.0, 0.0],
        &mut { rising },
        start.t_s + 1200.0,
        1.0,
    );
    let td = f.touchdown.expect("lands");
    let phases: Vec<_> = f.phases.iter().map(|p| p.0).collect();
    // The farthest out on the extended centreline the aircraft was.
    let farthest_out_m = f
        .track
        .iter()
        .filter(|p| p.east_m.abs() < 100.0)
        .map(|p| -p.north_m)
        .fold(0.0, f64::max);
    println!(
        "from {:.0} m: {phases:?}, out to {farthest_out_m:.0} m (U {u_out_m:.0} m), along {:.0} m, cross {:.1} m",
        start.height_m, td.along_m, td.cross_m
    );
    // then it intercepts (no pattern), joins the final further out than
    // U, and touches down in the runway's first half, on the centreline.
    // Joined at U, the 200 m the air gave were more than the final's
    // S-turns fly off.
    assert!(
        !phases.contains(&masc::guidance::Phase::Loiter),
        "{phases:?}"
    );
    assert!(
        farthest_out_m > u_out_m + 500.0,
        "{farthest_out_m} against U {u_out_m}"
    );
    assert!(
        td.along_m > 0.0 && td.along_m < 0.5 * runway.length_m,
        "{}",
        td.along_m
    );
    assert!(td.cross_m.abs() < 7.5);
}
