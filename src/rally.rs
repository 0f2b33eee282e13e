//! The autopilot's rally points as landing fields.
//!
//! A rally point (MAV_CMD_NAV_RALLY_POINT in the mission protocol's rally
//! list, `link::mission`) is where the user keeps a safe place to go; here
//! it marks open ground: a field `sites.rally_field_length_m` by
//! `rally_field_width_m` centred on the point, less `rally_surface_margin_m`
//! on every side. It has no direction of its own: at the failure the field
//! is laid along the wind and both directions go to the planner, which
//! weighs head- and tailwind as for any runway (`planner::runway_wind`).
//!
//! Its elevation comes from the item's altitude frame (`sites.rally_altitude
//! = "elevation"`): above mean sea level, or above home (home's elevation
//! added). Autopilots use that altitude as RTL's loiter altitude; with
//! `"loiter"` the ground is taken at home's elevation instead, and a point
//! far above home in `"elevation"` is refused rather than planned as ground
//! in the air.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MavMissionType, MISSION_ITEM_INT_DATA};
use nalgebra::Vector2;
use serde::Serialize;
use tokio::time::Instant;

use crate::geo::{Geodetic, LocalFrame};
use crate::link::mission::{Download, DownloadError, Outcome};
use crate::link::{ComponentAddr, MavMessage};
use crate::params::daemon::{RallyAltitude, SitesParams};
use crate::planner::Candidate;

/// Below this wind (m/s) its direction says nothing: the field is laid
/// along the way in, so the straight-in is one of its directions.
const CALM_WIND_MPS: f64 = 1.0;

/// What an item's altitude is measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AltitudeRef {
    /// Above mean sea level (MAV_FRAME_GLOBAL, _INT).
    Amsl,
    /// Above home (MAV_FRAME_GLOBAL_RELATIVE_ALT, _INT; ArduPilot's only).
    Home,
    /// Above the terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT, _INT).
    Terrain,
}

/// One rally point as the autopilot keeps it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RallyPoint {
    /// Its place in the list, from 0 (ground stations number them from 1).
    pub seq: u16,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub alt_ref: AltitudeRef,
}

impl RallyPoint {
    /// "rally 2" for the second point, as Mission Planner and
    /// QGroundControl number them.
    pub fn name(&self) -> String {
        format!("rally {}", u32::from(self.seq) + 1)
    }
}

/// Why an item of the rally list is not a rally point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ItemRefused {
    #[error("item {seq} is command {command:?}, not MAV_CMD_NAV_RALLY_POINT")]
    NotRallyPoint { seq: u16, command: MavCmd },
    #[error("item {seq} is in frame {frame:?}, not a global frame")]
    Frame { seq: u16, frame: MavFrame },
    #[error("item {seq} is at latitude {lat_deg}°, longitude {lon_deg}°: not a place")]
    Position {
        seq: u16,
        lat_deg: f64,
        lon_deg: f64,
    },
    #[error("item {seq} has altitude {alt_m} m: not a number")]
    Altitude { seq: u16, alt_m: f32 },
}

impl RallyPoint {
    /// The point an item of the rally list describes.
    ///
    /// Latitude and longitude are degE7 in every global frame: ArduPilot
    /// answers with MAV_FRAME_GLOBAL_RELATIVE_ALT (the float variant) and
    /// integer coordinates (`MissionItemProtocol_Rally::get_item`), as most
    /// systems do whatever the frame's suffix.
    ///
    /// # Errors
    /// Another command, a frame that is not global, or no valid position
    /// (0°, 0° is an unset point).
    pub fn from_item(item: &MISSION_ITEM_INT_DATA) -> Result<Self, ItemRefused> {
        let seq = item.seq;
        if item.command != MavCmd::MAV_CMD_NAV_RALLY_POINT {
            return Err(ItemRefused::NotRallyPoint {
                seq,
                command: item.command,
            });
        }
        #[allow(deprecated)] // the _INT frames are still what many send
        let alt_ref = match item.frame {
            MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => AltitudeRef::Amsl,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => AltitudeRef::Home,
            MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => {
                AltitudeRef::Terrain
            }
            frame => return Err(ItemRefused::Frame { seq, frame }),
        };
        let lat_deg = f64::from(item.x) * 1e-7;
        let lon_deg = f64::from(item.y) * 1e-7;
        let alt_m = f64::from(item.z);
        if !alt_m.is_finite() {
            return Err(ItemRefused::Altitude { seq, alt_m: item.z });
        }
        let placed =
            lat_deg.abs() <= 90.0 && lon_deg.abs() <= 180.0 && !(item.x == 0 && item.y == 0);
        if !placed {
            return Err(ItemRefused::Position {
                seq,
                lat_deg,
                lon_deg,
            });
        }
        Ok(Self {
            seq,
            lat_deg,
            lon_deg,
            alt_m,
            alt_ref,
        })
    }
}

