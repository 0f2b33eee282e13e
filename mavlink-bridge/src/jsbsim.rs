//! The JSBSim backend: JSBSim's flight dynamics (the `jsbsim` package from
//! PyPI with its c172p) driven through a small Python helper
//! (`jsbsim/helper.py`) on a line protocol over pipes, lock-stepped: one
//! round trip per bridge step, as fast as the CPU allows.
//!
//! Why a helper rather than JSBSim's own TCP `<input port>`: the helper runs
//! the module directly (measured here: 600 s of c172p in 0.6 s of CPU), needs
//! no edited copy of the aircraft file, opens no socket (the input port binds
//! every interface), and fails loudly on a bad command instead of silently.
//!
//! The bridge's own low-level loops ([`crate::loops`]) turn the autopilot's
//! roll and pitch targets into aileron and elevator, and keep the turn
//! coordinated with the rudder — as an autopilot's attitude controller would.
//!
//! Scenario → JSBSim: origin + initial north/east → `ic/lat-geod-deg`,
//! `ic/long-gc-deg`; origin alt + initial height → `ic/h-sl-ft`; terrain
//! height → `ic/terrain-elevation-ft`; heading → `ic/psi-true-deg`; airspeed
//! → `ic/vc-kts`; the steady wind, its shear with height and the gusts
//! (MASC's [`WindField`](masc::model::weather::WindField), seeded by
//! `weather.seed`, without its turbulence) → `atmosphere/wind-{north,east,
//! down}-fps` every step; the turbulence is JSBSim's own Milspec model (see
//! [`Milspec`]): `weather.turbulence_pct` → `atmosphere/turb-type` 3,
//! `atmosphere/turbulence/milspec/severity` and `…/windspeed_at_20ft_AGL-fps`,
//! `weather.seed` → `simulation/randomseed`. The failure: kind "stop" →
//! `fcs/mixture-cmd-norm` 0 (fuel cut: the engine stops and the propeller
//! spins down as measured); kind "partial" → `fcs/throttle-cmd-norm` capped
//! at `thrust_fraction` (the piston model's power follows the manifold
//! pressure, which follows the throttle); a recovery → both back.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use masc::geo::{Geodetic, LocalFrame, LocalPosition};
use masc::model::weather::WindSample;
use masc::units::wrap_pi;

use crate::loops::{AttitudeLoops, LoopState};
use crate::plant::{Demand, Plant, Truth};

#[derive(Debug, thiserror::Error)]
pub enum JsbsimError {
    #[error("cannot start the JSBSim helper with {python}: {source} (install it: python3 -m venv .venv && .venv/bin/pip install jsbsim)")]
    Spawn {
        python: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the JSBSim helper failed: {0}")]
    Helper(String),
}

/// Where the scenario starts, for the helper's initial conditions.
#[derive(Debug, Clone, Copy)]
pub struct JsbsimStart {
    pub frame: LocalFrame,
    pub north_m: f64,
    pub east_m: f64,
    pub height_m: f64,
    pub heading_rad: f64,
    pub airspeed_mps: f64,
    pub terrain_height_m: f64,
    pub wind_ne_mps: [f64; 2],
    pub turbulence: Option<Milspec>,
}

/// JSBSim's Milspec (MIL-F-8785C / MIL-HDBK-1797) turbulence for a
/// scenario's `turbulence_pct`.
///
/// Milspec's intensity comes from two inputs: below 1000 ft above the
/// ground from the wind at 20 ft (σ_w = 0.1 · W20), above 2000 ft from a
/// severity (probability-of-exceedance index 1–7), blended between. So that
/// one scenario means the same on both backends:
/// - W20 is the larger of the scenario's steady wind near the ground and
///   the wind whose σ_w equals the built-in model's vertical σ for that
///   percentage (0.05 m/s per percent, so W20 = 0.5 m/s per percent);
/// - the severity is the one whose horizontal σ at altitude is nearest to
///   the built-in model's, 0.1 m/s per percent; the σ per severity is
///   [`MILSPEC_SIGMA_MPS`], measured here. Severity is an integer in
///   JSBSim, so the paper's 8–10 % (σ 0.8–1 m/s) get severity 2 (0.55 m/s):
///   weaker than the built-in model's. With severity 3 (1.75 m/s; nearest
///   on a log scale) two of the paper's five weather cases land short on
///   JSBSim (measured: 699 m and 316 m): the planner has no turbulence
///   margin yet (see the validation issue).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Milspec {
    pub severity: u8,
    pub w20_mps: f64,
    pub seed: u64,
}

