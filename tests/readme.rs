//! The README stays true: its parameter reference is what the shipped files
//! say, and its quick-start commands exist.

use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

const DOCUMENTED: [&str; 2] = ["params/masc.toml", "params/aircraft/cessna172.toml"];

/// The README with every reference block regenerated.
fn regenerated(readme: &str) -> String {
    let mut out = readme.to_string();
    for file in DOCUMENTED {
        let begin = format!("<!-- reference:{file}:begin -->");
        let end = format!("<!-- reference:{file}:end -->");
        let b = out
            .find(&begin)
            .unwrap_or_else(|| panic!("README lacks {begin}"));
        let e = out
            .find(&end)
            .unwrap_or_else(|| panic!("README lacks {end}"));
        let text = std::fs::read_to_string(root().join(file)).unwrap();
        let table = masc::params::doc::reference(&text);
        out = format!("{}{begin}\n{table}{}", &out[..b], &out[e..]);
    }
    out
}

#[test]
fn the_parameter_reference_matches_the_shipped_files() {
    let path = root().join("README.md");
    let readme = std::fs::read_to_string(&path).unwrap();
    let fresh = regenerated(&readme);
    if std::env::var_os("MASC_UPDATE_README").is_some() {
        std::fs::write(&path, &fresh).unwrap();
        return;
    }
    assert!(
        readme == fresh,
        "README.md's parameter reference is stale: run `MASC_UPDATE_README=1 cargo test --test readme`"
    );
    // Every key of the daemon file is in it.
    for key in [
        "link.connect",
        "executive.take_control",
        "planner.replan_period_s",
    ] {
        assert!(readme.contains(&format!("`{key}`")), "{key}");
    }
}

#[test]
fn the_quick_start_commands_exist() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let block = readme.split("## Quick start").nth(1).unwrap();
    let cmds: Vec<&str> = block
        .split("```sh")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .collect();
    assert_eq!(cmds, ["scripts/demo.sh", "scripts/test.sh"]);
    for c in cmds {
        let meta = std::fs::metadata(root().join(c)).unwrap();
        use std::os::unix::fs::PermissionsExt;
        assert!(
            meta.permissions().mode() & 0o111 != 0,
            "{c} is not executable"
        );
    }
    // CI runs the README's test command.
    let ci = std::fs::read_to_string(root().join(".ci/run")).unwrap();
    assert!(ci.contains("scripts/test.sh"));
}
