//! The emulated quadrotor (docs/design.md §1): eq. (1) integrated by RK4 over each tick with
//! the actuator command held, rotor mixing by eq. (2), per-motor saturation and an
//! optional first-order motor lag, disturbances d(t), Case 3's motor bumps, the
//! ground at z = 0 and the rig's roll/pitch limit.
//!
//! `PlantEmulator` is the pure step type the simulator, the plant service and the
//! tests all use: `publish()` gives the samples of tick k, `apply()` integrates
//! [t_k, t_k+1] with actuator[k].

#![forbid(unsafe_code)]

use kestrel_common::config::{Bump, Config, PlantConfig, PlantMode, Profile, Sinusoid};
use kestrel_common::hash::StateHasher;
use kestrel_common::rotor::forces_to_wrench;
use kestrel_common::plant_state::{ETA, MOT, POS, RATE, VEL};
pub use kestrel_common::plant_state::{State, NX};
use kestrel_common::samples::{status, ActuatorCommand, Header, NavPosition, PlantTruth, RigState};

pub mod task;
pub mod tick;
pub mod wind;

use wind::Wind;

/// The truth parameters after the profile has been applied.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantParams {
    pub mass_kg: f64,
    pub gravity_m_s2: f64,
    /// K1..K6.
    pub drag: [f64; 6],
    pub inertia_kg_m2: [f64; 3],
    pub arm_m: f64,
    pub yaw_moment_m: f64,
    pub f_max_n: f64,
    pub k_f: f64,
    /// 0: ideal motors (lift = command at once).
    pub motor_tau_s: f64,
    pub substeps: u32,
    pub rig_limit_rad: Option<f64>,
}

impl PlantParams {
    pub fn from_config(p: &PlantConfig) -> Self {
        let mut params = Self {
            mass_kg: p.mass_kg,
            gravity_m_s2: p.gravity_m_s2,
            drag: p.drag,
            inertia_kg_m2: p.inertia_kg_m2,
            arm_m: p.arm_m,
            yaw_moment_m: p.yaw_moment_m,
            f_max_n: p.f_max_n,
            k_f: p.k_f,
            motor_tau_s: 0.0,
            substeps: p.substeps,
            rig_limit_rad: p.rig_limit_deg.map(f64::to_radians),
        };
        if p.profile == Profile::Realistic {
            for i in 0..3 {
                params.inertia_kg_m2[i] *= p.realistic.inertia_scale[i];
            }
            for i in 0..6 {
                params.drag[i] *= p.realistic.drag_scale[i];
            }
            params.motor_tau_s = p.realistic.motor_tau_s;
        }
        params
    }
}

/// The samples the plant publishes at tick k.
#[derive(Debug, Clone, Copy, Default)]
pub struct PlantOutputs {
    pub rig: RigState,
    pub nav: NavPosition,
    pub truth: PlantTruth,
}

pub struct PlantEmulator {
    p: PlantParams,
    disturbance: Vec<Sinusoid>,
    bumps: Vec<Bump>,
    x: State,
    k: u64,
    dt_s: f64,
    dt_ns: u64,
    hasher: StateHasher,
    /// Beyond the paper (`[plant.wind]`): none by default.
    wind: Option<Wind>,
    /// HILS (`plant.mode = "hils"`): the attitude is measured, not integrated; only
    /// the translation of eq. (1) is.
    hils: bool,
    /// The command last applied was `DISARMED` (before the first, whether the run
    /// arms by command): the plant's samples carry the bit, so the position loop and
    /// the metrics see when a flight begins (`FlightClock`).
    motors_stopped: bool,
}

impl PlantEmulator {
    pub fn from_config(cfg: &Config) -> Self {
        let p = PlantParams::from_config(&cfg.plant);
        let mut x = [0.0; NX];
        x[POS..POS + 3].copy_from_slice(&cfg.plant.initial_position_m);
        x[ETA + 2] = cfg.plant.initial_yaw_deg.to_radians();
        let mut plant = Self::new(p, cfg.plant.disturbance.clone(), cfg.plant.bump.clone(), x, cfg.dt_ns());
        plant.hils = cfg.plant.mode == PlantMode::Hils;
        plant.wind = cfg.plant.wind.as_ref().map(|w| Wind::from_config(w, cfg.run.dt_s));
        plant.motors_stopped = cfg.motors.arming() == kestrel_common::config::ArmingMode::Command;
        plant
    }

