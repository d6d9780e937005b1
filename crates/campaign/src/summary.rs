//! Campaign summary per detector and threshold (spec section 9), accumulated run by run in
//! bounded memory: counts, and latencies kept exactly up to [`EXACT_LATENCIES`] per threshold,
//! in an HdrHistogram beyond.
//!
//! Why both: an HdrHistogram of 3 significant digits over 1 us to 1000 s is 86 KB of counts
//! whether it holds one latency or a million, one per detector and grid point. A fine
//! threshold grid (1 000 gammas, 3 confirmation counts, 2 detectors: 6 000 histograms) had
//! half a gigabyte of them, of which the pages its latencies touched took about 90 MB, and
//! each record was a cache miss. Most campaigns detect a few hundred faults per point: their
//! latencies fit in a vector of a few KB, sorted once for the percentiles, which are then
//! exact. A point's vector is turned into a histogram once it would outgrow one, so memory
//! per point stays under the histogram's and does not grow with the number of runs.

use eha_sim::{DetectorName, Grid};
use hdrhistogram::Histogram;

use crate::engine::RunRecord;
use crate::interval::wilson95;

/// How `fa_lo`/`fa_hi` and `md_lo`/`md_hi` are computed (recorded in the results).
pub const INTERVAL_METHOD: &str = "Wilson score interval, 95 %, two-sided";
/// What [`INTERVAL_METHOD`]'s intervals (and the bounds `tune` and the report take from them)
/// are on a campaign with `sampling = "sobol"`, whose runs are not the independent draws they
/// assume (recorded in the results of such a campaign, and printed where they are used).
pub const SOBOL_INTERVALS: &str = "this campaign's runs are points of a scrambled Sobol \
    sequence (sampling = \"sobol\"), not independent draws: the intervals and bounds assume \
    independent runs and are not its uncertainty (usually wider than it); for an interval that \
    is, run the campaign under several seeds and take the spread of their estimates (README, \
    \"Quasi-random campaigns\")";
/// How the latency percentiles are computed (recorded in the results).
pub const PERCENTILE_METHOD: &str = "nearest rank over detected fault runs: exact for up to 16 384 detections per threshold, beyond that from an HdrHistogram at 3 significant digits (never below the true value, at most 0.1 % above)";

/// Latencies per detector and grid point kept exactly (a vector of `u32`, 64 KB at most,
/// below the 86 KB of the histogram it becomes beyond); [`PERCENTILE_METHOD`] says so.
pub const EXACT_LATENCIES: usize = 16_384;

/// Latencies are recorded in microseconds, from 1 us to 1000 s (longer ones count as 1000 s
/// in the percentiles; the maximum is kept exactly).
const LATENCY_UNIT: f64 = 1e-6;

/// The summary of one detector at one threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    pub detector: DetectorName,
    pub gamma: f64,
    pub n_c: u32,
    /// Runs counted: every run that did not diverge.
    pub runs: u64,
    /// Counted runs in which a fault engaged.
    pub fault_runs: u64,
    /// Runs that diverged, counted apart.
    pub diverged: u64,
    /// Counted runs with at least one false alarm.
    pub fa_runs: u64,
    /// False-alarm probability per run with its 95 % interval.
    pub fa: Option<(f64, f64, f64)>,
    /// Fault runs without a detection.
    pub missed: u64,
    /// Missed-detection probability with its 95 % interval.
    pub md: Option<(f64, f64, f64)>,
    /// Latency percentiles 50, 95, 99 and the maximum, s, over detected fault runs.
    pub latency: Option<[f64; 4]>,
    /// False-alarm episodes over all counted runs.
    pub fa_episodes: u64,
    /// Fault-free operation (time where an alarm would be false), h.
    pub healthy_hours: f64,
}

impl SummaryRow {
    /// False-alarm episodes per hour of fault-free operation.
    pub fn fa_per_hour(&self) -> Option<f64> {
        (self.healthy_hours > 0.0).then(|| self.fa_episodes as f64 / self.healthy_hours)
    }
}

