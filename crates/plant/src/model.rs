//! The two truth plants: the full nonlinear model (eq. 16) and the reduced closed loop (eq. 18).
//!
//! State convention shared by both: `z[0]` is the rod position `x` (m, from mid-stroke) and
//! `z[1]` the rod velocity `v` (m/s); the full plant adds `z[2]` the chamber pressure
//! difference `p` (Pa) and `z[3]` the motor speed `w` (rad/s).

use nalgebra::SVector;

use crate::fault::Effect;
use crate::params::{AeroLoad, Params};

/// State of the full plant `(x, v, p, w)`.
pub type FullState = SVector<f64, 4>;
/// State of the reduced plant `(x, v)`.
pub type ReducedState = SVector<f64, 2>;

/// A truth plant under PD position control: fills the state derivative from the state, the
/// reference position `x_r` (m) and the fault effect. The controller is inside, because the
/// reduced model folds it into its coefficients.
pub trait Plant<const N: usize> {
    /// The state derivative `z'`.
    fn derivative(&self, z: &SVector<f64, N>, x_r: f64, effect: &Effect) -> SVector<f64, N>;

    /// Chamber pressure difference in Pa, where the plant models it.
    fn pressure(&self, _z: &SVector<f64, N>) -> Option<f64> {
        None
    }

    /// Half the stroke, m: a state with `|x|` beyond it has left the actuator.
    fn half_stroke(&self) -> f64;
}

/// The full nonlinear plant of paper eq. 16 with its PD controller, motor inductance neglected.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullPlant {
    pub params: Params,
    pub load: AeroLoad,
}

impl FullPlant {
    pub fn new(params: Params, load: AeroLoad) -> Self {
        Self { params, load }
    }
}

impl Plant<4> for FullPlant {
    // Always inlined: RK4 chains 16 calls per sample and a call per stage costs ~20 % of a
    // run (benches/README.md).
    #[inline(always)]
    fn derivative(&self, z: &FullState, x_r: f64, effect: &Effect) -> FullState {
        let p = &self.params;
        let (x, v, dp, w) = (z[0], z[1], z[2], z[3]);
        let u_m = p.k_p * (x_r - x) - p.k_d * v;
        let w_dot = (p.k_i / p.r * (u_m - p.k_emf * w) - p.k_dp * p.s * dp) / p.j;
        if effect.locked {
            // The rod is held: no flow from its motion, the pump works against the lock.
            let p_dot = (p.d * w - p.k_l * dp) * p.inverse_capacity(x);
            return FullState::new(0.0, 0.0, p_dot, w_dot);
        }
        let force = p.s * dp - effect.friction * p.f_v * v - self.load.force(x, v) - effect.load;
        let p_dot = (p.d * w - p.s * v - p.k_l * dp) * p.inverse_capacity(x);
        FullState::new(v, force / p.m, p_dot, w_dot)
    }

    fn pressure(&self, z: &FullState) -> Option<f64> {
        Some(z[2])
    }

    fn half_stroke(&self) -> f64 {
        0.5 * self.params.l
    }
}

/// The reduced closed loop `M x'' + c x' + k x = k x_r - F_aero + f` of paper eq. 18: fast
/// hydraulic and motor dynamics neglected. It is also the detectors' design model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedPlant {
    pub params: Params,
    pub load: AeroLoad,
    /// Closed-loop damping `c`, N s/m (from `params`).
    pub c: f64,
    /// Closed-loop stiffness `k`, N/m (from `params`).
    pub k: f64,
}

impl ReducedPlant {
    pub fn new(params: Params, load: AeroLoad) -> Self {
        let red = params.reduced();
        Self {
            params,
            load,
            c: red.c,
            k: red.k,
        }
    }
}

impl Plant<2> for ReducedPlant {
    // Always inlined: RK4 chains 16 calls per sample and a call per stage costs ~20 % of a
    // run (benches/README.md).
    #[inline(always)]
    fn derivative(&self, z: &ReducedState, x_r: f64, effect: &Effect) -> ReducedState {
        if effect.locked {
            return ReducedState::zeros();
        }
        let (x, v) = (z[0], z[1]);
        // A friction fault adds (m_F - 1) F_V to the closed-loop damping.
        let c = self.c + (effect.friction - 1.0) * self.params.f_v;
        let force = self.k * (x_r - x) - c * v - self.load.force(x, v) - effect.load;
        ReducedState::new(v, force / self.params.m)
    }

