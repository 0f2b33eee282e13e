//! The X-Plane backend: X-Plane 11/12 over its UDP protocol (port 49000):
//! `RREF` subscriptions for the state, `DREF` writes for the controls, the
//! engine failure and the weather. X-Plane runs in real time; the bridge
//! paces itself at 1× and reads whatever arrived since the last step.
//!
//! Packet layouts, from X-Plane's "Exchanging Data with X-Plane":
//! - `RREF\0` + i32 frequency (Hz, 0 = stop) + i32 index + 400-byte
//!   NUL-padded dataref name → X-Plane answers `RREF` + one byte, then
//!   (i32 index, f32 value) pairs, little-endian, at that frequency;
//! - `DREF\0` + f32 value + 500-byte NUL-padded dataref name (array
//!   elements as `name[i]`).
//!
//! X-Plane may start after the bridge, restart mid-flight or lose packets:
//! an X-Plane that forgets its subscriptions simply stops sending. So when
//! nothing arrived for `SILENT_AFTER_S`, the plant says it is not fresh (the
//! face then withholds the state: the daemon's staleness guard stops it
//! commanding on a frozen picture) and re-sends the subscriptions, the
//! control overrides and the engine's failure state every
//! `RESUBSCRIBE_EVERY_S` until X-Plane answers again with every dataref.
//!
//! **Never tried against a real X-Plane** (it cannot be installed here): the
//! byte layouts are tested against the documented format, every dataref
//! against X-Plane 12.1's own catalogue (../shared/xplane/DataRefs.txt), and
//! the backend end to end against a fake X-Plane on loopback.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use masc::geo::{Geodetic, LocalFrame};
use masc::model::weather::WindSample;
use masc::units::{wrap_pi, G_MPS2, KTS_TO_MPS};

use crate::loops::{AttitudeLoops, LoopState};
use crate::plant::{Demand, Plant, Truth};

/// Length of a dataref name field in an RREF request.
pub const RREF_NAME_LEN: usize = 400;
/// ... and in a DREF write.
pub const DREF_NAME_LEN: usize = 500;

/// The state the bridge subscribes to, by RREF index: (dataref, what it is).
pub const SUBSCRIBED: [&str; 17] = [
    "sim/flightmodel/position/latitude",                // 0 deg
    "sim/flightmodel/position/longitude",               // 1 deg
    "sim/flightmodel/position/elevation",               // 2 m MSL
    "sim/flightmodel/position/local_vx",                // 3 m/s, OpenGL east
    "sim/flightmodel/position/local_vy",                // 4 m/s, up
    "sim/flightmodel/position/local_vz",                // 5 m/s, south
    "sim/flightmodel/position/phi",                     // 6 deg
    "sim/flightmodel/position/theta",                   // 7 deg
    "sim/flightmodel/position/true_psi",                // 8 deg
    "sim/flightmodel/position/P",                       // 9 deg/s
    "sim/flightmodel/position/Q",                       // 10 deg/s
    "sim/flightmodel/position/R",                       // 11 deg/s
    "sim/flightmodel/position/indicated_airspeed",      // 12 kias
    "sim/flightmodel/position/true_airspeed",           // 13 m/s
    "sim/cockpit2/engine/indicators/prop_speed_rpm[0]", // 14 rpm
    "sim/flightmodel/forces/g_axil",                    // 15 g along the body
    "sim/flightmodel/failures/onground_any",            // 16 0/1
];

/// Datarefs the bridge writes.
pub const WRITTEN: [&str; 12] = [
    "sim/operation/override/override_joystick",
    "sim/operation/override/override_throttles",
    "sim/joystick/yoke_roll_ratio",
    "sim/joystick/yoke_pitch_ratio",
    "sim/joystick/yoke_heading_ratio",
    "sim/cockpit2/engine/actuators/throttle_ratio_all",
    "sim/operation/failures/rel_engfai0",
    "sim/weather/region/update_immediately",
    "sim/weather/region/wind_speed_msc[0]",
    "sim/weather/region/wind_direction_degt[0]",
    "sim/weather/region/turbulence[0]",
    "sim/weather/region/wind_altitude_msl_m[0]",
];

