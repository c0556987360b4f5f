//! The I&I adaptive position law (Section III-A): eqs. (11), (12), (27)–(29).
//! Pure and allocation-free; knows m and g of the vehicle and nothing else.

use kestrel_common::reference::RefPoint;
use kestrel_common::config::{BetaForm, IiGains};
use kestrel_common::math::Vec3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OuterOutput {
    /// Virtual control v, m/s².
    pub v: Vec3,
    /// ŝ used in this tick's v.
    pub s_hat: Vec3,
    pub beta: Vec3,
    /// b̂ + β_b, the acceleration bias this tick's v cancels, m/s²
    /// (`position.estimate_thrust_bias`; zero with the paper's law).
    pub bias_m_s2: Vec3,
    /// m̂, the mass eq. (9) turns v into thrust with (`position.estimate_mass`);
    /// None: the nominal `vehicle.mass_kg`, the paper's.
    pub mass_kg: Option<f64>,
}

impl OuterOutput {
    /// A law with no estimator: only its v.
    pub fn of_v(v: Vec3) -> Self {
        Self { v, s_hat: Vec3::zeros(), beta: Vec3::zeros(), bias_m_s2: Vec3::zeros(), mass_kg: None }
    }
}

/// Beyond the paper (`position.estimate_thrust_bias`): the estimate of a constant
/// acceleration bias b per axis, ξ̈ = v + φ s + b (eq. 10 with a second regressor, 1).
///
/// Same immersion-and-invariance construction as eqs. (13)–(18), (27)–(29), with
/// θ = (s, b) and regressor w = (φ, 1):
///
/// ```text
/// ζ_b = b̂ − b + β_b,     β_b = γ_b χ2                         (cf. 13, 29)
/// v   = −k_χ χ2 − ε χ1 − φ (ŝ + β) − (b̂ + β_b) − ρ            (cf. 28)
/// b̂̇  = −γ_b [ v + φ (ŝ + β) + (b̂ + β_b) + ρ ]                  (cf. 27)
/// ŝ̇  = −γ φ [ v + φ (ŝ + β) + (b̂ + β_b) (+ ρ for β = paper) ]  (27, the b term added)
/// ```
///
/// Since χ̇2 = ξ̈ + ρ, β_b = γ_b χ2 has dβ_b/dt = γ_b (ξ̈ + ρ) exactly (the regressor 1
/// has no derivative to neglect, unlike eq. (29)'s φ), so wherever v is realised
/// ζ̇_b = −γ_b (φ ζ_s + ζ_b); with `beta = "exact"` also ζ̇_s = −γ φ (φ ζ_s + ζ_b), i.e.
/// ζ̇ = −Γ w wᵀ ζ and V = ζᵀ Γ⁻¹ ζ has V̇ = −2 (wᵀζ)² ≤ 0: the estimator of eq. (18)
/// for the extended regressor (a unit test checks it). In the closed loop,
/// χ̇2 = −k_χ χ2 − ε χ1 − wᵀζ, and b̂ + β_b = γ_b χ2 + γ_b ∫(k_χ χ2 + ε χ1) dt: the
/// bias term is the integral action the paper's law lacks, which leaves the static
/// error Δm g /(m k_p) under an unknown payload.
#[derive(Debug, Clone)]
struct BiasEstimate {
    gamma: Vec3,
    b_hat: Vec3,
}

/// Beyond the paper (`position.estimate_mass`): the mass eq. (9) scales the thrust by,
/// estimated (docs/design.md §1.3, "Mass"). With m̂ in place of m in eq. (9), the
/// thrust T = m̂ a for the demanded specific force a = v + g e3 gives
/// ξ̈ = v + φ s + ((m̂ − m)/m) a, so χ̇2 gains the term ((m̂ − m)/m) a. With
/// V_m = (m̂ − m)² / (2 γ_m m) beside ½ χ2ᵀχ2, the gradient law
///
/// ```text
/// m̂̇ = −γ_m χ2 · (v + g e3)
/// ```
///
/// cancels that cross term in V̇ (a certainty-equivalence estimator, not I&I: its
/// regressor is the control itself). m̂ is held to [¼, 4] × the nominal mass, so a
/// vehicle that rests on the ground while m̂ rises cannot wind it up without bound.
#[derive(Debug, Clone)]
struct MassEstimate {
    gamma: f64,
    gravity_m_s2: f64,
    m_hat: f64,
    m_min: f64,
    m_max: f64,
}

