//! The paper's full-order residual generators (eq. 10; spec section 7): `r = M G^dagger y -
//! M u`, `F_hat = -k r`, designed on a dynamic model `G` of the loop from `x_r` to `x`.
//!
//! On the model, `y = G (u + d)` for an input disturbance `d`, so `r = M d` exactly: the
//! residual is the disturbance seen through the low-pass `M(s) = (w_f / (s + w_f))^rho`, with
//! none of the tracking lag a static model (`G(0) = 1`, the first-order generator) reads as
//! load. `rho` at least the relative degree of `G` makes `M G^dagger` proper; `G^dagger` must
//! be stable, so `G` must have no zeros in the closed right half-plane.
//!
//! The filter from `(y, u)` to `r` has the common denominator `N(s) (s + w_f)^rho / lead`
//! (`N` the numerator of `G`): order `rho` plus the number of zeros of `G`, minimal when `G`
//! is (its poles are the zeros of `G` and `-w_f`, and no zero of `G` is a pole of it). It is
//! realised in observer canonical form in the scaled time `w_f t`, where the coefficients of
//! `(sigma + 1)^rho` are binomials and those of `G`'s polynomials stay within a few decades
//! (module `transfer`), then scaled back and discretised by zero-order hold.

use nalgebra::{Complex, DMatrix, DVector, RowDVector};

use crate::error::{DetectError, positive};
use crate::transfer::{self, NEGLIGIBLE, Poly};
use crate::{DesignModel, Hold, LinearDetector, StateSpace};

/// Settings of a [`FullOrder`] generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullOrderSettings {
    /// Bandwidth `w_f` of `M(s) = (w_f / (s + w_f))^rho`, rad/s. Default 20 (the paper's
    /// `K_f`).
    pub w_f: f64,
    /// Order `rho` of `M`. Default `None`: the relative degree of the design model, at
    /// least 1 (the smallest that makes `M G^dagger` proper). A larger `rho` rolls the
    /// estimate's response to measurement noise off faster, at the cost of delay.
    pub rho: Option<usize>,
}

impl Default for FullOrderSettings {
    fn default() -> Self {
        Self {
            w_f: 20.0,
            rho: None,
        }
    }
}

/// Points of the frequency grid of [`DesignNorms`]: log-spaced from `1e-4 w_f` to `w_f`,
/// 400 per decade.
pub const NORM_GRID_POINTS: usize = 1601;

/// A single-input single-output design model `G(s) = c (sI - a)^-1 b + d` of the closed loop
/// from the reference `x_r` to the rod position `x` (m/m).
#[derive(Clone, Debug, PartialEq)]
pub struct SisoModel {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c: RowDVector<f64>,
    d: f64,
}

impl SisoModel {
    /// The model `(a, b, c, d)`, refused when the shapes do not fit (`a` square, `b` and `c`
    /// of its order) or an entry is not finite.
    pub fn new(
        a: DMatrix<f64>,
        b: DVector<f64>,
        c: RowDVector<f64>,
        d: f64,
    ) -> Result<Self, DetectError> {
        let n = a.nrows();
        for (name, rows, cols, got) in [
            ("a", n, n, a.shape()),
            ("b", n, 1, b.shape()),
            ("c", 1, n, c.shape()),
        ] {
            if got != (rows, cols) {
                return Err(DetectError::Shape {
                    name,
                    rows,
                    cols,
                    got_rows: got.0,
                    got_cols: got.1,
                    order: n,
                });
            }
        }
        for (name, finite) in [
            ("a", a.iter().all(|v| v.is_finite())),
            ("b", b.iter().all(|v| v.is_finite())),
            ("c", c.iter().all(|v| v.is_finite())),
            ("d", d.is_finite()),
        ] {
            if !finite {
                return Err(DetectError::NonFinite { name });
            }
        }
        Ok(Self { a, b, c, d })
    }

    /// `G(s) = 1`, the static model of the first-order generator (paper eq. 11).
    #[must_use]
    pub fn static_unit() -> Self {
        Self {
            a: DMatrix::zeros(0, 0),
            b: DVector::zeros(0),
            c: RowDVector::zeros(0),
            d: 1.0,
        }
    }

