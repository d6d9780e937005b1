//! First-order and total Sobol indices by the Saltelli design, on any function of the unit
//! cube.
//!
//! **Design** (Saltelli 2002; Saltelli et al. 2010, "Variance based sensitivity analysis of
//! model output", Comput. Phys. Commun. 181). Two `n x d` matrices `A` and `B` of points of
//! the unit cube, here the first `d` and the next `d` coordinates of the first `n` points of
//! one Owen-scrambled Sobol sequence ([`eha_campaign::qmc`]), and for each factor `i` the
//! matrix `A_B^i`: `A` with its column `i` taken from `B`. `f` is evaluated on all of them:
//! `n (d + 2)` evaluations.
//!
//! **Estimators**, with `V` the variance of `f` over the `2n` rows of `A` and `B`:
//! - first order, `S_i = V_i / V`, `V_i = mean_j f(B)_j (f(A_B^i)_j - f(A)_j)` (Saltelli et
//!   al. 2010, their eq. (b) of table 2), with `f(B)` centred by the mean over `A` and `B`
//!   (as SALib does): the centring leaves the expectation as it is (`f(A_B^i) - f(A)` has
//!   mean zero) and removes the term `mean x (f(A_B^i) - f(A))` whose spread dominates where
//!   the mean is large against the spread (the first-order generator's peak ratio: mean 62,
//!   sd 21 on `robustness.toml`);
//! - total, `ST_i = VT_i / V`, `VT_i = mean_j (f(A)_j - f(A_B^i)_j)^2 / 2` (Jansen 1999, their
//!   eq. (f)), which the same paper recommends for the total index.
//!
//! Both are consistent for independent factors (the indices are defined for independent
//! inputs: a campaign's quantities are drawn independently). `S_i` can come out slightly
//! negative, or the sum of the `S_i` above 1, by sampling error alone.
//!
//! **Intervals**: the bootstrap over the design's rows (Archer, Saltelli & Sobol 1997): the
//! `n` row indices resampled with replacement, each index recomputed from the resampled
//! rows (its `V` too), the 2.5 % and 97.5 % percentiles of the resamples. The resampling
//! treats rows as independent, which they are not under a Sobol design (the design is more
//! even than independent rows): the intervals are then wider than the estimator's real
//! spread, so conservative. The generator is Xoshiro256++ seeded from the caller.

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};

use crate::SensError;

/// A Saltelli design: `n` base rows over `d` factors, from the Sobol sequence of `seed`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Design {
    pub n: usize,
    pub d: usize,
    pub seed: u64,
}

/// Which matrix an evaluation's point comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Matrix {
    A,
    B,
    /// `A_B^i`: `A` with column `i` from `B`.
    AB(usize),
}

impl Matrix {
    pub fn name(self) -> &'static str {
        match self {
            Matrix::A => "A",
            Matrix::B => "B",
            Matrix::AB(_) => "AB",
        }
    }
}

/// A point of the design: its matrix, its row `j`, and its coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub matrix: Matrix,
    pub row: usize,
    pub u: Vec<f64>,
}

/// An estimate with its bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

/// One factor's indices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FactorIndices {
    pub first: Estimate,
    pub total: Estimate,
}

/// The indices of every factor, with the output's mean and variance over `A` and `B`.
#[derive(Clone, Debug, PartialEq)]
pub struct Indices {
    pub mean: f64,
    pub variance: f64,
    /// Base rows used: those whose `d + 2` values are all finite.
    pub rows: usize,
    pub factors: Vec<FactorIndices>,
}

impl Design {
    /// A design of `n` base rows (a power of two, at most 2^16: one scrambled Sobol net) over
    /// `d` factors (at most half the sequence's dimensions).
    pub fn new(n: usize, d: usize, seed: u64) -> Result<Self, SensError> {
        let max_n = eha_campaign::qmc::SEQUENCE_LENGTH as usize;
        if !n.is_power_of_two() || !(4..=max_n).contains(&n) {
            return Err(SensError::Settings(format!(
                "--base {n}: the base sample must be a power of two from 4 to {max_n} (a \
                 complete Sobol net)"
            )));
        }
        if d == 0 || 2 * d > eha_campaign::qmc::DIMENSIONS as usize {
            return Err(SensError::Settings(format!(
                "{d} factors: a Saltelli design needs at least 1 and at most {}",
                eha_campaign::qmc::DIMENSIONS / 2
            )));
        }
        Ok(Self { n, d, seed })
    }