/// X-Plane's failure enum value for "inoperative now".
const FAILURE_NOW: f32 = 6.0;

/// Subscription rate, Hz (the bridge steps at 50 Hz).
const RREF_HZ: i32 = 50;
/// Wall time without a packet after which X-Plane counts as silent: 25
/// packets at 50 Hz, far beyond a lost datagram or a frame-rate stutter.
pub const SILENT_AFTER_S: f64 = 0.5;
/// While silent (or not yet heard), the subscriptions are re-sent this often.
pub const RESUBSCRIBE_EVERY_S: f64 = 1.0;
/// While waiting for X-Plane at the start, "waiting" is said this often.
const WAITING_MESSAGE_EVERY_S: f64 = 5.0;

/// An RREF subscription request.
pub fn rref(freq_hz: i32, index: i32, name: &str) -> Vec<u8> {
    let mut b = Vec::with_capacity(5 + 8 + RREF_NAME_LEN);
    b.extend_from_slice(b"RREF\0");
    b.extend_from_slice(&freq_hz.to_le_bytes());
    b.extend_from_slice(&index.to_le_bytes());
    b.extend(padded(name, RREF_NAME_LEN));
    b
}

/// A DREF write.
pub fn dref(value: f32, name: &str) -> Vec<u8> {
    let mut b = Vec::with_capacity(5 + 4 + DREF_NAME_LEN);
    b.extend_from_slice(b"DREF\0");
    b.extend_from_slice(&value.to_le_bytes());
    b.extend(padded(name, DREF_NAME_LEN));
    b
}

fn padded(name: &str, len: usize) -> Vec<u8> {
    // One NUL at least: the name is a C string.
    let mut v = name.as_bytes()[..name.len().min(len - 1)].to_vec();
    v.resize(len, 0);
    v
}

/// The (index, value) pairs of an RREF answer; `None` for anything else.
pub fn parse_rref(packet: &[u8]) -> Option<Vec<(i32, f32)>> {
    if packet.len() < 5 || &packet[..4] != b"RREF" || !(packet.len() - 5).is_multiple_of(8) {
        return None;
    }
    Some(
        packet[5..]
            .chunks_exact(8)
            .map(|c| {
                let i = i32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                let v = f32::from_le_bytes([c[4], c[5], c[6], c[7]]);
                (i, v)
            })
            .collect(),
    )
}

#[derive(Debug, thiserror::Error)]
pub enum XplaneError {
    #[error("cannot open the X-Plane socket: {0}")]
    Socket(#[source] std::io::Error),
    #[error(
        "no answer from X-Plane at {addr} within {secs} s (is it running, with UDP on 49000?)"
    )]
    Silent { addr: SocketAddr, secs: f64 },
}

/// Whether X-Plane is answering, as the plant last saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    /// Every dataref arrived, the last packet within `SILENT_AFTER_S`.
    Answering,
    /// Nothing for `SILENT_AFTER_S` (or a dataref still missing after it came
    /// back): the state is stale and subscriptions are being re-sent.
    Silent,
}

pub struct Xplane {
    sock: UdpSocket,
    addr: SocketAddr,
    frame: LocalFrame,
    origin_alt_m: f64,
    values: [f64; SUBSCRIBED.len()],
    seen: [bool; SUBSCRIBED.len()],
    loops: AttitudeLoops,
    engine_running: bool,
    last_weather_t_s: f64,
    t_s: f64,
    truth: Truth,
    wind_ne_mps: [f64; 2],
    link: Link,
    last_packet_at: Option<Instant>,
    silent_since: Instant,
    last_subscribe_at: Instant,
    pub packets_in: u64,
    pub packets_bad: u64,
    /// Subscription bursts sent (the first one included).
    pub subscriptions_sent: u64,
}

