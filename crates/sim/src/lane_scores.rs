//! The scoring of [`BATCH`] runs at once, one run per lane: what each run's [`Scorer`]s do in
//! [`crate::run`], with the common sample tested for every lane together.
//!
//! Most samples change nothing in a scorer but, where alarms are false, maybe the peak ratio:
//! every grid point at rest and the estimate within the lowest threshold. The lanes keep, per
//! detector, the peak ratios and whether each lane's scorer rests ([`Scorer::rests`]) as
//! arrays, test every lane in one pass without branches, and call [`Scorer::tally`] only for
//! the lanes that fail the test; the engagement (when the fault engaged) is the run's, kept
//! once per lane. `lanes_are_the_scorers_bit_for_bit` checks the outcome against the
//! scorers fed one run at a time.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use eha_plant::Phase;

use crate::batch::BATCH;
use crate::decision::Grid;
use crate::detectors::DetectorId;
use crate::run::DetectorOutcome;
use crate::scenario::{PlantKind, Scenario};
use crate::score::{Region, Scorer, not_above, within};

/// One detector's scoring in every lane.
#[derive(Clone, Debug)]
struct Bank {
    id: DetectorId,
    scorers: Vec<Scorer>,
    /// Bit `i`: lane `i`'s scorer [`Scorer::rests`], outside a release and after one.
    rests: u32,
    rests_released: u32,
    /// Peak ratio so far where alarms are false; NaN before the first such sample (`max`
    /// then takes the first ratio, as `Scorer` does from `None`).
    peak: [f64; BATCH],
    /// [`floor_factor`] of `peak`.
    floor: [f64; BATCH],
    /// Bit `i` of `saturated[k]`: lane `i`'s scorer is [`Scorer::saturated`] in regions of
    /// the `k`-th kind ([`KINDS`]); samples it would only count are counted in `pending`.
    saturated: [u32; 3],
    pending: [u64; BATCH],
}

/// The kinds of region (`Region::kind`): where alarms are false, the fault window, the grace
/// time after a release.
const KINDS: [(bool, bool); 3] = [(false, true), (true, false), (false, false)];

impl Bank {
    /// Lane `i`'s masks from its scorer, after a call of [`Scorer::tally`].
    fn read(&mut self, i: usize) {
        let scorer = &self.scorers[i];
        let bit = 1 << i;
        let set = |mask: &mut u32, on: bool| *mask = *mask & !bit | if on { bit } else { 0 };
        set(&mut self.rests, scorer.rests(false));
        set(&mut self.rests_released, scorer.rests(true));
        for (mask, kind) in self.saturated.iter_mut().zip(KINDS) {
            set(mask, scorer.saturated() == Some(kind));
        }
    }

    /// Hand lane `i`'s counted samples to its scorer.
    fn hand_over(&mut self, i: usize) {
        self.scorers[i].count_saturated(self.pending[i]);
        self.pending[i] = 0;
    }
}

/// A factor `c` of the peak ratio `peak` such that `|f_hat| <= fl(c * bound)`, with that
/// product at least `16 * MIN_POSITIVE`, proves `fl(|f_hat| / bound) <= peak`, so that `max`
/// keeps the peak and no division is needed; NaN (which proves nothing) where the reasoning
/// needs care. The proof: for a normal `peak`, `fl(c * bound) <= peak * bound * (1 - 8 eps)
/// (1 + eps/2)^2 < peak * bound` (two roundings of at most half an ulp each), so the exact
/// quotient is below `peak` and, rounding being monotone and `peak` a float, so is its
/// rounding; a bound of zero or below, or NaN, gives no product in range, and an infinite
/// one a quotient of 0 (or NaN), which `max` ignores. `Scorer::update_peak` reasons the same
/// way, with the factor in the per-sample work.
fn floor_factor(peak: f64) -> f64 {
    if (f64::MIN_POSITIVE..f64::INFINITY).contains(&peak) {
        peak * (1.0 - 8.0 * f64::EPSILON)
    } else {
        f64::NAN
    }
}

/// Every detector's scoring for [`BATCH`] runs.
#[derive(Clone, Debug)]
pub(crate) struct ScoreLanes {
    banks: Vec<Bank>,
    gamma_min: f64,
    gamma_max: f64,
    // Per lane: the run's load bounds and grace time, its samples where alarms are false, and
    // the fault's engagement time once it engaged.
    k_max: [f64; BATCH],
    f_0max: [f64; BATCH],
    t_grace: [f64; BATCH],
    healthy: [u64; BATCH],
    t_on: [Option<f64>; BATCH],
}

