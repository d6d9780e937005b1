//! The scoring of [`BATCH`] runs at once, one run per lane: what each run's [`Scorer`]s do in
//! `run`, with the common sample tested for every lane together.
//!
//! Most samples change nothing in a scorer but, where alarms are false, maybe the peak ratio:
//! every grid point at rest and the estimate within the lowest threshold. The lanes keep, per
//! detector, the peak ratios and whether each lane's scorer rests ([`Scorer::rests`]) as
//! arrays, test every lane in one pass without branches, and call [`Scorer::tally`] only for
//! the lanes that fail the test; the engagement (when the fault engaged) is the run's, kept
//! once per lane. Every test of a sample is the scalar scorer's own function ([`LoadBounds::at`],
//! `exceeds`, `sound`, `keeps_peak`, `not_above`), so the lanes decide with the scorer's
//! thresholds and margins. `lanes_are_the_scorers_bit_for_bit` checks the outcome against the
//! scorers fed one run at a time.
//!
//! The per-sample work is kept to what changes from one sample to the next:
//! - a lane's [`Region`] changes only where its fault's phase does (a few times a run) or its
//!   grace time ends, so it is kept, with its masks, and worked out again only then, found by
//!   a pass that compares each lane's kind of phase with the last one's;
//! - each lane's estimate is tested once, against its own thresholds: where its scorer is
//!   settled ([`Scorer::settled`]: at the last sample's level), the band between the
//!   gammas around it (a sample within it is then only counted), the lowest threshold
//!   elsewhere (a sample within it then changes nothing in a resting scorer);
//! - the healthy samples and the samples a settled scorer only counts are counted as runs
//!   ([`Runs`]), which change only where a lane's bit flips;
//! - a lane that fails the test is not handed to its scorer there and then: from that sample
//!   on, its estimates are kept (with every lane's bound and time, as rows of at most
//!   [`DEFER`] samples) and its scorer takes them in one after another, through
//!   [`Scorer::feed`] (which counts, passes over or tallies each as the test here and
//!   [`Scorer::tally`] would), when the rows are full, before a region changes or a lane
//!   stops, and before the outcomes are read. Where the estimates wander across a fine grid a
//!   lane fails the test at sample after sample; handed over one sample at a time, lane
//!   after lane, the 64 scorers' states (a histogram and a difference array per `n_c`, 11 KiB
//!   a scorer on `tune.toml`'s grid) and branches crowded one another out, and a tally cost
//!   half as much again as with the scorer's state and branches its own. What each scorer is
//!   fed, and in what order, is unchanged, so the results are.
//!
//! `docs/engine.md` has what these cost and saved.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use eha_plant::Phase;

use super::BATCH;
use crate::decision::{Grid, LoadBounds, exceeds};
use crate::detectors::DetectorName;
use crate::run::DetectorOutcome;
use crate::scenario::{PlantKind, Scenario};
use crate::score::{Region, Scorer, keeps_peak, not_above, peak_floor, sound};

/// Per-lane counts of the samples in which a lane's bit was set, kept as runs: a count moves
/// only where the lane's bit flips, so a sample in which no bit flips costs one comparison
/// for every lane rather than an addition per lane.
#[derive(Clone, Debug)]
struct Runs {
    /// The bits of the last sample counted.
    on: u32,
    /// Per lane: the sample at which its current run of set bits started, and the samples of
    /// its runs before that one.
    since: [u64; BATCH],
    before: [u64; BATCH],
}

impl Runs {
    const NONE: Self = Self {
        on: 0,
        since: [0; BATCH],
        before: [0; BATCH],
    };

    /// Count the sample numbered `k` (from 0) in the lanes whose bit is set in `on`.
    #[inline(always)]
    fn count(&mut self, k: u64, on: u32) {
        let mut flips = self.on ^ on;
        while flips != 0 {
            let i = flips.trailing_zeros() as usize;
            flips &= flips - 1;
            if on >> i & 1 != 0 {
                self.since[i] = k;
            } else {
                self.before[i] += k - self.since[i];
            }
        }
        self.on = on;
    }

