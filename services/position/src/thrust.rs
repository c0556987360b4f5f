//! Eq. (8) and its inverse, eq. (9): the virtual control v ↔ (u_t, φ_d, θ_d) given ψ_d.

use kestrel_common::math::Vec3;

/// Eq. (9). `v3 + g` is kept ≥ 0.1 g: a guard outside the paper, so that θ_d stays on
/// the upright branch of atan when the outer loop asks for more than free fall.
pub fn thrust_and_attitude(v: &Vec3, psi_d: f64, m: f64, g: f64) -> (f64, f64, f64) {
    let vz = (v.z + g).max(0.1 * g);
    let u_t = m * (v.x * v.x + v.y * v.y + vz * vz).sqrt();
    let (s, c) = psi_d.sin_cos();
    // Clamp: rounding can push |·| a hair past 1.
    let phi_d = ((m / u_t) * (v.x * s - v.y * c)).clamp(-1.0, 1.0).asin();
    let theta_d = ((v.x * c + v.y * s) / vz).atan();
    (u_t, phi_d, theta_d)
}

/// Eq. (8): the acceleration v that thrust u_t at attitude (φ, θ, ψ) gives.
pub fn virtual_control(u_t: f64, phi: f64, theta: f64, psi: f64, m: f64, g: f64) -> Vec3 {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    Vec3::new(
        u_t / m * (cf * st * cp + sf * sp),
        u_t / m * (cf * st * sp - sf * cp),
        u_t / m * (cf * ct) - g,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq9_inverts_eq8() {
        let (m, g) = (1.0, 9.8);
        let mut n = 0;
        for ut in [5.0, 9.8, 14.0, 25.0] {
            for phi in [-0.6, -0.2, 0.0, 0.3, 0.7] {
                for th in [-0.6, -0.1, 0.0, 0.25, 0.65] {
                    for psi in [-3.0, -1.0, 0.0, 0.5, 2.5] {
                        let v = virtual_control(ut, phi, th, psi, m, g);
                        let (u2, p2, t2) = thrust_and_attitude(&v, psi, m, g);
                        assert!((u2 - ut).abs() < 1e-9, "u_t");
                        assert!((p2 - phi).abs() < 1e-9, "phi {phi} th {th} psi {psi}: {p2}");
                        assert!((t2 - th).abs() < 1e-9, "theta");
                        // And back: v → (u_t, φ_d, θ_d) → v.
                        let v2 = virtual_control(u2, p2, t2, psi, m, g);
                        assert!((v2 - v).norm() < 1e-9);
                        n += 1;
                    }
                }
            }
        }
        assert_eq!(n, 500);
    }

    #[test]
    fn hover_needs_mg_and_level() {
        let (u, p, t) = thrust_and_attitude(&Vec3::zeros(), 0.3, 1.2, 9.8);
        assert!((u - 1.2 * 9.8).abs() < 1e-12 && p.abs() < 1e-15 && t.abs() < 1e-15);
    }
}
