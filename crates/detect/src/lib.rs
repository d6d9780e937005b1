//! Jamming detectors for an electro-hydrostatic actuator (EHA): estimators of the load on the
//! rod from the sampled rod position `y_k` and the prescribed position `u_k`.
//!
//! Both detectors of the reference model (`shared/spec/eha-model.md`, section 7) are built on
//! the same [`DesignModel`], the reduced position loop `M x'' + c x' + k x = k (u + d)`, and
//! estimate its input disturbance `d`. They report it as a load `F_hat = -k d_hat` in newtons,
//! positive when it opposes motion away from neutral like the aerodynamic load. A jam shows up
//! as a load far beyond the aerodynamic bounds; deciding that is left to the caller, so any
//! detector can be scored by any threshold.
//!
//! - [`FirstOrder`]: the paper's first-order residual generator (eq. 11), a low-pass filter of
//!   `y - u`.
//! - [`PiObserver`]: the paper's proportional-integral observer (eq. 4-5), the design model
//!   extended with a constant disturbance state, with the gain of the steady-state discrete
//!   Kalman filter ([`solve_dare`]).
//! - [`FullOrder`]: the paper's full-order residual generators (eq. 10), `r = M G^dagger y -
//!   M u`, on any [`SisoModel`] `G` of the loop: `G(0) = 1` (the first-order generator
//!   again), the reduced model ([`DesignModel::siso`]) or the full plant's linearisation
//!   (`eha_plant::Params::linearised_loop`), with the paper's two norms against a reference
//!   design ([`DesignNorms`]).
//!
//! Everything is computed when a detector is built; [`Detector::update`] is a handful of
//! multiply-adds on fixed-size state, meant for a hot loop.
//!
//! ```
//! use eha_detect::{DesignModel, Detector, FirstOrder, FirstOrderSettings, KalmanWeights, PiObserver};
//!
//! let design = DesignModel { mass: 100.0, damping: 26_914.0, stiffness: 265_570.0 };
//! let t_s = 1e-3;
//! let mut detectors: Vec<Box<dyn Detector>> = vec![
//!     Box::new(FirstOrder::new(design, FirstOrderSettings::default(), t_s)?),
//!     Box::new(PiObserver::new(design, KalmanWeights::default(), t_s)?),
//! ];
//!
//! // The rod rests 2 mm short of a 10 mm command: an input disturbance of -2 mm, that is a
//! // load of 0.002 k = 531 N holding it back.
//! let (u, y) = (0.010, 0.008);
//! for detector in &mut detectors {
//!     let mut load = 0.0;
//!     for _ in 0..2_000 {
//!         load = detector.update(y, u);
//!     }
//!     assert!((load - 0.002 * design.stiffness).abs() < 1e-6 * load);
//! }
//! # Ok::<(), eha_detect::DetectError>(())
//! ```

mod error;
mod first_order;
mod full_order;
mod kalman;
mod linear;
mod pi_observer;
mod transfer;

pub use error::DetectError;
pub use first_order::{FirstOrder, FirstOrderSettings};
pub use full_order::{
    DesignNorms, FullOrder, FullOrderSettings, NORM_GRID_POINTS, SisoModel, discrete_norms,
};
pub use kalman::{foh_lambda, riccati_residual, solve_dare, zoh};
pub use linear::{Hold, LinearDetector, MAX_STATES, StateSpace};
/// The matrix types [`StateSpace`] and [`SisoModel::new`] take, and the complex numbers of
/// frequency responses: re-exported so that callers use the same `nalgebra`.
pub use nalgebra::{Complex, DMatrix, DVector, RowDVector};
pub use pi_observer::{KalmanWeights, PiObserver};

use nalgebra::{Matrix3, Vector3};

/// Design model of both detectors: the reduced closed position loop
/// `M x'' + c x' + k x = k (u + d)` (spec section 2), with `u` the prescribed position and `d`
/// the input disturbance the detectors estimate (a load `F` acts as `d = -F / k`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignModel {
    /// Moving mass `M`, kg (paper: 100).
    pub mass: f64,
    /// Closed-loop damping `c = F_V + (K_D + K_emf S / D) g`, N s/m (paper values: 26 914).
    pub damping: f64,
    /// Closed-loop stiffness `k = K_P g`, N/m (paper values: 265 570).
    pub stiffness: f64,
}

impl DesignModel {
    /// Checks that mass and stiffness are positive and damping non-negative.
    pub fn validate(&self) -> Result<(), DetectError> {
        error::positive("mass", self.mass)?;
        error::non_negative("damping", self.damping)?;
        error::positive("stiffness", self.stiffness)?;
        Ok(())
    }

    /// `A_ext` of the model extended with a constant disturbance, state `z = (x, x', d)`.
    #[must_use]
    pub fn a_ext(&self) -> Matrix3<f64> {
        let (stiffness, damping) = (self.stiffness / self.mass, self.damping / self.mass);
        Matrix3::new(
            0.0, 1.0, 0.0, //
            -stiffness, -damping, stiffness, //
            0.0, 0.0, 0.0,
        )
    }