/// Why a rally point cannot be a landing field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldRefused {
    #[error("{name}: its altitude is above the terrain, and the terrain's elevation is not known here (set sites.rally_altitude = \"loiter\" to take home's)")]
    TerrainFrame { name: String },
    #[error("{name}: its ground would be {above_home_m:+.0} m from home's elevation, more than sites.rally_max_from_home_m ({max_m:.0} m): a loiter altitude (or 0 meant as the ground), not the ground's elevation? (set sites.rally_altitude = \"loiter\" if so)")]
    FarFromHome {
        name: String,
        above_home_m: f64,
        max_m: f64,
    },
}

impl FieldRefused {
    /// The rally point refused ("rally 2").
    pub fn site(&self) -> &str {
        match self {
            FieldRefused::TerrainFrame { name } | FieldRefused::FarFromHome { name, .. } => name,
        }
    }
}

/// A rally point made a landing field: the usable surface, centred on the
/// point, at the ground's elevation.
#[derive(Debug, Clone, PartialEq)]
pub struct RallyField {
    pub point: RallyPoint,
    /// The field's centre on the ground (`alt_m`: its elevation, AMSL).
    pub centre: Geodetic,
    /// The usable surface (the field less the margin), m.
    pub length_m: f64,
    pub width_m: f64,
}

impl RallyField {
    /// The field `point` marks, with home at `home_amsl_m`.
    ///
    /// # Errors
    /// An altitude above the terrain (unknown offline), or an elevation
    /// more than `rally_max_from_home_m` above or below home's: a loiter
    /// altitude taken for the ground would have the aircraft flare in the
    /// air, an AMSL altitude of 0 typed for "on the ground" would plan the
    /// field hundreds of metres below the real one.
    pub fn from_point(
        point: &RallyPoint,
        home_amsl_m: f64,
        p: &SitesParams,
    ) -> Result<Self, FieldRefused> {
        let name = point.name();
        let elevation_m = match (p.rally_altitude, point.alt_ref) {
            (RallyAltitude::Loiter, _) => home_amsl_m,
            (RallyAltitude::Elevation, AltitudeRef::Amsl) => point.alt_m,
            (RallyAltitude::Elevation, AltitudeRef::Home) => home_amsl_m + point.alt_m,
            (RallyAltitude::Elevation, AltitudeRef::Terrain) => {
                return Err(FieldRefused::TerrainFrame { name })
            }
        };
        let above_home_m = elevation_m - home_amsl_m;
        if above_home_m.abs() > p.rally_max_from_home_m {
            return Err(FieldRefused::FarFromHome {
                name,
                above_home_m,
                max_m: p.rally_max_from_home_m,
            });
        }
        Ok(Self {
            point: *point,
            centre: Geodetic::from_deg(point.lat_deg, point.lon_deg, elevation_m),
            length_m: p.rally_field_length_m - 2.0 * p.rally_surface_margin_m,
            width_m: p.rally_field_width_m - 2.0 * p.rally_surface_margin_m,
        })
    }

    /// The field's two landing directions as candidates in `frame`: laid
    /// along the wind (`wind_ne_mps`, where it blows to) and landed into it
    /// first, then the other way ("… (reverse)"); in calm air along the way
    /// in from `aircraft_ne_m`.
    pub fn candidates(
        &self,
        frame: &LocalFrame,
        wind_ne_mps: [f64; 2],
        aircraft_ne_m: Vector2<f64>,
    ) -> [Candidate; 2] {
        let c = frame.local_from_geodetic(&self.centre);
        let centre_ne = Vector2::new(c.north_m, c.east_m);
        let heading_rad = landing_heading_rad(wind_ne_mps, centre_ne - aircraft_ne_m);
        Candidate::both_ways_on_field(
            &self.point.name(),
            centre_ne,
            c.height_m,
            heading_rad,
            self.length_m,
            self.width_m,
        )
    }
}

