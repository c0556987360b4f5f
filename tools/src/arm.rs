//! `kestrel arm` / `kestrel disarm`: ask a running instance's attitude loop, which
//! owns the motors, to arm or disarm, and wait for its answer on ctrl/arm_state.
//!
//! The one preflight check only a tool can make is made here: every service of the
//! topology says it is running (its diag/status). The attitude loop checks the rest
//! (the IMU fresh, roll and pitch within `motors.arm_max_tilt_deg`) on its own data.

use crate::introspect::service_statuses;
use crate::CliError;
use kestrel_common::config::Mode;
use kestrel_common::samples::{arm_refused, ArmCommand, ArmRequest, ArmState, ArmStateKind, Header, ServiceState};
use kestrel_common::topology;
use kestrel_runtime::ipc::Bus;
use kestrel_runtime::rt;
use std::time::{Duration, Instant};

/// What the attitude loop answered.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmAnswer {
    pub state: ArmStateKind,
    /// The failed checks' names (empty when granted).
    pub refused: Vec<&'static str>,
    /// Roll and pitch it checked, deg.
    pub tilt_deg: [f64; 2],
    /// Services not running, by name (the requester's check).
    pub not_running: Vec<String>,
}

impl ArmAnswer {
    pub fn granted(&self) -> bool {
        self.refused.is_empty()
    }

    pub fn human(&self, command: ArmCommand) -> String {
        if self.granted() {
            return format!("motors {}\n", self.state.name());
        }
        let mut why: Vec<String> = self.refused.iter().map(|s| s.to_string()).collect();
        for w in why.iter_mut() {
            if w.starts_with("attitude") && self.tilt_deg.iter().all(|t| t.is_finite()) {
                w.push_str(&format!(" (roll {:.1}°, pitch {:.1}°)", self.tilt_deg[0], self.tilt_deg[1]));
            }
            if w.starts_with("not every service") && !self.not_running.is_empty() {
                w.push_str(&format!(" ({})", self.not_running.join(", ")));
            }
        }
        let verb = if command == ArmCommand::Arm { "arming" } else { "disarming" };
        format!("{verb} refused: {}; the motors stay {}\n", why.join(", "), self.state.name())
    }
}

/// Sends `command` to `instance` and waits up to `timeout` for the answer.
pub fn request(instance: &str, command: ArmCommand, timeout: Duration) -> Result<ArmAnswer, CliError> {
    // Every service's last status (each sends one about once a second), for arming
    // only: a disarm goes at once, whatever runs.
    let statuses = match command {
        ArmCommand::Arm => service_statuses(instance, crate::introspect::STATUS_WINDOW)?,
        ArmCommand::Disarm => Vec::new(),
    };
    let not_running: Vec<String> = statuses
        .iter()
        .filter(|(_, s)| !s.is_some_and(|s| s.state == ServiceState::Running as u32))
        .map(|(k, s)| {
            let state = s.map_or("no status", |s| ServiceState::from_u32(s.state).map_or("unknown", |st| st.name()));
            format!("{} {state}", k.name())
        })
        .collect();
    let bus = Bus::open(instance, &format!("kestrel-arm-{}", std::process::id()), Mode::Realtime)?;
    let (answers, _) = bus.observer(topology::ARM_STATE)?;
    let requests = bus.publisher(topology::ARM_REQUEST)?;
    let now = rt::mono_now_ns();
    let request_id = now ^ u64::from(std::process::id()) << 40;
    let r = ArmRequest {
        // The tick gate wants a seq that moves forward: the monotonic clock does.
        header: Header { seq: now, stamp_ns: 0, pub_mono_ns: 0 },
        command: command as u32,
        all_services_running: u32::from(not_running.is_empty()),
        request_id,
    };
    requests.send(r)?;
    let t0 = Instant::now();
    loop {
        while let Some(s) = answers.try_recv()? {
            if s.request_id == request_id {
                return Ok(answer(&s, not_running));
            }
        }
        if t0.elapsed() > timeout {
            return Err(CliError::Failed(format!(
                "instance `{instance}`: no answer on {} within {} ms (is its attitude service running?)",
                topology::ARM_STATE.name,
                timeout.as_millis()
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn answer(s: &ArmState, not_running: Vec<String>) -> ArmAnswer {
    ArmAnswer {
        state: ArmStateKind::from_u32(s.state).unwrap_or(ArmStateKind::Disarmed),
        refused: arm_refused::NAMES.iter().filter(|(b, _)| s.refused & b != 0).map(|(_, n)| *n).collect(),
        tilt_deg: s.tilt_rad.map(f64::to_degrees),
        not_running,
    }
}
