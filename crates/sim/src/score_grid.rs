//! Today's scorer until the grid-free one (`score.rs`) replaced it, kept as the tests' oracle:
//! one tally per grid point, fed one sample at a time (with the shortcuts it had). The
//! grid-free [`super::Scorer`] must score exactly as this one on every grid point.

use super::{Region, Score, keeps_peak, not_above, peak_floor, sound, within};
use crate::decision::{Decision, Grid, exceeds};

/// Running tally of one grid point.
#[derive(Clone, Copy, Debug)]
struct Tally {
    decision: Decision,
    alarm: bool,
    false_alarm: bool,
    detected_at: Option<f64>,
    fall: Option<f64>,
    clear_after_release: Option<f64>,
    fa_samples: u64,
    fa_episodes: u32,
}

/// Feed the sample `(t, f_hat, bound)` to every tally, in a region inside the fault window
/// (`FAULT`) or not, where an alarm is false (`FALSE`) or not, after a release at `release`
/// (if any). Returns whether every tally is at rest afterwards.
#[inline(always)]
fn tally_all<const FAULT: bool, const FALSE: bool>(
    tallies: &mut [Tally],
    (t, f_hat, bound): (f64, f64, f64),
    release: Option<f64>,
    mut alarm_out: impl FnMut(usize, bool),
) -> bool {
    let mut quiet = true;
    for (i, tally) in tallies.iter_mut().enumerate() {
        let alarm = tally.decision.update(f_hat, bound);
        alarm_out(i, alarm);
        if FAULT {
            if alarm {
                if tally.detected_at.is_none() {
                    tally.detected_at = Some(t);
                }
                tally.fall = None;
            } else if tally.alarm && tally.detected_at.is_some() {
                tally.fall = Some(t);
            }
        }
        if let Some(t_off) = release
            && tally.clear_after_release.is_none()
            && !alarm
        {
            tally.clear_after_release = Some((t - t_off).max(0.0));
        }
        let false_now = FALSE && alarm;
        if false_now {
            tally.fa_samples += 1;
            if !tally.false_alarm {
                tally.fa_episodes += 1;
            }
        }
        tally.false_alarm = false_now;
        tally.alarm = alarm;
        quiet &= tally.decision.at_rest() && !alarm;
    }
    quiet
}

/// Scores one detector's estimates at every point of a grid, sample by sample.
///
/// A sample usually changes nothing: every point at rest and the estimate within the lowest
/// threshold. [`GridScorer::update_with`] sees that with one comparison (and the lanes test it for
/// every lane at once); and when the alarms are settled (`Settled`: those on
/// below the estimate, those off above it, nothing else to record) it only counts the
/// sample; otherwise it runs one loop per kind of region. `update_is_the_reference_update`
/// checks that this decides and scores exactly as the plain loop over every point with every
/// branch.
#[derive(Clone, Debug)]
pub(crate) struct GridScorer {
    tallies: Vec<Tally>,
    t_s: f64,
    engaged: bool,
    t_on: Option<f64>,
    peak_ratio: Option<f64>,
    /// [`peak_floor`] of the peak ratio.
    peak_floor: f64,
    /// The smallest `gamma` of the grid.
    gamma_min: f64,
    /// Every tally is at rest: no run of exceedances, no alarm (so no false alarm either).
    quiet: bool,
    /// Every tally has its clearance after release: a release has nothing left to record.
    cleared: bool,
    /// The tallies are settled in a band ([`Settled`]): a sample of its kind within the band
    /// then only lengthens the runs of exceedances of the alarms that are on and, where
    /// alarms are false, their false alarms. Such samples are counted in `pending` and
    /// applied at the next other sample.
    settled: Option<Settled>,
    pending: u64,
}

