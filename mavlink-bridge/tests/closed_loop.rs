//! Closed loop in one process: the daemon's session against the bridge's
//! autopilot face and built-in plant, real MAVLink frames both ways.

use masc::link::MavMessage;
use masc::params::{AircraftProfile, Scenario};
use mavlink::dialects::ardupilotmega::{MavCmd, MavSeverity};
use mavlink_bridge::inprocess::{fly, fly_with, from_files, LinkFault, LoopRun};
use mavlink_bridge::{BridgeOptions, FaceKind};

mod common;

use common::root;

fn run(scenario: &str, params: &str, face: FaceKind, overrides: &[(&str, &str)]) -> LoopRun {
    run_with(
        scenario,
        params,
        BridgeOptions {
            face,
            ..BridgeOptions::default()
        },
        overrides,
        None,
    )
}

fn run_with(
    scenario: &str,
    params: &str,
    opts: BridgeOptions,
    overrides: &[(&str, &str)],
    fault: Option<&mut dyn LinkFault>,
) -> LoopRun {
    let (bridge, session) = from_files(
        &root().join(scenario),
        &root().join(params),
        &opts,
        overrides,
    );
    match fault {
        Some(f) => fly_with(bridge, session, f),
        None => fly(bridge, session),
    }
}

const SITL: &str = "params/arduplane-sitl.toml";
const PX4: &str = "params/px4-sitl.toml";

fn event<'a>(r: &'a LoopRun, kind: &str) -> Option<&'a masc::daemon::Event> {
    r.events.iter().find(|e| e.event == kind)
}

fn count(r: &LoopRun, kind: &str) -> usize {
    r.events.iter().filter(|e| e.event == kind).count()
}

/// (time, roll, pitch, mask, thrust, target system, target component)
fn targets(r: &LoopRun) -> Vec<(f64, f64, f64, u8, f32, u8, u8)> {
    r.sent
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::SET_ATTITUDE_TARGET(a) => {
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f64::from(a.q[0]),
                    f64::from(a.q[1]),
                    f64::from(a.q[2]),
                    f64::from(a.q[3]),
                ));
                let (roll, pitch, _) = q.euler_angles();
                Some((
                    *t,
                    roll,
                    pitch,
                    a.type_mask.bits(),
                    a.thrust,
                    a.target_system,
                    a.target_component,
                ))
            }
            _ => None,
        })
        .collect()
}

/// The STATUSTEXTs the daemon sent: (time, severity, text).
fn statustexts(r: &LoopRun) -> Vec<(f64, MavSeverity, String)> {
    r.sent
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::STATUSTEXT(s) => {
                Some((*t, s.severity, s.text.to_str().unwrap_or("?").to_string()))
            }
            _ => None,
        })
        .collect()
}

/// Times of DO_SET_MODE commands and their param2.
fn mode_commands(r: &LoopRun) -> Vec<(f64, f32)> {
    r.sent
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                Some((*t, c.param2))
            }
            _ => None,
        })
        .collect()
}

fn print(r: &LoopRun) {
    println!("{}", serde_json::to_string_pretty(&r.report).unwrap());
    for e in r.events.iter().filter(|e| e.event != "replanned") {
        println!("{}", serde_json::to_string(e).unwrap());
    }
    println!("{:?}\n{:?}", r.face, r.mode_log);
}