    /// Evaluations the design asks for: `n (d + 2)`.
    pub fn evaluations(&self) -> usize {
        self.n * (self.d + 2)
    }

    /// Every point, in evaluation order: the rows of `A`, of `B`, then of `A_B^1` ... `A_B^d`.
    pub fn points(&self) -> Vec<Point> {
        let coordinate =
            |j: usize, k: usize| eha_campaign::qmc::point(self.seed, j as u64, k as u32);
        let a = |j: usize| (0..self.d).map(|k| coordinate(j, k)).collect::<Vec<_>>();
        let b = |j: usize| {
            (0..self.d)
                .map(|k| coordinate(j, self.d + k))
                .collect::<Vec<_>>()
        };
        let mut points = Vec::with_capacity(self.evaluations());
        points.extend((0..self.n).map(|row| Point {
            matrix: Matrix::A,
            row,
            u: a(row),
        }));
        points.extend((0..self.n).map(|row| Point {
            matrix: Matrix::B,
            row,
            u: b(row),
        }));
        for i in 0..self.d {
            for row in 0..self.n {
                let mut u = a(row);
                u[i] = coordinate(row, self.d + i);
                points.push(Point {
                    matrix: Matrix::AB(i),
                    row,
                    u,
                });
            }
        }
        points
    }

    /// The indices from `values` (one per point of [`Design::points`], in its order), with
    /// `bootstrap` resamples drawn from `seed`. Rows with a value that is not finite are left
    /// out (counted in [`Indices::rows`]).
    pub fn indices(
        &self,
        values: &[f64],
        bootstrap: usize,
        seed: u64,
    ) -> Result<Indices, SensError> {
        assert_eq!(
            values.len(),
            self.evaluations(),
            "one value per point of the design"
        );
        let (n, d) = (self.n, self.d);
        let at = |block: usize, j: usize| values[block * n + j];
        let rows: Vec<usize> = (0..n)
            .filter(|&j| (0..d + 2).all(|block| at(block, j).is_finite()))
            .collect();
        if rows.len() < 2 {
            return Err(SensError::Settings(format!(
                "{} of {n} base rows have finite values: no variance to split",
                rows.len()
            )));
        }
        // Per row: f(A), f(B), f(A_B^i).
        let fa: Vec<f64> = rows.iter().map(|&j| at(0, j)).collect();
        let fb: Vec<f64> = rows.iter().map(|&j| at(1, j)).collect();
        let fab: Vec<Vec<f64>> = (0..d)
            .map(|i| rows.iter().map(|&j| at(2 + i, j)).collect())
            .collect();
        let all: Vec<usize> = (0..rows.len()).collect();
        let point = estimate(&fa, &fb, &fab, &all);
        if point.1.is_nan() || point.1 <= 0.0 {
            return Err(SensError::Settings(format!(
                "the output does not vary over the design (variance {}): every index is 0/0",
                point.1
            )));
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let m = rows.len();
        let mut resampled: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); d];
        let mut pick = vec![0usize; m];
        for _ in 0..bootstrap {
            for p in pick.iter_mut() {
                // Lemire's multiply-shift: uniform on 0..m to within m / 2^64.
                *p = ((u128::from(rng.next_u64()) * m as u128) >> 64) as usize;
            }
            let (_, _, s1, st) = estimate(&fa, &fb, &fab, &pick);
            for i in 0..d {
                resampled[i].0.push(s1[i]);
                resampled[i].1.push(st[i]);
            }
        }
        let interval = |value: f64, xs: &mut Vec<f64>| {
            if xs.is_empty() {
                return Estimate {
                    value,
                    lo: f64::NAN,
                    hi: f64::NAN,
                };
            }
            xs.sort_by(f64::total_cmp);
            Estimate {
                value,
                lo: percentile(xs, 0.025),
                hi: percentile(xs, 0.975),
            }
        };
        let factors = (0..d)
            .map(|i| {
                let (s1, st) = &mut resampled[i];
                FactorIndices {
                    first: interval(point.2[i], s1),
                    total: interval(point.3[i], st),
                }
            })
            .collect();
        Ok(Indices {
            mean: point.0,
            variance: point.1,
            rows: m,
            factors,
        })
    }
}

