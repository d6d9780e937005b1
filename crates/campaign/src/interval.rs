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

/// How a per-run false-alarm probability and a rate per fault-free flight hour convert, and
/// what the conversion assumes, for outputs that state it.
pub const PER_HOUR_ASSUMPTION: &str = "runs are independent slices of flight, and false alarms \
    arrive as a Poisson process of one rate R over fault-free time, so a run with t fault-free \
    hours has P(false alarm) = 1 - exp(-R t); t is the campaign's mean fault-free time per \
    counted run";

/// The per-run false-alarm probability a rate of `per_hour` false alarms per fault-free
/// flight hour allows, for runs of `hours` fault-free hours each ([`PER_HOUR_ASSUMPTION`]):
/// `1 - exp(-R t)`, about `R t` when that is small.
pub fn per_run_from_per_hour(per_hour: f64, hours: f64) -> f64 {
    -(-per_hour * hours).exp_m1()
}

/// The inverse of [`per_run_from_per_hour`]: the rate per fault-free hour a per-run
/// probability `p` stands for, `-ln(1 - p) / t` (infinite at `p = 1`).
pub fn per_hour_from_per_run(p: f64, hours: f64) -> f64 {
    -(-p).ln_1p() / hours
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

    #[test]
    fn per_hour_conversions_meet_their_closed_forms() {
        // A 40 s run is 1/90 h: 1e-5 per hour allows 1 - exp(-1e-5 / 90) per run, about
        // 1.111e-7 (the "about 1e-7 per 40 s run").
        let t = 40.0 / 3600.0;
        let p = per_run_from_per_hour(1e-5, t);
        assert!((p / (1e-5 * t) - 1.0).abs() < 1e-6, "{p}");
        assert!((per_hour_from_per_run(p, t) / 1e-5 - 1.0).abs() < 1e-12);
        // Large rates: exactly 1 - e^-1 for R t = 1, and a probability never above 1.
        assert!((per_run_from_per_hour(90.0, t) - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
        assert!(per_run_from_per_hour(1e9, t) <= 1.0);
        assert_eq!(per_hour_from_per_run(1.0, t), f64::INFINITY);
        assert_eq!(per_hour_from_per_run(0.0, t), 0.0);
    }
}