#[test]
fn arduplane_sitl_plane_lands_from_120_190_and_400_m_within_the_25_degree_clamp() {
    for h in [120, 190, 400] {
        let r = run(
            &format!("params/scenarios/arduplane-sitl-loiter-{h}m.toml"),
            SITL,
            FaceKind::ArduPlane,
            &[],
        );
        print(&r);
        // Given the SITL plane's engine failing in a loiter near the strip,
        // then the daemon takes GUIDED, flies and lands on the strip,
        assert_eq!(
            r.report.outcome,
            masc::report::Outcome::Landed,
            "{h} m: {:?}",
            r.report
        );
        assert_eq!(r.report.site.as_deref(), Some("strip"));
        let td = r.report.touchdown.clone().unwrap();
        assert!(
            td.along_m < 150.0 && td.cross_m.abs() < 7.5,
            "{h} m: {td:?}"
        );
        assert!(
            td.heading_err_deg.abs() < 10.0 && td.sink_mps < 2.0,
            "{h} m: {td:?}"
        );
        assert!(event(&r, "landed").is_some());
        // with every bank target inside ArduPlane's ±25° clamp at glide speed,
        let t = targets(&r);
        assert!(t.len() > 500);
        let max_roll = t.iter().map(|x| x.1.abs()).fold(0.0, f64::max);
        assert!(
            max_roll <= 25f64.to_radians() + 1e-4,
            "{h} m: {}",
            max_roll.to_degrees()
        );
        // pitch targets inside the profile's envelope,
        assert!(t
            .iter()
            .all(|x| x.2 >= (-10f64).to_radians() - 1e-4 && x.2 <= 10f64.to_radians() + 1e-4));
        // the roll-and-pitch mask, never the rudder, thrust 0, addressed to the autopilot,
        assert!(t
            .iter()
            .all(|x| x.3 == 0xC4 && x.4 == 0.0 && (x.5, x.6) == (1, 1)));
        assert_eq!(r.face.rudder_forced_s, 0.0);
        // a stream whose gaps stay far below ArduPlane's 3 s timeout,
        assert!(r.face.max_target_gap_s < 0.3, "{}", r.face.max_target_gap_s);
        assert_eq!(r.face.forced_lapses, 0);
        // and the heading command as the second line of defence.
        assert!(r.face.heading_commands > 10);
    }
}

#[test]
fn no_interval_is_ever_requested_above_40_hz() {
    let r = run(
        "params/scenarios/arduplane-sitl-loiter-120m.toml",
        SITL,
        FaceKind::ArduPlane,
        &[],
    );
    let intervals: Vec<f32> = r
        .sent
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                Some(c.param2)
            }
            _ => None,
        })
        .collect();
    assert!(intervals.len() >= 8, "{intervals:?}");
    assert!(intervals.iter().all(|us| *us >= 25_000.0), "{intervals:?}");
    assert_eq!(r.face.interval_denied, 0);
}

#[test]
fn a_mode_is_never_trusted_until_heartbeat_shows_it() {
    // Given an autopilot that ACKs GUIDED but never switches,
    let opts = BridgeOptions {
        ack_without_switch: true,
        ..BridgeOptions::default()
    };
    let r = run_with(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        SITL,
        opts,
        &[],
        None,
    );
    print(&r);
    // then the daemon never calls itself in control,
    assert!(event(&r, "takeover").is_none());
    // asks again after each confirmation timeout, up to its limit,
    let cmds = mode_commands(&r);
    assert_eq!(cmds.len(), 4, "executive.takeover_attempts: {cmds:?}");
    assert!(cmds.windows(2).all(|w| w[1].0 - w[0].0 >= 2.9), "{cmds:?}");
    // and then hands back, saying why, and stops streaming.
    let hb = event(&r, "handed_back").expect("handed back");
    assert_eq!(hb.detail["reason"]["kind"], "takeover_refused");
    let last_cmd = cmds.last().unwrap().0;
    let after: Vec<_> = targets(&r)
        .into_iter()
        .filter(|x| x.0 > last_cmd + 3.2)
        .collect();
    assert!(after.is_empty(), "{} targets after giving up", after.len());
}

#[test]
fn a_refusal_is_reported_and_retried() {
    // Given an autopilot that refuses GUIDED twice,
    let opts = BridgeOptions {
        refuse_guided: 2,
        ..BridgeOptions::default()
    };
    let r = run_with(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        SITL,
        opts,
        &[],
        None,
    );
    print(&r);
    // then both refusals are reported (events and STATUSTEXT), the third try
    // takes control, and the aircraft still lands.
    assert_eq!(count(&r, "takeover_refused"), 2);
    let refusals = r.sent.iter().filter(|(_, m)| matches!(m, MavMessage::STATUSTEXT(s) if s.severity == MavSeverity::MAV_SEVERITY_ERROR)).count();
    assert_eq!(refusals, 2);
    assert_eq!(mode_commands(&r).len(), 3);
    assert!(event(&r, "takeover").is_some());
    assert_eq!(r.report.outcome, masc::report::Outcome::Landed);
}

