//! Stopping rules: a campaign that runs until a question about one detector's false-alarm
//! probability is answered, instead of for a fixed run count (the file's `[stop]` table).
//!
//! The rule looks at fixed run counts, `first_look`, twice that, four times, ... and `runs`
//! (the most it runs), never at chunk ends, so its answer does not depend on the chunk size,
//! the thread count or the sharding. At each look it takes the runs `0..look` that did not
//! diverge (the summary's `runs`) and those of them with a false alarm at the rule's
//! threshold (the summary's `fa_runs`), and a Clopper-Pearson interval at confidence
//! `1 - 0.05 / J`, with `J` the number of planned looks. By Bonferroni's inequality all `J`
//! intervals hold together with probability at least 95 %, so deciding at whichever look
//! comes first keeps a 95 % guarantee (a plain 95 % interval at every look would not: looking
//! repeatedly and stopping when it suits inflates the error). The assumption is that runs are
//! independent and identically distributed draws of the campaign's distributions, which
//! (seed, run id) sampling gives.
//!
//! ```
//! use eha_campaign::{Outcome, StopRule, Tally};
//!
//! let text = r#"
//!     name = "demo"
//!     seed = 1
//!     runs = 10000
//!     duration_s = 1.0
//!     [fault.mix]
//!     none = 1.0
//!     [stop]
//!     detector = "pi"
//!     gamma = 1.0
//!     n_c = 1
//!     false_alarm_target = 0.01
//! "#;
//! let campaign = eha_campaign::Campaign::parse(text, std::path::Path::new("demo.toml"))?;
//! let rule: &StopRule = campaign.stop.as_ref().unwrap();
//! assert_eq!(rule.looks(campaign.runs), [1000, 2000, 4000, 8000, 10000]);
//! // No false alarm in the first 1000 runs: the upper bound at confidence 1 - 0.05/5 is
//! // 1 - 0.005^(1/1000) = 0.0053, below the target.
//! let zero = |runs| Tally { runs, counted: runs, false_alarms: 0 };
//! let looks = rule.looks_made(campaign.runs, 1000, zero);
//! assert_eq!(looks[0].outcome, Outcome::Shown);
//! let decision = rule.decision(campaign.runs, looks).unwrap();
//! assert_eq!(decision.runs, 1000);
//! # Ok::<(), eha_campaign::ConfigError>(())
//! ```

use std::fmt;

use eha_sim::{DetectorName, Grid};
use serde::{Deserialize, Serialize};

use crate::interval::clopper_pearson;
use crate::spec::StopSpec;
use crate::summary::SummaryRow;

/// `first_look` when the file gives none.
pub const DEFAULT_FIRST_LOOK: u64 = 1000;

/// The error the looks share: 5 %, split equally over the planned looks.
const ALPHA: f64 = 0.05;

/// How a stopping rule's interval is computed (recorded in the results and `stop.toml`).
pub const STOP_INTERVAL_METHOD: &str = "Clopper-Pearson exact interval, two-sided, at confidence 1 - 0.05/J at each look, J = the number of planned looks (Bonferroni: all looks hold together with at least 95 %); assumes runs independent and identically distributed given the seed";

/// The question a stopping rule asks of P(false alarm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Question {
    /// Is it at most this? Shown when the upper bound is at or below it, refuted when the
    /// lower bound is above it.
    FalseAlarmTarget(f64),
    /// Is it known this well? Met when `(hi - lo) / estimate` is at most this (never with
    /// zero false alarms, where the estimate is 0).
    RelativeWidth(f64),
}

impl Question {
    /// The key of the file's `[stop]` table that asks it.
    pub fn key(&self) -> &'static str {
        match self {
            Self::FalseAlarmTarget(_) => "false_alarm_target",
            Self::RelativeWidth(_) => "relative_width",
        }
    }

    /// The value given for it.
    pub fn target(&self) -> f64 {
        match *self {
            Self::FalseAlarmTarget(p) | Self::RelativeWidth(p) => p,
        }
    }
}

