//! Scoring of one run per detector and threshold (spec section 9), fed one sample at a time,
//! at a cost per sample that does not grow with the number of thresholds.
//!
//! A sample's estimate exceeds a threshold `gamma` when `|F_hat| > gamma * bound`
//! ([`exceeds`], in floating point). For a bound above zero that holds for every `gamma` up to
//! one float and for none above it, since the rounded product grows with `gamma`: the
//! sample's *critical gamma* `g_k`, found exactly with a few products (`critical`). So a
//! sample is one number, its *level* `l_k` (how many of the grid's gammas it exceeds: those
//! up to `g_k`), and the confirmed alarm at `n_c` is on at the gammas up to
//! `rho_k = min(g_j)` over the last `n_c` samples (a sliding minimum, kept in a monotone
//! queue), that is at the `L_k` lowest gammas, `L_k` the queue's lowest level. Every score of
//! a run then follows from a few per-run records of `L_k` per `n_c` (`Confirmed`), read at the
//! grid's gammas at the end:
//! - a detection at the `i`-th gamma iff `L_k > i` somewhere in the fault window, its latency
//!   from the record of the running maximum of `L_k` there (the times it first passes each
//!   new level);
//! - the fall from a stack of the window's suffix maxima (the last time `L_k > i`, and the
//!   next sample's time);
//! - the clearance after release from the record of the running minimum of `L_k` after it;
//! - false-alarm time from a histogram of `L_k` where alarms are false, and episodes from a
//!   difference array of its up-crossings (a rise from `z` to `z'` is an episode at the
//!   gammas `z..z'`).
//!
//! Samples within the grid's lowest threshold are level 0 and change nothing in a resting
//! scorer; samples in the band of a *settled* scorer (at the last sample's level, the
//! confirmed levels that lag rising as the older samples leave the windows; inside the fault
//! window only at a level it has reached before) are only counted, and applied in one go at
//! the next other sample. The lanes (module `lanes::scores`) test both for every lane at
//! once. Where the estimates drift across a fine grid, most samples are at the last one's
//! level but few windows of 20 are of one level: settling before the windows are spares most
//! of those samples a tally.
//!
//! The monotonicity holds for every bound of zero or above, NaN, and below zero but for a
//! zero estimate against a negative bound so small that `gamma * bound` rounds to `-0` at
//! some gammas only (below half the smallest subnormal over the gamma): campaigns have bounds
//! of `F_0MAX >= 1e-9` or above (or NaN), where it holds. `the_scorer_is_the_grid_scorer` checks the
//! scores against today's per-point scorer (`score_grid.rs`, the oracle) on every point.
//!
//! Besides the grid, the scorer keeps per `n_c` the largest `rho_k` where an alarm is false
//! ([`Scorer::fa_gammas`]): the run has a false alarm at exactly the gammas up to it, so
//! `tune` answers between grid points from it. It is clamped to the grid's range: a run
//! with none at the lowest gamma has none, one at the highest has the highest.

use std::cmp::Ordering;
use std::ops::Range;
use std::sync::Arc;

use eha_plant::Phase;

use crate::decision::{Grid, exceeds};

/// Where a sample falls with respect to the fault, which decides what an alarm there means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Region {
    /// No fault engaged yet (or none at all), or past the grace time after release: an alarm
    /// here is false.
    Healthy,
    /// Inside the fault window `[t_on, t_off)`: an alarm here is a detection.
    Fault { t_on: f64 },
    /// After release, before `t_off + t_grace`: alarms are neither false nor detections.
    Grace { t_off: f64 },
    /// Past the grace time after a release at `t_off`: an alarm here is false.
    Released { t_off: f64 },
}

impl Region {
    /// The region of the sample at `t` (s) given the fault's phase then, with alarms within
    /// `t_grace` (s) of a release neither false nor detections.
    pub fn of(phase: Phase, t: f64, t_grace: f64) -> Self {
        match phase {
            Phase::Pending | Phase::Missed => Region::Healthy,
            Phase::Engaged { since, .. } => Region::Fault { t_on: since },
            Phase::Released { at, .. } if t < Self::grace_end(at, t_grace) => {
                Region::Grace { t_off: at }
            }
            Phase::Released { at, .. } => Region::Released { t_off: at },
        }
    }

    /// The time (s) from which a release at `t_off` (s) is past its grace time `t_grace`
    /// (s): samples before it are in [`Region::Grace`]. The lanes keep it, so as to work a
    /// released lane's region out again only once it is due.
    pub(crate) fn grace_end(t_off: f64, t_grace: f64) -> f64 {
        t_off + t_grace - 1e-9
    }

    fn alarm_is_false(&self) -> bool {
        matches!(self, Region::Healthy | Region::Released { .. })
    }

    /// What the scoring of an alarm depends on: inside the fault window, and false.
    fn kind(&self) -> (bool, bool) {
        (matches!(self, Region::Fault { .. }), self.alarm_is_false())
    }

    fn release(&self) -> Option<f64> {
        match *self {
            Region::Grace { t_off } | Region::Released { t_off } => Some(t_off),
            _ => None,
        }
    }
}

