//! The crate's error type.

/// Why a detector could not be built.
///
/// Every variant says which quantity was at fault, so a campaign can report the field of the
/// file that produced it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    /// A parameter that must be strictly positive (and finite) was not.
    #[error("{name} must be positive and finite, got {value}")]
    NonPositive {
        /// Name of the parameter, as in the spec (`k_f`, `t_s`, `r_y`, `mass`, ...).
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A parameter that must be non-negative (and finite) was not.
    #[error("{name} must be non-negative and finite, got {value}")]
    Negative {
        /// Name of the parameter (`q_x`, `q_v`, `damping`, ...).
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A matrix handed to the Riccati solver has a NaN or infinite entry.
    #[error("{name} has a non-finite entry")]
    NonFinite {
        /// Which argument (`phi`, `c`, `q`).
        name: &'static str,
    },
    /// A matrix that must be a covariance is not symmetric positive semi-definite.
    #[error("{name} is not a covariance (symmetric positive semi-definite)")]
    NotCovariance {
        /// Which argument (`q`).
        name: &'static str,
    },
    /// The Riccati solver stopped without an accurate solution.
    #[error(
        "discrete Riccati equation did not converge after {iterations} iterations \
         (relative residual {residual:e})"
    )]
    RiccatiNotConverged {
        /// Doubling iterations performed.
        iterations: usize,
        /// Relative residual `||P - F(P)|| / ||P||` of the last iterate (may be NaN).
        residual: f64,
    },
    /// The Riccati solution does not make the filter's error dynamics stable, so the gain would
    /// not track: typically a mode on the unit circle that no process noise reaches.
    #[error(
        "Riccati solution is not stabilising: spectral radius of the error dynamics is \
         {spectral_radius}"
    )]
    NotStabilising {
        /// Largest eigenvalue modulus of `Phi (I - L C)`; must be below 1.
        spectral_radius: f64,
    },
    /// A matrix that has to be inverted was singular.
    #[error("singular matrix while computing {context}")]
    Singular {
        /// What was being computed.
        context: &'static str,
    },
    /// The eigenvalue iteration for the error dynamics did not converge.
    #[error("eigenvalues of the error dynamics did not converge")]
    Eigenvalues,
    /// A matrix of a linear detector has the wrong shape for the others.
    #[error(
        "{name} must be {rows} x {cols} (the filter has {order} states), got {got_rows} x {got_cols}"
    )]
    Shape {
        /// Which matrix (`a`, `b`, `c`, `d`).
        name: &'static str,
        /// The shape it must have.
        rows: usize,
        cols: usize,
        /// The shape it has.
        got_rows: usize,
        got_cols: usize,
        /// The filter's state dimension, read off `a`.
        order: usize,
    },
    /// A linear detector has more states than the kernel holds.
    #[error("the filter has {order} states, more than the {max} a detector may have")]
    TooManyStates {
        /// The filter's state dimension.
        order: usize,
        /// [`crate::MAX_STATES`].
        max: usize,
    },
    /// A discrete filter that is not asymptotically stable: its estimate would not forget its
    /// initial state, or would grow without bound.
    #[error(
        "the filter is not stable: the spectral radius of its discrete a is {spectral_radius} (must be below 1)"
    )]
    Unstable {
        /// Largest eigenvalue modulus of the discrete `A`.
        spectral_radius: f64,
    },
    /// A full-order generator's design model has a zero in the closed right half-plane: its
    /// inverse `G^dagger`, hence the generator, would be unstable.
    #[error(
        "the design model has a zero at {re} {im:+}j rad/s, not in the open left half-plane: \
         its inverse G^dagger, and the generator, would be unstable"
    )]
    UnstableZero {
        /// Real part of the zero, rad/s.
        re: f64,
        /// Imaginary part of the zero, rad/s.
        im: f64,
    },
    /// A full-order generator's design model has a static gain `G(0)` that cannot be
    /// normalised to 1: zero, or infinite (a pole at `s = 0`).
    #[error(
        "the design model's static gain G(0) is {gain}: it cannot be normalised to 1 \
         (the generator needs a model with a finite, non-zero gain from x_r to x)"
    )]
    StaticGain {
        /// `G(0)`.
        gain: f64,
    },
    /// `rho` below the relative degree of the design model (or below 1): `M G^dagger` would
    /// not be proper.
    #[error(
        "rho = {rho} is below the design model's relative degree {relative_degree} (or below 1): \
         M G^dagger would not be proper"
    )]
    RhoTooSmall {
        /// The order of `M` asked for.
        rho: usize,
        /// The design model's relative degree.
        relative_degree: usize,
    },
}

/// `value`, if it is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, DetectError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DetectError::NonPositive { name, value })
    }
}

/// `value`, if it is finite and non-negative.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, DetectError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(DetectError::Negative { name, value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_crosses_threads() {
        fn assert_send_sync_static<T: Send + Sync + 'static>() {}
        assert_send_sync_static::<DetectError>();
        // Usable as a boxed error from a worker thread.
        let err: Box<dyn std::error::Error + Send + Sync + 'static> =
            Box::new(DetectError::NonPositive {
                name: "t_s",
                value: 0.0,
            });
        let message = std::thread::spawn(move || err.to_string()).join().unwrap();
        assert_eq!(message, "t_s must be positive and finite, got 0");
    }

    #[test]
    fn validators_reject_nan_and_infinity() {
        assert!(positive("x", f64::NAN).is_err());
        assert!(positive("x", f64::INFINITY).is_err());
        assert!(positive("x", 0.0).is_err());
        assert!(positive("x", 1e-300).is_ok());
        assert!(non_negative("x", f64::NAN).is_err());
        assert!(non_negative("x", -0.0).is_ok());
        assert!(non_negative("x", -1e-300).is_err());
    }
}