    /// The reduced loop `G_r(s) = k / (M s^2 + c s + k)` (paper eq. 18), state `(x, x')`.
    #[must_use]
    pub fn reduced(design: &DesignModel) -> Self {
        let (stiffness, damping) = (design.stiffness / design.mass, design.damping / design.mass);
        Self {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -stiffness, -damping]),
            b: DVector::from_column_slice(&[0.0, stiffness]),
            c: RowDVector::from_row_slice(&[1.0, 0.0]),
            d: 0.0,
        }
    }

    /// The model's state dimension.
    #[must_use]
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }

    pub fn b(&self) -> &DVector<f64> {
        &self.b
    }

    pub fn c(&self) -> &RowDVector<f64> {
        &self.c
    }

    pub fn d(&self) -> f64 {
        self.d
    }

    /// `G(jw)`, by a complex solve of `(jw I - a) z = b` (no polynomials); `None` at a pole.
    #[must_use]
    pub fn response(&self, w: f64) -> Option<Complex<f64>> {
        let filter = StateSpace {
            a: self.a.clone(),
            b: DMatrix::from_fn(self.order(), 2, |r, _| self.b[r]),
            c: DMatrix::from_row_slice(1, self.order(), self.c.as_slice()),
            d: DMatrix::from_row_slice(1, 2, &[self.d, self.d]),
        };
        transfer::response(&filter, w).map(|[g, _]| g)
    }
}

impl DesignModel {
    /// The reduced loop as a [`SisoModel`] ([`SisoModel::reduced`]).
    #[must_use]
    pub fn siso(&self) -> SisoModel {
        SisoModel::reduced(self)
    }
}

/// The paper's check of a generator designed on a reduced model against the one designed on
/// the full model (the reference), over the band `0 < w < w_f`, on [`NORM_GRID_POINTS`]
/// log-spaced frequencies from `1e-4 w_f` to `w_f` (both differences vanish as `w -> 0`,
/// where every design has unit gain).
///
/// Both are dimensionless. `F_hat = -k (M G^dagger y - M u)`, so for a sinusoid of amplitude
/// `U` (m) in `u` at a frequency in the band, the two generators' estimates differ by at
/// most `k U m`, and for a sinusoid of amplitude `Y` in `y` by at most `k Y m_g_dagger`
/// (N). The reference against itself gives 0 for both.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignNorms {
    /// `sup |M(jw) - M_ref(jw)|`: how differently the two respond to the command `u`.
    pub m: f64,
    /// `sup |M G^dagger(jw) - M_ref G_ref^dagger(jw)|`: how differently they respond to the
    /// measured position `y`.
    pub m_g_dagger: f64,
}

/// A full-order residual generator (paper eq. 10) on a design model, continuous and
/// discretised by zero-order hold.
///
/// ```
/// use eha_detect::{DesignModel, Detector, FullOrder, FullOrderSettings};
///
/// let design = DesignModel { mass: 100.0, damping: 26_914.0, stiffness: 265_570.0 };
/// let settings = FullOrderSettings::default();
/// let generator = FullOrder::new(&design.siso(), design.stiffness, settings, 1e-3, None)?;
/// assert_eq!((generator.rho(), generator.detector().order()), (2, 2));
///
/// // The rod rests 2 mm short of a 10 mm command: a load of 0.002 k = 531 N holds it back.
/// let mut detector = generator.detector().clone();
/// let mut load = 0.0;
/// for _ in 0..2_000 {
///     load = detector.update(0.008, 0.010);
/// }
/// assert!((load - 0.002 * design.stiffness).abs() < 1e-6 * load);
/// # Ok::<(), eha_detect::DetectError>(())
/// ```
#[derive(Clone, Debug)]
pub struct FullOrder {
    continuous: StateSpace,
    detector: LinearDetector,
    rho: usize,
    relative_degree: usize,
    w_f: f64,
    static_gain: f64,
    zeros: Vec<Complex<f64>>,
    norms: Option<DesignNorms>,
}

impl FullOrder {
    /// The generator on `model`, estimating `F_hat = -k r` with `k = stiffness` (N/m, the
    /// design stiffness, [`DesignModel::stiffness`], the same for every design), sampled
    /// every `t_s` seconds. With a `reference` model (the full plant's linearisation) it
    /// also reports [`DesignNorms`] against the generator designed on it with the same `w_f`
    /// and that model's default `rho`.
    ///
    /// A model whose static gain is not 1 is normalised (`G / G(0)`, reported by
    /// [`FullOrder::static_gain`]).
    ///
    /// # Errors
    ///
    /// A non-positive `stiffness`, `w_f` or `t_s`; a model with a zero in the closed right
    /// half-plane ([`DetectError::UnstableZero`]); a static gain that cannot be normalised
    /// (zero, infinite: [`DetectError::StaticGain`]); a `rho` below the relative degree or
    /// below 1 ([`DetectError::RhoTooSmall`]); a filter of more than [`crate::MAX_STATES`]
    /// states.
    pub fn new(
        model: &SisoModel,
        stiffness: f64,
        settings: FullOrderSettings,
        t_s: f64,
        reference: Option<&SisoModel>,
    ) -> Result<Self, DetectError> {
        let stiffness = positive("stiffness", stiffness)?;
        let w_f = positive("w_f", settings.w_f)?;
        let design = Design::new(model, w_f, settings.rho)?;
        let continuous = design.realise(stiffness, w_f);
        let detector = LinearDetector::continuous(&continuous, t_s)?;
        let norms = match reference {
            Some(reference) => {
                let other = Design::new(reference, w_f, None)?.realise(stiffness, w_f);
                Some(norms(&continuous, &other, stiffness, w_f)?)
            }
            None => None,
        };
        Ok(Self {
            continuous,
            detector,
            rho: design.rho,
            relative_degree: design.relative_degree,
            w_f,
            static_gain: design.static_gain,
            zeros: design.zeros,
            norms,
        })
    }

