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
//! A crate of its own because it brings the statistics dependency (`statrs`) that nothing
//! else needs, and because it sits above the campaign (it builds scenarios) but below the
//! results folder (which writes its tables).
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

/// The 95 % Clopper-Pearson interval of a binomial proportion, `k` successes in `n` trials:
/// the Beta quantiles `B(0.025; k, n - k + 1)` and `B(0.975; k + 1, n - k)` (0 and 1 at the
/// ends). Conservative: its coverage is at least 95 % for every `p`.
pub fn clopper_pearson95(k: u64, n: u64) -> (f64, f64) {
    use statrs::distribution::{Beta, ContinuousCDF};
    assert!(k <= n && n > 0, "{k} of {n}");
    let (k, n) = (k as f64, n as f64);
    let lo = if k == 0.0 {
        0.0
    } else {
        Beta::new(k, n - k + 1.0)
            .expect("positive shapes")
            .inverse_cdf(0.025)
    };
    let hi = if k == n {
        1.0
    } else {
        Beta::new(k + 1.0, n - k)
            .expect("positive shapes")
            .inverse_cdf(0.975)
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clopper_pearson_meets_its_closed_forms() {
        // Zero successes: the upper end solves (1 - p)^n = 0.025; all successes: p^n = 0.025.
        for n in [1u64, 10, 1000, 100_000] {
            let (lo, hi) = clopper_pearson95(0, n);
            let exact = 1.0 - 0.025f64.powf(1.0 / n as f64);
            assert_eq!(lo, 0.0);
            assert!((hi / exact - 1.0).abs() < 1e-8, "{n}: {hi} vs {exact}");
            let (lo, hi) = clopper_pearson95(n, n);
            assert!((lo / 0.025f64.powf(1.0 / n as f64) - 1.0).abs() < 1e-8);
            assert_eq!(hi, 1.0);
        }
        // In between, the ends are where the binomial tails are 2.5 %: P(X >= k | lo) and
        // P(X <= k | hi), summed here term by term.
        let cdf = |k: u64, n: u64, p: f64| {
            let mut term = (1.0 - p).powf(n as f64);
            let mut sum = term;
            for i in 0..k {
                term *= (n - i) as f64 / (i + 1) as f64 * p / (1.0 - p);
                sum += term;
            }
            sum
        };
        for (k, n) in [(17u64, 10_000u64), (1, 50), (300, 1000)] {
            let (lo, hi) = clopper_pearson95(k, n);
            assert!(
                (1.0 - cdf(k - 1, n, lo) - 0.025).abs() < 1e-9,
                "{k}/{n}: {lo}"
            );
            assert!((cdf(k, n, hi) - 0.025).abs() < 1e-9, "{k}/{n}: {hi}");
        }
    }

    #[test]
    fn errors_cross_threads() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<RareError>();
    }
}
