//! Scenario files (one engine-out landing problem) and sites files (the
//! candidate runways), in the format of ../shared/INTERFACES.md.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::check::{from_config, Checker, ParamError};
use crate::geo::{Geodetic, LocalFrame, LocalPosition};
use crate::units::{deg_to_rad, KTS_TO_MPS};

/// Default runway length when a site gives none, m.
pub const DEFAULT_RUNWAY_LENGTH_M: f64 = 1000.0;
/// Default runway width when a site gives none, m.
pub const DEFAULT_RUNWAY_WIDTH_M: f64 = 30.0;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub aircraft: String,
    pub duration_s: f64,
    pub origin: Origin,
    pub terrain: Terrain,
    pub initial: InitialState,
    /// Absent: the engine runs all flight (a false-alarm test).
    #[serde(default)]
    pub failure: Option<FailureSpec>,
    #[serde(default)]
    pub weather: Weather,
    /// What the aircraft's own autopilot flies before any failure (turns,
    /// climbs, descents, throttle changes), in time order.
    #[serde(rename = "manoeuvre", default)]
    pub manoeuvres: Vec<Manoeuvre>,
    #[serde(rename = "site", default)]
    pub sites: Vec<SiteSpec>,
    /// The rally points the aircraft's autopilot keeps (the bridge's faces
    /// serve them through the mission protocol, as ArduPlane and PX4 do).
    #[serde(rename = "rally", default)]
    pub rally: Vec<RallySpec>,
    /// Optional: a pilot takes over at a given time (tests hand-back).
    #[serde(default)]
    pub pilot: Option<PilotAction>,
    #[serde(skip)]
    pub source: PathBuf,
}

/// A rally point of the scenario's autopilot, on open ground that can be
/// landed on in any direction (the bridge's judge: a field `length_m` long
/// and `width_m` wide, centred on the point, whichever way it is landed).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RallySpec {
    pub north_m: f64,
    pub east_m: f64,
    /// The ground's height above the origin; default the terrain's.
    pub height_m: Option<f64>,
    /// The open ground, m; default 400 × 50.
    pub length_m: Option<f64>,
    pub width_m: Option<f64>,
}

/// A rally field's size when the scenario gives none, m.
pub const DEFAULT_RALLY_FIELD_M: (f64, f64) = (400.0, 50.0);

impl RallySpec {
    /// Where the point is, on the ground (`terrain_height_m` unless given).
    pub fn ground(&self, terrain_height_m: f64) -> LocalPosition {
        LocalPosition {
            north_m: self.north_m,
            east_m: self.east_m,
            height_m: self.height_m.unwrap_or(terrain_height_m),
        }
    }

    /// The field's length and width, m.
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.length_m.unwrap_or(DEFAULT_RALLY_FIELD_M.0),
            self.width_m.unwrap_or(DEFAULT_RALLY_FIELD_M.1),
        )
    }
}

/// A pilot's mode change ordered by the scenario (the bridge performs it).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PilotAction {
    /// Simulated time of the mode change, s.
    pub mode_change_at_s: f64,
    /// The mode the pilot selects, by the autopilot's name ("FBWA", "MANUAL",
    /// "LOITER", "RTL" on ArduPlane; "POSCTL", "MANUAL" on PX4).
    pub mode: String,
}

/// The local tangent-plane origin, as a person writes it.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Above mean sea level (taken as above the WGS-84 ellipsoid).
    pub alt_m: f64,
}

impl Origin {
    pub fn geodetic(&self) -> Geodetic {
        Geodetic::from_deg(self.lat_deg, self.lon_deg, self.alt_m)
    }

    pub fn frame(&self) -> LocalFrame {
        LocalFrame::new(self.geodetic())
    }
}

/// Flat ground at a height above the origin.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Terrain {
    pub height_m: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    pub north_m: f64,
    pub east_m: f64,
    pub height_m: f64,
    pub heading_deg: f64,
    pub airspeed_mps: f64,
}

/// One manoeuvre of the aircraft's own autopilot (AUTO or LOITER, engine
/// healthy), flown by the bridge as ArduPlane's or PX4's loops would.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manoeuvre {
    /// Start, simulated s.
    pub at_s: f64,
    pub duration_s: f64,
    pub kind: ManoeuvreKind,
    /// `turn`: the bank held, degrees, positive right (the autopilot's
    /// roll limit still applies).
    #[serde(default)]
    pub bank_deg: f64,
    /// `climb` (default 1), `descent` (default 0) and `throttle`
    /// (required): the throttle, 0–1.
    pub throttle_frac: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ManoeuvreKind {
    /// A level turn at `bank_deg`.
    Turn,
    /// Throttle up, the airspeed held by the elevator: the aircraft climbs.
    Climb,
    /// Throttle back, the airspeed held by the elevator: it descends.
    Descent,
    /// A throttle change in level flight (a chop to idle, partial power):
    /// the height held, the airspeed wherever the power leaves it.
    Throttle,
}