#[test]
fn a_pilot_mode_change_hands_back_within_one_telemetry_period() {
    let r = run(
        "params/scenarios/executive/arduplane-sitl-pilot-takeover.toml",
        SITL,
        FaceKind::ArduPlane,
        &[],
    );
    print(&r);
    // Given the pilot selecting FBWA (5) at 60 s,
    let t_hb = r
        .heartbeats
        .iter()
        .find(|(t, m)| *t >= 60.0 && *m == 5)
        .expect("FBWA heartbeat")
        .0;
    // then no target follows the heartbeat that shows it by more than one
    // telemetry period (20 Hz),
    let last = targets(&r).last().unwrap().0;
    assert!(
        last <= t_hb + 0.05 + 1e-9,
        "last target {last}, heartbeat {t_hb}"
    );
    // the daemon says so and never asks for GUIDED again.
    let hb = event(&r, "handed_back").expect("handed back");
    assert_eq!(hb.detail["reason"]["kind"], "mode_changed");
    assert_eq!(hb.detail["reason"]["mode"], "FBWA");
    assert!(mode_commands(&r).iter().all(|(t, _)| *t < 60.0));
    let said = r.sent.iter().any(|(_, m)| matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("handed back")));
    assert!(said);
}

struct Outage {
    from_s: f64,
    to_s: f64,
}
impl LinkFault for Outage {
    fn uplink(&mut self, t_s: f64) -> bool {
        !(self.from_s..self.to_s).contains(&t_s)
    }
}

#[test]
fn link_loss_stops_commanding_and_it_resumes_while_the_mode_is_still_ours() {
    let mut outage = Outage {
        from_s: 40.0,
        to_s: 45.0,
    };
    let opts = BridgeOptions::default();
    let r = run_with(
        "params/scenarios/arduplane-sitl-loiter-400m.toml",
        SITL,
        opts,
        &[],
        Some(&mut outage),
    );
    print(&r);
    // Given 5 s without telemetry in the glide,
    let t = targets(&r);
    // then at most the stale window (0.5 s) plus a tick passes before the
    // stream stops: nothing is commanded on stale data,
    let during: Vec<_> = t
        .iter()
        .filter(|x| x.0 > 40.0 + 0.65 && x.0 < 45.0)
        .collect();
    assert!(
        during.is_empty(),
        "{} targets during the outage",
        during.len()
    );
    assert!(event(&r, "commanding_suspended").is_some());
    assert!(event(&r, "link_lost").is_some());
    // the autopilot's own loiter took over (its forced attitude lapsed),
    assert_eq!(r.face.forced_lapses, 1);
    // and once telemetry shows GUIDED again the daemon resumes and lands.
    assert!(event(&r, "commanding_resumed").is_some());
    assert!(t.iter().any(|x| x.0 > 45.0 && x.0 < 46.5));
    assert!(event(&r, "handed_back").is_none());
    assert_eq!(
        r.report.outcome,
        masc::report::Outcome::Landed,
        "{:?}",
        r.report
    );
}

#[test]
fn engine_recovery_hands_back_and_restores_the_mode_flown_before() {
    let r = run(
        "params/scenarios/executive/arduplane-sitl-engine-recovers.toml",
        SITL,
        FaceKind::ArduPlane,
        &[],
    );
    print(&r);
    let hb = event(&r, "handed_back").expect("handed back");
    assert_eq!(hb.detail["reason"]["kind"], "engine_recovered");
    assert_eq!(hb.detail["restored_mode"], 10);
    assert_eq!(r.mode_log.last().map(|m| m.1.as_str()), Some("AUTO"));
    assert!(targets(&r).iter().all(|x| x.0 < 40.0));
}