#[derive(Debug, Clone)]
pub struct IiPositionController {
    alpha: Vec3,
    k_chi: Vec3,
    eps: Vec3,
    gamma: Vec3,
    mass_kg: f64,
    beta_form: BetaForm,
    s_hat: Vec3,
    /// None: the paper's law, bit for bit.
    bias: Option<BiasEstimate>,
    /// None: the paper's law, bit for bit.
    mass: Option<MassEstimate>,
}

impl IiPositionController {
    pub fn new(g: &IiGains, mass_kg: f64) -> Self {
        Self {
            alpha: g.alpha.into(),
            k_chi: g.k_chi.into(),
            eps: g.epsilon.into(),
            gamma: g.gamma.into(),
            mass_kg,
            beta_form: g.beta,
            s_hat: g.s_hat0.into(),
            bias: g.estimate_thrust_bias.then(|| BiasEstimate { gamma: g.gamma_bias.into(), b_hat: Vec3::zeros() }),
            mass: g.estimate_mass.then(|| MassEstimate {
                gamma: g.gamma_mass,
                gravity_m_s2: 0.0,
                m_hat: mass_kg,
                m_min: 0.25 * mass_kg,
                m_max: 4.0 * mass_kg,
            }),
        }
    }

    /// The gravity the mass estimate's specific force v + g e3 takes (the nominal g).
    pub fn with_gravity(mut self, gravity_m_s2: f64) -> Self {
        if let Some(m) = &mut self.mass {
            m.gravity_m_s2 = gravity_m_s2;
        }
        self
    }

    /// m̂ (`position.estimate_mass`).
    pub fn m_hat(&self) -> Option<f64> {
        self.mass.as_ref().map(|m| m.m_hat)
    }

    pub fn s_hat(&self) -> Vec3 {
        self.s_hat
    }

    /// b̂, the integrated part of the bias estimate (`position.estimate_thrust_bias`).
    pub fn b_hat(&self) -> Option<Vec3> {
        self.bias.as_ref().map(|b| b.b_hat)
    }