    /// Lane `i`'s count after `n` samples.
    fn total(&self, i: usize, n: u64) -> u64 {
        let run = if self.on >> i & 1 != 0 {
            n - self.since[i]
        } else {
            0
        };
        self.before[i] + run
    }

    /// Lane `i`'s count after `n` samples, and start it again from zero.
    fn take(&mut self, i: usize, n: u64) -> u64 {
        let total = self.total(i, n);
        (self.before[i], self.since[i]) = (0, n);
        total
    }
}

/// One detector's scoring in every lane.
#[derive(Clone, Debug)]
struct Bank {
    id: DetectorName,
    scorers: Vec<Scorer>,
    /// Bit `i`: lane `i`'s scorer [`Scorer::rests`], outside a release and after one.
    rests: u32,
    rests_released: u32,
    /// Peak ratio so far where alarms are false; NaN before the first such sample (`max`
    /// then takes the first ratio, as `Scorer` does from `None`).
    peak: [f64; BATCH],
    /// [`peak_floor`] of `peak`.
    floor: [f64; BATCH],
    /// Bit `i` of `settled[k]`: lane `i`'s scorer is [`Scorer::settled`] in regions of the
    /// `k`-th kind ([`KINDS`]), in the band `band_lo[i]`, `band_hi[i]`; samples it would
    /// only count are counted in `pending`.
    settled: [u32; 3],
    band_lo: [f64; BATCH],
    band_hi: [f64; BATCH],
    pending: Runs,
    /// Per lane, the threshold factors its estimate is tested against: where its scorer is
    /// settled in the lane's kind of region, its band (a sample within it is only counted);
    /// elsewhere the grid's lowest and infinity (a sample within the lowest leaves a resting
    /// scorer as it is). Kept where either changes ([`Bank::select`]), so that the pass over
    /// every lane tests each estimate once for both.
    gamma: [f64; BATCH],
    gamma_hi: [f64; BATCH],
    /// Bit `i`: lane `i`'s samples from row `first[i]` of the rows kept ([`Rows`]) on are
    /// for its scorer to take in at the next [`ScoreLanes::flush`], not tested here.
    deferred: u32,
    first: [usize; BATCH],
    /// The estimates of the rows kept, row by row.
    f_hat: Vec<[f64; BATCH]>,
}

/// The kinds of region (`Region::kind`): where alarms are false, the fault window, the grace
/// time after a release.
const KINDS: [(bool, bool); 3] = [(false, true), (true, false), (false, false)];

impl Bank {
    /// Lane `i`'s masks and threshold from its scorer, after a call of [`Scorer::tally`], in
    /// a region of the `kind`-th kind ([`KINDS`]).
    fn read(&mut self, i: usize, kind: usize, gamma_min: f64) {
        let scorer = &self.scorers[i];
        let bit = 1 << i;
        let set = |mask: &mut u32, on: bool| *mask = *mask & !bit | if on { bit } else { 0 };
        set(&mut self.rests, scorer.rests(false));
        set(&mut self.rests_released, scorer.rests(true));
        let settled = scorer.settled();
        for (mask, kind) in self.settled.iter_mut().zip(KINDS) {
            set(mask, settled.is_some_and(|s| s.kind == kind));
        }
        if let Some(band) = settled {
            (self.band_lo[i], self.band_hi[i]) = (band.lo, band.hi);
        }
        self.select(i, kind, gamma_min);
    }

    /// Lane `i`'s threshold factors ([`Bank::gamma`]) in a region of the `kind`-th kind,
    /// with the grid's lowest `gamma_min`.
    fn select(&mut self, i: usize, kind: usize, gamma_min: f64) {
        let settled = self.settled[kind] >> i & 1 != 0;
        (self.gamma[i], self.gamma_hi[i]) = if settled {
            (self.band_lo[i], self.band_hi[i])
        } else {
            (gamma_min, f64::INFINITY)
        };
    }