/// What a look (or the rule) concluded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The upper bound is at or below the false-alarm target.
    Shown,
    /// The lower bound is above the false-alarm target.
    Refuted,
    /// The interval is as narrow as `relative_width` asks.
    Met,
    /// Not decided (at a look: go on; at the last look: the rule ran out of runs).
    Undecided,
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Shown => "shown",
            Self::Refuted => "refuted",
            Self::Met => "met",
            Self::Undecided => "undecided",
        })
    }
}

/// The counts of runs `0..runs` at the rule's detector and threshold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    pub runs: u64,
    /// Runs that did not diverge.
    pub counted: u64,
    /// Counted runs with a false alarm.
    pub false_alarms: u64,
}

/// One look: the counts, the interval and what it concluded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Look {
    pub runs: u64,
    pub counted: u64,
    pub false_alarms: u64,
    /// `false_alarms / counted`, with the interval; absent when every run diverged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lo: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hi: Option<f64>,
    pub outcome: Outcome,
}

/// A validated `[stop]` table.
#[derive(Clone, Debug, PartialEq)]
pub struct StopRule {
    pub detector: DetectorName,
    pub gamma: f64,
    pub n_c: u32,
    pub question: Question,
    pub first_look: u64,
}

/// What a stopping rule decided, as `stop.toml` records it: the last look made is the
/// decision, at the run count the results hold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Decision {
    pub outcome: Outcome,
    /// The run count it stopped at: the results hold runs `0..runs`.
    pub runs: u64,
    pub counted: u64,
    pub diverged: u64,
    pub false_alarms: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lo: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hi: Option<f64>,
    pub detector: String,
    pub gamma: f64,
    pub n_c: u32,
    /// `false_alarm_target` or `relative_width`.
    pub question: String,
    pub target: f64,
    /// The confidence of each look's interval, `1 - 0.05 / J`.
    pub confidence: f64,
    pub method: String,
    /// The run counts of the `J` planned looks.
    pub planned_looks: Vec<u64>,
    /// The looks made, in order; the last one decided.
    #[serde(rename = "look")]
    pub looks: Vec<Look>,
}

impl Decision {
    /// The text of `stop.toml`.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).expect("a decision always serialises");
        format!(
            "# The stopping rule's decision (README, \"Stopping rules\"): the results in this \
             folder\n# are those of a fixed-count campaign of `runs` runs.\n\n{body}"
        )
    }

    /// A decision read back from `stop.toml`'s text.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// The interval of `k` events in `n` runs for any claim from the results of the campaign
    /// this decision stopped: its run count was chosen by the looks, so a single look's 95 %
    /// interval at that count holds less often than 95 %; the rule's Clopper-Pearson at
    /// [`Decision::confidence`] (`1 - 0.05 / J`) holds at every planned look together
    /// (Bonferroni), so at the one it stopped at, whatever the threshold.
    pub fn interval(&self, k: u64, n: u64) -> Option<(f64, f64, f64)> {
        clopper_pearson(k, n, self.confidence)
    }

    /// What the claims on the stopped campaign rest on, for `tune` and reports to say before
    /// them: "stopping rule stopped it at ... runs, look ... of ... planned (`stop.toml`), and
    /// its intervals, Clopper-Pearson at confidence ..., hold at every planned look together
    /// (Bonferroni), so at the one it stopped at".
    pub fn claims_basis(&self) -> String {
        format!(
            "stopping rule stopped it at {} runs, look {} of {} planned (`stop.toml`), and its \
             intervals, Clopper-Pearson at confidence {:.4}, hold at every planned look together \
             (Bonferroni), so at the one it stopped at",
            self.runs,
            self.looks.len(),
            self.planned_looks.len(),
            self.confidence
        )
    }

    /// The stopped campaign's `summary.parquet` rows with every false-alarm and missed-detection
    /// interval [`Decision::interval`]: the rows `tune` and a report's chosen thresholds judge.
    pub fn claim(&self, rows: &mut [SummaryRow]) {
        for row in rows {
            row.fa = self.interval(row.fa_runs, row.runs);
            row.md = self.interval(row.missed, row.fault_runs);
        }
    }
}