/// The score of one run for one detector at one (gamma, n_c).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Score {
    pub gamma: f64,
    pub n_c: u32,
    /// Some alarm inside the fault window; `None` when no fault engaged in the run.
    pub detected: Option<bool>,
    /// First alarm in the window minus the engagement time, s.
    pub latency: Option<f64>,
    /// Some alarm where an alarm is false.
    pub false_alarm: bool,
    /// Rising edges of false alarms.
    pub fa_episodes: u32,
    /// Time spent in false alarm, s.
    pub fa_time: f64,
    /// Time at which the alarm fell back to 0 for good inside the fault window (it stayed off
    /// until release or the end of the run), s; `None` when it was on at the window's end.
    /// The paper's "decision back to 0 at about 27.15 s" is this time.
    pub fall: Option<f64>,
    /// Time from release until the alarm is off, s (0 when it is off at release).
    pub clear_after_release: Option<f64>,
}

/// `|f_hat| <= gamma * bound`, NaN within (NaN is above no threshold, as in
/// `Decision::update`), for a bound of zero or above: then within every larger `gamma`'s too.
#[inline(always)]
pub(crate) fn within(f_hat: f64, gamma: f64, bound: f64) -> bool {
    // `&` rather than `&&`: no branch, so that the lanes' test of every lane at once
    // vectorises.
    sound(bound) & not_above(f_hat.abs(), gamma * bound)
}

/// A bound the thresholds mean something against: zero or above. Below zero (a negative
/// `F_0MAX`) or NaN, no estimate is within a threshold nor in a settled band.
#[inline(always)]
pub(crate) fn sound(bound: f64) -> bool {
    bound >= 0.0
}

/// The floor factor of the peak ratio `peak` ([`keeps_peak`]); NaN, which proves nothing,
/// where the reasoning needs care (no peak yet, which is NaN or `None`, a peak that is
/// subnormal, zero or infinite). Computed once per new peak, by a scorer and by the lanes.
#[inline]
pub(crate) fn peak_floor(peak: f64) -> f64 {
    if (f64::MIN_POSITIVE..f64::INFINITY).contains(&peak) {
        peak * (1.0 - 8.0 * f64::EPSILON)
    } else {
        f64::NAN
    }
}

/// `|f_hat| = a` provably leaves the peak ratio whose floor factor is `floor` ([`peak_floor`])
/// as it is at `bound`: `fl(a / bound) <= peak`, so `max` keeps the peak and no division is
/// needed. The one test, for a scorer and for every lane at once.
///
/// The proof: with `c = fl(peak (1 - 8 eps))` for a normal `peak`, `a <= fl(c bound)`, and
/// that product at least `16 MIN_POSITIVE` (normal, so each rounding is relative), `fl(c
/// bound) <= peak bound (1 - 8 eps) (1 + eps/2)^2 < peak bound` (two roundings of at most half
/// an ulp each), so the exact quotient is below `peak` and, rounding being monotone and `peak`
/// a float, so is its rounding. A bound of zero or below, or NaN, gives no product in range;
/// an infinite one a quotient of 0 (or NaN), which `max` ignores; a NaN `a` passes, and `max`
/// ignores it too.
#[inline(always)]
pub(crate) fn keeps_peak(a: f64, floor: f64, bound: f64) -> bool {
    let product = floor * bound;
    (product >= 16.0 * f64::MIN_POSITIVE) & not_above(a, product)
}

/// `a` is not above `b`: `a <= b`, or either is NaN.
#[inline(always)]
pub(crate) fn not_above(a: f64, b: f64) -> bool {
    a.partial_cmp(&b) != Some(Ordering::Greater)
}

