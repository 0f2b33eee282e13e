//! WGS-84 geodesy: geodetic ↔ ECEF ↔ a local tangent plane.
//!
//! Everything is exact to floating-point precision (no flat-earth shortcut):
//! positions go through Earth-centred, Earth-fixed (ECEF) coordinates and a
//! rotation into the north-east-down (NED) frame of the origin.
//!
//! Two local views of a point are offered:
//! - [`LocalFrame::ned_from_geodetic`]: the plain tangent-plane NED vector. Its
//!   "down" includes the Earth's curvature (a point 25 km away on the same
//!   ellipsoid height lies about 49 m *below* the tangent plane), so it is not a
//!   height above the ground.
//! - [`LocalFrame::local_from_geodetic`]: north and east from the tangent plane,
//!   *height* as the geodetic altitude above the origin's. This is the frame the
//!   glide problem is posed in (flat ground at a height, sites with heights), and
//!   the one scenario files use; [`LocalFrame::geodetic_from_local`] inverts it.

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 semi-minor axis, m.
pub const WGS84_B_M: f64 = WGS84_A_M * (1.0 - WGS84_F);
/// First eccentricity squared.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A geodetic position on WGS-84. `alt_m` is the height above the ellipsoid;
/// MAVLink's AMSL altitudes are used as-is (the geoid offset is the same for
/// every point of a local problem to well under a metre over tens of km).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Geodetic {
    pub lat_rad: f64,
    pub lon_rad: f64,
    pub alt_m: f64,
}

impl Geodetic {
    pub fn from_deg(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Self {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            alt_m,
        }
    }

    pub fn lat_deg(&self) -> f64 {
        self.lat_rad.to_degrees()
    }

    pub fn lon_deg(&self) -> f64 {
        self.lon_rad.to_degrees()
    }

    pub fn is_finite(&self) -> bool {
        self.lat_rad.is_finite() && self.lon_rad.is_finite() && self.alt_m.is_finite()
    }

    /// ECEF coordinates, m.
    pub fn to_ecef_m(&self) -> Vector3<f64> {
        let (sin_lat, cos_lat) = self.lat_rad.sin_cos();
        let (sin_lon, cos_lon) = self.lon_rad.sin_cos();
        // Prime-vertical radius of curvature.
        let n_m = WGS84_A_M / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
        Vector3::new(
            (n_m + self.alt_m) * cos_lat * cos_lon,
            (n_m + self.alt_m) * cos_lat * sin_lon,
            (n_m * (1.0 - WGS84_E2) + self.alt_m) * sin_lat,
        )
    }

    /// Inverse of [`Geodetic::to_ecef_m`] by Bowring's method with two
    /// refinements: sub-millimetre from the Earth's centre region to orbit.
    pub fn from_ecef_m(ecef_m: &Vector3<f64>) -> Self {
        let (x, y, z) = (ecef_m.x, ecef_m.y, ecef_m.z);
        let p = x.hypot(y);
        let lon_rad = y.atan2(x);
        let ep2 = (WGS84_A_M * WGS84_A_M - WGS84_B_M * WGS84_B_M) / (WGS84_B_M * WGS84_B_M);
        // Parametric latitude as the first guess, then Bowring's update.
        let mut beta = (z * WGS84_A_M).atan2(p * WGS84_B_M);
        let mut lat_rad = 0.0;
        for _ in 0..3 {
            let (sb, cb) = beta.sin_cos();
            lat_rad =
                (z + ep2 * WGS84_B_M * sb * sb * sb).atan2(p - WGS84_E2 * WGS84_A_M * cb * cb * cb);
            beta = ((1.0 - WGS84_F) * lat_rad.sin()).atan2(lat_rad.cos());
        }
        let (sin_lat, cos_lat) = lat_rad.sin_cos();
        // Height formula that stays well conditioned at the poles.
        let alt_m =
            p * cos_lat + z * sin_lat - WGS84_A_M * (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
        Self {
            lat_rad,
            lon_rad,
            alt_m,
        }
    }
}

/// A point in the local frame: tangent-plane north and east, and height above
/// the origin's altitude (see the module docs for why height is geodetic).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LocalPosition {
    pub north_m: f64,
    pub east_m: f64,
    pub height_m: f64,
}