impl Manoeuvre {
    /// The throttle it flies, if it sets one.
    pub fn throttle(&self) -> Option<f64> {
        match self.kind {
            ManoeuvreKind::Turn => None,
            ManoeuvreKind::Climb => Some(self.throttle_frac.unwrap_or(1.0)),
            ManoeuvreKind::Descent => Some(self.throttle_frac.unwrap_or(0.0)),
            ManoeuvreKind::Throttle => self.throttle_frac,
        }
    }

    pub fn active_at(&self, t_s: f64) -> bool {
        (self.at_s..self.at_s + self.duration_s).contains(&t_s)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// No thrust; RPM decays to windmilling or zero.
    Stop,
    /// Thrust scaled by `thrust_fraction`.
    Partial,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureSpec {
    pub at_s: f64,
    pub kind: FailureKind,
    #[serde(default)]
    pub thrust_fraction: f64,
    /// Optional: the engine comes back at this simulated time, s (tests the
    /// daemon's engine-recovery behaviour).
    #[serde(default)]
    pub recover_at_s: Option<f64>,
}

/// The paper's Table 2 columns; absent means calm.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Weather {
    /// Direction the wind blows from, true, degrees.
    pub wind_from_deg: f64,
    /// Steady wind speed at the start height, knots.
    pub wind_speed_kts: f64,
    /// 0–100, X-Plane's scale.
    pub turbulence_pct: f64,
    /// Peak gust above the steady speed, knots.
    pub gust_increase_kts: f64,
    /// Total change of wind direction from start height to the ground, degrees.
    pub wind_shear_deg: f64,
    pub seed: u64,
}

impl Weather {
    pub fn wind_speed_mps(&self) -> f64 {
        self.wind_speed_kts * KTS_TO_MPS
    }
}

/// A candidate landing site as written: local (`north_m`, `east_m`,
/// optional `height_m`) or geodetic (`lat_deg`, `lon_deg`, `alt_m`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteSpec {
    pub name: String,
    pub north_m: Option<f64>,
    pub east_m: Option<f64>,
    pub height_m: Option<f64>,
    pub lat_deg: Option<f64>,
    pub lon_deg: Option<f64>,
    pub alt_m: Option<f64>,
    pub runway_heading_deg: f64,
    pub length_m: Option<f64>,
    pub width_m: Option<f64>,
    /// Ranking penalty for this site (its risk), in seconds added to its
    /// landing time; optional, default 0.
    pub cost_s: Option<f64>,
    /// The runway may also be landed the other way (from the far end,
    /// heading + 180°): the planner weighs both; optional, default false.
    pub reciprocal: Option<bool>,
}

/// Where a site's runway threshold is, in the form it was given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SitePosition {
    /// In the file's local frame; height above the origin.
    Local(LocalPosition),
    Geodetic(Geodetic),
}

/// A validated landing site.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    pub name: String,
    /// Runway threshold (the planner derives the touchdown aim point from it).
    pub threshold: SitePosition,
    /// Direction of landing, true, radians in [0, 2π).
    pub runway_heading_rad: f64,
    pub length_m: f64,
    pub width_m: f64,
    pub cost_s: f64,
    /// Also a candidate landed the other way (see [`SiteSpec::reciprocal`]).
    pub reciprocal: bool,
}

impl Site {
    /// The threshold in `frame`. A local site is only meaningful in the frame
    /// of the file that defined it, which the caller passes as `file_frame`.
    pub fn threshold_local(
        &self,
        frame: &LocalFrame,
        file_frame: Option<&LocalFrame>,
    ) -> LocalPosition {
        match self.threshold {
            SitePosition::Geodetic(g) => frame.local_from_geodetic(&g),
            SitePosition::Local(l) => match file_frame {
                Some(ff) if ff != frame => frame.local_from_geodetic(&ff.geodetic_from_local(&l)),
                _ => l,
            },
        }
    }
}

/// The candidate sites for `masc run --sites`, from a sites file or from the
/// `[origin]`, `[terrain]` and `[[site]]` tables of a scenario file.
#[derive(Debug, Clone)]
pub struct SiteSet {
    pub origin: Option<Origin>,
    pub terrain: Option<Terrain>,
    pub sites: Vec<Site>,
    pub source: PathBuf,
}