/// The largest float `gamma` in `[lo, hi)` with `|F_hat| = a` above `gamma * bound`, given
/// that it is above `lo * bound` and not above `hi * bound` (`0 < lo < hi`, finite, and the
/// bound above zero, where the test holds up to one float and not beyond). Positive floats
/// are ordered as their bits, so this is a bisection on the bits, started at the quotient
/// `a / bound`, which is within an ulp or two of the answer wherever the product is normal
/// (five products then, none branched on); elsewhere the bisection finds it in at most 63
/// more.
#[inline]
fn critical(a: f64, bound: f64, lo: f64, hi: f64) -> f64 {
    let above = |bits: u64| exceeds(a, f64::from_bits(bits), bound);
    let (mut lo, mut hi) = (lo.to_bits(), hi.to_bits());
    let guess = (a / bound).to_bits();
    // Most often the answer is within two floats of the quotient, and so of the five floats
    // from two below it to two above, the first is above and the last not: the answer is then
    // the first plus the number of the three between that are above (the test holds up to the
    // answer and not beyond). Five products and no branch on their outcomes, which are a coin
    // toss where the estimates are noise.
    if (guess >= lo + 2) & (guess + 2 <= hi) {
        let between =
            u64::from(above(guess - 1)) + u64::from(above(guess)) + u64::from(above(guess + 1));
        if above(guess - 2) & !above(guess + 2) {
            return f64::from_bits(guess - 2 + between);
        }
    }
    if guess > lo && guess < hi {
        // The answer is most often the guess or a neighbour: walk a step or two from it.
        if above(guess) {
            lo = guess;
            for _ in 0..2 {
                if hi - lo == 1 {
                    break;
                }
                if above(lo + 1) {
                    lo += 1;
                } else {
                    hi = lo + 1;
                }
            }
        } else {
            hi = guess;
            for _ in 0..2 {
                if hi - lo == 1 {
                    break;
                }
                if above(hi - 1) {
                    lo = hi - 1;
                } else {
                    hi -= 1;
                }
            }
        }
    }
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if above(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    f64::from_bits(lo)
}

/// A sample in the sliding minimum of one `n_c`: its critical gamma (capped at the grid's
/// highest) and level, and its number.
#[derive(Clone, Copy, Debug)]
struct Entry {
    g: f64,
    level: u32,
    k: u64,
}

/// A double-ended queue of entries as a vector and the index of its front: entries leave at
/// the front by moving that index, and the vector is compacted once the dead part is the
/// larger. Cheaper than a ring buffer for the few entries a window holds.
#[derive(Clone, Debug, Default)]
struct Window {
    entries: Vec<Entry>,
    front: usize,
}

impl Window {
    #[inline(always)]
    fn front(&self) -> Option<&Entry> {
        self.entries.get(self.front)
    }

    #[inline(always)]
    fn back(&self) -> Option<&Entry> {
        self.entries
            .last()
            .filter(|_| self.entries.len() > self.front)
    }

    #[inline(always)]
    fn pop_back(&mut self) {
        self.entries.pop();
        if self.entries.len() <= self.front {
            self.clear();
        }
    }

    #[inline(always)]
    fn pop_front(&mut self) {
        self.front += 1;
        if self.front == self.entries.len() {
            self.clear();
        } else if self.front >= 32 && 2 * self.front >= self.entries.len() {
            self.entries.drain(..self.front);
            self.front = 0;
        }
    }

    #[inline(always)]
    fn push_back(&mut self, entry: Entry) {
        self.entries.push(entry);
    }

    #[inline(always)]
    fn clear(&mut self) {
        self.entries.clear();
        self.front = 0;
    }
}

/// One confirmation count's state: the sliding minimum and the records the scores follow
/// from. Levels: `L` is the number of the grid's (sorted) gammas at which the confirmed
/// alarm is on, the `L` lowest.
#[derive(Clone, Debug)]
struct Confirmed {
    n_c: u32,
    /// The samples since the last one of level 0 that may yet be a window's minimum, in
    /// increasing `g` (and level), oldest first.
    queue: Window,
    /// `L` and `rho` of the last sample (0 and -inf at none).
    level: u32,
    /// `L` of the last sample where alarms are false (0 if it was not there).
    false_level: u32,
    /// False-alarm episodes: `episodes[i]` rises at each rise of `L` from below `i + 1` to
    /// above `i` where alarms are false, as a difference array (`+1` at the old level, `-1`
    /// at the new).
    rises: Vec<i64>,
    /// Samples where alarms are false per `L` (index 0 unused).
    false_samples: Vec<u64>,
    /// Largest `rho` where alarms are false (-inf: none above the lowest gamma).
    fa_gamma: f64,
    /// Largest `L` in the fault window, and the (level, time) at which it rose to each new
    /// level there.
    fault_max: u32,
    detections: Vec<(u32, f64)>,
    /// The fault window's suffix maxima of `L`: (level, time of the next sample in the
    /// window, NaN until it comes), levels decreasing from the bottom.
    falls: Vec<(u32, f64)>,
    /// Lowest `L` after a release (`u32::MAX`: none yet), and the (level, clearance time)
    /// at which it fell to each new low.
    clear_min: u32,
    clears: Vec<(u32, f64)>,
}

impl Confirmed {
    fn new(n_c: u32, levels: usize) -> Self {
        Self {
            n_c,
            queue: Window::default(),
            level: 0,
            false_level: 0,
            rises: vec![0; levels + 1],
            false_samples: vec![0; levels + 1],
            fa_gamma: f64::NEG_INFINITY,
            fault_max: 0,
            detections: Vec::new(),
            falls: Vec::new(),
            clear_min: u32::MAX,
            clears: Vec::new(),
        }
    }

    /// Take in the sample numbered `k`, of critical gamma `g` and level `level` (not 0),
    /// the run of samples above level 0 having started at `run_start`: its confirmed level.
    #[inline(always)]
    fn push(&mut self, entry: Entry, run_start: u64) -> (u32, f64) {
        if self.n_c == 1 {
            // The window is the sample: no queue (`apply_pending` keeps none either).
            return (entry.level, entry.g);
        }
        self.enqueue(entry);
        if entry.k + 1 >= run_start + u64::from(self.n_c) {
            let front = self
                .queue
                .front()
                .expect("the sample itself is in the window");
            (front.level, front.g)
        } else {
            (0, f64::NEG_INFINITY)
        }
    }

    /// Put `entry` at the back of the sliding minimum's queue: the entries it is not above
    /// leave (none of them can be a window's minimum again), and so do those older than the
    /// window.
    #[inline(always)]
    fn enqueue(&mut self, entry: Entry) {
        while self.queue.back().is_some_and(|e| e.g >= entry.g) {
            self.queue.pop_back();
        }
        self.queue.push_back(entry);
        let n_c = u64::from(self.n_c);
        while self.queue.front().is_some_and(|e| e.k + n_c <= entry.k) {
            self.queue.pop_front();
        }
    }

    /// Score the sample at `t` of confirmed level `level` (`rho` its confirmed ratio) in
    /// `region`.
    #[inline(always)]
    fn score(&mut self, t: f64, level: u32, rho: f64, region: Region) {
        self.level = level;
        if region.alarm_is_false() {
            if level > self.false_level {
                self.rises[self.false_level as usize] += 1;
                self.rises[level as usize] -= 1;
            }
            self.false_samples[level as usize] += 1;
            self.fa_gamma = self.fa_gamma.max(rho);
            self.false_level = level;
        } else {
            self.false_level = 0;
        }
        if let Region::Fault { .. } = region {
            if level > self.fault_max {
                self.fault_max = level;
                self.detections.push((level, t));
            }
            if let Some(top) = self.falls.last_mut()
                && top.1.is_nan()
            {
                top.1 = t;
            }
            if level > 0 {
                while self.falls.last().is_some_and(|e| e.0 <= level) {
                    self.falls.pop();
                }
                self.falls.push((level, f64::NAN));
            }
        }
        if let Some(t_off) = region.release()
            && level < self.clear_min
        {
            self.clear_min = level;
            self.clears.push((level, (t - t_off).max(0.0)));
        }
    }

    /// A sample of level 0 (so of confirmed level 0) at `t` in `region`.
    #[inline(always)]
    fn zero(&mut self, t: f64, region: Region) {
        self.queue.clear();
        self.score(t, 0, f64::NEG_INFINITY, region);
    }

    /// The queue's entry that is the window's minimum at sample `k` while samples of a band
    /// at `level` are counted after the last sample scored, if it is of a lower level (a
    /// sample before the band, still in the window until its number plus `n_c`): then the
    /// confirmed level is its level. The band's samples push no such entry out.
    fn lower_front(&self, k: u64, level: u32) -> Option<Entry> {
        let n_c = u64::from(self.n_c);
        self.queue.entries[self.queue.front..]
            .iter()
            .find(|e| e.k + n_c > k)
            .filter(|e| e.level < level)
            .copied()
    }

    /// Score `samples`, counted while settled in the band of `top`'s level (its top
    /// `top.g`), at which this `n_c`'s confirmed level is not yet: it is that of the queue's
    /// front while the front (a sample of a lower level before the band) is in the window, 0
    /// while the window reaches back past `run_start`, and the band's once neither holds. The
    /// samples of the band push no front out (their critical gammas are above every lower
    /// level's), so the fronts leave in turn, each at its sample's number plus `n_c`, and the
    /// samples score in as many stretches, the confirmed level rising from one to the next.
    /// Where alarms are false (`kind`, `Region::kind`) each stretch is false-alarm time at
    /// its level, with an episode where it rises, and its confirmed ratio (the front's
    /// critical gamma while a front holds, the band's top after, which raises no false-alarm
    /// gamma but a saturated band's, where it is exact: `Scorer::settle`) a candidate for the
    /// false-alarm gamma. In the fault window the rises stay within the window's highest
    /// level so far (`settle`), which records no detection, and of the falls' stack only the
    /// entry of the last level stays open, for the next sample scored to close; in the grace
    /// time a rise records nothing.
    fn catch_up(&mut self, samples: Range<u64>, top: Entry, run_start: u64, kind: (bool, bool)) {
        let (fault, is_false) = kind;
        let n_c = u64::from(self.n_c);
        let mut k = samples.start;
        while k < samples.end {
            // The fronts that left stay in the queue until `Scorer::apply_pending` enqueues
            // the band's stand-in, which drops them.
            let (level, rho, until) = if k + 1 < run_start + n_c {
                (0, f64::NEG_INFINITY, run_start + n_c - 1)
            } else {
                match self.lower_front(k, top.level) {
                    Some(e) => (e.level, e.g, e.k + n_c),
                    None => (top.level, top.g, samples.end),
                }
            };
            let until = until.min(samples.end);
            self.level = level;
            if is_false {
                if level > self.false_level {
                    self.rises[self.false_level as usize] += 1;
                    self.rises[level as usize] -= 1;
                }
                self.false_samples[level as usize] += until - k;
                self.fa_gamma = self.fa_gamma.max(rho);
                self.false_level = level;
            }
            k = until;
        }
        if fault && self.level > 0 {
            debug_assert!(self.level <= self.fault_max, "no detection while counted");
            // Each sample of the stretches closed the open entry (with its own time) and
            // replaced it: what stays is the last level's, open.
            while self.falls.last().is_some_and(|e| e.0 <= self.level) {
                self.falls.pop();
            }
            self.falls.push((self.level, f64::NAN));
        }
    }
}

/// The grid's gammas in order (ties kept: a sample exceeds both or neither) and a table that
/// finds a critical gamma's level ([`Levels::of`]) with a lookup and a comparison or two, in
/// place of a binary search over the gammas whose steps each wait on the last (where the
/// estimates wander between levels, no guess from the last sample's level saves it).
/// Positive floats are ordered as their bits, so the table cuts the bits from the lowest gamma
/// to the highest into at most `2^LEVEL_BUCKET_BITS` equal buckets and keeps, per bucket, the
/// number of gammas below it.
struct Levels {
    sorted: Vec<f64>,
    /// Bits of the lowest gamma, and the shift from bits above them to a bucket.
    base: u64,
    shift: u32,
    /// Per bucket, the number of gammas whose bits are below its first.
    starts: Vec<u32>,
}

/// The table's size: 4 096 buckets (16 KiB, one table for every scorer of the grid) give
/// every pair of `tune.toml`'s gammas (0.05 apart at 3, 1.7 %) and of a 1 000-point grid
/// log-spaced over 0.5-200 (1.2 %) buckets of their own, a bucket being 1/512 of a binade
/// (0.14-0.27 %) on a grid that spans up to 2^9; gammas closer than a bucket share one and
/// cost a comparison more each.
const LEVEL_BUCKET_BITS: u32 = 12;

/// The gammas and the table's size, not its thousands of entries: a scorer's `Debug` (in a
/// failed test's message, say) stays readable.
impl std::fmt::Debug for Levels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Levels")
            .field("sorted", &self.sorted)
            .field("buckets", &self.starts.len())
            .finish_non_exhaustive()
    }
}

