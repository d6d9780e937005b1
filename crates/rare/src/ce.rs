//! Importance sampling with a proposal adapted by the multi-level cross-entropy method
//! (Rubinstein & Kroese, *The Cross-Entropy Method*, 2004, algorithm 3.4.1 for rare events;
//! the Gaussian family of Kroese, Rubinstein & Glynn, *Handbook of Statistics* 31, 2013).
//!
//! The problem is `P = P(S(Z) >= gamma)` for `Z` standard normal in `d` dimensions and a
//! score `S` that may carry randomness of its own (the EHA's sensor noise, drawn from its true
//! distribution for each run: `S` is then the score of one run, and `P` averages over that
//! noise too). The proposal is a Gaussian `N(mu, diag(sigma^2))`; a run drawn from it carries
//! the likelihood ratio `w(z) = phi(z) / q(z)` (nominal density over proposal density).
//!
//! - **Adaptive levels.** From the nominal distribution, each level draws `N` runs from the
//!   current proposal, takes `gamma_l`, the `(1 - rho)` quantile of their scores (capped at
//!   `gamma`), and refits the proposal to the runs at or above it, weighted by their `w`: the
//!   weighted mean (and, if asked, the weighted per-dimension standard deviation, floored at
//!   `min_sd`). It stops at the first level whose quantile reaches `gamma`, whose refit on the
//!   runs that false-alarm is the final proposal.
//! - **Final stage.** `M` fresh runs from the final proposal give the estimate
//!   `p = (1/M) sum w_i 1{S_i >= gamma}`. Only these runs enter it, so it is unbiased for any
//!   proposal whose support covers the event's (a Gaussian always does); the levels only
//!   choose the proposal.
//!
//! Why this rather than subset simulation (Au & Beck 2001): the estimate is a plain weighted
//! mean of independent runs, so each run has a likelihood-ratio weight that can be written
//! with it and checked, its variance is estimated from the same runs, and the final stage is
//! embarrassingly parallel in batches like a campaign. Subset simulation's Markov chains give
//! correlated runs whose interval needs the chains' autocorrelation, and a noisy score (the
//! same parameters can score differently) upsets their acceptance step. The price: a Gaussian
//! proposal fits an event region that is roughly one blob in the standard-normal space; an
//! event with several separate regions can be missed by it (no estimator can see what its
//! runs never reach; a low effective sample size is the warning).
//!
//! **Interval**: the normal (central-limit) interval on the weighted mean, `p +- 1.96 s /
//! sqrt(M)`, `s` the sample standard deviation of the weighted indicators `w_i 1{S_i >=
//! gamma}`, floored at 0. With heavy-tailed weights `s` itself is noisy and usually too small
//! when few runs hit, so the summary also gives the hits and their effective sample size
//! (Kish, `(sum w)^2 / sum w^2` over the hits): the interval is to be trusted when that is in
//! the tens or more. With no hit there is no interval at all (the estimate is 0 and proves
//! nothing). The scales are adapted by default: where the event sits at the end of a bounded
//! quantity's range (the largest command amplitude, say) the runs that false-alarm are
//! concentrated in that coordinate, and a narrower proposal there gives lighter weights than
//! a mean shift alone (on `bench.toml` the hits' effective sample size rose several times).
//! A scale below `1/sqrt 2` in any dimension would make the weights' variance infinite;
//! `min_sd` (0.75) prevents it. With a mean shift only the weights' second moment is
//! `exp(|mu|^2)`, always finite.
//!
//! **Stalled levels.** A score with randomness of its own (the noise) can stop rising: once
//! the proposal sits where the parameters push the score hardest, its `(1 - rho)` quantile
//! is set by the noise and no longer moves. A level that does not rise above the best before
//! it halves `rho` (a higher quantile), down to `min_elite` runs; `patience` levels at that
//! floor without a rise end the adaptation, and the final stage runs from the proposal it
//! reached, flagged (`reached = false`): still unbiased, but resting on few hits, as the
//! hits' effective sample size then shows (Rubinstein & Kroese 2004, section 3.5, on
//! lowering `rho` or raising `N` when the level does not rise).
//!
//! Each run's draw is a function of (seed, run id) only (ChaCha8, stream = run id), and a
//! stage's runs are scored in batches that rayon spreads over the threads and collects in
//! run-id order, so every result is independent of the thread count.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::RareError;