/// Horizontal turbulence σ by Milspec severity 1–7, m/s: JSBSim 1.3.3's
/// c172p at 2000 m, 90 s per severity (the mean of north and east).
pub const MILSPEC_SIGMA_MPS: [f64; 7] = [0.13, 0.55, 1.75, 2.56, 3.75, 5.5, 6.9];

/// The severity whose σ is nearest to `sigma_mps`.
fn nearest_severity(sigma_mps: f64) -> u8 {
    let best = MILSPEC_SIGMA_MPS
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - sigma_mps).abs().total_cmp(&(b.1 - sigma_mps).abs()))
        .map_or(0, |(i, _)| i);
    best as u8 + 1
}

impl Milspec {
    pub fn from_weather(
        w: &masc::params::scenario::Weather,
        field: &masc::model::weather::WindField,
        terrain_height_m: f64,
    ) -> Option<Self> {
        if w.turbulence_pct <= 0.0 {
            return None;
        }
        let at_20ft = field.mean_ne_mps(terrain_height_m + 6.1);
        let ground_wind_mps = at_20ft[0].hypot(at_20ft[1]);
        Some(Self {
            severity: nearest_severity(0.1 * w.turbulence_pct),
            w20_mps: ground_wind_mps.max(0.5 * w.turbulence_pct),
            seed: w.seed,
        })
    }
}

/// JSBSim's integration step, s (about; set to divide the bridge's step).
const JSBSIM_DT_S: f64 = 0.01;
pub struct Jsbsim {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    frame: LocalFrame,
    origin_alt_m: f64,
    /// JSBSim iterations per bridge step.
    per_step: u32,
    mixture: f64,
    loops: AttitudeLoops,
    engine_running: bool,
    /// Largest throttle the engine takes (a partial failure), 0–1.
    throttle_cap: f64,
    /// JSBSim makes the turbulence (Milspec), not the wind it is given.
    milspec: bool,
    truth: Truth,
    wow: bool,
    beta_rad: f64,
    /// Body rates p, q, r, rad/s.
    rates_radps: [f64; 3],
    /// The helper died: the run ends (the world reports it).
    pub failed: Option<String>,
    line: String,
}