struct StopAt(f64);
impl LinkFault for StopAt {
    fn stop(&mut self, t_s: f64) -> bool {
        t_s >= self.0
    }
}

#[test]
fn shutdown_in_the_glide_hands_back_cleanly() {
    let mut stop = StopAt(30.0);
    let r = run_with(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        SITL,
        BridgeOptions::default(),
        &[],
        Some(&mut stop),
    );
    print(&r);
    assert!(r.stopped_at_s.is_some_and(|t| (30.0..30.1).contains(&t)));
    let hb = event(&r, "handed_back").expect("handed back");
    assert_eq!(hb.detail["reason"]["kind"], "shutdown");
    assert_eq!(
        r.mode_log.last().map(|m| m.1.as_str()),
        Some("AUTO"),
        "{:?}",
        r.mode_log
    );
}

#[test]
fn the_ground_station_hears_statustext_and_named_values() {
    let r = run(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        SITL,
        FaceKind::ArduPlane,
        &[],
    );
    let texts = statustexts(&r);
    println!("{texts:#?}");
    assert!(texts
        .iter()
        .all(|(_, _, s)| s.len() <= 50 && s.starts_with("MASC: ")));
    assert!(texts
        .iter()
        .any(|(_, sev, s)| *sev == MavSeverity::MAV_SEVERITY_CRITICAL
            && s.contains("ENGINE FAILURE")));
    assert!(texts.iter().any(|(_, _, s)| s.contains("site strip")));
    for phase in ["loiter", "approach", "flare", "landed"] {
        assert!(texts.iter().any(|(_, _, s)| s.contains(phase)), "{phase}");
    }
    // Rate-limited: at least statustext_interval_s (1 s) apart.
    assert!(
        texts.windows(2).all(|w| w[1].0 - w[0].0 >= 0.999),
        "{texts:?}"
    );
    let names: std::collections::BTreeSet<String> = r
        .sent
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::NAMED_VALUE_FLOAT(n) => Some(n.name.to_str().unwrap_or("?").to_string()),
            _ => None,
        })
        .collect();
    assert!(
        names.contains("MASC_MRG") && names.contains("MASC_PHS"),
        "{names:?}"
    );
}

#[test]
fn px4_primes_setpoints_for_a_second_then_takes_offboard_and_lands() {
    let r = run(
        "params/scenarios/px4-sih-loiter-400m.toml",
        PX4,
        FaceKind::Px4,
        &[],
    );
    print(&r);
    // Detection without RPM: SIH has none.
    let failure = event(&r, "engine_failure").unwrap();
    assert_eq!(failure.detail["evidence"]["accel_only"], true);
    let t = targets(&r);
    let cmds = mode_commands(&r);
    assert_eq!(cmds.len(), 1, "{cmds:?}");
    // Setpoints streamed ≥ 1 s before the OFFBOARD request (main mode 6),
    assert_eq!(cmds[0].1, 6.0);
    assert!(cmds[0].0 - t[0].0 >= 1.0, "primed {} s", cmds[0].0 - t[0].0);
    // with PX4's mask (attitude + thrust field, never 64 = throttle 0 there).
    assert!(t.iter().all(|x| x.3 == 0x07 && x.4 == 0.0));
    assert_eq!(r.face.px4_throttle_zeroed, 0);
    assert!(r.face.max_target_gap_s < 0.3);
    assert!(event(&r, "takeover").is_some());
    assert_eq!(
        r.report.outcome,
        masc::report::Outcome::Landed,
        "{:?}",
        r.report
    );
}