/// The local tangent plane about an origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: Geodetic,
    origin_ecef_m: Vector3<f64>,
    /// Rotation taking an ECEF difference vector into the origin's NED axes.
    r_ecef_to_ned: Matrix3<f64>,
}

impl LocalFrame {
    pub fn new(origin: Geodetic) -> Self {
        let (sin_lat, cos_lat) = origin.lat_rad.sin_cos();
        let (sin_lon, cos_lon) = origin.lon_rad.sin_cos();
        #[rustfmt::skip]
        let r_ecef_to_ned = Matrix3::new(
            -sin_lat * cos_lon, -sin_lat * sin_lon,  cos_lat,
            -sin_lon,            cos_lon,            0.0,
            -cos_lat * cos_lon, -cos_lat * sin_lon, -sin_lat,
        );
        Self {
            origin,
            origin_ecef_m: origin.to_ecef_m(),
            r_ecef_to_ned,
        }
    }

    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// Tangent-plane NED vector of `point` from the origin, m.
    pub fn ned_from_geodetic(&self, point: &Geodetic) -> Vector3<f64> {
        self.r_ecef_to_ned * (point.to_ecef_m() - self.origin_ecef_m)
    }

    /// Inverse of [`LocalFrame::ned_from_geodetic`].
    pub fn geodetic_from_ned(&self, ned_m: &Vector3<f64>) -> Geodetic {
        let ecef_m = self.origin_ecef_m + self.r_ecef_to_ned.transpose() * ned_m;
        Geodetic::from_ecef_m(&ecef_m)
    }

    /// North and east on the tangent plane, height above the origin's altitude.
    pub fn local_from_geodetic(&self, point: &Geodetic) -> LocalPosition {
        let ned_m = self.ned_from_geodetic(point);
        LocalPosition {
            north_m: ned_m.x,
            east_m: ned_m.y,
            height_m: point.alt_m - self.origin.alt_m,
        }
    }

    /// Inverse of [`LocalFrame::local_from_geodetic`]: finds the tangent-plane
    /// "down" at which the point has the requested geodetic height. The down
    /// offset changes the geodetic height almost one for one (the normals differ
    /// by under a degree within 100 km), so the fixed-point iteration gains
    /// about four digits a step.
    pub fn geodetic_from_local(&self, local: &LocalPosition) -> Geodetic {
        let target_alt_m = self.origin.alt_m + local.height_m;
        let horiz2_m2 = local.north_m * local.north_m + local.east_m * local.east_m;
        // Curvature drop of the tangent plane as the first guess.
        let mut down_m = horiz2_m2 / (2.0 * WGS84_A_M) - local.height_m;
        let mut point = self.origin;
        for _ in 0..8 {
            point = self.geodetic_from_ned(&Vector3::new(local.north_m, local.east_m, down_m));
            let err_m = point.alt_m - target_alt_m;
            if err_m.abs() < 1e-6 {
                break;
            }
            // Higher than wanted → move down (positive down).
            let cos_tilt = (1.0 - horiz2_m2 / (WGS84_A_M * WGS84_A_M)).max(0.5).sqrt();
            down_m += err_m / cos_tilt;
        }
        point
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CMAC: (f64, f64, f64) = (-35.363261, 149.165230, 584.0);

    #[test]
    fn ecef_of_reference_points() {
        // Given points on the equator and at the pole, then ECEF is the axes.
        let p = Geodetic::from_deg(0.0, 0.0, 0.0).to_ecef_m();
        assert!((p - Vector3::new(WGS84_A_M, 0.0, 0.0)).norm() < 1e-6);
        let p = Geodetic::from_deg(90.0, 0.0, 100.0).to_ecef_m();
        assert!((p - Vector3::new(0.0, 0.0, WGS84_B_M + 100.0)).norm() < 1e-6);
        let p = Geodetic::from_deg(0.0, 90.0, -50.0).to_ecef_m();
        assert!((p - Vector3::new(0.0, WGS84_A_M - 50.0, 0.0)).norm() < 1e-6);
    }

    #[test]
    fn ecef_round_trip_is_submillimetre_everywhere() {
        for lat in [-89.9, -60.0, -35.36, 0.0, 12.5, 47.4, 89.99] {
            for lon in [-179.9, -74.0, 0.0, 8.5, 149.2] {
                for alt in [-400.0, 0.0, 584.0, 3000.0, 20_000.0] {
                    let g = Geodetic::from_deg(lat, lon, alt);
                    let back = Geodetic::from_ecef_m(&g.to_ecef_m());
                    assert!(
                        (back.lat_rad - g.lat_rad).abs() < 1e-11,
                        "lat at {lat},{lon},{alt}"
                    );
                    assert!((back.lon_rad - g.lon_rad).abs() < 1e-11);
                    assert!(
                        (back.alt_m - g.alt_m).abs() < 1e-4,
                        "alt {} vs {alt}",
                        back.alt_m
                    );
                }
            }
        }
    }

    #[test]
    fn small_offsets_match_the_radii_of_curvature() {
        // Given an origin and a point 0.001° north and 0.001° east at the same
        // height, then NED matches meridian and prime-vertical arcs to a mm.
        let (lat, lon, alt) = CMAC;
        let frame = LocalFrame::new(Geodetic::from_deg(lat, lon, alt));
        let d = 0.001_f64;
        let ned = frame.ned_from_geodetic(&Geodetic::from_deg(lat + d, lon + d, alt));
        let s2 = lat.to_radians().sin().powi(2);
        let m = WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2).powf(1.5) + alt;
        let n = WGS84_A_M / (1.0 - WGS84_E2 * s2).sqrt() + alt;
        let north_expected = m * d.to_radians();
        let east_expected = n * lat.to_radians().cos() * d.to_radians();
        assert!(
            (ned.x - north_expected).abs() < 2e-3,
            "{} vs {north_expected}",
            ned.x
        );
        assert!(
            (ned.y - east_expected).abs() < 2e-3,
            "{} vs {east_expected}",
            ned.y
        );
    }