/// The interval method, as the outputs name it.
/// Below this effective sample size of the hits' weights an estimate is warned of: a few
/// heavy weights carry it, and the sample variance its interval rests on is itself badly
/// estimated, usually too small (docs/rare.md: at 1.3 one run carried 87 % of an estimate).
pub const HIT_ESS_WARNING: f64 = 30.0;

pub const INTERVAL_METHOD: &str = "normal (CLT) 95 % interval on the importance-sampling mean, \
     sample variance of the weighted indicators, floored at 0; none without a hit";

/// The estimator, as the outputs name it.
pub const METHOD: &str = "importance sampling, Gaussian proposal in the standard-normal \
     space of the randomised quantities, adapted by multi-level cross-entropy \
     (Rubinstein & Kroese 2004); estimate from the final stage's runs only";

/// What the estimate assumes, as the outputs state it.
pub const ASSUMPTIONS: &str = "runs are independent given their draws; the sensor noise and \
     the discrete choices keep their true distributions (not tilted, not in the weight); the \
     Gaussian proposal must reach every region where false alarms happen: a region it never \
     samples is missed without warning, while heavy weights show as a low effective sample \
     size of the hits";

/// Key mixed into the seed of the standard-normal draws, so that they are not the stream of
/// any campaign quantity.
const DRAW_KEY: u64 = 0x7261_7265_2d7a_0001;

/// The estimator with `chains` chains and a `defensive` share, as the outputs name it: the
/// plain [`METHOD`] for one chain without a defensive share.
pub fn method(chains: usize, defensive: f64) -> String {
    if chains <= 1 && defensive == 0.0 {
        return METHOD.to_owned();
    }
    format!(
        "{METHOD}; {chains} chains of levels (one from the nominal distribution, one from each \
         start), the final stage drawn from the mixture of their proposals{} in fixed shares, \
         each run weighted by the balance heuristic phi / sum_k share_k q_k (Veach & Guibas \
         1995; Owen & Zhou 2000)",
        if defensive > 0.0 {
            format!(" and the nominal distribution (defensive share {defensive})")
        } else {
            String::new()
        }
    )
}

/// How the cross-entropy method runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Runs per adaptive level (`N`).
    pub runs_per_level: u64,
    /// Runs of the final importance-sampling stage (`M`).
    pub final_runs: u64,
    /// Share of a level's runs kept to refit the proposal (`rho`, e.g. 0.1).
    pub rho: f64,
    /// Most adaptive levels before giving up.
    pub max_levels: u32,
    /// Fewest runs a level refits on: `rho` is halved at a level that does not rise above
    /// the best one before it, down to `min_elite / N`.
    pub min_elite: u64,
    /// Levels at the smallest `rho` without a rise after which the adaptation stops and the
    /// final stage runs from the proposal it has (the estimate is then flagged: its proposal
    /// was fitted to a lower level than the target).
    pub patience: u32,
    /// Also adapt each dimension's standard deviation (else only the mean moves).
    pub adapt_scale: bool,
    /// Smallest standard deviation the scale adaptation may reach (above `1/sqrt 2`, where
    /// the weights' variance is finite).
    pub min_sd: f64,
    /// Seed of the standard-normal draws.
    pub seed: u64,
    /// Runs scored together (the score function's batch).
    pub batch: usize,
    /// Means (in the standard-normal space) of further chains: each adapts its own Gaussian
    /// from `N(start, I)` as the first chain does from the nominal, and the final stage
    /// draws from the mixture of every chain's proposal ([`Mixture`]). Empty: one chain.
    pub starts: Vec<Vec<f64>>,
    /// Share of the final mixture given to the nominal distribution itself (defensive
    /// importance sampling, Hesterberg 1995): every weight is then at most `1 / defensive`.
    /// 0: none.
    pub defensive: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            runs_per_level: 1000,
            final_runs: 1000,
            rho: 0.1,
            max_levels: 30,
            min_elite: 10,
            patience: 3,
            adapt_scale: true,
            min_sd: 0.75,
            seed: 0,
            batch: 16,
            starts: Vec::new(),
            defensive: 0.0,
        }
    }
}

