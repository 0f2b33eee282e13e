//! Scenarios flown without a network: the planner's view of a scenario
//! (`masc plan`) and the closed loop on the built-in model (`masc sim`),
//! through the same guidance, control and planner modules the daemon uses.

use serde::Serialize;

use crate::guidance::{Phase, Runway};
use crate::model::weather::WindField;
use crate::model::GliderState;
use crate::params::{AircraftProfile, Scenario};
use crate::planner::{self, Candidate, Flight, Plan, Setup, TrackPoint};
use crate::report::{judge_contact, Contact, Outcome, RunReport};
use crate::units::wrap_pi;

/// The scenario's runways in its own local frame.
pub fn candidates(scenario: &Scenario) -> Vec<Candidate> {
    let frame = scenario.frame();
    scenario
        .sites()
        .iter()
        .flat_map(|site| Candidate::all_from_site(site, &frame, Some(&frame)))
        .collect()
}

/// The state at the failure: the initial state flown straight and level with
/// the engine for `failure.at_s` (the bridge's cruise mode does the same);
/// a scenario without a failure is planned as if the engine stopped at once.
pub fn state_at_failure(scenario: &Scenario, weather: &WindField) -> GliderState {
    let i = &scenario.initial;
    let heading = wrap_pi(scenario.initial_heading_rad());
    let w = weather.mean_ne_mps(i.height_m);
    let t = scenario.failure_at_s().unwrap_or(0.0);
    // Level cruise: true airspeed at the start height; the wind drifts the track.
    let v_tas =
        crate::model::atmosphere::tas_from_eas(i.airspeed_mps, scenario.origin.alt_m + i.height_m);
    let vn = v_tas * heading.cos() + w[0];
    let ve = v_tas * heading.sin() + w[1];
    GliderState {
        t_s: t,
        north_m: i.north_m + vn * t,
        east_m: i.east_m + ve * t,
        height_m: i.height_m,
        heading_rad: heading,
        bank_rad: 0.0,
        airspeed_mps: i.airspeed_mps,
        climb_mps: 0.0,
        vel_ne_mps: [vn, ve],
    }
}

/// Plans every site of `scenario` from its state at the failure, in the
/// mean wind at that height (what a wind estimator would report).
pub fn plan_scenario(setup: &Setup, scenario: &Scenario) -> (GliderState, Plan) {
    let weather = weather_of(scenario);
    let start = state_at_failure(scenario, &weather);
    let plan = planner::plan(
        setup,
        &start,
        weather.mean_ne_mps(start.height_m),
        &candidates(scenario),
    );
    (start, plan)
}

fn weather_of(scenario: &Scenario) -> WindField {
    WindField::new(
        &scenario.weather,
        scenario.initial.height_m,
        scenario.terrain.height_m,
    )
}

/// A closed-loop run of a scenario.
#[derive(Debug, Clone, Serialize)]
pub struct SimRun {
    pub report: RunReport,
    /// The state at the failure, where the plan starts.
    #[serde(skip)]
    pub start: GliderState,
    #[serde(skip)]
    pub plan: Plan,
    #[serde(skip)]
    pub flight: Option<Flight>,
    /// Before the failure (cruise with the engine), for plots.
    #[serde(skip)]
    pub cruise: Vec<TrackPoint>,
}

/// Flies `scenario` closed-loop on the built-in model: cruise with the
/// engine until the failure, plan, then glide to the chosen site through the
/// scenario's weather (gusts, turbulence, shear) with the guidance reading the
/// mean wind at its height.
pub fn simulate(setup: &Setup, scenario: &Scenario, profile: &AircraftProfile) -> SimRun {
    let (start, plan) = plan_scenario(setup, scenario);
    let cruise = vec![
        TrackPoint {
            t_s: 0.0,
            north_m: scenario.initial.north_m,
            east_m: scenario.initial.east_m,
            height_m: scenario.initial.height_m,
            airspeed_mps: scenario.initial.airspeed_mps,
            bank_rad: 0.0,
            phase: Phase::Cruise,
        },
        TrackPoint {
            t_s: start.t_s,
            north_m: start.north_m,
            east_m: start.east_m,
            height_m: start.height_m,
            airspeed_mps: start.airspeed_mps,
            bank_rad: 0.0,
            phase: Phase::Cruise,
        },
    ];
    let runways: Vec<(String, Runway)> = candidates(scenario)
        .into_iter()
        .map(|c| (c.name, c.runway))
        .collect();
    let mut report = RunReport {
        scenario: scenario.name.clone(),
        backend: "masc-sim".into(),
        outcome: Outcome::Timeout,
        site: None,
        failure_t_s: Some(scenario.failure_at_s().unwrap_or(0.0)),
        touchdown: None,
        min_airspeed_mps: start.airspeed_mps,
        max_bank_deg: 0.0,
        max_pitch_deg: 0.0,
        min_pitch_deg: 0.0,
    };
    // With no feasible site, fly the best-margin one anyway: the aircraft
    // still has to come down somewhere (the executive issue refines this).
    let target = plan.chosen.or_else(|| {
        (0..plan.evaluations.len()).max_by(|&a, &b| {
            let m = |i: usize| {
                plan.evaluations[i]
                    .arrival_margin_m
                    .unwrap_or(f64::NEG_INFINITY)
            };
            m(a).total_cmp(&m(b))
        })
    });
    let Some(target) = target else {
        return SimRun {
            report,
            start,
            plan,
            flight: None,
            cruise,
        };
    };
    let runway = runways[target].1;
    let mut weather = weather_of(scenario);
    let estimator = weather_of(scenario);
    let flight = planner::fly_pattern(
        setup,
        &start,
        plan.evaluations[target].pattern(setup, &start),
        &mut |h| estimator.mean_ne_mps(h),
        &mut |t, h, dt| weather.sample(t, h, dt),
        scenario.duration_s,
        setup.record_every_s,
    );
    report.min_airspeed_mps = flight.min_airspeed_mps.min(start.airspeed_mps);
    report.max_bank_deg = flight.max_bank_rad.to_degrees();
    report.max_pitch_deg = flight.max_pitch_sp_rad.to_degrees();
    report.min_pitch_deg = flight.min_pitch_sp_rad.to_degrees();
    if let Some(td) = flight.touchdown {
        let contact = Contact {
            t_s: td.t_s,
            north_m: td.north_m,
            east_m: td.east_m,
            heading_rad: runway.heading_rad + td.heading_err_rad,
            sink_mps: td.sink_mps,
            airspeed_mps: td.airspeed_mps,
            bank_rad: td.bank_rad,
            // The point-mass model has no pitch state: the flare target stands in.
            pitch_rad: setup.control.flare_pitch_rad,
        };
        let (outcome, site, touchdown) = judge_contact(&contact, &runways, profile);
        report.outcome = outcome;
        report.site = site;
        report.touchdown = touchdown;
    }
    SimRun {
        report,
        start,
        plan,
        flight: Some(flight),
        cruise,
    }
}