    pub fn new(p: PlantParams, disturbance: Vec<Sinusoid>, bumps: Vec<Bump>, x0: State, dt_ns: u64) -> Self {
        Self { p, disturbance, bumps, x: x0, k: 0, dt_s: dt_ns as f64 * 1e-9, dt_ns, hasher: StateHasher::new(), wind: None, hils: false, motors_stopped: false }
    }

    /// Whether this plant integrates only the translation (HILS).
    pub fn hils(&self) -> bool {
        self.hils
    }

    /// HILS: the measured attitude η, η̇ (imu/sample) becomes the state's; [`Self::apply`]
    /// then holds it over the tick (a zero-order hold, like the command) and
    /// integrates the translation of eq. (1) with it.
    pub fn set_attitude(&mut self, eta_rad: [f64; 3], eta_rate_rad_s: [f64; 3]) {
        self.x[ETA..ETA + 3].copy_from_slice(&eta_rad);
        self.x[RATE..RATE + 3].copy_from_slice(&eta_rate_rad_s);
    }

    pub fn params(&self) -> &PlantParams {
        &self.p
    }
    pub fn state(&self) -> &State {
        &self.x
    }
    pub fn tick(&self) -> u64 {
        self.k
    }
    pub fn t_s(&self) -> f64 {
        self.k as f64 * self.dt_s
    }
    /// Hex digest of the state bits at every tick published so far.
    pub fn state_hash(&self) -> String {
        self.hasher.hex()
    }

    /// The samples of tick k, from the state at t_k; feeds the state hash.
    pub fn publish(&mut self) -> PlantOutputs {
        self.hasher.update_tick(self.k, &self.x);
        let h = Header::at_tick(self.k, self.dt_ns);
        let x = &self.x;
        let mut st = status::VALID;
        if x[POS + 2] <= 0.0 {
            st |= status::ON_GROUND;
        }
        if self.motors_stopped {
            st |= status::DISARMED;
        }
        if let Some(l) = self.p.rig_limit_rad {
            if x[ETA].abs() >= l || x[ETA + 1].abs() >= l {
                st |= status::RIG_LIMIT;
            }
        }
        let t = self.t_s();
        let d = self.disturbance_at(t);
        let b = self.bumps_at(t);
        PlantOutputs {
            rig: RigState {
                header: h,
                status: st,
                reserved: 0,
                eta_rad: [x[ETA], x[ETA + 1], x[ETA + 2]],
                eta_rate_rad_s: [x[RATE], x[RATE + 1], x[RATE + 2]],
            },
            nav: NavPosition {
                header: h,
                status: st,
                reserved: 0,
                pos_m: [x[POS], x[POS + 1], x[POS + 2]],
                vel_m_s: [x[VEL], x[VEL + 1], x[VEL + 2]],
            },
            truth: PlantTruth {
                header: h,
                status: st,
                reserved: 0,
                pos_m: [x[POS], x[POS + 1], x[POS + 2]],
                vel_m_s: [x[VEL], x[VEL + 1], x[VEL + 2]],
                eta_rad: [x[ETA], x[ETA + 1], x[ETA + 2]],
                eta_rate_rad_s: [x[RATE], x[RATE + 1], x[RATE + 2]],
                motor_force_n: [x[MOT], x[MOT + 1], x[MOT + 2], x[MOT + 3]],
                disturbance_nm: d,
                bump_force_n: b,
            },
        }
    }

    /// Integrate [t_k, t_k+1] with `cmd` held (a zero-order hold, as a real ESC
    /// holds its last command), then advance to tick k+1.
    pub fn apply(&mut self, cmd: &ActuatorCommand) {
        let mut f_cmd = cmd.motor_force_n;
        for f in f_cmd.iter_mut() {
            // Non-finite commands are treated as zero lift: the motor cannot do NaN.
            *f = if f.is_finite() { f.clamp(0.0, self.p.f_max_n) } else { 0.0 };
        }
        // Beyond the paper: a vehicle whose motors are not armed rests on its legs on
        // the ground, level as it stands, whatever d(t) does (armed commands, all
        // the paper's runs, never take this path).
        self.motors_stopped = cmd.status & status::DISARMED != 0;
        let resting = self.motors_stopped && self.x[POS + 2] <= 0.0;
        if resting {
            self.x[RATE..RATE + 3].fill(0.0);
        }
        let hold_attitude = self.hils || resting;
        let n = self.p.substeps.max(1);
        let h = self.dt_s / n as f64;
        let t0 = self.t_s();
        // The tick's wind, held over it (zero without `[plant.wind]`: ξ̇ − 0 is ξ̇, bit
        // for bit, so the paper's plant is unchanged).
        let wind = self.wind.as_mut().map_or([0.0; 3], |w| w.next(t0));
        for i in 0..n {
            let t = t0 + i as f64 * h;
            if self.p.motor_tau_s == 0.0 {
                self.x[MOT..MOT + 4].copy_from_slice(&f_cmd);
            }
            self.x = rk4(&self.p, &self.disturbance, &self.bumps, &wind, t, h, &self.x, &f_cmd, hold_attitude);
            self.constrain();
        }
        self.k += 1;
    }