    /// Hand lane `i`'s counted samples, after `n` samples, to its scorer.
    fn hand_over(&mut self, i: usize, n: u64) {
        self.scorers[i].count_settled(self.pending.take(i, n));
    }
}

/// The kind of a fault's phase. A fault's phase only moves forward (pending, then engaged and
/// released, or missed) and keeps its times within a kind, so a lane whose phase is of the
/// kind it was at the last sample has the phase it had.
#[inline(always)]
fn kind_of(phase: &Phase) -> u8 {
    match phase {
        Phase::Pending => 0,
        Phase::Engaged { .. } => 1,
        Phase::Released { .. } => 2,
        Phase::Missed => 3,
    }
}

/// No kind of phase: a lane's region is worked out at its first sample.
const NO_KIND: u8 = u8::MAX;

/// Every detector's scoring for [`BATCH`] runs.
#[derive(Clone, Debug)]
pub(crate) struct ScoreLanes {
    banks: Vec<Bank>,
    gamma_min: f64,
    // Per lane: the run's load bounds and grace time.
    k_max: [f64; BATCH],
    f_0max: [f64; BATCH],
    t_grace: [f64; BATCH],
    /// Samples scored so far.
    samples: u64,
    /// Per lane: the region of the last sample, its kind (an index of [`KINDS`]), and the
    /// kind of phase it came from.
    region: [Region; BATCH],
    kind: [usize; BATCH],
    phase_kind: [u8; BATCH],
    /// The phases' epoch at the last sample (`PlantSample::phase_epoch`): while it stays, no
    /// phase changed and the pass comparing each lane's kind of phase is skipped (a costly
    /// pass: the phases are 24-byte enums, read lane by lane).
    epoch: u64,
    /// Bits of the lanes whose region is one where an alarm is false; after a release; the
    /// grace time after one.
    is_false: u32,
    released: u32,
    grace: u32,
    /// The earliest [`Region::grace_end`] of the lanes in their grace time (infinite for
    /// none): the next time some lane's region changes with no change of phase.
    grace_end: f64,
    /// Samples where an alarm would be false, in live lanes.
    healthy: Runs,
    /// Bit `i`: lane `i`'s fault engaged in a sample it was live, at `t_on[i]` (faults engage
    /// once a run).
    engaged: u32,
    t_on: [f64; BATCH],
    rows: Rows,
}

/// The samples kept since a lane's scorer was last handed its own ([`Bank::deferred`]): their
/// number, the first one's number, the lanes live in them (the same in all), their times
/// and bounds, row by row.
#[derive(Clone, Debug)]
struct Rows {
    len: usize,
    k0: u64,
    live: u32,
    t: [f64; DEFER],
    bound: Vec<[f64; BATCH]>,
}

/// The most samples kept before the scorers take them in: a scorer that [`Scorer::tally`]
/// would take in sample by sample, one lane after another, takes in each of its lane's
/// samples since the first it had to in one go, its state and branches its own meanwhile
/// (`benches/README.md`, "Scorers in a stretch").
const DEFER: usize = 32;

