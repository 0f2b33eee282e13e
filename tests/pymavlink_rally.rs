//! The rally-list download against pymavlink as the autopilot: `masc run`
//! must read the list with the mission protocol as pymavlink's own mission
//! messages carry it, re-request what was lost, give up on an error ACK,
//! accept an empty list, and pick up a list changed in flight — and never
//! send anything that would change the autopilot's lists.
//!
//! Needs Python with pymavlink: `.venv/bin/python` (made by scripts/test.sh
//! and .ci/run) or the interpreter named by MASC_PYTHON.

mod common;

use std::process::Command;

use common::{free_udp_port, python, read_jsonl, spawn_masc_udpin, terminate};
use serde_json::Value;

const MAV_MISSION_TYPE_RALLY: u64 = 2;

struct Run {
    peer: Value,
    events: Vec<Value>,
}

impl Run {
    fn events(&self, kind: &str) -> Vec<&Value> {
        self.events.iter().filter(|e| e["event"] == kind).collect()
    }

    /// Mission-protocol messages of `kind` masc sent.
    fn received(&self, kind: &str) -> Vec<&Value> {
        self.peer["received"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|m| m["type"] == kind)
            .collect()
    }
}

fn fly(behaviour: &str, duration_s: f64, sets: &[&str]) -> Run {
    let dir = std::env::temp_dir().join(format!("masc-rally-{behaviour}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let events = dir.join("events.jsonl");
    let peer_out = dir.join("peer.json");
    let _ = std::fs::remove_file(&events);
    let port = free_udp_port();
    let mut args: Vec<&std::ffi::OsStr> = vec!["--events".as_ref(), events.as_os_str()];
    for set in sets {
        args.extend([std::ffi::OsStr::new("--set"), set.as_ref()]);
    }
    let mut masc = spawn_masc_udpin(&common::root().join("params/masc.toml"), port, &args);
    let status = Command::new(python())
        .arg(common::root().join("tests/peers/rally_autopilot.py"))
        .args(["--port", &port.to_string(), "--behaviour", behaviour])
        .args(["--duration", &duration_s.to_string()])
        .arg("--out")
        .arg(&peer_out)
        .status()
        .expect("start the pymavlink peer");
    assert!(status.success(), "pymavlink peer failed: {status}");
    terminate(&mut masc);
    let peer = serde_json::from_str(&std::fs::read_to_string(&peer_out).unwrap()).unwrap();
    let events = read_jsonl(&events);
    Run { peer, events }
}

/// Only downloads: masc never sends what would change a list on the
/// autopilot (MISSION_COUNT starts an upload; CLEAR_ALL, WRITE_PARTIAL_LIST,
/// ITEM, SET_CURRENT).
fn assert_download_only(r: &Run) {
    for m in r.peer["received"].as_array().unwrap() {
        let kind = m["type"].as_str().unwrap();
        assert!(
            matches!(
                kind,
                "MISSION_REQUEST_LIST" | "MISSION_REQUEST_INT" | "MISSION_ACK"
            ),
            "masc sent {kind}"
        );
        assert_eq!(m["mission_type"], MAV_MISSION_TYPE_RALLY, "{m}");
        assert_eq!(m["target"], serde_json::json!([1, 1]), "{m}");
    }
}

/// (lat degE7, lon degE7, m above home) of the peer's list `key`, as masc
/// reported it loaded.
fn assert_loaded_matches(r: &Run, loaded: &Value, key: &str) {
    let home_m = r.peer["home"][2].as_f64().unwrap() * 1e-3;
    let want = r.peer[key].as_array().unwrap();
    let got = loaded["points"].as_array().unwrap();
    assert_eq!(got.len(), want.len(), "{loaded}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(g["site"], format!("rally {}", i + 1));
        assert_eq!(g["alt_ref"], "home");
        let lat = w[0].as_f64().unwrap() * 1e-7;
        let lon = w[1].as_f64().unwrap() * 1e-7;
        let alt = w[2].as_f64().unwrap();
        assert!((g["lat_deg"].as_f64().unwrap() - lat).abs() < 1e-9, "{g}");
        assert!((g["lon_deg"].as_f64().unwrap() - lon).abs() < 1e-9, "{g}");
        assert_eq!(g["alt_m"].as_f64().unwrap(), alt);
        // Relative to home: the ground's elevation adds home's.
        let e = g["elevation_m"].as_f64().unwrap();
        assert!((e - (home_m + alt)).abs() < 1e-6, "{g}");
    }
}

#[test]
fn a_normal_download_reads_every_point_in_order_and_acknowledges() {
    let r = fly("normal", 3.0, &[]);
    assert_download_only(&r);
    let loaded = r.events("rally_points_loaded");
    assert_eq!(loaded.len(), 1, "{:?}", r.events);
    assert_loaded_matches(&r, loaded[0], "list_a");
    assert_eq!(loaded[0]["changed"], false);
    // Every item asked for, in order (a re-sent request, should the machine
    // be slow enough to time one out, repeats a seq in place).
    let mut seqs: Vec<u64> = r
        .received("MISSION_REQUEST_INT")
        .iter()
        .map(|m| m["seq"].as_u64().unwrap())
        .collect();
    seqs.dedup();
    assert_eq!(seqs, [0, 1, 2]);
    let acks = r.received("MISSION_ACK");
    assert_eq!(acks.len(), 1);
    assert_eq!(acks[0]["result"], 0, "MAV_MISSION_ACCEPTED");
    assert!(r.events("rally_points_unavailable").is_empty());
}

#[test]
fn a_lost_item_is_requested_again_after_the_timeout() {
    let timeout_s = 0.5;
    let r = fly(
        "lost-item",
        4.0,
        &[&format!("sites.rally_request_timeout_s={timeout_s}")],
    );
    assert_download_only(&r);
    let loaded = r.events("rally_points_loaded");
    assert_eq!(loaded.len(), 1, "{:?}", r.events);
    assert_loaded_matches(&r, loaded[0], "list_a");
    let ones: Vec<f64> = r
        .received("MISSION_REQUEST_INT")
        .iter()
        .filter(|m| m["seq"] == 1)
        .map(|m| m["t"].as_f64().unwrap())
        .collect();
    assert_eq!(ones.len(), 2, "item 1 requested twice: {ones:?}");
    let gap_s = ones[1] - ones[0];
    assert!(
        gap_s >= timeout_s * 0.9 && gap_s < timeout_s + 1.5,
        "re-requested {gap_s} s later"
    );
}

#[test]
fn an_error_ack_ends_the_download_with_a_warning_and_masc_runs_on() {
    let r = fly("error", 3.0, &[]);
    assert_download_only(&r);
    assert!(r.events("rally_points_loaded").is_empty());
    let failed = r.events("rally_points_unavailable");
    assert!(!failed.is_empty());
    let why = failed[0]["why"].as_str().unwrap();
    assert!(why.contains("MAV_MISSION_ERROR"), "{why}");
    // One request, answered with the error: never re-sent after it.
    assert_eq!(r.received("MISSION_REQUEST_INT").len(), failed.len());
    // The daemon still runs: connected, nothing crashed (terminate checks
    // a clean exit), and its own acknowledgement is never sent for a failure.
    assert!(r.received("MISSION_ACK").is_empty());
}

#[test]
fn an_empty_list_is_loaded_as_empty() {
    let r = fly("empty", 3.0, &[]);
    assert_download_only(&r);
    let loaded = r.events("rally_points_loaded");
    assert_eq!(loaded.len(), 1, "{:?}", r.events);
    assert_eq!(loaded[0]["count"], 0);
    assert!(r.received("MISSION_REQUEST_INT").is_empty());
}

#[test]
fn a_list_changed_in_flight_is_picked_up_at_the_next_refresh() {
    let r = fly("changed", 6.0, &["sites.rally_refresh_s=2"]);
    assert_download_only(&r);
    let loaded = r.events("rally_points_loaded");
    assert_eq!(loaded.len(), 2, "{:?}", r.events);
    assert_loaded_matches(&r, loaded[0], "list_a");
    assert_loaded_matches(&r, loaded[1], "list_b");
    assert_eq!(loaded[1]["changed"], true);
    // Downloaded again every refresh; said only when it changed.
    let lists = r.received("MISSION_REQUEST_LIST");
    assert!(lists.len() >= 3, "{} downloads", lists.len());
}
