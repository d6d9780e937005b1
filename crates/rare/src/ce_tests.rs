//! The estimator against closed-form answers.

use super::*;
use crate::space;
use eha_campaign::Dist;
use statrs::distribution::{Continuous, ContinuousCDF, Normal};

/// `P(Z_1 + ... + Z_d >= t) = 1 - Phi(t / sqrt d)`: the level `t` of probability `p`.
fn sum_level(d: usize, p: f64) -> f64 {
    (d as f64).sqrt() * -Normal::standard().inverse_cdf(p)
}

fn sum_score(draws: &[Draw]) -> Vec<(f64, ())> {
    draws.iter().map(|d| (d.z.iter().sum(), ())).collect()
}

const UNIT: Dist = Dist::Uniform { min: 0.0, max: 1.0 };

/// `U_1 U_2` of two uniforms mapped from the standard normals: a non-normal input.
fn product_score(draws: &[Draw]) -> Vec<(f64, ())> {
    draws
        .iter()
        .map(|d| {
            let u: f64 = d.z.iter().map(|&z| space::from_normal(&UNIT, z)).product();
            (u, ())
        })
        .collect()
}

/// `P(U_1 U_2 >= t) = 1 - t + t ln t`.
fn product_p(t: f64) -> f64 {
    1.0 - t + t * t.ln()
}

