//! A small seeded campaign, as CI runs it: random scenarios flown closed
//! loop on the built-in plant, summarised. The full campaign is
//! `masc-campaign --n 200` (README).

use std::path::Path;

use mavlink_bridge::campaign::{self, Backend, CampaignArgs};

#[test]
fn a_seeded_campaign_flies_summarises_and_plots() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("masc-campaign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let args = CampaignArgs {
        n: 8,
        seed: 7,
        backend: Backend::Builtin,
        face: mavlink_bridge::FaceKind::ArduPlane,
        detection_only: false,
        params: root.join("params/masc.toml"),
        out_dir: out.clone(),
        only: Vec::new(),
        flight_logs: true,
    };
    let r = campaign::run(&args).expect("campaign");
    assert_eq!(r.len(), 8);
    // The same seed draws the same scenarios.
    let again = campaign::random_scenario(3, r[3].seed, "cessna172");
    assert_eq!(again, std::fs::read_to_string(&r[3].scenario_file).unwrap());
    // Every case: the failure was declared within 3 s, and a plan was made.
    for c in &r {
        let d = c.detection_s.expect("failure declared");
        assert!((0.0..3.0).contains(&d), "case {}: detection {d} s", c.index);
        assert!(c.intended.is_some(), "case {}: a site was chosen", c.index);
    }
    // Predictions of the flights that landed are within 5 % at the median.
    let mut errs: Vec<f64> = r
        .iter()
        .filter_map(|c| Some((100.0 * (c.flown_s? - c.predicted_s?) / c.predicted_s?).abs()))
        .collect();
    errs.sort_by(f64::total_cmp);
    assert!(!errs.is_empty() && errs[errs.len() / 2] <= 5.0, "{errs:?}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("**Success**") && summary.contains("Wilson"),
        "{summary}"
    );
    // By weather: the turbulence rows and the wind rows each share out all
    // the cases with a feasible site and all their successes.
    let feasible: Vec<_> = r.iter().filter(|c| c.any_feasible).collect();
    let ok = feasible.iter().filter(|c| c.success).count();
    for group in ["| turbulence", "| wind"] {
        let (k, n) = summary
            .lines()
            .filter(|l| l.starts_with(group))
            .map(|l| {
                let cell = l.split('|').nth(2).unwrap().trim();
                let (k, n) = cell.split_once('/').unwrap();
                (k.parse::<usize>().unwrap(), n.parse::<usize>().unwrap())
            })
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        assert_eq!((k, n), (ok, feasible.len()), "{group}:\n{summary}");
    }
    assert!(summary.contains("**Why the others failed**"), "{summary}");
    for f in ["touchdowns.svg", "prediction.svg", "results.json"] {
        assert!(out.join(f).metadata().unwrap().len() > 500, "{f}");
    }
    // Each case's flight log: 10 Hz rows, and the largest bank it shows
    // after the failure is the one the case reports.
    for c in &r {
        let log = out.join(format!("logs/campaign-{:03}.csv", c.index));
        let text = std::fs::read_to_string(&log).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(mavlink_bridge::flightlog::CSV_HEADER));
        let failure_s = masc::params::Scenario::load(&c.scenario_file)
            .unwrap()
            .failure_at_s()
            .expect("every campaign case fails its engine");
        let roll = mavlink_bridge::flightlog::column("roll_deg").unwrap();
        let rows: Vec<Vec<f64>> = lines
            .map(|l| {
                l.split(',')
                    .map(|f| f.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        let dt = rows[11][0] - rows[10][0];
        assert!((dt - 0.1).abs() < 1e-6, "case {}: period {dt}", c.index);
        let max_bank = rows
            .iter()
            .filter(|r| r[0] > failure_s + 0.1)
            .map(|r| r[roll].abs())
            .fold(0.0, f64::max);
        assert!(
            (max_bank - c.max_bank_deg).abs() < 0.5,
            "case {}: log {max_bank}°, report {}°",
            c.index,
            c.max_bank_deg
        );
    }
}
