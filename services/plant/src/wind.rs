//! Wind (`[plant.wind]`), beyond the paper: a mean, Dryden turbulence (MIL-F-8785C)
//! and 1-cosine gusts. It acts on the translation only, through eq. (1)'s drag:
//! −K (ξ̇ − w) in place of −K ξ̇. Evaluated once a tick and held over it, like the
//! command, so every RK4 stage of a tick sees one wind and a run is deterministic.

use kestrel_common::config::{GustConfig, WindConfig};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

/// One Dryden component, its shaping filter stepped exactly.
///
/// With T = L/V, MIL-F-8785C's spectra are those of unit white noise through
/// - u: 1/(1 + T s), a first-order lag;
/// - v, w: (1 + √3 T s)/(1 + T s)², realised as two cascaded lags z → q with
///   y = √3 z + (1 − √3) q (since T q̇ = z − q).
///
/// The filter states are scaled so that the stationary covariance P is T-free:
/// u: var z = 1; v, w: P = [[1/2, 1/4], [1/4, 1/4]], for which var y = 1 (the
/// Lyapunov equation of the cascade). The exact discrete step is x' = Φ x + L n with
/// Φ = e^(A dt) and L Lᵀ = P − Φ P Φᵀ: the process keeps P at every tick, whatever dt,
/// and starts in it (drawn from P), so the turbulence is stationary from t = 0.
#[derive(Debug, Clone)]
struct DrydenComponent {
    sigma_m_s: f64,
    /// e^(−dt/T).
    a: f64,
    /// dt/T (Φ's off-diagonal, over a, for the cascade).
    r: f64,
    /// Cholesky factor of the discrete noise covariance, lower: [l11, l21, l22].
    l: [f64; 3],
    /// The filter state (z, q); q unused for u.
    x: [f64; 2],
    /// u (one lag) or v, w (the cascade).
    cascade: bool,
}

impl DrydenComponent {
    fn new(sigma_m_s: f64, scale_length_m: f64, airspeed_m_s: f64, dt_s: f64, cascade: bool, rng: &mut Pcg64) -> Self {
        let t = scale_length_m / airspeed_m_s;
        let r = dt_s / t;
        let a = (-r).exp();
        let (l, x) = if cascade {
            // Φ = a [[1, 0], [r, 1]]; Φ P Φᵀ worked out for P above.
            let a2 = a * a;
            let q11 = 0.5 * (1.0 - a2);
            let q12 = 0.25 - a2 * (0.5 * r + 0.25);
            let q22 = 0.25 - a2 * (0.5 * r * r + 0.5 * r + 0.25);
            let l11 = q11.sqrt();
            let l21 = q12 / l11;
            let l22 = (q22 - l21 * l21).max(0.0).sqrt();
            // The start, drawn from P: its Cholesky factor [[√½, 0], [√½/2, ½]].
            let (n1, n2) = (gauss(rng), gauss(rng));
            let s = 0.5f64.sqrt();
            ([l11, l21, l22], [s * n1, 0.5 * s * n1 + 0.5 * n2])
        } else {
            ([(1.0 - a * a).sqrt(), 0.0, 0.0], [gauss(rng), 0.0])
        };
        Self { sigma_m_s, a, r, l, x, cascade }
    }

    /// The component now, m/s.
    fn value(&self) -> f64 {
        if self.cascade {
            self.sigma_m_s * (3f64.sqrt() * self.x[0] + (1.0 - 3f64.sqrt()) * self.x[1])
        } else {
            self.sigma_m_s * self.x[0]
        }
    }

    fn advance(&mut self, rng: &mut Pcg64) {
        let n1 = gauss(rng);
        if self.cascade {
            let n2 = gauss(rng);
            let (z, q) = (self.x[0], self.x[1]);
            self.x[0] = self.a * z + self.l[0] * n1;
            self.x[1] = self.a * (self.r * z + q) + self.l[1] * n1 + self.l[2] * n2;
        } else {
            self.x[0] = self.a * self.x[0] + self.l[0] * n1;
        }
    }
}

fn gauss(rng: &mut Pcg64) -> f64 {
    StandardNormal.sample(rng)
}

/// Dryden turbulence: u along the mean wind's horizontal direction (x when it is
/// calm), v across it, w up.
#[derive(Debug, Clone)]
struct Dryden {
    rng: Pcg64,
    uvw: [DrydenComponent; 3],
    /// Unit horizontal direction of u, world frame.
    along: [f64; 2],
}

/// The wind of `[plant.wind]`, tick by tick.
#[derive(Debug, Clone)]
pub struct Wind {
    mean_m_s: [f64; 3],
    turbulence: Option<Dryden>,
    gusts: Vec<GustConfig>,
}

impl Wind {
    pub fn from_config(cfg: &WindConfig, dt_s: f64) -> Self {
        let turbulence = cfg.turbulence.as_ref().map(|t| {
            let mut rng = Pcg64::seed_from_u64(t.seed);
            let (sigma, length, v) = (t.sigma(), t.scale_length(), cfg.airspeed_m_s());
            let uvw = [
                DrydenComponent::new(sigma[0], length[0], v, dt_s, false, &mut rng),
                DrydenComponent::new(sigma[1], length[1], v, dt_s, true, &mut rng),
                DrydenComponent::new(sigma[2], length[2], v, dt_s, true, &mut rng),
            ];
            let h = cfg.mean_m_s[0].hypot(cfg.mean_m_s[1]);
            let along = if h > 1e-9 { [cfg.mean_m_s[0] / h, cfg.mean_m_s[1] / h] } else { [1.0, 0.0] };
            Dryden { rng, uvw, along }
        });
        Self { mean_m_s: cfg.mean_m_s, turbulence, gusts: cfg.gust.clone() }
    }