impl Levels {
    fn new(sorted: Vec<f64>) -> Self {
        let base = sorted.first().map_or(0, |g| g.to_bits());
        let span = sorted.last().map_or(0, |g| g.to_bits()) - base;
        let shift = (u64::BITS - span.leading_zeros()).saturating_sub(LEVEL_BUCKET_BITS);
        let starts = (0..=span >> shift)
            .map(|j| sorted.partition_point(|g| g.to_bits() - base < j << shift) as u32)
            .collect();
        Self {
            sorted,
            base,
            shift,
            starts,
        }
    }

    /// The number of the gammas at or below `g`, a float from the lowest gamma to the
    /// highest (a critical gamma of [`Scorer::tally`]).
    #[inline]
    fn of(&self, g: f64) -> u32 {
        debug_assert!(g >= self.sorted[0] && g <= self.sorted[self.sorted.len() - 1]);
        let mut l = self.starts[((g.to_bits() - self.base) >> self.shift) as usize] as usize;
        while self.sorted.get(l).is_some_and(|&x| x <= g) {
            l += 1;
        }
        l as u32
    }
}

/// Scores one detector's estimates at every point of a grid, sample by sample, at a cost per
/// sample that does not depend on the number of gammas (module docs).
#[derive(Clone, Debug)]
pub struct Scorer {
    t_s: f64,
    /// The grid's points in order: (gamma's rank among the sorted gammas, index of its
    /// `n_c` in `confirmed`).
    points: Vec<(f64, u32, usize, usize)>,
    /// The gammas, increasing, and where each critical gamma's level starts; one for all
    /// the scorers of a grid.
    levels: Arc<Levels>,
    gamma_min: f64,
    gamma_max: f64,
    confirmed: Vec<Confirmed>,
    /// Samples known: taken in or counted. Those passed over at rest are not (the next one
    /// taken in tells how many there were).
    next: u64,
    /// Samples fed to [`Scorer::update`].
    fed: u64,
    /// The number of the first sample of the current run of samples above level 0.
    run_start: u64,
    /// Level of the last sample.
    level: u32,
    t_on: Option<f64>,
    peak_ratio: Option<f64>,
    /// [`peak_floor`] of the peak ratio.
    peak_floor: f64,
    /// Some sample came after a release, and every `n_c`'s alarm has been off since.
    cleared: bool,
    /// The scorer is settled in a band ([`Settled`]): samples of its kind within it are
    /// counted in `pending` and applied at the next other sample.
    settled: Option<Settled>,
    pending: u64,
    /// The grace time after a release is longer than every `n_c`'s window
    /// ([`Scorer::with_grace`]): no window where alarms are false reaches back into the fault
    /// window.
    isolated: bool,
}

