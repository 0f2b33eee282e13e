//! One scenario run: the plant, the autopilot face, the weather, the
//! engine failure and the pilot the scenario orders, and the truth the
//! report is written from. Stepped by the caller (the UDP loop in `main`,
//! or a test driving the daemon's session in the same process).

use masc::geo::{Geodetic, LocalFrame, LocalPosition};
use masc::guidance::Runway;
use masc::link::MavMessage;
use masc::model::weather::{Rng, WindField};
use masc::model::GliderState;
use masc::params::scenario::FailureKind;
use masc::params::{AircraftProfile, Scenario};
use masc::planner::Candidate;
use masc::report::{judge_contact, Contact, Outcome, RunReport};
use masc::units::wrap_pi;
use mavlink::dialects::ardupilotmega::{MavSeverity, HOME_POSITION_DATA, STATUSTEXT_DATA};

use crate::face::{Face, FaceConfig, FaceKind, Published, RallyOnBoard};
use crate::flightlog::LogRow;
use crate::plant::{Builtin, Plant, Truth, STEP_S};

/// Options beyond the scenario.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    pub face: FaceKind,
    /// Gaussian sensor noise on what is published (not on the truth).
    pub noise: bool,
    /// ArduPlane AIRSPEED_MIN, m/s (default 10, ArduPlane's own default).
    pub airspeed_min_mps: f64,
    pub stall_prevention: bool,
    /// Test hooks of the face (see [`FaceConfig`]).
    pub refuse_guided: u32,
    pub ack_without_switch: bool,
    pub rc5_high_at_s: Option<f64>,
    /// Whose turbulence the JSBSim backend flies in.
    pub jsbsim_turbulence: JsbsimTurbulence,
    /// Keep a [flight log](crate::flightlog) row this often (simulated s);
    /// `None`: no log.
    pub log_period_s: Option<f64>,
}

/// The JSBSim backend's turbulence: JSBSim's own Milspec model (the
/// default: the higher-fidelity bench), or the built-in model's
/// Gauss–Markov turbulence fed in as wind (what the paper-scenario tests
/// fly; see [`crate::jsbsim::Milspec`] for why).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum JsbsimTurbulence {
    #[default]
    Milspec,
    Masc,
}

impl Default for BridgeOptions {
    fn default() -> Self {
        Self {
            face: FaceKind::ArduPlane,
            noise: false,
            airspeed_min_mps: 10.0,
            stall_prevention: true,
            refuse_guided: 0,
            ack_without_switch: false,
            rc5_high_at_s: None,
            jsbsim_turbulence: JsbsimTurbulence::default(),
            log_period_s: None,
        }
    }
}

/// The face's clock (`time_boot_ms`) reads this much when the scenario's
/// clock starts: the autopilot booted before the flight.
pub const BOOT_OFFSET_S: f64 = 120.0;

/// Noise standard deviations when enabled.
const NOISE_ATTITUDE_RAD: f64 = 0.003;
const NOISE_POSITION_M: f64 = 0.3;
const NOISE_AIRSPEED_MPS: f64 = 0.2;
const NOISE_ACCEL_MPS2: f64 = 0.05;

pub struct Bridge {
    scenario: Scenario,
    profile: AircraftProfile,
    plant: Box<dyn Plant + Send>,
    pub face: Face,
    weather: WindField,
    frame: LocalFrame,
    home: Geodetic,
    runways: Vec<(String, Runway)>,
    noise: Option<Rng>,
    t_s: f64,
    failed: bool,
    recovered: bool,
    pilot_done: bool,
    report: RunReport,
    finished: bool,
    /// The plant's state was current at the last step (see `Plant::fresh`).
    plant_fresh: bool,
    /// Truth samples for plots and tests: (t, north, east, height), 1 Hz.
    pub track: Vec<[f64; 4]>,
    log_period_s: Option<f64>,
    /// The flight log, when `BridgeOptions::log_period_s` asks for one.
    pub log: Vec<LogRow>,
}