impl Settings {
    /// Refuse settings the method cannot run with, saying why.
    pub fn check(&self) -> Result<(), RareError> {
        let bad = |what: &str| Err(RareError::Settings(what.to_owned()));
        if self.runs_per_level < 10 {
            return bad("runs per level must be at least 10");
        }
        if self.final_runs < 2 {
            return bad("the final stage needs at least 2 runs");
        }
        if !(self.rho > 0.0 && self.rho < 1.0) {
            return bad("rho must lie strictly between 0 and 1");
        }
        if (self.rho * self.runs_per_level as f64) < 1.0 {
            return bad("rho times the runs per level must keep at least one run");
        }
        if self.min_elite == 0 || self.min_elite > self.runs_per_level {
            return bad("the fewest elite runs must lie between 1 and the runs per level");
        }
        if self.max_levels == 0 {
            return bad("at least one adaptive level");
        }
        if !(self.min_sd > std::f64::consts::FRAC_1_SQRT_2 && self.min_sd <= 1.0) {
            return bad(
                "min_sd must lie in (1/sqrt 2, 1]: below, the weights' variance is infinite",
            );
        }
        if self.batch == 0 {
            return bad("a batch holds at least one run");
        }
        if !(0.0..1.0).contains(&self.defensive) {
            return bad("the defensive share must lie in [0, 1)");
        }
        if self.starts.iter().flatten().any(|z| !z.is_finite()) {
            return bad("a chain's start must be finite");
        }
        Ok(())
    }
}

/// A Gaussian proposal with independent coordinates in the standard-normal space.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
}

impl Proposal {
    /// The nominal distribution itself: every weight is exactly 1.
    pub fn nominal(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            sd: vec![1.0; dim],
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `ln(phi(z) / q(z))`, the log of the likelihood ratio; exactly 0 for the nominal
    /// proposal (each term is `0.5 (z^2 - z^2) + ln 1`).
    pub fn log_weight(&self, z: &[f64]) -> f64 {
        z.iter()
            .zip(&self.mean)
            .zip(&self.sd)
            .map(|((&z, &m), &s)| {
                let e = (z - m) / s;
                0.5 * (e * e - z * z) + s.ln()
            })
            .sum()
    }

    /// The draw of run `run_id`: `z = mu + sigma eps`, `eps` standard normal from ChaCha8
    /// keyed by `seed`, stream = run id.
    pub fn draw(&self, seed: u64, run_id: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ DRAW_KEY);
        rng.set_stream(run_id);
        self.mean
            .iter()
            .zip(&self.sd)
            .map(|(&m, &s)| {
                let eps: f64 = StandardNormal.sample(&mut rng);
                m + s * eps
            })
            .collect()
    }
}

/// What a stage draws its runs from: a draw per run id and the log likelihood ratio of a
/// point.
pub trait Sampler: Sync {
    fn draw(&self, seed: u64, run_id: u64) -> Vec<f64>;
    /// `ln(phi(z) / q(z))`.
    fn log_weight(&self, z: &[f64]) -> f64;
}

impl Sampler for Proposal {
    fn draw(&self, seed: u64, run_id: u64) -> Vec<f64> {
        Proposal::draw(self, seed, run_id)
    }
    fn log_weight(&self, z: &[f64]) -> f64 {
        Proposal::log_weight(self, z)
    }
}