    fn half_stroke(&self) -> f64 {
        0.5 * self.params.l
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Complex, SMatrix};

    /// Jacobian by central differences at `z`: the plants are smooth without the load.
    fn jacobian<const N: usize>(plant: &impl Plant<N>, z: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut jac = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            let h = 1e-6 * z[i].abs().max(1e-3);
            let (mut hi, mut lo) = (*z, *z);
            hi[i] += h;
            lo[i] -= h;
            let col = (plant.derivative(&hi, 0.0, &Effect::NONE)
                - plant.derivative(&lo, 0.0, &Effect::NONE))
                / (2.0 * h);
            jac.set_column(i, &col);
        }
        jac
    }

    fn sorted_eigenvalues<const N: usize>(a: SMatrix<f64, N, N>) -> Vec<Complex<f64>> {
        let a = nalgebra::DMatrix::from_column_slice(N, N, a.as_slice());
        let mut ev: Vec<_> = a.complex_eigenvalues().iter().copied().collect();
        ev.sort_by(|a, b| b.re.total_cmp(&a.re).then(a.im.total_cmp(&b.im)));
        ev
    }

    #[test]
    fn reduced_poles_match_the_spec() {
        let plant = ReducedPlant::new(Params::default(), AeroLoad::NONE);
        let ev = sorted_eigenvalues(jacobian(&plant, &ReducedState::zeros()));
        // Spec section 2: closed-loop poles near -10.3 and -259 rad/s; cross-check with the
        // characteristic polynomial M s^2 + c s + k.
        let (m, c, k) = (plant.params.m, plant.c, plant.k);
        let disc = (c * c - 4.0 * m * k).sqrt();
        let (slow, fast) = ((-c + disc) / (2.0 * m), (-c - disc) / (2.0 * m));
        assert!((ev[0].re - slow).abs() < 1e-6 * slow.abs() && ev[0].im.abs() < 1e-9);
        assert!((ev[1].re - fast).abs() < 1e-6 * fast.abs() && ev[1].im.abs() < 1e-9);
        assert!((slow + 10.3).abs() < 0.05, "slow pole {slow}");
        assert!((fast + 259.0).abs() < 0.5, "fast pole {fast}");
    }

    #[test]
    fn full_plant_eigenvalues_at_mid_stroke_match_the_spec() {
        let plant = FullPlant::new(Params::default(), AeroLoad::NONE);
        let ev = sorted_eigenvalues(jacobian(&plant, &FullState::zeros()));
        // Spec section 4: -10.3, about -253, and a pair near -430 +- 3830j rad/s.
        assert!(
            (ev[0].re + 10.3).abs() < 0.05 && ev[0].im.abs() < 1e-6,
            "{ev:?}"
        );
        assert!(
            (ev[1].re + 253.0).abs() < 2.0 && ev[1].im.abs() < 1e-6,
            "{ev:?}"
        );
        for pair in &ev[2..] {
            assert!((pair.re + 430.0).abs() < 5.0, "{ev:?}");
            assert!((pair.im.abs() - 3830.0).abs() < 20.0, "{ev:?}");
        }
        assert!(ev[2].im * ev[3].im < 0.0, "a complex-conjugate pair");
    }

    #[test]
    fn fast_pair_speeds_up_towards_the_stroke_ends() {
        let plant = FullPlant::new(Params::default(), AeroLoad::NONE);
        let at = |x: f64| {
            let ev = sorted_eigenvalues(jacobian(&plant, &FullState::new(x, 0.0, 0.0, 0.0)));
            ev[3].norm()
        };
        // Spec section 4 gives 3.8e3 rad/s at mid-stroke rising towards the ends. Measured:
        // 3.85e3 at 0, 4.29e3 at 0.15 m, 7.61e3 at the paper's 0.2 m (the spec's "5.8e3" is
        // passed near 0.18 m; see docs/model-notes.md), 1.19e4 at 0.24 m.
        let (mid, end) = (at(0.0), at(0.2));
        assert!(
            (mid - 3.85e3).abs() < 50.0,
            "|lambda| = {mid} at mid-stroke"
        );
        assert!(end > 1.5 * mid && end < 8.0e3, "|lambda| = {end} at 0.2 m");
        assert!((at(-0.2) - end).abs() < 1e-6 * end, "symmetric");
    }
}
