//! `controller = "geometric"`, outer half: the position part of Lee, Leok and
//! McClamroch's SE(3) tracking law ("Geometric tracking control of a quadrotor UAV on
//! SE(3)", CDC 2010, eqs. (15)–(16)), in Kestrel's z-up frame:
//!
//! ```text
//! e_x = x − x_d,  e_v = v − v_d
//! F_d = −k_x e_x − k_v e_v + m g e3 + m ẍ_d       (the desired force; b3c = F_d/‖F_d‖)
//! ```
//!
//! It leaves as the acceleration v = F_d/m − g e3, so that eq. (9) gives ‖F_d‖ and the
//! attitude whose thrust axis is b3c at the reference's heading; the attitude half
//! projects the thrust on the current thrust axis, f = F_d · R e3, as Lee's eq. (15).

use kestrel_common::config::GeometricGains;
use kestrel_common::math::Vec3;
use kestrel_common::reference::RefPoint;

#[derive(Debug, Clone)]
pub struct GeometricPositionController {
    k_x: Vec3,
    k_v: Vec3,
    mass_kg: f64,
}

impl GeometricPositionController {
    pub fn new(g: &GeometricGains, mass_kg: f64) -> Self {
        Self { k_x: g.k_x.into(), k_v: g.k_v.into(), mass_kg }
    }

    /// v = F_d/m − g e3 = ẍ_d − (k_x e_x + k_v e_v)/m, m/s².
    pub fn step(&self, pos: &Vec3, vel: &Vec3, r: &RefPoint) -> Vec3 {
        let (e_x, e_v) = (pos - r.pos, vel - r.vel);
        r.acc - (e_x.component_mul(&self.k_x) + e_v.component_mul(&self.k_v)) / self.mass_kg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_desired_force_is_lees_pd_on_position_with_the_reference_acceleration() {
        let g = GeometricGains::default();
        let c = GeometricPositionController::new(&g, 2.0);
        let r = RefPoint { pos: Vec3::new(1.0, 2.0, 3.0), vel: Vec3::new(0.5, 0.0, 0.0), acc: Vec3::new(0.0, 0.2, 0.0), yaw_rad: 0.0 };
        let (pos, vel) = (Vec3::new(1.1, 1.8, 3.0), Vec3::new(0.5, 0.1, -0.2));
        let v = c.step(&pos, &vel, &r);
        let g_e3 = Vec3::new(0.0, 0.0, 9.8);
        let (k_x, k_v) = (Vec3::from(g.k_x), Vec3::from(g.k_v));
        let f_d: Vec3 = -(pos - r.pos).component_mul(&k_x) - (vel - r.vel).component_mul(&k_v) + g_e3 * 2.0 + r.acc * 2.0;
        assert!(((v + g_e3) * 2.0 - f_d).norm() < 1e-12, "{v}");
        // On the reference, it asks for the reference acceleration.
        assert_eq!(c.step(&r.pos, &r.vel, &r), r.acc);
    }
}