/// The last sample at level `L`, in a region of the kind `kind` (`Region::kind`), and every
/// confirmed alarm at `L` too (the alarms at the gammas up to `lo` on, those above `hi` off)
/// or on its way there: an `n_c`'s confirmed level below `L` rises to it as the samples of
/// lower levels leave its window (`Scorer::apply_pending`). An
/// estimate `lo * bound < |f_hat| <= hi * bound` (bound at zero or above) is at that level
/// too, and changes nothing but counts (where alarms are false, false-alarm time at each
/// `n_c`'s confirmed level). `hi` is the grid's next gamma, or the
/// lowest false-alarm gamma of the `n_c`s where that is below it and a counted sample could
/// otherwise raise one (`Scorer::settle`). `hi` infinite is the saturated scorer, every alarm
/// on through a detection or a false alarm; otherwise a partial one.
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

impl Scorer {
    /// # Panics
    /// With a gamma that is not positive and finite.
    pub fn new(grid: &Grid, t_s: f64) -> Self {
        let mut sorted = grid.gammas.clone();
        assert!(
            sorted.iter().all(|g| g.is_finite() && *g > 0.0),
            "gammas must be positive and finite: {sorted:?}"
        );
        sorted.sort_by(f64::total_cmp);
        let points = grid
            .points()
            .map(|(gamma, n_c)| {
                let rank = sorted.partition_point(|&g| g < gamma);
                let c = grid.confirmations.iter().position(|&n| n == n_c).unwrap();
                (gamma, n_c, rank, c)
            })
            .collect();
        Self {
            t_s,
            points,
            gamma_min: sorted.first().copied().unwrap_or(f64::INFINITY),
            gamma_max: sorted.last().copied().unwrap_or(f64::INFINITY),
            confirmed: grid
                .confirmations
                .iter()
                .map(|&n_c| Confirmed::new(n_c, sorted.len()))
                .collect(),
            levels: Arc::new(Levels::new(sorted)),
            next: 0,
            fed: 0,
            run_start: 0,
            level: 0,
            t_on: None,
            peak_ratio: None,
            peak_floor: f64::NAN,
            cleared: grid.confirmations.is_empty(),
            settled: None,
            pending: 0,
            isolated: false,
        }
    }

