//! Confidence intervals for probabilities estimated from run counts.

/// Two-sided 95 % normal quantile.
const Z95: f64 = 1.959_963_984_540_054;

/// Wilson score interval at 95 % for `k` successes in `n` trials: `(estimate, low, high)`.
/// Unlike the normal approximation it stays inside [0, 1] and is not degenerate at k = 0,
/// which is where false-alarm probabilities live. `None` when `n = 0`.
pub fn wilson95(k: u64, n: u64) -> Option<(f64, f64, f64)> {
    if n == 0 {
        return None;
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z95 * Z95;
    let denom = 1.0 + z2 / n;
    let center = (p + z2 / (2.0 * n)) / denom;
    let half = Z95 / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    Some((p, (center - half).max(0.0), (center + half).min(1.0)))
}

/// Runs needed for zero events to show, by the upper end of the 95 % Wilson interval, that
/// the probability is at most `p`: zero in `n` runs bound it by `z^2 / (n + z^2)`.
pub fn runs_to_show_zero(p: f64) -> f64 {
    (Z95 * Z95 * (1.0 - p) / p).ceil()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_published_wilson_intervals() {
        // Reference values: Newcombe (1998), Statistics in Medicine 17, table I (method 3).
        let (p, lo, hi) = wilson95(81, 263).unwrap();
        assert!((p - 0.3080).abs() < 1e-4);
        assert!(
            (lo - 0.2553).abs() < 1e-4 && (hi - 0.3662).abs() < 1e-4,
            "{lo} {hi}"
        );
        let (_, lo, hi) = wilson95(0, 20).unwrap();
        assert!(lo == 0.0 && (hi - 0.1611).abs() < 1e-4, "{lo} {hi}");
        let (_, lo, hi) = wilson95(1, 29).unwrap();
        assert!(
            (lo - 0.0061).abs() < 1e-4 && (hi - 0.1718).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson95(0, 0), None);
    }

    #[test]
    fn runs_to_show_zero_is_where_the_upper_bound_meets_the_target() {
        let n = runs_to_show_zero(1e-3);
        assert_eq!(n, 3838.0);
        assert!(wilson95(0, n as u64).unwrap().2 <= 1e-3);
        assert!(wilson95(0, n as u64 - 1).unwrap().2 > 1e-3);
    }

    #[test]
    fn interval_shrinks_with_more_runs_and_contains_the_estimate() {
        let (_, lo1, hi1) = wilson95(5, 100).unwrap();
        let (p, lo2, hi2) = wilson95(50, 1000).unwrap();
        assert!(hi2 - lo2 < hi1 - lo1);
        assert!(lo2 < p && p < hi2);
    }
}
