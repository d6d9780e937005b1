//! The paper's PI observer (eq. 4-5) with a steady-state Kalman gain.

use nalgebra::{Complex, DMatrix, Matrix3, RowVector3, Vector3};

use crate::error::{DetectError, non_negative, positive};
use crate::kalman::{eigenvalues, error_dynamics, filter_gain, foh_lambda, solve_dare, zoh};
use crate::{DesignModel, Detector, Hold, LinearDetector, StateSpace};

/// Noise intensities that set the PI observer's Kalman gain. They are tuning knobs rather
/// than measured noise: the ratio `q_d / r_y` sets how fast the disturbance estimate follows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KalmanWeights {
    /// Process-noise intensity on the position, m^2/s. Default 0 (assumed: the design model's
    /// kinematics are exact).
    pub q_x: f64,
    /// Process-noise intensity on the velocity, m^2/s^3. Default 0 (assumed: all model error
    /// is lumped into the input disturbance).
    pub q_v: f64,
    /// Process-noise intensity on the disturbance `d_0` (a random walk), m^2/s. Must be
    /// positive: it is what lets the estimate follow a changing load. Default 1e-7 (assumed:
    /// error poles near -23 +- 22j and -259 rad/s, a bandwidth comparable to `K_f = 20`).
    pub q_d: f64,
    /// Variance of the position measurement noise, m^2. Default 1e-8 (assumed, 0.1 mm rms).
    pub r_y: f64,
}

impl Default for KalmanWeights {
    fn default() -> Self {
        Self {
            q_x: 0.0,
            q_v: 0.0,
            q_d: 1e-7,
            r_y: 1e-8,
        }
    }
}

/// PI observer: the design model extended with a constant input disturbance,
/// `z = (x, x', d_0)`, `z' = A_ext z + B_ext u`, `y = C z`, `C = (1, 0, 0)`, discretised by
/// zero-order hold and corrected by the steady-state Kalman gain `L`.
///
/// Each sample: measurement update `z+ = z- + L (y_k - C z-)`, estimate `F_hat_k = -k d_0+`,
/// then time update `z- = Phi z+ + Gamma u_k` (spec section 7). Initial `z- = 0`.
#[derive(Clone, Debug)]
pub struct PiObserver {
    phi: Matrix3<f64>,
    gamma: Vector3<f64>,
    /// The first-order hold's `Lambda` of the extended model ([`foh_lambda`]).
    lambda: Vector3<f64>,
    gain: Vector3<f64>,
    prior_covariance: Matrix3<f64>,
    error_poles: [Complex<f64>; 3],
    /// Design stiffness `k`, N/m: turns the disturbance estimate into a load.
    stiffness: f64,
    /// A-priori estimate `z-` for the next sample.
    prior: Vector3<f64>,
}

impl PiObserver {
    /// Builds the observer for `design`, sampled every `t_s` seconds, with the gain of the
    /// steady-state Kalman filter for `Q = diag(q_x, q_v, q_d) t_s`, `R = r_y`.
    pub fn new(design: DesignModel, weights: KalmanWeights, t_s: f64) -> Result<Self, DetectError> {
        design.validate()?;
        let t_s = positive("t_s", t_s)?;
        let q = Vector3::new(
            non_negative("q_x", weights.q_x)?,
            non_negative("q_v", weights.q_v)?,
            positive("q_d", weights.q_d)?,
        );
        let r = positive("r_y", weights.r_y)?;

        let (phi, gamma) = zoh(&design.a_ext(), &design.b_ext(), t_s);
        let lambda = foh_lambda(&design.a_ext(), &design.b_ext(), t_s);
        let c = output();
        let prior_covariance = solve_dare(&phi, &c, &Matrix3::from_diagonal(&(q * t_s)), r)?;
        let gain = filter_gain(&c, r, &prior_covariance);
        let mut error_poles =
            eigenvalues(&error_dynamics(&phi, &c, &gain))?.map(|lambda| lambda.ln() / t_s);
        // Slowest first; of a conjugate pair, the positive imaginary part first.
        error_poles.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
        Ok(Self {
            phi,
            gamma,
            lambda,
            gain,
            prior_covariance,
            error_poles,
            stiffness: design.stiffness,
            prior: Vector3::zeros(),
        })
    }

    /// Returns to the initial state `z- = 0`.
    pub fn reset(&mut self) {
        self.prior = Vector3::zeros();
    }

    /// Kalman gain `L` of the measurement update, `z+ = z- + L (y - C z-)`.
    #[must_use]
    pub fn gain(&self) -> Vector3<f64> {
        self.gain
    }

