//! Planner benchmarks: one 10-minute trajectory, 100 sites, 100 sites × 32
//! wind samples. The paper took 3.083 s per 10-minute trajectory in MATLAB.
//!
//! Run: cargo bench --bench planner

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use masc::guidance::Runway;
use masc::model::GliderState;
use masc::params::{AircraftProfile, DaemonParams};
use masc::planner::{self, Candidate, Setup};
use nalgebra::Vector2;

fn setup(wind_samples: u32) -> Setup {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = DaemonParams::load_with_env(&root.join("params/masc.toml"), &[], std::iter::empty())
        .unwrap();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let mut s = Setup::engine_out(&p, &profile, 0.0);
    s.wind_samples = wind_samples;
    s
}

/// The paper's Table 1 trial 1 start: 3000 m, 9 km from site 1 — a 10–11
/// minute glide.
fn start() -> GliderState {
    GliderState {
        t_s: 0.0,
        north_m: 13163.0,
        east_m: -7164.9,
        height_m: 3000.0,
        heading_rad: 78.5f64.to_radians(),
        bank_rad: 0.0,
        airspeed_mps: 35.0,
        climb_mps: 0.0,
        vel_ne_mps: [7.0, 34.3],
    }
}

fn site1() -> Candidate {
    Candidate {
        name: "site1".into(),
        runway: Runway {
            threshold_ne_m: Vector2::new(21822.0, -9751.8),
            height_m: 140.0,
            heading_rad: 24.18f64.to_radians(),
            length_m: 1200.0,
            width_m: 30.0,
        },
        cost_s: 0.0,
    }
}

/// 100 sites on a spiral around the start, 2–40 km out, all headings.
fn hundred_sites() -> Vec<Candidate> {
    (0..100)
        .map(|i| {
            let a = i as f64 * 2.399_963; // golden angle
            let r = 2_000.0 + 380.0 * i as f64;
            Candidate {
                name: format!("s{i}"),
                runway: Runway {
                    threshold_ne_m: Vector2::new(13163.0 + r * a.cos(), -7164.9 + r * a.sin()),
                    height_m: 140.0,
                    heading_rad: (i as f64 * 1.1) % std::f64::consts::TAU,
                    length_m: 1200.0,
                    width_m: 30.0,
                },
                cost_s: 0.0,
            }
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let one = setup(1);
    let s = start();
    let wind = [-6.0, -2.0];
    let f = planner::evaluate(&one, &s, wind, &site1());
    assert!(f.feasible, "the benchmark trajectory lands: {:?}", f.reason);
    eprintln!(
        "one trajectory: {:.0} s of flight",
        f.landing_time_s.unwrap_or(0.0)
    );
    c.bench_function("one_10_minute_trajectory", |b| {
        b.iter(|| black_box(planner::evaluate(&one, &s, wind, &site1())))
    });

    let sites = hundred_sites();
    let mut g = c.benchmark_group("many");
    g.sample_size(10);
    g.bench_function("100_sites", |b| {
        b.iter(|| black_box(planner::plan(&one, &s, wind, &sites)))
    });
    let k32 = setup(32);
    g.bench_function("100_sites_x_32_winds", |b| {
        b.iter(|| black_box(planner::plan(&k32, &s, wind, &sites)))
    });
    g.finish();
}

criterion_group!(planner_benches, benches);
criterion_main!(planner_benches);