#[test]
fn px4_offboard_is_never_taken_back_from_a_pilot() {
    let r = run(
        "params/scenarios/executive/px4-sih-pilot-takeover.toml",
        PX4,
        FaceKind::Px4,
        &[],
    );
    print(&r);
    let posctl = masc::telemetry::mode::px4::custom_mode(3, 0);
    let t_hb = r
        .heartbeats
        .iter()
        .find(|(t, m)| *t >= 48.0 && *m == posctl)
        .expect("POSCTL heartbeat")
        .0;
    let last = targets(&r).last().unwrap().0;
    assert!(
        last <= t_hb + 0.05 + 1e-9,
        "last target {last}, heartbeat {t_hb}"
    );
    assert_eq!(
        mode_commands(&r).len(),
        1,
        "OFFBOARD asked for once, never again"
    );
    assert_eq!(
        event(&r, "handed_back").unwrap().detail["reason"]["mode"],
        "POSCTL"
    );
}

#[test]
fn when_the_wind_turns_the_daemon_switches_site_and_lands() {
    let r = run(
        "params/scenarios/executive/arduplane-sitl-wind-turns.toml",
        SITL,
        FaceKind::ArduPlane,
        &[],
    );
    print(&r);
    for e in r.events.iter().filter(|e| e.event == "replanned") {
        println!(
            "{} {} {} {}",
            e.t_s.unwrap_or(0.0),
            e.detail["site"],
            e.detail["feasible"],
            e.detail["why_not"]
        );
    }
    // Given the far field chosen at the failure (reachable in the wind then),
    let sel = event(&r, "site_selected").unwrap();
    assert_eq!(sel.detail["site"], "far-field");
    // (every site's probability of a safe landing reported, in [0, 1])
    let p = sel.detail["safe_probability"]
        .as_f64()
        .expect("a probability");
    assert!((0.0..=1.0).contains(&p), "{p}");
    assert!(sel.detail["sites"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s["safe_probability"]
            .as_f64()
            .is_some_and(|p| (0.0..=1.0).contains(&p))));
    // when the wind turns on the way down, then a re-plan finds it
    // unreachable, the daemon switches, says why, and lands on the near strip.
    let sw = event(&r, "site_switched").expect("a site switch");
    assert_eq!(sw.detail["from"], "far-field");
    assert_eq!(sw.detail["to"], "east-strip");
    // (on a persistent verdict, saying so)
    let why = sw.detail["why"].as_str().unwrap();
    assert!(
        why.contains("re-plans running") || why.contains("decisive"),
        "{why}"
    );
    assert_eq!(
        r.report.outcome,
        masc::report::Outcome::Landed,
        "{:?}",
        r.report
    );
    assert_eq!(r.report.site.as_deref(), Some("east-strip"));
}

#[test]
fn the_paper_scenarios_land_through_the_arduplane_face_within_the_criteria() {
    let files = common::paper_scenarios();
    assert_eq!(files.len(), 11);
    let profile = AircraftProfile::load(&root().join("params/aircraft/cessna172.toml")).unwrap();
    let stall = profile.engine_out.stall_speed_mps;
    println!("{}", common::PAPER_TABLE_HEADER);
    for f in files {
        let rel = f
            .strip_prefix(root())
            .unwrap()
            .to_string_lossy()
            .to_string();
        let sc = Scenario::load(&f).unwrap();
        let r = run(&rel, "params/masc.toml", FaceKind::ArduPlane, &[]);
        let intended = r.intended_site();
        // Failure to touchdown: predicted at the failure against flown.
        let td = r.report.touchdown.clone().expect("touched down");
        let err_pct = common::paper_table_row(&sc.name, &r, stall).expect("a prediction");
        let site = sc
            .sites()
            .into_iter()
            .find(|s| Some(&s.name) == r.report.site.as_ref());
        assert_eq!(
            r.report.outcome,
            masc::report::Outcome::Landed,
            "{}: {:?}",
            sc.name,
            r.report
        );
        assert_eq!(r.report.site, intended, "{}", sc.name);
        let site = site.unwrap();
        assert!(
            td.along_m >= 0.0 && td.along_m <= site.length_m / 2.0,
            "{}: first half: {td:?}",
            sc.name
        );
        assert!(
            td.cross_m.abs() <= site.width_m / 4.0,
            "{}: {td:?}",
            sc.name
        );
        assert!(
            td.heading_err_deg.abs() <= 10.0 && td.sink_mps <= 2.5,
            "{}: {td:?}",
            sc.name
        );
        assert!(r.report.min_airspeed_mps >= 1.1 * stall, "{}", sc.name);
        assert!(r.report.max_bank_deg <= 30.0 + 0.1, "{}", sc.name);
        assert!(
            err_pct.abs() <= 5.0,
            "{}: prediction {err_pct:+.1} %",
            sc.name
        );
    }
}