impl StopRule {
    /// The planned looks for a campaign of at most `runs` runs: `first_look * 2^j` below
    /// `runs`, then `runs`.
    pub fn looks(&self, runs: u64) -> Vec<u64> {
        let mut looks = Vec::new();
        let mut at = self.first_look;
        while at < runs {
            looks.push(at);
            at = at.saturating_mul(2);
        }
        looks.push(runs);
        looks
    }

    /// The confidence of each look's interval: `1 - 0.05 / J`.
    pub fn confidence(&self, runs: u64) -> f64 {
        1.0 - ALPHA / self.looks(runs).len() as f64
    }

    /// The look at `tally`, its interval at `confidence`.
    pub fn look(&self, tally: Tally, confidence: f64) -> Look {
        let interval = clopper_pearson(tally.false_alarms, tally.counted, confidence);
        let outcome = match (interval, self.question) {
            (None, _) => Outcome::Undecided,
            (Some((_, _, hi)), Question::FalseAlarmTarget(p)) if hi <= p => Outcome::Shown,
            (Some((_, lo, _)), Question::FalseAlarmTarget(p)) if lo > p => Outcome::Refuted,
            (Some((est, lo, hi)), Question::RelativeWidth(w))
                if est > 0.0 && hi - lo <= w * est =>
            {
                Outcome::Met
            }
            _ => Outcome::Undecided,
        };
        Look {
            runs: tally.runs,
            counted: tally.counted,
            false_alarms: tally.false_alarms,
            estimate: interval.map(|i| i.0),
            lo: interval.map(|i| i.1),
            hi: interval.map(|i| i.2),
            outcome,
        }
    }

    /// The looks of a campaign of at most `runs` runs that the runs `0..available` reach, in
    /// order, up to the first that decides. `tally(n)` counts the runs `0..n`.
    pub fn looks_made(
        &self,
        runs: u64,
        available: u64,
        mut tally: impl FnMut(u64) -> Tally,
    ) -> Vec<Look> {
        let confidence = self.confidence(runs);
        let mut made = Vec::new();
        for at in self
            .looks(runs)
            .into_iter()
            .take_while(|&at| at <= available)
        {
            let look = self.look(tally(at), confidence);
            let decided = look.outcome != Outcome::Undecided;
            made.push(look);
            if decided {
                break;
            }
        }
        made
    }

    /// The decision of `looks` (as [`StopRule::looks_made`] gives them): `None` while the
    /// last look neither decides nor is the last planned one.
    pub fn decision(&self, runs: u64, looks: Vec<Look>) -> Option<Decision> {
        let last = looks.last()?.clone();
        if last.outcome == Outcome::Undecided && last.runs < runs {
            return None;
        }
        Some(Decision {
            outcome: last.outcome,
            runs: last.runs,
            counted: last.counted,
            diverged: last.runs - last.counted,
            false_alarms: last.false_alarms,
            estimate: last.estimate,
            lo: last.lo,
            hi: last.hi,
            detector: self.detector.as_str().to_owned(),
            gamma: self.gamma,
            n_c: self.n_c,
            question: self.question.key().to_owned(),
            target: self.question.target(),
            confidence: self.confidence(runs),
            method: STOP_INTERVAL_METHOD.to_owned(),
            planned_looks: self.looks(runs),
            looks,
        })
    }
}

