//! Rare-event estimation of false-alarm probabilities, far below what plain Monte Carlo
//! sees: importance sampling over a campaign's randomised quantities with a proposal adapted
//! by the cross-entropy method.
//!
//! - [`ce`]: the estimator, generic over the score (the method, its interval and why it was
//!   chosen are in its docs); validated on problems with closed-form answers.
//! - [`space`]: each continuous quantity of a campaign as a function of a standard normal.
//! - [`eha`]: the harness's event, a fault-free run's false alarm at (detector, `gamma`,
//!   `n_c`), and its score.
//!
//! A crate of its own because it sits above the campaign (it builds scenarios) but below the
//! results folder (which writes its tables), and because the estimator is generic over the
//! score and tested apart from the EHA.
//!
//! ```
//! use eha_rare::ce::{Settings, cross_entropy};
//! use statrs::distribution::{ContinuousCDF, Normal};
//!
//! // P(Z_1 + Z_2 > 6) = 1 - Phi(6 / sqrt 2), about 1.1e-5.
//! let settings = Settings { runs_per_level: 500, final_runs: 500, seed: 1, ..Settings::default() };
//! let out = cross_entropy(&settings, 2, 6.0, &|draws| {
//!     draws.iter().map(|d| (d.z[0] + d.z[1], ())).collect()
//! })?;
//! let truth = Normal::standard().sf(6.0 / 2f64.sqrt());
//! assert!((out.estimate.p / truth - 1.0).abs() < 0.2);
//! assert!(out.total_runs() < 5_000, "plain Monte Carlo would need millions");
//! # Ok::<(), eha_rare::RareError>(())
//! ```

pub mod ce;
pub mod eha;
pub mod space;

/// What can go wrong, with what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum RareError {
    #[error("{0}")]
    Settings(String),
    #[error("unknown detector `{name}`: this campaign has {known}")]
    UnknownDetector { name: String, known: String },
    #[error(
        "{campaign}: the fault mix gives no weight to `none`, so the campaign has no \
         fault-free runs to estimate a false-alarm probability over"
    )]
    NoFaultFreeRuns { campaign: String },
    #[error(
        "level {stage}: fewer than rho = {rho} of the runs score above the score floor, so no \
         level can be set; lower --score-floor"
    )]
    NoSpread { stage: u32, rho: f64 },
    #[error(
        "{levels} adaptive levels reached a score of {reached}, not the target {gamma}; the \
         event may be out of the proposal family's reach, or needs more levels or runs"
    )]
    NotReached {
        levels: u32,
        reached: f64,
        gamma: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_cross_threads() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<RareError>();
    }
}