/// The threshold `tune` recommends for `detector`: for each confirmation count the smallest
/// `gamma` whose upper 95 % false-alarm bound is at most `max_false_alarm`; of those, the one
/// missing fewest faults, then the fastest (latency p95), then the smallest `gamma`.
pub fn choose_threshold<'a>(
    rows: &'a [SummaryRow],
    detector: &str,
    max_false_alarm: f64,
) -> Option<&'a SummaryRow> {
    let of_detector = || rows.iter().filter(move |r| r.detector == detector);
    let mut counts: Vec<u32> = of_detector().map(|r| r.n_c).collect();
    counts.sort_unstable();
    counts.dedup();
    let key = |r: &SummaryRow| {
        let md = r.md.map_or(0.0, |m| m.0);
        (md, r.latency.map_or(f64::INFINITY, |l| l[1]), r.gamma)
    };
    counts
        .into_iter()
        .filter_map(|n_c| {
            of_detector()
                .filter(|r| r.n_c == n_c && r.fa.is_some_and(|fa| fa.2 <= max_false_alarm))
                .min_by(|a, b| a.gamma.total_cmp(&b.gamma))
        })
        .min_by(|a, b| {
            let (ka, kb) = (key(a), key(b));
            ka.0.total_cmp(&kb.0)
                .then(ka.1.total_cmp(&kb.1))
                .then(ka.2.total_cmp(&kb.2))
        })
}

/// What the summary takes from one score (spec section 9): the rest of a score is kept in
/// the per-run results only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScoreFacts {
    pub false_alarm: bool,
    pub fa_episodes: u32,
    /// `None` in a run without an engaged fault.
    pub detected: Option<bool>,
    /// Detection latency, s.
    pub latency: Option<f64>,
}

impl ScoreFacts {
    pub fn of(score: &eha_sim::Score) -> Self {
        Self {
            false_alarm: score.false_alarm,
            fa_episodes: score.fa_episodes,
            detected: score.detected,
            latency: score.latency,
        }
    }
}

#[derive(Clone, Debug)]
struct Tally {
    fa_runs: u64,
    missed: u64,
    fa_episodes: u64,
    latency: Latencies,
    latency_max: f64,
}

/// One point's latencies in [`LATENCY_UNIT`]s: exact up to [`EXACT_LATENCIES`] of them, then
/// in an HdrHistogram (module docs).
#[derive(Clone, Debug)]
enum Latencies {
    Exact(Vec<u32>),
    Histogram(Box<Histogram<u32>>),
}

impl Latencies {
    /// A histogram over 1 us to 1000 s at 3 significant digits.
    fn histogram() -> Box<Histogram<u32>> {
        Box::new(
            Histogram::new_with_bounds(1, 1_000_000_000, 3)
                .expect("static histogram bounds are valid"),
        )
    }

    /// Take in a latency of `units` (at least 1).
    fn record(&mut self, units: u64) {
        match self {
            Latencies::Exact(values) if values.len() < EXACT_LATENCIES => {
                // Saturated at the histogram's top, as the histogram does.
                values.push(units.min(1_000_000_000) as u32);
            }
            Latencies::Exact(values) => {
                let mut histogram = Self::histogram();
                for &v in values.iter() {
                    histogram.saturating_record(u64::from(v));
                }
                histogram.saturating_record(units);
                *self = Latencies::Histogram(histogram);
            }
            Latencies::Histogram(histogram) => histogram.saturating_record(units),
        }
    }

    fn is_empty(&self) -> bool {
        match self {
            Latencies::Exact(values) => values.is_empty(),
            Latencies::Histogram(histogram) => histogram.is_empty(),
        }
    }

    /// The values at the quantiles `qs` by nearest rank (the `ceil(q n)`-th smallest, at
    /// least the first), as HdrHistogram ranks them; exact while the values are kept.
    fn at_quantiles<const N: usize>(&self, qs: [f64; N]) -> [u64; N] {
        match self {
            Latencies::Exact(values) => {
                let mut sorted = values.clone();
                sorted.sort_unstable();
                let n = sorted.len();
                qs.map(|q| {
                    let rank = ((q.min(1.0) * n as f64).ceil() as usize).clamp(1, n);
                    u64::from(sorted[rank - 1])
                })
            }
            Latencies::Histogram(histogram) => qs.map(|q| histogram.value_at_quantile(q)),
        }
    }
}

/// Accumulates run records into per-(detector, threshold) summaries.
#[derive(Clone, Debug)]
pub struct Summary {
    detectors: Vec<DetectorName>,
    points: Vec<(f64, u32)>,
    /// Detector-major: `tallies[d * points + p]`.
    tallies: Vec<Tally>,
    runs: u64,
    fault_runs: u64,
    diverged: u64,
    healthy_time: f64,
}

impl Summary {
    pub fn new(detectors: &[DetectorName], grid: &Grid) -> Self {
        let points: Vec<_> = grid.points().collect();
        let tally = Tally {
            fa_runs: 0,
            missed: 0,
            fa_episodes: 0,
            latency: Latencies::Exact(Vec::new()),
            latency_max: 0.0,
        };
        Self {
            detectors: detectors.to_vec(),
            tallies: vec![tally; detectors.len() * points.len()],
            points,
            runs: 0,
            fault_runs: 0,
            diverged: 0,
            healthy_time: 0.0,
        }
    }

