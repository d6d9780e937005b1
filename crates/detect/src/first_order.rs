//! The paper's first-order residual generator (eq. 11).

use crate::error::{DetectError, positive};
use nalgebra::DMatrix;

use crate::{DesignModel, Detector, Hold, LinearDetector, StateSpace};

/// Settings of the [`FirstOrder`] residual generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstOrderSettings {
    /// Filter bandwidth `K_f`, 1/s. Default 20 (paper).
    pub k_f: f64,
}

impl Default for FirstOrderSettings {
    fn default() -> Self {
        Self { k_f: 20.0 }
    }
}

/// First-order residual generator: `r' = K_f (y - (u + r))`, a unit-gain low-pass filter of
/// `y - u`, which in steady state is the design model's input disturbance `d`.
///
/// Discretised exactly for an input held over the sample period (spec section 7):
/// `r_{k+1} = r_k + (1 - exp(-K_f T_s)) (y_k - u_k - r_k)`, `r_0 = 0`, and the estimate of
/// sample `k` is `F_hat_k = -k r_k`, taken before `y_k` enters.
#[derive(Clone, Debug)]
pub struct FirstOrder {
    /// `1 - exp(-K_f T_s)`.
    blend: f64,
    /// `K_f` (1/s) and `T_s` (s), for the first-order hold's discretisation.
    k_f: f64,
    t_s: f64,
    /// Design stiffness `k`, N/m: turns the residual into a load.
    stiffness: f64,
    /// Residual `r_k`, m.
    residual: f64,
}

impl FirstOrder {
    /// Builds the generator for `design`, sampled every `t_s` seconds.
    pub fn new(
        design: DesignModel,
        settings: FirstOrderSettings,
        t_s: f64,
    ) -> Result<Self, DetectError> {
        design.validate()?;
        let k_f = positive("k_f", settings.k_f)?;
        let t_s = positive("t_s", t_s)?;
        Ok(Self {
            // expm1 keeps the blend accurate when K_f T_s is small.
            blend: -(-k_f * t_s).exp_m1(),
            k_f,
            t_s,
            stiffness: design.stiffness,
            residual: 0.0,
        })
    }

    /// Returns to the initial state `r = 0`.
    pub fn reset(&mut self) {
        self.residual = 0.0;
    }

    /// `1 - exp(-K_f T_s)`, the weight of each new sample.
    #[must_use]
    pub fn blend(&self) -> f64 {
        self.blend
    }

    /// Design stiffness `k`, N/m: the estimate is `F_hat = -k r`.
    #[must_use]
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// The residual `r_k` the next update reports.
    #[must_use]
    pub fn residual(&self) -> f64 {
        self.residual
    }
}

impl FirstOrder {
    /// The generator as the one [`LinearDetector`] kernel: `r_{k+1} = (1 - b) r_k + b y_k -
    /// b u_k` with `b` the blend, `F_hat_k = -k r_k`. The same filter as
    /// [`Detector::update`] below with the terms regrouped: estimates agree to rounding
    /// (`linear_form_is_the_generator`).
    pub fn detector(&self) -> Result<LinearDetector, DetectError> {
        let b = self.blend;
        LinearDetector::new(&StateSpace {
            a: DMatrix::from_element(1, 1, 1.0 - b),
            b: DMatrix::from_row_slice(1, 2, &[b, -b]),
            c: DMatrix::from_element(1, 1, -self.stiffness),
            d: DMatrix::zeros(1, 2),
        })
    }
}

impl FirstOrder {
    /// The continuous generator from `(y, u)` to `F_hat`: `r' = K_f (y - u - r)`, `F_hat =
    /// -k r`.
    #[must_use]
    pub fn continuous(&self) -> StateSpace {
        StateSpace {
            a: DMatrix::from_element(1, 1, -self.k_f),
            b: DMatrix::from_row_slice(1, 2, &[self.k_f, -self.k_f]),
            c: DMatrix::from_element(1, 1, -self.stiffness),
            d: DMatrix::zeros(1, 2),
        }
    }