/// Validate `[stop]` against the campaign's detectors and grid, writing the default
/// `first_look` into `spec`. Errors are `(key, message)`.
pub(crate) fn resolve(
    spec: &mut StopSpec,
    detectors: &[DetectorName],
    grid: &Grid,
) -> Result<StopRule, (String, String)> {
    let fail = |key: &str, message: String| Err((format!("stop.{key}"), message));
    let Some(detector) = detectors.iter().find(|d| **d == spec.detector.as_str()) else {
        let names: Vec<&str> = detectors.iter().map(DetectorName::as_str).collect();
        return fail(
            "detector",
            format!(
                "`{}` is not a detector this campaign scores (it scores {})",
                spec.detector,
                names.join(", ")
            ),
        );
    };
    let list = |v: Vec<String>| format!("[{}]", v.join(", "));
    if !grid
        .gammas
        .iter()
        .any(|g| g.to_bits() == spec.gamma.to_bits())
    {
        return fail(
            "gamma",
            format!(
                "{} is not on the campaign's grid: decision.gammas = {}",
                spec.gamma,
                list(grid.gammas.iter().map(f64::to_string).collect())
            ),
        );
    }
    if !grid.confirmations.contains(&spec.n_c) {
        return fail(
            "n_c",
            format!(
                "{} is not on the campaign's grid: decision.confirmations = {}",
                spec.n_c,
                list(grid.confirmations.iter().map(u32::to_string).collect())
            ),
        );
    }
    let question = match (spec.false_alarm_target, spec.relative_width) {
        (Some(p), None) => {
            if !(p > 0.0 && p < 1.0) {
                return fail(
                    "false_alarm_target",
                    format!("{p}: a probability strictly between 0 and 1"),
                );
            }
            Question::FalseAlarmTarget(p)
        }
        (None, Some(w)) => {
            if !(w > 0.0 && w.is_finite()) {
                return fail(
                    "relative_width",
                    format!("{w}: a width relative to the estimate, greater than 0"),
                );
            }
            Question::RelativeWidth(w)
        }
        (Some(_), Some(_)) => {
            return fail(
                "false_alarm_target",
                "and `stop.relative_width` are both given: ask one question".into(),
            );
        }
        (None, None) => {
            return Err((
                "stop".into(),
                "no question: give `false_alarm_target` or `relative_width`".into(),
            ));
        }
    };
    let first_look = *spec.first_look.get_or_insert(DEFAULT_FIRST_LOOK);
    if first_look == 0 {
        return fail("first_look", "must be at least 1 run".into());
    }
    Ok(StopRule {
        detector: detector.clone(),
        gamma: spec.gamma,
        n_c: spec.n_c,
        question,
        first_look,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule(question: Question, first_look: u64) -> StopRule {
        StopRule {
            detector: DetectorName::new("pi").unwrap(),
            gamma: 1.0,
            n_c: 1,
            question,
            first_look,
        }
    }

    /// The share of `sequences` simulated campaigns (Bernoulli runs of known probability
    /// `p`, seeded) in which some look's interval at `confidence` misses `p`.
    fn share_missed(r: &StopRule, runs: u64, p: f64, confidence: f64, sequences: u64) -> f64 {
        use rand::{RngExt, SeedableRng};
        let looks = r.looks(runs);
        let mut missed = 0;
        for seq in 0..sequences {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seq);
            let (mut n, mut k) = (0, 0);
            let mut miss = false;
            for &at in &looks {
                while n < at {
                    k += u64::from(rng.random_bool(p));
                    n += 1;
                }
                let (_, lo, hi) = clopper_pearson(k, n, confidence).unwrap();
                miss |= p < lo || p > hi;
            }
            missed += u64::from(miss);
        }
        missed as f64 / sequences as f64
    }

    #[test]
    fn the_looks_hold_together_at_95_percent_where_plain_95_percent_looks_do_not() {
        // A known answer: runs that false-alarm with probability 1 %, looked at 7 times
        // (100 to 6 400 runs). The Bonferroni-corrected intervals miss p at some look in at
        // most 5 % of campaigns (Clopper-Pearson is conservative: fewer); plain 95 %
        // intervals at every look miss it more often, which is why the correction is there.
        let r = rule(Question::FalseAlarmTarget(0.01), 100);
        let (runs, p, sequences) = (6400, 0.01, 4000);
        assert_eq!(r.looks(runs).len(), 7);
        // Three binomial standard errors of a 5 % share over `sequences`.
        let margin = 3.0 * (0.05f64 * 0.95 / sequences as f64).sqrt();
        let corrected = share_missed(&r, runs, p, r.confidence(runs), sequences);
        let plain = share_missed(&r, runs, p, 0.95, sequences);
        assert!(corrected <= 0.05 + margin, "corrected: {corrected}");
        assert!(plain > 0.05 + margin, "plain: {plain}");
    }

    #[test]
    fn looks_double_from_the_first_and_end_at_the_maximum() {
        let r = rule(Question::FalseAlarmTarget(0.01), 1000);
        assert_eq!(r.looks(10_000), [1000, 2000, 4000, 8000, 10_000]);
        assert_eq!(r.looks(8000), [1000, 2000, 4000, 8000]);
        assert_eq!(r.looks(1000), [1000]);
        assert_eq!(
            r.looks(300),
            [300],
            "a first look past the maximum leaves one look"
        );
        assert!((r.confidence(10_000) - (1.0 - 0.05 / 5.0)).abs() < 1e-15);
        assert!((r.confidence(300) - 0.95).abs() < 1e-15);
    }

    #[test]
    fn each_outcome_is_reached_where_its_bound_says() {
        let target = rule(Question::FalseAlarmTarget(0.01), 100);
        let conf = target.confidence(1600); // 5 looks
        let tally = |counted, false_alarms| Tally {
            runs: counted,
            counted,
            false_alarms,
        };
        // Zero events: shown once 1 - (alpha/2)^(1/n) <= 0.01, i.e. n >= ln(alpha/2)/ln(0.99).
        let alpha = 1.0 - conf;
        let needed = ((alpha / 2.0).ln() / 0.99f64.ln()).ceil() as u64;
        assert_eq!(target.look(tally(needed, 0), conf).outcome, Outcome::Shown);
        assert_eq!(
            target.look(tally(needed - 1, 0), conf).outcome,
            Outcome::Undecided
        );
        assert_eq!(target.look(tally(100, 10), conf).outcome, Outcome::Refuted);
        assert_eq!(target.look(tally(100, 1), conf).outcome, Outcome::Undecided);
        let none = target.look(tally(0, 0), conf);
        assert_eq!((none.outcome, none.estimate), (Outcome::Undecided, None));

        let width = rule(Question::RelativeWidth(1.0), 100);
        assert_eq!(width.look(tally(1000, 0), conf).outcome, Outcome::Undecided);
        assert_eq!(width.look(tally(1000, 5), conf).outcome, Outcome::Undecided);
        let met = width.look(tally(1000, 100), conf);
        assert_eq!(met.outcome, Outcome::Met);
        let (p, lo, hi) = (met.estimate.unwrap(), met.lo.unwrap(), met.hi.unwrap());
        assert!((hi - lo) / p <= 1.0 && lo < p && p < hi);
    }

    #[test]
    fn the_first_deciding_look_is_the_decision_and_the_last_look_ends_undecided() {
        let r = rule(Question::FalseAlarmTarget(0.05), 100);
        // One false alarm in every 50 runs: P = 0.02, shown once the runs suffice.
        let tally = |runs: u64| Tally {
            runs,
            counted: runs,
            false_alarms: runs / 50,
        };
        assert!(r.decision(1600, r.looks_made(1600, 150, tally)).is_none());
        let looks = r.looks_made(1600, 1600, tally);
        let d = r.decision(1600, looks.clone()).unwrap();
        assert_eq!(d.outcome, Outcome::Shown);
        assert!(
            looks[..looks.len() - 1]
                .iter()
                .all(|l| l.outcome == Outcome::Undecided)
        );
        assert_eq!(d.runs, looks.last().unwrap().runs);
        assert!(d.runs < 1600 && d.hi.unwrap() <= 0.05, "{d:?}");
        // More runs on disk than the decision needs do not move it.
        assert_eq!(
            r.decision(1600, r.looks_made(1600, 1600, tally)),
            Some(d.clone())
        );

        let never = rule(Question::FalseAlarmTarget(0.02), 100);
        let d = never
            .decision(1600, never.looks_made(1600, 1600, tally))
            .unwrap();
        assert_eq!(
            (d.outcome, d.runs, d.looks.len()),
            (Outcome::Undecided, 1600, 5)
        );
        let text = d.to_toml();
        assert_eq!(Decision::from_toml(&text).unwrap(), d, "{text}");
    }
}