    /// This scorer for runs whose grace time after a release is `t_grace` (s): when it
    /// outlasts every confirmation window, samples in a partial band inside the fault window
    /// can be counted (`settle`).
    pub fn with_grace(mut self, t_grace: f64) -> Self {
        let longest = self.confirmed.iter().map(|c| c.n_c).max().unwrap_or(0);
        // Samples before the first past the grace time, after the last in the window, with
        // a sample of margin for the times' rounding.
        self.isolated = t_grace > (f64::from(longest) + 2.0) * self.t_s;
        self
    }

    /// Feed the sample at `t` (s): the estimate (N), the bound (N) and the sample's region.
    #[inline]
    pub fn update(&mut self, t: f64, f_hat: f64, bound: f64, region: Region) {
        if region.alarm_is_false() {
            self.update_peak(f_hat, bound);
        }
        if let Region::Fault { t_on } = region {
            self.t_on = Some(t_on);
        }
        let k = self.fed;
        self.fed += 1;
        self.feed(k, t, f_hat, bound, region);
    }

    /// Take in the sample numbered `k` at `t`: all of [`Scorer::update`] but the peak ratio
    /// and the engagement, which the lanes (module `lanes::scores`) keep themselves; for a
    /// sample the lanes would have tested themselves, the same outcome as their test and
    /// [`Scorer::tally`]: counted where settled, passed over at rest, tallied otherwise.
    #[inline]
    pub(crate) fn feed(&mut self, k: u64, t: f64, f_hat: f64, bound: f64, region: Region) {
        if let Some(settled) = self.settled
            && settled.kind == region.kind()
            && settled.holds(f_hat, bound)
        {
            self.count_settled(1);
            return;
        }
        if self.rests(region.release().is_some()) && within(f_hat, self.gamma_min, bound) {
            return;
        }
        self.tally(k, t, f_hat, bound, region);
    }

    /// [`Scorer::update`] that also reports each point's decision `a_k` (for tests and
    /// traces: it costs a call per grid point).
    pub fn update_with(
        &mut self,
        t: f64,
        f_hat: f64,
        bound: f64,
        region: Region,
        mut alarm_out: impl FnMut(usize, bool),
    ) {
        self.update(t, f_hat, bound, region);
        for i in 0..self.points.len() {
            alarm_out(i, self.alarm(i));
        }
    }

    /// The decision `a_k` at grid point `i` after the last sample (false past the grid).
    pub fn alarm(&self, i: usize) -> bool {
        self.points.get(i).is_some_and(|&(_, _, rank, c)| {
            rank < self.confirmed_level(&self.confirmed[c]) as usize
        })
    }

    /// Take in the sample numbered `k` at `t`: all of [`Scorer::update`] but the peak ratio
    /// and the engagement, which the lanes (module `lanes::scores`) keep themselves. Samples
    /// between the last one known and `k` were at rest ([`Scorer::rests`]) and within the
    /// lowest threshold; samples counted while settled are handed over first.
    #[inline]
    pub(crate) fn tally(&mut self, k: u64, t: f64, f_hat: f64, bound: f64, region: Region) {
        if self.pending > 0 {
            self.apply_pending();
        }
        if k > self.next {
            // Passed over at rest: level 0, and the runs start again after them.
            self.run_start = k;
            self.level = 0;
            for c in &mut self.confirmed {
                c.queue.clear();
                (c.level, c.false_level) = (0, 0);
            }
        }
        self.next = k + 1;
        let a = f_hat.abs();
        let (g, level) = if !exceeds(a, self.gamma_min, bound) {
            (f64::NEG_INFINITY, 0)
        } else if exceeds(a, self.gamma_max, bound) {
            (self.gamma_max, self.levels.sorted.len() as u32)
        } else {
            let g = critical(a, bound, self.gamma_min, self.gamma_max);
            (g, self.levels.of(g))
        };
        self.level = level;
        // Whether every `n_c`'s alarm is off after a release, and every confirmed level the
        // sample's own (a scorer that may settle): found in the pass that scores the sample,
        // not in two passes more.
        let (mut cleared, mut even) = (true, level > 0);
        if level == 0 {
            self.run_start = k + 1;
            for c in &mut self.confirmed {
                c.zero(t, region);
                cleared &= c.clear_min == 0;
            }
        } else {
            let entry = Entry { g, level, k };
            let run_start = self.run_start;
            for c in &mut self.confirmed {
                let (confirmed, rho) = c.push(entry, run_start);
                c.score(t, confirmed, rho, region);
                cleared &= c.clear_min == 0;
                even &= confirmed == level;
            }
        }
        self.cleared = cleared;
        // Stored in place in either arm: an `Option` built in a temporary first (a byte for
        // `None`) and copied whole made a load wait on a smaller store at every tally. A
        // sample above level 0 settles the scorer even while some `n_c`'s confirmed level
        // lags below its own, but in the fault window only below the window's highest
        // (`settle`).
        let may_lag =
            |c: &Confirmed| !matches!(region, Region::Fault { .. }) || c.fault_max >= level;
        if even || (level > 0 && self.confirmed.iter().all(may_lag)) {
            self.settled = self.settle(region);
        } else {
            self.settled = None;
        }
    }