    /// The generator with `(y, u)` taken between samples by `hold`: [`Hold::Zero`] is
    /// [`FirstOrder::detector`] (the spec's exact formula), [`Hold::First`] the continuous
    /// generator's [`StateSpace::foh`].
    pub fn detector_held(&self, hold: Hold) -> Result<LinearDetector, DetectError> {
        match hold {
            Hold::Zero => self.detector(),
            Hold::First => LinearDetector::held(&self.continuous(), self.t_s, hold),
        }
    }
}

/// The textbook form of the generator, kept as the reference the [`LinearDetector`] form is
/// tested against; campaigns run the latter.
impl Detector for FirstOrder {
    #[inline]
    fn update(&mut self, y: f64, u: f64) -> f64 {
        let load = -self.stiffness * self.residual;
        self.residual += self.blend * (y - u - self.residual);
        load
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{T_S, paper_design, step_response};

    fn paper_detector() -> FirstOrder {
        FirstOrder::new(paper_design(), FirstOrderSettings::default(), T_S).unwrap()
    }

    #[test]
    fn recovers_a_constant_disturbance_in_steady_state() {
        let design = paper_design();
        for (u, d) in [(0.0, 0.004), (0.2, -0.0015), (-0.12, 0.03)] {
            let mut detector = paper_detector();
            let mut load = f64::NAN;
            for y in step_response(&design, u + d, 5_000) {
                load = detector.update(y, u);
            }
            let expected = -design.stiffness * d;
            assert!(
                (load / expected - 1.0).abs() < 1e-9,
                "u = {u}, d = {d}: {load} vs {expected}"
            );
        }
    }

    #[test]
    fn first_estimate_precedes_the_first_sample() {
        let mut detector = paper_detector();
        assert!(detector.update(1.0, 0.0).abs() < f64::MIN_POSITIVE);
        // Then one step of the exact discretisation of the unit-step response.
        let expected = -paper_design().stiffness * (1.0 - (-20.0 * T_S).exp());
        assert!((detector.update(1.0, 0.0) / expected - 1.0).abs() < 1e-12);
    }

    #[test]
    fn matches_the_continuous_filter_at_the_samples() {
        // For y - u held at 1, r(t) = 1 - exp(-K_f t) exactly.
        let mut detector = paper_detector();
        let stiffness = paper_design().stiffness;
        for i in 0..500 {
            let load = detector.update(1.5, 0.5);
            let expected = -stiffness * -(-20.0 * i as f64 * T_S).exp_m1();
            assert!((load - expected).abs() < 1e-12 * stiffness, "sample {i}");
        }
    }

    #[test]
    fn linear_form_is_the_generator() {
        let mut reference = paper_detector();
        let mut linear = reference.detector().unwrap();
        let mut worst = 0.0f64;
        for k in 0..20_000 {
            let u = if (k / 2_500) % 2 == 0 { 0.2 } else { 0.0 };
            let y = 0.99 * u + 1e-4 * ((k as f64) * 0.7).sin();
            worst = worst.max((reference.update(y, u) - linear.update(y, u)).abs());
        }
        // Rounding of k r with r up to 0.2 m: a few ulp of 5e4 N.
        assert!(worst < 1e-9, "largest difference {worst:e} N");
    }

    #[test]
    fn reset_returns_to_the_initial_state() {
        let mut detector = paper_detector();
        for _ in 0..100 {
            detector.update(0.01, 0.0);
        }
        detector.reset();
        assert!(detector.update(0.01, 0.0).abs() < f64::MIN_POSITIVE);
    }

    #[test]
    fn rejects_bad_settings() {
        let design = paper_design();
        let bad_k_f = FirstOrderSettings { k_f: -20.0 };
        assert!(matches!(
            FirstOrder::new(design, bad_k_f, T_S),
            Err(DetectError::NonPositive { name: "k_f", value }) if value < 0.0
        ));
        assert!(matches!(
            FirstOrder::new(design, FirstOrderSettings::default(), 0.0),
            Err(DetectError::NonPositive { name: "t_s", .. })
        ));
        let massless = DesignModel {
            mass: 0.0,
            ..design
        };
        assert!(matches!(
            FirstOrder::new(massless, FirstOrderSettings::default(), T_S),
            Err(DetectError::NonPositive { name: "mass", .. })
        ));
    }
}
