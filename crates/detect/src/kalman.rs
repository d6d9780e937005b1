//! Discretisation and the steady-state Kalman filter: the linear algebra behind the PI observer.

use nalgebra::{Complex, Matrix3, Matrix4, Matrix5, RowVector3, Schur, Vector3};

use crate::error::{DetectError, positive};

/// Doubling steps before giving up. Each step squares the closed-loop transition, so 64 steps
/// cover error dynamics with a spectral radius as close to 1 as `1 - 1e-18`.
const MAX_ITERATIONS: usize = 64;

/// Relative change of the iterate below which the doubling has converged. The convergence is
/// quadratic, so one further step after this brings the iterate to rounding level.
const STEP_TOLERANCE: f64 = 1e-13;

/// Relative Riccati residual a solution must reach to be returned.
const RESIDUAL_TOLERANCE: f64 = 1e-9;

/// Zero-order-hold discretisation of `z' = A z + b u` over one sample period `t_s`:
/// returns `(Phi, Gamma)` with `Phi = exp(A t_s)` and `Gamma = (integral_0^t_s exp(A s) ds) b`,
/// so that `z_{k+1} = Phi z_k + Gamma u_k` is exact for an input held over the period.
///
/// Both come from one matrix exponential of the augmented `[[A, b], [0, 0]] t_s`, which stays
/// valid when `A` is singular (the PI observer's `A_ext` is).
#[must_use]
pub fn zoh(a: &Matrix3<f64>, b: &Vector3<f64>, t_s: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let mut augmented = Matrix4::zeros();
    augmented.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * t_s));
    augmented.fixed_view_mut::<3, 1>(0, 3).copy_from(&(b * t_s));
    let exp = augmented.exp();
    (
        exp.fixed_view::<3, 3>(0, 0).into_owned(),
        exp.fixed_view::<3, 1>(0, 3).into_owned(),
    )
}

/// The first-order hold's `Lambda` of `z' = A z + b u`, the integral over the period of
/// `exp(A (t_s - s)) (s / t_s) b` ([`crate::StateSpace::foh`]): with `(Phi, Gamma)` of
/// [`zoh`], the update `z_{k+1} = Phi z_k + (Gamma - Lambda) u_k + Lambda u_{k+1}` is exact
/// for an input linear over the period. From one exponential of `[[A t_s, b t_s, 0], [0, 0,
/// 1], [0, 0, 0]]`.
#[must_use]
pub fn foh_lambda(a: &Matrix3<f64>, b: &Vector3<f64>, t_s: f64) -> Vector3<f64> {
    let mut augmented = Matrix5::zeros();
    augmented.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * t_s));
    augmented.fixed_view_mut::<3, 1>(0, 3).copy_from(&(b * t_s));
    augmented[(3, 4)] = 1.0;
    augmented.exp().fixed_view::<3, 1>(0, 4).into_owned()
}