    /// `Phi = exp(A_ext T_s)`, the discrete transition of the extended model.
    #[must_use]
    pub fn phi(&self) -> Matrix3<f64> {
        self.phi
    }

    /// `Gamma`, the zero-order-hold input vector of the extended model.
    #[must_use]
    pub fn gamma(&self) -> Vector3<f64> {
        self.gamma
    }

    /// Steady-state a-priori covariance `P`, the solution of the discrete Riccati equation.
    #[must_use]
    pub fn prior_covariance(&self) -> Matrix3<f64> {
        self.prior_covariance
    }

    /// Design stiffness `k`, N/m: the estimate is `F_hat = -k d_0`.
    #[must_use]
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// The a-priori estimate `z-` the next sample's update starts from.
    #[must_use]
    pub fn prior(&self) -> Vector3<f64> {
        self.prior
    }

    /// Poles of the estimation error in rad/s: `ln(lambda) / T_s` for the eigenvalues `lambda`
    /// of the discrete error dynamics `Phi (I - L C)`. Sorted slowest first, the member of a
    /// conjugate pair with positive imaginary part first.
    #[must_use]
    pub fn error_poles(&self) -> [Complex<f64>; 3] {
        self.error_poles
    }
}

impl PiObserver {
    /// The observer as the one [`LinearDetector`] kernel, with the a-priori estimate `z-` as
    /// its state: `A = Phi (I - L C)`, `B = (Phi L, Gamma)`, and the estimate
    /// `F_hat = -k d_0+ = -k (z-_2 + L_2 (y - z-_0))`, so `C = (k L_2, 0, -k)`,
    /// `D = (-k L_2, 0)`. The same filter as [`Detector::update`] below, with the products
    /// formed once: estimates agree to rounding (`linear_form_is_the_observer`).
    pub fn detector(&self) -> Result<LinearDetector, DetectError> {
        self.linear(self.gamma, 0.0)
    }

    /// The observer's kernel with the command entering the state update by `b_u` and the
    /// estimate by `d_u`; the rest (the gain's measurement update, `F_hat = -k d_0+`) is the
    /// same for either hold.
    fn linear(&self, b_u: Vector3<f64>, d_u: f64) -> Result<LinearDetector, DetectError> {
        let k = self.stiffness;
        let phi_l = self.phi * self.gain;
        let a = self.phi * (Matrix3::identity() - self.gain * output());
        let l2 = self.gain.z;
        LinearDetector::new(&StateSpace {
            a: DMatrix::from_fn(3, 3, |r, c| a[(r, c)]),
            b: DMatrix::from_fn(3, 2, |r, c| if c == 0 { phi_l[r] } else { b_u[r] }),
            c: DMatrix::from_row_slice(1, 3, &[k * l2, 0.0, -k]),
            d: DMatrix::from_row_slice(1, 2, &[-k * l2, d_u]),
        })
    }
}

impl PiObserver {
    /// The observer with the command `u` taken between samples by `hold`, as the one
    /// [`LinearDetector`] kernel. [`Hold::Zero`] is [`PiObserver::detector`]. With
    /// [`Hold::First`] the model's exact update for a command linear over the sample, `z_{k+1}
    /// = Phi z_k + (Gamma - Lambda) u_k + Lambda u_{k+1}`, is run in the state `zeta = z -
    /// Lambda u` ([`StateSpace::foh`]), measured as `y_k = C zeta_k + C Lambda u_k`; the gain
    /// is the same (it depends on `Phi`, `C` and the noise only), and so is the disturbance
    /// estimate (`Lambda`'s disturbance entry is zero: nothing drives `d_0`). The state is the
    /// a-priori `zeta-`: `A = Phi (I - L C)`, `B = (Phi L, Phi Lambda + Gamma - Lambda - Phi L
    /// C Lambda)`, `C = (k L_2, 0, -k)`, `D = (-k L_2, k L_2 C Lambda)`.
    pub fn detector_held(&self, hold: Hold) -> Result<LinearDetector, DetectError> {
        if hold == Hold::Zero {
            return self.detector();
        }
        let c_lambda = self.lambda.x;
        let phi_l = self.phi * self.gain;
        let b_u = self.phi * self.lambda + self.gamma - self.lambda - phi_l * c_lambda;
        self.linear(b_u, self.stiffness * self.gain.z * c_lambda)
    }

    /// `Lambda`, the first-order hold's input vector of the extended model ([`foh_lambda`]).
    #[must_use]
    pub fn lambda(&self) -> Vector3<f64> {
        self.lambda
    }
}

