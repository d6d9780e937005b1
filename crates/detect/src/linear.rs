//! One kernel for every detector: a discrete linear filter from `(y_k, u_k)` to `F_hat_k`
//! (spec section 7, "Linear detectors in general").
//!
//! The PI observer, the first-order generator, the full-order generators and a user's own
//! detector are all the same arithmetic once designed: `xi_{k+1} = A xi_k + B w_k`,
//! `F_hat_k = C xi_k + D w_k` with `w_k = (y_k, u_k)`. Running them through one kernel means
//! one per-run implementation ([`LinearDetector`]) and one in the lanes (`eha-sim`), tested
//! equal bit for bit, instead of one pair per detector.
//!
//! The state lives in a fixed array of [`MAX_STATES`] so that a detector is `Copy`-sized data
//! with no allocation per run; the loops run over the filter's own order only. Eight states
//! hold every built-in design (the largest, the generator on the full plant, has four) and the
//! low-order detectors a synthesis tool produces; a larger user filter is refused by name
//! rather than silently truncated.

use nalgebra::DMatrix;

use crate::Detector;
use crate::error::{DetectError, positive};

/// Most states a linear detector may have.
pub const MAX_STATES: usize = 8;

/// How a continuous filter's inputs are taken between samples when it is discretised (spec
/// section 7: the zero-order hold is the reference, a first-order hold an option).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Hold {
    /// Each input held at its sample's value over the sample period.
    #[default]
    Zero,
    /// Each input taken as the straight line from its sample's value to the next one's (the
    /// triangle hold): exact for inputs linear over the sample, where the zero-order hold lags
    /// by half a sample (the spec's bias of `k x_r' T_s / 2` on a command ramp).
    First,
}

impl Hold {
    /// The name a campaign file gives it: `zoh` or `foh`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Hold::Zero => "zoh",
            Hold::First => "foh",
        }
    }

    /// The hold of a name ([`Hold::name`]).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        [Hold::Zero, Hold::First]
            .into_iter()
            .find(|h| h.name() == name)
    }
}

/// A linear filter from `w = (y, u)` to the load estimate, in state space:
/// `a` is `n x n`, `b` is `n x 2` (columns: `y`, then `u`), `c` is `1 x n`, `d` is `1 x 2`.
///
/// The same struct holds a continuous filter (`xi' = a xi + b w`) and a discrete one
/// (`xi_{k+1} = a xi_k + b w_k`); which one it is, is the caller's to say
/// ([`StateSpace::zoh`] turns the first into the second).
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpace {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
}

impl StateSpace {
    /// The state dimension `n`, read off `a`'s rows.
    #[must_use]
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// Checks that the four matrices fit one another and the two inputs and one output, that
    /// the order is at most [`MAX_STATES`], and that every entry is finite.
    pub fn check(&self) -> Result<(), DetectError> {
        let n = self.order();
        if n > MAX_STATES {
            return Err(DetectError::TooManyStates {
                order: n,
                max: MAX_STATES,
            });
        }
        for (name, m, rows, cols) in [
            ("a", &self.a, n, n),
            ("b", &self.b, n, 2),
            ("c", &self.c, 1, n),
            ("d", &self.d, 1, 2),
        ] {
            if (m.nrows(), m.ncols()) != (rows, cols) {
                return Err(DetectError::Shape {
                    name,
                    rows,
                    cols,
                    got_rows: m.nrows(),
                    got_cols: m.ncols(),
                    order: n,
                });
            }
            if m.iter().any(|v| !v.is_finite()) {
                return Err(DetectError::NonFinite { name });
            }
        }
        Ok(())
    }

    /// Zero-order-hold discretisation at `t_s` of this continuous filter: both inputs held
    /// over the sample (spec section 7). `a_d = exp(a t_s)`, `b_d = (integral_0^t_s exp(a s)
    /// ds) b` from one exponential of the augmented `[[a, b], [0, 0]] t_s`, which stays valid
    /// when `a` is singular; `c` and `d` are unchanged.
    pub fn zoh(&self, t_s: f64) -> Result<StateSpace, DetectError> {
        let (n, augmented) = self.augmented(t_s, 2)?;
        let exp = augmented.exp();
        Ok(StateSpace {
            a: exp.view((0, 0), (n, n)).into_owned(),
            b: exp.view((0, n), (n, 2)).into_owned(),
            c: self.c.clone(),
            d: self.d.clone(),
        })
    }