impl ScoreLanes {
    /// Scoring at every point of `grid` for each of `ids`, for the runs of `batch` (at most
    /// [`BATCH`]) in lanes from lane 0.
    pub(crate) fn new(batch: &[&Scenario], ids: &[DetectorId], grid: &Grid) -> Self {
        // Idle lanes (past the runs) score nothing; any scenario fills their settings.
        let idle = Scenario::paper(PlantKind::Full);
        let lane = |i: usize| batch.get(i).copied().unwrap_or(&idle);
        let scorer = Scorer::new(grid, lane(0).t_s);
        Self {
            banks: ids
                .iter()
                .map(|&id| Bank {
                    id,
                    scorers: vec![scorer.clone(); BATCH],
                    rests: if scorer.rests(false) { !0 } else { 0 },
                    rests_released: if scorer.rests(true) { !0 } else { 0 },
                    peak: [f64::NAN; BATCH],
                    floor: [f64::NAN; BATCH],
                    saturated: [0; 3],
                    pending: [0; BATCH],
                })
                .collect(),
            gamma_min: scorer.gammas().0,
            gamma_max: scorer.gammas().1,
            k_max: std::array::from_fn(|i| lane(i).bounds.k_max),
            f_0max: std::array::from_fn(|i| lane(i).bounds.f_0max),
            t_grace: std::array::from_fn(|i| lane(i).t_grace),
            healthy: [0; BATCH],
            t_on: [None; BATCH],
        }
    }

    /// Score the sample at `t` of every lane whose bit is set in `live`: measurements `y`,
    /// the faults' `phases`, and `estimates[d]` of detector `d`, as each run's
    /// `Observer::score` does.
    // Inlined into `ObserverLanes::sample`, to be compiled for its instruction set.
    #[inline(always)]
    pub(crate) fn update(
        &mut self,
        t: f64,
        y: &[f64; BATCH],
        phases: &[Phase; BATCH],
        live: u32,
        estimates: &[[f64; BATCH]],
    ) {
        // Lane masks are bits of a `u32`, built by loops without branches that vectorise.
        let mut bound = [0.0; BATCH];
        for i in 0..BATCH {
            // `LoadBounds::at`.
            bound[i] = self.k_max[i] * y[i].abs() + self.f_0max[i];
        }
        let mut region = [Region::Healthy; BATCH];
        // An alarm would be false (the sample counts towards the peak and the healthy time);
        // the sample follows a release; the other kinds of region.
        let (mut is_false, mut released) = (0u32, 0u32);
        for i in 0..BATCH {
            region[i] = Region::of(phases[i], t, self.t_grace[i]);
            let (f, r) = match region[i] {
                Region::Healthy => (true, false),
                Region::Fault { t_on } => {
                    if live >> i & 1 != 0 {
                        self.t_on[i] = Some(t_on);
                    }
                    (false, false)
                }
                Region::Grace { .. } => (false, true),
                Region::Released { .. } => (true, true),
            };
            is_false |= u32::from(f) << i;
            released |= u32::from(r) << i;
        }
        // Fault window: neither false nor after a release; grace: after one, not false.
        let kinds = [is_false, !is_false & !released, !is_false & released];
        is_false &= live;
        for i in 0..BATCH {
            self.healthy[i] += u64::from(is_false >> i & 1);
        }
        for (bank, f_hat) in self.banks.iter_mut().zip(estimates) {
            let (mut moves, mut above, mut above_all) = (0u32, 0u32, 0u32);
            for i in 0..BATCH {
                let a = f_hat[i].abs();
                let floor = bank.floor[i] * bound[i];
                let stays = (floor >= 16.0 * f64::MIN_POSITIVE) & not_above(a, floor);
                moves |= u32::from(!stays) << i;
                above |= u32::from(!within(f_hat[i], self.gamma_min, bound[i])) << i;
                // `Scorer::tally`'s test for a sample it only counts.
                let exceeds = (bound[i] >= 0.0) & (a > self.gamma_max * bound[i]);
                above_all |= u32::from(exceeds) << i;
            }
            // The peak moves seldom: divide only in the lanes where it may.
            let mut moves = moves & is_false;
            while moves != 0 {
                let i = moves.trailing_zeros() as usize;
                moves &= moves - 1;
                bank.peak[i] = bank.peak[i].max(f_hat[i].abs() / bound[i]);
                bank.floor[i] = floor_factor(bank.peak[i]);
            }
            let saturated = (0..3).fold(0, |m, k| m | bank.saturated[k] & kinds[k]);
            let counted = live & saturated & above_all;
            for i in 0..BATCH {
                bank.pending[i] += u64::from(counted >> i & 1);
            }
            let rests = bank.rests & !released | bank.rests_released & released;
            let mut busy = live & !counted & (above | !rests);
            while busy != 0 {
                let i = busy.trailing_zeros() as usize;
                busy &= busy - 1;
                bank.hand_over(i);
                bank.scorers[i].tally(t, f_hat[i], bound[i], region[i], |_, _| {});
                bank.read(i);
            }
        }
    }