/// Steady-state a-priori covariance `P` of the discrete Kalman filter for
/// `z_{k+1} = Phi z_k + w_k`, `y_k = c z_k + e_k`, `cov(w) = q`, `var(e) = r`:
/// the stabilising solution of
///
/// ```text
/// P = Phi P Phi' - Phi P c' (c P c' + r)^-1 c P Phi' + q
/// ```
///
/// Solved by the structured doubling algorithm (Chu, Fan, Lin 2005), which converges
/// quadratically and needs no inverse of `q` or `Phi`, so a singular `q` (noise on one state
/// only) is fine as long as every unit-circle mode of `Phi` is reached by `q` and every
/// unstable mode is seen by `c`. The result is checked: its Riccati residual must be small and
/// the error dynamics `Phi (I - L c)` stable, otherwise an error is returned rather than a
/// wrong gain.
///
/// # Errors
///
/// A non-positive `r`, a non-finite argument, a `q` that is not a covariance, a solver that
/// does not converge to a small residual, or a solution that is not stabilising.
pub fn solve_dare(
    phi: &Matrix3<f64>,
    c: &RowVector3<f64>,
    q: &Matrix3<f64>,
    r: f64,
) -> Result<Matrix3<f64>, DetectError> {
    positive("r", r)?;
    finite("phi", phi.as_slice())?;
    finite("c", c.as_slice())?;
    finite("q", q.as_slice())?;
    let scale = q.norm();
    let asymmetry = (q - q.transpose()).norm();
    if asymmetry > 1e-12 * scale || q.symmetric_eigenvalues().min() < -1e-12 * scale {
        return Err(DetectError::NotCovariance { name: "q" });
    }

    let mut doubling = Doubling::new(phi, c, q, r);
    let mut iterations = 0;
    loop {
        if iterations == MAX_ITERATIONS {
            return Err(DetectError::RiccatiNotConverged {
                iterations,
                residual: riccati_residual(phi, c, q, r, &doubling.h),
            });
        }
        iterations += 1;
        let change = doubling.step()?;
        if !change.is_finite() {
            return Err(DetectError::RiccatiNotConverged {
                iterations,
                residual: f64::NAN,
            });
        }
        if change <= STEP_TOLERANCE {
            break;
        }
    }
    // The convergence is quadratic: one more step takes the iterate to rounding level.
    doubling.step()?;
    iterations += 1;
    let p = doubling.h;

    let residual = riccati_residual(phi, c, q, r, &p);
    if residual.is_nan() || residual > RESIDUAL_TOLERANCE {
        return Err(DetectError::RiccatiNotConverged {
            iterations,
            residual,
        });
    }
    let gain = filter_gain(c, r, &p);
    let spectral_radius = eigenvalues(&error_dynamics(phi, c, &gain))?
        .iter()
        .map(|lambda| lambda.norm())
        .fold(0.0, f64::max);
    if spectral_radius.is_nan() || spectral_radius >= 1.0 {
        return Err(DetectError::NotStabilising { spectral_radius });
    }
    Ok(p)
}

/// State of the structured doubling algorithm for the control-form equation
/// `X = A' X (I + G X)^-1 A + H`, which is the filter equation with `A = Phi'`,
/// `G = c' r^-1 c`, `H = q`. As the steps go, `A` tends to 0 and `H` to the solution.
struct Doubling {
    a: Matrix3<f64>,
    g: Matrix3<f64>,
    h: Matrix3<f64>,
}

impl Doubling {
    fn new(phi: &Matrix3<f64>, c: &RowVector3<f64>, q: &Matrix3<f64>, r: f64) -> Self {
        Self {
            a: phi.transpose(),
            g: c.transpose() * c / r,
            h: *q,
        }
    }

    /// One doubling step; returns the relative change of `H`.
    fn step(&mut self) -> Result<f64, DetectError> {
        let Self { a, g, h } = *self;
        // I + G H is invertible for symmetric positive semi-definite G and H.
        let lu = (Matrix3::identity() + g * h).lu();
        let singular = || DetectError::Singular {
            context: "the Riccati doubling step",
        };
        let w_inv_a = lu.solve(&a).ok_or_else(singular)?;
        let w_inv_g = lu.solve(&g).ok_or_else(singular)?;
        self.a = a * w_inv_a;
        self.g = symmetrised(g + a * w_inv_g * a.transpose());
        self.h = symmetrised(h + a.transpose() * h * w_inv_a);
        Ok((self.h - h).norm() / self.h.norm().max(f64::MIN_POSITIVE))
    }
}

/// Relative residual `||P - F(P)||_F / ||P||_F` of the filter Riccati equation solved by
/// [`solve_dare`], with `F(P) = Phi P Phi' - Phi P c' (c P c' + r)^-1 c P Phi' + q`
/// (the absolute residual when `P = 0`).
#[must_use]
pub fn riccati_residual(
    phi: &Matrix3<f64>,
    c: &RowVector3<f64>,
    q: &Matrix3<f64>,
    r: f64,
    p: &Matrix3<f64>,
) -> f64 {
    let phi_p_ct = phi * p * c.transpose();
    let innovation_variance = (c * p * c.transpose())[0] + r;
    let next =
        phi * p * phi.transpose() - phi_p_ct * phi_p_ct.transpose() / innovation_variance + q;
    let scale = p.norm();
    let defect = (p - next).norm();
    if scale > 0.0 { defect / scale } else { defect }
}

/// Measurement-update gain `L = P c' (c P c' + r)^-1` of the filter with prior covariance `P`.
pub(crate) fn filter_gain(c: &RowVector3<f64>, r: f64, p: &Matrix3<f64>) -> Vector3<f64> {
    p * c.transpose() / ((c * p * c.transpose())[0] + r)
}