impl Jsbsim {
    /// Starts the helper with `python` and trims the aircraft at `start`.
    ///
    /// # Errors
    /// The helper cannot start, JSBSim is not installed, or it answers nonsense.
    pub fn new(
        python: &str,
        start: &JsbsimStart,
        profile: &masc::params::AircraftProfile,
        step_s: f64,
    ) -> Result<Self, JsbsimError> {
        let helper = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("jsbsim/helper.py");
        let mut child = Command::new(python)
            .arg(&helper)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|source| JsbsimError::Spawn {
                python: python.to_string(),
                source,
            })?;
        let stdin = child
            .stdin
            .take()
            .ok_or_else(|| JsbsimError::Helper("no stdin".into()))?;
        let stdout = BufReader::new(
            child
                .stdout
                .take()
                .ok_or_else(|| JsbsimError::Helper("no stdout".into()))?,
        );
        let origin_alt_m = start.frame.origin().alt_m;
        let g = start.frame.geodetic_from_local(&LocalPosition {
            north_m: start.north_m,
            east_m: start.east_m,
            height_m: start.height_m,
        });
        let mut me = Self {
            child,
            stdin,
            stdout,
            frame: start.frame,
            origin_alt_m,
            per_step: 1,
            mixture: 1.0,
            loops: AttitudeLoops::new(profile),
            engine_running: true,
            throttle_cap: 1.0,
            milspec: start.turbulence.is_some(),
            truth: Truth {
                t_s: 0.0,
                north_m: start.north_m,
                east_m: start.east_m,
                height_m: start.height_m,
                vel_ned_mps: [0.0; 3],
                roll_rad: 0.0,
                pitch_rad: 0.0,
                yaw_rad: start.heading_rad,
                yaw_rate_radps: 0.0,
                airspeed_mps: start.airspeed_mps,
                true_airspeed_mps: start.airspeed_mps,
                rpm: 0.0,
                accel_x_mps2: 0.0,
                wind_ne_mps: start.wind_ne_mps,
                wind_up_mps: 0.0,
            },
            wow: false,
            beta_rad: 0.0,
            rates_radps: [0.0; 3],
            failed: None,
            line: String::new(),
        };
        // 100 Hz, a whole number of iterations per bridge step.
        let per_step = (step_s / JSBSIM_DT_S).round().max(1.0);
        let init = serde_json::json!({
            "model": "c172p",
            "dt_s": step_s / per_step,
            "lat_deg": g.lat_deg(),
            "lon_deg": g.lon_deg(),
            "h_sl_m": g.alt_m,
            "psi_deg": masc::units::wrap_2pi(start.heading_rad).to_degrees(),
            "vc_mps": start.airspeed_mps,
            "terrain_sl_m": origin_alt_m + start.terrain_height_m,
            "throttle": profile.engine.cruise_throttle_frac,
            "wind_ned_mps": [start.wind_ne_mps[0], start.wind_ne_mps[1], 0.0],
            "turbulence": start.turbulence,
        });
        let reply = me.call(&format!("init {init}"))?;
        let v: Vec<f64> = reply
            .strip_prefix("ok ")
            .ok_or_else(|| JsbsimError::Helper(reply.clone()))?
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if v.len() < 5 {
            return Err(JsbsimError::Helper(format!("bad init reply: {reply}")));
        }
        me.per_step = ((step_s / v[0]).round() as u32).max(1);
        if (f64::from(me.per_step) * v[0] - step_s).abs() > 1e-9 {
            return Err(JsbsimError::Helper(format!(
                "JSBSim runs at dt {} s, which does not divide the bridge step {step_s} s",
                v[0]
            )));
        }
        me.mixture = v[2];
        me.loops.cruise_throttle = v[1];
        me.loops.pitch_trim_rad = v[4];
        // One zero-length read of the state (in the start's wind: a zero
        // here would also be written to JSBSim's wind for that instant).
        let wind = [start.wind_ne_mps[0], start.wind_ne_mps[1], 0.0];
        me.exchange(0, [0.0; 3], me.loops.cruise_throttle, wind)?;
        Ok(me)
    }

    fn call(&mut self, cmd: &str) -> Result<String, JsbsimError> {
        writeln!(self.stdin, "{cmd}").map_err(|e| JsbsimError::Helper(e.to_string()))?;
        self.stdin
            .flush()
            .map_err(|e| JsbsimError::Helper(e.to_string()))?;
        self.line.clear();
        let n = self
            .stdout
            .read_line(&mut self.line)
            .map_err(|e| JsbsimError::Helper(e.to_string()))?;
        if n == 0 {
            return Err(JsbsimError::Helper("the helper exited".into()));
        }
        if self.line.starts_with("error") {
            return Err(JsbsimError::Helper(self.line.trim().to_string()));
        }
        Ok(self.line.trim().to_string())
    }

    fn exchange(
        &mut self,
        n: u32,
        surfaces: [f64; 3],
        throttle: f64,
        wind_ned: [f64; 3],
    ) -> Result<(), JsbsimError> {
        let mixture = if self.engine_running {
            self.mixture
        } else {
            0.0
        };
        let reply = self.call(&format!(
            "step {n} {:.5} {:.5} {:.5} {:.4} {:.3} {:.4} {:.4} {:.4}",
            surfaces[0],
            surfaces[1],
            surfaces[2],
            throttle,
            mixture,
            wind_ned[0],
            wind_ned[1],
            wind_ned[2]
        ))?;
        let v: Vec<f64> = reply
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if v.len() < 23 {
            return Err(JsbsimError::Helper(format!("bad state: {reply}")));
        }
        let g = Geodetic::from_deg(v[1], v[2], v[3]);
        let local = self.frame.local_from_geodetic(&g);
        let dt = (v[0] - self.truth.t_s).max(1e-6);
        let yaw = wrap_pi(v[9]);
        self.truth = Truth {
            t_s: v[0],
            north_m: local.north_m,
            east_m: local.east_m,
            height_m: v[3] - self.origin_alt_m,
            vel_ned_mps: [v[4], v[5], v[6]],
            roll_rad: v[7],
            pitch_rad: v[8],
            yaw_rad: yaw,
            yaw_rate_radps: wrap_pi(yaw - self.truth.yaw_rad) / dt,
            airspeed_mps: v[13],
            true_airspeed_mps: v[14],
            rpm: v[15],
            accel_x_mps2: v[16],
            // What the air did: the wind given plus JSBSim's turbulence.
            wind_ne_mps: [wind_ned[0] + v[20], wind_ned[1] + v[21]],
            wind_up_mps: -(wind_ned[2] + v[22]),
        };
        self.wow = v[17] > 0.5;
        self.beta_rad = v[19];
        self.rates_radps = [v[10], v[11], v[12]];
        Ok(())
    }

    /// The step with its error: a dead helper ends the run (the world
    /// reports it), it never panics.
    fn try_step(&mut self, d: &Demand, wind: WindSample, dt_s: f64) -> Result<(), JsbsimError> {
        let t = self.truth;
        let st = LoopState {
            roll_rad: t.roll_rad,
            pitch_rad: t.pitch_rad,
            rates_radps: self.rates_radps,
            beta_rad: self.beta_rad,
            height_m: t.height_m,
            climb_mps: -t.vel_ned_mps[2],
            airspeed_mps: t.airspeed_mps,
            true_airspeed_mps: t.true_airspeed_mps,
            engine_running: self.engine_running,
        };
        let (surfaces, throttle) = self.loops.surfaces(d, &st, dt_s);
        self.exchange(
            self.per_step,
            surfaces,
            throttle.min(self.throttle_cap),
            [wind.ne_mps[0], wind.ne_mps[1], -wind.up_mps],
        )
    }
}