impl ScoreLanes {
    /// Scoring at every point of `grid` for each of `ids`, for the runs of `batch` (at most
    /// [`BATCH`]) in lanes from lane 0.
    pub(crate) fn new(batch: &[&Scenario], ids: &[DetectorName], grid: &Grid) -> Self {
        // Idle lanes (past the runs) score nothing; any scenario fills their settings.
        let idle = Scenario::paper(PlantKind::Full);
        let lane = |i: usize| batch.get(i).copied().unwrap_or(&idle);
        let scorer = Scorer::new(grid, lane(0).t_s);
        Self {
            banks: ids
                .iter()
                .map(|id| Bank {
                    id: id.clone(),
                    scorers: (0..BATCH)
                        .map(|i| scorer.clone().with_grace(lane(i).t_grace))
                        .collect(),
                    rests: if scorer.rests(false) { !0 } else { 0 },
                    rests_released: if scorer.rests(true) { !0 } else { 0 },
                    peak: [f64::NAN; BATCH],
                    floor: [f64::NAN; BATCH],
                    settled: [0; 3],
                    band_lo: [f64::NAN; BATCH],
                    band_hi: [f64::NAN; BATCH],
                    pending: Runs::NONE,
                    gamma: [scorer.gamma_min(); BATCH],
                    gamma_hi: [f64::INFINITY; BATCH],
                    deferred: 0,
                    first: [0; BATCH],
                    f_hat: vec![[0.0; BATCH]; DEFER],
                })
                .collect(),
            gamma_min: scorer.gamma_min(),
            k_max: std::array::from_fn(|i| lane(i).bounds.k_max),
            f_0max: std::array::from_fn(|i| lane(i).bounds.f_0max),
            t_grace: std::array::from_fn(|i| lane(i).t_grace),
            samples: 0,
            region: [Region::Healthy; BATCH],
            kind: [0; BATCH],
            phase_kind: [NO_KIND; BATCH],
            epoch: u64::MAX,
            is_false: 0,
            released: 0,
            grace: 0,
            grace_end: f64::INFINITY,
            healthy: Runs::NONE,
            engaged: 0,
            t_on: [f64::NAN; BATCH],
            rows: Rows {
                len: 0,
                k0: 0,
                live: 0,
                t: [f64::NAN; DEFER],
                bound: vec![[f64::NAN; BATCH]; DEFER],
            },
        }
    }

    /// Score the sample at `t` of every lane whose bit is set in `live`: measurements `y`,
    /// the faults' `phases` with their epoch (a number that changes wherever some phase may
    /// have changed), and `estimates[d]` of detector `d`, as each run's `Observer::score`
    /// does. Samples come in order of time, and a lane that stops being live does not come
    /// back, as a run's samples do.
    // Inlined into `ObserverLanes::sample`, to be compiled for its instruction set.
    #[inline(always)]
    pub(crate) fn update(
        &mut self,
        t: f64,
        y: &[f64; BATCH],
        (phases, epoch): (&[Phase; BATCH], u64),
        live: u32,
        estimates: &[[f64; BATCH]],
    ) {
        // Lane masks are bits of a `u32`, built by loops without branches that vectorise.
        let k = self.samples;
        self.samples += 1;
        let mut bound = [0.0; BATCH];
        // Lanes with a bound of zero or above: elsewhere (below zero, or NaN) no estimate is
        // within a threshold nor above every one (`within`, `Scorer::tally`).
        let mut sounds = 0u32;
        for i in 0..BATCH {
            let bounds = LoadBounds {
                k_max: self.k_max[i],
                f_0max: self.f_0max[i],
            };
            bound[i] = bounds.at(y[i]);
            sounds |= u32::from(sound(bound[i])) << i;
        }
        let mut changed = 0u32;
        if epoch != self.epoch {
            self.epoch = epoch;
            for i in 0..BATCH {
                changed |= u32::from(kind_of(&phases[i]) != self.phase_kind[i]) << i;
            }
        }
        // Released lanes pass their grace time in order of `grace_end`: some lane's `t <
        // grace_end` (`Region::of`) fails.
        if not_above(self.grace_end, t) {
            changed |= self.grace;
        }
        // The rows kept are of one region per lane and one set of live lanes.
        if self.rows.len > 0 && (changed != 0 || live != self.rows.live) {
            self.flush();
        }
        if changed != 0 {
            self.regions(t, phases, changed);
        }
        let (is_false, released) = (self.is_false, self.released);
        // Fault window: neither false nor after a release; grace: after one, not false.
        let kinds = [is_false, !is_false & !released, self.grace];
        self.engaged |= live & kinds[1];
        let is_false = is_false & live;
        self.healthy.count(k, is_false);
        let mut deferred = 0;
        for (bank, f_hat) in self.banks.iter_mut().zip(estimates) {
            // The estimate may move the peak (it is not proved within the floor); it is above
            // the lane's threshold (`Bank::gamma`), and not above its upper one.
            let (mut moves, mut over, mut under) = (0u32, 0u32, 0u32);
            for i in 0..BATCH {
                let a = f_hat[i].abs();
                moves |= u32::from(!keeps_peak(a, bank.floor[i], bound[i])) << i;
                over |= u32::from(exceeds(a, bank.gamma[i], bound[i])) << i;
                under |= u32::from(not_above(a, bank.gamma_hi[i] * bound[i])) << i;
            }
            let settled = (0..3).fold(0, |m, k| m | bank.settled[k] & kinds[k]);
            // Where the scorer is settled, within its band (a sample `Scorer::tally` would
            // only count: `Settled::holds`); elsewhere, not within the lowest threshold.
            let over = over & sounds | !sounds & !settled;
            let counted = live & !bank.deferred & settled & over & under;
            bank.pending.count(k, counted);
            // The peak moves seldom: divide only in the lanes where it may.
            let mut moves = moves & is_false;
            while moves != 0 {
                let i = moves.trailing_zeros() as usize;
                moves &= moves - 1;
                bank.peak[i] = bank.peak[i].max(f_hat[i].abs() / bound[i]);
                bank.floor[i] = peak_floor(bank.peak[i]);
            }
            // A settled scorer does not rest (its last sample is above level 0): there
            // `over | !rests` holds.
            let rests = bank.rests & !released | bank.rests_released & released;
            let mut busy = live & !bank.deferred & !counted & (over | !rests);
            while busy != 0 {
                let i = busy.trailing_zeros() as usize;
                busy &= busy - 1;
                bank.hand_over(i, k + 1);
                bank.deferred |= 1 << i;
                bank.first[i] = self.rows.len;
            }
            deferred |= bank.deferred;
        }
        if deferred != 0 {
            let rows = &mut self.rows;
            if rows.len == 0 {
                (rows.k0, rows.live) = (k, live);
            }
            rows.t[rows.len] = t;
            rows.bound[rows.len] = bound;
            for (bank, f_hat) in self.banks.iter_mut().zip(estimates) {
                bank.f_hat[rows.len] = *f_hat;
            }
            rows.len += 1;
            if rows.len == DEFER {
                self.flush();
            }
        }
    }