    /// The ground (z ≥ 0, no sinking) and the rig's roll/pitch stops, applied after
    /// each substep as inelastic contacts.
    fn constrain(&mut self) {
        let x = &mut self.x;
        if x[POS + 2] < 0.0 {
            x[POS + 2] = 0.0;
            if x[VEL + 2] < 0.0 {
                x[VEL + 2] = 0.0;
            }
        }
        if let Some(l) = self.p.rig_limit_rad {
            for a in 0..2 {
                if x[ETA + a] > l {
                    x[ETA + a] = l;
                    x[RATE + a] = x[RATE + a].min(0.0);
                } else if x[ETA + a] < -l {
                    x[ETA + a] = -l;
                    x[RATE + a] = x[RATE + a].max(0.0);
                }
            }
        }
    }

    pub fn disturbance_at(&self, t: f64) -> [f64; 3] {
        disturbance(&self.disturbance, t)
    }

    pub fn bumps_at(&self, t: f64) -> [f64; 4] {
        bumps(&self.bumps, t)
    }
}

/// d(t): sums of sinusoids per axis, N·m.
fn disturbance(terms: &[Sinusoid], t: f64) -> [f64; 3] {
    let mut d = [0.0; 3];
    for s in terms {
        d[s.axis.index()] += s.amplitude_nm * (2.0 * core::f64::consts::PI * s.freq_hz * t + s.phase_rad).sin();
    }
    d
}

/// Bump force per motor: a sin² pulse (C¹, smooth enough for a hand push).
fn bumps(list: &[Bump], t: f64) -> [f64; 4] {
    let mut f = [0.0; 4];
    for b in list {
        let u = (t - b.start_s) / b.duration_s;
        if (0.0..=1.0).contains(&u) {
            let s = (core::f64::consts::PI * u).sin();
            f[(b.motor - 1) as usize] += b.force_n * s * s;
        }
    }
    f
}

/// ẋ of eq. (1) with the rotor lifts as state (first-order lag toward the command).
/// With `hold_attitude` (HILS) the rotation's derivatives are zero: η comes from the
/// IMU, and only the translation of eq. (1) is integrated.
/// `d` and `b` are d(t) and the bump forces at the stage's time (the caller evaluates
/// them once per distinct time: RK4's two midpoint stages share theirs); `w` is the
/// wind, against which the drag acts (beyond the paper: zero without `[plant.wind]`).
#[allow(clippy::too_many_arguments)]
fn deriv(p: &PlantParams, d: &[f64; 3], b: &[f64; 4], w: &[f64; 3], x: &State, f_cmd: &[f64; 4], hold_attitude: bool) -> State {
    let mut dx = [0.0; NX];
    let mut f = [0.0; 4];
    for i in 0..4 {
        f[i] = x[MOT + i] + b[i];
        dx[MOT + i] = if p.motor_tau_s > 0.0 { (f_cmd[i] - x[MOT + i]) / p.motor_tau_s } else { 0.0 };
    }
    let [u_t, tau1, tau2, tau3] = forces_to_wrench(&f);
    let (sphi, cphi) = x[ETA].sin_cos();
    let (sth, cth) = x[ETA + 1].sin_cos();
    let (spsi, cpsi) = x[ETA + 2].sin_cos();
    let m = p.mass_kg;
    let k = &p.drag;
    for i in 0..3 {
        dx[POS + i] = x[VEL + i];
        dx[ETA + i] = x[RATE + i];
    }
    dx[VEL] = (-k[0] * (x[VEL] - w[0]) + (cphi * sth * cpsi + sphi * spsi) * u_t) / m;
    dx[VEL + 1] = (-k[1] * (x[VEL + 1] - w[1]) + (cphi * sth * spsi - sphi * cpsi) * u_t) / m;
    dx[VEL + 2] = (-k[2] * (x[VEL + 2] - w[2]) - m * p.gravity_m_s2 + cphi * cth * u_t) / m;
    // The ground pushes back: resting on it, the vehicle cannot accelerate down.
    if x[POS + 2] <= 0.0 && x[VEL + 2] <= 0.0 && dx[VEL + 2] < 0.0 {
        dx[VEL + 2] = 0.0;
    }
    let j = &p.inertia_kg_m2;
    let l = p.arm_m;
    dx[RATE] = (-k[3] * l * x[RATE] + d[0] + l * tau1) / j[0];
    dx[RATE + 1] = (-k[4] * l * x[RATE + 1] + d[1] + l * tau2) / j[1];
    dx[RATE + 2] = (-k[5] * x[RATE + 2] + d[2] + p.yaw_moment_m * tau3) / j[2];
    if hold_attitude {
        for i in 0..3 {
            dx[ETA + i] = 0.0;
            dx[RATE + i] = 0.0;
        }
    }
    dx
}