    /// One tick: v from eq. (28), then ŝ advanced over dt by eq. (27) (explicit
    /// Euler, the discretisation a 500 Hz controller runs).
    pub fn step(&mut self, pos: &Vec3, vel: &Vec3, r: &RefPoint, dt_s: f64) -> OuterOutput {
        let m = self.mass_kg;
        let mut v = Vec3::zeros();
        let mut beta = Vec3::zeros();
        let mut s_dot = Vec3::zeros();
        let mut bias_m_s2 = Vec3::zeros();
        let mut b_dot = Vec3::zeros();
        let mut chi2_all = Vec3::zeros();
        for i in 0..3 {
            let chi1 = pos[i] - r.pos[i]; // (11)
            let chi1_dot = vel[i] - r.vel[i];
            let chi2 = chi1_dot + self.alpha[i] * chi1; // (11)
            chi2_all[i] = chi2;
            let phi = -vel[i] / m; // φ of (12)
            let rho = self.alpha[i] * chi1_dot - r.acc[i]; // ρ of (12)
            let g = self.gamma[i];
            let s = self.s_hat[i];
            match (&self.bias, self.beta_form) {
                (None, BetaForm::Paper) => {
                    // Which one runs: eq. (29), the paper's practical β = γ φ χ2.
                    beta[i] = g * phi * chi2;
                    v[i] = -self.k_chi[i] * chi2 - self.eps[i] * chi1 - phi * (s + beta[i]) - rho; // (28)
                    s_dot[i] = -g * phi * (v[i] + phi * (s + beta[i]) + rho); // (27)
                }
                (None, BetaForm::Exact) => {
                    // The exact integral of ∂β/∂ξ̇ = γφ: β = −γ ξ̇²/(2m); its update has
                    // no ρ term, and gives ζ̇ = −γ φ² ζ when v is realised (eq. (18); docs/design.md §1).
                    beta[i] = -g * vel[i] * vel[i] / (2.0 * m);
                    v[i] = -self.k_chi[i] * chi2 - self.eps[i] * chi1 - phi * (s + beta[i]) - rho;
                    s_dot[i] = -g * phi * (v[i] + phi * (s + beta[i]));
                }
                (Some(b), form) => {
                    // Beyond the paper: the bias term of `BiasEstimate`, beside eqs. (27)–(29).
                    let gb = b.gamma[i];
                    beta[i] = match form {
                        BetaForm::Paper => g * phi * chi2, // (29)
                        BetaForm::Exact => -g * vel[i] * vel[i] / (2.0 * m),
                    };
                    bias_m_s2[i] = b.b_hat[i] + gb * chi2; // b̂ + β_b, β_b = γ_b χ2
                    v[i] = -self.k_chi[i] * chi2 - self.eps[i] * chi1 - phi * (s + beta[i]) - bias_m_s2[i] - rho; // (28) + bias
                    let innovation = v[i] + phi * (s + beta[i]) + bias_m_s2[i];
                    s_dot[i] = match form {
                        BetaForm::Paper => -g * phi * (innovation + rho), // (27) + bias
                        BetaForm::Exact => -g * phi * innovation,
                    };
                    b_dot[i] = -gb * (innovation + rho); // ρ: dβ_b/dt = γ_b (ξ̈ + ρ)
                }
            }
        }
        let out = OuterOutput { v, s_hat: self.s_hat, beta, bias_m_s2, mass_kg: self.m_hat() };
        self.s_hat += s_dot * dt_s;
        if let Some(b) = &mut self.bias {
            b.b_hat += b_dot * dt_s;
        }
        if let Some(m) = &mut self.mass {
            // a = v + g e3, the specific force asked for.
            let a = v + Vec3::new(0.0, 0.0, m.gravity_m_s2);
            m.m_hat = (m.m_hat - m.gamma * chi2_all.dot(&a) * dt_s).clamp(m.m_min, m.m_max);
        }
        out
    }
}

/// Case 2's PD outer law: v = −k_p χ1 − k_d χ̇1, no adaptation, no feed-forward.
#[derive(Debug, Clone)]
pub struct PdPositionController {
    k_p: Vec3,
    k_d: Vec3,
}

impl PdPositionController {
    pub fn new(k_p: [f64; 3], k_d: [f64; 3]) -> Self {
        Self { k_p: k_p.into(), k_d: k_d.into() }
    }

