//! `masc sites --ourairports`: OurAirports' CSV files → a sites file that
//! `SiteSet::load` and `masc plan` take. The expected values are computed
//! here from the CSV numbers, independently of src/airports.rs: a local
//! flat-earth step with WGS-84's radii of curvature (good to millimetres over
//! the ≤ 1 km of a displaced threshold) instead of the module's ECEF tangent
//! plane.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use masc::params::{SitePosition, SiteSet};

const FT_M: f64 = 0.3048;
const WGS84_A_M: f64 = 6_378_137.0;
const WGS84_E2: f64 = 0.006_694_379_990_14;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn data(name: &str) -> PathBuf {
    root().join("tests/data/ourairports").join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("masc-ourairports-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn masc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_masc"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn sites_args<'a>(runways: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["sites", "--ourairports", runways];
    a.extend_from_slice(extra);
    a
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `masc sites` over the real excerpt and its airports, around `near`
/// within `radius_km`, written to the scratch file `name`: the run, the
/// file, and the sites it loads as.
fn real_sites(near: &str, radius_km: &str, name: &str) -> (Output, PathBuf, SiteSet) {
    let out = scratch(name);
    let o = masc(&sites_args(
        path_str(&data("runways.csv")),
        &[
            "--airports",
            path_str(&data("airports.csv")),
            "--near",
            near,
            "--radius-km",
            radius_km,
            "--out",
            path_str(&out),
        ],
    ));
    assert!(o.status.success(), "{}", stderr(&o));
    let set = SiteSet::load(&out).unwrap();
    (o, out, set)
}

/// Meridian and prime-vertical radii of curvature at a latitude, m.
fn radii_m(lat_deg: f64) -> (f64, f64) {
    let s2 = lat_deg.to_radians().sin().powi(2);
    let w = (1.0 - WGS84_E2 * s2).sqrt();
    (WGS84_A_M * (1.0 - WGS84_E2) / (w * w * w), WGS84_A_M / w)
}

/// North and east of `to` from `from`, m, in the local flat-earth approximation.
fn ne_m(from: (f64, f64), to: (f64, f64)) -> (f64, f64) {
    let (m, n) = radii_m(from.0);
    (
        (to.0 - from.0).to_radians() * m,
        (to.1 - from.1).to_radians() * n * from.0.to_radians().cos(),
    )
}

/// The point `d_m` from `p` along true `heading_deg`.
fn step(p: (f64, f64), heading_deg: f64, d_m: f64) -> (f64, f64) {
    let (m, n) = radii_m(p.0);
    let h = heading_deg.to_radians();
    (
        p.0 + (d_m * h.cos() / m).to_degrees(),
        p.1 + (d_m * h.sin() / (n * p.0.to_radians().cos())).to_degrees(),
    )
}

fn bearing_deg(from: (f64, f64), to: (f64, f64)) -> f64 {
    let (n, e) = ne_m(from, to);
    e.atan2(n).to_degrees().rem_euclid(360.0)
}

fn haversine_m(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (p1, p2) = (a.0.to_radians(), b.0.to_radians());
    let h = ((p2 - p1) / 2.0).sin().powi(2)
        + p1.cos() * p2.cos() * ((b.1 - a.1).to_radians() / 2.0).sin().powi(2);
    2.0 * 6_371_008.8 * h.sqrt().asin()
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    ((a - b + 180.0).rem_euclid(360.0) - 180.0).abs()
}

/// A runway end as the CSV row gives it.
struct ExpectedEnd {
    name: String,
    line: usize,
    threshold: (f64, f64),
    heading_deg: f64,
    length_m: f64,
    width_m: f64,
    alt_m: f64,
}

/// Reads the real excerpt naively (its rows have no commas inside quotes)
/// and derives every runway end a site should come from, with the reasons
/// the others must be skipped for.
fn expected_ends(airport_elevation_ft: &[(&str, f64)]) -> Vec<ExpectedEnd> {
    let text = std::fs::read_to_string(data("runways.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').map(unquote).collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut out = Vec::new();
    for (i, row) in lines.enumerate() {
        let f: Vec<&str> = row.split(',').map(unquote).collect();
        assert_eq!(f.len(), header.len(), "line {}", i + 2);
        let num = |name: &str| f[col(name)].parse::<f64>().ok();
        let ident = f[col("airport_ident")];
        // KEZS: water; KJST 10/28: closed; KSP: no surface; KLGA H1: no coordinates.
        if f[col("surface")] == "WATER" || f[col("closed")] == "1" || f[col("surface")].is_empty() {
            continue;
        }
        for (this, other) in [("le", "he"), ("he", "le")] {
            let pos = |end: &str| {
                num(&format!("{end}_latitude_deg")).zip(num(&format!("{end}_longitude_deg")))
            };
            let Some(p) = pos(this) else { continue };
            let heading_deg = num(&format!("{this}_heading_degT"))
                .unwrap_or_else(|| bearing_deg(p, pos(other).unwrap()));
            let displaced_m = num(&format!("{this}_displaced_threshold_ft")).unwrap_or(0.0) * FT_M;
            let elevation_ft = num(&format!("{this}_elevation_ft")).unwrap_or_else(|| {
                airport_elevation_ft
                    .iter()
                    .find(|(a, _)| *a == ident)
                    .unwrap()
                    .1
            });
            out.push(ExpectedEnd {
                name: format!("{ident} {}", f[col(&format!("{this}_ident"))]),
                line: i + 2,
                threshold: step(p, heading_deg, displaced_m),
                heading_deg,
                length_m: num("length_ft").unwrap() * FT_M - displaced_m,
                width_m: num("width_ft").unwrap() * FT_M,
                alt_m: elevation_ft * FT_M,
            });
        }
    }
    out
}

fn unquote(s: &str) -> &str {
    s.trim().trim_matches('"')
}

fn threshold(site: &masc::params::Site) -> (f64, f64, f64) {
    match site.threshold {
        SitePosition::Geodetic(g) => (g.lat_deg(), g.lon_deg(), g.alt_m),
        SitePosition::Local(_) => panic!("{} is not geodetic", site.name),
    }
}

#[test]
fn every_runway_end_of_the_real_excerpt_matches_the_source() {
    // Given the real excerpt, its airports and an area covering the Earth.
    let (o, out, set) = real_sites("0,0", "20100", "world.toml");
    // 00CA has no end elevations: airports.csv line 2 gives 3038 ft.
    let expected = expected_ends(&[("00CA", 3038.0)]);
    assert_eq!(expected.len(), 28);

    // Then exactly those ends are sites, each matching its row.
    let got: BTreeSet<&str> = set.sites.iter().map(|s| s.name.as_str()).collect();
    let want: BTreeSet<&str> = expected.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(got, want);
    for e in &expected {
        let site = set.sites.iter().find(|s| s.name == e.name).unwrap();
        let (lat, lon, alt) = threshold(site);
        let (dn, de) = ne_m(e.threshold, (lat, lon));
        assert!(
            dn.hypot(de) < 0.5,
            "{} (line {}): threshold {dn:.2} m N, {de:.2} m E off",
            e.name,
            e.line
        );
        let heading = site.runway_heading_rad.to_degrees();
        assert!(
            angle_diff_deg(heading, e.heading_deg) < 0.02,
            "{}: heading {heading} vs {}",
            e.name,
            e.heading_deg
        );
        assert!((site.length_m - e.length_m).abs() < 0.06, "{}", e.name);
        assert!((site.width_m - e.width_m).abs() < 0.06, "{}", e.name);
        assert!((alt - e.alt_m).abs() < 0.06, "{}: alt {alt}", e.name);
        assert!(!site.reciprocal, "{}", e.name);
    }

    // And the displaced thresholds really moved: KJFK 31L lies 3263 ft in.
    let jfk = set.sites.iter().find(|s| s.name == "KJFK 31L").unwrap();
    let (lat, lon, _) = threshold(jfk);
    let moved_m = haversine_m((40.627899169921875, -73.77159881591797), (lat, lon));
    assert!((moved_m - 3263.0 * FT_M).abs() < 5.0, "{moved_m}");
    assert!((jfk.length_m - (14511.0 - 3263.0) * FT_M).abs() < 0.06);

    // And the skipped rows are listed with their lines.
    let err = stderr(&o);
    for line in [
        "runways.csv: line 7: KEZS ALL/WAY: surface \"WATER\"",
        "runways.csv: line 12: KJST 10/28: closed runway",
        "runways.csv: line 17: KLGA H1: no threshold coordinates",
        "runways.csv: line 19: KSP 12/30: no coordinates at either end and no airport position",
    ] {
        assert!(err.contains(line), "{line}\n{err}");
    }
    assert!(err.contains("masc sites: 28 sites written"), "{err}");
    // KSP is not in airports.csv: it counts as unplaceable, not as its surface.
    assert!(err.contains("1 row: cannot be placed"), "{err}");
    // The real headings agree with their ends' bearings within 3° (00CA 04,
    // the worst, by 1.8°): no warning.
    assert!(!err.contains("warning"), "{err}");
    // The header says where the data came from, and to check it.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("OurAirports") && text.contains("public-domain"));
    assert!(text.contains("before flight"));
    assert!(text.contains(path_str(&data("runways.csv"))));
    assert!(text.contains(path_str(&data("airports.csv"))));
    assert!(text.contains("within 20100 km"));
    let generated = text
        .lines()
        .find_map(|l| l.strip_prefix("# Generated: "))
        .unwrap();
    assert!(
        generated.len() == "2025-01-01T00:00:00Z (UTC).".len() && generated.starts_with("20"),
        "{generated}"
    );
}

#[test]
fn missing_headings_are_the_bearings_between_the_two_ends() {
    // Given 01C 09/27 (no headings) and 00CA 22 (no he heading).
    let (_, out, set) = real_sites("40,-100", "3000", "headings.toml");
    let heading = |name: &str| {
        set.sites
            .iter()
            .find(|s| s.name == name)
            .unwrap_or_else(|| panic!("{name}"))
            .runway_heading_rad
            .to_degrees()
    };
    let le_01c = (43.34170150756836, -85.77989959716797);
    let he_01c = (43.34170150756836, -85.77030181884766);
    // Then each end lands towards the other: due east and due west, to the
    // convergence of the meridians over 780 m.
    assert!(angle_diff_deg(heading("01C 09"), bearing_deg(le_01c, he_01c)) < 0.01);
    assert!(angle_diff_deg(heading("01C 09"), 90.0) < 0.01);
    assert!(angle_diff_deg(heading("01C 27"), 270.0) < 0.01);
    let he_00ca = (35.36029815673828, -116.87799835205078);
    let le_00ca = (35.349300384521484, -116.89299774169922);
    let h = heading("00CA 22");
    assert!(
        angle_diff_deg(h, bearing_deg(he_00ca, le_00ca)) < 0.02,
        "{h}"
    );
    // Not simply the le heading + 180°: the data's 50° is not the line.
    assert!(angle_diff_deg(h, 230.0) > 1.0, "{h}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("heading computed from the two ends' coordinates"));
}

#[test]
fn the_area_keeps_the_ends_within_the_radius() {
    // Given the New York area of the paper's scenarios.
    let (o, _, set) = real_sites("40.70,-74.00", "40", "nyc.toml");
    // Then the 20 ends of KEWR, KJFK, KLGA and KLDJ are kept, nothing else.
    assert_eq!(set.sites.len(), 20);
    let airports: BTreeSet<&str> = set
        .sites
        .iter()
        .map(|s| s.name.split(' ').next().unwrap())
        .collect();
    assert_eq!(airports, BTreeSet::from(["KEWR", "KJFK", "KLDJ", "KLGA"]));
    for s in &set.sites {
        let (lat, lon, _) = threshold(s);
        assert!(
            haversine_m((40.70, -74.00), (lat, lon)) <= 40_000.0,
            "{}",
            s.name
        );
    }
    // Far rows are counted, not listed; KLGA H1 (in the area by its
    // airport) is listed.
    let err = stderr(&o);
    assert!(!err.contains("KLAX"), "{err}");
    assert!(err.contains("line 17: KLGA H1"), "{err}");
    assert!(err.contains("outside --radius-km"), "{err}");
    assert!(err.contains("masc sites: 20 sites written"), "{err}");
    // --min-length-m counts what is left after the displaced threshold:
    // KEWR 04L has 11000 − 2543 ft = 2578 m, KEWR 04R 10000 − 1190 = 2685 m.
    let o = masc(&sites_args(
        path_str(&data("runways.csv")),
        &[
            "--near",
            "40.70,-74.00",
            "--radius-km",
            "40",
            "--min-length-m",
            "2600",
            "--surface",
            "asp",
        ],
    ));
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("name = \"KEWR 04R\""));
    assert!(!text.contains("name = \"KEWR 04L\""));
    // "asp" replaces the default set: concrete KJFK 13R/31L (3800 m and
    // 3428 m available) is out, though long enough.
    assert!(!text.contains("KJFK 13R") && !text.contains("KJFK 31L"));
    assert!(set.sites.iter().any(|s| s.name == "KJFK 13R"));
}

#[test]
fn bad_rows_are_reported_with_their_line_and_skipped() {
    // Given synthetic rows with every kind of problem, columns in another order.
    let o = masc(&sites_args(
        path_str(&data("runways-bad.csv")),
        &["--near", "40.75,-74.10", "--radius-km", "10"],
    ));
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let file = path_str(&data("runways-bad.csv")).to_string();
    for (line, what) in [
        (3, "XTST 18/36: column length_ft is empty"),
        (4, "XTST 05/23: closed runway"),
        (5, "XTST 06/24: malformed row: 11 fields, the header has 21"),
        (
            6,
            "XTST 07/25: column le_latitude_deg: \"40.7x\": not a number",
        ),
        (7, "XTST 14: no threshold coordinates"),
        (
            8,
            "malformed row: field 21 opens a quote that does not close on its line",
        ),
        (11, "malformed row: field 6: text after its closing quote"),
        (12, "XTST W1/W2: surface \"WATER\""),
        (
            13,
            "XTST 11: heading 103.0° in the data, 90.0° from the two ends' coordinates; \
             the data's is used, check which is right; warning",
        ),
    ] {
        let want = format!("{file}: line {line}: {what}");
        assert!(err.contains(&want), "{want}\n{err}");
    }
    // Then the good ends are written: both of line 2, the he end of line 7,
    // both of the two-line record on lines 9–10 (line 8's open quote does
    // not swallow it) and both of line 13, with the data's headings.
    let text = String::from_utf8(o.stdout).unwrap();
    let names: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("name = "))
        .collect();
    assert_eq!(
        names,
        [
            "\"XTST 09\"",
            "\"XTST 27\"",
            "\"XTST 32\"",
            "\"XTST 01\"",
            "\"XTST 19\"",
            "\"XTST 11\"",
            "\"XTST 29\""
        ]
    );
    assert!(
        err.contains("masc sites: 7 sites written to stdout from 11 rows"),
        "{err}"
    );
    assert!(err.contains("1 row: closed runway"), "{err}");
    assert!(err.contains("3 rows: malformed row"), "{err}");
    assert_eq!(err.matches("; warning").count(), 1, "{err}");
    // The he end of line 7 lands from its threshold displaced 200 ft
    // towards 320°.
    let p = scratch("bad.toml");
    std::fs::write(&p, &text).unwrap();
    let set = SiteSet::load(&p).unwrap();
    let s32 = set.sites.iter().find(|s| s.name == "XTST 32").unwrap();
    let (lat, lon, alt) = threshold(s32);
    let (dn, de) = ne_m(step((40.744, -74.09), 320.0, 200.0 * FT_M), (lat, lon));
    assert!(dn.hypot(de) < 0.5);
    assert!((alt - 30.0 * FT_M).abs() < 0.06);
    assert!((s32.length_m - 2800.0 * FT_M).abs() < 0.06);
    // And line 13's le end keeps its data heading despite the warning.
    let s11 = set.sites.iter().find(|s| s.name == "XTST 11").unwrap();
    assert!((s11.runway_heading_rad.to_degrees() - 103.0).abs() < 1e-6);
}

#[test]
fn the_sites_file_is_replaced_only_by_one_that_loads() {
    // Given an old sites file in a directory of its own.
    let dir = scratch("replace");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let target = dir.join("sites.toml");
    std::fs::write(&target, "# old\n").unwrap();
    let entries = || {
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    let run = |runways: &Path, out: &Path| {
        masc(&sites_args(
            path_str(runways),
            &[
                "--near",
                "40.75,-74.10",
                "--radius-km",
                "50",
                "--out",
                path_str(out),
            ],
        ))
    };
    // When a run fails, the old file stays as it was.
    let o = run(&data("runways-unusable.csv"), &target);
    assert!(!o.status.success());
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "# old\n");
    // When a run succeeds, the new file replaces it and nothing else is left.
    let o = run(&data("runways.csv"), &target);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!SiteSet::load(&target).unwrap().sites.is_empty());
    assert_eq!(entries(), ["sites.toml"]);
    // When the new file, written and checked, cannot be put in place (the
    // target is a directory), it is removed and the error names the target.
    let blocked = dir.join("blocked.toml");
    std::fs::create_dir(&blocked).unwrap();
    let o = run(&data("runways.csv"), &blocked);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains(&format!("cannot write {}", blocked.display())),
        "{err}"
    );
    assert_eq!(entries(), ["blocked.toml", "sites.toml"]);
}

#[test]
fn a_file_without_a_usable_row_is_an_error() {
    let out = scratch("none.toml");
    let _ = std::fs::remove_file(&out);
    let o = masc(&sites_args(
        path_str(&data("runways-unusable.csv")),
        &[
            "--near",
            "40.75,-74.10",
            "--radius-km",
            "50",
            "--out",
            path_str(&out),
        ],
    ));
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("no usable runway end in 3 data rows"), "{err}");
    assert!(
        err.contains("closed runway") && err.contains("malformed row"),
        "{err}"
    );
    assert!(err.contains("line 2: XNON 05/23: closed runway"), "{err}");
    assert!(!out.exists(), "nothing is written");
    // Usable rows that all lie too far away say so instead.
    let o = masc(&sites_args(
        path_str(&data("runways.csv")),
        &["--near", "-33.9,151.2", "--radius-km", "100"],
    ));
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no runway end within 100 km"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn unreadable_files_and_bad_options_are_clear_errors() {
    let missing = scratch("no-such-runways.csv");
    let o = masc(&sites_args(
        path_str(&missing),
        &["--near", "0,0", "--radius-km", "10"],
    ));
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains(&format!("cannot read {}", missing.display())),
        "{err}"
    );
    let o = masc(&sites_args(
        path_str(&data("runways.csv")),
        &["--near", "91,0", "--radius-km", "10"],
    ));
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--near \"91,0\""), "{}", stderr(&o));
    // A file that is not runways.csv names the missing column.
    let o = masc(&sites_args(
        path_str(&data("airports.csv")),
        &["--near", "0,0", "--radius-km", "10"],
    ));
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no column `airport_ident`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_written_file_works_in_masc_plan() {
    // Given the New York sites written by `masc sites`.
    let (_, sites, set) = real_sites("40.70,-74.00", "40", "plan-sites.toml");
    // And a scenario about the paper's origin whose sites are that file's
    // [[site]] tables: engine out at 2500 m over the East River, 4 km
    // south-west of LaGuardia.
    let scenario = scratch("plan-scenario.toml");
    let preamble = r#"
name = "ourairports-nyc"
aircraft = "cessna172"
duration_s = 1200.0

[origin]
lat_deg = 40.70
lon_deg = -74.00
alt_m = 0.0

[terrain]
height_m = 5.0

[initial]
north_m = 6000.0
east_m = 6000.0
height_m = 2500.0
heading_deg = 0.0
airspeed_mps = 50.0

[failure]
at_s = 5.0
kind = "stop"
"#;
    std::fs::write(
        &scenario,
        format!("{preamble}\n{}", std::fs::read_to_string(&sites).unwrap()),
    )
    .unwrap();
    // When `masc plan` evaluates it.
    let o = masc(&[
        "plan",
        "--params",
        path_str(&root().join("params/masc.toml")),
        "--scenario",
        path_str(&scenario),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Then every site is evaluated and one is chosen.
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let evaluated: BTreeSet<&str> = plan["sites"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["site"].as_str().unwrap())
        .collect();
    let written: BTreeSet<&str> = set.sites.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(evaluated, written);
    let chosen = plan["chosen"].as_str().unwrap_or_else(|| panic!("{plan}"));
    assert!(written.contains(chosen));
}
