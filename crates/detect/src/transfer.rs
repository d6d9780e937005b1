//! Polynomials and single-input single-output transfer functions, as much as the full-order
//! generator's design needs (module `full_order`).
//!
//! Everything works in a scaled frequency `sigma = s / scale` (the generator takes
//! `scale = w_f`): the full plant's poles run from 10 to 3 850 rad/s, and in `s` the
//! coefficients of its characteristic polynomial span 1 to 4e10, while in `sigma` near the
//! band `sigma ~ 1` they stay within six decades. The state-space model is also balanced by
//! a diagonal similarity in powers of two (exact in floating point) before its eigenvalues
//! and Markov parameters are taken: the full plant's `A` mixes metres, pascals and radians
//! per second, entries from 1 to 1e11, and an eigenvalue solver's error is relative to the
//! largest entry.

use nalgebra::{Complex, DMatrix, DVector, RowDVector, Schur};

use crate::error::DetectError;

/// A real polynomial, coefficients in ascending powers (`p[i]` multiplies `sigma^i`).
pub(crate) type Poly = Vec<f64>;

/// Leading coefficients of a numerator smaller than this, relative to the rounding bound of
/// their computation, are zero: structural zeros (a chain of integrators) come out exactly
/// zero, and a coefficient this small next to its terms would put a zero beyond `1e10`
/// times the band, where it only adds a pole of `G^dagger` nothing can use.
pub(crate) const NEGLIGIBLE: f64 = 1e-10;

/// Iterations of the Schur decomposition before giving up (nalgebra's default is unbounded).
const SCHUR_ITERATIONS: usize = 10_000;

/// The product `p q`.
pub(crate) fn mul(p: &[f64], q: &[f64]) -> Poly {
    let mut out = vec![0.0; p.len() + q.len() - 1];
    for (i, a) in p.iter().enumerate() {
        for (j, b) in q.iter().enumerate() {
            out[i + j] += a * b;
        }
    }
    out
}

/// `(sigma + 1)^rho`, from the binomial coefficients (exact integers).
pub(crate) fn lag_power(rho: usize) -> Poly {
    let mut p = vec![1.0];
    for _ in 0..rho {
        p = mul(&p, &[1.0, 1.0]);
    }
    p
}

/// The monic polynomial with these roots (a set closed under conjugation), expanded in
/// complex arithmetic; the imaginary parts left by rounding are dropped.
fn from_roots(roots: &[Complex<f64>]) -> Poly {
    let mut p = vec![Complex::new(1.0, 0.0)];
    for &root in roots {
        let mut next = vec![Complex::new(0.0, 0.0); p.len() + 1];
        for (i, &c) in p.iter().enumerate() {
            next[i + 1] += c;
            next[i] -= c * root;
        }
        p = next;
    }
    p.iter().map(|c| c.re).collect()
}