/// The textbook form of the observer (measurement update, estimate, time update), kept as the
/// reference the [`LinearDetector`] form is tested against; campaigns run the latter.
impl Detector for PiObserver {
    #[inline]
    fn update(&mut self, y: f64, u: f64) -> f64 {
        let posterior = self.prior + self.gain * (y - self.prior.x);
        self.prior = self.phi * posterior + self.gamma * u;
        -self.stiffness * posterior.z
    }
}

/// `C_ext`: the position is measured.
fn output() -> RowVector3<f64> {
    RowVector3::new(1.0, 0.0, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kalman::riccati_residual;
    use crate::test_support::{T_S, paper_design, ramp_response, step_response};

    fn paper_observer() -> PiObserver {
        PiObserver::new(paper_design(), KalmanWeights::default(), T_S).unwrap()
    }

    #[test]
    fn recovers_a_constant_disturbance_in_steady_state() {
        let design = paper_design();
        for (u, d) in [(0.0, 0.004), (0.2, -0.0015), (-0.12, 0.03)] {
            let mut observer = paper_observer();
            let mut load = f64::NAN;
            for y in step_response(&design, u + d, 5_000) {
                load = observer.update(y, u);
            }
            let expected = -design.stiffness * d;
            assert!(
                (load / expected - 1.0).abs() < 1e-9,
                "u = {u}, d = {d}: {load} vs {expected}"
            );
        }
    }

    #[test]
    fn gain_satisfies_the_riccati_equation() {
        let observer = paper_observer();
        let weights = KalmanWeights::default();
        let q = Matrix3::from_diagonal(&Vector3::new(weights.q_x, weights.q_v, weights.q_d)) * T_S;
        let p = observer.prior_covariance();
        let residual = riccati_residual(&observer.phi(), &output(), &q, weights.r_y, &p);
        assert!(residual < 1e-10, "relative Riccati residual {residual:e}");
        // A covariance: symmetric, positive definite.
        assert!((p - p.transpose()).norm() < 1e-14 * p.norm());
        assert!(p.symmetric_eigenvalues().iter().all(|&e| e > 0.0), "{p}");
        // And the gain is the one that covariance implies.
        let expected = p.column(0) / (p[(0, 0)] + weights.r_y);
        assert!((observer.gain() - expected).norm() < 1e-14 * expected.norm());
    }

    #[test]
    fn default_error_poles_match_the_spec() {
        let poles = paper_observer().error_poles();
        let expected = [
            Complex::new(-23.0, 22.0),
            Complex::new(-23.0, -22.0),
            Complex::new(-259.0, 0.0),
        ];
        for (pole, target) in poles.iter().zip(expected) {
            assert!(
                (pole - target).norm() < 0.05 * target.norm(),
                "poles {poles:?}, expected near {expected:?}"
            );
        }
    }

    #[test]
    fn error_poles_are_the_continuous_equivalents_of_the_discrete_ones() {
        let observer = paper_observer();
        let closed_loop = observer.phi() * (Matrix3::identity() - observer.gain() * output());
        // The characteristic polynomial's coefficients are trace and determinant.
        let lambdas = observer.error_poles().map(|s| (s * T_S).exp());
        let trace: Complex<f64> = lambdas.iter().sum();
        let det: Complex<f64> = lambdas.iter().product();
        assert!((trace - closed_loop.trace()).norm() < 1e-12);
        assert!((det - closed_loop.determinant()).norm() < 1e-12);
    }

    #[test]
    fn measurement_update_comes_before_the_estimate_and_time_update_after() {
        let mut observer = paper_observer();
        let (gain, phi, gamma) = (observer.gain(), observer.phi(), observer.gamma());
        let stiffness = paper_design().stiffness;
        let (y0, u0, y1, u1) = (0.003, 0.01, 0.004, 0.02);
        // z- = 0, so z+ = L y_0.
        let first = observer.update(y0, u0);
        assert!((first + stiffness * gain.z * y0).abs() < 1e-12 * first.abs());
        let prior = phi * (gain * y0) + gamma * u0;
        let posterior = prior + gain * (y1 - prior.x);
        let second = observer.update(y1, u1);
        assert!((second + stiffness * posterior.z).abs() < 1e-12 * second.abs());
    }

    #[test]
    fn linear_form_is_the_observer() {
        let mut reference = paper_observer();
        let mut linear = reference.detector().unwrap();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut worst = 0.0f64;
        for k in 0..20_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let u = if (k / 2_500) % 2 == 0 { 0.2 } else { 0.0 };
            let y = 0.99 * u + 1e-4 * noise;
            let (want, got) = (reference.update(y, u), linear.update(y, u));
            worst = worst.max((want - got).abs());
        }
        // Rounding of sums of terms of k * 0.2 m = 5e4 N: a few ulp of that.
        assert!(worst < 1e-9, "largest difference {worst:e} N");
    }

    #[test]
    fn the_first_order_hold_removes_the_zero_order_holds_bias_on_a_command_ramp() {
        // Spec section 7: holding u over the sample biases the estimate on a ramp by about
        // k x_r' T_s / 2. The first-order hold is exact for a ramp, so on the design model's
        // own response the estimate of a zero load settles at zero.
        let design = paper_design();
        let slope = 0.1; // m/s
        let observer = paper_observer();
        let ys = ramp_response(&design, slope, 3_000);
        let settled = |hold| {
            let mut detector = observer.detector_held(hold).unwrap();
            let mut last = f64::NAN;
            for (k, y) in ys.iter().enumerate() {
                last = detector.update(*y, slope * k as f64 * T_S);
            }
            last
        };
        let (zoh, foh) = (settled(Hold::Zero), settled(Hold::First));
        let spec = design.stiffness * slope * T_S / 2.0;
        assert!(
            (zoh.abs() / spec - 1.0).abs() < 0.05,
            "zero-order hold: {zoh} N against the spec's {spec} N"
        );
        assert!(foh.abs() < 1e-6 * spec, "first-order hold: {foh} N");
    }

    #[test]
    fn the_first_order_holds_linear_form_is_its_textbook_observer() {
        // Measurement update with the hold's share of u, estimate, time update with the
        // first-order hold's input vector: the same filter as detector_held(Hold::First).
        let observer = paper_observer();
        let (phi, gamma, lambda, gain) = (
            observer.phi(),
            observer.gamma(),
            observer.lambda(),
            observer.gain(),
        );
        assert_eq!(lambda.z, 0.0, "nothing drives the disturbance");
        let mut linear = observer.detector_held(Hold::First).unwrap();
        let mut prior: Vector3<f64> = Vector3::zeros();
        let mut worst = 0.0f64;
        for k in 0..20_000 {
            let u = if (k / 2_500) % 2 == 0 { 0.2 } else { 0.0 } + 1e-5 * k as f64;
            let y = 0.99 * u + 1e-4 * ((k as f64) * 0.37).sin();
            let posterior = prior + gain * (y - prior.x - lambda.x * u);
            let want = -observer.stiffness() * posterior.z;
            prior = phi * posterior + (phi * lambda + gamma - lambda) * u;
            worst = worst.max((want - linear.update(y, u)).abs());
        }
        assert!(worst < 1e-9, "largest difference {worst:e} N");
        // The zero-order hold's is the observer's own form.
        assert_eq!(
            observer.detector_held(Hold::Zero).unwrap(),
            observer.detector().unwrap()
        );
    }

    #[test]
    fn reset_returns_to_the_initial_state() {
        let mut observer = paper_observer();
        let first = observer.update(0.01, 0.0);
        for _ in 0..100 {
            observer.update(0.01, 0.0);
        }
        observer.reset();
        assert!((observer.update(0.01, 0.0) - first).abs() < 1e-12 * first.abs());
    }

    #[test]
    fn rejects_bad_settings() {
        let design = paper_design();
        let with = |weights| PiObserver::new(design, weights, T_S);
        let defaults = KalmanWeights::default();
        assert!(matches!(
            with(KalmanWeights {
                q_x: -1e-9,
                ..defaults
            }),
            Err(DetectError::Negative { name: "q_x", .. })
        ));
        assert!(matches!(
            with(KalmanWeights {
                q_v: -1.0,
                ..defaults
            }),
            Err(DetectError::Negative { name: "q_v", .. })
        ));
        assert!(matches!(
            with(KalmanWeights {
                q_d: 0.0,
                ..defaults
            }),
            Err(DetectError::NonPositive { name: "q_d", .. })
        ));
        assert!(matches!(
            with(KalmanWeights { r_y: 0.0, ..defaults }),
            Err(DetectError::NonPositive { name: "r_y", value }) if value.abs() < f64::MIN_POSITIVE
        ));
        assert!(matches!(
            with(KalmanWeights {
                r_y: f64::NAN,
                ..defaults
            }),
            Err(DetectError::NonPositive { name: "r_y", .. })
        ));
        assert!(matches!(
            PiObserver::new(design, defaults, 0.0),
            Err(DetectError::NonPositive { name: "t_s", .. })
        ));
        let unsprung = DesignModel {
            stiffness: -1.0,
            ..design
        };
        assert!(matches!(
            PiObserver::new(unsprung, defaults, T_S),
            Err(DetectError::NonPositive {
                name: "stiffness",
                ..
            })
        ));
    }
}