    /// Hand every deferred lane's scorer its samples kept ([`Bank::deferred`]), and take its
    /// masks and thresholds anew.
    #[inline(never)]
    fn flush(&mut self) {
        let rows = &self.rows;
        for bank in &mut self.banks {
            let mut lanes = bank.deferred;
            bank.deferred = 0;
            while lanes != 0 {
                let i = lanes.trailing_zeros() as usize;
                lanes &= lanes - 1;
                let (scorer, region) = (&mut bank.scorers[i], self.region[i]);
                for r in bank.first[i]..rows.len {
                    let k = rows.k0 + r as u64;
                    scorer.feed(k, rows.t[r], bank.f_hat[r][i], rows.bound[r][i], region);
                }
                bank.read(i, self.kind[i], self.gamma_min);
            }
        }
        self.rows.len = 0;
    }

    /// Work out again the region of the lanes whose bit is set in `lanes`, from their
    /// `phases` at `t`.
    #[cold]
    #[inline(never)]
    fn regions(&mut self, t: f64, phases: &[Phase; BATCH], lanes: u32) {
        let mut lanes = lanes;
        while lanes != 0 {
            let i = lanes.trailing_zeros() as usize;
            lanes &= lanes - 1;
            let region = Region::of(phases[i], t, self.t_grace[i]);
            // An alarm would be false; the sample follows a release.
            let (f, r) = match region {
                Region::Healthy => (true, false),
                Region::Fault { t_on } => {
                    self.t_on[i] = t_on;
                    (false, false)
                }
                Region::Grace { .. } => (false, true),
                Region::Released { .. } => (true, true),
            };
            let bit = 1 << i;
            let set = |mask: &mut u32, on: bool| *mask = *mask & !bit | if on { bit } else { 0 };
            set(&mut self.is_false, f);
            set(&mut self.released, r);
            set(&mut self.grace, r & !f);
            // `KINDS`' order: where alarms are false, the fault window, the grace time.
            let kind = if f {
                0
            } else if r {
                2
            } else {
                1
            };
            for bank in &mut self.banks {
                bank.select(i, kind, self.gamma_min);
            }
            self.region[i] = region;
            self.kind[i] = kind;
            self.phase_kind[i] = kind_of(&phases[i]);
        }
        let mut grace = self.grace;
        self.grace_end = f64::INFINITY;
        while grace != 0 {
            let i = grace.trailing_zeros() as usize;
            grace &= grace - 1;
            if let Region::Grace { t_off } = self.region[i] {
                let end = Region::grace_end(t_off, self.t_grace[i]);
                self.grace_end = self.grace_end.min(end);
            }
        }
    }

