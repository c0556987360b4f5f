//! `[ground]`: the ground links (`kestrel bridge`, `kestrel up --foxglove`,
//! `--flightgear`, `--kml`): the flight served live over the Foxglove WebSocket
//! protocol, streamed to FlightGear, kept in a KML file for Google Earth. They run
//! outside the real-time set and never slow the flight; these settings only shape
//! what a client receives.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The 3D view's topics, which `rate_hz` may also name.
pub const VIEW_TOPICS: [&str; 2] = ["/tf", "/scene"];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// The most samples a second sent per topic, e.g. `{ "plant/truth" = 50 }` for
    /// a remote client (0: every sample). Keys: the topology's topics, `/tf`, `/scene`.
    #[serde(default)]
    pub rate_hz: BTreeMap<String, f64>,
    /// The rate of every topology topic `rate_hz` does not name (0: every sample);
    /// `/tf` and `/scene` keep the view's own rates (50 Hz, 1 Hz) unless named.
    #[serde(default)]
    pub default_rate_hz: f64,
    /// Messages queued per client; past it, the oldest are dropped (a slow client
    /// is decimated, never waited for).
    #[serde(default = "d_backlog")]
    pub client_backlog: usize,
    /// Where the local frame's origin (ξ = 0, the ground under the start) lies on
    /// the WGS-84 ellipsoid: the geodetic positions FlightGear and KML are given.
    #[serde(default)]
    pub origin: GeoOrigin,
    /// Stream FlightGear's native FDM packet to this HOST:PORT from `kestrel up`
    /// (as `--flightgear` does); a non-loopback address needs `--allow-remote`.
    #[serde(default)]
    pub flightgear: Option<String>,
    /// FDM packets a second, of flight time.
    #[serde(default = "d_flightgear_rate")]
    pub flightgear_rate_hz: f64,
    /// Points a second of flight time on the KML's flown track.
    #[serde(default = "d_kml_rate")]
    pub kml_rate_hz: f64,
    /// Send MAVLink 2 to this `udpout:HOST:PORT` from `kestrel up` (as `--mavlink`
    /// does); a non-loopback address needs `--allow-remote`.
    #[serde(default)]
    pub mavlink: Option<String>,
    /// Each MAVLink telemetry stream's messages a second of flight time (HEARTBEAT
    /// and SYS_STATUS: once a second of wall time).
    #[serde(default = "d_mavlink_rate")]
    pub mavlink_rate_hz: f64,
}

fn d_mavlink_rate() -> f64 {
    10.0
}

/// A point on the Earth: latitude and longitude (WGS-84) in degrees, and the height
/// in metres that FlightGear and KML are given as their altitude (both take it as
/// above sea level; the geodetic conversion treats it as above the ellipsoid, which
/// shifts latitude and longitude by far less than a millimetre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoOrigin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// FlightGear's default airport, San Francisco International (KSFO), at its field
/// elevation.
impl Default for GeoOrigin {
    fn default() -> Self {
        Self { lat_deg: 37.6189, lon_deg: -122.3750, alt_m: 4.0 }
    }
}

fn d_flightgear_rate() -> f64 {
    60.0
}

fn d_kml_rate() -> f64 {
    10.0
}

fn d_backlog() -> usize {
    1024
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            rate_hz: BTreeMap::new(),
            default_rate_hz: 0.0,
            client_backlog: d_backlog(),
            origin: GeoOrigin::default(),
            flightgear: None,
            flightgear_rate_hz: d_flightgear_rate(),
            kml_rate_hz: d_kml_rate(),
            mavlink: None,
            mavlink_rate_hz: d_mavlink_rate(),
        }
    }
}

impl GroundConfig {
    /// The rate limit of a topic, Hz (0: none).
    pub fn rate_of(&self, topic: &str) -> f64 {
        self.rate_hz.get(topic).copied().unwrap_or(self.default_rate_hz)
    }

    pub(super) fn validate(&self, v: &mut Validator) {
        // What the link serves: the logged topics and the view's.
        let mut served: Vec<&str> = crate::topology::topic_infos().iter().filter(|t| t.logged).map(|t| t.name).collect();
        served.extend(VIEW_TOPICS);
        for (name, hz) in &self.rate_hz {
            let field = format!("ground.rate_hz.{name}");
            if !served.contains(&name.as_str()) {
                v.fail(&field, &format!("unknown topic `{name}`: the link serves {}", served.join(", ")));
            }
            v.nonneg(&field, *hz);
        }
        v.nonneg("ground.default_rate_hz", self.default_rate_hz);
        v.check("ground.client_backlog", (16..=1 << 20).contains(&self.client_backlog), "must be 16..=1048576 messages");
        let o = &self.origin;
        v.check("ground.origin.lat_deg", (-90.0..=90.0).contains(&o.lat_deg), &format!("must be -90..=90 degrees (got {})", o.lat_deg));
        v.check("ground.origin.lon_deg", (-180.0..=180.0).contains(&o.lon_deg), &format!("must be -180..=180 degrees (got {})", o.lon_deg));
        v.check("ground.origin.alt_m", (-500.0..=10_000.0).contains(&o.alt_m), &format!("must be -500..=10000 m (got {})", o.alt_m));
        if let Some(to) = &self.flightgear {
            v.check("ground.flightgear", to.parse::<std::net::SocketAddr>().is_ok(), &format!("`{to}` is no IP:PORT, e.g. 127.0.0.1:5500"));
        }
        if let Some(to) = &self.mavlink {
            let addr = to.strip_prefix("udpout:").map(str::parse::<std::net::SocketAddr>);
            v.check("ground.mavlink", matches!(addr, Some(Ok(_))), &format!("`{to}` is no udpout:IP:PORT, e.g. udpout:127.0.0.1:14550"));
        }
        for (field, hz) in [
            ("ground.flightgear_rate_hz", self.flightgear_rate_hz),
            ("ground.kml_rate_hz", self.kml_rate_hz),
            ("ground.mavlink_rate_hz", self.mavlink_rate_hz),
        ] {
            v.check(field, hz > 0.0 && hz <= 500.0, &format!("must be > 0 and ≤ 500 Hz, the tick rate (got {hz})"));
        }
    }
}