/// Transition of the a-priori estimation error, `e_{k+1} = Phi (I - L c) e_k`.
pub(crate) fn error_dynamics(
    phi: &Matrix3<f64>,
    c: &RowVector3<f64>,
    gain: &Vector3<f64>,
) -> Matrix3<f64> {
    phi * (Matrix3::identity() - gain * c)
}

/// Eigenvalues of a 3x3 real matrix, failing instead of looping if the QR iteration stalls.
pub(crate) fn eigenvalues(m: &Matrix3<f64>) -> Result<[Complex<f64>; 3], DetectError> {
    let schur = Schur::try_new(*m, f64::EPSILON, 1000).ok_or(DetectError::Eigenvalues)?;
    let values = schur.complex_eigenvalues();
    Ok([values[0], values[1], values[2]])
}

fn finite(name: &'static str, values: &[f64]) -> Result<(), DetectError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(DetectError::NonFinite { name })
    }
}

fn symmetrised(m: Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{T_S, paper_design};

    /// A stable, non-normal, fully coupled test system with no special structure.
    fn stable_system() -> (Matrix3<f64>, Vector3<f64>) {
        let a = Matrix3::new(-3.0, 1.0, 0.5, -2.0, -4.0, 1.5, 0.3, -0.7, -1.0) * 100.0;
        (a, Vector3::new(1.0, -2.0, 0.5))
    }

    #[test]
    fn zoh_of_a_diagonal_system_matches_the_scalar_closed_form() {
        let rates = [-250.0, 0.0, 40.0];
        let a = Matrix3::from_diagonal(&Vector3::from(rates));
        let (phi, gamma) = zoh(&a, &Vector3::repeat(1.0), T_S);
        for (i, &rate) in rates.iter().enumerate() {
            let expected_phi = (rate * T_S).exp();
            let expected_gamma = if rate == 0.0 {
                T_S
            } else {
                (rate * T_S).exp_m1() / rate
            };
            assert!((phi[(i, i)] - expected_phi).abs() < 1e-14, "phi[{i}]");
            assert!((gamma[i] - expected_gamma).abs() < 1e-17, "gamma[{i}]");
        }
        assert!((phi - Matrix3::from_diagonal(&phi.diagonal())).norm() < 1e-15);
    }

    #[test]
    fn zoh_determinant_is_exp_of_the_trace() {
        // Jacobi's formula: det(exp(A T)) = exp(trace(A) T).
        let (a, b) = stable_system();
        let (phi, _) = zoh(&a, &b, T_S);
        let expected = (a.trace() * T_S).exp();
        assert!((phi.determinant() / expected - 1.0).abs() < 1e-12);

        let a_ext = paper_design().a_ext();
        let (phi, _) = zoh(&a_ext, &paper_design().b_ext(), T_S);
        let expected = (a_ext.trace() * T_S).exp();
        assert!((phi.determinant() / expected - 1.0).abs() < 1e-12);
    }

    #[test]
    fn zoh_holds_the_static_equilibrium() {
        // For a stable A the equilibrium under a held input is x_ss = -A^-1 b u, and the
        // discrete model must keep it: (I - Phi) x_ss = Gamma u.
        let (a, b) = stable_system();
        let (phi, gamma) = zoh(&a, &b, T_S);
        let x_ss = -a.try_inverse().unwrap() * b;
        let mismatch = (Matrix3::identity() - phi) * x_ss - gamma;
        assert!(mismatch.norm() < 1e-13 * gamma.norm(), "{mismatch}");

        // The observer model is singular but has the equilibria z = (u + d, 0, d).
        let design = paper_design();
        let (phi, gamma) = zoh(&design.a_ext(), &design.b_ext(), T_S);
        let (u, d) = (0.13, -0.02);
        let z = Vector3::new(u + d, 0.0, d);
        let mismatch = (Matrix3::identity() - phi) * z - gamma * u;
        assert!(mismatch.norm() < 1e-13 * (gamma * u).norm(), "{mismatch}");
    }

    #[test]
    fn zoh_gamma_matches_simpson_quadrature() {
        let (a, b) = stable_system();
        let (_, gamma) = zoh(&a, &b, T_S);
        let steps = 200;
        let h = T_S / steps as f64;
        let integrand = |s: f64| (a * s).exp() * b;
        let mut sum = integrand(0.0) + integrand(T_S);
        for i in 1..steps {
            let weight = if i % 2 == 1 { 4.0 } else { 2.0 };
            sum += integrand(i as f64 * h) * weight;
        }
        let simpson = sum * h / 3.0;
        assert!((simpson - gamma).norm() < 1e-10 * gamma.norm());
    }

    #[test]
    fn dare_of_a_scalar_random_walk_matches_the_closed_form() {
        // Scalar random walk observed in noise: P = P - P^2/(P + r) + q gives
        // P = (q + sqrt(q^2 + 4 q r)) / 2. Embedded as a decoupled block, with two
        // stable, noise-free states beside it.
        let (q, r) = (1e-10, 1e-8);
        let phi = Matrix3::from_diagonal(&Vector3::new(1.0, 0.5, -0.3));
        let c = RowVector3::new(1.0, 0.0, 0.0);
        let q_m = Matrix3::from_diagonal(&Vector3::new(q, 0.0, 0.0));
        let p = solve_dare(&phi, &c, &q_m, r).unwrap();
        let expected = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
        assert!((p[(0, 0)] / expected - 1.0).abs() < 1e-12, "{p}");
        assert!((p - Matrix3::from_diagonal(&p.diagonal())).norm() < 1e-14 * expected);
        assert!(p[(1, 1)].abs() < 1e-14 * expected && p[(2, 2)].abs() < 1e-14 * expected);
    }

    #[test]
    fn dare_agrees_with_the_plain_riccati_recursion() {
        // The covariance recursion P <- F(P) from P = 0 converges to the same stabilising
        // solution, slowly (rate about |lambda|^2 of the slowest error pole per step).
        let design = paper_design();
        let (phi, _) = zoh(&design.a_ext(), &design.b_ext(), T_S);
        let c = RowVector3::new(1.0, 0.0, 0.0);
        let q = Matrix3::from_diagonal(&Vector3::new(1e-9, 1e-6, 1e-7)) * T_S;
        let r = 1e-8;
        let mut p = Matrix3::zeros();
        for _ in 0..20_000 {
            let phi_p_ct = phi * p * c.transpose();
            p = phi * p * phi.transpose() - phi_p_ct * phi_p_ct.transpose() / (p[(0, 0)] + r) + q;
        }
        let doubled = solve_dare(&phi, &c, &q, r).unwrap();
        assert!((doubled - p).norm() < 1e-9 * p.norm(), "{doubled} vs {p}");
    }

    #[test]
    fn dare_rejects_an_unreached_unit_circle_mode() {
        // A random walk nobody drives: P = 0 solves the equation but leaves the error
        // dynamics at eigenvalue 1, so no stabilising solution exists.
        let phi = Matrix3::from_diagonal(&Vector3::new(1.0, 0.5, 0.2));
        let c = RowVector3::new(1.0, 1.0, 1.0);
        let q = Matrix3::from_diagonal(&Vector3::new(0.0, 1.0, 1.0));
        let err = solve_dare(&phi, &c, &q, 1.0).unwrap_err();
        assert!(
            matches!(err, DetectError::NotStabilising { spectral_radius } if (spectral_radius - 1.0).abs() < 1e-9)
                || matches!(err, DetectError::RiccatiNotConverged { .. }),
            "{err:?}"
        );
    }

    #[test]
    fn dare_rejects_bad_inputs() {
        let phi = Matrix3::identity();
        let c = RowVector3::new(1.0, 0.0, 0.0);
        let q = Matrix3::identity();
        assert!(matches!(
            solve_dare(&phi, &c, &q, 0.0),
            Err(DetectError::NonPositive { name: "r", .. })
        ));
        let mut bad = q;
        bad[(1, 1)] = f64::NAN;
        assert!(matches!(
            solve_dare(&phi, &c, &bad, 1.0),
            Err(DetectError::NonFinite { name: "q" })
        ));
        let mut indefinite = q;
        indefinite[(2, 2)] = -1e-3;
        assert!(matches!(
            solve_dare(&phi, &c, &indefinite, 1.0),
            Err(DetectError::NotCovariance { name: "q" })
        ));
    }
}