    /// `B_ext`: how the prescribed position `u` enters the extended model.
    #[must_use]
    pub fn b_ext(&self) -> Vector3<f64> {
        Vector3::new(0.0, self.stiffness / self.mass, 0.0)
    }
}

/// A load estimator fed one sample at a time.
pub trait Detector {
    /// Takes the measured rod position `y` (m) and the prescribed position `u` (m) of one
    /// sample, advances the internal state, and returns the load estimate `F_hat` (N),
    /// positive when it opposes motion away from neutral.
    fn update(&mut self, y: f64, u: f64) -> f64;
}

#[cfg(test)]
pub(crate) mod test_support {
    //! The paper's design model and an exact simulation of it, for the detectors' tests.

    use super::DesignModel;

    /// Sample period of the spec (section 4, assumed), s.
    pub const T_S: f64 = 1e-3;

    /// The design model from the spec's section 2 formulas and section 4 parameters, computed
    /// here rather than pasted so that the tests check the published coefficients.
    pub fn paper_design() -> DesignModel {
        let (r, k_i, k_emf) = (1.5, 0.2, 4.2e-4);
        let d = 1.2e-6 / (2.0 * std::f64::consts::PI);
        let (mass, s, f_v, k_dp) = (100.0, 71e-4, 150.0, 0.01);
        let (k_p, k_d, k_l) = (20_000.0, 2_000.0, 1.0e-9);
        let k_sdp = k_dp + k_i * k_emf * k_l / (r * s * d);
        let g = k_i / (r * k_sdp);
        DesignModel {
            mass,
            damping: f_v + (k_d + k_emf * s / d) * g,
            stiffness: k_p * g,
        }
    }

    /// The design model's two real poles `p_1 > p_2` (1/s); the closed forms below are for
    /// the overdamped loop.
    fn poles(design: &DesignModel) -> (f64, f64) {
        let DesignModel {
            mass: m,
            damping: c,
            stiffness: k,
        } = *design;
        let root = (c * c - 4.0 * m * k).sqrt();
        assert!(root > 0.0, "closed form is for the overdamped loop");
        ((-c + root) / (2.0 * m), (-c - root) / (2.0 * m))
    }

    /// Exact samples `x(k T_s)` of the design model started at rest at `x = 0` under a
    /// constant `u + d`, from the closed form of its (overdamped) step response.
    pub fn step_response(design: &DesignModel, input: f64, samples: usize) -> Vec<f64> {
        let (p1, p2) = poles(design);
        (0..samples)
            .map(|i| {
                let t = i as f64 * T_S;
                input * (1.0 - (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p2 - p1))
            })
            .collect()
    }

    /// Exact samples `x(k T_s)` of the design model from rest under the ramp `u(t) = slope *
    /// t` (no disturbance), from the closed form of its ramp response: `x = slope (t - c / k +
    /// R_1 e^{p_1 t} + R_2 e^{p_2 t})`.
    pub fn ramp_response(design: &DesignModel, slope: f64, samples: usize) -> Vec<f64> {
        let (m, c, k) = (design.mass, design.damping, design.stiffness);
        let (p1, p2) = poles(design);
        let (r1, r2) = (k / (m * p1 * p1 * (p1 - p2)), k / (m * p2 * p2 * (p2 - p1)));
        assert!(
            (-c / k + r1 + r2).abs() < 1e-12,
            "the closed form starts at rest"
        );
        (0..samples)
            .map(|i| {
                let t = i as f64 * T_S;
                slope * (t - c / k + r1 * (p1 * t).exp() + r2 * (p2 * t).exp())
            })
            .collect()
    }

    #[test]
    fn paper_design_matches_the_spec() {
        let design = paper_design();
        assert!((design.stiffness / 265_570.0 - 1.0).abs() < 5e-6);
        assert!((design.damping / 26_914.0 - 1.0).abs() < 5e-5);
        // Closed-loop poles near -10.3 and -259 rad/s.
        let (m, c, k) = (design.mass, design.damping, design.stiffness);
        let root = (c * c - 4.0 * m * k).sqrt();
        assert!(((-c + root) / (2.0 * m) + 10.3).abs() < 0.05);
        assert!(((-c - root) / (2.0 * m) + 259.0).abs() < 0.5);
    }

    #[test]
    fn step_response_starts_at_rest_and_settles_on_the_input() {
        let response = step_response(&paper_design(), 0.05, 5_000);
        assert!(response[0].abs() < 1e-15);
        // Zero initial slope: x(T) is the acceleration term k u T^2 / (2 M) to first order.
        let design = paper_design();
        let quadratic = 0.05 * design.stiffness / design.mass * T_S * T_S / 2.0;
        assert!(
            (response[1] / quadratic - 1.0).abs() < 0.2,
            "{}",
            response[1]
        );
        assert!((response[4_999] / 0.05 - 1.0).abs() < 1e-15);
    }
}