    #[test]
    fn ned_preserves_distances() {
        // Rotation only: |ned| equals the straight-line ECEF distance.
        let o = Geodetic::from_deg(40.7, -74.0, 0.0);
        let frame = LocalFrame::new(o);
        let p = Geodetic::from_deg(41.1, -74.3, 3000.0);
        let ned = frame.ned_from_geodetic(&p);
        let chord = (p.to_ecef_m() - o.to_ecef_m()).norm();
        assert!((ned.norm() - chord).abs() < 1e-6);
        let back = frame.geodetic_from_ned(&ned);
        assert!((back.lat_rad - p.lat_rad).abs() < 1e-12);
        assert!((back.alt_m - p.alt_m).abs() < 1e-5);
    }

    #[test]
    fn tangent_plane_down_includes_curvature() {
        // Given a point 25 km north on the same ellipsoid height, then it lies
        // about d²/2R ≈ 49 m below the tangent plane, while its local height is 0.
        let frame = LocalFrame::new(Geodetic::from_deg(40.7, -74.0, 0.0));
        let p = frame.geodetic_from_local(&LocalPosition {
            north_m: 25_000.0,
            east_m: 0.0,
            height_m: 0.0,
        });
        let ned = frame.ned_from_geodetic(&p);
        assert!((ned.z - 49.1).abs() < 0.5, "down {}", ned.z);
        assert!(p.alt_m.abs() < 1e-5);
    }

    #[test]
    fn local_round_trip_within_a_millimetre_over_50_km() {
        let frame = LocalFrame::new(Geodetic::from_deg(CMAC.0, CMAC.1, CMAC.2));
        for (n, e, h) in [
            (0.0, 0.0, 0.0),
            (13_163.0, -7_164.9, 3000.0),
            (-50_000.0, 0.0, 120.0),
            (35_355.0, 35_355.0, 5000.0),
            (1.0, -2.0, -30.0),
        ] {
            let local = LocalPosition {
                north_m: n,
                east_m: e,
                height_m: h,
            };
            let g = frame.geodetic_from_local(&local);
            assert!((g.alt_m - (CMAC.2 + h)).abs() < 1e-5);
            let back = frame.local_from_geodetic(&g);
            assert!(
                (back.north_m - n).abs() < 1e-3,
                "north {} vs {n}",
                back.north_m
            );
            assert!(
                (back.east_m - e).abs() < 1e-3,
                "east {} vs {e}",
                back.east_m
            );
            assert!((back.height_m - h).abs() < 1e-5);
        }
    }
}