impl Plant for Jsbsim {
    fn step(&mut self, demand: &Demand, wind: WindSample, dt_s: f64) {
        if self.failed.is_some() {
            return;
        }
        if let Err(e) = self.try_step(demand, wind, dt_s) {
            tracing::error!(error = %e, "JSBSim helper failed; the run ends");
            self.failed = Some(e.to_string());
        }
    }

    fn truth(&self) -> Truth {
        self.truth
    }

    fn fail_engine(&mut self, thrust_fraction: f64) {
        if thrust_fraction > 0.0 {
            // A partial failure: the engine runs but cannot be opened up.
            self.throttle_cap = thrust_fraction.min(1.0);
        } else {
            // A fuel cut: the engine stops, the propeller spins down as measured.
            self.engine_running = false;
        }
    }

    fn restore_engine(&mut self) {
        self.engine_running = true;
        self.throttle_cap = 1.0;
    }

    fn own_turbulence(&self) -> bool {
        self.milspec
    }

    fn cruise_throttle_frac(&self) -> Option<f64> {
        Some(self.loops.cruise_throttle)
    }

    fn name(&self) -> &'static str {
        "jsbsim"
    }

    fn on_ground(&self) -> Option<bool> {
        Some(self.wow)
    }

    fn broken(&self) -> Option<String> {
        self.failed.clone()
    }
}

impl Drop for Jsbsim {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}