impl Bridge {
    /// A run on the built-in plant.
    pub fn new(scenario: Scenario, profile: AircraftProfile, opts: &BridgeOptions) -> Self {
        let start = Self::start_state(&scenario);
        let plant = Builtin::new(&profile, start, scenario.origin.alt_m);
        Self::with_plant(scenario, profile, opts, Box::new(plant))
    }

    /// A run on JSBSim through its helper, started with `python`.
    ///
    /// # Errors
    /// The helper cannot start or JSBSim cannot trim the initial state.
    pub fn jsbsim(
        scenario: Scenario,
        profile: AircraftProfile,
        opts: &BridgeOptions,
        python: &str,
    ) -> Result<Self, crate::jsbsim::JsbsimError> {
        let s = Self::start_state(&scenario);
        let weather = WindField::new(&scenario.weather, s.height_m, scenario.terrain.height_m);
        let start = crate::jsbsim::JsbsimStart {
            frame: scenario.frame(),
            north_m: s.north_m,
            east_m: s.east_m,
            height_m: s.height_m,
            heading_rad: s.heading_rad,
            airspeed_mps: s.airspeed_mps,
            terrain_height_m: scenario.terrain.height_m,
            wind_ne_mps: weather.mean_ne_mps(s.height_m),
            turbulence: match opts.jsbsim_turbulence {
                JsbsimTurbulence::Milspec => crate::jsbsim::Milspec::from_weather(
                    &scenario.weather,
                    &weather,
                    scenario.terrain.height_m,
                ),
                JsbsimTurbulence::Masc => None,
            },
        };
        let plant = crate::jsbsim::Jsbsim::new(python, &start, &profile, STEP_S)?;
        Ok(Self::with_plant(scenario, profile, opts, Box::new(plant)))
    }

    /// A run on X-Plane at `addr` (real time). X-Plane must already fly the
    /// scenario's aircraft at its initial state (the bridge does not place it).
    ///
    /// It may be started after the bridge: the bridge waits up to `wait_s`.
    ///
    /// # Errors
    /// X-Plane does not answer within `wait_s`.
    pub fn xplane(
        scenario: Scenario,
        profile: AircraftProfile,
        opts: &BridgeOptions,
        addr: std::net::SocketAddr,
        wait_s: f64,
    ) -> Result<Self, crate::xplane::XplaneError> {
        let plant = crate::xplane::Xplane::connect(addr, scenario.frame(), &profile, wait_s)?;
        Ok(Self::with_plant(scenario, profile, opts, Box::new(plant)))
    }

    /// The scenario's initial state, engine running, in its local frame.
    fn start_state(scenario: &Scenario) -> GliderState {
        let i = scenario.initial;
        let heading = wrap_pi(scenario.initial_heading_rad());
        let weather = WindField::new(&scenario.weather, i.height_m, scenario.terrain.height_m);
        let w = weather.mean_ne_mps(i.height_m);
        let v_tas = masc::model::atmosphere::tas_from_eas(
            i.airspeed_mps,
            scenario.origin.alt_m + i.height_m,
        );
        GliderState {
            t_s: 0.0,
            north_m: i.north_m,
            east_m: i.east_m,
            height_m: i.height_m,
            heading_rad: heading,
            bank_rad: 0.0,
            airspeed_mps: i.airspeed_mps,
            climb_mps: 0.0,
            vel_ne_mps: [v_tas * heading.cos() + w[0], v_tas * heading.sin() + w[1]],
        }
    }