impl Xplane {
    /// Connects to X-Plane at `addr`, subscribes, takes over the controls
    /// and waits up to `wait_s` for the first complete state, re-subscribing
    /// every `RESUBSCRIBE_EVERY_S` (X-Plane may be started after the bridge:
    /// a request sent before it listened is lost).
    ///
    /// # Errors
    /// The socket cannot be opened, or X-Plane does not answer.
    pub fn connect(
        addr: SocketAddr,
        frame: LocalFrame,
        profile: &masc::params::AircraftProfile,
        wait_s: f64,
    ) -> Result<Self, XplaneError> {
        let sock = UdpSocket::bind("0.0.0.0:0").map_err(XplaneError::Socket)?;
        sock.set_nonblocking(true).map_err(XplaneError::Socket)?;
        let mut me = Self {
            sock,
            addr,
            origin_alt_m: frame.origin().alt_m,
            frame,
            values: [0.0; SUBSCRIBED.len()],
            seen: [false; SUBSCRIBED.len()],
            loops: AttitudeLoops::new(profile),
            engine_running: true,
            last_weather_t_s: f64::NEG_INFINITY,
            t_s: 0.0,
            truth: Truth {
                t_s: 0.0,
                north_m: 0.0,
                east_m: 0.0,
                height_m: 0.0,
                vel_ned_mps: [0.0; 3],
                roll_rad: 0.0,
                pitch_rad: 0.0,
                yaw_rad: 0.0,
                yaw_rate_radps: 0.0,
                airspeed_mps: 0.0,
                true_airspeed_mps: 0.0,
                rpm: 0.0,
                accel_x_mps2: 0.0,
                wind_ne_mps: [0.0, 0.0],
                wind_up_mps: 0.0,
            },
            wind_ne_mps: [0.0, 0.0],
            link: Link::Silent,
            last_packet_at: None,
            silent_since: Instant::now(),
            last_subscribe_at: Instant::now(),
            packets_in: 0,
            packets_bad: 0,
            subscriptions_sent: 0,
        };
        me.subscribe();
        let start = Instant::now();
        let deadline = start + Duration::from_secs_f64(wait_s);
        let mut next_message = start + Duration::from_secs_f64(WAITING_MESSAGE_EVERY_S);
        while !me.seen.iter().all(|s| *s) {
            let now = Instant::now();
            if now > deadline {
                return Err(XplaneError::Silent { addr, secs: wait_s });
            }
            if now >= next_message {
                next_message += Duration::from_secs_f64(WAITING_MESSAGE_EVERY_S);
                tracing::info!(%addr, waited_s = (now - start).as_secs_f64().round(), "waiting for X-Plane (is it running, with UDP on 49000?)");
            }
            if now - me.last_subscribe_at >= Duration::from_secs_f64(RESUBSCRIBE_EVERY_S) {
                me.subscribe();
            }
            me.receive();
            std::thread::sleep(Duration::from_millis(5));
        }
        me.link = Link::Answering;
        me.update_truth(0.02);
        tracing::info!(%addr, after_s = start.elapsed().as_secs_f64(), "X-Plane answers");
        Ok(me)
    }

    /// Whether X-Plane's state is current (false while it is silent).
    #[must_use]
    pub fn answering(&self) -> bool {
        self.link == Link::Answering
    }

    /// Everything X-Plane forgets when it restarts: the state subscriptions,
    /// the control overrides, the engine's failure state; the weather
    /// follows at the next step.
    fn subscribe(&mut self) {
        for (i, name) in SUBSCRIBED.iter().enumerate() {
            self.send(&rref(RREF_HZ, i as i32, name));
        }
        for name in &WRITTEN[..2] {
            self.send(&dref(1.0, name));
        }
        if !self.engine_running {
            self.send(&dref(FAILURE_NOW, WRITTEN[6]));
        }
        self.last_weather_t_s = f64::NEG_INFINITY;
        self.last_subscribe_at = Instant::now();
        self.subscriptions_sent += 1;
    }

