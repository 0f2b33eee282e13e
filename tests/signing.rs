//! MAVLink 2 signing against pymavlink's own implementation: masc's signed
//! frames verify in pymavlink, pymavlink's in masc, and with signing required
//! an unsigned intruder and one signed with another key are refused.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};

use common::{free_udp_port, python, root, terminate};
use serde_json::Value;

#[test]
fn signed_interop_both_ways_and_intruders_refused() {
    let dir = std::env::temp_dir().join(format!("masc-signing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key_hex: String = (0..32u8)
        .map(|i| format!("{:02x}", i.wrapping_mul(37).wrapping_add(11)))
        .collect();
    let key = dir.join("mavlink.key");
    std::fs::write(&key, format!("{key_hex}\n")).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let snapshot = dir.join("snapshot.json");
    let events = dir.join("events.jsonl");
    let _ = std::fs::remove_file(&events);
    let out = dir.join("peer.json");
    let port = free_udp_port();
    let mut masc = Command::new(env!("CARGO_BIN_EXE_masc"))
        .args(["run", "--params"])
        .arg(root().join("params/arduplane-sitl.toml"))
        .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
        .args(["--set", &format!("link.signing_key_file={}", key.display())])
        .args(["--set", "link.signing_required=true"])
        .arg("--snapshot")
        .arg(&snapshot)
        .arg("--events")
        .arg(&events)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ok = Command::new(python())
        .arg(root().join("tests/peers/signed_peer.py"))
        .args(["--port", &port.to_string(), "--key-hex", &key_hex, "--out"])
        .arg(&out)
        .status()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1200));
    terminate(&mut masc);
    assert!(ok.success());
    let peer: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // pymavlink verified masc's signed frames and saw nothing unsigned from it.
    assert!(peer["goodsig"].as_u64().unwrap() > 3, "{peer}");
    assert_eq!(peer["badsig"], 0, "{peer}");
    assert!(
        peer["received"]["1/191/HEARTBEAT"].as_u64().unwrap_or(0) >= 2,
        "{peer}"
    );
    // masc accepted the signed autopilot and refused both intruders.
    let snap: Value = serde_json::from_str(&std::fs::read_to_string(&snapshot).unwrap()).unwrap();
    let dec = &snap["link"]["decoder"];
    assert!(dec["unsigned_refused"].as_u64().unwrap() >= 4, "{dec}");
    assert!(dec["bad_signature"].as_u64().unwrap() >= 4, "{dec}");
    assert_eq!(
        snap["state"]["mode"]["value"]["custom_mode"], 12,
        "only the signed autopilot's LOITER: {}",
        snap["state"]["mode"]
    );
    // The key is in no output.
    let ev = std::fs::read_to_string(&events).unwrap_or_default();
    assert!(!ev.contains(&key_hex) && !snap.to_string().contains(&key_hex));
}
