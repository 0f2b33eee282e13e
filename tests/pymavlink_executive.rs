//! The executive against pymavlink stand-ins that reproduce what ArduPlane
//! and PX4 do with guided/offboard control (tests/peers/guided_autopilot.py):
//! takeover sequences, the masks and fields on the wire, pilot hand-back,
//! link-loss stop and resume, refusal handling. Real time, loopback UDP.

mod common;

use std::process::Command;

use common::{free_udp_port, python, read_jsonl, root, spawn_masc_udpin, terminate};
use serde_json::Value;

struct Run {
    peer: Value,
    events: Vec<Value>,
}

fn fly(flavour: &str, extra: &[&str]) -> Run {
    let tag = format!(
        "{flavour}-{}-{}",
        extra.join("_").replace([':', '-', '.'], ""),
        std::process::id()
    );
    let dir = std::env::temp_dir().join(format!("masc-exec-{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    let events = dir.join("events.jsonl");
    let out = dir.join("peer.json");
    let _ = std::fs::remove_file(&events);
    let port = free_udp_port();
    let (params, home) = match flavour {
        "px4" => ("params/px4-sitl.toml", "47.397742,8.545594,488.0"),
        _ => ("params/arduplane-sitl.toml", "-35.363261,149.165230,584.0"),
    };
    let mut masc = spawn_masc_udpin(
        &root().join(params),
        port,
        &["--events".as_ref(), events.as_os_str()],
    );
    let status = Command::new(python())
        .arg(root().join("tests/peers/guided_autopilot.py"))
        // `--home=` keeps argparse from reading a negative latitude as an option.
        .args([
            "--flavour",
            flavour,
            "--port",
            &port.to_string(),
            &format!("--home={home}"),
            "--out",
        ])
        .arg(&out)
        .args(extra)
        .status()
        .unwrap();
    terminate(&mut masc);
    assert!(status.success(), "stand-in failed");
    let peer: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let events = read_jsonl(&events);
    Run { peer, events }
}

fn arr<'a>(v: &'a Value, key: &str) -> &'a Vec<Value> {
    v[key].as_array().unwrap()
}

fn t(v: &Value) -> f64 {
    v["t"].as_f64().unwrap()
}

fn event<'a>(r: &'a Run, kind: &str) -> Option<&'a Value> {
    r.events.iter().find(|e| e["event"] == kind)
}

/// When the stand-in first sent a HEARTBEAT with `mode`.
fn first_heartbeat_with(r: &Run, mode: u64, after: f64) -> f64 {
    arr(&r.peer, "heartbeats_sent")
        .iter()
        .find(|h| t(h) >= after && h["mode"] == mode)
        .map(t)
        .expect("heartbeat with the mode")
}

#[test]
fn arduplane_takeover_masks_heading_commands_and_pilot_hand_back() {
    // Engine fails at 4 s; the pilot selects FBWA at 14 s.
    let r = fly(
        "ardupilot",
        &["--duration", "18", "--fail-at", "4", "--pilot-at", "14"],
    );
    let targets = arr(&r.peer, "targets");
    let modes = arr(&r.peer, "mode_commands");
    // Given the failure, then GUIDED (15) is asked for once, by DO_SET_MODE,
    assert_eq!(modes.len(), 1, "{modes:?}");
    assert_eq!(modes[0]["want"], 15);
    assert!(t(&modes[0]) > 4.0 && t(&modes[0]) < 6.0, "{}", modes[0]);
    assert!(event(&r, "takeover").is_some());
    // every target forces roll and pitch only (0xC4), thrust 0, addressed to 1/1,
    assert!(targets.len() > 100, "{} targets", targets.len());
    for x in targets {
        assert_eq!(x["mask"], 0xC4, "{x}");
        assert_eq!(x["thrust"], 0.0);
        assert_eq!(x["target"], serde_json::json!([1, 1]));
        assert!(x["roll"].as_f64().unwrap().abs() <= 25f64.to_radians() + 1e-3);
    }
    // the course command follows in GUIDED only (course over ground, param1 0),
    let headings = arr(&r.peer, "heading_commands");
    assert!(headings.len() >= 5, "{headings:?}");
    assert!(headings
        .iter()
        .all(|h| h["frame_param1"] == 0.0 && h["mode"] == 15));
    // the stream never lapsed while in control,
    assert!(arr(&r.peer, "lapses").is_empty(), "{:?}", r.peer["lapses"]);
    // and once the HEARTBEAT shows FBWA, nothing more is commanded: within
    // one telemetry period (50 ms at 20 Hz) plus loopback scheduling.
    let t_fbwa = first_heartbeat_with(&r, 5, 14.0);
    let last = targets.iter().map(t).fold(0.0, f64::max);
    assert!(
        last <= t_fbwa + 0.1,
        "last target {last:.3} s, FBWA heartbeat {t_fbwa:.3} s"
    );
    let back = event(&r, "handed_back").expect("handed_back");
    assert_eq!(back["reason"]["kind"], "mode_changed");
    assert!(
        arr(&r.peer, "mode_commands").len() == 1,
        "never asks for GUIDED again"
    );
    // No interval request above ArduPlane's 40 Hz.
    assert!(arr(&r.peer, "intervals")
        .iter()
        .all(|i| i["interval_us"].as_f64().unwrap() >= 25_000.0));
}