    pub fn with_plant(
        scenario: Scenario,
        profile: AircraftProfile,
        opts: &BridgeOptions,
        plant: Box<dyn Plant + Send>,
    ) -> Self {
        let frame = scenario.frame();
        let i = scenario.initial;
        let heading = wrap_pi(scenario.initial_heading_rad());
        let mut plant_weather = scenario.weather;
        if plant.own_turbulence() {
            plant_weather.turbulence_pct = 0.0;
        }
        let weather = WindField::new(&plant_weather, i.height_m, scenario.terrain.height_m);
        let cfg = FaceConfig {
            airspeed_min_mps: opts.airspeed_min_mps,
            stall_prevention: opts.stall_prevention,
            roll_limit_rad: 65f64.to_radians(),
            pitch_min_rad: (-20f64).to_radians(),
            pitch_max_rad: 25f64.to_radians(),
            cruise_throttle_frac: profile.engine.cruise_throttle_frac,
            cruise_airspeed_mps: i.airspeed_mps,
            boot_offset_s: BOOT_OFFSET_S,
            refuse_guided: opts.refuse_guided,
            ack_without_switch: opts.ack_without_switch,
            rc5_high_at_s: opts.rc5_high_at_s,
        };
        let mut face = Face::new(opts.face, cfg, heading);
        if let Some(th) = plant.cruise_throttle_frac() {
            face.set_cruise_throttle(th);
        }
        face.set_manoeuvres(scenario.manoeuvres.clone());
        // Home on the ground below the origin.
        let home = frame.geodetic_from_local(&LocalPosition {
            north_m: 0.0,
            east_m: 0.0,
            height_m: scenario.terrain.height_m,
        });
        face.set_home(HOME_POSITION_DATA {
            latitude: (home.lat_deg() * 1e7).round() as i32,
            longitude: (home.lon_deg() * 1e7).round() as i32,
            altitude: (home.alt_m * 1000.0).round() as i32,
            q: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        });
        face.set_rally(
            scenario
                .rally
                .iter()
                .map(|r| {
                    let g = frame.geodetic_from_local(&r.ground(scenario.terrain.height_m));
                    RallyOnBoard {
                        lat_e7: (g.lat_deg() * 1e7).round() as i32,
                        lon_e7: (g.lon_deg() * 1e7).round() as i32,
                        ground_amsl_m: g.alt_m,
                    }
                })
                .collect(),
        );
        let mut runways: Vec<(String, Runway)> = scenario
            .sites()
            .iter()
            .flat_map(|s| Candidate::all_from_site(s, &frame, Some(&frame)))
            .map(|c| (c.name, c.runway))
            .collect();
        runways.extend(rally_field_runways(&scenario));
        let report = RunReport {
            scenario: scenario.name.clone(),
            backend: plant.name().into(),
            outcome: Outcome::Timeout,
            site: None,
            failure_t_s: scenario.failure_at_s(),
            touchdown: None,
            min_airspeed_mps: f64::INFINITY,
            max_bank_deg: 0.0,
            max_pitch_deg: f64::NEG_INFINITY,
            min_pitch_deg: f64::INFINITY,
        };
        let noise = opts.noise.then(|| Rng::new(scenario.weather.seed ^ 0x5EED));
        Self {
            plant,
            face,
            weather,
            frame,
            home,
            runways,
            noise,
            t_s: 0.0,
            failed: false,
            recovered: false,
            pilot_done: false,
            report,
            finished: false,
            plant_fresh: true,
            track: Vec::new(),
            log_period_s: opts.log_period_s.filter(|p| *p > 0.0),
            log: Vec::new(),
            scenario,
            profile,
        }
    }

    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    pub fn truth(&self) -> Truth {
        self.plant.truth()
    }

    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Why the simulator could not go on, if it could not.
    pub fn broken(&self) -> Option<String> {
        self.plant.broken()
    }

