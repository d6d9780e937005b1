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
        self.check()?;
        let t_s = positive("t_s", t_s)?;
        let n = self.order();
        let mut augmented = DMatrix::zeros(n + 2, n + 2);
        augmented
            .view_mut((0, 0), (n, n))
            .copy_from(&(&self.a * t_s));
        augmented
            .view_mut((0, n), (n, 2))
            .copy_from(&(&self.b * t_s));
        let exp = augmented.exp();
        Ok(StateSpace {
            a: exp.view((0, 0), (n, n)).into_owned(),
            b: exp.view((0, n), (n, 2)).into_owned(),
            c: self.c.clone(),
            d: self.d.clone(),
        })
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
}
