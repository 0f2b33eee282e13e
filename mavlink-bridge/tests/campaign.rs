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
        summary.contains("**Safe**")
            && summary.contains("**Precise**")
            && summary.contains("Wilson"),
        "{summary}"
    );
    // Where the miss was made: the approach's energy against its path at
    // the final and where the S-turns stop, for the cases that flew them.
    assert!(summary.contains("**Where the miss was made**"), "{summary}");
    let flew_final = r
        .iter()
        .filter(|c| {
            c.final_energy_above_path_m.is_some() && c.short_final_energy_above_path_m.is_some()
        })
        .count();
    assert!(flew_final >= 4, "{flew_final} of 8 with both marks");
    // The verdicts agree with what was flown: precise implies safe, safe
    // implies contact on a runway.
    for c in &r {
        assert!(
            !c.precise || c.safe,
            "case {}: precise but not safe",
            c.index
        );
        assert!(
            !c.safe || c.site.is_some(),
            "case {}: safe off a runway",
            c.index
        );
        assert!(
            !c.safe || c.outcome == masc::report::Outcome::Landed,
            "case {}: safe but the airframe broke",
            c.index
        );
        assert_eq!(c.safe, c.why_not_safe.is_none());
        assert_eq!(c.precise, c.why_not_precise.is_none());
    }
    // Inside + outside the envelope is all the feasible cases, with their
    // safe and precise counts ("k/n = p %" cells).
    let feasible: Vec<_> = r.iter().filter(|c| c.any_feasible).collect();
    let cell = |l: &str, col: usize| -> (usize, usize) {
        let c = l.split('|').nth(col).unwrap().trim();
        let (k, rest) = c.split_once('/').unwrap();
        (
            k.parse().unwrap(),
            rest.split_whitespace().next().unwrap().parse().unwrap(),
        )
    };
    let row = |name: &str| {
        summary
            .lines()
            .find(|l| l.starts_with(&format!("| {name}")))
            .unwrap_or_else(|| panic!("{name}:\n{summary}"))
    };
    let safe = feasible.iter().filter(|c| c.safe).count();
    let precise = feasible.iter().filter(|c| c.precise).count();
    let (si, ni) = cell(row("feasible at the failure, inside"), 3);
    let (so, no) = cell(row("feasible at the failure, outside"), 3);
    assert_eq!((si + so, ni + no), (safe, feasible.len()), "{summary}");
    assert_eq!(cell(row("**all feasible"), 4), (precise, feasible.len()));
    // By weather: the turbulence rows share out all the feasible cases and
    // their safe landings, and so do the wind rows.
    for group in ["| turbulence", "| wind"] {
        let (k, n) = summary
            .lines()
            .filter(|l| l.starts_with(group) && l.contains('/'))
            .map(|l| cell(l, 3))
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        assert_eq!((k, n), (safe, feasible.len()), "{group}:\n{summary}");
    }
    assert!(
        summary.contains("**Why not safe**") && summary.contains("**Touchdown height error**"),
        "{summary}"
    );
    // results.json carries both verdicts, the contact bank and the ground wind.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for key in [
        "safe",
        "precise",
        "inside_envelope",
        "touchdown_bank_deg",
        "ground_tailwind_kts",
        "ground_crosswind_kts",
        "touchdown_height_error_m",
    ] {
        assert!(
            json[0].get(key).is_some(),
            "{key} missing from results.json"
        );
    }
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

#[test]
fn the_calibration_fitted_to_flights_is_their_safe_rate_made_monotone() {
    // Given flights at three shares, the middle one flying worse than the
    // lower (noise, or a model that ranks them wrong),
    let mut flights = Vec::new();
    let mut add = |share: f64, n: usize, safe: usize| {
        flights.extend((0..n).map(|i| (share, i < safe)));
    };
    add(0.25, 20, 12); // 60 %
    add(0.5, 20, 10); // 50 %
    add(0.75, 40, 38); // 95 %
                       // when the calibration is fitted,
    let fit = campaign::fit_calibration(&flights);
    let at = |s: f64| fit.iter().find(|p| (p.share - s).abs() < 1e-9).unwrap();
    // then each share maps to its flown rate shrunk by two pseudo-flights
    // towards itself, (0.75: (38 + 1.5) / 42 = 0.940),
    assert!((at(0.75).probability - 39.5 / 42.0).abs() < 1e-12);
    assert_eq!((at(0.75).cases, at(0.75).flown_safe), (40, 38));
    // the two that fall are pooled into one value (weighted: (12.5 + 11) / 44),
    let pooled = (12.0 + 0.5 + 10.0 + 1.0) / 44.0;
    assert!((at(0.25).probability - pooled).abs() < 1e-12);
    assert!((at(0.5).probability - pooled).abs() < 1e-12);
    // the ends no flight had are added (0 at 0, the top rate at 1),
    assert_eq!(fit.first().unwrap().share, 0.0);
    assert_eq!(fit.first().unwrap().probability, 0.0);
    assert_eq!(fit.last().unwrap().share, 1.0);
    assert_eq!(fit.last().unwrap().probability, at(0.75).probability);
    // and the daemon accepts what it prints.
    let text = campaign::calibration_text(&fit);
    let list = |key: &str| -> Vec<f64> {
        let line = text.lines().find(|l| l.starts_with(key)).unwrap();
        let inner = line.split_once('[').unwrap().1.trim_end_matches(']');
        inner
            .split(',')
            .map(|x| x.trim().parse().unwrap())
            .collect()
    };
    let c = masc::planner::calibration::Calibration::new(
        list("calibration_share"),
        list("calibration_probability"),
    )
    .expect("a valid calibration");
    assert!((c.probability(0.75) - at(0.75).probability).abs() < 1e-3);
    // A campaign's results.json is read back the same way (the share, or
    // the uncalibrated probability of a campaign flown before it was kept).
    let read = campaign::calibration_flights(
        r#"[{"predicted_sample_share": 0.5, "predicted_safe_probability": 0.61, "safe": true},
            {"predicted_safe_probability": 0.25, "safe": false},
            {"predicted_safe_probability": null, "safe": true}]"#,
    )
    .unwrap();
    assert_eq!(read, vec![(0.5, true), (0.25, false)]);
}
