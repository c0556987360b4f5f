//! The run JSON of DESIGN §4 and the human summary beside the paper's figures.

use crate::sim::TickSamples;
use kestrel_common::metrics::{Case3Metrics, ErrorSummary, Metrics};
use kestrel_common::config::{Config, ControllerKind, Profile};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub scenario: String,
    pub controller: &'static str,
    pub mode: &'static str,
    pub profile: &'static str,
    pub sim_time_s: f64,
    pub steps: u64,
    pub window_start_s: f64,
    pub pos_err_max_m: [f64; 3],
    pub pos_err_rms_m: [f64; 3],
    pub att_err_max_deg: [f64; 3],
    pub att_err_rms_deg: [f64; 3],
    pub state_hash: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case3: Option<Case3Metrics>,
    /// ŝ at the end of the run (the paper's Figs. 9 and 17).
    pub s_hat_final: [f64; 3],
    /// False when the state went non-finite (the run diverged and stopped early).
    pub finite: bool,
    pub wall_s: f64,
    pub realtime_factor: f64,
    /// `kestrel up` only: the IPC figures of DESIGN §4.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ipc: Option<IpcSummary>,
    /// `kestrel up` only: per service, the scheduling it asked for, what it reported
    /// and what /proc says.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub services: Option<serde_json::Value>,
}

#[derive(Debug, Clone, Serialize)]
pub struct LatencyUs {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct IpcSummary {
    pub deadline_misses: u64,
    pub samples_lost: u64,
    /// state[k] published → actuator[k] received by the plant.
    pub e2e_latency_us: LatencyUs,
    pub wall_s: f64,
    pub realtime_factor: f64,
}

impl RunSummary {
    pub fn new(
        cfg: &Config,
        mode: &'static str,
        steps: u64,
        m: &Metrics,
        state_hash: String,
        wall_s: f64,
        last: &TickSamples,
    ) -> Self {
        Self::from_parts(cfg, mode, steps, m.errors(), m.case3(), m.finite(), state_hash, wall_s, last.setpoint.s_hat)
    }

    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        cfg: &Config,
        mode: &'static str,
        steps: u64,
        e: ErrorSummary,
        case3: Option<Case3Metrics>,
        finite: bool,
        state_hash: String,
        wall_s: f64,
        s_hat_final: [f64; 3],
    ) -> Self {
        let sim_time_s = steps as f64 * cfg.run.dt_s;
        Self {
            scenario: cfg.scenario.clone(),
            controller: cfg.controller.as_str(),
            mode,
            profile: match cfg.plant.profile {
                Profile::Ideal => "ideal",
                Profile::Realistic => "realistic",
            },
            sim_time_s,
            steps,
            window_start_s: cfg.run.window_start_s,
            pos_err_max_m: e.pos_err_max_m,
            pos_err_rms_m: e.pos_err_rms_m,
            att_err_max_deg: e.att_err_max_deg,
            att_err_rms_deg: e.att_err_rms_deg,
            state_hash,
            case3,
            s_hat_final,
            finite,
            wall_s,
            realtime_factor: if wall_s > 0.0 { sim_time_s / wall_s } else { f64::INFINITY },
            ipc: None,
            services: None,
        }
    }