/// Some tallies' alarms on and settled, the others off and at rest, in a region of the kind
/// `kind` (`Region::kind`): every alarm on has its `gamma` at most `lo`, its run of
/// exceedances confirmed and, inside the fault window, its detection; every alarm off has
/// its `gamma` at least `hi`, no exceedance being counted and, after a release, its
/// clearance. An estimate `lo * bound < |f_hat| <= hi * bound` (bound at zero or above) then
/// changes nothing but counts. Every alarm on (`hi` infinite) is the saturated scorer, where
/// the estimate sits above every threshold through a detection or a false alarm; alarms on
/// below the estimate and off above it are a partial detection or a sustained false alarm
/// at the low thresholds, which on `campaigns/bench.toml` are four in five of the samples
/// that are neither at rest nor saturated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Settled {
    pub(crate) kind: (bool, bool),
    pub(crate) lo: f64,
    pub(crate) hi: f64,
}

impl Settled {
    /// `|f_hat|` is within the band, for a bound of zero or above (NaN is not).
    #[inline(always)]
    pub(crate) fn holds(&self, f_hat: f64, bound: f64) -> bool {
        let a = f_hat.abs();
        sound(bound) & exceeds(a, self.lo, bound) & not_above(a, self.hi * bound)
    }
}

impl GridScorer {
    pub fn new(grid: &Grid, t_s: f64) -> Self {
        let tallies = grid
            .points()
            .map(|(gamma, n_c)| Tally {
                decision: Decision::new(gamma, n_c),
                alarm: false,
                false_alarm: false,
                detected_at: None,
                fall: None,
                clear_after_release: None,
                fa_samples: 0,
                fa_episodes: 0,
            })
            .collect::<Vec<_>>();
        Self {
            gamma_min: grid.gammas.iter().copied().fold(f64::INFINITY, f64::min),
            settled: None,
            pending: 0,
            // `all` of no tallies.
            cleared: tallies.is_empty(),
            tallies,
            t_s,
            engaged: false,
            t_on: None,
            peak_ratio: None,
            peak_floor: f64::NAN,
            quiet: true,
        }
    }

    /// Feed the sample at `t` (s): the estimate (N), the bound (N) and the sample's region.
    /// Calls `alarm(i, a_k)` for each grid point `i`, for traces.
    pub fn update(&mut self, t: f64, f_hat: f64, bound: f64, region: Region) {
        self.update_with(t, f_hat, bound, region, |_, _| {});
    }

    /// [`GridScorer::update`] that also reports each point's decision `a_k`.
    #[inline]
    pub fn update_with(
        &mut self,
        t: f64,
        f_hat: f64,
        bound: f64,
        region: Region,
        alarm_out: impl FnMut(usize, bool),
    ) {
        if region.alarm_is_false() {
            self.update_peak(f_hat, bound);
        }
        if let Region::Fault { t_on } = region {
            self.engaged = true;
            self.t_on = Some(t_on);
        }
        self.tally(t, f_hat, bound, region, alarm_out);
    }

    /// The grid points' part of [`GridScorer::update_with`]: all of it but the peak ratio and the
    /// engagement, which the lanes (module `lanes::scores`) keep themselves.
    #[inline]
    pub(crate) fn tally(
        &mut self,
        t: f64,
        f_hat: f64,
        bound: f64,
        region: Region,
        mut alarm_out: impl FnMut(usize, bool),
    ) {
        let kind = region.kind();
        if let Some(settled) = self.settled
            && settled.kind == kind
            && settled.holds(f_hat, bound)
        {
            self.pending += 1;
            for (i, tally) in self.tallies.iter().enumerate() {
                alarm_out(i, tally.alarm);
            }
            return;
        }
        self.apply_pending();
        let release = region.release();
        // The common sample: every tally at rest and the estimate within the lowest
        // threshold, so within every threshold (`gamma * bound` grows with `gamma` for a bound
        // of either sign of zero or above), and no clearance time left to record: the loop
        // below would change nothing.
        if self.quiet && (release.is_none() || self.cleared) && within(f_hat, self.gamma_min, bound)
        {
            for i in 0..self.tallies.len() {
                alarm_out(i, false);
            }
            return;
        }
        // One loop per kind of region, so that the tally loop has no branch on the region.
        let tallies = &mut self.tallies;
        let sample = (t, f_hat, bound);
        self.quiet = match region {
            Region::Healthy => tally_all::<false, true>(tallies, sample, None, alarm_out),
            Region::Fault { .. } => tally_all::<true, false>(tallies, sample, None, alarm_out),
            Region::Grace { t_off } => {
                tally_all::<false, false>(tallies, sample, Some(t_off), alarm_out)
            }
            Region::Released { t_off } => {
                tally_all::<false, true>(tallies, sample, Some(t_off), alarm_out)
            }
        };
        self.cleared = self.tallies.iter().all(|t| t.clear_after_release.is_some());
        self.settled = self.settle(kind, release.is_some());
    }