    pub fn step(&mut self, pos: &Vec3, vel: &Vec3, r: &RefPoint) -> OuterOutput {
        let chi1 = pos - r.pos;
        let chi1_dot = vel - r.vel;
        let v = -self.k_p.component_mul(&chi1) - self.k_d.component_mul(&chi1_dot);
        OuterOutput::of_v(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains(beta: BetaForm) -> IiGains {
        IiGains {
            alpha: [0.75; 3],
            k_chi: [0.8, 0.8, 0.6],
            epsilon: [0.5; 3],
            gamma: [2.0, 2.0, 8.0],
            s_hat0: [0.0; 3],
            beta,
            estimate_thrust_bias: false,
            gamma_bias: [0.5, 0.5, 1.0],
            estimate_mass: false,
            gamma_mass: 0.05,
        }
    }

    /// The outer-loop subsystem (10), ξ̈ = v + φ s, integrated exactly over a tick with
    /// v held, under a moving reference; returns V_ζ(t) = ζᵀγ⁻¹ζ at every tick.
    fn run_exact_beta(s_true: Vec3, dt: f64, steps: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let m = 1.0;
        let g = gains(BetaForm::Exact);
        let mut c = IiPositionController::new(&g, m);
        let mut pos = Vec3::new(0.3, -0.2, 0.1);
        let mut vel = Vec3::new(1.0, -0.5, 0.4);
        let gamma: Vec3 = g.gamma.into();
        let (mut vz, mut zeta_pred, mut times) = (Vec::new(), Vec::new(), Vec::new());
        let mut zeta_model: Option<Vec3> = None;
        for k in 0..steps {
            let t = k as f64 * dt;
            let w = 0.5;
            let r = RefPoint {
                pos: Vec3::new((w * t).sin(), (w * t).cos(), 0.5 * t),
                vel: Vec3::new(w * (w * t).cos(), -w * (w * t).sin(), 0.5),
                acc: Vec3::new(-w * w * (w * t).sin(), -w * w * (w * t).cos(), 0.0),
                yaw_rad: 0.0,
            };
            let out = c.step(&pos, &vel, &r, dt);
            let zeta = out.s_hat - s_true + out.beta;
            vz.push(zeta.component_div(&gamma).dot(&zeta));
            // ζ̇ = −γ φ² ζ integrated alongside (φ = −ξ̇/m at the tick).
            let zm = zeta_model.unwrap_or(zeta);
            zeta_pred.push((zm - zeta).norm());
            let phi = -vel / m;
            zeta_model = Some(Vec3::from_fn(|i, _| zm[i] * (-gamma[i] * phi[i] * phi[i] * dt).exp()));
            times.push(t);
            // Exact step of ẍ = v − (s/m) ẋ with v held.
            for i in 0..3 {
                let a = s_true[i] / m;
                let e = (-a * dt).exp();
                let v_inf = out.v[i] / a;
                let vel1 = v_inf + (vel[i] - v_inf) * e;
                pos[i] += v_inf * dt + (vel[i] - v_inf) * (1.0 - e) / a;
                vel[i] = vel1;
            }
        }
        (vz, zeta_pred, times)
    }

    #[test]
    fn exact_beta_estimation_error_obeys_zeta_dot() {
        let s_true = Vec3::new(0.3, 0.2, 0.4);
        let (vz, dev, _) = run_exact_beta(s_true, 1e-4, 100_000);
        // V_ζ never increases (to the O(dt²) of the tick discretisation) ...
        for k in 1..vz.len() {
            assert!(vz[k] <= vz[k - 1] * (1.0 + 1e-6) + 1e-12, "V_ζ rose at tick {k}: {} → {}", vz[k - 1], vz[k]);
        }
        // ... decays substantially over 10 s ...
        assert!(vz[vz.len() - 1] < 0.5 * vz[0], "{} vs {}", vz[vz.len() - 1], vz[0]);
        // ... and follows ζ̇ = −γφ²ζ along the trajectory.
        let worst = dev.iter().cloned().fold(0.0, f64::max);
        assert!(worst < 1e-3, "ζ departs from ζ̇ = −γφ²ζ by {worst}");
    }

    #[test]
    fn paper_beta_tracks_a_moving_reference_with_drag() {
        // Eq. (29) is not the exact integral, but the closed loop still converges.
        let m = 1.0;
        let mut c = IiPositionController::new(&gains(BetaForm::Paper), m);
        let s_true = Vec3::new(0.05, 0.05, 0.05);
        let (mut pos, mut vel) = (Vec3::new(1.0, -1.0, 0.0), Vec3::zeros());
        let dt = 0.002;
        let mut err = 0.0;
        for k in 0..40_000 {
            let t = k as f64 * dt;
            let w = 0.3;
            let r = RefPoint {
                pos: Vec3::new(2.0 * (w * t).sin(), 0.0, 1.0),
                vel: Vec3::new(2.0 * w * (w * t).cos(), 0.0, 0.0),
                acc: Vec3::new(-2.0 * w * w * (w * t).sin(), 0.0, 0.0),
                yaw_rad: 0.0,
            };
            let out = c.step(&pos, &vel, &r, dt);
            let acc = out.v - s_true.component_mul(&vel) / m;
            vel += acc * dt;
            pos += vel * dt;
            if t > 60.0 {
                err = f64::max(err, (pos - r.pos).norm());
            }
        }
        assert!(err < 5e-3, "tracking error {err}");
    }

    /// The outer-loop subsystem with a constant bias, ξ̈ = v + φ s + b, integrated
    /// exactly over a tick with v held; the controller estimates the bias with
    /// `beta`'s form. Returns V = ζ_sᵀγ⁻¹ζ_s + ζ_bᵀγ_b⁻¹ζ_b per tick, and the position
    /// error at the end.
    fn run_with_bias(beta: BetaForm, s_true: Vec3, b_true: Vec3, dt: f64, steps: usize) -> (Vec<f64>, Vec3, Vec3) {
        let m = 1.0;
        let mut g = gains(beta);
        g.estimate_thrust_bias = true;
        let mut c = IiPositionController::new(&g, m);
        let mut pos = Vec3::new(0.3, -0.2, 0.1);
        let mut vel = Vec3::new(1.0, -0.5, 0.4);
        let (gamma, gamma_b): (Vec3, Vec3) = (g.gamma.into(), g.gamma_bias.into());
        let mut vs = Vec::new();
        let mut r = RefPoint { pos: Vec3::zeros(), vel: Vec3::zeros(), acc: Vec3::zeros(), yaw_rad: 0.0 };
        for k in 0..steps {
            let t = k as f64 * dt;
            let w = 0.5;
            r = RefPoint {
                pos: Vec3::new((w * t).sin(), (w * t).cos(), 1.0),
                vel: Vec3::new(w * (w * t).cos(), -w * (w * t).sin(), 0.0),
                acc: Vec3::new(-w * w * (w * t).sin(), -w * w * (w * t).cos(), 0.0),
                yaw_rad: 0.0,
            };
            let out = c.step(&pos, &vel, &r, dt);
            let zs = out.s_hat - s_true + out.beta;
            let zb = out.bias_m_s2 - b_true; // ζ_b = b̂ + β_b − b
            vs.push(zs.component_div(&gamma).dot(&zs) + zb.component_div(&gamma_b).dot(&zb));
            for i in 0..3 {
                let a = s_true[i] / m;
                let e = (-a * dt).exp();
                let v_inf = (out.v[i] + b_true[i]) / a;
                let vel1 = v_inf + (vel[i] - v_inf) * e;
                pos[i] += v_inf * dt + (vel[i] - v_inf) * (1.0 - e) / a;
                vel[i] = vel1;
            }
        }
        (vs, pos - r.pos, c.b_hat().expect("bias estimated"))
    }

    #[test]
    fn bias_estimator_is_an_ii_estimator_with_the_extended_regressor() {
        // With β exact, ζ̇ = −Γ w wᵀ ζ (w = (φ, 1)): V never increases (to the O(dt²)
        // of the tick discretisation) and decays.
        let (s_true, b_true) = (Vec3::new(0.3, 0.2, 0.4), Vec3::new(0.2, -0.1, -1.5));
        let (vs, e, _) = run_with_bias(BetaForm::Exact, s_true, b_true, 1e-4, 200_000);
        for k in 1..vs.len() {
            assert!(vs[k] <= vs[k - 1] * (1.0 + 1e-6) + 1e-12, "V rose at tick {k}: {} → {}", vs[k - 1], vs[k]);
        }
        assert!(vs[vs.len() - 1] < 0.05 * vs[0], "V {} vs {}", vs[vs.len() - 1], vs[0]);
        // χ̇2 = −k_χ χ2 − ε χ1 − wᵀζ with wᵀζ square-integrable: the error, 1.4 m at the
        // start, is small after 20 s.
        assert!(e.norm() < 0.05, "tracking error {e:?}");
    }

    #[test]
    fn bias_estimate_removes_the_static_error_of_an_unknown_payload() {
        // A 30 % heavier vehicle at hover is, to the outer loop, b_z = −0.3 g/1.3: the
        // paper's law keeps a static error b/k_p; the bias estimate removes it.
        let (s_true, b_true) = (Vec3::new(0.013, 0.013, 0.013), Vec3::new(0.0, 0.0, -0.3 * 9.8 / 1.3));
        let (_, e, b_hat) = run_with_bias(BetaForm::Paper, s_true, b_true, 2e-3, 60_000);
        assert!(e.norm() < 1e-3, "with the bias estimate: error {e}");
        assert!((b_hat.z - b_true.z).abs() < 0.02 * b_true.z.abs(), "b̂ {b_hat} vs b {b_true}");
        // The paper's law on the same plant: ξ̈ = v + φ s + b.
        let mut c = IiPositionController::new(&gains(BetaForm::Paper), 1.0);
        let (mut pos, mut vel) = (Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        let r = RefPoint { pos: Vec3::new(0.0, 0.0, 1.0), vel: Vec3::zeros(), acc: Vec3::zeros(), yaw_rad: 0.0 };
        for _ in 0..60_000 {
            let out = c.step(&pos, &vel, &r, 2e-3);
            vel += (out.v - s_true.component_mul(&vel) + b_true) * 2e-3;
            pos += vel * 2e-3;
        }
        let static_err = (pos.z - 1.0).abs();
        assert!(static_err > 0.5, "the paper's law should keep a static error, got {static_err}");
    }

    #[test]
    fn the_mass_estimate_learns_the_mass_of_a_vehicle_on_a_moving_reference_and_stays_in_its_range() {
        // A point mass of 1.6 kg, the law told 1.0: the thrust is m̂ (v + g e3), as eq. (9)
        // with m̂ gives it, so ξ̈ = (m̂/m)(v + g e3) − g e3 (no drag, s = 0).
        let mut g = gains(BetaForm::Paper);
        (g.estimate_mass, g.gamma_mass, g.gamma) = (true, 0.2, [0.0; 3]);
        let (m_true, grav, dt) = (1.6, 9.8, 2e-3);
        let mut c = IiPositionController::new(&g, 1.0).with_gravity(grav);
        let (mut pos, mut vel) = (Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        let mut worst_late: f64 = 0.0;
        for k in 0..60_000 {
            let t = k as f64 * dt;
            // A path that accelerates in every axis (the regressor v + g e3 must excite).
            let r = RefPoint {
                pos: Vec3::new((0.5 * t).sin(), (0.5 * t).cos() - 1.0, 1.0 + 0.3 * (0.3 * t).sin()),
                vel: Vec3::new(0.5 * (0.5 * t).cos(), -0.5 * (0.5 * t).sin(), 0.09 * (0.3 * t).cos()),
                acc: Vec3::new(-0.25 * (0.5 * t).sin(), -0.25 * (0.5 * t).cos(), -0.027 * (0.3 * t).sin()),
                yaw_rad: 0.0,
            };
            let out = c.step(&pos, &vel, &r, dt);
            let m_hat = out.mass_kg.expect("estimating");
            let a = (out.v + Vec3::new(0.0, 0.0, grav)) * (m_hat / m_true) - Vec3::new(0.0, 0.0, grav);
            vel += a * dt;
            pos += vel * dt;
            if t > 100.0 {
                worst_late = worst_late.max((pos - r.pos).norm());
            }
        }
        let m_hat = c.m_hat().unwrap();
        assert!((m_hat - m_true).abs() < 0.01, "m̂ {m_hat} against {m_true}");
        assert!(worst_late < 5e-3, "tracking error after 100 s: {worst_late} m");
        // Held on the ground (a vehicle that cannot lift), m̂ rises to its ceiling, 4 ×.
        let mut c = IiPositionController::new(&g, 1.0).with_gravity(grav);
        let r = RefPoint { pos: Vec3::new(0.0, 0.0, 1.0), vel: Vec3::zeros(), acc: Vec3::zeros(), yaw_rad: 0.0 };
        for _ in 0..200_000 {
            c.step(&Vec3::zeros(), &Vec3::zeros(), &r, dt);
        }
        assert_eq!(c.m_hat(), Some(4.0));
        // Off, the law says nothing of a mass.
        assert_eq!(IiPositionController::new(&gains(BetaForm::Paper), 1.0).m_hat(), None);
    }

    #[test]
    fn pd_law_is_plain_pd() {
        let mut c = PdPositionController::new([1.1; 3], [1.55; 3]);
        let r = RefPoint { pos: Vec3::zeros(), vel: Vec3::zeros(), acc: Vec3::new(5.0, 5.0, 5.0), yaw_rad: 0.0 };
        let out = c.step(&Vec3::new(1.0, 0.0, 0.0), &Vec3::new(0.0, 2.0, 0.0), &r);
        assert_eq!(out.v, Vec3::new(-1.1, -3.1, 0.0));
    }
}