    /// Add one run. Diverged runs are only counted.
    pub fn add(&mut self, record: &RunRecord) {
        let outcome = &record.outcome;
        let diverged = outcome.diverged.is_some();
        self.add_run(diverged, outcome.engaged.is_some(), outcome.healthy_time);
        if diverged {
            return;
        }
        for (d, det) in outcome.detectors.iter().enumerate() {
            debug_assert_eq!(det.id, self.detectors[d]);
            for (p, score) in det.scores.iter().enumerate() {
                self.add_score(d * self.points.len() + p, &ScoreFacts::of(score));
            }
        }
    }

    /// Add one run's own facts, without its scores: the first half of [`Summary::add`] for
    /// results read back from files. The run's scores go to [`Summary::add_score`], unless
    /// the run diverged. Runs must come in run-id order for the healthy time to add up to
    /// the same bits as [`Summary::add`].
    pub fn add_run(&mut self, diverged: bool, fault_engaged: bool, healthy_time: f64) {
        if diverged {
            self.diverged += 1;
            return;
        }
        self.runs += 1;
        self.fault_runs += u64::from(fault_engaged);
        self.healthy_time += healthy_time;
    }

    /// Add one score of a counted run, at `index` from [`Summary::index_of`].
    pub fn add_score(&mut self, index: usize, score: &ScoreFacts) {
        let tally = &mut self.tallies[index];
        tally.fa_runs += u64::from(score.false_alarm);
        tally.fa_episodes += u64::from(score.fa_episodes);
        if score.detected == Some(false) {
            tally.missed += 1;
        }
        if let Some(latency) = score.latency {
            let units = (latency / LATENCY_UNIT).round().max(1.0) as u64;
            tally.latency.record(units);
            tally.latency_max = tally.latency_max.max(latency);
        }
    }

    /// Where the scores of `detector` at `(gamma, n_c)` are tallied; `None` when the
    /// summary has no such detector or grid point.
    pub fn index_of(&self, detector: &str, gamma: f64, n_c: u32) -> Option<usize> {
        let d = self.detectors.iter().position(|id| id == detector)?;
        let p = self
            .points
            .iter()
            .position(|&(g, n)| g.to_bits() == gamma.to_bits() && n == n_c)?;
        Some(d * self.points.len() + p)
    }

    /// [`Summary::index_of`], trying first the index after `last`: rows read back in grid
    /// order then cost one comparison each instead of a search of the grid.
    pub fn index_after(
        &self,
        last: Option<usize>,
        detector: &str,
        gamma: f64,
        n_c: u32,
    ) -> Option<usize> {
        let next = last.map_or(0, |i| (i + 1) % self.tallies.len().max(1));
        let points = self.points.len();
        if points > 0 && next < self.tallies.len() {
            let (g, n) = self.points[next % points];
            if g.to_bits() == gamma.to_bits()
                && n == n_c
                && self.detectors[next / points] == detector
            {
                return Some(next);
            }
        }
        self.index_of(detector, gamma, n_c)
    }

    /// Runs counted so far (not diverged).
    pub fn runs(&self) -> u64 {
        self.runs
    }

    /// Runs that diverged so far.
    pub fn diverged(&self) -> u64 {
        self.diverged
    }