    /// Broken bounds of the config, one line each (empty: the run passed).
    pub fn violations(&self, cfg: &Config) -> Vec<String> {
        let mut v = Vec::new();
        if !self.finite {
            v.push(format!("the state went non-finite at t = {:.3} s: the loop diverged", self.sim_time_s));
        }
        let Some(b) = &cfg.bounds else { return v };
        let axes = ["x", "y", "z"];
        let angles = ["roll", "pitch", "yaw"];
        if let Some(lim) = b.pos_err_max_m {
            for i in 0..3 {
                if !(self.pos_err_max_m[i] <= lim[i]) {
                    v.push(format!("|e_{}| max {:.4} m > bound {} m", axes[i], self.pos_err_max_m[i], lim[i]));
                }
            }
        }
        if let Some(lim) = b.att_err_max_deg {
            for i in 0..3 {
                if !(self.att_err_max_deg[i] <= lim[i]) {
                    v.push(format!("{} error max {:.3}° > bound {}°", angles[i], self.att_err_max_deg[i], lim[i]));
                }
            }
        }
        if let Some(c) = &self.case3 {
            if let Some(lim) = b.rise_time_max_s {
                match c.rise_time_s {
                    Some(r) if r <= lim => {}
                    Some(r) => v.push(format!("rise time {r:.2} s > bound {lim} s")),
                    None => v.push("the vehicle never reached the goal (rise time undefined)".into()),
                }
            }
            if let Some(lim) = b.overshoot_max_pct {
                if !(c.overshoot_pct <= lim) {
                    v.push(format!("overshoot {:.1} % > bound {lim} %", c.overshoot_pct));
                }
            }
            if let Some(lim) = b.hover_band_max_m {
                if !(c.hover_band_m <= lim) {
                    v.push(format!("hover band {:.4} m > bound {lim} m", c.hover_band_m));
                }
            }
            if let Some(lim) = b.recovery_max_s {
                match c.recovery_s {
                    Some(r) if r <= lim => {}
                    Some(r) => v.push(format!("recovery {r:.2} s > bound {lim} s")),
                    None => v.push("no recovery after the last bump was observed".into()),
                }
            }
        }
        v
    }

    /// The summary a person reads, with the paper's figures beside ours.
    pub fn human(&self, cfg: &Config) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        if self.wall_s > 0.0 {
            let _ = writeln!(
                s,
                "Kestrel {} — {} ({}, {} profile): {:.1} s simulated in {} ticks, {:.2} s wall ({:.0}× real time)",
                self.mode, self.scenario, self.controller, self.profile, self.sim_time_s, self.steps, self.wall_s,
                self.realtime_factor
            );
        } else {
            let _ = writeln!(
                s,
                "Kestrel {} log — {} ({}, {} profile): {:.1} s simulated in {} ticks",
                self.mode, self.scenario, self.controller, self.profile, self.sim_time_s, self.steps
            );
        }
        let (paper_pos, paper_att) = match cfg.controller {
            ControllerKind::RiseIi => ("within ±0.1 m", "within ±0.5°"),
            ControllerKind::Pd => ("horizontal beyond ±0.5 m", "beyond ±1.5°"),
        };
        let _ = writeln!(s, "errors on t ≥ {:.1} s            x / φ       y / θ       z / ψ     the paper", self.window_start_s);
        let row = |s: &mut String, name: &str, v: &[f64; 3], unit: &str, paper: &str| {
            let _ = writeln!(s, "  {name:<22}{:>10.4}  {:>10.4}  {:>10.4} {unit:<4} {paper}", v[0], v[1], v[2]);
        };
        row(&mut s, "position max", &self.pos_err_max_m, "m", paper_pos);
        row(&mut s, "position rms", &self.pos_err_rms_m, "m", "");
        row(&mut s, "attitude max", &self.att_err_max_deg, "deg", paper_att);
        row(&mut s, "attitude rms", &self.att_err_rms_deg, "deg", "");
        if cfg.controller == ControllerKind::RiseIi {
            let k = &cfg.plant.drag;
            let _ = writeln!(
                s,
                "  ŝ at the end          {:>10.4}  {:>10.4}  {:>10.4}      (model K1..K3 = {}, {}, {}; no convergence promised, Remark 5)",
                self.s_hat_final[0], self.s_hat_final[1], self.s_hat_final[2], k[0], k[1], k[2]
            );
        }
        if let Some(c) = &self.case3 {
            let f = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{v:.2} s"));
            let _ = writeln!(s, "case 3: rise time {} (paper < 2.5 s), overshoot {:.1} % (paper < 20 %),", f(c.rise_time_s), c.overshoot_pct);
            let _ = writeln!(
                s,
                "        hover band ±{:.3} m before the bumps (paper ±0.05 m), back in the band {} after the last bump",
                c.hover_band_m,
                f(c.recovery_s)
            );
        }
        if let Some(i) = &self.ipc {
            let l = &i.e2e_latency_us;
            let _ = writeln!(
                s,
                "ipc: {} deadline misses, {} samples lost; state→actuator latency p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
                i.deadline_misses, i.samples_lost, l.p50, l.p99, l.p999, l.max
            );
        }
        let _ = writeln!(s, "state_hash {}", self.state_hash);
        s
    }
}