    /// Lane `i`'s samples where an alarm would be false.
    pub(crate) fn healthy_samples(&self, i: usize) -> u64 {
        self.healthy[i]
    }

    /// Lane `i`'s outcome per detector, as `Observer::finish` gives it.
    pub(crate) fn outcomes(&mut self, i: usize) -> Vec<DetectorOutcome> {
        let mut outcomes = Vec::with_capacity(self.banks.len());
        for bank in &mut self.banks {
            bank.hand_over(i);
            outcomes.push(DetectorOutcome {
                id: bank.id,
                // Some sample counted towards the peak exactly when one counted as healthy.
                peak_ratio: (self.healthy[i] > 0).then_some(bank.peak[i]),
                scores: bank.scorers[i].scores_given(self.t_on[i]),
            });
        }
        outcomes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lanes fed estimates that walk below and above every threshold through every phase of a
    /// fault (engaged, released, missed), NaN now and then, long runs above every threshold,
    /// one lane always below, with lanes stopping at different samples: each lane's outcome
    /// is that of its own scorers fed its samples.
    #[test]
    fn lanes_are_the_scorers_bit_for_bit() {
        let grid = Grid {
            gammas: vec![1.0, 1.25, 1.5, 2.0],
            confirmations: vec![1, 3, 10],
        };
        let ids = [DetectorId::Pi, DetectorId::Fo];
        let base = Scenario::paper(PlantKind::Full);
        let batch: Vec<Scenario> = (0..BATCH - 2)
            .map(|i| Scenario {
                t_grace: 0.2 + 0.05 * i as f64,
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
        let (mut shortcuts, mut tallied, mut saturated) = (0u64, 0u64, 0u64);
        for k in 0..n {
            let t = k as f64 * t_s;
            let live: [bool; BATCH] =
                std::array::from_fn(|i| i < batch.len() && k < n - 300 * i as u64);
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
            let y: [f64; BATCH] = std::array::from_fn(|_| 0.3 * (next() - 0.5));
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
            lanes.update(t, &y, &phases, live_bits, &estimates);
            for i in (0..batch.len()).filter(|&i| live[i]) {
                let bound = batch[i].bounds.at(y[i]);
                let region = Region::of(phases[i], t, batch[i].t_grace);
                healthy[i] +=
                    u64::from(matches!(region, Region::Healthy | Region::Released { .. }));
                for (d, scorer) in scalar[i].iter_mut().enumerate() {
                    let after_release =
                        matches!(region, Region::Grace { .. } | Region::Released { .. });
                    let quiet = scorer.rests(after_release)
                        && within(estimates[d][i], scorer.gammas().0, bound);
                    shortcuts += u64::from(quiet);
                    tallied += u64::from(!quiet);
                    saturated += u64::from(scorer.saturated().is_some());
                    scorer.update(t, estimates[d][i], bound, region);
                }
            }
        }
        assert!(
            shortcuts > 50_000 && tallied > 15_000 && saturated > 5_000,
            "{shortcuts} {tallied} {saturated}"
        );
        for i in 0..batch.len() {
            assert_eq!(lanes.healthy_samples(i), healthy[i], "lane {i}");
            let want: Vec<DetectorOutcome> = ids
                .iter()
                .zip(&scalar[i])
                .map(|(&id, scorer)| DetectorOutcome {
                    id,
                    peak_ratio: scorer.peak_ratio(),
                    scores: scorer.scores(),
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