#[test]
fn the_pilots_rc_override_switch_hands_back() {
    // Given an override switch on RC 5 and the pilot raising it at 40 s,
    let opts = BridgeOptions {
        rc5_high_at_s: Some(40.0),
        ..BridgeOptions::default()
    };
    let r = run_with(
        "params/scenarios/arduplane-sitl-loiter-190m.toml",
        SITL,
        opts,
        &[("executive.rc_override_channel", "5")],
        None,
    );
    // then the daemon hands back (RC_CHANNELS arrive at 2 Hz) and sends
    // nothing more.
    let hb = event(&r, "handed_back").expect("handed back");
    assert_eq!(hb.detail["reason"]["kind"], "rc_override");
    assert_eq!(hb.detail["reason"]["pwm_us"], 2000);
    let last = targets(&r).last().unwrap().0;
    assert!((40.0..41.1).contains(&last), "last target {last}");
    assert!(mode_commands(&r).iter().all(|(t, _)| *t < 40.0));
}

#[test]
fn after_a_landing_an_autopilot_reboot_starts_a_new_flight_that_is_flown_too() {
    // Given a daemon that has landed one aircraft,
    let sc = root().join("params/scenarios/arduplane-sitl-loiter-190m.toml");
    let opts = BridgeOptions::default();
    let (bridge, session) = from_files(&sc, &root().join(SITL), &opts, &[]);
    let first = fly(bridge, session);
    assert_eq!(first.report.outcome, masc::report::Outcome::Landed);
    // when the same daemon meets the autopilot again with its clock started
    // again (it rebooted for the next flight) and the engine fails again,
    let (bridge, _) = from_files(&sc, &root().join(SITL), &opts, &[]);
    let second = fly(bridge, first.session);
    // then it notices the reboot, takes over again and lands again.
    let kinds: Vec<&str> = second.events.iter().map(|e| e.event).collect();
    assert_eq!(
        second.report.outcome,
        masc::report::Outcome::Landed,
        "{kinds:?}"
    );
    assert!(kinds.contains(&"vehicle_rebooted"), "{kinds:?}");
    for k in ["engine_failure", "takeover", "landed"] {
        assert!(kinds.contains(&k), "{k} missing: {kinds:?}");
    }
    // A reboot after a landing is not a hand-back.
    assert!(!kinds.contains(&"handed_back"), "{kinds:?}");
}

/// Shows the daemon its wheels on the runway for a while in the flare,
/// then the truth again: wheels called down that are lifted again.
struct FalseTouchdown {
    /// Bridge time, s.
    from_s: f64,
    to_s: f64,
}
impl LinkFault for FalseTouchdown {
    fn tamper(&mut self, t_s: f64, msgs: &mut Vec<MavMessage>) {
        if !(self.from_s..self.to_s).contains(&t_s) {
            return;
        }
        for msg in msgs.iter_mut() {
            if let MavMessage::GLOBAL_POSITION_INT(p) = msg {
                // 20 m lower: below the runway from anywhere in the flare,
                // within the daemon's 30 m position-jump gate.
                p.alt -= 20_000;
                p.relative_alt -= 20_000;
            }
        }
    }
}