    /// The band the scorer is settled in after a sample in `region` whose level is above 0,
    /// and in the fault window at most its highest confirmed level there so far (`tally`
    /// calls it only then), if it is ([`Settled`]). A confirmed level below the sample's
    /// (older samples of lower levels, or the run's start, still in its window) rises to it
    /// as they leave the window while samples are counted in the band, which `apply_pending`
    /// works out from the queue: nothing there records a time (where alarms are false only
    /// counts, and in the fault window a rise to a level it has had records no detection;
    /// `Confirmed::catch_up`). A partial band ends at the lowest false-alarm gamma of the `n_c`s where that
    /// is below the band's gamma (samples counted in it can then not raise one), and there is
    /// none if that is at its bottom or below; but inside the fault window of a scorer whose
    /// grace time outlasts the windows (no window where alarms are false holds a sample of
    /// it) the band is whole.
    #[inline]
    fn settle(&self, region: Region) -> Option<Settled> {
        let level = self.level;
        debug_assert!(
            level > 0
                && (!matches!(region, Region::Fault { .. })
                    || self.confirmed.iter().all(|c| c.fault_max >= level))
        );
        let sorted = &self.levels.sorted;
        let levels = sorted.len() as u32;
        let lo = sorted[level as usize - 1];
        let hi = if level == levels {
            f64::INFINITY
        } else {
            sorted[level as usize]
        };
        let kind = region.kind();
        let partial = level < levels;
        let fault = kind.0;
        // Samples counted in the band stand in the queues as the band's top
        // (`apply_pending`), which must not raise a false-alarm gamma: the band ends at the
        // lowest one if that is below its gamma. Samples up to it cannot raise any (their
        // `rho` is at most their own critical gamma, below it); those above it go through
        // `tally`, which finds the exact `rho`.
        let hi = if partial && !(fault && self.isolated) {
            let fa_min = self.confirmed.iter().fold(hi, |m, c| m.min(c.fa_gamma));
            if fa_min <= lo {
                return None;
            }
            fa_min
        } else {
            hi
        };
        Some(Settled { kind, lo, hi })
    }

    /// Settled, with some `n_c`'s confirmed level below the band's (`settle`): for tests.
    #[cfg(test)]
    pub(crate) fn lags(&self) -> bool {
        self.settled.is_some()
            && self
                .confirmed
                .iter()
                .any(|c| self.confirmed_level(c) < self.level)
    }

    /// Every scorer rests ([`Scorer::tally`] would change nothing for a sample within the
    /// lowest threshold): the last sample was of level 0, and after a release (`release`)
    /// every alarm has been off since one.
    #[inline]
    pub(crate) fn rests(&self, release: bool) -> bool {
        self.level == 0 && self.settled.is_none() && (!release || self.cleared)
    }

    /// The smallest `gamma` of the grid.
    pub(crate) fn gamma_min(&self) -> f64 {
        self.gamma_min
    }

    /// The band the scorer is settled in, if any ([`Settled`]): a sample of its kind within
    /// it is then only counted.
    pub(crate) fn settled(&self) -> Option<Settled> {
        self.settled
    }

