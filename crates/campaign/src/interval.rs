//! Confidence intervals for probabilities estimated from run counts: Wilson score intervals
//! for the summary, Clopper-Pearson intervals for the stopping rules.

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

/// Clopper-Pearson ("exact") interval for `k` events in `n` trials at two-sided confidence
/// `confidence`: `(estimate, low, high)`, each end with `(1 - confidence) / 2` in its tail.
/// The ends are Beta quantiles (statrs, relative accuracy about 1e-8): `low` of
/// `Beta(k, n - k + 1)`, `high` of `Beta(k + 1, n - k)`; at `k = 0` the upper end is the
/// closed form that solves `(1 - p)^n = (1 - confidence) / 2` (and at `k = n` the lower end
/// solves `p^n` = the same), exact to rounding.
/// It covers at least `confidence` for every true probability (conservative), which is what a
/// claim from zero events needs. `None` when `n = 0`.
pub fn clopper_pearson(k: u64, n: u64, confidence: f64) -> Option<(f64, f64, f64)> {
    use statrs::distribution::{Beta, ContinuousCDF};
    if n == 0 {
        return None;
    }
    assert!(k <= n, "{k} events in {n} trials");
    assert!(
        confidence > 0.0 && confidence < 1.0,
        "confidence {confidence} is not in (0, 1)"
    );
    let tail = (1.0 - confidence) / 2.0;
    let (kf, nf) = (k as f64, n as f64);
    let beta = |a: f64, b: f64| Beta::new(a, b).expect("positive shapes");
    let lo = match k {
        0 => 0.0,
        _ if k == n => (tail.ln() / nf).exp(),
        _ => beta(kf, nf - kf + 1.0).inverse_cdf(tail),
    };
    let hi = match k {
        _ if k == n => 1.0,
        0 => -(tail.ln() / nf).exp_m1(),
        _ => beta(kf + 1.0, nf - kf).inverse_cdf(1.0 - tail),
    };
    Some((kf / nf, lo, hi))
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

    /// `P(X <= k)` for `X ~ Binomial(n, p)`, summed term by term (independent of statrs).
    fn binomial_cdf(k: u64, n: u64, p: f64) -> f64 {
        let mut term = (1.0 - p).powf(n as f64);
        let mut sum = term;
        for i in 0..k {
            term *= (n - i) as f64 / (i + 1) as f64 * p / (1.0 - p);
            sum += term;
        }
        sum
    }

    #[test]
    fn clopper_pearson_meets_its_closed_forms_and_binomial_tails() {
        use statrs::distribution::{Beta, ContinuousCDF};
        // Bonferroni-corrected levels as the stopping rules use them, and plain 95 %.
        for confidence in [0.95, 1.0 - 0.05 / 7.0, 1.0 - 0.05 / 20.0] {
            let tail = (1.0 - confidence) / 2.0;
            for n in [1u64, 10, 1000, 100_000] {
                // Zero events: the upper end solves (1 - p)^n = tail, and is the quantile of
                // Beta(1, n) the general case would take; all events: p^n = tail.
                let nf = n as f64;
                let (p, lo, hi) = clopper_pearson(0, n, confidence).unwrap();
                assert_eq!((p, lo), (0.0, 0.0));
                let solved = (nf * (-hi).ln_1p()).exp();
                assert!(
                    (solved / tail - 1.0).abs() < 1e-12,
                    "{n}: (1 - {hi})^n = {solved}"
                );
                let quantile = Beta::new(1.0, nf).unwrap().inverse_cdf(1.0 - tail);
                assert!(
                    (hi / quantile - 1.0).abs() < 1e-7,
                    "{n}: {hi} vs {quantile}"
                );
                let (_, lo, hi) = clopper_pearson(n, n, confidence).unwrap();
                // `lo` near 1: the n-th power multiplies its rounding by n.
                assert!((lo.powf(nf) / tail - 1.0).abs() < 1e-9, "{n}: {lo}");
                assert_eq!(hi, 1.0);
            }
            // In between, each end is where its binomial tail is `tail`:
            // P(X >= k | lo) = tail and P(X <= k | hi) = tail.
            for (k, n) in [(1u64, 10u64), (3, 1000), (50, 200), (9, 10)] {
                let (p, lo, hi) = clopper_pearson(k, n, confidence).unwrap();
                assert!(lo < p && p < hi, "{k}/{n}: {lo} {p} {hi}");
                let upper_tail = 1.0 - binomial_cdf(k - 1, n, lo);
                let lower_tail = binomial_cdf(k, n, hi);
                assert!(
                    (upper_tail / tail - 1.0).abs() < 1e-6,
                    "{k}/{n}: {upper_tail}"
                );
                assert!(
                    (lower_tail / tail - 1.0).abs() < 1e-6,
                    "{k}/{n}: {lower_tail}"
                );
            }
        }
        assert_eq!(clopper_pearson(0, 0, 0.95), None);
    }

    #[test]
    fn clopper_pearson_widens_with_confidence_and_narrows_with_runs() {
        for (k, n) in [(0u64, 100u64), (2, 100), (40, 100)] {
            let (_, lo, hi) = clopper_pearson(k, n, 0.95).unwrap();
            let (_, lo8, hi8) = clopper_pearson(k, n, 1.0 - 0.05 / 8.0).unwrap();
            assert!(
                lo8 <= lo && hi8 > hi,
                "{k}/{n}: [{lo8}, {hi8}] vs [{lo}, {hi}]"
            );
            let (_, lo10, hi10) = clopper_pearson(10 * k, 10 * n, 0.95).unwrap();
            assert!(hi10 - lo10 < hi - lo, "{k}/{n}");
        }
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

    /// A stopping rule's intervals (Clopper-Pearson at `1 - 0.05 / J`, `J >= 2` planned
    /// looks) contain Wilson's 95 % interval of the same counts, which `tune` relies on to say
    /// that its answers on a stopped campaign are at or above the fixed-count ones (README,
    /// `tune`): every count up to 200 runs, and a sample up to 10 000. With one planned look
    /// they need not: Clopper-Pearson's 95 % upper bound of 0 in 46 is a hair below Wilson's.
    #[test]
    fn a_stopping_rules_intervals_contain_wilsons() {
        let counts = (1..=200u64).chain([500, 1000, 2000, 5000, 10_000]);
        for n in counts {
            let ks: Vec<u64> = if n <= 200 {
                (0..=n).collect()
            } else {
                (0..=200)
                    .chain((n / 10..=n).step_by((n / 50) as usize))
                    .collect()
            };
            for looks in [2u32, 3, 5, 8] {
                let confidence = 1.0 - 0.05 / f64::from(looks);
                for &k in &ks {
                    let (_, lo, hi) = clopper_pearson(k, n, confidence).unwrap();
                    let (_, w_lo, w_hi) = wilson95(k, n).unwrap();
                    assert!(
                        lo <= w_lo && hi >= w_hi,
                        "{k} in {n}, {looks} looks: [{lo}, {hi}] against [{w_lo}, {w_hi}]"
                    );
                }
            }
        }
        let (one_look, wilson) = (
            clopper_pearson(0, 46, 0.95).unwrap(),
            wilson95(0, 46).unwrap(),
        );
        assert!(one_look.2 < wilson.2, "{one_look:?} {wilson:?}");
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