/// The final stage's proposal: Gaussians with their shares, `q = sum_k share_k q_k`. Its runs
/// are allocated to the components in blocks of `count_k` runs (in run-id order from
/// `first_id`), with `share_k = count_k / runs` exactly, and each run weighted by
/// `phi / q` (the balance heuristic of multiple importance sampling, Veach & Guibas 1995;
/// Owen & Zhou 2000): the weighted mean is then unbiased whatever the components, and a region
/// any component samples is sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct Mixture {
    /// (runs, proposal) per component, in order.
    pub components: Vec<(u64, Proposal)>,
    pub first_id: u64,
}

impl Mixture {
    /// `runs` runs from `first_id` shared out by `shares` (summing to 1; largest remainders).
    pub fn new(shares: &[(f64, Proposal)], runs: u64, first_id: u64) -> Self {
        let total: f64 = shares.iter().map(|(s, _)| s).sum();
        let exact: Vec<f64> = shares
            .iter()
            .map(|(s, _)| s / total * runs as f64)
            .collect();
        let mut counts: Vec<u64> = exact.iter().map(|x| x.floor() as u64).collect();
        let mut left = runs - counts.iter().sum::<u64>();
        let mut order: Vec<usize> = (0..shares.len()).collect();
        order.sort_by(|a, b| {
            (exact[*b] - exact[*b].floor()).total_cmp(&(exact[*a] - exact[*a].floor()))
        });
        for k in order {
            if left == 0 {
                break;
            }
            counts[k] += 1;
            left -= 1;
        }
        Self {
            components: counts
                .into_iter()
                .zip(shares.iter().map(|(_, p)| p.clone()))
                .collect(),
            first_id,
        }
    }

    pub fn runs(&self) -> u64 {
        self.components.iter().map(|(n, _)| n).sum()
    }

    /// The component run `run_id` is drawn from.
    pub fn component_of(&self, run_id: u64) -> usize {
        let mut end = self.first_id;
        for (k, (n, _)) in self.components.iter().enumerate() {
            end += n;
            if run_id < end {
                return k;
            }
        }
        self.components.len() - 1
    }
}

impl Sampler for Mixture {
    fn draw(&self, seed: u64, run_id: u64) -> Vec<f64> {
        self.components[self.component_of(run_id)]
            .1
            .draw(seed, run_id)
    }

    /// `-ln(sum_k share_k q_k / phi)`; for one component exactly its own log weight.
    fn log_weight(&self, z: &[f64]) -> f64 {
        if let [(_, only)] = self.components.as_slice() {
            return only.log_weight(z);
        }
        let runs = self.runs() as f64;
        // ln(q_k / phi) = -log_weight_k; log-sum-exp over the components with shares.
        let terms: Vec<f64> = self
            .components
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, p)| (*n as f64 / runs).ln() - p.log_weight(z))
            .collect();
        let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        -(top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln())
    }
}

/// One run to score: its id and its point in the standard-normal space.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    pub run_id: u64,
    pub z: Vec<f64>,
}

/// One scored run.
#[derive(Clone, Debug, PartialEq)]
pub struct Point<T> {
    pub run_id: u64,
    /// 0, 1, ... for the adaptive levels, the level count for the final stage.
    pub stage: u32,
    pub z: Vec<f64>,
    /// `ln(phi(z) / q(z))` under the proposal it was drawn from.
    pub log_weight: f64,
    /// The score (`-inf` for "below anything the score resolves").
    pub score: f64,
    /// What the score function returned with the score.
    pub extra: T,
}

impl<T> Point<T> {
    pub fn weight(&self) -> f64 {
        self.log_weight.exp()
    }
}

/// One adaptive level.
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    /// `gamma_l`: the level's `(1 - rho)` score quantile, capped at the target.
    pub threshold: f64,
    /// Runs at or above it, on which the proposal was refitted.
    pub elite: u64,
    /// The share of runs the level kept.
    pub rho: f64,
    /// The proposal its runs were drawn from.
    pub drawn_from: Proposal,
    /// The chain it belongs to (0: from the nominal; k: from `Settings::starts[k - 1]`).
    pub chain: u32,
}