    /// First-order-hold discretisation at `t_s` of this continuous filter: both inputs taken
    /// as straight lines from one sample to the next ([`Hold::First`]). With `Phi = exp(a
    /// t_s)`, `Gamma` the zero-order hold's input matrix and `Lambda` the integral over the
    /// sample of `exp(a (t_s - s)) (s / t_s) b`, the exact update `xi_{k+1} = Phi xi_k +
    /// (Gamma - Lambda) w_k + Lambda w_{k+1}` needs the next sample's input; in the state
    /// `zeta_k = xi_k - Lambda w_k` it is the causal filter `zeta_{k+1} = Phi zeta_k + (Phi
    /// Lambda + Gamma - Lambda) w_k`, `F_hat_k = c zeta_k + (d + c Lambda) w_k` (Franklin,
    /// Powell and Workman, *Digital Control of Dynamic Systems*, the triangle hold), which this
    /// returns. Its state starts at
    /// `zeta_0 = 0`, that is `xi_0 = Lambda w_0`: at a run's start (the rod at rest, the
    /// command at zero) the sensor noise's share of one sample. `Phi`, `Gamma` and `Lambda`
    /// come from one exponential of `[[a t_s, b t_s, 0], [0, 0, I], [0, 0, 0]]`.
    pub fn foh(&self, t_s: f64) -> Result<StateSpace, DetectError> {
        let (n, mut augmented) = self.augmented(t_s, 4)?;
        augmented
            .view_mut((n, n + 2), (2, 2))
            .copy_from(&DMatrix::identity(2, 2));
        let exp = augmented.exp();
        let phi = exp.view((0, 0), (n, n)).into_owned();
        let gamma = exp.view((0, n), (n, 2)).into_owned();
        let lambda = exp.view((0, n + 2), (n, 2)).into_owned();
        Ok(StateSpace {
            b: &phi * &lambda + gamma - &lambda,
            a: phi,
            d: &self.d + &self.c * &lambda,
            c: self.c.clone(),
        })
    }

    /// This filter checked, its order `n`, and the `(n + extra) x (n + extra)` matrix whose
    /// exponential discretises it: `[[a t_s, b t_s, ...], [0, 0, ...], ...]`, zero elsewhere.
    fn augmented(&self, t_s: f64, extra: usize) -> Result<(usize, DMatrix<f64>), DetectError> {
        self.check()?;
        let t_s = positive("t_s", t_s)?;
        let n = self.order();
        let mut augmented = DMatrix::zeros(n + extra, n + extra);
        augmented
            .view_mut((0, 0), (n, n))
            .copy_from(&(&self.a * t_s));
        augmented
            .view_mut((0, n), (n, 2))
            .copy_from(&(&self.b * t_s));
        Ok((n, augmented))
    }

    /// The discretisation at `t_s` by `hold`: [`StateSpace::zoh`] or [`StateSpace::foh`].
    pub fn discretise(&self, t_s: f64, hold: Hold) -> Result<StateSpace, DetectError> {
        match hold {
            Hold::Zero => self.zoh(t_s),
            Hold::First => self.foh(t_s),
        }
    }

    /// Largest eigenvalue modulus of `a` (0 for a filter without states).
    pub fn spectral_radius(&self) -> Result<f64, DetectError> {
        if self.order() == 0 {
            return Ok(0.0);
        }
        let schur = nalgebra::Schur::try_new(self.a.clone(), f64::EPSILON, 10_000)
            .ok_or(DetectError::Eigenvalues)?;
        Ok(schur
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max))
    }
}