    /// One row per detector and threshold, detector-major, grid order within.
    pub fn rows(&self) -> Vec<SummaryRow> {
        let mut rows = Vec::with_capacity(self.tallies.len());
        for (d, detector) in self.detectors.iter().enumerate() {
            for (p, &(gamma, n_c)) in self.points.iter().enumerate() {
                let t = &self.tallies[d * self.points.len() + p];
                let latency = (!t.latency.is_empty()).then(|| {
                    let [p50, p95, p99] = t
                        .latency
                        .at_quantiles([0.5, 0.95, 0.99])
                        .map(|units| units as f64 * LATENCY_UNIT);
                    [p50, p95, p99, t.latency_max]
                });
                rows.push(SummaryRow {
                    detector: detector.clone(),
                    gamma,
                    n_c,
                    runs: self.runs,
                    fault_runs: self.fault_runs,
                    diverged: self.diverged,
                    fa_runs: t.fa_runs,
                    fa: wilson95(t.fa_runs, self.runs),
                    missed: t.missed,
                    md: wilson95(t.missed, self.fault_runs),
                    latency,
                    fa_episodes: t.fa_episodes,
                    healthy_hours: self.healthy_time / 3600.0,
                });
            }
        }
        rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eha_sim::{DetectorOutcome, Outcome, PlantKind, Scenario, Score};

    fn pi() -> DetectorName {
        DetectorName::new("pi").unwrap()
    }

    fn record(latency: Option<f64>, engaged: bool, false_alarm: bool, diverged: bool) -> RunRecord {
        let score = Score {
            gamma: 1.0,
            n_c: 1,
            detected: engaged.then_some(latency.is_some()),
            latency,
            false_alarm,
            fa_episodes: u32::from(false_alarm) * 2,
            fa_time: 0.0,
            fall: None,
            clear_after_release: None,
        };
        let divergence = eha_plant::Divergence {
            t: 1.0,
            reason: eha_plant::DivergenceReason::NonFinite,
        };
        RunRecord {
            run_id: 0,
            scenario: Scenario::paper(PlantKind::Reduced),
            outcome: Outcome {
                engaged: engaged.then_some(20.0),
                released: None,
                diverged: diverged.then_some(divergence),
                samples: 40_000,
                healthy_time: 1800.0,
                detectors: vec![DetectorOutcome {
                    id: pi(),
                    peak_ratio: None,
                    scores: vec![score],
                    fa_gammas: vec![None],
                }],
            },
        }
    }

    #[test]
    fn counts_probabilities_and_percentiles() {
        let mut s = Summary::new(&[pi()], &Grid::default());
        // 100 fault runs detected with latencies 1..=100 ms, 10 missed, 90 fault-free of which
        // 9 false-alarm, and 3 diverged.
        for i in 1..=100 {
            s.add(&record(Some(f64::from(i) * 1e-3), true, false, false));
        }
        for _ in 0..10 {
            s.add(&record(None, true, false, false));
        }
        for i in 0..90 {
            s.add(&record(None, false, i % 10 == 0, false));
        }
        for _ in 0..3 {
            s.add(&record(None, false, true, true));
        }
        let row = &s.rows()[0];
        assert_eq!((row.runs, row.fault_runs, row.diverged), (200, 110, 3));
        assert_eq!((row.fa_runs, row.missed, row.fa_episodes), (9, 10, 18));
        let (fa, lo, hi) = row.fa.unwrap();
        assert!((fa - 0.045).abs() < 1e-12 && lo < fa && hi > fa);
        assert_eq!(row.fa, wilson95(9, 200));
        assert_eq!(row.md, wilson95(10, 110));
        let [p50, p95, p99, max] = row.latency.unwrap();
        // Nearest rank over 1..=100 ms: 50, 95, 99 ms, exactly (to the microsecond's
        // rounding) while a point holds fewer than `EXACT_LATENCIES`.
        for (got, want) in [(p50, 0.050), (p95, 0.095), (p99, 0.099), (max, 0.100)] {
            assert!((got - want).abs() <= 1e-12, "{got} vs {want}");
        }
        assert!(
            (row.healthy_hours - 100.0).abs() < 1e-9,
            "200 runs of half an hour"
        );
        assert!((row.fa_per_hour().unwrap() - 0.18).abs() < 1e-12);
    }

    #[test]
    fn percentiles_are_the_nearest_rank_exactly_then_within_the_histograms_resolution() {
        // xorshift64: latencies of 1 ms to 10 s in microseconds, with repeats.
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut draw = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            1_000 + (x % 10_000) * (1 + x % 1_000)
        };
        let qs = [0.0, 0.001, 0.5, 0.95, 0.99, 1.0];
        for n in [
            1,
            2,
            3,
            20,
            99,
            1_000,
            EXACT_LATENCIES,
            EXACT_LATENCIES + 1,
            40_000,
        ] {
            let values: Vec<u64> = (0..n).map(|_| draw()).collect();
            let mut kept = Latencies::Exact(Vec::new());
            for &v in &values {
                kept.record(v);
            }
            assert_eq!(
                matches!(kept, Latencies::Exact(_)),
                n <= EXACT_LATENCIES,
                "kept exactly up to the limit, n = {n}"
            );
            let mut sorted = values.clone();
            sorted.sort_unstable();
            let got = kept.at_quantiles(qs);
            for (q, got) in qs.into_iter().zip(got) {
                // The `ceil(q n)`-th smallest, at least the first.
                let want = sorted[((q * n as f64).ceil() as usize).clamp(1, n) - 1];
                if n <= EXACT_LATENCIES {
                    assert_eq!(got, want, "q {q}, n {n}");
                } else {
                    // HdrHistogram: never below, at most 0.1 % above (its smallest value
                    // reported as the lowest equivalent at q = 0).
                    let near = got.abs_diff(want) as f64 <= 1e-3 * want as f64;
                    assert!(
                        near && (got >= want || q == 0.0),
                        "q {q}, n {n}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn chooses_the_smallest_gamma_per_n_c_then_the_fewest_misses() {
        let row = |gamma, n_c, fa_hi, md, p95| SummaryRow {
            detector: pi(),
            gamma,
            n_c,
            runs: 100,
            fault_runs: 50,
            diverged: 0,
            fa_runs: 0,
            fa: Some((0.0, 0.0, fa_hi)),
            missed: 0,
            md: Some((md, md, md)),
            latency: Some([0.0, p95, 0.0, 0.0]),
            fa_episodes: 0,
            healthy_hours: 1.0,
        };
        let rows = [
            row(1.0, 1, 0.20, 0.00, 0.01),
            row(2.0, 1, 0.04, 0.10, 0.02),
            row(3.0, 1, 0.01, 0.30, 0.03),
            row(1.0, 10, 0.08, 0.02, 0.03),
            row(1.5, 10, 0.03, 0.05, 0.04),
        ];
        let pick = |target| choose_threshold(&rows, "pi", target).map(|r| (r.gamma, r.n_c));
        assert_eq!(
            pick(0.05),
            Some((1.5, 10)),
            "md 0.05 at n_c = 10 beats md 0.10 at n_c = 1"
        );
        assert_eq!(pick(0.035), Some((1.5, 10)));
        assert_eq!(pick(0.02), Some((3.0, 1)));
        assert_eq!(pick(0.001), None);
        assert_eq!(choose_threshold(&rows, "fo", 1.0), None, "no rows of fo");
    }

    #[test]
    fn facts_added_one_by_one_give_the_same_rows_as_whole_records() {
        let records: Vec<RunRecord> = (0..40)
            .map(|i| {
                record(
                    (i % 3 == 0).then_some(f64::from(i) * 1e-3),
                    i % 2 == 0,
                    i % 5 == 0,
                    i % 13 == 0,
                )
            })
            .collect();
        let mut whole = Summary::new(&[pi()], &Grid::default());
        let mut facts = whole.clone();
        let (gamma, n_c) = Grid::default().points().next().unwrap();
        let index = facts.index_of("pi", gamma, n_c).unwrap();
        for r in &records {
            whole.add(r);
            let o = &r.outcome;
            facts.add_run(o.diverged.is_some(), o.engaged.is_some(), o.healthy_time);
            if o.diverged.is_none() {
                facts.add_score(index, &ScoreFacts::of(&o.detectors[0].scores[0]));
            }
        }
        assert_eq!(whole.rows(), facts.rows());
        assert!(whole.rows()[0].diverged > 0 && whole.rows()[0].fa_runs > 0);
        assert_eq!(facts.index_of("fo", gamma, n_c), None);
        assert_eq!(facts.index_of("pi", gamma + 1.0, n_c), None);
    }

    #[test]
    fn index_after_is_index_of_whatever_the_last_index() {
        let fo = DetectorName::new("fo").unwrap();
        let grid = Grid {
            gammas: vec![0.5, 1.0, 1.5, 2.0],
            confirmations: vec![1, 5],
        };
        let s = Summary::new(&[pi(), fo], &grid);
        let keys: Vec<(&str, f64, u32)> = ["pi", "fo"]
            .into_iter()
            .flat_map(|d| grid.points().map(move |(g, n)| (d, g, n)))
            .chain([("pi", 3.0, 1), ("pi", 1.0, 2), ("eq10", 1.0, 1)])
            .collect();
        let lasts = (0..=s.tallies.len() + 1).map(Some).chain([None]);
        for last in lasts {
            for &(d, g, n) in &keys {
                assert_eq!(
                    s.index_after(last, d, g, n),
                    s.index_of(d, g, n),
                    "{last:?} {d} {g} {n}"
                );
            }
        }
        // In grid order every row is the one after the last.
        let mut last = None;
        for (i, &(d, g, n)) in keys[..2 * 8].iter().enumerate() {
            assert_eq!(s.index_after(last, d, g, n), Some(i));
            last = Some(i);
        }
    }

    #[test]
    fn no_fault_runs_means_no_missed_detection_probability() {
        let mut s = Summary::new(&[pi()], &Grid::default());
        s.add(&record(None, false, false, false));
        let row = &s.rows()[0];
        assert_eq!(row.md, None);
        assert_eq!(row.latency, None);
        assert_eq!(row.fa, Some((0.0, 0.0, wilson95(0, 1).unwrap().2)));
    }
}