/// The importance-sampling estimate of `P(S >= gamma)` from one stage's runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    pub gamma: f64,
    pub p: f64,
    /// Standard error of `p` (sample standard deviation of the weighted indicators over
    /// `sqrt(runs)`).
    pub std_error: f64,
    /// 95 % interval ([`INTERVAL_METHOD`]); `None` without a hit.
    pub interval: Option<(f64, f64)>,
    /// Runs of the stage the estimate is from.
    pub runs: u64,
    /// Of them, runs with `S >= gamma`.
    pub hits: u64,
    /// Kish effective sample size of all the stage's weights.
    pub ess: f64,
    /// Kish effective sample size of the hits' weights.
    pub hit_ess: f64,
}

/// What [`cross_entropy`] found: the estimate, how it got there, and every run.
#[derive(Clone, Debug)]
pub struct Outcome<T> {
    pub estimate: Estimate,
    pub levels: Vec<Level>,
    /// The first chain's final proposal.
    pub proposal: Proposal,
    /// The final stage's mixture: every chain's final proposal, and the nominal with the
    /// defensive share; one component when there is one chain and no defensive share.
    pub mixture: Mixture,
    /// Every chain's adaptive levels reached the target; if not, one stalled below it (`patience`)
    /// and the final proposal is fitted to the highest level they reached. The estimate is
    /// unbiased either way, but may then rest on few hits.
    pub reached: bool,
    /// Every run, adaptive levels first, in run-id order.
    pub points: Vec<Point<T>>,
}

impl<T> Outcome<T> {
    /// Runs simulated in all, levels and final stage.
    pub fn total_runs(&self) -> u64 {
        self.points.len() as u64
    }
}

