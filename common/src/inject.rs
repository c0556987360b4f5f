//! Fault injection at the publisher (`[[fault]]`): while a fault on a topic is
//! active, its publisher alters what it sends, at the ticks the scenario names, so a
//! lockstep fault run is reproducible. Pure; allocation-free after construction.

use crate::config::{Config, FaultConfig, FaultKind};
use crate::samples::{Corrupt, Stamped};

pub struct Injector<T> {
    faults: Vec<FaultConfig>,
    dt_s: f64,
    /// The last sample sent unaltered (what a `stale` fault sends again).
    last: Option<T>,
    /// Samples altered so far.
    pub injected: u64,
}

impl<T: Corrupt + Stamped + Copy> Injector<T> {
    /// The faults of `cfg` on `topic` (none: `apply` passes every sample through).
    pub fn new(cfg: &Config, topic: &str) -> Self {
        Self {
            faults: cfg.fault.iter().filter(|f| f.topic.as_deref() == Some(topic)).cloned().collect(),
            dt_s: cfg.run.dt_s,
            last: None,
            injected: 0,
        }
    }

    /// What to send instead of `s`: None, send nothing.
    pub fn apply(&mut self, s: T) -> Option<T> {
        let seq = s.header().seq;
        let Some(kind) = self.faults.iter().find(|f| f.active_at(seq, self.dt_s)).map(|f| f.kind) else {
            self.last = Some(s);
            return Some(s);
        };
        self.injected += 1;
        let mut out = s;
        match kind {
            FaultKind::Nan => out.corrupt(f64::NAN),
            FaultKind::Inf => out.corrupt(f64::INFINITY),
            FaultKind::Range => out.corrupt(1e6),
            FaultKind::Stale => {
                if let Some(l) = self.last {
                    out = l;
                }
            }
            FaultKind::Drop => return None,
            // Process faults are the launcher's; no publisher sees them (not on a topic).
            FaultKind::Kill | FaultKind::Pause => {}
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::{Header, ImuSample};

    fn cfg(kind: &str) -> Config {
        let src = format!(
            "scenario = \"t\"\ncontroller = \"rise_ii\"\n[run]\nduration_s = 10.0\nwindow_start_s = 1.0\n[reference]\nkind = \"hold\"\n[vehicle]\n[plant]\n[position]\n[attitude]\n[[fault]]\nat_s = 1.0\nduration_s = 0.004\nkind = \"{kind}\"\ntopic = \"imu/sample\"\n"
        );
        Config::parse(&src, std::path::Path::new("t.toml")).unwrap()
    }

    fn imu(k: u64) -> ImuSample {
        ImuSample { header: Header::at_tick(k, 2_000_000), eta_rad: [0.1, 0.2, 0.3], ..Default::default() }
    }

    #[test]
    fn faults_hit_only_their_ticks_and_topic() {
        let c = cfg("nan");
        let mut i = Injector::<ImuSample>::new(&c, "imu/sample");
        assert_eq!(i.apply(imu(499)), Some(imu(499)), "before");
        assert!(i.apply(imu(500)).unwrap().eta_rad.iter().all(|x| x.is_nan()), "t = 1.0 s");
        assert!(i.apply(imu(501)).unwrap().eta_rad[2].is_nan());
        assert_eq!(i.apply(imu(502)), Some(imu(502)), "after 4 ms");
        assert_eq!(i.injected, 2);
        let mut other = Injector::<ImuSample>::new(&c, "rig/state");
        assert_eq!(other.apply(imu(500)), Some(imu(500)), "another topic");
    }

    #[test]
    fn stale_sends_the_last_good_sample_again() {
        let mut i = Injector::<ImuSample>::new(&cfg("stale"), "imu/sample");
        i.apply(imu(499));
        assert_eq!(i.apply(imu(500)).unwrap().header.seq, 499);
        assert_eq!(i.apply(imu(501)).unwrap().header.seq, 499);
        let mut r = Injector::<ImuSample>::new(&cfg("range"), "imu/sample");
        assert_eq!(r.apply(imu(500)).unwrap().eta_rad, [1e6; 3]);
    }

    #[test]
    fn drop_sends_nothing_for_its_ticks() {
        let mut i = Injector::<ImuSample>::new(&cfg("drop"), "imu/sample");
        assert_eq!(i.apply(imu(499)), Some(imu(499)));
        assert_eq!(i.apply(imu(500)), None);
        assert_eq!(i.apply(imu(501)), None);
        assert_eq!(i.apply(imu(502)), Some(imu(502)));
    }
}