impl SiteSet {
    pub fn frame(&self) -> Option<LocalFrame> {
        self.origin.map(|o| o.frame())
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SitesFileRaw {
    origin: Option<Origin>,
    terrain: Option<Terrain>,
    #[serde(rename = "site", default)]
    sites: Vec<SiteSpec>,
}

/// Top-level keys that make a file a scenario rather than a sites file.
const SCENARIO_KEYS: &[&str] = &[
    "name",
    "aircraft",
    "duration_s",
    "initial",
    "failure",
    "weather",
];

impl Scenario {
    /// Loads and validates a scenario file.
    ///
    /// # Errors
    /// Unreadable file, unknown key, wrong type, value out of range, or a site
    /// that is neither local nor geodetic.
    pub fn load(file: &Path) -> Result<Self, ParamError> {
        let mut s: Scenario = super::load_toml(file)?;
        s.source = file.to_path_buf();
        s.validate()?;
        Ok(s)
    }

    /// The validated sites of this scenario.
    pub fn sites(&self) -> Vec<Site> {
        // Validation already resolved every site; this cannot fail afterwards.
        let mut c = Checker::new(&self.source);
        resolve_sites(
            &mut c,
            &self.sites,
            Some(&self.origin),
            self.terrain.height_m,
        )
    }

    pub fn frame(&self) -> LocalFrame {
        self.origin.frame()
    }

    /// When the engine fails, simulated s; `None`: it never does.
    pub fn failure_at_s(&self) -> Option<f64> {
        self.failure.map(|f| f.at_s)
    }

    /// Initial heading, radians.
    pub fn initial_heading_rad(&self) -> f64 {
        deg_to_rad(self.initial.heading_deg)
    }

    fn validate(&self) -> Result<(), ParamError> {
        let mut c = Checker::new(&self.source);
        if self.name.trim().is_empty() {
            c.invalid("name", "\"\"", "must not be empty");
        }
        c.profile_name("aircraft", &self.aircraft);
        if let Some(p) = &self.pilot {
            c.range(
                "pilot.mode_change_at_s",
                p.mode_change_at_s,
                "s",
                0.0,
                self.duration_s.max(0.0),
            );
            if p.mode.trim().is_empty() {
                c.invalid("pilot.mode", "\"\"", "must name a mode");
            }
        }
        c.range("duration_s", self.duration_s, "s", 1.0, 86_400.0);
        check_origin(&mut c, &self.origin);
        c.range(
            "terrain.height_m",
            self.terrain.height_m,
            "m",
            -1000.0,
            9000.0,
        );
        let i = &self.initial;
        c.range("initial.north_m", i.north_m, "m", -500_000.0, 500_000.0);
        c.range("initial.east_m", i.east_m, "m", -500_000.0, 500_000.0);
        c.range("initial.height_m", i.height_m, "m", -1000.0, 20_000.0);
        if i.height_m <= self.terrain.height_m {
            c.invalid(
                "initial.height_m",
                i.height_m,
                format!(
                    "must be above terrain.height_m ({} m)",
                    self.terrain.height_m
                ),
            );
        }
        c.range("initial.heading_deg", i.heading_deg, "deg", -360.0, 360.0);
        c.range("initial.airspeed_mps", i.airspeed_mps, "m/s", 1.0, 300.0);
        if let Some(f) = &self.failure {
            c.range("failure.at_s", f.at_s, "s", 0.0, self.duration_s.max(0.0));
            match f.kind {
                FailureKind::Stop => {
                    if f.thrust_fraction != 0.0 {
                        c.invalid(
                            "failure.thrust_fraction",
                            f.thrust_fraction,
                            "only meaningful with kind = \"partial\" (a stop leaves no thrust)",
                        );
                    }
                }
                FailureKind::Partial => {
                    c.range("failure.thrust_fraction", f.thrust_fraction, "", 0.0, 0.99)
                }
            }
        }
        for (i, m) in self.manoeuvres.iter().enumerate() {
            let k = |f: &str| format!("manoeuvre[{i}].{f}");
            c.range(&k("at_s"), m.at_s, "s", 0.0, self.duration_s.max(0.0));
            c.range(&k("duration_s"), m.duration_s, "s", 0.1, 3600.0);
            c.range(&k("bank_deg"), m.bank_deg, "deg", -75.0, 75.0);
            if m.kind != ManoeuvreKind::Turn && m.bank_deg != 0.0 {
                c.invalid(
                    &k("bank_deg"),
                    m.bank_deg,
                    "only meaningful with kind = \"turn\"",
                );
            }
            match (m.kind, m.throttle_frac) {
                (ManoeuvreKind::Throttle, None) => {
                    c.invalid(
                        &k("throttle_frac"),
                        "absent",
                        "kind = \"throttle\" needs one",
                    );
                }
                (ManoeuvreKind::Turn, Some(th)) => {
                    c.invalid(&k("throttle_frac"), th, "a turn holds the cruise throttle");
                }
                (_, Some(th)) => c.range(&k("throttle_frac"), th, "", 0.0, 1.0),
                _ => {}
            }
            if i > 0 && m.at_s < self.manoeuvres[i - 1].at_s + self.manoeuvres[i - 1].duration_s {
                c.invalid(
                    &k("at_s"),
                    m.at_s,
                    "must start after the one before has ended",
                );
            }
        }
        let w = &self.weather;
        c.range(
            "weather.wind_from_deg",
            w.wind_from_deg,
            "deg",
            -360.0,
            360.0,
        );
        c.range("weather.wind_speed_kts", w.wind_speed_kts, "kt", 0.0, 100.0);
        c.range("weather.turbulence_pct", w.turbulence_pct, "%", 0.0, 100.0);
        c.range(
            "weather.gust_increase_kts",
            w.gust_increase_kts,
            "kt",
            0.0,
            100.0,
        );
        c.range(
            "weather.wind_shear_deg",
            w.wind_shear_deg,
            "deg",
            -180.0,
            180.0,
        );
        if self.sites.is_empty() && self.rally.is_empty() {
            c.invalid(
                "site",
                "(none)",
                "a scenario needs at least one [[site]] or [[rally]] point",
            );
        }
        for (i, r) in self.rally.iter().enumerate() {
            let k = |f: &str| format!("rally[{i}].{f}");
            c.range(&k("north_m"), r.north_m, "m", -500_000.0, 500_000.0);
            c.range(&k("east_m"), r.east_m, "m", -500_000.0, 500_000.0);
            if let Some(h) = r.height_m {
                c.range(&k("height_m"), h, "m", -1000.0, 9000.0);
            }
            let (l, w) = r.size_m();
            c.range(&k("length_m"), l, "m", 20.0, 10_000.0);
            c.range(&k("width_m"), w, "m", 2.0, 1000.0);
        }
        resolve_sites(
            &mut c,
            &self.sites,
            Some(&self.origin),
            self.terrain.height_m,
        );
        c.finish()
    }
}

impl SiteSet {
    /// Loads a sites file, or the site tables of a scenario file.
    ///
    /// # Errors
    /// As [`Scenario::load`]; a pure sites file also refuses unknown
    /// top-level keys, and local sites need an `[origin]`.
    pub fn load(file: &Path) -> Result<Self, ParamError> {
        let cfg = config::Config::builder()
            .add_source(config::File::from(file).format(config::FileFormat::Toml))
            .build()
            .map_err(|e| from_config(file, e))?;
        let top: config::Map<String, config::Value> = cfg
            .clone()
            .try_deserialize()
            .map_err(|e| from_config(file, e))?;
        if top.keys().any(|k| SCENARIO_KEYS.contains(&k.as_str())) {
            let scenario = Scenario::load(file)?;
            return Ok(SiteSet {
                origin: Some(scenario.origin),
                terrain: Some(scenario.terrain),
                sites: scenario.sites(),
                source: file.to_path_buf(),
            });
        }
        let raw: SitesFileRaw = cfg.try_deserialize().map_err(|e| from_config(file, e))?;
        let mut c = Checker::new(file);
        if let Some(o) = &raw.origin {
            check_origin(&mut c, o);
        }
        let terrain_height_m = raw.terrain.map(|t| t.height_m);
        if let Some(h) = terrain_height_m {
            c.range("terrain.height_m", h, "m", -1000.0, 9000.0);
        }
        if raw.sites.is_empty() {
            c.invalid("site", "(none)", "a sites file needs at least one [[site]]");
        }
        let sites = resolve_sites(
            &mut c,
            &raw.sites,
            raw.origin.as_ref(),
            terrain_height_m.unwrap_or(0.0),
        );
        c.finish()?;
        Ok(SiteSet {
            origin: raw.origin,
            terrain: raw.terrain,
            sites,
            source: file.to_path_buf(),
        })
    }
}

fn check_origin(c: &mut Checker<'_>, o: &Origin) {
    c.range("origin.lat_deg", o.lat_deg, "deg", -90.0, 90.0);
    c.range("origin.lon_deg", o.lon_deg, "deg", -180.0, 180.0);
    c.range("origin.alt_m", o.alt_m, "m", -500.0, 9000.0);
}

/// Validates each site spec and turns it into a [`Site`]; problems go to `c`
/// and the offending site is left out.
fn resolve_sites(
    c: &mut Checker<'_>,
    specs: &[SiteSpec],
    origin: Option<&Origin>,
    terrain_height_m: f64,
) -> Vec<Site> {
    let mut names = BTreeSet::new();
    let mut sites = Vec::with_capacity(specs.len());
    for (i, s) in specs.iter().enumerate() {
        let key = |field: &str| format!("site[{i}].{field}");
        let before = c.error_count();
        if s.name.trim().is_empty() {
            c.invalid(&key("name"), "\"\"", "must not be empty");
        } else if !names.insert(s.name.clone()) {
            c.invalid(
                &key("name"),
                format!("{:?}", s.name),
                "site names must be unique",
            );
        }
        let local = s.north_m.is_some() || s.east_m.is_some() || s.height_m.is_some();
        let geodetic = s.lat_deg.is_some() || s.lon_deg.is_some() || s.alt_m.is_some();
        let threshold = match (local, geodetic) {
            (true, true) => {
                c.invalid(
                    &key("lat_deg"),
                    "given with north_m/east_m",
                    "a site is either local (north_m, east_m, height_m) or geodetic (lat_deg, lon_deg, alt_m), not both",
                );
                None
            }
            (false, false) => {
                c.invalid(
                    &key("north_m"),
                    "(absent)",
                    "a site needs north_m and east_m, or lat_deg, lon_deg and alt_m",
                );
                None
            }
            (true, false) => match (s.north_m, s.east_m) {
                (Some(n), Some(e)) => {
                    c.range(&key("north_m"), n, "m", -500_000.0, 500_000.0);
                    c.range(&key("east_m"), e, "m", -500_000.0, 500_000.0);
                    let h = s.height_m.unwrap_or(terrain_height_m);
                    c.range(&key("height_m"), h, "m", -1000.0, 9000.0);
                    if origin.is_none() {
                        c.invalid(
                            &key("north_m"),
                            n,
                            "a local site needs an [origin] table in the same file",
                        );
                    }
                    Some(SitePosition::Local(LocalPosition {
                        north_m: n,
                        east_m: e,
                        height_m: h,
                    }))
                }
                _ => {
                    let missing = if s.north_m.is_none() {
                        "north_m"
                    } else {
                        "east_m"
                    };
                    c.invalid(
                        &key(missing),
                        "(absent)",
                        "a local site needs both north_m and east_m",
                    );
                    None
                }
            },
            (false, true) => match (s.lat_deg, s.lon_deg, s.alt_m) {
                (Some(lat), Some(lon), Some(alt)) => {
                    c.range(&key("lat_deg"), lat, "deg", -90.0, 90.0);
                    c.range(&key("lon_deg"), lon, "deg", -180.0, 180.0);
                    c.range(&key("alt_m"), alt, "m", -500.0, 9000.0);
                    Some(SitePosition::Geodetic(Geodetic::from_deg(lat, lon, alt)))
                }
                _ => {
                    let missing = [
                        ("lat_deg", s.lat_deg),
                        ("lon_deg", s.lon_deg),
                        ("alt_m", s.alt_m),
                    ]
                    .into_iter()
                    .find(|(_, v)| v.is_none())
                    .map_or("alt_m", |(k, _)| k);
                    c.invalid(
                        &key(missing),
                        "(absent)",
                        "a geodetic site needs lat_deg, lon_deg and alt_m",
                    );
                    None
                }
            },
        };
        c.range(
            &key("runway_heading_deg"),
            s.runway_heading_deg,
            "deg",
            0.0,
            360.0,
        );
        let length_m = s.length_m.unwrap_or(DEFAULT_RUNWAY_LENGTH_M);
        let width_m = s.width_m.unwrap_or(DEFAULT_RUNWAY_WIDTH_M);
        c.range(&key("length_m"), length_m, "m", 20.0, 10_000.0);
        c.range(&key("width_m"), width_m, "m", 2.0, 500.0);
        let cost_s = s.cost_s.unwrap_or(0.0);
        c.range(&key("cost_s"), cost_s, "s", 0.0, 10_000.0);
        if let (Some(threshold), true) = (threshold, c.error_count() == before) {
            sites.push(Site {
                name: s.name.clone(),
                threshold,
                runway_heading_rad: crate::units::wrap_2pi(deg_to_rad(s.runway_heading_deg)),
                length_m,
                width_m,
                cost_s,
                reciprocal: s.reciprocal.unwrap_or(false),
            });
        }
    }
    sites
}
