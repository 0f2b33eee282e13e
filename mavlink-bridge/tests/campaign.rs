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
        params: root.join("params/masc.toml"),
        out_dir: out.clone(),
        only: Vec::new(),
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
    for f in ["touchdowns.svg", "prediction.svg", "results.json"] {
        assert!(out.join(f).metadata().unwrap().len() > 500, "{f}");
    }
}