/// Into the wind (`wind_ne_mps` is where it blows to); in calm air along
/// `way_in_ne` (from the aircraft to the field), true, [0, 2π).
pub fn landing_heading_rad(wind_ne_mps: [f64; 2], way_in_ne: Vector2<f64>) -> f64 {
    let [wn, we] = wind_ne_mps;
    if wn.hypot(we) >= CALM_WIND_MPS {
        return crate::units::wind_from_rad(wind_ne_mps);
    }
    if way_in_ne.norm() > 1.0 {
        return crate::units::wrap_2pi(way_in_ne.y.atan2(way_in_ne.x));
    }
    0.0
}

/// The fields `points` make with home at `home_amsl_m`, and the points
/// refused, with why.
pub fn fields(
    points: &[RallyPoint],
    home_amsl_m: f64,
    p: &SitesParams,
) -> (Vec<RallyField>, Vec<FieldRefused>) {
    let mut fields = Vec::with_capacity(points.len());
    let mut refused = Vec::new();
    for point in points {
        match RallyField::from_point(point, home_amsl_m, p) {
            Ok(f) => fields.push(f),
            Err(e) => refused.push(e),
        }
    }
    (fields, refused)
}

/// The rally list kept in step with the autopilot's: downloaded at once,
/// then `rally_refresh_s` after each attempt, so an edit from the ground
/// station is picked up before it is needed. A list that cannot be read
/// leaves the last one read in use. Pure: time is passed in.
#[derive(Debug)]
pub struct RallySync {
    download: Download,
    refresh: Duration,
    /// When the next download starts (`None` while one runs).
    next_at: Option<Instant>,
    /// The last list read, `None` before the first.
    points: Option<Vec<RallyPoint>>,
    /// The last download failed (a failure is reported once a streak).
    failing: bool,
    /// Downloads, failures, changes ([`RallySync::stats`] adds the re-sends).
    stats: SyncStats,
}

/// Downloads over the daemon's life.
#[derive(Debug, Default, Clone, Copy, Serialize)]
pub struct SyncStats {
    pub downloads: u64,
    pub failures: u64,
    pub changes: u64,
    /// Requests sent again (lost answers).
    pub resent: u64,
}

/// What a download brought.
#[derive(Debug, Clone, PartialEq)]
pub enum SyncEvent {
    /// A list read that differs from the last one (or is the first).
    Loaded {
        points: Vec<RallyPoint>,
        /// Items that are not rally points, with why.
        skipped: Vec<ItemRefused>,
        first: bool,
    },
    /// The list could not be read; `first_of_streak` is false when the one
    /// before failed too.
    Unavailable {
        error: DownloadError,
        first_of_streak: bool,
    },
}

impl RallySync {
    /// In step with `autopilot`'s rally list; the first download starts at
    /// the next poll.
    pub fn new(me: ComponentAddr, autopilot: ComponentAddr, p: &SitesParams, now: Instant) -> Self {
        Self {
            download: Download::new(
                me,
                autopilot,
                MavMissionType::MAV_MISSION_TYPE_RALLY,
                Duration::from_secs_f64(p.rally_request_timeout_s),
                p.rally_retries,
            ),
            refresh: Duration::from_secs_f64(p.rally_refresh_s),
            next_at: Some(now),
            points: None,
            failing: false,
            stats: SyncStats::default(),
        }
    }

    /// The last list read (empty before the first).
    pub fn points(&self) -> &[RallyPoint] {
        self.points.as_deref().unwrap_or(&[])
    }

    pub fn stats(&self) -> SyncStats {
        SyncStats {
            resent: self.download.resent,
            ..self.stats
        }
    }

    /// Download again now (the autopilot rebooted or came back: its list
    /// may have changed); returns the cancel of a download under way.
    pub fn refresh_now(&mut self, now: Instant) -> Option<MavMessage> {
        self.next_at = Some(now);
        self.download.abandon()
    }

    /// Advances the clock: starts a download when due and `may_start` (the
    /// daemon holds new ones while it flies a glide: the list cannot
    /// change that glide's candidates, and the link is the glide's),
    /// re-sends or gives up an unanswered request.
    pub fn poll(&mut self, now: Instant, may_start: bool) -> (Vec<MavMessage>, Option<SyncEvent>) {
        if may_start && self.next_at.is_some_and(|t| now >= t) {
            self.next_at = None;
            self.stats.downloads += 1;
            return (vec![self.download.start(now)], None);
        }
        let (out, outcome) = self.download.poll(now);
        (out, outcome.and_then(|o| self.finish(o, now)))
    }