    /// The report; final once [`Bridge::finished`].
    pub fn report(&self) -> RunReport {
        let mut r = self.report.clone();
        for v in [
            &mut r.min_airspeed_mps,
            &mut r.max_pitch_deg,
            &mut r.min_pitch_deg,
        ] {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
        r
    }

    /// A message from the daemon.
    pub fn on_message(&mut self, msg: &MavMessage, from: masc::link::ComponentAddr) {
        let truth = self.plant.truth();
        self.face.on_message(msg, from, self.t_s, &truth);
    }

    /// Ground height under (north, east): a runway's where one lies, else
    /// the terrain's.
    fn ground_height_m(&self, north_m: f64, east_m: f64) -> f64 {
        let p = nalgebra::Vector2::new(north_m, east_m);
        self.runways
            .iter()
            .find(|(_, r)| r.contains(p))
            .map_or(self.scenario.terrain.height_m, |(_, r)| r.height_m)
    }

    /// Before the scenario starts: only the heartbeat (the daemon discovers
    /// the autopilot; nothing moves).
    pub fn step_heartbeat_only(&self) -> Vec<MavMessage> {
        vec![self.face.heartbeat()]
    }

    /// Advances one plant step; returns the telemetry due.
    pub fn step(&mut self) -> Vec<MavMessage> {
        if self.finished {
            return Vec::new();
        }
        let t = self.t_s;
        let failure = self.scenario.failure;
        if let Some(f) = failure.filter(|f| !self.failed && t >= f.at_s) {
            self.failed = true;
            let left = match f.kind {
                FailureKind::Stop => 0.0,
                FailureKind::Partial => f.thrust_fraction,
            };
            self.plant.fail_engine(left);
            self.face.engine_failed();
            tracing::info!(t_s = t, "engine failed");
        }
        if let Some(at) = failure.and_then(|f| f.recover_at_s) {
            if self.failed && !self.recovered && t >= at {
                self.recovered = true;
                self.plant.restore_engine();
                self.face.engine_restored();
                tracing::info!(t_s = t, "engine restored");
            }
        }
        let before = self.plant.truth();
        if let Some(p) = self.scenario.pilot.clone() {
            if !self.pilot_done && t >= p.mode_change_at_s {
                self.pilot_done = true;
                match self.face.mode_by_name(&p.mode) {
                    Some(m) => {
                        tracing::info!(t_s = t, mode = %p.mode, "pilot changes mode");
                        self.face.change_mode(m, t, &before);
                    }
                    None => {
                        tracing::warn!(mode = %p.mode, "the scenario's pilot mode does not exist here")
                    }
                }
            }
        }
        let demand = self.face.demand(t, &before);
        let wind = self.weather.sample(t, before.height_m, STEP_S);
        self.plant.step(&demand, wind, STEP_S);
        self.t_s = t + STEP_S;
        let fresh = self.plant.fresh();
        if fresh != self.plant_fresh {
            self.plant_fresh = fresh;
            self.face.simulator_fresh(fresh);
        }
        if !fresh {
            // A frozen state is neither flown nor judged nor published.
            if self.t_s >= self.scenario.duration_s {
                self.report.outcome = Outcome::Timeout;
                self.finished = true;
            }
            return self.face.telemetry_without_state(self.t_s);
        }
        let truth = self.plant.truth();
        if crossed(t, self.t_s, 10.0) {
            // The truth every 10 s of simulated time (RUST_LOG=debug).
            tracing::debug!(
                t_s = self.t_s,
                height_m = truth.height_m,
                vel_down_mps = truth.vel_ned_mps[2],
                airspeed_mps = truth.airspeed_mps,
                roll_deg = truth.roll_rad.to_degrees(),
                pitch_deg = truth.pitch_rad.to_degrees(),
                rpm = truth.rpm,
                mode = %self.face.mode_name(),
                "truth"
            );
        }
        if crossed(t, self.t_s, 1.0) || self.track.is_empty() {
            self.track
                .push([self.t_s, truth.north_m, truth.east_m, truth.height_m]);
        }
        let ground = self.ground_height_m(truth.north_m, truth.east_m);
        if let Some(period) = self.log_period_s {
            if crossed(t, self.t_s, period) || self.log.is_empty() {
                self.log.push(LogRow {
                    t_s: self.t_s,
                    mode: self.face.mode_name(),
                    truth,
                    height_agl_m: truth.height_m - ground,
                    demand,
                });
            }
        }
        if self.failed {
            let r = &mut self.report;
            if truth.height_m - ground > 10.0 {
                r.min_airspeed_mps = r.min_airspeed_mps.min(truth.airspeed_mps);
            }
            r.max_bank_deg = r.max_bank_deg.max(truth.roll_rad.abs().to_degrees());
            r.max_pitch_deg = r.max_pitch_deg.max(truth.pitch_rad.to_degrees());
            r.min_pitch_deg = r.min_pitch_deg.min(truth.pitch_rad.to_degrees());
        }
        let mut extra = Vec::new();
        if self.plant.broken().is_some() {
            self.finished = true;
            return Vec::new();
        }
        let contact = match self.plant.on_ground() {
            Some(wow) => wow || truth.height_m <= ground - 2.0,
            // The built-in plant flies the profile's aircraft, whose wheels
            // are its ground clearance below the position it reports.
            None => truth.height_m <= ground + self.profile.flare.ground_clearance_m,
        };
        if contact {
            let contact = Contact {
                t_s: self.t_s,
                north_m: truth.north_m,
                east_m: truth.east_m,
                heading_rad: truth.yaw_rad,
                sink_mps: truth.vel_ned_mps[2],
                airspeed_mps: truth.airspeed_mps,
                bank_rad: truth.roll_rad,
                pitch_rad: truth.pitch_rad,
            };
            let (outcome, site, td) = judge_contact(&contact, &self.runways, &self.profile);
            self.report.outcome = outcome;
            self.report.site = site;
            self.report.touchdown = td;
            self.finished = true;
            self.face.set_landed();
            // What ArduPilot SITL says at ground contact.
            extra.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_INFO,
                text: format!("SIM Hit ground at {:.2} m/s", contact.sink_mps)
                    .as_str()
                    .into(),
                ..Default::default()
            }));
        } else if self.t_s >= self.scenario.duration_s {
            self.report.outcome = Outcome::Timeout;
            self.finished = true;
        }
        let published = self.publish(&truth);
        let mut out = self.face.telemetry(self.t_s, &truth, &published);
        out.extend(extra);
        out
    }

    fn publish(&mut self, t: &Truth) -> Published {
        let mut n = |sigma: f64| self.noise.as_mut().map_or(0.0, |r| sigma * r.normal());
        let geo = self.frame.geodetic_from_local(&LocalPosition {
            north_m: t.north_m + n(NOISE_POSITION_M),
            east_m: t.east_m + n(NOISE_POSITION_M),
            height_m: t.height_m + n(NOISE_POSITION_M),
        });
        Published {
            lat_deg: geo.lat_deg(),
            lon_deg: geo.lon_deg(),
            alt_msl_m: geo.alt_m,
            alt_rel_home_m: geo.alt_m - self.home.alt_m,
            roll_rad: t.roll_rad + n(NOISE_ATTITUDE_RAD),
            pitch_rad: t.pitch_rad + n(NOISE_ATTITUDE_RAD),
            yaw_rad: wrap_pi(t.yaw_rad + n(NOISE_ATTITUDE_RAD)),
            airspeed_mps: (t.airspeed_mps + n(NOISE_AIRSPEED_MPS)).max(0.0),
            accel_x_mps2: t.accel_x_mps2 + n(NOISE_ACCEL_MPS2),
        }
    }
}