/// The `t` of `product_p(t) = p`, by bisection (`product_p` falls on (0, 1)).
fn product_level(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if product_p(mid) > p {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

fn settings(n: u64, seed: u64) -> Settings {
    Settings {
        runs_per_level: n,
        final_runs: n,
        seed,
        ..Settings::default()
    }
}

/// The estimate is within 4 standard errors of the truth (a false failure at 6e-5 per check
/// for a normal estimate) and precise enough for that to mean something.
fn check_close(name: &str, e: &Estimate, truth: f64) {
    let (lo, hi) = e.interval.expect("hits");
    assert!(
        (e.p - truth).abs() < 4.0 * e.std_error,
        "{name}: {} +- {} vs {truth} (interval [{lo}, {hi}])",
        e.p,
        e.std_error
    );
    assert!(e.std_error < 0.1 * truth, "{name}: too imprecise: {e:?}");
}

#[test]
fn with_the_nominal_proposal_every_weight_is_one_and_it_is_plain_monte_carlo() {
    let nominal = Proposal::nominal(3);
    let points = sample_stage(&nominal, 5, 0, 0..5000, 16, &sum_score);
    assert!(
        points
            .iter()
            .all(|p| p.log_weight == 0.0 && p.weight() == 1.0)
    );
    let t = 2.5;
    let k = points.iter().filter(|p| p.score >= t).count() as u64;
    let e = estimate(&points, t);
    assert!(k > 10, "the check needs hits: {k}");
    assert_eq!(e.hits, k);
    assert_eq!(
        e.p.to_bits(),
        (k as f64 / 5000.0).to_bits(),
        "k / n exactly"
    );
    assert_eq!(e.ess, 5000.0);
    assert_eq!(e.hit_ess, k as f64);
    // The plain estimate's standard error, sqrt(p (1 - p) / (n - 1)).
    let p = k as f64 / 5000.0;
    assert!((e.std_error - (p * (1.0 - p) / 4999.0).sqrt()).abs() < 1e-15);
}

#[test]
fn a_shifted_proposal_weighs_by_the_density_ratio() {
    let q = Proposal {
        mean: vec![1.0, -2.0],
        sd: vec![1.0, 0.8],
    };
    let z = [0.3, -1.1];
    let phi = |x: f64, m: f64, s: f64| {
        (-(x - m) * (x - m) / (2.0 * s * s)).exp() / (s * (2.0 * std::f64::consts::PI).sqrt())
    };
    let ratio =
        phi(z[0], 0.0, 1.0) * phi(z[1], 0.0, 1.0) / (phi(z[0], 1.0, 1.0) * phi(z[1], -2.0, 0.8));
    assert!((q.log_weight(&z).exp() / ratio - 1.0).abs() < 1e-12);
}

#[test]
fn unbiased_on_sums_of_normals_down_to_1e_6() {
    let d = 4;
    for (i, p) in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6].into_iter().enumerate() {
        let t = sum_level(d, p);
        let out = cross_entropy(&settings(2000, 11 + i as u64), d, t, &sum_score).unwrap();
        check_close(&format!("p = {p}"), &out.estimate, p);
        let (lo, hi) = out.estimate.interval.unwrap();
        assert!(lo <= p && p <= hi, "p = {p}: [{lo}, {hi}]");
        // The mean shift heads for the design point t / d (1, 1, 1, 1).
        for m in &out.proposal.mean {
            assert!((m - t / d as f64).abs() < 0.3, "{p}: {:?}", out.proposal);
        }
        assert!(out.total_runs() < 20_000);
    }
}

#[test]
fn unbiased_with_uniform_inputs() {
    for (i, p) in [1e-2, 1e-4, 1e-6].into_iter().enumerate() {
        let t = product_level(p);
        assert!((product_p(t) / p - 1.0).abs() < 1e-9);
        let out = cross_entropy(&settings(2000, 21 + i as u64), 2, t, &product_score).unwrap();
        check_close(&format!("U1 U2 at p = {p}"), &out.estimate, p);
    }
}

#[test]
fn the_mean_shift_alone_stays_unbiased_and_the_scales_keep_their_floor() {
    let p = 1e-5;
    let mean_only = Settings {
        adapt_scale: false,
        ..settings(2000, 31)
    };
    let out = cross_entropy(&mean_only, 4, sum_level(4, p), &sum_score).unwrap();
    check_close("mean only", &out.estimate, p);
    assert!(out.proposal.sd.iter().all(|&sd| sd == 1.0));
    let scaled = settings(2000, 31);
    let out = cross_entropy(&scaled, 4, sum_level(4, p), &sum_score).unwrap();
    assert!(out.proposal.sd.iter().all(|&sd| sd >= scaled.min_sd));
    assert!(
        out.proposal.sd.iter().any(|&sd| sd < 0.99),
        "{:?}",
        out.proposal
    );
}

/// `P(Bin(n, q) < k)`, summed term by term.
fn binomial_below(k: u64, n: u64, q: f64) -> f64 {
    let mut term = (1.0 - q).powf(n as f64);
    let mut sum = 0.0;
    for i in 0..k {
        sum += term;
        term *= (n - i) as f64 / (i + 1) as f64 * q / (1.0 - q);
    }
    sum
}

/// Over 200 seeds the 95 % interval covers the truth in more than 85 % of them. If the true
/// coverage is 95 %, this fails with probability `P(Bin(200, 0.95) < 170)` (checked below
/// to be under 1e-6); an interval that covers 80 % fails it with probability 0.96.
fn check_coverage(name: &str, dim: usize, gamma: f64, truth: f64, score: &ScoreFn) {
    let seeds = 200;
    let mut covered = 0;
    let mut sum = 0.0;
    let mut sum2 = 0.0;
    for seed in 0..seeds {
        let out = cross_entropy(&settings(500, 1000 + seed), dim, gamma, score).unwrap();
        let e = out.estimate;
        if e.interval
            .is_some_and(|(lo, hi)| lo <= truth && truth <= hi)
        {
            covered += 1;
        }
        sum += e.p;
        sum2 += e.p * e.p;
    }
    let n = seeds as f64;
    let mean = sum / n;
    let sd = ((sum2 - n * mean * mean) / (n - 1.0)).sqrt();
    eprintln!(
        "{name}: covered in {covered} of {seeds} seeds; mean estimate {mean:.4e} vs {truth:.4e}"
    );
    assert!(
        covered >= 170,
        "{name}: the interval covered {truth} in {covered} of {seeds} seeds"
    );
    // Unbiased: the mean of 200 estimates is within 4 of its standard errors.
    assert!(
        (mean - truth).abs() < 4.0 * sd / n.sqrt(),
        "{name}: mean {mean} +- {} vs {truth}",
        sd / n.sqrt()
    );
}

type ScoreFn = dyn Fn(&[Draw]) -> Vec<(f64, ())> + Sync;

#[test]
fn the_interval_covers_95_percent_over_200_seeds() {
    assert!(binomial_below(170, 200, 0.95) < 1e-6);
    assert!(binomial_below(170, 200, 0.80) > 0.95);
    check_coverage(
        "sum of 4 normals at 1e-4",
        4,
        sum_level(4, 1e-4),
        1e-4,
        &sum_score,
    );
    let t = product_level(1e-3);
    check_coverage("U1 U2 at 1e-3", 2, t, 1e-3, &product_score);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let s = Settings {
                batch: 7,
                ..settings(300, 4)
            };
            cross_entropy(&s, 3, sum_level(3, 1e-4), &sum_score).unwrap()
        })
    };
    let (one, three) = (run(1), run(3));
    assert_eq!(one.points, three.points);
    assert_eq!(one.estimate, three.estimate);
    assert_eq!(one.levels, three.levels);
    let ids: Vec<u64> = one.points.iter().map(|p| p.run_id).collect();
    assert_eq!(
        ids,
        (0..one.total_runs()).collect::<Vec<_>>(),
        "run-id order"
    );
}