    /// Count `n` samples that [`Scorer::tally`] would only have counted, [`Scorer::settled`]
    /// as it is: the lanes count them for every lane at once, and hand them over before the
    /// lane's next call of [`Scorer::tally`] or [`Scorer::scores_given`].
    pub(crate) fn count_settled(&mut self, n: u64) {
        debug_assert!(n == 0 || self.settled.is_some());
        self.pending += n;
        self.next += n;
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

    /// Apply the samples counted while settled: each is one more sample at the band's level,
    /// standing in the queues for the last of them as the band's top (its critical gamma is
    /// below it, and no window holding it can raise a false-alarm gamma: `settle`), and
    /// where alarms are false, false-alarm time at each `n_c`'s confirmed level, which
    /// rises to the band's as the samples of lower levels before the band leave the window
    /// ([`Confirmed::catch_up`]).
    #[inline(never)]
    fn apply_pending(&mut self) {
        let Some(Settled {
            kind: kind @ (_, is_false),
            hi,
            ..
        }) = self.settled
        else {
            unreachable!("samples are pending only while settled")
        };
        let level = self.level;
        // The largest float below `hi` is of the band's level; at the top, the cap.
        let g = if hi.is_infinite() {
            self.gamma_max
        } else {
            f64::from_bits(hi.to_bits() - 1)
        };
        let samples = self.next - self.pending..self.next;
        let entry = Entry {
            g,
            level,
            k: self.next - 1,
        };
        for c in &mut self.confirmed {
            if c.level < level {
                c.catch_up(samples.clone(), entry, self.run_start, kind);
            } else if is_false {
                c.false_samples[level as usize] += self.pending;
            }
            // The queue's entries of the band's level all go; those below expire in time.
            if c.n_c > 1 {
                c.enqueue(entry);
            }
        }
        self.pending = 0;
    }

    /// The confirmed level of `c` after the last sample, those counted while settled
    /// included: the confirmed level of the last sample scored, or the level it has
    /// risen to since (`Confirmed::catch_up`), without changing the queue.
    fn confirmed_level(&self, c: &Confirmed) -> u32 {
        let level = self.level;
        if self.pending == 0 || c.level >= level {
            return c.level;
        }
        let k = self.next - 1;
        if k + 1 < self.run_start + u64::from(c.n_c) {
            return 0;
        }
        c.lower_front(k, level).map_or(level, |e| e.level)
    }

    /// The largest `|F_hat| / bound` where an alarm would be false: the smallest `gamma`
    /// (at `n_c = 1`) that keeps the run free of false alarms. `None` when no sample was
    /// healthy.
    pub fn peak_ratio(&self) -> Option<f64> {
        self.peak_ratio
    }

    /// Per confirmation count of the grid, in its order: the largest `gamma` at which the
    /// run has a false alarm at that `n_c` (it has one at every gamma up to it and at none
    /// above), within the grid's range: the grid's highest gamma stands for it or above,
    /// `None` for below the lowest (no false alarm on the grid).
    pub fn fa_gammas(&self) -> Vec<Option<f64>> {
        // Samples counted while settled may raise it where a confirmed level lags (a
        // saturated band's windows still holding a sample of a lower level).
        if self.pending > 0 {
            let mut applied = self.clone();
            applied.apply_pending();
            return applied.fa_gammas();
        }
        self.confirmed
            .iter()
            .map(|c| (c.fa_gamma > f64::NEG_INFINITY).then_some(c.fa_gamma))
            .collect()
    }

    /// The scores at every grid point, in grid order.
    pub fn scores(&self) -> Vec<Score> {
        self.scores_given(self.t_on)
    }

    /// [`Scorer::scores`] of a run whose fault engaged at `t_on` (`None`: never), for the
    /// lanes, which feed the scorer only [`Scorer::tally`].
    pub(crate) fn scores_given(&self, t_on: Option<f64>) -> Vec<Score> {
        if self.pending > 0 {
            // Samples counted while settled, applied to a copy: the scores are read once a run.
            let mut applied = self.clone();
            applied.apply_pending();
            return applied.scores_given(t_on);
        }
        let engaged = t_on.is_some();
        let levels = self.levels.sorted.len();
        // Per `n_c`, per sorted gamma.
        struct Column {
            episodes: Vec<u32>,
            false_samples: Vec<u64>,
            detected_at: Vec<Option<f64>>,
            fall: Vec<Option<f64>>,
            clear: Vec<Option<f64>>,
        }
        let columns: Vec<Column> = self
            .confirmed
            .iter()
            .map(|c| {
                let false_samples = &c.false_samples;
                // Samples at level `l` are false alarms at the gammas below `l`.
                let mut above = 0u64;
                let mut fa = vec![0u64; levels];
                for i in (0..levels).rev() {
                    above += false_samples[i + 1];
                    fa[i] = above;
                }
                let episodes: Vec<u32> = c.rises[..levels]
                    .iter()
                    .scan(0i64, |sum, r| {
                        *sum += r;
                        Some(*sum as u32)
                    })
                    .collect();
                let mut next = 0;
                let detected_at: Vec<Option<f64>> = (0..levels)
                    .map(|i| {
                        while c.detections.get(next).is_some_and(|d| d.0 as usize <= i) {
                            next += 1;
                        }
                        c.detections.get(next).map(|d| d.1)
                    })
                    .collect();
                // The topmost suffix maximum above `i`: the last sample in the window with
                // the alarm on; the next sample's time is the fall, none if it was the last.
                let mut top = c.falls.len();
                let fall: Vec<Option<f64>> = (0..levels)
                    .map(|i| {
                        while top > 0 && c.falls[top - 1].0 as usize <= i {
                            top -= 1;
                        }
                        top.checked_sub(1)
                            .map(|j| c.falls[j].1)
                            .filter(|t| !t.is_nan())
                    })
                    .collect();
                // The first new low at or below `i`: later ones for lower `i`.
                let mut clear = vec![None; levels];
                let mut first = 0;
                for i in (0..levels).rev() {
                    while c.clears.get(first).is_some_and(|r| r.0 as usize > i) {
                        first += 1;
                    }
                    clear[i] = c.clears.get(first).map(|r| r.1);
                }
                Column {
                    episodes,
                    false_samples: fa,
                    detected_at,
                    fall,
                    clear,
                }
            })
            .collect();
        self.points
            .iter()
            .map(|&(gamma, n_c, i, c)| {
                let col = &columns[c];
                let detected_at = col.detected_at[i];
                Score {
                    gamma,
                    n_c,
                    detected: engaged.then_some(detected_at.is_some()),
                    latency: detected_at.zip(t_on).map(|(t_det, t_on)| t_det - t_on),
                    false_alarm: col.episodes[i] > 0,
                    fa_episodes: col.episodes[i],
                    fa_time: col.false_samples[i] as f64 * self.t_s,
                    fall: col.fall[i],
                    clear_after_release: col.clear[i],
                }
            })
            .collect()
    }
}

#[cfg(test)]
#[path = "score_grid.rs"]
mod grid;

#[cfg(test)]
#[path = "score_tests.rs"]
mod tests;