/// A discrete linear detector: `F_hat_k = C xi_k + D (y_k, u_k)`, then
/// `xi_{k+1} = A xi_k + B (y_k, u_k)`, from `xi_0 = 0`.
///
/// The sums run in a fixed order, term by term from zero (`C` then `D`; each row of `A`
/// then of `B`), which the lanes repeat so that both give the same bits.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearDetector {
    order: usize,
    a: [[f64; MAX_STATES]; MAX_STATES],
    b: [[f64; 2]; MAX_STATES],
    c: [f64; MAX_STATES],
    d: [f64; 2],
    state: [f64; MAX_STATES],
}

impl LinearDetector {
    /// The detector of a discrete filter, refused when its matrices do not fit
    /// ([`StateSpace::check`]) or when it is not stable (spectral radius of `a` at or above 1).
    pub fn new(discrete: &StateSpace) -> Result<Self, DetectError> {
        discrete.check()?;
        let spectral_radius = discrete.spectral_radius()?;
        if spectral_radius.is_nan() || spectral_radius >= 1.0 {
            return Err(DetectError::Unstable { spectral_radius });
        }
        let n = discrete.order();
        let mut detector = Self {
            order: n,
            a: [[0.0; MAX_STATES]; MAX_STATES],
            b: [[0.0; 2]; MAX_STATES],
            c: [0.0; MAX_STATES],
            d: [discrete.d[(0, 0)], discrete.d[(0, 1)]],
            state: [0.0; MAX_STATES],
        };
        for r in 0..n {
            for j in 0..n {
                detector.a[r][j] = discrete.a[(r, j)];
            }
            detector.b[r] = [discrete.b[(r, 0)], discrete.b[(r, 1)]];
            detector.c[r] = discrete.c[(0, r)];
        }
        Ok(detector)
    }

    /// The detector of a continuous filter discretised by zero-order hold at `t_s`.
    pub fn continuous(filter: &StateSpace, t_s: f64) -> Result<Self, DetectError> {
        Self::new(&filter.zoh(t_s)?)
    }

    /// The detector of a continuous filter discretised at `t_s` by `hold`.
    pub fn held(filter: &StateSpace, t_s: f64, hold: Hold) -> Result<Self, DetectError> {
        Self::new(&filter.discretise(t_s, hold)?)
    }

    /// The filter's state dimension.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// `A` by rows; entries past [`Self::order`] are zero.
    #[must_use]
    pub fn a(&self) -> &[[f64; MAX_STATES]; MAX_STATES] {
        &self.a
    }

    /// `B` by rows (`y` column, `u` column); rows past [`Self::order`] are zero.
    #[must_use]
    pub fn b(&self) -> &[[f64; 2]; MAX_STATES] {
        &self.b
    }

    /// `C`; entries past [`Self::order`] are zero.
    #[must_use]
    pub fn c(&self) -> &[f64; MAX_STATES] {
        &self.c
    }

    /// `D` (`y`, `u`).
    #[must_use]
    pub fn d(&self) -> [f64; 2] {
        self.d
    }

    /// The state `xi_k` the next update starts from.
    #[must_use]
    pub fn state(&self) -> &[f64; MAX_STATES] {
        &self.state
    }

    /// The filter's matrices as a [`StateSpace`].
    #[must_use]
    pub fn state_space(&self) -> StateSpace {
        let n = self.order;
        StateSpace {
            a: DMatrix::from_fn(n, n, |r, j| self.a[r][j]),
            b: DMatrix::from_fn(n, 2, |r, j| self.b[r][j]),
            c: DMatrix::from_fn(1, n, |_, j| self.c[j]),
            d: DMatrix::from_row_slice(1, 2, &self.d),
        }
    }

    /// How much white noise on the measurement the estimate carries: the root sum of squares
    /// of the impulse response from `y` to `F_hat`, `sqrt(D_y^2 + sum_k (C A^k B_y)^2)`, in
    /// N per m. Sensor noise of standard deviation `sigma_y` (white at the samples) gives the
    /// estimate a standard deviation of `sigma_y` times this. The sum runs until its terms
    /// stop mattering (the filter is stable, so they decay geometrically).
    #[must_use]
    pub fn noise_gain(&self) -> f64 {
        let n = self.order;
        let mut sum = self.d[0] * self.d[0];
        let mut x: [f64; MAX_STATES] = std::array::from_fn(|r| self.b[r][0]);
        for k in 0..1_000_000 {
            let h: f64 = (0..n).map(|j| self.c[j] * x[j]).sum();
            sum += h * h;
            let size: f64 = x[..n].iter().map(|v| v * v).sum();
            if k > 10 * n
                && size.sqrt() * self.c[..n].iter().map(|c| c.abs()).sum::<f64>()
                    < 1e-9 * sum.sqrt()
            {
                break;
            }
            x = std::array::from_fn(|r| (0..n).map(|j| self.a[r][j] * x[j]).sum());
        }
        sum.sqrt()
    }