#[test]
fn an_event_out_of_reach_stops_the_levels_and_says_so() {
    // The score never passes 1: the levels stall below the target.
    let capped = |draws: &[Draw]| -> Vec<(f64, ())> {
        draws.iter().map(|d| (d.z[0].min(1.0), ())).collect()
    };
    let s = Settings {
        runs_per_level: 200,
        ..settings(200, 1)
    };
    let out = cross_entropy(&s, 1, 2.0, &capped).unwrap();
    assert!(!out.reached);
    assert_eq!(out.estimate.hits, 0);
    assert_eq!(out.estimate.interval, None, "no hit, no interval");
    // rho halves at the first stall (0.1 to the floor 10 / 200), then `patience` levels.
    let rhos: Vec<f64> = out.levels.iter().map(|l| l.rho).collect();
    assert_eq!(rhos, [0.1, 0.1, 0.05, 0.05, 0.05]);
    // Without patience, the level cap is an error.
    let impatient = Settings {
        max_levels: 5,
        patience: 100,
        ..s.clone()
    };
    let err = cross_entropy(&impatient, 1, 2.0, &capped).unwrap_err();
    assert!(
        matches!(err, RareError::NotReached { levels: 5, .. }),
        "{err}"
    );
    // No score above the floor: no level at all.
    let flat = |draws: &[Draw]| -> Vec<(f64, ())> {
        draws.iter().map(|_| (f64::NEG_INFINITY, ())).collect()
    };
    let err = cross_entropy(&s, 1, 2.0, &flat).unwrap_err();
    assert!(matches!(err, RareError::NoSpread { stage: 0, .. }), "{err}");
    let bad = Settings {
        min_sd: 0.5,
        ..settings(100, 1)
    };
    assert!(cross_entropy(&bad, 1, 2.0, &sum_score).is_err());
}

#[test]
fn a_stalled_level_halves_rho_and_climbs_on() {
    // min(z, 1) plus a noise of its own, uniform on [0, 0.5) (a function of the run id, as
    // the EHA's sensor noise is): once z saturates, the 90 % quantile stays near 1.45 however
    // the proposal moves; the 95 % quantile (rho halved) passes the target 1.47.
    let score = |draws: &[Draw]| -> Vec<(f64, ())> {
        draws
            .iter()
            .map(|d| {
                let u = (d.run_id.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 11) as f64 / 2f64.powi(53);
                (d.z[0].min(1.0) + 0.5 * u, ())
            })
            .collect()
    };
    let s = Settings {
        final_runs: 8000,
        ..settings(1000, 2)
    };
    let out = cross_entropy(&s, 1, 1.47, &score).unwrap();
    assert!(out.reached, "{:?}", out.levels);
    assert!(out.levels.iter().any(|l| l.rho < 0.1), "{:?}", out.levels);
    // The truth: P(z >= 1 or ... ) = P(min(z, 1) + u / 2 >= 1.47), u uniform on [0, 1).
    let truth = {
        // For z >= 1 it needs u >= 0.94; for z < 1, u >= 2 (0.47 + 1 - z) > 0.94.
        let n = Normal::standard();
        let tail = n.sf(1.0) * 0.06;
        // z in [0.97, 1): u >= 2 (1.47 - z), integrated numerically.
        let steps = 10_000;
        let body: f64 = (0..steps)
            .map(|i| {
                let z = 0.97 + 0.03 * (i as f64 + 0.5) / steps as f64;
                let p_u = (1.0 - 2.0 * (1.47 - z)).max(0.0);
                p_u * n.pdf(z) * 0.03 / steps as f64
            })
            .sum();
        tail + body
    };
    check_close("noisy score", &out.estimate, truth);
}

/// `P(|Z_1| >= t) = 2 (1 - Phi(t))`: an event of two separate regions, as the EHA's is in
/// the load offset `F_0` (both ends of its range raise false alarms). One Gaussian cannot
/// put a mode on each; the cross-entropy refit widens the coordinate instead (mean near 0,
/// standard deviation near `t`), which keeps both regions in reach.
#[test]
fn an_event_of_two_separate_regions_is_reached_by_widening() {
    let score =
        |draws: &[Draw]| -> Vec<(f64, ())> { draws.iter().map(|d| (d.z[0].abs(), ())).collect() };
    for (i, p) in [1e-4, 1e-6].into_iter().enumerate() {
        let t = -Normal::standard().inverse_cdf(p / 2.0);
        let out = cross_entropy(&settings(4000, 41 + i as u64), 3, t, &score).unwrap();
        check_close(&format!("|Z_1| at p = {p}"), &out.estimate, p);
        let (m, s) = (out.proposal.mean[0], out.proposal.sd[0]);
        assert!(m.abs() < 0.5 * t && s > 0.5 * t, "{p}: {:?}", out.proposal);
        // Both regions carry hits.
        let last = out.levels.len() as u32;
        let hits = |sign: f64| {
            out.points
                .iter()
                .filter(|q| q.stage == last && q.score >= t && q.z[0] * sign > 0.0)
                .count()
        };
        assert!(
            hits(1.0) > 50 && hits(-1.0) > 50,
            "{p}: {} / {}",
            hits(1.0),
            hits(-1.0)
        );
    }
}