/// (mean, variance, first-order indices, total indices) over the rows `pick` (indices into
/// the value vectors, repeated in a bootstrap resample).
fn estimate(
    fa: &[f64],
    fb: &[f64],
    fab: &[Vec<f64>],
    pick: &[usize],
) -> (f64, f64, Vec<f64>, Vec<f64>) {
    let m = pick.len() as f64;
    let mean = pick.iter().map(|&j| fa[j] + fb[j]).sum::<f64>() / (2.0 * m);
    let variance = pick
        .iter()
        .map(|&j| (fa[j] - mean).powi(2) + (fb[j] - mean).powi(2))
        .sum::<f64>()
        / (2.0 * m - 1.0);
    let (mut first, mut total) = (Vec::with_capacity(fab.len()), Vec::with_capacity(fab.len()));
    for f in fab {
        let vi = pick
            .iter()
            .map(|&j| (fb[j] - mean) * (f[j] - fa[j]))
            .sum::<f64>()
            / m;
        let vt = pick.iter().map(|&j| (fa[j] - f[j]).powi(2)).sum::<f64>() / (2.0 * m);
        first.push(vi / variance);
        total.push(vt / variance);
    }
    (mean, variance, first, total)
}

/// The `q` quantile of sorted `xs`, linear between order statistics.
fn percentile(xs: &[f64], q: f64) -> f64 {
    let h = q * (xs.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    xs[lo] + (h - lo as f64) * (xs[hi] - xs[lo])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The Ishigami function, `x_i` uniform on `[-pi, pi]`, with its closed-form indices
    /// (Ishigami & Homma 1990; Sobol' & Levitan 1999): `V = a^2/8 + b pi^4/5 + b^2 pi^8/18 +
    /// 1/2`, `V_1 = (1 + b pi^4/5)^2 / 2`, `V_2 = a^2/8`, `V_3 = 0`, `V_13 = 8 b^2 pi^8 / 225`.
    fn ishigami(u: &[f64]) -> f64 {
        let (a, b) = (7.0, 0.1);
        let x: Vec<f64> = u.iter().map(|u| -PI + 2.0 * PI * u).collect();
        x[0].sin() + a * x[1].sin().powi(2) + b * x[2].powi(4) * x[0].sin()
    }

    fn ishigami_indices() -> ([f64; 3], [f64; 3]) {
        let (a, b) = (7.0f64, 0.1f64);
        let v = a * a / 8.0 + b * PI.powi(4) / 5.0 + b * b * PI.powi(8) / 18.0 + 0.5;
        let v1 = 0.5 * (1.0 + b * PI.powi(4) / 5.0).powi(2);
        let v2 = a * a / 8.0;
        let v13 = 8.0 * b * b * PI.powi(8) / 225.0;
        ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
    }

    fn run(design: &Design, f: impl Fn(&[f64]) -> f64) -> Indices {
        let values: Vec<f64> = design.points().iter().map(|p| f(&p.u)).collect();
        design.indices(&values, 500, 1).unwrap()
    }

    #[test]
    fn ishigami_indices_lie_in_their_intervals() {
        let (s1, st) = ishigami_indices();
        // The closed forms: S = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437).
        assert!((s1[0] - 0.3139).abs() < 1e-4 && (st[2] - 0.2437).abs() < 1e-4);
        for seed in [1, 2, 3] {
            let design = Design::new(4096, 3, seed).unwrap();
            let got = run(&design, ishigami);
            assert_eq!(got.rows, 4096);
            for i in 0..3 {
                let (f, t) = (got.factors[i].first, got.factors[i].total);
                assert!(
                    f.lo <= s1[i] && s1[i] <= f.hi,
                    "seed {seed} S_{i}: {f:?} vs {}",
                    s1[i]
                );
                assert!(
                    t.lo <= st[i] && st[i] <= t.hi,
                    "seed {seed} ST_{i}: {t:?} vs {}",
                    st[i]
                );
                // Informative: an interval that took in everything would pass the above.
                assert!(
                    f.hi - f.lo < 0.1 && t.hi - t.lo < 0.1,
                    "seed {seed} {i}: {f:?} {t:?}"
                );
                assert!((f.value - s1[i]).abs() < 0.03 && (t.value - st[i]).abs() < 0.03);
            }
        }
    }

    /// Adding a constant changes no index (the variance is the same, and the first-order
    /// estimator centres its output): without the centring, `S_i` would move by
    /// `1000 mean(f(A_B^i) - f(A)) / V`.
    #[test]
    fn an_offset_changes_no_index() {
        let design = Design::new(512, 3, 4).unwrap();
        let plain = run(&design, ishigami);
        let shifted = run(&design, |u| ishigami(u) + 1000.0);
        for (a, b) in plain.factors.iter().zip(&shifted.factors) {
            assert!((a.first.value - b.first.value).abs() < 1e-6, "{a:?} {b:?}");
            assert!((a.total.value - b.total.value).abs() < 1e-6, "{a:?} {b:?}");
            assert!((a.first.hi - a.first.lo) - (b.first.hi - b.first.lo) < 1e-6);
        }
    }

    /// An additive linear function: `S_i = ST_i = c_i^2 / sum c^2` exactly, and a factor with
    /// no effect has both indices 0 to rounding (its `A_B^i` rows equal `A`'s).
    #[test]
    fn a_linear_function_has_equal_first_and_total_indices() {
        let c = [1.0, 2.0, 0.0, 3.0];
        let f = |u: &[f64]| u.iter().zip(c).map(|(u, c)| c * u).sum::<f64>();
        let got = run(&Design::new(1024, 4, 7).unwrap(), f);
        let sum: f64 = c.iter().map(|c| c * c).sum();
        for (i, (c, factor)) in c.iter().zip(&got.factors).enumerate() {
            let want = c * c / sum;
            let (s, t) = (factor.first, factor.total);
            assert!(
                (s.value - want).abs() < 0.01 && (t.value - want).abs() < 0.01,
                "{i}: {s:?} {t:?}"
            );
        }
        assert_eq!(got.factors[2].total.value, 0.0);
        assert_eq!(got.factors[2].first.value, 0.0);
    }

    #[test]
    fn the_design_swaps_one_column_and_refuses_what_it_cannot_build() {
        let design = Design::new(8, 3, 5).unwrap();
        let points = design.points();
        assert_eq!(points.len(), 8 * 5);
        let (a, b) = (&points[3], &points[8 + 3]);
        let ab1 = &points[16 + 8 + 3];
        assert_eq!(ab1.matrix, Matrix::AB(1));
        assert_eq!((ab1.u[0], ab1.u[1], ab1.u[2]), (a.u[0], b.u[1], a.u[2]));
        assert!(Design::new(1000, 3, 0).is_err(), "not a power of two");
        assert!(Design::new(1 << 17, 3, 0).is_err(), "longer than one net");
        assert!(
            Design::new(8, 200, 0).is_err(),
            "more factors than dimensions"
        );
        let flat = vec![1.0; design.evaluations()];
        assert!(design.indices(&flat, 10, 0).is_err(), "no variance");
    }

    /// Rows with a value that is not finite are left out, and the rest still estimate.
    #[test]
    fn rows_that_are_not_finite_are_left_out() {
        let design = Design::new(1024, 3, 2).unwrap();
        let mut values: Vec<f64> = design.points().iter().map(|p| ishigami(&p.u)).collect();
        values[5] = f64::NEG_INFINITY;
        values[2 * 1024 + 9] = f64::NAN;
        let got = design.indices(&values, 100, 1).unwrap();
        assert_eq!(got.rows, 1022);
    }
}