/// Draw runs `ids` from `proposal` and score them, `batch` runs per call of `score`, the
/// batches spread over rayon's threads and collected in run-id order. `score` returns one
/// `(score, extra)` per draw, in order.
pub fn sample_stage<T, F>(
    proposal: &dyn Sampler,
    seed: u64,
    stage: u32,
    ids: std::ops::Range<u64>,
    batch: usize,
    score: &F,
) -> Vec<Point<T>>
where
    T: Send,
    F: Fn(&[Draw]) -> Vec<(f64, T)> + Sync + ?Sized,
{
    let draws: Vec<Draw> = ids
        .map(|run_id| Draw {
            run_id,
            z: proposal.draw(seed, run_id),
        })
        .collect();
    draws
        .par_chunks(batch.max(1))
        .flat_map_iter(|chunk| {
            let scored = score(chunk);
            assert_eq!(scored.len(), chunk.len(), "one score per draw");
            chunk
                .iter()
                .zip(scored)
                .map(|(draw, (s, extra))| Point {
                    run_id: draw.run_id,
                    stage,
                    log_weight: proposal.log_weight(&draw.z),
                    z: draw.z.clone(),
                    score: if s.is_nan() { f64::NEG_INFINITY } else { s },
                    extra,
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The importance-sampling estimate of `P(S >= gamma)` from `points` (runs of one proposal).
pub fn estimate<T>(points: &[Point<T>], gamma: f64) -> Estimate {
    let n = points.len() as f64;
    let weights: Vec<f64> = points.iter().map(Point::weight).collect();
    let ys: Vec<f64> = points
        .iter()
        .zip(&weights)
        .map(|(p, &w)| if p.score >= gamma { w } else { 0.0 })
        .collect();
    let hits = points.iter().filter(|p| p.score >= gamma).count() as u64;
    let p = ys.iter().sum::<f64>() / n;
    let var = ys.iter().map(|y| (y - p) * (y - p)).sum::<f64>() / (n - 1.0);
    let std_error = (var / n).sqrt();
    let z = z95();
    let interval = (hits > 0).then(|| ((p - z * std_error).max(0.0), p + z * std_error));
    let hit_weights: Vec<f64> = ys.iter().copied().filter(|&y| y > 0.0).collect();
    Estimate {
        gamma,
        p,
        std_error,
        interval,
        runs: points.len() as u64,
        hits,
        ess: kish(&weights),
        hit_ess: kish(&hit_weights),
    }
}

/// The 0.975 quantile of the standard normal.
pub fn z95() -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    Normal::standard().inverse_cdf(0.975)
}

/// Kish's effective sample size `(sum w)^2 / sum w^2` (0 for no weights).
pub fn kish(weights: &[f64]) -> f64 {
    let s: f64 = weights.iter().sum();
    let s2: f64 = weights.iter().map(|w| w * w).sum();
    if s2 > 0.0 { s * s / s2 } else { 0.0 }
}

/// Estimate `P(S >= gamma)` by importance sampling with a cross-entropy-adapted Gaussian
/// proposal (module docs), over `dim` standard-normal coordinates. Run ids are numbered from
/// 0 through the levels and the final stage, so no two runs share a noise stream.
pub fn cross_entropy<T, F>(
    settings: &Settings,
    dim: usize,
    gamma: f64,
    score: &F,
) -> Result<Outcome<T>, RareError>
where
    T: Send,
    F: Fn(&[Draw]) -> Vec<(f64, T)> + Sync + ?Sized,
{
    cross_entropy_observed(settings, dim, gamma, score, &mut |_| {})
}

/// [`cross_entropy`], telling `observe` of each adaptive level as it is set (for progress).
pub fn cross_entropy_observed<T, F>(
    settings: &Settings,
    dim: usize,
    gamma: f64,
    score: &F,
    observe: &mut dyn FnMut(&Level),
) -> Result<Outcome<T>, RareError>
where
    T: Send,
    F: Fn(&[Draw]) -> Vec<(f64, T)> + Sync + ?Sized,
{
    settings.check()?;
    if !gamma.is_finite() {
        return Err(RareError::Settings(format!(
            "the target level must be finite, got {gamma}"
        )));
    }
    if let Some(bad) = settings.starts.iter().find(|s| s.len() != dim) {
        return Err(RareError::Settings(format!(
            "a chain's start has {} coordinates, the problem {dim}",
            bad.len()
        )));
    }
    let mut points = Vec::new();
    let mut levels = Vec::new();
    let mut next_id = 0;
    let mut finals = Vec::new();
    let mut reached = true;
    let starts = std::iter::once(vec![0.0; dim]).chain(settings.starts.iter().cloned());
    for (chain, mean) in starts.enumerate() {
        let start = Proposal {
            mean,
            sd: vec![1.0; dim],
        };
        let mut chain = Chain {
            settings,
            chain: chain as u32,
            gamma,
            next_id: &mut next_id,
            levels: &mut levels,
            points: &mut points,
        };
        let (proposal, chain_reached) = chain.adapt(start, dim, score, observe)?;
        finals.push(proposal);
        reached &= chain_reached;
    }
    // Every chain's proposal with an equal share, and the nominal with the defensive one.
    let k = finals.len() as f64;
    let mut shares: Vec<(f64, Proposal)> = finals
        .iter()
        .map(|p| ((1.0 - settings.defensive) / k, p.clone()))
        .collect();
    if settings.defensive > 0.0 {
        shares.push((settings.defensive, Proposal::nominal(dim)));
    }
    let mixture = Mixture::new(&shares, settings.final_runs, next_id);
    let stage = levels.len() as u32;
    let last = sample_stage(
        &mixture,
        settings.seed,
        stage,
        next_id..next_id + settings.final_runs,
        settings.batch,
        score,
    );
    let estimate = estimate(&last, gamma);
    points.extend(last);
    Ok(Outcome {
        estimate,
        levels,
        proposal: finals.swap_remove(0),
        mixture,
        reached,
        points,
    })
}

/// One chain of adaptive levels, appending its levels and runs to the outcome's.
struct Chain<'a, T> {
    settings: &'a Settings,
    chain: u32,
    gamma: f64,
    next_id: &'a mut u64,
    levels: &'a mut Vec<Level>,
    points: &'a mut Vec<Point<T>>,
}

impl<T: Send> Chain<'_, T> {
    /// Adapt from `proposal` until a level reaches the target (`true`) or stalls (`false`).
    fn adapt<F>(
        &mut self,
        mut proposal: Proposal,
        dim: usize,
        score: &F,
        observe: &mut dyn FnMut(&Level),
    ) -> Result<(Proposal, bool), RareError>
    where
        F: Fn(&[Draw]) -> Vec<(f64, T)> + Sync + ?Sized,
    {
        let (settings, gamma) = (self.settings, self.gamma);
        let n = settings.runs_per_level;
        let rho_min = settings.min_elite as f64 / n as f64;
        let mut rho = settings.rho.max(rho_min);
        let (mut best, mut stalled) = (f64::NEG_INFINITY, 0);
        let first = self.levels.len();
        loop {
            let stage = self.levels.len() as u32;
            if self.levels.len() - first == settings.max_levels as usize {
                let reached = self
                    .levels
                    .last()
                    .map_or(f64::NEG_INFINITY, |l: &Level| l.threshold);
                return Err(RareError::NotReached {
                    levels: settings.max_levels,
                    reached,
                    gamma,
                });
            }
            let run = sample_stage(
                &proposal,
                settings.seed,
                stage,
                *self.next_id..*self.next_id + n,
                settings.batch,
                score,
            );
            *self.next_id += n;
            let threshold = level(&run, rho).min(gamma);
            if threshold == f64::NEG_INFINITY {
                return Err(RareError::NoSpread { stage, rho });
            }
            let elite: Vec<&Point<T>> = run.iter().filter(|p| p.score >= threshold).collect();
            let refit = refit(&elite, dim, settings);
            self.levels.push(Level {
                threshold,
                elite: elite.len() as u64,
                rho,
                drawn_from: proposal,
                chain: self.chain,
            });
            observe(self.levels.last().expect("just pushed"));
            proposal = refit;
            self.points.extend(run);
            if threshold >= gamma {
                return Ok((proposal, true));
            }
            // No rise: keep fewer runs (a higher quantile), and after `patience` levels at
            // the fewest, stop adapting.
            if threshold > best {
                best = threshold;
                stalled = 0;
            } else if rho > rho_min {
                rho = (0.5 * rho).max(rho_min);
            } else {
                stalled += 1;
                if stalled >= settings.patience {
                    return Ok((proposal, false));
                }
            }
        }
    }
}

/// The `(1 - rho)` quantile of the stage's scores: the `ceil((1 - rho) N)`-th smallest.
fn level<T>(run: &[Point<T>], rho: f64) -> f64 {
    let mut scores: Vec<f64> = run.iter().map(|p| p.score).collect();
    scores.sort_by(f64::total_cmp);
    let rank = ((1.0 - rho) * scores.len() as f64).ceil() as usize;
    scores[rank.clamp(1, scores.len()) - 1]
}

/// The cross-entropy refit of the Gaussian family on the elite runs: their likelihood-ratio
/// weighted mean and (if adapted) standard deviation per coordinate.
fn refit<T>(elite: &[&Point<T>], dim: usize, settings: &Settings) -> Proposal {
    // Weights relative to the largest, so that none overflows.
    let top = elite
        .iter()
        .map(|p| p.log_weight)
        .fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = elite.iter().map(|p| (p.log_weight - top).exp()).collect();
    let total: f64 = w.iter().sum();
    let mean: Vec<f64> = (0..dim)
        .map(|j| elite.iter().zip(&w).map(|(p, w)| w * p.z[j]).sum::<f64>() / total)
        .collect();
    let sd = (0..dim)
        .map(|j| {
            if !settings.adapt_scale {
                return 1.0;
            }
            let var = elite
                .iter()
                .zip(&w)
                .map(|(p, w)| w * (p.z[j] - mean[j]).powi(2))
                .sum::<f64>()
                / total;
            var.sqrt().max(settings.min_sd)
        })
        .collect();
    Proposal { mean, sd }
}

#[cfg(test)]
#[path = "ce_tests.rs"]
mod tests;