    /// Lane `i`'s samples where an alarm would be false.
    pub(crate) fn healthy_samples(&self, i: usize) -> u64 {
        self.healthy.total(i, self.samples)
    }

    /// Lane `i`'s outcome per detector, as `Observer::finish` gives it.
    pub(crate) fn outcomes(&mut self, i: usize) -> Vec<DetectorOutcome> {
        if self.rows.len > 0 {
            self.flush();
        }
        let healthy = self.healthy_samples(i);
        let t_on = (self.engaged >> i & 1 != 0).then_some(self.t_on[i]);
        let mut outcomes = Vec::with_capacity(self.banks.len());
        for bank in &mut self.banks {
            bank.hand_over(i, self.samples);
            outcomes.push(DetectorOutcome {
                id: bank.id.clone(),
                // Some sample counted towards the peak exactly when one counted as healthy.
                peak_ratio: (healthy > 0).then_some(bank.peak[i]),
                scores: bank.scorers[i].scores_given(t_on),
                fa_gammas: bank.scorers[i].fa_gammas(),
            });
        }
        outcomes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decision::LoadBounds;
    use crate::score::within;

    /// Lanes fed estimates that walk below and above every threshold through every phase of a
    /// fault (engaged, released, missed), NaN now and then, long runs above every threshold,
    /// one lane always below, bounds below zero (always in one lane, now and then in another)
    /// or NaN (a NaN measurement now and then), with lanes stopping at different samples:
    /// each lane's outcome is that of its own scorers fed its samples.
    #[test]
    fn lanes_are_the_scorers_bit_for_bit() {
        let grid = Grid {
            gammas: vec![1.0, 1.25, 1.5, 2.0],
            confirmations: vec![1, 3, 10],
        };
        let ids = ["pi", "fo"].map(|n| DetectorName::new(n).unwrap());
        let base = Scenario::paper(PlantKind::Full);
        let batch: Vec<Scenario> = (0..BATCH - 2)
            .map(|i| Scenario {
                t_grace: 0.2 + 0.05 * i as f64,
                bounds: LoadBounds {
                    // `k_max * |y|` is up to 0.75 N.
                    f_0max: match i {
                        7 => -20.0,
                        8 => -0.4,
                        _ => base.bounds.f_0max,
                    },
                    ..base.bounds
                },
                ..base
            })
            .collect();
        let refs: Vec<&Scenario> = batch.iter().collect();
        let mut lanes = ScoreLanes::new(&refs, &ids, &grid);
        let mut scalar: Vec<Vec<Scorer>> = (0..batch.len())
            .map(|_| ids.iter().map(|_| Scorer::new(&grid, base.t_s)).collect())
            .collect();
        let mut healthy = vec![0u64; batch.len()];
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (n, t_s) = (6000u64, base.t_s);
        let (mut shortcuts, mut tallied, mut saturated, mut partial) = (0u64, 0u64, 0u64, 0u64);
        let (mut epoch, mut last_phases) = (0u64, [Phase::Pending; BATCH]);
        for k in 0..n {
            let t = k as f64 * t_s;
            let live: [bool; BATCH] =
                std::array::from_fn(|i| i < batch.len() && k < n - 150 * i as u64);
            // Engaged from 1 s + i/10 s for 1.5 s, lane 3's fault never engages.
            let phases: [Phase; BATCH] = std::array::from_fn(|i| {
                let (on, off) = (1.0 + 0.1 * i as f64, 2.5 + 0.1 * i as f64);
                match () {
                    _ if i == 3 && t >= off => Phase::Missed,
                    _ if i == 3 || t < on => Phase::Pending,
                    _ if t < off => Phase::Engaged { since: on, at: 0.0 },
                    _ => Phase::Released { since: on, at: off },
                }
            });
            let y: [f64; BATCH] = std::array::from_fn(|i| {
                let y = 0.3 * (next() - 0.5);
                if i == 9 && k % 97 == 5 { f64::NAN } else { y }
            });
            let estimates: Vec<[f64; BATCH]> = (0..ids.len())
                .map(|d| {
                    std::array::from_fn(|i| {
                        let u = next();
                        let burst = (k as usize + 37 * i + 11 * d) % 211 < 25;
                        let size = match () {
                            // A lane that never leaves rest, through a release.
                            _ if i == 5 => 20.0 * u,
                            _ if u < 0.002 => f64::NAN,
                            _ if burst => 150.0 + 150.0 * u,
                            _ if (2000..2600).contains(&k) && i % 2 == 0 => 400.0,
                            _ => 95.0 * u,
                        };
                        if k % 2 == 0 { size } else { -size }
                    })
                })
                .collect();
            let live_bits = (0..BATCH).map(|i| u32::from(live[i]) << i).sum();
            // The epoch moves only where a phase changed, as the plant's lanes may have it.
            if phases != last_phases {
                epoch += 1;
                last_phases = phases;
            }
            lanes.update(t, &y, (&phases, epoch), live_bits, &estimates);
            for i in (0..batch.len()).filter(|&i| live[i]) {
                let bound = batch[i].bounds.at(y[i]);
                let region = Region::of(phases[i], t, batch[i].t_grace);
                healthy[i] +=
                    u64::from(matches!(region, Region::Healthy | Region::Released { .. }));
                for (d, scorer) in scalar[i].iter_mut().enumerate() {
                    let after_release =
                        matches!(region, Region::Grace { .. } | Region::Released { .. });
                    let quiet = scorer.rests(after_release)
                        && within(estimates[d][i], scorer.gamma_min(), bound);
                    shortcuts += u64::from(quiet);
                    tallied += u64::from(!quiet);
                    let band = scorer.settled();
                    saturated += u64::from(band.is_some_and(|b| b.hi.is_infinite()));
                    partial += u64::from(band.is_some_and(|b| b.hi.is_finite()));
                    scorer.update(t, estimates[d][i], bound, region);
                }
            }
        }
        assert!(
            shortcuts > 50_000 && tallied > 15_000 && saturated > 5_000 && partial > 1_000,
            "{shortcuts} {tallied} {saturated} {partial}"
        );
        for i in 0..batch.len() {
            assert_eq!(lanes.healthy_samples(i), healthy[i], "lane {i}");
            let want: Vec<DetectorOutcome> = ids
                .iter()
                .zip(&scalar[i])
                .map(|(id, scorer)| DetectorOutcome {
                    id: id.clone(),
                    peak_ratio: scorer.peak_ratio(),
                    scores: scorer.scores(),
                    fa_gammas: scorer.fa_gammas(),
                })
                .collect();
            let got = lanes.outcomes(i);
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(
                    g.peak_ratio.map(f64::to_bits),
                    w.peak_ratio.map(f64::to_bits),
                    "lane {i}"
                );
            }
            assert_eq!(got, want, "lane {i}");
        }
    }
}