    /// The discrete filter, by zero-order hold at `t_s`, at its initial state: clone it for
    /// each run.
    #[must_use]
    pub fn detector(&self) -> &LinearDetector {
        &self.detector
    }

    /// The continuous filter from `(y, u)` to `F_hat`.
    #[must_use]
    pub fn continuous(&self) -> &StateSpace {
        &self.continuous
    }

    /// The discrete filter at `t_s` by `hold` ([`FullOrder::detector`] is the zero-order
    /// hold's at the `t_s` it was built for).
    pub fn detector_held(&self, t_s: f64, hold: Hold) -> Result<LinearDetector, DetectError> {
        LinearDetector::held(&self.continuous, t_s, hold)
    }

    /// The two norms against the reference design, when one was given.
    #[must_use]
    pub fn norms(&self) -> Option<DesignNorms> {
        self.norms
    }

    /// The order `rho` of `M`.
    #[must_use]
    pub fn rho(&self) -> usize {
        self.rho
    }

    /// The design model's relative degree.
    #[must_use]
    pub fn relative_degree(&self) -> usize {
        self.relative_degree
    }

    /// `w_f`, rad/s.
    #[must_use]
    pub fn w_f(&self) -> f64 {
        self.w_f
    }

    /// The design model's static gain `G(0)` before normalisation.
    #[must_use]
    pub fn static_gain(&self) -> f64 {
        self.static_gain
    }

    /// The continuous filter's poles, rad/s: `-w_f` (`rho` times) and the zeros of `G`.
    /// The discrete filter's are `exp(p t_s)`.
    #[must_use]
    pub fn poles(&self) -> Vec<Complex<f64>> {
        let mut poles = vec![Complex::new(-self.w_f, 0.0); self.rho];
        poles.extend(&self.zeros);
        poles
    }

    /// The continuous filter's frequency response at `s = jw`: `(y, u)` columns, that is
    /// `-k M G^dagger(jw)` and `k M(jw)`, N/m.
    #[must_use]
    pub fn response(&self, w: f64) -> [Complex<f64>; 2] {
        transfer::response(&self.continuous, w).expect("the filter's poles are off the axis")
    }
}

/// A generator's transfer functions from `(y, u)` to `r`, in `sigma = s / w_f`: common monic
/// denominator `den`, numerators `num_y`, `num_u`.
struct Design {
    den: Poly,
    num_y: Poly,
    num_u: Poly,
    rho: usize,
    relative_degree: usize,
    static_gain: f64,
    /// Zeros of `G`, rad/s.
    zeros: Vec<Complex<f64>>,
}

impl Design {
    fn new(model: &SisoModel, w_f: f64, rho: Option<usize>) -> Result<Self, DetectError> {
        let (num, den) = transfer::transfer_function(&model.a, &model.b, &model.c, model.d, w_f)?;
        if num.is_empty() {
            return Err(DetectError::StaticGain { gain: 0.0 });
        }
        let zeros: Vec<Complex<f64>> = transfer::roots(&num)?
            .into_iter()
            .map(|z| z * w_f)
            .collect();
        if let Some(zero) = zeros.iter().find(|z| z.re >= 0.0 || z.re.is_nan()) {
            return Err(DetectError::UnstableZero {
                re: zero.re,
                im: zero.im,
            });
        }
        // A pole or a zero within NEGLIGIBLE of s = 0 (relative to the band, sigma ~ 1): the
        // static gain is infinite or zero for all a filter can tell.
        let size = |p: &[f64]| p.iter().map(|c| c.abs()).sum::<f64>();
        if den[0].abs() <= NEGLIGIBLE * size(&den) {
            return Err(DetectError::StaticGain {
                gain: f64::INFINITY,
            });
        }
        if num[0].abs() <= NEGLIGIBLE * size(&num) {
            return Err(DetectError::StaticGain {
                gain: num[0] / den[0],
            });
        }
        let static_gain = num[0] / den[0];
        let relative_degree = den.len() - num.len();
        let least = relative_degree.max(1);
        let rho = rho.unwrap_or(least);
        if rho < least {
            return Err(DetectError::RhoTooSmall {
                rho,
                relative_degree,
            });
        }
        // G normalised to unit gain is G_n = num / (g den), g = G(0). Over the common
        // denominator num (sigma + 1)^rho / lead (monic):
        // M G_n^dagger = (g den / lead) / that, and M = (num / lead) / that.
        let lead = num[num.len() - 1];
        let monic: Poly = num.iter().map(|c| c / lead).collect();
        Ok(Self {
            den: transfer::mul(&monic, &transfer::lag_power(rho)),
            num_y: den.iter().map(|c| c * static_gain / lead).collect(),
            num_u: monic.iter().map(|c| -c).collect(),
            rho,
            relative_degree,
            static_gain,
            zeros,
        })
    }