    /// The band the tallies are settled in after a sample in a region of the kind `kind`
    /// (after a release if `released`), if they are ([`Settled`]) with some alarm on.
    fn settle(&self, kind: (bool, bool), released: bool) -> Option<Settled> {
        let (fault, _) = kind;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for t in &self.tallies {
            let gamma = t.decision.gamma;
            if t.alarm {
                // On: its run confirmed (the alarm says so), detected inside the window.
                if fault && t.detected_at.is_none() {
                    return None;
                }
                lo = lo.max(gamma);
            } else {
                if !t.decision.at_rest() || (released && t.clear_after_release.is_none()) {
                    return None;
                }
                hi = hi.min(gamma);
            }
        }
        (lo > f64::NEG_INFINITY && lo < hi).then_some(Settled { kind, lo, hi })
    }

    /// `peak = max(peak, |f_hat| / bound)`, dividing only when the sample may be a new peak
    /// ([`keeps_peak`]).
    #[inline]
    fn update_peak(&mut self, f_hat: f64, bound: f64) {
        let a = f_hat.abs();
        if keeps_peak(a, self.peak_floor, bound) {
            return;
        }
        let ratio = a / bound;
        let peak = self.peak_ratio.map_or(ratio, |p| p.max(ratio));
        self.peak_ratio = Some(peak);
        self.peak_floor = peak_floor(peak);
    }

    /// Apply the samples counted while settled: to the alarms that are on.
    fn apply_pending(&mut self) {
        if self.pending == 0 {
            return;
        }
        let Some(Settled {
            kind: (_, is_false),
            ..
        }) = self.settled
        else {
            unreachable!("samples are pending only while settled")
        };
        for tally in self.tallies.iter_mut().filter(|t| t.alarm) {
            tally.decision.exceed_for(self.pending);
            if is_false {
                tally.fa_samples += self.pending;
            }
        }
        self.pending = 0;
    }

    /// The largest `|F_hat| / bound` where an alarm would be false: the smallest `gamma`
    /// (at `n_c = 1`) that keeps the run free of false alarms. `None` when no sample was
    /// healthy.
    pub fn peak_ratio(&self) -> Option<f64> {
        self.peak_ratio
    }

    /// The scores at every grid point, in grid order.
    pub fn scores(&self) -> Vec<Score> {
        self.scores_given(self.t_on)
    }

    /// [`GridScorer::scores`] of a run whose fault engaged at `t_on` (`None`: never), for the
    /// lanes, which feed the scorer only [`GridScorer::tally`].
    pub(crate) fn scores_given(&self, t_on: Option<f64>) -> Vec<Score> {
        // `engaged` and `t_on` are set together, on every sample in the fault window.
        let engaged = t_on.is_some();
        // Samples counted while settled where alarms are false are false-alarm time of the
        // alarms that are on.
        let pending_false = match self.settled {
            Some(Settled {
                kind: (_, true), ..
            }) => self.pending,
            _ => 0,
        };
        self.tallies
            .iter()
            .map(|t| Score {
                gamma: t.decision.gamma,
                n_c: t.decision.n_c,
                detected: engaged.then_some(t.detected_at.is_some()),
                latency: t.detected_at.zip(t_on).map(|(t_det, t_on)| t_det - t_on),
                false_alarm: t.fa_episodes > 0,
                fa_episodes: t.fa_episodes,
                fa_time: (t.fa_samples + if t.alarm { pending_false } else { 0 }) as f64 * self.t_s,
                fall: t.fall,
                clear_after_release: t.clear_after_release,
            })
            .collect()
    }
}

#[cfg(test)]
#[path = "score_grid_tests.rs"]
mod tests;