#[test]
fn wheels_called_down_and_lifted_again_are_flown_on_to_a_safe_landing() {
    // Given paper trial 1 flown through the ArduPlane face, and the moment
    // its flare begins,
    let scenario = "params/scenarios/paper-t1-trial1.toml";
    let plain = run(scenario, "params/masc.toml", FaceKind::ArduPlane, &[]);
    let flare_t_s = plain
        .events
        .iter()
        .find(|e| e.event == "phase" && e.detail["phase"] == "flare")
        .and_then(|e| e.t_s)
        .expect("a flare")
        - mavlink_bridge::BOOT_OFFSET_S;
    // when for 1.5 s of the flare its telemetry puts the wheels on the
    // runway (the touchdown is called after a second there) and then shows
    // them a few metres up again,
    let mut fault = FalseTouchdown {
        from_s: flare_t_s + 0.3,
        to_s: flare_t_s + 1.8,
    };
    let r = run_with(
        scenario,
        "params/masc.toml",
        BridgeOptions::default(),
        &[],
        Some(&mut fault),
    );
    let kinds: Vec<&str> = r.events.iter().map(|e| e.event).collect();
    let called_t_s = event(&r, "landed")
        .and_then(|e| e.t_s)
        .expect("the touchdown called")
        - mavlink_bridge::BOOT_OFFSET_S;
    assert!(
        (fault.from_s..fault.to_s + 0.2).contains(&called_t_s),
        "called at {called_t_s:.2} s, the fault {:.2}–{:.2} s",
        fault.from_s,
        fault.to_s
    );
    // then the flare's targets go on after the call until the wheels
    // really meet the runway (none did before: the autopilot's 3 s lapse
    // took the flare over),
    let contact_t_s = r.report.touchdown.as_ref().expect("touched down").t_s;
    let after: Vec<f64> = targets(&r)
        .iter()
        .map(|t| t.0)
        .filter(|t| *t > called_t_s)
        .collect();
    assert!(
        after.last().is_some_and(|t| *t > contact_t_s - 0.5),
        "targets after the call: {} (last {:?}), contact at {contact_t_s:.2} s",
        after.len(),
        after.last()
    );
    // the landing is safe, said once, and is no hand-back.
    assert_eq!(r.report.outcome, masc::report::Outcome::Landed, "{kinds:?}");
    let td = r.report.touchdown.as_ref().unwrap();
    assert!(td.sink_mps <= 2.5, "{td:?}");
    assert_eq!(count(&r, "landed"), 1, "{kinds:?}");
    assert!(!kinds.contains(&"handed_back"), "{kinds:?}");
}

/// The landing direction a rally field was judged in ("rally 2 @ 200°").
fn judged_heading_deg(site: &str) -> Option<f64> {
    site.split(" @ ").nth(1)?.trim_end_matches('°').parse().ok()
}