    /// Follows X-Plane going silent and coming back (see the module's notes).
    fn watch_link(&mut self) {
        let now = Instant::now();
        let quiet = self
            .last_packet_at
            .is_none_or(|at| now - at > Duration::from_secs_f64(SILENT_AFTER_S));
        match self.link {
            Link::Answering if quiet => {
                self.link = Link::Silent;
                self.silent_since = now;
                // A restarted X-Plane may answer only part of what is asked
                // at first: fresh again only once every dataref is back.
                self.seen = [false; SUBSCRIBED.len()];
                tracing::warn!(addr = %self.addr, silent_s = SILENT_AFTER_S, "X-Plane is silent: state withheld, re-subscribing every {RESUBSCRIBE_EVERY_S} s");
                self.subscribe();
            }
            Link::Silent if !quiet && self.seen.iter().all(|s| *s) => {
                self.link = Link::Answering;
                // The yaw rate is differenced from the last state: not
                // across the silence.
                self.truth.yaw_rad = wrap_pi(self.values[8].to_radians());
                tracing::info!(addr = %self.addr, silent_for_s = (now - self.silent_since).as_secs_f64(), "X-Plane answers again");
                // Its first answer may come from a fresh start that forgot
                // the overrides sent with the subscription: send them again.
                self.subscribe();
            }
            Link::Silent
                if now - self.last_subscribe_at >= Duration::from_secs_f64(RESUBSCRIBE_EVERY_S) =>
            {
                self.subscribe();
            }
            _ => {}
        }
    }

    fn send(&self, bytes: &[u8]) {
        // A lost datagram is repeated by the next step; never fatal.
        let _ = self.sock.send_to(bytes, self.addr);
    }

    fn receive(&mut self) {
        let mut buf = [0u8; 2048];
        while let Ok((n, _)) = self.sock.recv_from(&mut buf) {
            match parse_rref(&buf[..n]) {
                Some(pairs) => {
                    self.packets_in += 1;
                    self.last_packet_at = Some(Instant::now());
                    for (i, v) in pairs {
                        if let Some(slot) =
                            usize::try_from(i).ok().filter(|i| *i < SUBSCRIBED.len())
                        {
                            if v.is_finite() {
                                self.values[slot] = f64::from(v);
                                self.seen[slot] = true;
                            }
                        }
                    }
                }
                None => self.packets_bad += 1,
            }
        }
    }

    fn update_truth(&mut self, dt_s: f64) {
        let v = &self.values;
        let g = Geodetic::from_deg(v[0], v[1], v[2]);
        let local = self.frame.local_from_geodetic(&g);
        let yaw = wrap_pi(v[8].to_radians());
        // OpenGL: x east, y up, z south.
        let vel_ned = [-v[5], v[3], -v[4]];
        self.truth = Truth {
            t_s: self.t_s,
            north_m: local.north_m,
            east_m: local.east_m,
            height_m: v[2] - self.origin_alt_m,
            vel_ned_mps: vel_ned,
            roll_rad: v[6].to_radians(),
            pitch_rad: v[7].to_radians(),
            yaw_rad: yaw,
            yaw_rate_radps: wrap_pi(yaw - self.truth.yaw_rad) / dt_s.max(1e-3),
            airspeed_mps: v[12] * KTS_TO_MPS,
            true_airspeed_mps: v[13],
            rpm: v[14],
            // g_axil is the load along the body, forward positive.
            accel_x_mps2: v[15] * G_MPS2,
            wind_ne_mps: self.wind_ne_mps,
            // Only the horizontal wind is written to X-Plane.
            wind_up_mps: 0.0,
        };
    }
}