/// Eigenvalues of a square matrix, balanced first.
fn eigenvalues(mut a: DMatrix<f64>) -> Result<Vec<Complex<f64>>, DetectError> {
    if a.nrows() == 0 {
        return Ok(Vec::new());
    }
    balance(&mut a, None);
    let schur =
        Schur::try_new(a, f64::EPSILON, SCHUR_ITERATIONS).ok_or(DetectError::Eigenvalues)?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// The roots of `p` (trailing zero coefficients already removed), as the eigenvalues of its
/// companion matrix.
pub(crate) fn roots(p: &[f64]) -> Result<Vec<Complex<f64>>, DetectError> {
    let degree = p.len().saturating_sub(1);
    let lead = p[degree];
    let companion = DMatrix::from_fn(degree, degree, |r, j| {
        if r == 0 {
            -p[degree - 1 - j] / lead
        } else if j + 1 == r {
            1.0
        } else {
            0.0
        }
    });
    eigenvalues(companion)
}

/// Balances `a` in place by a diagonal similarity `T^-1 a T` with powers of two on the
/// diagonal (Parlett and Reinsch, as LAPACK's `gebal` without permutations), so that each
/// state's row and column have comparable norms; applies the same `T` to `(b, c)` when given,
/// which leaves the transfer function `c (sI - a)^-1 b` unchanged.
pub(crate) fn balance(
    a: &mut DMatrix<f64>,
    mut io: Option<(&mut DVector<f64>, &mut RowDVector<f64>)>,
) {
    let n = a.nrows();
    loop {
        let mut done = true;
        for i in 0..n {
            let (mut col, mut row) = (0.0, 0.0);
            for j in (0..n).filter(|&j| j != i) {
                col += a[(j, i)].abs();
                row += a[(i, j)].abs();
            }
            if col == 0.0 || row == 0.0 {
                continue;
            }
            let sum = col + row;
            let mut f = 1.0;
            while col < row / 2.0 {
                f *= 2.0;
                col *= 4.0;
            }
            while col > row * 2.0 {
                f /= 2.0;
                col /= 4.0;
            }
            if (col + row) / f < 0.95 * sum {
                done = false;
                a.row_mut(i).scale_mut(1.0 / f);
                a.column_mut(i).scale_mut(f);
                if let Some((b, c)) = io.as_mut() {
                    b[i] /= f;
                    c[i] *= f;
                }
            }
        }
        if done {
            return;
        }
    }
}

/// The transfer function `c (sI - a)^-1 b + d` as `(numerator, denominator)` in
/// `sigma = s / scale`, the denominator monic of the model's order, the numerator with its
/// leading zeros removed (empty when the transfer function is zero).
///
/// The denominator is the characteristic polynomial, expanded from the eigenvalues of the
/// balanced `a / scale`; the numerator comes from the Markov parameters `h_i = c a^(i-1) b`
/// (`den(sigma) (G(sigma) - d)` has coefficients `b_(n-k) = sum_(j<k) den_(n-j) h_(k-j)`), so
/// a coefficient that structure makes zero is computed as zero, and one that is zero but for
/// rounding is found by comparing it with the rounding bound of its terms ([`NEGLIGIBLE`]).
pub(crate) fn transfer_function(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &RowDVector<f64>,
    d: f64,
    scale: f64,
) -> Result<(Poly, Poly), DetectError> {
    let n = a.nrows();
    let (mut a, mut b, mut c) = (a / scale, b / scale, c.clone());
    balance(&mut a, Some((&mut b, &mut c)));
    let den = from_roots(&eigenvalues(a.clone())?);

    // Markov parameters and the bound |c| |a|^(i-1) |b| of their rounding.
    let (abs_a, abs_c) = (a.abs(), c.abs());
    let (mut v, mut bound) = (b.clone(), b.abs());
    let (mut h, mut h_bound) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for _ in 0..n {
        h.push(c.dot(&v.transpose()));
        h_bound.push(abs_c.dot(&bound.transpose()));
        v = &a * v;
        bound = &abs_a * bound;
    }
    let mut num = vec![0.0; n + 1];
    for k in 1..=n {
        let (mut sum, mut magnitude) = (h[k - 1], h_bound[k - 1]);
        for j in 1..k {
            sum += den[n - j] * h[k - j - 1];
            magnitude += den[n - j].abs() * h_bound[k - j - 1];
        }
        num[n - k] = if sum.abs() <= NEGLIGIBLE * magnitude {
            0.0
        } else {
            sum
        };
    }
    for (coefficient, den) in num.iter_mut().zip(&den) {
        *coefficient += d * den;
    }
    while num.last() == Some(&0.0) {
        num.pop();
    }
    Ok((num, den))
}

/// The frequency response of a two-input filter at `s = jw`, both columns
/// `c (jw I - a)^-1 b + d`, by a complex solve; `None` where `jw I - a` is singular.
pub(crate) fn response(filter: &crate::StateSpace, w: f64) -> Option<[Complex<f64>; 2]> {
    response_at(filter, Complex::new(0.0, w))
}

/// The filter's transfer functions `C (s I - A)^-1 B + D` from `(y, u)` at the point `s`
/// (`j w` for a continuous filter, `e^(j w T_s)` for a discrete one); `None` where `s I - A`
/// is singular.
pub(crate) fn response_at(
    filter: &crate::StateSpace,
    s: Complex<f64>,
) -> Option<[Complex<f64>; 2]> {
    let n = filter.order();
    let shifted = DMatrix::from_fn(n, n, |r, j| {
        let diagonal = if r == j { s } else { Complex::new(0.0, 0.0) };
        diagonal - filter.a[(r, j)]
    });
    let b = filter.b.map(|v| Complex::new(v, 0.0));
    let x = if n == 0 { b } else { shifted.lu().solve(&b)? };
    let c = filter.c.map(|v| Complex::new(v, 0.0));
    let through = c * x;
    Some([
        through[(0, 0)] + filter.d[(0, 0)],
        through[(0, 1)] + filter.d[(0, 1)],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_helpers() {
        assert_eq!(lag_power(3), vec![1.0, 3.0, 3.0, 1.0]);
        assert_eq!(mul(&[1.0, 2.0], &[3.0, 0.0, 1.0]), vec![3.0, 6.0, 1.0, 2.0]);
        let p = from_roots(&[
            Complex::new(-1.0, 2.0),
            Complex::new(-1.0, -2.0),
            Complex::new(-3.0, 0.0),
        ]);
        // (s^2 + 2 s + 5)(s + 3) = s^3 + 5 s^2 + 11 s + 15.
        for (got, want) in p.iter().zip([15.0, 11.0, 5.0, 1.0]) {
            assert!((got - want).abs() < 1e-13, "{p:?}");
        }
        let mut r = roots(&[15.0, 11.0, 5.0, 1.0]).unwrap();
        r.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        assert!((r[0] - Complex::new(-3.0, 0.0)).norm() < 1e-12, "{r:?}");
        assert!((r[1] - Complex::new(-1.0, -2.0)).norm() < 1e-12, "{r:?}");
    }

    #[test]
    fn balancing_keeps_the_transfer_function_and_evens_the_norms() {
        // A chain with entries from 1e-6 to 1e8.
        let a0 = DMatrix::from_row_slice(3, 3, &[-1.0, 1e8, 0.0, 0.0, -2.0, 1e-6, -5.0, 0.0, -3.0]);
        let (b0, c0) = (
            DVector::from_column_slice(&[0.0, 0.0, 7.0]),
            RowDVector::from_row_slice(&[1.0, 0.0, 0.0]),
        );
        let (mut a, mut b, mut c) = (a0.clone(), b0.clone(), c0.clone());
        balance(&mut a, Some((&mut b, &mut c)));
        assert!(a.abs().max() < 1e3, "{a}");
        let s = Complex::new(0.0, 1.5);
        let g = |a: &DMatrix<f64>, b: &DVector<f64>, c: &RowDVector<f64>| {
            let m = DMatrix::from_fn(3, 3, |r, j| {
                Complex::new(0.0, if r == j { s.im } else { 0.0 }) - a[(r, j)]
            });
            let x = m.lu().solve(&b.map(|v| Complex::new(v, 0.0))).unwrap();
            (c.map(|v| Complex::new(v, 0.0)) * x)[(0, 0)]
        };
        let (before, after) = (g(&a0, &b0, &c0), g(&a, &b, &c));
        assert!((before - after).norm() < 1e-12 * before.norm());
    }

    #[test]
    fn transfer_function_of_known_models() {
        // 2 / ((s + 1)(s + 4)) at scale 2: in sigma, 0.5 / ((sigma + 0.5)(sigma + 2)).
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -5.0]);
        let b = DVector::from_column_slice(&[0.0, 2.0]);
        let c = RowDVector::from_row_slice(&[1.0, 0.0]);
        let (num, den) = transfer_function(&a, &b, &c, 0.0, 2.0).unwrap();
        assert_eq!(num.len(), 1, "relative degree 2: {num:?}");
        assert!((num[0] - 0.5).abs() < 1e-15);
        for (got, want) in den.iter().zip([1.0, 2.5, 1.0]) {
            assert!((got - want).abs() < 1e-14, "{den:?}");
        }
        // With a zero: (s + 3) / ((s + 1)(s + 4)) + 0.5, scale 1.
        let c = RowDVector::from_row_slice(&[1.5, 0.5]);
        let (num, den) = transfer_function(&a, &b, &c, 0.5, 1.0).unwrap();
        // (s + 3) + 0.5 (s^2 + 5 s + 4) = 0.5 s^2 + 3.5 s + 5.
        for (got, want) in num.iter().zip([5.0, 3.5, 0.5]) {
            assert!((got - want).abs() < 1e-13, "{num:?}");
        }
        assert_eq!(den.len(), 3);
    }
}