#[test]
fn with_no_sites_file_the_daemon_lands_on_a_rally_field_into_the_wind_on_both_faces() {
    // (scenario, parameters, face, the item's altitude reference, wind from)
    let cases = [
        (
            "params/scenarios/arduplane-sitl-rally-fields.toml",
            SITL,
            FaceKind::ArduPlane,
            "home",
            200.0,
        ),
        (
            "params/scenarios/px4-sih-rally-fields.toml",
            PX4,
            FaceKind::Px4,
            "amsl",
            300.0,
        ),
    ];
    for (scenario, params, face, alt_ref, wind_from_deg) in cases {
        let r = run(scenario, params, face, &[]);
        print(&r);
        let s = Scenario::load(&root().join(scenario)).unwrap();
        assert!(
            s.sites.is_empty(),
            "{scenario}: no sites but the rally list"
        );
        // Downloaded at connection, before the failure, in full and acknowledged.
        let loaded = event(&r, "rally_points_loaded").expect("rally list loaded");
        let failure = event(&r, "engine_failure").unwrap();
        assert!(loaded.t_s < failure.t_s, "loaded before the failure");
        assert_eq!(loaded.detail["count"], s.rally.len(), "{scenario}");
        assert!(r.face.rally_list_requests >= 1 && r.face.rally_acks >= 1);
        let points = loaded.detail["points"].as_array().unwrap();
        for (i, (p, spec)) in points.iter().zip(&s.rally).enumerate() {
            assert_eq!(p["site"], format!("rally {}", i + 1));
            assert_eq!(p["alt_ref"], alt_ref, "{scenario}: {p}");
            // The ground's elevation, back through the item's frame.
            let ground_m = s.origin.alt_m + spec.height_m.unwrap_or(s.terrain.height_m);
            let e = p["elevation_m"].as_f64().unwrap();
            assert!((e - ground_m).abs() < 0.6, "{scenario}: {e} vs {ground_m}");
        }
        // STATUSTEXT to the ground station.
        let said: Vec<String> = statustexts(&r).into_iter().map(|(_, _, t)| t).collect();
        let loaded_text = format!("MASC: {} rally fields loaded", s.rally.len());
        assert!(said.contains(&loaded_text), "{loaded_text} in {said:?}");
        assert_eq!(loaded.detail["usable"], s.rally.len());
        // Planned over the rally fields, into the wind, and landed there.
        let chosen = r.intended_site().expect("a site chosen");
        assert!(
            chosen.starts_with("rally ") && !chosen.ends_with("(reverse)"),
            "{scenario}: {chosen}"
        );
        assert_eq!(
            r.report.outcome,
            masc::report::Outcome::Landed,
            "{scenario}: {:?}",
            r.report
        );
        let judged = r.report.site.clone().unwrap();
        assert!(
            judged.starts_with(&format!("{chosen} @")),
            "{judged} vs {chosen}"
        );
        let landed_towards = judged_heading_deg(&judged).unwrap();
        let off = masc::units::wrap_pi((landed_towards - wind_from_deg).to_radians()).to_degrees();
        assert!(
            off.abs() <= 15.0,
            "{scenario}: landed towards {landed_towards}°, wind from {wind_from_deg}°"
        );
    }
}

/// The rally-fields scenario flown with the daemon's own sites file as well
/// (`planner.sites_file` of the SITL parameters) and `overrides`.
fn rally_with_sites_file(overrides: &[(&str, &str)]) -> LoopRun {
    use masc::params::{DaemonParams, SiteSet};
    let scenario_path = root().join("params/scenarios/arduplane-sitl-rally-fields.toml");
    let scenario = Scenario::load(&scenario_path).unwrap();
    let profile = AircraftProfile::load(&mavlink_bridge::profile_path(
        &scenario_path,
        &scenario.aircraft,
        None,
    ))
    .unwrap();
    let overrides: Vec<(String, String)> = overrides
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let p = DaemonParams::load(&root().join(SITL), &overrides).unwrap();
    let daemon_profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    let sites = SiteSet::load(&p.sites_path().unwrap()).unwrap();
    let session = masc::daemon::Session::with_aircraft(p, daemon_profile, Some(sites));
    let bridge = mavlink_bridge::world::Bridge::new(scenario, profile, &BridgeOptions::default());
    fly(bridge, session)
}

#[test]
fn rally_fields_are_weighed_with_the_sites_files_sites_and_can_be_switched_off() {
    let r = rally_with_sites_file(&[]);
    let sel = event(&r, "site_selected").unwrap();
    let names: Vec<&str> = sel.detail["sites"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["site"].as_str().unwrap())
        .collect();
    for want in [
        "cmac-west-field",
        "cmac-north-strip",
        "rally 1",
        "rally 1 (reverse)",
        "rally 3",
    ] {
        assert!(names.contains(&want), "{want} in {names:?}");
    }
    // Switched off: no download is even asked for; the file's sites alone.
    let r = rally_with_sites_file(&[("sites.use_rally_points", "false")]);
    assert_eq!(r.face.rally_list_requests, 0);
    assert!(event(&r, "rally_points_loaded").is_none());
    let sel = event(&r, "site_selected").unwrap();
    assert!(sel.detail["sites"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| !s["site"].as_str().unwrap().starts_with("rally")));
}