impl Plant for Xplane {
    fn step(&mut self, d: &Demand, wind: WindSample, dt_s: f64) {
        self.t_s += dt_s;
        self.receive();
        self.watch_link();
        if !self.answering() {
            // Neither judged nor flown on a frozen state: the loops'
            // integrators would wind up, and X-Plane holds the last controls.
            return;
        }
        self.update_truth(dt_s);
        let v = self.values;
        let st = LoopState {
            roll_rad: v[6].to_radians(),
            pitch_rad: v[7].to_radians(),
            rates_radps: [v[9].to_radians(), v[10].to_radians(), v[11].to_radians()],
            beta_rad: 0.0,
            height_m: self.truth.height_m,
            climb_mps: -self.truth.vel_ned_mps[2],
            airspeed_mps: self.truth.airspeed_mps,
            true_airspeed_mps: self.truth.true_airspeed_mps,
            engine_running: self.engine_running,
        };
        let (surfaces, throttle) = self.loops.surfaces(d, &st, dt_s);
        // X-Plane's yoke pitch ratio is positive nose up; the loops' elevator
        // follows JSBSim's (positive nose down).
        self.send(&dref(surfaces[0] as f32, WRITTEN[2]));
        self.send(&dref(-surfaces[1] as f32, WRITTEN[3]));
        self.send(&dref(surfaces[2] as f32, WRITTEN[4]));
        self.send(&dref(throttle as f32, WRITTEN[5]));
        // Weather once a second (X-Plane 12's region weather, lowest layer).
        if self.t_s - self.last_weather_t_s >= 1.0 {
            self.last_weather_t_s = self.t_s;
            self.wind_ne_mps = wind.ne_mps;
            let [n, e] = wind.ne_mps;
            let speed_kts = n.hypot(e) / KTS_TO_MPS;
            let from_deg = masc::units::wind_from_rad([n, e]).to_degrees();
            self.send(&dref(1.0, WRITTEN[7]));
            self.send(&dref(speed_kts as f32, WRITTEN[8]));
            self.send(&dref(from_deg as f32, WRITTEN[9]));
            self.send(&dref(
                (self.origin_alt_m + self.truth.height_m) as f32,
                WRITTEN[11],
            ));
        }
    }

    fn truth(&self) -> Truth {
        self.truth
    }

    fn fail_engine(&mut self, _thrust_fraction: f64) {
        self.engine_running = false;
        self.send(&dref(FAILURE_NOW, WRITTEN[6]));
    }

    fn restore_engine(&mut self) {
        self.engine_running = true;
        self.send(&dref(0.0, WRITTEN[6]));
    }

    fn name(&self) -> &'static str {
        "xplane"
    }

    fn fresh(&self) -> bool {
        self.answering()
    }

    fn on_ground(&self) -> Option<bool> {
        Some(self.values[16] > 0.5)
    }
}

impl Drop for Xplane {
    fn drop(&mut self) {
        // Unsubscribe and give the controls back.
        for (i, name) in SUBSCRIBED.iter().enumerate() {
            self.send(&rref(0, i as i32, name));
        }
        for name in &WRITTEN[..2] {
            self.send(&dref(0.0, name));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rref_and_dref_have_the_documented_layout() {
        let r = rref(50, 7, "sim/flightmodel/position/phi");
        assert_eq!(r.len(), 5 + 4 + 4 + 400);
        assert_eq!(&r[..5], b"RREF\0");
        assert_eq!(&r[5..9], &50i32.to_le_bytes());
        assert_eq!(&r[9..13], &7i32.to_le_bytes());
        assert_eq!(&r[13..13 + 28], b"sim/flightmodel/position/phi");
        assert!(r[13 + 28..].iter().all(|b| *b == 0));
        let d = dref(0.25, "sim/joystick/yoke_roll_ratio");
        assert_eq!(d.len(), 5 + 4 + 500);
        assert_eq!(&d[..5], b"DREF\0");
        assert_eq!(&d[5..9], &0.25f32.to_le_bytes());
        assert_eq!(&d[9..9 + 28], b"sim/joystick/yoke_roll_ratio");
        assert_eq!(d[9 + 28], 0);
    }

    #[test]
    fn rref_answers_decode_and_anything_else_is_refused() {
        let mut p = b"RREF,".to_vec();
        for (i, v) in [(0i32, 47.5f32), (6, -12.25)] {
            p.extend_from_slice(&i.to_le_bytes());
            p.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(parse_rref(&p), Some(vec![(0, 47.5), (6, -12.25)]));
        assert_eq!(parse_rref(b"DATA*xxxx"), None);
        assert_eq!(parse_rref(&p[..p.len() - 3]), None, "truncated pair");
    }
}
