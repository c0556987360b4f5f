//! Rotor geometry of eq. (2): the one place that maps the four rotor lifts to the
//! wrench (u_t, τ1, τ2, τ3) and back. The plant and the mixer both use it.

/// Rows of M in w = M f (eq. 2): u_t, τ1, τ2, τ3.
pub const MIX: [[f64; 4]; 4] = [
    [1.0, 1.0, 1.0, 1.0],
    [-1.0, -1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0, 1.0],
];

/// Eq. (2): w = M f, with w = [u_t, τ1, τ2, τ3].
#[inline]
pub fn forces_to_wrench(f: &[f64; 4]) -> [f64; 4] {
    let mut w = [0.0; 4];
    for (r, row) in MIX.iter().enumerate() {
        w[r] = row[0] * f[0] + row[1] * f[1] + row[2] * f[2] + row[3] * f[3];
    }
    w
}

/// The inverse of eq. (2): the rows of M are orthogonal with M Mᵀ = 4 I, so
/// f = Mᵀ w / 4.
#[inline]
pub fn wrench_to_forces(w: &[f64; 4]) -> [f64; 4] {
    let mut f = [0.0; 4];
    for (i, fi) in f.iter_mut().enumerate() {
        *fi = 0.25 * (MIX[0][i] * w[0] + MIX[1][i] * w[1] + MIX[2][i] * w[2] + MIX[3][i] * w[3]);
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixer_round_trips_both_ways() {
        let cases = [[2.45, 2.45, 2.45, 2.45], [1.0, 2.0, 3.0, 4.0], [0.0, 8.0, 0.3, 5.5]];
        for f in cases {
            let back = wrench_to_forces(&forces_to_wrench(&f));
            for i in 0..4 {
                assert!((back[i] - f[i]).abs() < 1e-12);
            }
        }
        let w = [9.8, 0.1, -0.2, 0.05];
        let back = forces_to_wrench(&wrench_to_forces(&w));
        for i in 0..4 {
            assert!((back[i] - w[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn mixer_matches_eq2_term_by_term() {
        let f = [1.0, 2.0, 3.0, 4.0];
        let w = forces_to_wrench(&f);
        assert_eq!(w, [10.0, -1.0 - 2.0 + 3.0 + 4.0, -1.0 + 2.0 + 3.0 - 4.0, -1.0 + 2.0 - 3.0 + 4.0]);
    }
}