#[test]
fn arduplane_link_loss_stops_commanding_and_resumes_in_guided() {
    // Silence from 9 s to 13 s (heartbeat timeout 3 s): link lost, back.
    let r = fly(
        "ardupilot",
        &["--duration", "18", "--fail-at", "4", "--silence", "9:13"],
    );
    let targets = arr(&r.peer, "targets");
    // Nothing built on stale data: after the stale window (0.5 s) and the
    // loop's tick, no target arrives while the autopilot is silent,
    let during: Vec<_> = targets
        .iter()
        .filter(|x| t(x) > 9.8 && t(x) < 13.0)
        .collect();
    assert!(
        during.is_empty(),
        "{} targets during the silence: {:?}",
        during.len(),
        during.first()
    );
    assert!(event(&r, "commanding_suspended").is_some());
    // and when telemetry returns, GUIDED unchanged, it resumes.
    assert!(
        targets.iter().any(|x| t(x) > 13.0 && t(x) < 14.5),
        "no resume"
    );
    assert!(event(&r, "commanding_resumed").is_some());
    // (The only hand-back is the clean one when the test stops masc.)
    let backs: Vec<_> = r
        .events
        .iter()
        .filter(|e| e["event"] == "handed_back")
        .collect();
    assert!(
        backs.iter().all(|b| b["reason"]["kind"] == "shutdown"),
        "{backs:?}"
    );
}

#[test]
fn arduplane_refusals_are_reported_and_retried() {
    let r = fly(
        "ardupilot",
        &["--duration", "12", "--fail-at", "3", "--refuse", "2"],
    );
    let refused: Vec<_> = r
        .events
        .iter()
        .filter(|e| e["event"] == "takeover_refused")
        .collect();
    assert_eq!(refused.len(), 2, "{:?}", r.events);
    assert_eq!(refused[0]["result"], "MAV_RESULT_DENIED");
    assert_eq!(arr(&r.peer, "mode_commands").len(), 3);
    assert!(event(&r, "takeover").is_some());
}

#[test]
fn px4_primes_setpoints_then_offboard_and_never_retakes_it() {
    // Thrust cut at 4 s (no RPM: detected from acceleration); the pilot
    // selects POSCTL at 15 s.
    let r = fly(
        "px4",
        &["--duration", "19", "--fail-at", "4", "--pilot-at", "15"],
    );
    let targets = arr(&r.peer, "targets");
    let modes = arr(&r.peer, "mode_commands");
    assert!(!targets.is_empty() && !modes.is_empty(), "{:?}", r.events);
    // Setpoints flowed for at least 1 s before the first OFFBOARD request,
    let first_target = t(&targets[0]);
    assert!(
        t(&modes[0]) - first_target >= 1.0,
        "primed {:.2} s",
        t(&modes[0]) - first_target
    );
    assert_eq!(modes[0]["want"], 6 << 16);
    // accepted on the first try, confirmed by HEARTBEAT,
    assert_eq!(modes.len(), 1, "{modes:?}");
    assert!(event(&r, "takeover").is_some());
    // PX4's mask: attitude and the thrust field (0 with the engine out),
    // never 64 (which PX4 reads as throttle 0 anyway, but means "hold" elsewhere).
    assert!(targets.iter().all(|x| x["mask"] == 7 && x["thrust"] == 0.0));
    // and after the pilot's POSCTL nothing more, and OFFBOARD never again.
    let t_pos = first_heartbeat_with(&r, 3 << 16, 15.0);
    let last = targets.iter().map(t).fold(0.0, f64::max);
    assert!(
        last <= t_pos + 0.1,
        "last target {last:.3}, POSCTL heartbeat {t_pos:.3}"
    );
    assert_eq!(
        event(&r, "handed_back").unwrap()["reason"]["mode"],
        "POSCTL"
    );
    let failure = event(&r, "engine_failure").unwrap();
    assert_eq!(failure["evidence"]["accel_only"], true);
}
