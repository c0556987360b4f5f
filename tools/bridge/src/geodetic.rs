//! Kestrel's local frame on the Earth: the world frame ξ (north, west, up, its origin
//! the ground under the start) placed at `[ground] origin` on the WGS-84 ellipsoid,
//! and the attitude η (ZYX Euler, body forward-left-up) restated as the
//! north-east-down, forward-right-down angles that FlightGear, KML and MAVLink use.
//! Pure: no IO, no allocation.

use kestrel_common::config::GeoOrigin;
use kestrel_common::samples::PlantTruth;

/// A geodetic position: latitude and longitude in radians, height above the WGS-84
/// ellipsoid in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_rad: f64,
    pub lon_rad: f64,
    pub alt_m: f64,
}

impl Geodetic {
    pub fn lat_deg(&self) -> f64 {
        self.lat_rad.to_degrees()
    }
    pub fn lon_deg(&self) -> f64 {
        self.lon_rad.to_degrees()
    }
}

/// The vehicle's state in the north-east-down frame at its geodetic position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NedState {
    pub position: Geodetic,
    /// Height above the ground (ξ's z; the ground is flat), m.
    pub agl_m: f64,
    /// Roll, pitch and yaw (true heading) of the FRD body relative to NED, rad;
    /// heading in [0, 2π).
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub heading_rad: f64,
    /// Their time derivatives, rad/s.
    pub euler_rate_rad_s: [f64; 3],
    /// Velocity north, east, down, m/s.
    pub vel_ned_m_s: [f64; 3],
}

/// ξ = (north, west, up) → (north, east, down), m.
pub fn ned_of(xi: &[f64; 3]) -> [f64; 3] {
    [xi[0], -xi[1], -xi[2]]
}

/// The geodetic position of ξ (north-west-up metres from `origin`), by map_3d's
/// NED → geodetic on WGS-84.
pub fn geodetic_of(origin: &GeoOrigin, xi: &[f64; 3]) -> Geodetic {
    let [n, e, d] = ned_of(xi);
    let (lat, lon, alt) =
        map_3d::ned2geodetic(n, e, d, origin.lat_deg.to_radians(), origin.lon_deg.to_radians(), origin.alt_m, map_3d::Ellipsoid::WGS84);
    Geodetic { lat_rad: lat, lon_rad: lon, alt_m: alt }
}

/// A plant truth sample restated at `origin`. η's frames are NWU / FLU, NED / FRD is
/// a half turn about north (x) of both, so the ZYX angles become (φ, −θ, −ψ) and their
/// rates (φ̇, −θ̇, −ψ̇).
pub fn ned_state(origin: &GeoOrigin, truth: &PlantTruth) -> NedState {
    let [phi, theta, psi] = truth.eta_rad;
    let [dphi, dtheta, dpsi] = truth.eta_rate_rad_s;
    NedState {
        position: geodetic_of(origin, &truth.pos_m),
        agl_m: truth.pos_m[2],
        roll_rad: phi,
        pitch_rad: -theta,
        heading_rad: (-psi).rem_euclid(std::f64::consts::TAU),
        euler_rate_rad_s: [dphi, -dtheta, -dpsi],
        vel_ned_m_s: ned_of(&truth.vel_m_s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORIGIN: GeoOrigin = GeoOrigin { lat_deg: 37.6189, lon_deg: -122.375, alt_m: 4.0 };

    #[test]
    fn the_origin_is_the_origin_and_up_is_altitude() {
        let g = geodetic_of(&ORIGIN, &[0.0, 0.0, 0.0]);
        assert!((g.lat_deg() - ORIGIN.lat_deg).abs() < 1e-9 && (g.lon_deg() - ORIGIN.lon_deg).abs() < 1e-9, "{g:?}");
        assert!((g.alt_m - 4.0).abs() < 1e-6, "{g:?}");
        let up = geodetic_of(&ORIGIN, &[0.0, 0.0, 10.0]);
        assert!((up.alt_m - 14.0).abs() < 1e-6 && (up.lat_deg() - ORIGIN.lat_deg).abs() < 1e-9, "{up:?}");
    }

    #[test]
    fn x_is_north_and_y_is_west() {
        // 100 m north: latitude grows by 100 m over the meridian's radius of
        // curvature there, M = a(1 − e²)/(1 − e² sin²φ)^1.5 (about 6.3592e6 m at
        // 37.6°); longitude stays.
        let (a, e2) = (6_378_137.0_f64, 6.694_379_990_14e-3_f64);
        let m = a * (1.0 - e2) / (1.0 - e2 * ORIGIN.lat_deg.to_radians().sin().powi(2)).powf(1.5);
        let n = geodetic_of(&ORIGIN, &[100.0, 0.0, 0.0]);
        let dlat_m = (n.lat_deg() - ORIGIN.lat_deg).to_radians() * m;
        assert!((dlat_m - 100.0).abs() < 0.1, "{dlat_m}");
        assert!((n.lon_deg() - ORIGIN.lon_deg).abs() < 1e-9);
        // 100 m along +y is west: longitude falls.
        let w = geodetic_of(&ORIGIN, &[0.0, 100.0, 0.0]);
        assert!(w.lon_deg() < ORIGIN.lon_deg && (w.lat_deg() - ORIGIN.lat_deg).abs() < 1e-6, "{w:?}");
    }

    #[test]
    fn a_nose_left_yaw_is_a_heading_west_of_north() {
        let mut t = PlantTruth::default();
        t.eta_rad = [0.1, 0.2, 0.5];
        t.eta_rate_rad_s = [0.01, 0.02, 0.03];
        t.vel_m_s = [1.0, 2.0, 3.0];
        t.pos_m = [0.0, 0.0, 2.5];
        let s = ned_state(&ORIGIN, &t);
        assert_eq!((s.roll_rad, s.pitch_rad), (0.1, -0.2));
        assert!((s.heading_rad - (std::f64::consts::TAU - 0.5)).abs() < 1e-12, "{}", s.heading_rad);
        assert_eq!(s.euler_rate_rad_s, [0.01, -0.02, -0.03]);
        assert_eq!(s.vel_ned_m_s, [1.0, -2.0, -3.0]);
        assert_eq!(s.agl_m, 2.5);
    }
}