    /// The filter's frequency response from `(y, u)` to `F_hat` at `w` rad/s, for a filter
    /// sampled every `t_s` seconds: `C (z I - A)^-1 B + D` at `z = e^(j w t_s)` (N/m for
    /// each input). `None` where `z` is a pole (never for a stable filter).
    #[must_use]
    pub fn response(&self, w: f64, t_s: f64) -> Option<[nalgebra::Complex<f64>; 2]> {
        let z = nalgebra::Complex::new(0.0, w * t_s).exp();
        crate::transfer::response_at(&self.state_space(), z)
    }

    /// Returns to the initial state `xi = 0`.
    pub fn reset(&mut self) {
        self.state = [0.0; MAX_STATES];
    }
}

impl Detector for LinearDetector {
    // Index loops, written as the lanes write theirs, so that both sum in the same order.
    #[allow(clippy::needless_range_loop)]
    #[inline]
    fn update(&mut self, y: f64, u: f64) -> f64 {
        let n = self.order;
        let xi = &self.state;
        let mut load = 0.0;
        for j in 0..n {
            load += self.c[j] * xi[j];
        }
        load += self.d[0] * y;
        load += self.d[1] * u;
        let mut next = [0.0; MAX_STATES];
        for (r, next) in next.iter_mut().enumerate().take(n) {
            let mut sum = 0.0;
            for j in 0..n {
                sum += self.a[r][j] * xi[j];
            }
            sum += self.b[r][0] * y;
            sum += self.b[r][1] * u;
            *next = sum;
        }
        self.state = next;
        load
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    fn first_order(pole: f64) -> StateSpace {
        // xi' = -p xi + p (y - u), F = xi.
        StateSpace {
            a: DMatrix::from_element(1, 1, -pole),
            b: DMatrix::from_row_slice(1, 2, &[pole, -pole]),
            c: DMatrix::from_element(1, 1, 1.0),
            d: DMatrix::zeros(1, 2),
        }
    }

    #[test]
    fn zoh_of_a_first_order_filter_is_its_exact_discretisation() {
        let (pole, t_s) = (20.0, 1e-3);
        let d = first_order(pole).zoh(t_s).unwrap();
        let a = (-pole * t_s).exp();
        assert!((d.a[(0, 0)] - a).abs() < 1e-15);
        assert!((d.b[(0, 0)] - (1.0 - a)).abs() < 1e-15);
        assert!((d.b[(0, 1)] + (1.0 - a)).abs() < 1e-15);
    }

    #[test]
    fn update_reports_before_the_sample_enters_and_follows_the_recursion() {
        let mut detector = LinearDetector::continuous(&first_order(20.0), 1e-3).unwrap();
        let a = (-20.0f64 * 1e-3).exp();
        assert!(detector.update(1.0, 0.0).abs() < f64::MIN_POSITIVE);
        let mut expected = 1.0 - a;
        for _ in 0..100 {
            let load = detector.update(1.0, 0.0);
            assert!((load - expected).abs() < 1e-14, "{load} vs {expected}");
            expected = a * expected + (1.0 - a);
        }
        detector.reset();
        assert!(detector.update(1.0, 0.0).abs() < f64::MIN_POSITIVE);
    }

    #[test]
    fn refuses_filters_that_do_not_fit_or_are_not_stable() {
        let good = first_order(20.0).zoh(1e-3).unwrap();
        let mut wide_b = good.clone();
        wide_b.b = DMatrix::zeros(1, 3);
        assert!(matches!(
            LinearDetector::new(&wide_b),
            Err(DetectError::Shape {
                name: "b",
                cols: 2,
                got_cols: 3,
                ..
            })
        ));
        let mut nan = good.clone();
        nan.c[(0, 0)] = f64::NAN;
        assert!(matches!(
            LinearDetector::new(&nan),
            Err(DetectError::NonFinite { name: "c" })
        ));
        let mut unstable = good.clone();
        unstable.a[(0, 0)] = 1.0;
        assert!(matches!(
            LinearDetector::new(&unstable),
            Err(DetectError::Unstable { spectral_radius }) if (spectral_radius - 1.0).abs() < 1e-15
        ));
        let big = StateSpace {
            a: DMatrix::zeros(9, 9),
            b: DMatrix::zeros(9, 2),
            c: DMatrix::zeros(1, 9),
            d: DMatrix::zeros(1, 2),
        };
        assert!(matches!(
            LinearDetector::new(&big),
            Err(DetectError::TooManyStates { order: 9, max: 8 })
        ));
        // Complex poles outside the unit circle, although every entry of a is below 1.
        let rotation = StateSpace {
            a: DMatrix::from_row_slice(2, 2, &[0.8, -0.8, 0.8, 0.8]),
            b: DMatrix::zeros(2, 2),
            c: DMatrix::zeros(1, 2),
            d: DMatrix::zeros(1, 2),
        };
        assert!(matches!(
            LinearDetector::new(&rotation),
            Err(DetectError::Unstable { spectral_radius }) if (spectral_radius - 0.8 * 2f64.sqrt()).abs() < 1e-12
        ));
    }

    #[test]
    fn noise_gain_of_a_first_order_filter_is_its_closed_form() {
        // h_0 = 0, h_k = (1 - a) a^(k-1): sum of squares (1 - a)^2 / (1 - a^2) = (1 - a) / (1 + a).
        let detector = LinearDetector::continuous(&first_order(20.0), 1e-3).unwrap();
        let a = (-20.0f64 * 1e-3).exp();
        let want = ((1.0 - a) / (1.0 + a)).sqrt();
        assert!(
            (detector.noise_gain() / want - 1.0).abs() < 1e-8,
            "{}",
            detector.noise_gain()
        );
        // A direct term adds in quadrature.
        let mut direct = first_order(20.0).zoh(1e-3).unwrap();
        direct.d[(0, 0)] = 0.5;
        let with_d = LinearDetector::new(&direct).unwrap().noise_gain();
        assert!((with_d - (want * want + 0.25).sqrt()).abs() < 1e-8);
    }

    #[test]
    fn round_trips_through_state_space() {
        let detector = LinearDetector::continuous(&first_order(20.0), 1e-3).unwrap();
        assert_eq!(
            LinearDetector::new(&detector.state_space()).unwrap(),
            detector
        );
    }

    /// A second-order filter with both inputs and a direct term, lightly damped: its output
    /// moves within a sample, so a half-sample lag shows.
    fn resonant() -> StateSpace {
        StateSpace {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -900.0, -12.0]),
            b: DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 900.0, -450.0]),
            c: DMatrix::from_row_slice(1, 2, &[2.0, 0.01]),
            d: DMatrix::from_row_slice(1, 2, &[0.5, -0.25]),
        }
    }

    /// The continuous filter's output at the samples under inputs `w(t)` (from `xi(0) = 0`),
    /// by classical RK4 at 2 000 steps a sample: the reference, independent of any hold.
    fn continuous_output(
        f: &StateSpace,
        w: impl Fn(f64) -> [f64; 2],
        t_s: f64,
        n: usize,
    ) -> Vec<f64> {
        let rate = |xi: &DVector<f64>, t: f64| {
            let w = w(t);
            &f.a * xi + &f.b * DVector::from_column_slice(&w)
        };
        let steps = 2_000;
        let h = t_s / steps as f64;
        let mut xi = DVector::zeros(f.order());
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let t_k = k as f64 * t_s;
            let w_k = w(t_k);
            out.push((&f.c * &xi)[0] + f.d[(0, 0)] * w_k[0] + f.d[(0, 1)] * w_k[1]);
            for j in 0..steps {
                let t = t_k + j as f64 * h;
                let k1 = rate(&xi, t);
                let k2 = rate(&(&xi + &k1 * (h / 2.0)), t + h / 2.0);
                let k3 = rate(&(&xi + &k2 * (h / 2.0)), t + h / 2.0);
                let k4 = rate(&(&xi + &k3 * h), t + h);
                xi += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            }
        }
        out
    }

    fn outputs(
        f: &StateSpace,
        w: impl Fn(f64) -> [f64; 2],
        t_s: f64,
        n: usize,
        hold: Hold,
    ) -> Vec<f64> {
        let mut detector = LinearDetector::held(f, t_s, hold).unwrap();
        (0..n)
            .map(|k| {
                let [y, u] = w(k as f64 * t_s);
                detector.update(y, u)
            })
            .collect()
    }

    fn worst(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_first_order_hold_is_exact_for_inputs_linear_over_each_sample() {
        // Ramps from zero that change slope at sample instants (so linear over every sample),
        // as a prefiltered command is nearly: the first-order hold follows the continuous
        // filter to rounding and the RK4 reference's error; the zero-order hold lags.
        let t_s = 1e-3;
        let n = 400;
        let w = |t: f64| {
            let knee = 0.1;
            let u = if t < knee {
                3.0 * t
            } else {
                3.0 * knee - 2.0 * (t - knee)
            };
            [0.5 * t, u]
        };
        let f = resonant();
        let reference = continuous_output(&f, w, t_s, n);
        let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let foh = worst(&outputs(&f, w, t_s, n, Hold::First), &reference);
        let zoh = worst(&outputs(&f, w, t_s, n, Hold::Zero), &reference);
        assert!(
            foh < 1e-12 * scale,
            "first-order hold off by {foh} of {scale}"
        );
        assert!(
            zoh > 1e-4 * scale,
            "zero-order hold off by only {zoh} of {scale}"
        );
    }

    #[test]
    fn on_a_smooth_input_the_first_order_holds_error_falls_with_the_square_of_the_sample() {
        // A sine of the inputs: the first-order hold's error is second order in T_s, the
        // zero-order hold's first order (the half-sample lag).
        let f = resonant();
        let w = |t: f64| [(20.0 * t).sin(), 0.5 * (13.0 * t).sin()];
        let errors = |t_s: f64, hold| {
            let n = (0.3 / t_s).round() as usize;
            let reference = continuous_output(&f, w, t_s, n);
            worst(&outputs(&f, w, t_s, n, hold), &reference)
        };
        let (foh_1, foh_2) = (errors(2e-3, Hold::First), errors(1e-3, Hold::First));
        let (zoh_1, zoh_2) = (errors(2e-3, Hold::Zero), errors(1e-3, Hold::Zero));
        let foh_order = (foh_1 / foh_2).log2();
        let zoh_order = (zoh_1 / zoh_2).log2();
        assert!(
            (1.8..2.2).contains(&foh_order),
            "first-order hold: order {foh_order}"
        );
        assert!(
            (0.8..1.2).contains(&zoh_order),
            "zero-order hold: order {zoh_order}"
        );
        assert!(foh_2 < 0.1 * zoh_2, "{foh_2} against {zoh_2}");
    }

    #[test]
    fn both_holds_keep_the_static_gain() {
        let f = resonant();
        for hold in [Hold::Zero, Hold::First] {
            let mut detector = LinearDetector::held(&f, 1e-3, hold).unwrap();
            let mut last = f64::NAN;
            for _ in 0..5_000 {
                last = detector.update(0.2, -0.1);
            }
            // xi = -a^-1 b w: x1 = (900 * 0.2 - 450 * -0.1) / 900 = 0.25, x2 = 0.
            let expected = 2.0 * 0.25 + 0.5 * 0.2 - 0.25 * -0.1;
            assert!(
                (last - expected).abs() < 1e-12,
                "{hold:?}: {last} vs {expected}"
            );
        }
        assert_eq!(Hold::from_name("foh"), Some(Hold::First));
        assert_eq!(Hold::from_name("zoh"), Some(Hold::Zero));
        assert_eq!(Hold::from_name("FOH"), None);
    }
}
