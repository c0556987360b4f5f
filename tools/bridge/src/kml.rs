//! Google Earth's view of a flight: a KML 2.2 document with the flown path as a
//! `gx:Track` (a time, an absolute position and the attitude per point), the
//! reference path as a `LineString`, and placemarks at the start, the end and every
//! failsafe entry. Pure: [`FlightTrack`] takes the samples a log or the bus gives it
//! and renders the document; writing the file is the caller's.

use crate::geodetic::{geodetic_of, ned_state, Geodetic, NedState};
use kestrel_common::config::{Config, GeoOrigin};
use kestrel_common::reference::ReferenceGenerator;
use kestrel_common::samples::{status, ActuatorCommand, PlantTruth};
use kestrel_scene::RateGate;
use std::fmt::Write;
use std::time::{Duration, SystemTime};

/// One point of the flown path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Flight time (the tick's), s.
    pub t_s: f64,
    pub state: NedState,
}

/// A placemark: what happened, when and where.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub name: String,
    pub t_s: f64,
    pub position: Geodetic,
}

/// How many recent truth positions a track keeps, by tick, to place a failsafe
/// entry where the vehicle was at its tick: live, the bridge drains each topic's
/// buffer in turn (up to 512 samples each, its observers' depth), so a tick's truth
/// can come that many ticks before or after its command. Twice that, and more.
const RECENT: usize = 2048;

/// The flown path at a chosen rate, and the failsafe entries, as the samples come.
pub struct FlightTrack {
    origin: GeoOrigin,
    gate: RateGate,
    points: Vec<TrackPoint>,
    /// The latest truth seen (every sample, not only the gated ones): the end.
    latest: Option<TrackPoint>,
    /// The last [`RECENT`] truth positions, at `seq % RECENT`.
    recent: Vec<Option<(u64, Geodetic)>>,
    /// Failsafe entries whose tick's truth has not come yet: (tick, time).
    pending: Vec<(u64, f64)>,
    failsafe_entries: Vec<Mark>,
    in_failsafe: bool,
}

impl FlightTrack {
    pub fn new(origin: GeoOrigin, rate_hz: f64) -> Self {
        Self {
            origin,
            gate: RateGate::new(rate_hz),
            points: Vec::new(),
            latest: None,
            recent: vec![None; RECENT],
            pending: Vec::new(),
            failsafe_entries: Vec::new(),
            in_failsafe: false,
        }
    }

    /// A plant truth sample: a track point when the rate gate passes it. A sample
    /// with a non-finite position (a diverged plant) is left out: KML has no NaN.
    pub fn push_truth(&mut self, truth: &PlantTruth) {
        if !truth.pos_m.iter().all(|x| x.is_finite()) {
            return;
        }
        let p = TrackPoint { t_s: truth.header.t_s(), state: ned_state(&self.origin, truth) };
        let seq = truth.header.seq;
        self.latest = Some(p);
        self.recent[seq as usize % RECENT] = Some((seq, p.state.position));
        // An entry whose tick this is (or one passed over, its truth never logged).
        let mut i = 0;
        while i < self.pending.len() {
            if self.pending[i].0 <= seq {
                let (_, t_s) = self.pending.swap_remove(i);
                self.mark_failsafe(t_s, p.state.position);
            } else {
                i += 1;
            }
        }
        if self.gate.pass(truth.header.stamp_ns) {
            self.points.push(p);
        }
    }

    /// An actuator command: its FAILSAFE bit rising is a failsafe entry, marked where
    /// the vehicle was at the command's tick.
    pub fn push_actuator(&mut self, cmd: &ActuatorCommand) {
        let failsafe = cmd.status & status::FAILSAFE != 0;
        if failsafe && !self.in_failsafe {
            let seq = cmd.header.seq;
            match self.recent[seq as usize % RECENT] {
                Some((s, at)) if s == seq => self.mark_failsafe(cmd.header.t_s(), at),
                _ => self.pending.push((seq, cmd.header.t_s())),
            }
        }
        self.in_failsafe = failsafe;
    }

    fn mark_failsafe(&mut self, t_s: f64, position: Geodetic) {
        let n = self.failsafe_entries.len() + 1;
        self.failsafe_entries.push(Mark { name: format!("failsafe {n}"), t_s, position });
    }

    pub fn points(&self) -> &[TrackPoint] {
        &self.points
    }

    /// Start, end and every failsafe entry, in time order.
    pub fn marks(&self) -> Vec<Mark> {
        let mut entries = self.failsafe_entries.clone();
        entries.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let mut marks = Vec::with_capacity(self.failsafe_entries.len() + 2);
        if let Some(first) = self.points.first() {
            marks.push(Mark { name: "start".into(), t_s: first.t_s, position: first.state.position });
        }
        marks.extend(entries);
        if let Some(last) = self.latest {
            marks.push(Mark { name: "end".into(), t_s: last.t_s, position: last.state.position });
        }
        marks
    }
}

