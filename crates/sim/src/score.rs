//! Scoring of one run per detector and threshold (spec section 9), fed one sample at a time.

use eha_plant::Phase;

use crate::decision::{Decision, Grid};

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
            Phase::Released { at, .. } if t < at + t_grace - 1e-9 => Region::Grace { t_off: at },
            Phase::Released { at, .. } => Region::Released { t_off: at },
        }
    }

    fn alarm_is_false(&self) -> bool {
        matches!(self, Region::Healthy | Region::Released { .. })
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

/// Scores one detector's estimates at every point of a grid, sample by sample.
#[derive(Clone, Debug)]
pub struct Scorer {
    tallies: Vec<Tally>,
    t_s: f64,
    engaged: bool,
    t_on: Option<f64>,
    peak_ratio: Option<f64>,
}

impl Scorer {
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
            .collect();
        Self {
            tallies,
            t_s,
            engaged: false,
            t_on: None,
            peak_ratio: None,
        }
    }

    /// Feed the sample at `t` (s): the estimate (N), the bound (N) and the sample's region.
    /// Calls `alarm(i, a_k)` for each grid point `i`, for traces.
    pub fn update(&mut self, t: f64, f_hat: f64, bound: f64, region: Region) {
        self.update_with(t, f_hat, bound, region, |_, _| {});
    }

    /// [`Scorer::update`] that also reports each point's decision `a_k`.
    #[inline]
    pub fn update_with(
        &mut self,
        t: f64,
        f_hat: f64,
        bound: f64,
        region: Region,
        mut alarm_out: impl FnMut(usize, bool),
    ) {
        let is_false = region.alarm_is_false();
        if is_false {
            let ratio = f_hat.abs() / bound;
            self.peak_ratio = Some(self.peak_ratio.map_or(ratio, |p| p.max(ratio)));
        }
        if let Region::Fault { t_on } = region {
            self.engaged = true;
            self.t_on = Some(t_on);
        }
        let release = region.release();
        for (i, tally) in self.tallies.iter_mut().enumerate() {
            let alarm = tally.decision.update(f_hat, bound);
            alarm_out(i, alarm);
            if let Region::Fault { .. } = region
                && alarm
                && tally.detected_at.is_none()
            {
                tally.detected_at = Some(t);
            }
            if let Region::Fault { .. } = region
                && tally.detected_at.is_some()
            {
                if tally.alarm && !alarm {
                    tally.fall = Some(t);
                } else if alarm {
                    tally.fall = None;
                }
            }
            if let Some(t_off) = release
                && tally.clear_after_release.is_none()
                && !alarm
            {
                tally.clear_after_release = Some((t - t_off).max(0.0));
            }
            let false_now = is_false && alarm;
            if false_now {
                tally.fa_samples += 1;
                if !tally.false_alarm {
                    tally.fa_episodes += 1;
                }
            }
            tally.false_alarm = false_now;
            tally.alarm = alarm;
        }
    }

    /// The largest `|F_hat| / bound` where an alarm would be false: the smallest `gamma`
    /// (at `n_c = 1`) that keeps the run free of false alarms. `None` when no sample was
    /// healthy.
    pub fn peak_ratio(&self) -> Option<f64> {
        self.peak_ratio
    }

    /// The scores at every grid point, in grid order.
    pub fn scores(&self) -> Vec<Score> {
        self.tallies
            .iter()
            .map(|t| Score {
                gamma: t.decision.gamma,
                n_c: t.decision.n_c,
                detected: self.engaged.then_some(t.detected_at.is_some()),
                latency: t
                    .detected_at
                    .zip(self.t_on)
                    .map(|(t_det, t_on)| t_det - t_on),
                false_alarm: t.fa_episodes > 0,
                fa_episodes: t.fa_episodes,
                fa_time: t.fa_samples as f64 * self.t_s,
                fall: t.fall,
                clear_after_release: t.clear_after_release,
            })
            .collect()
    }
}

#[cfg(test)]
#[path = "score_tests.rs"]
mod tests;