/// `P(Z_1 >= a or Z_2 >= b)`, two regions along different axes, the second a third of the
/// total: the event of a box with two corners that false-alarm. With a second chain started
/// at the second region the final mixture samples both from their own components; the
/// estimate (balance-heuristic weights) is unbiased, both regions carry hits, and the
/// defensive share bounds every weight. (One chain reaches this event too, by widening both
/// coordinates to a standard deviation near 2; the chains matter where widening does not
/// reach, which the EHA's corners show: README.)
#[test]
fn a_second_chain_brings_a_second_region_into_the_mixture() {
    let n = Normal::standard();
    let (pa, pb) = (1e-5, 5e-6);
    let (a, b) = (-n.inverse_cdf(pa), -n.inverse_cdf(pb));
    let truth = pa + pb - pa * pb;
    let score = move |draws: &[Draw]| -> Vec<(f64, ())> {
        draws
            .iter()
            .map(|d| ((d.z[0] - a).max(d.z[1] - b), ()))
            .collect()
    };
    for seed in [3, 4] {
        let s = Settings {
            starts: vec![vec![0.0, b, 0.0]],
            defensive: 0.05,
            final_runs: 8000,
            ..settings(2000, seed)
        };
        let out = cross_entropy(&s, 3, 0.0, &score).unwrap();
        assert!(out.reached, "{:?}", out.levels);
        assert_eq!(
            out.mixture.components.len(),
            3,
            "two chains and the nominal"
        );
        assert_eq!(out.mixture.runs(), 8000);
        assert!(out.levels.iter().any(|l| l.chain == 1));
        check_close(&format!("two regions, seed {seed}"), &out.estimate, truth);
        let last = out.levels.len() as u32;
        let hits = |axis: usize, level: f64| {
            out.points
                .iter()
                .filter(|q| q.stage == last && q.z[axis] >= level)
                .count()
        };
        assert!(
            hits(0, a) > 100 && hits(1, b) > 100,
            "{} / {}",
            hits(0, a),
            hits(1, b)
        );
        // Defensive share 0.05: no weight above 1 / 0.05.
        let top = out
            .points
            .iter()
            .filter(|q| q.stage == last)
            .map(Point::weight)
            .fold(0.0, f64::max);
        assert!(top <= 20.0 * (1.0 + 1e-12), "largest weight {top}");
    }
}

/// The final stage's runs are shared out in blocks by the shares, exactly; with one
/// component the mixture's weight is the component's own, bit for bit.
#[test]
fn a_mixture_shares_its_runs_and_weighs_by_the_balance_heuristic() {
    let p = |m: f64| Proposal {
        mean: vec![m, 0.0],
        sd: vec![1.0, 0.8],
    };
    let m = Mixture::new(&[(0.45, p(1.0)), (0.45, p(-1.0)), (0.1, p(0.0))], 1001, 50);
    let counts: Vec<u64> = m.components.iter().map(|(n, _)| *n).collect();
    assert_eq!(counts.iter().sum::<u64>(), 1001);
    assert!(
        counts[0].abs_diff(450) <= 1 && counts[2].abs_diff(100) <= 1,
        "{counts:?}"
    );
    assert_eq!((m.component_of(50), m.component_of(50 + counts[0])), (0, 1));
    assert_eq!(m.component_of(1050), 2);
    let z = [0.3, -0.7];
    let q: f64 = m
        .components
        .iter()
        .map(|(n, c)| *n as f64 / 1001.0 * (-c.log_weight(&z)).exp())
        .sum();
    assert!((Sampler::log_weight(&m, &z) + q.ln()).abs() < 1e-12);
    let one = Mixture::new(&[(1.0, p(0.5))], 10, 0);
    assert_eq!(Sampler::log_weight(&one, &z), p(0.5).log_weight(&z));
    let bad = Settings {
        defensive: 1.0,
        ..Settings::default()
    };
    assert!(bad.check().is_err());
    let short = Settings {
        starts: vec![vec![1.0]],
        ..settings(100, 1)
    };
    assert!(
        cross_entropy(&short, 2, 1.0, &sum_score).is_err(),
        "a start of the wrong size"
    );
}
