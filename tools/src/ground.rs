//! The paper's virtual clients from a log: `kestrel kml` (the flight as a Google
//! Earth document) and `kestrel flightgear` (the flight replayed to FlightGear at
//! its own pace, or faster).

use kestrel_bridge::clients::{FlightGearLink, FlightGearReport, Pacer};
use kestrel_bridge::kml::{self, FlightTrack, KmlHeader};
use kestrel_flightlog::LogContents;
use std::net::SocketAddr;
use std::time::{Duration, Instant, SystemTime};

/// When the log's flight began: the logger's `started_unix_ns`, or None for a log
/// written before it recorded one.
pub fn log_epoch(c: &LogContents) -> Option<SystemTime> {
    let ns: u64 = c.metadata.get("kestrel.run")?.get("started_unix_ns")?.parse().ok()?;
    Some(SystemTime::UNIX_EPOCH + Duration::from_nanos(ns))
}

/// The KML document of a log: its truth at `rate_hz` as the track, its actuator
/// commands' failsafe entries as placemarks, its scenario's reference path. Without
/// a recorded start the track is dated from the Unix epoch.
pub fn kml_of_log(c: &LogContents, rate_hz: f64) -> (String, usize) {
    let mut track = FlightTrack::new(c.cfg.ground.origin, rate_hz);
    for (tick, truth) in &c.truth {
        track.push_truth(truth);
        if let Some(cmd) = c.actuator.get(tick) {
            track.push_actuator(cmd);
        }
    }
    let name = format!("kestrel {}", c.cfg.scenario);
    let epoch = log_epoch(c).unwrap_or(SystemTime::UNIX_EPOCH);
    let reference = kml::reference_path(&c.cfg, rate_hz.min(10.0));
    (kml::render(&KmlHeader { name: &name, epoch }, &track, &reference), track.points().len())
}

/// A log's truth to FlightGear at `[ground] flightgear_rate_hz`, `speed` times as
/// fast as it flew (each packet sent at its flight time over `speed`, on the
/// monotonic clock), until the log ends or `stop` says so.
pub fn flightgear_of_log(c: &LogContents, to: SocketAddr, speed: f64, stop: impl Fn() -> bool) -> std::io::Result<FlightGearReport> {
    let mut link = FlightGearLink::open(to, &c.cfg)?;
    let mut pacer = Pacer::new(c.cfg.ground.flightgear_rate_hz);
    let first_ns = c.truth.values().next().map_or(0, |t| t.header.stamp_ns);
    let t0 = Instant::now();
    for truth in c.truth.values() {
        if !pacer.pass(truth.header.stamp_ns) {
            continue;
        }
        let due = t0 + Duration::from_secs_f64(truth.header.stamp_ns.saturating_sub(first_ns) as f64 * 1e-9 / speed);
        // Sleeps a little at a time so that a stop is seen at once.
        while let Some(left) = due.checked_duration_since(Instant::now()) {
            if stop() {
                return Ok(link.report().clone());
            }
            std::thread::sleep(left.min(Duration::from_millis(50)));
        }
        if stop() {
            break;
        }
        link.send(truth);
    }
    Ok(link.report().clone())
}