    /// A message from `from`: the download's answers.
    pub fn on_message(
        &mut self,
        msg: &MavMessage,
        from: ComponentAddr,
        now: Instant,
    ) -> (Vec<MavMessage>, Option<SyncEvent>) {
        let (out, outcome) = self.download.on_message(msg, from, now);
        (out, outcome.and_then(|o| self.finish(o, now)))
    }

    fn finish(&mut self, outcome: Outcome, now: Instant) -> Option<SyncEvent> {
        self.next_at = Some(now + self.refresh);
        match outcome {
            Outcome::Done(items) => {
                self.failing = false;
                let mut points = Vec::with_capacity(items.len());
                let mut skipped = Vec::new();
                for item in &items {
                    match RallyPoint::from_item(item) {
                        Ok(p) => points.push(p),
                        Err(e) => skipped.push(e),
                    }
                }
                let first = self.points.is_none();
                if !first && self.points.as_deref() == Some(&points[..]) {
                    return None;
                }
                self.stats.changes += u64::from(!first);
                self.points = Some(points.clone());
                Some(SyncEvent::Loaded {
                    points,
                    skipped,
                    first,
                })
            }
            Outcome::Failed(error) => {
                self.stats.failures += 1;
                let first_of_streak = !self.failing;
                self.failing = true;
                Some(SyncEvent::Unavailable {
                    error,
                    first_of_streak,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::daemon::SitesParams;

    fn params(alt: RallyAltitude) -> SitesParams {
        SitesParams {
            use_rally_points: true,
            rally_refresh_s: 30.0,
            rally_request_timeout_s: 1.5,
            rally_retries: 5,
            rally_field_length_m: 400.0,
            rally_field_width_m: 50.0,
            rally_surface_margin_m: 15.0,
            rally_altitude: alt,
            rally_max_from_home_m: 10.0,
        }
    }

    #[allow(deprecated)]
    fn item(seq: u16, frame: MavFrame, z: f32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            seq,
            x: -353_632_610,
            y: 1_491_652_300,
            z,
            command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
            frame,
            ..Default::default()
        }
    }

    #[test]
    #[allow(deprecated)]
    fn given_each_global_frame_then_its_altitude_reference_and_exact_position() {
        for (frame, r) in [
            (MavFrame::MAV_FRAME_GLOBAL, AltitudeRef::Amsl),
            (MavFrame::MAV_FRAME_GLOBAL_INT, AltitudeRef::Amsl),
            (MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, AltitudeRef::Home),
            (
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                AltitudeRef::Home,
            ),
            (
                MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
                AltitudeRef::Terrain,
            ),
        ] {
            let p = RallyPoint::from_item(&item(1, frame, 12.0)).unwrap();
            assert_eq!(p.alt_ref, r, "{frame:?}");
            assert!((p.lat_deg - -35.363_261).abs() < 1e-9);
            assert!((p.lon_deg - 149.165_23).abs() < 1e-9);
            assert_eq!((p.alt_m, p.name()), (12.0, "rally 2".to_string()));
        }
    }

    #[test]
    fn given_a_local_frame_another_command_or_no_position_then_refused() {
        assert!(matches!(
            RallyPoint::from_item(&item(0, MavFrame::MAV_FRAME_LOCAL_NED, 0.0)),
            Err(ItemRefused::Frame { .. })
        ));
        let mut i = item(0, MavFrame::MAV_FRAME_GLOBAL, 0.0);
        i.command = MavCmd::MAV_CMD_NAV_WAYPOINT;
        assert!(matches!(
            RallyPoint::from_item(&i),
            Err(ItemRefused::NotRallyPoint { .. })
        ));
        let mut i = item(0, MavFrame::MAV_FRAME_GLOBAL, 0.0);
        (i.x, i.y) = (0, 0);
        assert!(matches!(
            RallyPoint::from_item(&i),
            Err(ItemRefused::Position { .. })
        ));
        i.x = 950_000_000; // 95°
        assert!(RallyPoint::from_item(&i).is_err());
    }

    #[test]
    fn given_a_point_relative_to_home_then_its_elevation_adds_home() {
        let p =
            RallyPoint::from_item(&item(0, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 4.0)).unwrap();
        let f = RallyField::from_point(&p, 584.0, &params(RallyAltitude::Elevation)).unwrap();
        assert_eq!(f.centre.alt_m, 588.0);
        // The surface planned on is the field less the margin on both sides.
        assert_eq!((f.length_m, f.width_m), (370.0, 20.0));
    }

    #[test]
    fn given_a_point_amsl_then_its_altitude_is_the_elevation() {
        let p = RallyPoint::from_item(&item(0, MavFrame::MAV_FRAME_GLOBAL, 590.0)).unwrap();
        let f = RallyField::from_point(&p, 584.0, &params(RallyAltitude::Elevation)).unwrap();
        assert_eq!(f.centre.alt_m, 590.0);
    }

    #[test]
    fn given_a_loiter_altitude_then_refused_as_ground_and_taken_at_home_as_loiter() {
        let p = RallyPoint::from_item(&item(2, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 100.0))
            .unwrap();
        let e = RallyField::from_point(&p, 584.0, &params(RallyAltitude::Elevation)).unwrap_err();
        assert!(
            matches!(e, FieldRefused::FarFromHome { above_home_m, .. } if above_home_m == 100.0)
        );
        assert!(e.to_string().contains("rally 3"));
        let f = RallyField::from_point(&p, 584.0, &params(RallyAltitude::Loiter)).unwrap();
        assert_eq!(f.centre.alt_m, 584.0);
    }

    #[test]
    fn given_an_amsl_altitude_of_zero_then_refused_not_planned_below_ground() {
        // "0" typed for "on the ground" in an AMSL frame, home at 584 m.
        let p = RallyPoint::from_item(&item(0, MavFrame::MAV_FRAME_GLOBAL, 0.0)).unwrap();
        let e = RallyField::from_point(&p, 584.0, &params(RallyAltitude::Elevation)).unwrap_err();
        assert!(
            matches!(e, FieldRefused::FarFromHome { above_home_m, .. } if above_home_m == -584.0)
        );
    }

    #[test]
    fn given_a_nan_altitude_then_refused_as_such() {
        let i = item(0, MavFrame::MAV_FRAME_GLOBAL, f32::NAN);
        assert!(matches!(
            RallyPoint::from_item(&i),
            Err(ItemRefused::Altitude { .. })
        ));
    }

    #[test]
    fn given_a_terrain_frame_then_refused_unless_loiter() {
        let p =
            RallyPoint::from_item(&item(0, MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT, 0.0)).unwrap();
        assert!(matches!(
            RallyField::from_point(&p, 584.0, &params(RallyAltitude::Elevation)),
            Err(FieldRefused::TerrainFrame { .. })
        ));
        assert!(RallyField::from_point(&p, 584.0, &params(RallyAltitude::Loiter)).is_ok());
    }

    #[test]
    fn given_a_wind_from_the_west_then_the_field_is_landed_westward_first() {
        // Wind from 270° blows towards the east: land heading 270°.
        let h = landing_heading_rad([0.0, 5.0], Vector2::new(1000.0, 0.0));
        assert!((h.to_degrees() - 270.0).abs() < 1e-9);
        // Calm: along the way in (here due north-east).
        let h = landing_heading_rad([0.2, 0.1], Vector2::new(1000.0, 1000.0));
        assert!((h.to_degrees() - 45.0).abs() < 1e-9);
    }

    #[test]
    fn the_candidates_are_the_field_both_ways_centred_on_the_point() {
        let home = Geodetic::from_deg(-35.363_261, 149.165_23, 584.0);
        let frame = LocalFrame::new(home);
        let p =
            RallyPoint::from_item(&item(0, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0)).unwrap();
        let f = RallyField::from_point(&p, 584.0, &params(RallyAltitude::Elevation)).unwrap();
        // Wind from the north (blowing south): land heading north.
        let c = f.candidates(&frame, [-6.0, 0.0], Vector2::new(-3000.0, 0.0));
        assert_eq!(c.len(), 2);
        assert_eq!(
            (c[0].name.as_str(), c[1].name.as_str()),
            ("rally 1", "rally 1 (reverse)")
        );
        let r = c[0].runway;
        assert!(r.heading_rad.abs() < 1e-9);
        // Threshold half the usable length south of the point (here, the origin).
        assert!((r.threshold_ne_m.x - -185.0).abs() < 0.01 && r.threshold_ne_m.y.abs() < 0.01);
        assert!(r.height_m.abs() < 0.01);
        assert_eq!((r.length_m, r.width_m), (370.0, 20.0));
        let rev = c[1].runway;
        assert!((rev.heading_rad.to_degrees() - 180.0).abs() < 1e-9);
        assert!((rev.threshold_ne_m.x - 185.0).abs() < 0.01);
    }

    mod sync {
        use super::*;
        use crate::link::ids::test_addrs::{AP, ME};
        use mavlink::dialects::ardupilotmega::MISSION_COUNT_DATA;

        /// Serves `list` to every request `sync` sends until it is idle.
        fn serve(
            sync: &mut RallySync,
            list: &[MISSION_ITEM_INT_DATA],
            now: Instant,
        ) -> Option<SyncEvent> {
            let (mut out, mut event) = sync.poll(now, true);
            while let Some(m) = out.pop() {
                let answer = match m {
                    MavMessage::MISSION_REQUEST_LIST(_) => {
                        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                            count: list.len() as u16,
                            target_system: ME.system.0,
                            target_component: ME.component.0,
                            mission_type: MavMissionType::MAV_MISSION_TYPE_RALLY,
                            opaque_id: 0,
                        })
                    }
                    MavMessage::MISSION_REQUEST_INT(r) => {
                        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                            target_system: ME.system.0,
                            target_component: ME.component.0,
                            mission_type: MavMissionType::MAV_MISSION_TYPE_RALLY,
                            ..list[usize::from(r.seq)].clone()
                        })
                    }
                    _ => continue,
                };
                let (more, e) = sync.on_message(&answer, AP, now);
                out.extend(more);
                event = event.or(e);
            }
            event
        }

        #[test]
        fn given_a_list_then_loaded_once_and_again_only_when_it_changes() {
            let p = params(RallyAltitude::Elevation);
            let t0 = Instant::now();
            let mut sync = RallySync::new(ME, AP, &p, t0);
            let list = vec![
                item(0, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0),
                item(1, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 3.0),
            ];
            let e = serve(&mut sync, &list, t0);
            assert!(
                matches!(&e, Some(SyncEvent::Loaded { points, first: true, .. }) if points.len() == 2)
            );
            // Not due before the refresh period.
            assert!(serve(&mut sync, &list, t0 + Duration::from_secs(10)).is_none());
            assert_eq!(sync.stats().downloads, 1);
            // Due, unchanged: downloaded, nothing to say.
            assert!(serve(&mut sync, &list, t0 + Duration::from_secs(31)).is_none());
            assert_eq!(sync.stats().downloads, 2);
            // Changed on the autopilot: said.
            let changed = vec![list[0].clone()];
            let e = serve(&mut sync, &changed, t0 + Duration::from_secs(62));
            assert!(
                matches!(&e, Some(SyncEvent::Loaded { points, first: false, .. }) if points.len() == 1)
            );
            assert_eq!(sync.points().len(), 1);
        }

        #[test]
        fn given_no_answer_then_unavailable_once_a_streak_and_the_last_list_kept() {
            let p = params(RallyAltitude::Elevation);
            let t0 = Instant::now();
            let mut sync = RallySync::new(ME, AP, &p, t0);
            let list = vec![item(0, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0)];
            serve(&mut sync, &list, t0);
            let mut t = t0 + Duration::from_secs(31);
            let mut events = Vec::new();
            // The autopilot goes silent for two refresh periods.
            while t < t0 + Duration::from_secs(100) {
                if let (_, Some(e)) = sync.poll(t, true) {
                    events.push(e);
                }
                t += Duration::from_millis(100);
            }
            assert!(
                matches!(
                    &events[..],
                    [
                        SyncEvent::Unavailable {
                            first_of_streak: true,
                            ..
                        },
                        SyncEvent::Unavailable {
                            first_of_streak: false,
                            ..
                        }
                    ]
                ),
                "{events:?}"
            );
            assert_eq!(sync.points().len(), 1, "the last list read stays in use");
        }

        #[test]
        fn items_that_are_not_rally_points_are_skipped_with_why() {
            let p = params(RallyAltitude::Elevation);
            let t0 = Instant::now();
            let mut sync = RallySync::new(ME, AP, &p, t0);
            let mut bad = item(1, MavFrame::MAV_FRAME_LOCAL_NED, 0.0);
            bad.seq = 1;
            let list = vec![item(0, MavFrame::MAV_FRAME_GLOBAL, 590.0), bad];
            let Some(SyncEvent::Loaded {
                points, skipped, ..
            }) = serve(&mut sync, &list, t0)
            else {
                panic!("loaded")
            };
            assert_eq!(points.len(), 1);
            assert!(matches!(&skipped[..], [ItemRefused::Frame { seq: 1, .. }]));
        }
    }
}