    /// The filter from `(y, u)` to `F_hat = -k r` in observer canonical form: state 1 is
    /// `r` less its direct term, `sigma xi_i = -q_(q-i) xi_1 + xi_(i+1) + beta_(q-i) w`,
    /// realised in `sigma` and scaled back to `s = w_f sigma` (`a` and `b` times `w_f`).
    /// For `G = 1` this is the first-order generator's `r' = w_f (y - u - r)`.
    fn realise(&self, stiffness: f64, w_f: f64) -> StateSpace {
        let q = self.den.len() - 1;
        let direct = |num: &[f64]| num.get(q).copied().unwrap_or(0.0);
        let (d_y, d_u) = (direct(&self.num_y), direct(&self.num_u));
        // The strictly proper remainders num - d den.
        let rest =
            |num: &[f64], d: f64, i: usize| num.get(i).copied().unwrap_or(0.0) - d * self.den[i];
        let a = DMatrix::from_fn(q, q, |r, j| {
            if j == 0 {
                -self.den[q - 1 - r] * w_f
            } else if j == r + 1 {
                w_f
            } else {
                0.0
            }
        });
        let b = DMatrix::from_fn(q, 2, |r, j| {
            let i = q - 1 - r;
            w_f * if j == 0 {
                rest(&self.num_y, d_y, i)
            } else {
                rest(&self.num_u, d_u, i)
            }
        });
        let c = DMatrix::from_fn(1, q, |_, j| if j == 0 { -stiffness } else { 0.0 });
        let d = DMatrix::from_row_slice(1, 2, &[-stiffness * d_y, -stiffness * d_u]);
        StateSpace { a, b, c, d }
    }
}

/// [`DesignNorms`] of the filter `ours` against `reference` (both to `F_hat`, the same `k`).
fn norms(
    ours: &StateSpace,
    reference: &StateSpace,
    stiffness: f64,
    w_f: f64,
) -> Result<DesignNorms, DetectError> {
    norms_of(
        |w| transfer::response(ours, w),
        |w| transfer::response(reference, w),
        stiffness,
        w_f,
    )
}

/// [`DesignNorms`] of any two discrete detectors sampled every `t_s` seconds, each read as
/// a generator `r = -F_hat / k` (so `M = H_u / k` and `M G^dagger = -H_y / k`): the same
/// grid and norms as [`FullOrder::norms`], on the responses at `z = e^(j w t_s)`. This is
/// how a detector that is not a [`FullOrder`] design (the PI observer, a user's filter) is
/// compared with the full-linearisation design; both sides carry the same hold, so for a
/// full-order design it is close to the continuous norms (within `w_f t_s`).
///
/// # Errors
///
/// [`DetectError::Singular`] if a response has a pole on the unit circle.
pub fn discrete_norms(
    ours: &LinearDetector,
    reference: &LinearDetector,
    stiffness: f64,
    w_f: f64,
    t_s: f64,
) -> Result<DesignNorms, DetectError> {
    norms_of(
        |w| ours.response(w, t_s),
        |w| reference.response(w, t_s),
        stiffness,
        w_f,
    )
}

fn norms_of(
    ours: impl Fn(f64) -> Option<[Complex<f64>; 2]>,
    reference: impl Fn(f64) -> Option<[Complex<f64>; 2]>,
    stiffness: f64,
    w_f: f64,
) -> Result<DesignNorms, DetectError> {
    let mut norms = DesignNorms {
        m: 0.0,
        m_g_dagger: 0.0,
    };
    let decades = 4.0;
    for i in 0..NORM_GRID_POINTS {
        let w = w_f * 10f64.powf(decades * (i as f64 / (NORM_GRID_POINTS - 1) as f64 - 1.0));
        let singular = DetectError::Singular {
            context: "the frequency response of a generator",
        };
        let [y, u] = ours(w).ok_or(singular.clone())?;
        let [y_ref, u_ref] = reference(w).ok_or(singular)?;
        norms.m = norms.m.max(((u - u_ref) / stiffness).norm());
        norms.m_g_dagger = norms.m_g_dagger.max(((y - y_ref) / stiffness).norm());
    }
    Ok(norms)
}

#[cfg(test)]
#[path = "full_order_tests.rs"]
mod tests;