#[allow(clippy::too_many_arguments)]
fn rk4(p: &PlantParams, d: &[Sinusoid], b: &[Bump], w: &[f64; 3], t: f64, h: f64, x: &State, f_cmd: &[f64; 4], hold_attitude: bool) -> State {
    // d(t) is most of a tick's cost (a sine per term per stage): the two midpoint
    // stages evaluate it once, with the very same arguments, so the result is the same.
    let (t_mid, t_end) = (t + 0.5 * h, t + h);
    let (d_mid, b_mid) = (disturbance(d, t_mid), bumps(b, t_mid));
    let k1 = deriv(p, &disturbance(d, t), &bumps(b, t), w, x, f_cmd, hold_attitude);
    let k2 = deriv(p, &d_mid, &b_mid, w, &axpy(x, 0.5 * h, &k1), f_cmd, hold_attitude);
    let k3 = deriv(p, &d_mid, &b_mid, w, &axpy(x, 0.5 * h, &k2), f_cmd, hold_attitude);
    let k4 = deriv(p, &disturbance(d, t_end), &bumps(b, t_end), w, &axpy(x, h, &k3), f_cmd, hold_attitude);
    let mut out = *x;
    for i in 0..NX {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

fn axpy(x: &State, a: f64, y: &State) -> State {
    let mut o = *x;
    for i in 0..NX {
        o[i] += a * y[i];
    }
    o
}

/// The paper's ball-joint rig in software: the rotational part of eq. (1) alone
/// (J η̈ = −K l η̇ + d(t) + l τ, c τ3 for yaw), with the truth parameters, motor lag,
/// d(t) and bumps of `[plant]`, roll and pitch held within ±`plant.rig_limit_deg`
/// (±40° when unset, the paper's rig) by inelastic stops, yaw free. It is what
/// `kestrel mti-emulator --rig` turns the actuator commands into, at its own step.
pub struct BallJointRig {
    emu: PlantEmulator,
}

/// The paper's rig: ±40° of roll and pitch.
pub const PAPER_RIG_LIMIT_DEG: f64 = 40.0;

impl BallJointRig {
    /// The rig of `cfg`'s plant, stepping `dt_ns` at a time, level at ψ(0).
    pub fn from_config(cfg: &Config, dt_ns: u64) -> Self {
        let mut p = PlantParams::from_config(&cfg.plant);
        p.rig_limit_rad = Some(p.rig_limit_rad.unwrap_or(PAPER_RIG_LIMIT_DEG.to_radians()));
        let mut x = [0.0; NX];
        x[ETA + 2] = cfg.plant.initial_yaw_deg.to_radians();
        Self { emu: PlantEmulator::new(p, cfg.plant.disturbance.clone(), cfg.plant.bump.clone(), x, dt_ns) }
    }

    /// One step with `cmd` held. The rig does not translate: the translational state
    /// the emulator carries along is reset (it has no bearing on the rotation).
    pub fn step(&mut self, cmd: &ActuatorCommand) {
        self.emu.apply(cmd);
        for i in 0..3 {
            self.emu.x[POS + i] = 0.0;
            self.emu.x[VEL + i] = 0.0;
        }
    }

    /// η, rad.
    pub fn eta(&self) -> [f64; 3] {
        let x = &self.emu.x;
        [x[ETA], x[ETA + 1], x[ETA + 2]]
    }

    /// η̇, rad/s.
    pub fn eta_rate(&self) -> [f64; 3] {
        let x = &self.emu.x;
        [x[RATE], x[RATE + 1], x[RATE + 2]]
    }

    /// Time since its start, s (d(t) and the bumps run on it).
    pub fn t_s(&self) -> f64 {
        self.emu.t_s()
    }

    /// Whether a roll or pitch stop is reached.
    pub fn at_limit(&self) -> bool {
        let l = self.emu.p.rig_limit_rad.unwrap_or(f64::INFINITY);
        self.emu.x[ETA].abs() >= l || self.emu.x[ETA + 1].abs() >= l
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::config::Axis;

    fn ideal() -> PlantParams {
        PlantParams {
            mass_kg: 1.0,
            gravity_m_s2: 9.8,
            drag: [0.01, 0.01, 0.01, 0.012, 0.012, 0.012],
            inertia_kg_m2: [0.015, 0.015, 0.026],
            arm_m: 0.225,
            yaw_moment_m: 0.016,
            f_max_n: 8.0,
            k_f: 9e-6,
            motor_tau_s: 0.0,
            substeps: 4,
            rig_limit_rad: None,
        }
    }

    fn cmd(f: [f64; 4]) -> ActuatorCommand {
        ActuatorCommand { motor_force_n: f, ..Default::default() }
    }

    #[test]
    fn a_hovering_vehicle_in_a_steady_wind_drifts_at_the_winds_speed() {
        // −K (ξ̇ − w): level, at hover thrust, the drag pulls ξ̇ to w with time constant
        // m/K (2 s here), horizontally and vertically alike.
        let mut p = ideal();
        p.drag[..3].copy_from_slice(&[0.5; 3]);
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 50.0;
        let mut plant = PlantEmulator::new(p, vec![], vec![], x0, 2_000_000);
        let wind = kestrel_common::config::WindConfig { mean_m_s: [2.0, -1.0, 0.5], turbulence: None, gust: vec![] };
        plant.wind = Some(Wind::from_config(&wind, 0.002));
        for _ in 0..10_000 {
            plant.publish();
            plant.apply(&cmd([2.45; 4]));
        }
        let v = &plant.state()[VEL..VEL + 3];
        for i in 0..3 {
            assert!((v[i] - wind.mean_m_s[i]).abs() < 1e-3, "axis {i}: {v:?} after 20 s (10 time constants)");
        }
    }

    #[test]
    fn truth_carries_the_whole_state() {
        // `kestrel report` rebuilds the state (and its hash) from plant/truth alone.
        let mut p = PlantEmulator::new(ideal(), vec![], vec![], [0.5; NX], 2_000_000);
        p.apply(&cmd([2.0, 2.5, 3.0, 3.5]));
        let x = *p.state();
        assert_eq!(kestrel_common::plant_state::from_truth(&p.publish().truth), x);
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 1.0;
        let mut p = PlantEmulator::new(ideal(), vec![], vec![], x0, 2_000_000);
        let f = 9.8 / 4.0;
        for _ in 0..5000 {
            p.publish();
            p.apply(&cmd([f; 4]));
        }
        let x = p.state();
        assert!((x[POS + 2] - 1.0).abs() < 1e-9, "z = {}", x[POS + 2]);
        for i in [POS, POS + 1, VEL, VEL + 1, VEL + 2, ETA, ETA + 1, ETA + 2, RATE, RATE + 1, RATE + 2] {
            assert!(x[i].abs() < 1e-9, "x[{i}] = {}", x[i]);
        }
    }

    #[test]
    fn free_fall_with_drag_matches_closed_form() {
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 500.0;
        let pp = ideal();
        let (m, g, k3) = (pp.mass_kg, pp.gravity_m_s2, pp.drag[2]);
        let mut p = PlantEmulator::new(pp, vec![], vec![], x0, 2_000_000);
        for _ in 0..2500 {
            p.publish();
            p.apply(&cmd([0.0; 4]));
        }
        let t = 5.0;
        // m z̈ = −K3 ż − m g  ⇒  ż = −(mg/K3)(1 − e^{−K3 t/m}),
        // z = z0 − (mg/K3) t + (m² g/K3²)(1 − e^{−K3 t/m}).
        let a = k3 / m;
        let vz = -(g / a) * (1.0 - (-a * t).exp());
        let z = 500.0 - (g / a) * t + (g / (a * a)) * (1.0 - (-a * t).exp());
        assert!((p.state()[VEL + 2] - vz).abs() < 1e-9, "{} vs {vz}", p.state()[VEL + 2]);
        assert!((p.state()[POS + 2] - z).abs() < 1e-8, "{} vs {z}", p.state()[POS + 2]);
    }

    #[test]
    fn damped_spin_down_matches_closed_form() {
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 100.0;
        x0[RATE] = 2.0;
        x0[RATE + 2] = 3.0;
        let pp = ideal();
        let roll_rate = pp.drag[3] * pp.arm_m / pp.inertia_kg_m2[0];
        let yaw_rate = pp.drag[5] / pp.inertia_kg_m2[2];
        let mut p = PlantEmulator::new(pp, vec![], vec![], x0, 2_000_000);
        for _ in 0..1000 {
            p.publish();
            p.apply(&cmd([0.0; 4]));
        }
        let t = 2.0;
        // J1 φ̈ = −K4 l φ̇ ⇒ φ̇ = φ̇0 e^{−K4 l t / J1}, φ = φ̇0 J1/(K4 l) (1 − e^{…}).
        let w_roll = 2.0 * (-roll_rate * t).exp();
        let phi = 2.0 / roll_rate * (1.0 - (-roll_rate * t).exp());
        let w_yaw = 3.0 * (-yaw_rate * t).exp();
        assert!((p.state()[RATE] - w_roll).abs() < 1e-10);
        assert!((p.state()[ETA] - phi).abs() < 1e-9);
        assert!((p.state()[RATE + 2] - w_yaw).abs() < 1e-10);
    }

    #[test]
    fn ground_holds_a_vehicle_without_thrust() {
        let mut p = PlantEmulator::new(ideal(), vec![], vec![], [0.0; NX], 2_000_000);
        for _ in 0..500 {
            let out = p.publish();
            assert!(out.nav.status & status::ON_GROUND != 0);
            p.apply(&cmd([1.0; 4]));
        }
        assert_eq!(p.state()[POS + 2], 0.0);
        assert_eq!(p.state()[VEL + 2], 0.0);
    }

    #[test]
    fn a_disarmed_vehicle_rests_level_on_the_ground_but_an_armed_one_feels_the_torque() {
        use kestrel_common::config::{Axis, Sinusoid};
        let d = vec![Sinusoid { axis: Axis::Roll, amplitude_nm: 0.05, freq_hz: 0.5, phase_rad: 0.0 }];
        let run = |st: u32| {
            let mut p = PlantEmulator::new(ideal(), d.clone(), vec![], [0.0; NX], 2_000_000);
            for _ in 0..500 {
                p.publish();
                p.apply(&ActuatorCommand { status: st, ..cmd([0.0; 4]) });
            }
            p.state()[ETA]
        };
        assert_eq!(run(status::DISARMED), 0.0, "on its legs: level");
        assert!(run(status::VALID).abs() > 0.1, "armed at zero lift, d(t) turns it (the paper's model)");
    }

    #[test]
    fn the_plants_samples_say_when_the_command_it_applied_last_had_the_motors_stopped() {
        let mut p = PlantEmulator::new(ideal(), vec![], vec![], [0.0; NX], 2_000_000);
        assert_eq!(p.publish().nav.status & status::DISARMED, 0, "armed at the start: never");
        p.apply(&ActuatorCommand { status: status::DISARMED, ..cmd([0.0; 4]) });
        let out = p.publish();
        assert_ne!(out.nav.status & status::DISARMED, 0);
        assert_ne!(out.truth.status & status::DISARMED, 0, "truth says the same (the metrics read it)");
        p.apply(&ActuatorCommand { status: status::VALID, ..cmd([2.0; 4]) });
        assert_eq!(p.publish().nav.status & status::DISARMED, 0, "armed again");
    }

    #[test]
    fn motor_lag_is_first_order_and_saturates() {
        let mut pp = ideal();
        pp.motor_tau_s = 0.02;
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 100.0;
        let mut p = PlantEmulator::new(pp, vec![], vec![], x0, 2_000_000);
        // Ask for 12 N: saturates at 8 N; after 20 ms (one τ) the lift is 8(1 − 1/e).
        for _ in 0..10 {
            p.publish();
            p.apply(&cmd([12.0, 12.0, 12.0, 12.0]));
        }
        let want = 8.0 * (1.0 - (-1.0f64).exp());
        assert!((p.state()[MOT] - want).abs() < 1e-6, "{} vs {want}", p.state()[MOT]);
    }

    #[test]
    fn rig_limit_stops_roll() {
        let mut pp = ideal();
        pp.rig_limit_rad = Some(40f64.to_radians());
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 1.0;
        let mut p = PlantEmulator::new(pp, vec![], vec![], x0, 2_000_000);
        for _ in 0..1000 {
            p.publish();
            // Full roll torque: τ1 > 0.
            p.apply(&cmd([2.0, 2.0, 3.0, 3.0]));
        }
        assert!((p.state()[ETA] - 40f64.to_radians()).abs() < 1e-12);
        assert!(p.publish().rig.status & status::RIG_LIMIT != 0);
    }

    #[test]
    fn disturbance_and_bumps_are_what_the_config_says() {
        let d = vec![Sinusoid { axis: Axis::Pitch, amplitude_nm: 0.02, freq_hz: 0.5, phase_rad: 0.0 }];
        let b = vec![Bump { motor: 2, start_s: 1.0, duration_s: 0.5, force_n: 2.0 }];
        let p = PlantEmulator::new(ideal(), d, b, [0.0; NX], 2_000_000);
        assert!((p.disturbance_at(0.5)[1] - 0.02).abs() < 1e-12);
        assert_eq!(p.disturbance_at(0.5)[0], 0.0);
        assert!((p.bumps_at(1.25)[1] - 2.0).abs() < 1e-12);
        assert_eq!(p.bumps_at(0.9), [0.0; 4]);
    }

    #[test]
    fn hils_integrates_the_translation_from_the_measured_attitude_and_holds_it() {
        let mut x0 = [0.0; NX];
        x0[POS + 2] = 1.0;
        let mut p = PlantEmulator::new(ideal(), vec![], vec![], x0, 2_000_000);
        p.hils = true;
        // Pitched by 0.1 rad at hover thrust: ẍ = sin(0.1)·cos(0)·u_t / m, and the
        // attitude stays exactly what was measured, whatever the torques.
        let eta = [0.0, 0.1, 0.0];
        let hover = 9.8 / 4.0;
        let mut f = [hover; 4];
        f[0] += 0.5; // a roll/pitch/yaw torque the emulated rotation would follow
        for _ in 0..100 {
            p.set_attitude(eta, [0.0; 3]);
            p.apply(&cmd(f));
            assert_eq!([p.state()[ETA], p.state()[ETA + 1], p.state()[ETA + 2]], eta);
            assert_eq!([p.state()[RATE], p.state()[RATE + 1], p.state()[RATE + 2]], [0.0; 3]);
        }
        let u_t: f64 = f.iter().sum();
        let t = 0.2;
        let k1 = ideal().drag[0];
        let vx = p.state()[VEL];
        // ẋ(t) = a/k (1 − e^{−k t}), a = sin θ · u_t, for the drag of eq. (1).
        let a = 0.1f64.sin() * u_t;
        let want = a / k1 * (1.0 - (-k1 * t).exp());
        assert!((vx - want).abs() < 1e-9, "{vx} vs {want}");
    }

    #[test]
    fn the_ball_joint_rig_stops_roll_and_pitch_at_40_degrees_and_leaves_yaw_free() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        let cfg = Config::load(&path).unwrap();
        assert_eq!(cfg.plant.rig_limit_deg, None, "case 1 flies free: the rig brings its own limit");
        let mut rig = BallJointRig::from_config(&cfg, 500_000);
        // f1, f2 low, f3, f4 high: τ1 > 0 (eq. 2), a roll that runs into the stop;
        // f2, f4 high: τ3 > 0, a yaw that never does.
        let c = cmd([1.0, 2.0, 3.0, 4.0]);
        for _ in 0..4000 {
            rig.step(&c);
        }
        let l = PAPER_RIG_LIMIT_DEG.to_radians();
        assert!((rig.eta()[0] - l).abs() < 1e-12, "roll at the stop: {:?}", rig.eta());
        assert!(rig.at_limit());
        assert!(rig.eta_rate()[0] <= 0.0, "no rate into the stop");
        assert!(rig.eta()[2].abs() > l, "yaw turned past any stop: {:?}", rig.eta());
        assert!((rig.t_s() - 2.0).abs() < 1e-9);
    }
}
