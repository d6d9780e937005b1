//! The full plant's closed loop linearised at mid-stroke: the design model of the full-order
//! residual generator on the full plant (spec section 7).
//!
//! At rest at `x = 0` without load, every state is zero and the chamber flow is zero, so the
//! capacity's dependence on `x` drops out of the Jacobian (it multiplies the flow): only
//! `1/C_H(0)` remains. The PD law `u_M = K_P (x_r - x) - K_D v` is inside, as in the plant,
//! so the input is the reference `x_r`.

use nalgebra::{Matrix4, RowVector4, Vector4};

use crate::params::Params;

impl Params {
    /// The full closed loop (spec sections 1 and 3) linearised at mid-stroke at rest without
    /// load, from the reference `x_r` to the rod position `x`: `(A, B, C)` with
    /// `z' = A z + B x_r`, `x = C z`, state `z = (x, v, p, w)` as [`crate::FullState`]:
    ///
    /// ```text
    /// x' = v
    /// v' = (S p - F_V v) / M
    /// p' = (D w - S v - K_L p) / C_H(0)
    /// w' = ((K_i/R) (K_P (x_r - x) - K_D v - K_emf w) - K_dP S p) / J
    /// ```
    ///
    /// Its static gain is exactly 1 (at rest `v = 0`, so `p = 0`, so `w = 0`, so `x = x_r`),
    /// the unit gain the spec asks of a design model, and a constant load `F` moves the rest
    /// position by `-F / k` with the reduced model's `k`, as in the reduced model.
    pub fn linearised_loop(&self) -> (Matrix4<f64>, Vector4<f64>, RowVector4<f64>) {
        let ki_over_r = self.k_i / self.r;
        let inv_c = self.inverse_capacity(0.0);
        let a = Matrix4::new(
            0.0,
            1.0,
            0.0,
            0.0, //
            0.0,
            -self.f_v / self.m,
            self.s / self.m,
            0.0, //
            0.0,
            -self.s * inv_c,
            -self.k_l * inv_c,
            self.d * inv_c, //
            -ki_over_r * self.k_p / self.j,
            -ki_over_r * self.k_d / self.j,
            -self.k_dp * self.s / self.j,
            -ki_over_r * self.k_emf / self.j,
        );
        let b = Vector4::new(0.0, 0.0, 0.0, ki_over_r * self.k_p / self.j);
        let c = RowVector4::new(1.0, 0.0, 0.0, 0.0);
        (a, b, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fault::Effect;
    use crate::model::{FullPlant, FullState, Plant};
    use crate::params::AeroLoad;
    use nalgebra::{Complex, DMatrix};

    /// `(A | B)` of the plant's own derivative by central differences at rest at mid-stroke:
    /// steps on each state's scale (m, m/s, Pa, rad/s; see `model.rs`), and on `x_r`.
    fn finite_difference(params: &Params) -> (Matrix4<f64>, Vector4<f64>) {
        let plant = FullPlant::new(*params, AeroLoad::NONE);
        let f = |z: &FullState, x_r: f64| plant.derivative(z, x_r, &Effect::NONE);
        let scale = [1e-3, 1e-3, 1e4, 10.0];
        let mut a = Matrix4::zeros();
        for (i, scale) in scale.into_iter().enumerate() {
            let h = 1e-6 * scale;
            let (mut hi, mut lo) = (FullState::zeros(), FullState::zeros());
            hi[i] += h;
            lo[i] -= h;
            a.set_column(i, &((f(&hi, 0.0) - f(&lo, 0.0)) / (2.0 * h)));
        }
        let h = 1e-9;
        let b = (f(&FullState::zeros(), h) - f(&FullState::zeros(), -h)) / (2.0 * h);
        (a, b)
    }

    #[test]
    fn is_the_jacobian_of_the_plants_derivative() {
        for params in [
            Params::default(),
            Params {
                b: 0.4e9,
                j: 2e-6,
                f_v: 400.0,
                ..Params::default()
            },
        ] {
            let (a, b, _) = params.linearised_loop();
            let (a_fd, b_fd) = finite_difference(&params);
            // Entry by entry: each perturbation of one state from rest moves the derivative
            // linearly (the flow that multiplies the capacity's x-dependence stays zero), so
            // the central difference is exact but for a few roundings.
            for r in 0..4 {
                for j in 0..4 {
                    assert!(
                        (a[(r, j)] - a_fd[(r, j)]).abs() <= 1e-9 * a[(r, j)].abs(),
                        "A[{r},{j}] = {} vs {}",
                        a[(r, j)],
                        a_fd[(r, j)]
                    );
                }
                assert!((b[r] - b_fd[r]).abs() <= 1e-9 * b[r].abs(), "B[{r}]");
            }
        }
    }

    #[test]
    fn static_gain_is_one() {
        let (a, b, c) = Params::default().linearised_loop();
        // G(0) = -C A^-1 B.
        let gain = -(c * a.lu().solve(&b).unwrap())[0];
        assert!((gain - 1.0).abs() < 1e-12, "G(0) = {gain}");
    }

    #[test]
    fn has_the_reduced_models_poles_and_the_fast_pair() {
        let params = Params::default();
        let (a, _, _) = params.linearised_loop();
        let mut ev: Vec<Complex<f64>> = DMatrix::from_column_slice(4, 4, a.as_slice())
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect();
        ev.sort_by(|a, b| b.re.total_cmp(&a.re).then(a.im.total_cmp(&b.im)));
        // The reduced model's poles, from M s^2 + c s + k.
        let red = params.reduced();
        let root = (red.c * red.c - 4.0 * params.m * red.k).sqrt();
        let slow = (-red.c + root) / (2.0 * params.m);
        let fast = (-red.c - root) / (2.0 * params.m);
        assert!((slow + 10.3).abs() < 0.05 && (fast + 259.0).abs() < 0.5);
        // The full loop's slow pole within 0.5 %, its second within 3 % (spec section 4:
        // -10.3, about -253), and the hydraulic-motor pair near -430 +- 3830j.
        assert!(
            ev[0].im.abs() < 1e-9 && (ev[0].re / slow - 1.0).abs() < 5e-3,
            "{ev:?}"
        );
        assert!(
            ev[1].im.abs() < 1e-9 && (ev[1].re / fast - 1.0).abs() < 0.03,
            "{ev:?}"
        );
        assert!((ev[1].re + 253.0).abs() < 2.0, "{ev:?}");
        for pair in &ev[2..] {
            assert!((pair.re + 430.0).abs() < 5.0 && (pair.im.abs() - 3830.0).abs() < 20.0);
        }
    }

    #[test]
    fn a_constant_load_moves_the_rest_position_by_f_over_k() {
        // The load enters as -F / M in v'; at rest x = x_r - F / k with the reduced k.
        let params = Params::default();
        let (a, _, c) = params.linearised_loop();
        let force = 100.0;
        let e_v = Vector4::new(0.0, -force / params.m, 0.0, 0.0);
        let offset = -(c * a.lu().solve(&e_v).unwrap())[0];
        let expected = -force / params.reduced().k;
        assert!(
            (offset / expected - 1.0).abs() < 1e-10,
            "{offset} vs {expected}"
        );
    }
}