/// Whether a step from `from_s` to `to_s` crossed a multiple of `period_s`
/// (the 10 s debug line, the 1 Hz track, the flight log).
fn crossed(from_s: f64, to_s: f64, period_s: f64) -> bool {
    (to_s / period_s).floor() - (from_s / period_s).floor() >= 1.0
}

/// Degrees between the directions a rally field is judged in.
const RALLY_JUDGE_STEP_DEG: u32 = 2;

/// A rally field as the judge sees it: open ground landable in any
/// direction, i.e. its rectangle laid every `RALLY_JUDGE_STEP_DEG` around
/// the point ("rally 2 @ 240°"); the contact is judged against the one
/// nearest the direction flown (`report::judge_contact`).
fn rally_field_runways(scenario: &Scenario) -> Vec<(String, Runway)> {
    let mut out = Vec::new();
    for (i, r) in scenario.rally.iter().enumerate() {
        let ground = r.ground(scenario.terrain.height_m);
        let (length_m, width_m) = r.size_m();
        for step in 0..(360 / RALLY_JUDGE_STEP_DEG) {
            let heading_deg = step * RALLY_JUDGE_STEP_DEG;
            // The field landed this way (its reverse is another step).
            let [this_way, _] = Candidate::both_ways_on_field(
                &format!("rally {} @ {heading_deg}°", i + 1),
                nalgebra::Vector2::new(ground.north_m, ground.east_m),
                ground.height_m,
                f64::from(heading_deg).to_radians(),
                length_m,
                width_m,
            );
            out.push((this_way.name, this_way.runway));
        }
    }
    out
}