/// The most points a reference path is drawn with (a week-long run at 10 Hz would be
/// six million).
const MAX_REFERENCE_POINTS: f64 = 20_000.0;

/// The reference path ξ_d(t) of `cfg` over its run, sampled at `rate_hz` (less for a
/// long run: at most [`MAX_REFERENCE_POINTS`]), placed at `[ground] origin`.
pub fn reference_path(cfg: &Config, rate_hz: f64) -> Vec<Geodetic> {
    let r = ReferenceGenerator::from_config(&cfg.reference);
    let rate_hz = rate_hz.min(MAX_REFERENCE_POINTS / cfg.run.duration_s);
    let n = (cfg.run.duration_s * rate_hz).floor() as usize;
    (0..=n)
        .map(|i| {
            let p = r.at(i as f64 / rate_hz).pos;
            geodetic_of(&cfg.ground.origin, &[p.x, p.y, p.z])
        })
        .collect()
}

/// What the document is called and when its flight began.
pub struct KmlHeader<'a> {
    pub name: &'a str,
    /// The wall clock at flight time 0: each `<when>` is this plus the point's time.
    pub epoch: SystemTime,
}

/// The KML 2.2 document of `track` beside `reference`.
pub fn render(head: &KmlHeader, track: &FlightTrack, reference: &[Geodetic]) -> String {
    let when = |t_s: f64| humantime::format_rfc3339_millis(head.epoch + Duration::from_secs_f64(t_s.max(0.0)));
    let coord = |g: &Geodetic| format!("{:.8} {:.8} {:.3}", g.lon_deg(), g.lat_deg(), g.alt_m);
    let mut s = String::with_capacity(256 + track.points.len() * 120 + reference.len() * 40);
    s.push_str(concat!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n",
        "<kml xmlns=\"http://www.opengis.net/kml/2.2\" xmlns:gx=\"http://www.google.com/kml/ext/2.2\">\n",
        "<Document>\n",
    ));
    let _ = writeln!(s, "<name>{}</name>", escape(head.name));
    // KML colours are aabbggrr: the flown path orange, the reference white.
    s.push_str("<Style id=\"flown\"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle></Style>\n");
    s.push_str("<Style id=\"reference\"><LineStyle><color>ffffffff</color><width>1</width></LineStyle></Style>\n");

    s.push_str("<Placemark><name>flown path</name><styleUrl>#flown</styleUrl>\n<gx:Track>\n<altitudeMode>absolute</altitudeMode>\n");
    for p in &track.points {
        let _ = writeln!(s, "<when>{}</when>", when(p.t_s));
    }
    for p in &track.points {
        let _ = writeln!(s, "<gx:coord>{}</gx:coord>", coord(&p.state.position));
    }
    // heading (true, clockwise from north), tilt (pitch, nose up positive), roll
    // (right side down positive), degrees.
    for p in &track.points {
        let st = &p.state;
        let _ = writeln!(s, "<gx:angles>{:.3} {:.3} {:.3}</gx:angles>", st.heading_rad.to_degrees(), st.pitch_rad.to_degrees(), st.roll_rad.to_degrees());
    }
    s.push_str("</gx:Track></Placemark>\n");

    s.push_str("<Placemark><name>reference path</name><styleUrl>#reference</styleUrl>\n<LineString><altitudeMode>absolute</altitudeMode><coordinates>\n");
    for g in reference {
        let _ = writeln!(s, "{:.8},{:.8},{:.3}", g.lon_deg(), g.lat_deg(), g.alt_m);
    }
    s.push_str("</coordinates></LineString></Placemark>\n");

    for m in track.marks() {
        let g = &m.position;
        let _ = writeln!(
            s,
            "<Placemark><name>{}</name><TimeStamp><when>{}</when></TimeStamp><Point><altitudeMode>absolute</altitudeMode><coordinates>{:.8},{:.8},{:.3}</coordinates></Point></Placemark>",
            escape(&m.name),
            when(m.t_s),
            g.lon_deg(),
            g.lat_deg(),
            g.alt_m
        );
    }
    s.push_str("</Document>\n</kml>\n");
    s
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::Header;

    const ORIGIN: GeoOrigin = GeoOrigin { lat_deg: 37.6189, lon_deg: -122.375, alt_m: 4.0 };

    fn truth(k: u64, x: f64) -> PlantTruth {
        PlantTruth { header: Header::at_tick(k, 2_000_000), pos_m: [x, 0.0, 1.0], ..Default::default() }
    }

    fn actuator(k: u64, failsafe: bool) -> ActuatorCommand {
        ActuatorCommand { header: Header::at_tick(k, 2_000_000), status: if failsafe { status::FAILSAFE } else { 0 }, ..Default::default() }
    }

    #[test]
    fn the_track_keeps_one_point_per_period_and_marks_each_failsafe_entry() {
        let mut t = FlightTrack::new(ORIGIN, 10.0);
        // 1 s at 500 Hz, the failsafe entered at ticks 100 and 300 (left at 200).
        for k in 0..500 {
            t.push_truth(&truth(k, k as f64 * 0.01));
            t.push_actuator(&actuator(k, (100..200).contains(&k) || k >= 300));
        }
        assert_eq!(t.points().len(), 10, "0.0, 0.1 … 0.9 s");
        assert!((t.points()[3].t_s - 0.3).abs() < 1e-12);
        let names: Vec<String> = t.marks().into_iter().map(|m| m.name).collect();
        assert_eq!(names, ["start", "failsafe 1", "failsafe 2", "end"]);
        let marks = t.marks();
        assert!((marks[1].t_s - 0.2).abs() < 1e-12 && (marks[2].t_s - 0.6).abs() < 1e-12);
        assert!((marks[3].t_s - 0.998).abs() < 1e-12, "the end is the last sample, not the last point");
        // Each entry where the vehicle was at its tick (x = k · 1 cm).
        let x_at = |m: &Mark| crate::geodetic::geodetic_of(&ORIGIN, &[m.t_s / 0.002 * 0.01, 0.0, 1.0]);
        assert_eq!(marks[1].position, x_at(&marks[1]));
        assert_eq!(marks[2].position, x_at(&marks[2]));
    }

    #[test]
    fn a_failsafe_entry_seen_before_its_ticks_truth_is_placed_when_the_truth_comes() {
        let mut t = FlightTrack::new(ORIGIN, 10.0);
        // Live, a batch of actuator commands can come before the same ticks' truth.
        for k in 0..50 {
            t.push_actuator(&actuator(k, k >= 20));
        }
        for k in 0..50 {
            t.push_truth(&truth(k, k as f64 * 0.01));
        }
        let marks = t.marks();
        assert_eq!(marks[1].name, "failsafe 1");
        assert_eq!(marks[1].position, crate::geodetic::geodetic_of(&ORIGIN, &[0.2, 0.0, 1.0]), "tick 20's position");
        // A diverged sample is no point.
        t.push_truth(&truth(50, f64::NAN));
        assert_eq!(t.marks().last().unwrap().t_s, 49.0 * 0.002);
    }

    #[test]
    fn a_failsafe_entry_whose_truth_came_a_whole_drain_earlier_keeps_its_position() {
        // Live, the bridge drains up to 512 samples of one topic before the next: a
        // tick's truth can be that many ticks older than its command.
        let mut t = FlightTrack::new(ORIGIN, 10.0);
        for k in 0..512 {
            t.push_truth(&truth(k, k as f64 * 0.01));
        }
        for k in 0..512 {
            t.push_actuator(&actuator(k, k >= 3));
        }
        let marks = t.marks();
        assert_eq!(marks[1].name, "failsafe 1");
        assert_eq!(marks[1].position, crate::geodetic::geodetic_of(&ORIGIN, &[0.03, 0.0, 1.0]), "tick 3's position");
    }

    #[test]
    fn the_document_lists_every_when_coord_and_angles_of_the_track() {
        let mut t = FlightTrack::new(ORIGIN, 10.0);
        for k in 0..100 {
            t.push_truth(&truth(k, 0.0));
        }
        let epoch = SystemTime::UNIX_EPOCH + Duration::from_secs(1_797_897_600);
        let doc = render(&KmlHeader { name: "a & b", epoch }, &t, &[geodetic_of(&ORIGIN, &[0.0; 3])]);
        assert_eq!(doc.matches("<when>").count(), 2 + 2, "two points, two placemarks");
        assert_eq!(doc.matches("<gx:coord>").count(), 2);
        assert_eq!(doc.matches("<gx:angles>").count(), 2);
        assert!(doc.contains("<when>2026-12-22T00:00:00.100Z</when>"), "{doc}");
        assert!(doc.contains("<gx:coord>-122.37500000 37.61890000 5.000</gx:coord>"), "{doc}");
        assert!(doc.contains("<name>a &amp; b</name>"));
        assert!(doc.contains("-122.37500000,37.61890000,4.000\n"), "the reference on the ground at the origin");
    }
}