    /// The wind at `t_s` (the tick's start), world frame, m/s; then the turbulence
    /// advances one tick. Called once a tick, in order.
    pub fn next(&mut self, t_s: f64) -> [f64; 3] {
        let mut w = self.mean_m_s;
        if let Some(d) = &mut self.turbulence {
            let (u, v, up) = (d.uvw[0].value(), d.uvw[1].value(), d.uvw[2].value());
            let [cx, cy] = d.along;
            // v is u's direction turned 90° to the left, about z.
            w[0] += u * cx - v * cy;
            w[1] += u * cy + v * cx;
            w[2] += up;
            for c in d.uvw.iter_mut() {
                c.advance(&mut d.rng);
            }
        }
        for g in &self.gusts {
            let s = (t_s - g.start_s) / g.duration_s;
            if (0.0..=1.0).contains(&s) {
                let shape = 0.5 * (1.0 - (2.0 * core::f64::consts::PI * s).cos());
                for i in 0..3 {
                    w[i] += g.peak_m_s[i] * shape;
                }
            }
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::config::TurbulenceConfig;

    const DT: f64 = 0.002;

    fn turbulent(sigma: [f64; 3], length: [f64; 3], seed: u64) -> WindConfig {
        WindConfig {
            mean_m_s: [0.0, 5.0, 0.0],
            turbulence: Some(TurbulenceConfig {
                intensity: None,
                sigma_m_s: Some(sigma),
                scale_length_m: Some(length),
                altitude_m: 1.0,
                airspeed_m_s: None,
                seed,
            }),
            gust: vec![],
        }
    }

    /// The turbulence about the mean, resolved back into (u, v, w): the mean wind
    /// blows along +y, so u is +y and v, to its left, is −x.
    fn series(cfg: &WindConfig, n: usize) -> Vec<[f64; 3]> {
        let mut w = Wind::from_config(cfg, DT);
        (0..n).map(|k| {
            let x = w.next(k as f64 * DT);
            [x[1] - 5.0, -x[0], x[2]]
        }).collect()
    }

    fn autocorrelation(s: &[[f64; 3]], axis: usize, lag: usize) -> f64 {
        let n = s.len() - lag;
        (0..n).map(|k| s[k][axis] * s[k + lag][axis]).sum::<f64>() / n as f64
    }

    #[test]
    fn dryden_keeps_its_sigma_and_mil_f_8785cs_correlations() {
        // T = L/V = 1 m / 5 m/s = 0.2 s: 2000 s are 10⁴ correlation times, so the
        // sample variance is within ≈ 2 % (1σ) of the true one.
        let sigma = [1.5, 1.0, 0.5];
        let s = series(&turbulent(sigma, [1.0; 3], 7), 1_000_000);
        let lag_t = (0.2 / DT) as usize;
        for axis in 0..3 {
            let var = autocorrelation(&s, axis, 0);
            let want = sigma[axis] * sigma[axis];
            assert!((var / want - 1.0).abs() < 0.08, "axis {axis}: variance {var}, want {want}");
            // At a lag of T: u's correlation is e⁻¹ (a first-order spectrum), v's and
            // w's (1 − τ/2T) e^(−τ/T) = e⁻¹/2, MIL-F-8785C's shapes.
            let rho = autocorrelation(&s, axis, lag_t) / var;
            let want_rho = if axis == 0 { (-1f64).exp() } else { 0.5 * (-1f64).exp() };
            assert!((rho - want_rho).abs() < 0.04, "axis {axis}: ρ(T) {rho}, want {want_rho}");
        }
        // The components are independent: their cross-correlation is small.
        let cross = s.iter().map(|x| x[0] * x[1]).sum::<f64>() / s.len() as f64;
        assert!(cross.abs() / (sigma[0] * sigma[1]) < 0.05, "u·v {cross}");
    }

    #[test]
    fn the_same_seed_blows_the_same_wind_and_another_seed_another() {
        let a = series(&turbulent([1.0; 3], [3.0; 3], 1), 2000);
        assert_eq!(a, series(&turbulent([1.0; 3], [3.0; 3], 1), 2000));
        assert_ne!(a, series(&turbulent([1.0; 3], [3.0; 3], 2), 2000));
    }

    #[test]
    fn a_gust_rises_as_one_minus_cosine_and_is_gone_after_its_span() {
        let cfg = WindConfig {
            mean_m_s: [1.0, 0.0, 0.0],
            turbulence: None,
            gust: vec![GustConfig { start_s: 1.0, duration_s: 2.0, peak_m_s: [0.0, 4.0, -1.0] }],
        };
        let mut w = Wind::from_config(&cfg, DT);
        let at = |w: &mut Wind, t: f64| w.next(t);
        assert_eq!(at(&mut w, 0.5), [1.0, 0.0, 0.0]);
        assert_eq!(at(&mut w, 1.0), [1.0, 0.0, 0.0]);
        let mid = at(&mut w, 2.0);
        assert!((mid[1] - 4.0).abs() < 1e-12 && (mid[2] + 1.0).abs() < 1e-12, "{mid:?}");
        let quarter = at(&mut w, 1.5);
        assert!((quarter[1] - 2.0).abs() < 1e-12, "{quarter:?}");
        assert_eq!(at(&mut w, 3.5), [1.0, 0.0, 0.0]);
    }
}
