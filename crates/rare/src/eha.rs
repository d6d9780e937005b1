//! The rare event of the harness: a fault-free run of a campaign's box raises a false alarm
//! at (detector, `gamma`, `n_c`).
//!
//! **What is estimated**: `P(false alarm)` per fault-free run, that is over the campaign's
//! distributions of every quantity a fault-free run draws (truth parameters, load, command,
//! sensor noise level), with the fault forced to none. Runs with a fault are not part of it:
//! the campaign's own `fa_prob` counts false alarms of fault runs too (before onset, after
//! the grace time), which this does not. A campaign whose fault mix gives no weight to
//! `none` has no fault-free runs and is refused.
//!
//! **The score** of a run is its `fa_gamma` at `n_c` for the detector: the largest `gamma`
//! with a false alarm, exact to the float (`eha_sim::Scorer::fa_gammas`); the run
//! false-alarms at `gamma` iff its score is `>= gamma` (`fa_gamma` is the largest threshold
//! that alarms, so the inequality is not strict). The scorer keeps it within its grid's
//! range, so the runs here are scored on the grid `[floor, gamma]` x `[n_c]`: a score is
//! exact between the two, `gamma` stands for "at or above", and a run below `floor` scores
//! `-inf`. The adaptive levels need scores below `gamma` (their quantiles), so `floor` must
//! lie below the first level's quantile; it costs speed (samples above the grid's lowest
//! threshold take the scorer's slower path), hence a choice.
//!
//! **What stays nominal**: the sensor-noise realisation of each run is drawn from its true
//! distribution, seeded from (seed, run id) as in a campaign; `choice` quantities (the
//! command period) are drawn from their own distribution; neither enters the weight. A
//! diverged run keeps the score of its samples before divergence and is reported.
//!
//! **Independent runs whatever the campaign's `sampling`.** The estimate and its normal
//! interval assume independent runs. Under `sampling = "sobol"` a campaign's own draws of
//! the untilted quantities would be coordinates of one scrambled Sobol sequence over the
//! estimate's run ids, each uniform but not independent of the others; they are drawn
//! independently instead ([`Campaign::draw_independent`]), as under `random`, so an estimate
//! is the same for either sampling of a campaign.

use eha_campaign::{Campaign, Dist};
use eha_sim::{BATCH, Detectors, Grid, Scenario, run_batch};

use crate::RareError;
use crate::ce::Draw;
use crate::space;

/// A randomised quantity of a fault-free run.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantity {
    /// The key [`Campaign::scenario_with`] draws it under (`b`, `load.f_0`).
    pub key: &'static str,
    /// Its key in the campaign file (`truth.b`, `load.f_0`).
    pub name: String,
    pub dist: Dist,
    /// Whether it is a coordinate of the standard-normal space ([`space::is_tilted`]).
    pub tilted: bool,
}

/// What a scored run was, besides its score.
#[derive(Clone, Debug, PartialEq)]
pub struct RunFacts {
    /// Every quantity's value, in the order of [`FalseAlarm::quantities`].
    pub values: Vec<f64>,
    pub noise_seed: u64,
    /// Why the run diverged, if it did.
    pub diverged: Option<String>,
    /// Fault-free time, s.
    pub healthy_time: f64,
}

/// The false-alarm event of one detector at one threshold on a campaign's fault-free runs.
#[derive(Clone, Debug)]
pub struct FalseAlarm {
    campaign: Campaign,
    detectors: Detectors,
    /// Index of the detector in a run's outcome.
    detector: usize,
    grid: Grid,
    pub detector_name: String,
    pub gamma: f64,
    pub n_c: u32,
    pub floor: f64,
    pub quantities: Vec<Quantity>,
}

/// The index of detector `name` among a campaign's detectors, in the order a run reports
/// them; the one place that resolves a detector's name.
pub fn detector_index(detectors: &Detectors, name: &str) -> Option<usize> {
    detectors.names().iter().position(|id| id.as_str() == name)
}

impl FalseAlarm {
    /// The quantities' campaign keys (`truth.b`, `load.f_0`) in coordinate order: every one,
    /// or with `tilted_only` those the proposal tilts.
    pub fn keys(&self, tilted_only: bool) -> Vec<&str> {
        self.quantities
            .iter()
            .filter(|q| q.tilted || !tilted_only)
            .map(|q| q.name.as_str())
            .collect()
    }

    /// The event "a fault-free run of `campaign` false-alarms at (`detector`, `gamma`,
    /// `n_c`)", its runs scored down to `floor` (module docs). The campaign's seed keys the
    /// noise and the untilted quantities.
    pub fn new(
        campaign: Campaign,
        detector: &str,
        gamma: f64,
        n_c: u32,
        floor: f64,
    ) -> Result<Self, RareError> {
        let bad = |what: String| Err(RareError::Settings(what));
        if !(gamma.is_finite() && gamma > 0.0) {
            return bad(format!("--gamma {gamma}: must be a finite number > 0"));
        }
        if n_c == 0 {
            return bad("--n-c 0: a confirmation count is at least 1 sample".into());
        }
        if !(floor.is_finite() && floor > 0.0 && floor < gamma) {
            return bad(format!(
                "--score-floor {floor}: must be > 0 and below --gamma {gamma}"
            ));
        }
        if campaign.fault_free_share() <= 0.0 {
            return Err(RareError::NoFaultFreeRuns {
                campaign: campaign.source.display().to_string(),
            });
        }
        let detectors = campaign
            .detectors()
            .map_err(|e| RareError::Settings(format!("detectors: {e}")))?;
        let Some(index) = detector_index(&detectors, detector) else {
            let known: Vec<String> = detectors
                .names()
                .iter()
                .map(|id| id.as_str().to_owned())
                .collect();
            return Err(RareError::UnknownDetector {
                name: detector.to_owned(),
                known: known.join(", "),
            });
        };
        let quantities = campaign
            .fault_free_quantities()
            .into_iter()
            .map(|(key, dist)| Quantity {
                key,
                name: Campaign::file_key(key),
                dist: dist.clone(),
                tilted: space::is_tilted(dist),
            })
            .collect::<Vec<_>>();
        if !quantities.iter().any(|q| q.tilted) {
            return Err(RareError::Settings(format!(
                "{}: no continuous randomised quantity to tilt (every value is fixed or a \
                 choice); plain Monte Carlo is all there is",
                campaign.source.display()
            )));
        }
        Ok(Self {
            grid: Grid {
                gammas: vec![floor, gamma],
                confirmations: vec![n_c],
            },
            campaign,
            detectors,
            detector: index,
            detector_name: detector.to_owned(),
            gamma,
            n_c,
            floor,
            quantities,
        })
    }

    /// A chain's start in the standard-normal space at a scenario given as (campaign key,
    /// value) pairs (a worst case of `eha-mc worst-case`): each tilted quantity's `z` of its
    /// value, limited to `+-reach` (a value at a range's end maps to an infinite `z`); a
    /// quantity the scenario does not name starts at 0. Returns the start and the keys it
    /// did not find.
    pub fn start_at(&self, scenario: &[(String, f64)], reach: f64) -> (Vec<f64>, Vec<String>) {
        let mut missing = Vec::new();
        let start = self
            .quantities
            .iter()
            .filter(|q| q.tilted)
            .map(|q| match scenario.iter().find(|(k, _)| *k == q.name) {
                Some((_, x)) => space::to_normal(&q.dist, *x).clamp(-reach, reach),
                None => {
                    missing.push(q.name.clone());
                    0.0
                }
            })
            .collect();
        (start, missing)
    }

    /// The dimension of the standard-normal space: the tilted quantities.
    pub fn dim(&self) -> usize {
        self.quantities.iter().filter(|q| q.tilted).count()
    }

    pub fn campaign(&self) -> &Campaign {
        &self.campaign
    }

    /// Every quantity's value for run `run_id` at `z` (one coordinate per tilted quantity,
    /// in order; the others drawn as the campaign draws them).
    pub fn values(&self, run_id: u64, z: &[f64]) -> Vec<f64> {
        let mut zs = z.iter();
        self.quantities
            .iter()
            .map(|q| {
                if q.tilted {
                    space::from_normal(&q.dist, *zs.next().expect("one z per tilted quantity"))
                } else {
                    self.campaign.draw_independent(run_id, q.key, &q.dist)
                }
            })
            .collect()
    }

    /// The fault-free scenario of run `run_id` with these quantity values.
    pub fn scenario(&self, run_id: u64, values: &[f64]) -> Scenario {
        let mut scenario = self.campaign.scenario_with(run_id, |key, dist| {
            match self.quantities.iter().position(|q| q.key == key) {
                Some(i) => values[i],
                None => self.campaign.draw_independent(run_id, key, dist),
            }
        });
        scenario.fault = None;
        scenario
    }

    /// Simulate and score `draws`, in SIMD batches of [`BATCH`]: each run's score
    /// (module docs) and facts.
    pub fn score(&self, draws: &[Draw]) -> Vec<(f64, RunFacts)> {
        let values: Vec<Vec<f64>> = draws.iter().map(|d| self.values(d.run_id, &d.z)).collect();
        let scenarios: Vec<Scenario> = draws
            .iter()
            .zip(&values)
            .map(|(d, v)| self.scenario(d.run_id, v))
            .collect();
        let mut out = Vec::with_capacity(draws.len());
        for (chunk, vals) in scenarios.chunks(BATCH).zip(values.chunks(BATCH)) {
            let outcomes = run_batch(chunk, &self.detectors, &self.grid);
            for ((scenario, outcome), v) in chunk.iter().zip(outcomes).zip(vals) {
                let fa = outcome.detectors[self.detector].fa_gammas[0];
                out.push((
                    fa.unwrap_or(f64::NEG_INFINITY),
                    RunFacts {
                        values: v.clone(),
                        noise_seed: scenario.noise_seed,
                        diverged: outcome.diverged.as_ref().map(|d| d.to_string()),
                        healthy_time: outcome.healthy_time,
                    },
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const SMALL: &str = r#"
        name = "small"
        seed = 7
        runs = 10
        duration_s = 6.0
        [simulation]
        plant = "reduced"
        [load]
        f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
        [command]
        amplitude = { dist = "uniform", min = 0.05, max = 0.2 }
        period = { dist = "choice", values = [2.0, 4.0] }
        [sensor]
        sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
        [fault.mix]
        none = 1.0
        jam = 1.0
        [decision]
        gammas = [0.3, 0.6, 0.9, 1.2, 20.0, 40.0, 80.0]
        confirmations = [1, 5]
    "#;

    fn campaign(text: &str) -> Campaign {
        Campaign::parse(text, Path::new("small.toml")).unwrap()
    }

    /// The runs of an estimate are independent draws under either sampling of the campaign:
    /// the same values and scenarios for `sampling = "sobol"` as for `random`, where the
    /// campaign's own runs differ (its untilted `choice` of the period among them).
    #[test]
    fn the_runs_are_independent_whatever_the_campaigns_sampling() {
        let random = campaign(SMALL);
        let sobol =
            campaign(&SMALL.replace("runs = 10", "runs = 10\n        sampling = \"sobol\""));
        assert!(!sobol.sobol_keys().is_empty());
        let differ = (0..16).any(|run_id| sobol.scenario(run_id) != random.scenario(run_id));
        assert!(
            differ,
            "the campaigns' own runs are the same: the test shows nothing"
        );
        let (a, b) = (
            FalseAlarm::new(random, "pi", 1.2, 1, 0.01).unwrap(),
            FalseAlarm::new(sobol, "pi", 1.2, 1, 0.01).unwrap(),
        );
        let untilted = a.quantities.iter().filter(|q| !q.tilted).count();
        assert!(untilted > 0, "no untilted quantity: the test shows nothing");
        let mut periods = std::collections::BTreeSet::new();
        for run_id in 0..64 {
            let z: Vec<f64> = (0..a.dim())
                .map(|j| 0.1 * (run_id as f64 - 30.0) * (j as f64 + 1.0))
                .collect();
            let (va, vb) = (a.values(run_id, &z), b.values(run_id, &z));
            assert_eq!(va, vb, "run {run_id}");
            let (sa, sb) = (a.scenario(run_id, &va), b.scenario(run_id, &vb));
            assert_eq!(sa, sb, "run {run_id}");
            periods.insert(sa.command.period.to_bits());
        }
        assert_eq!(
            periods.len(),
            2,
            "the untilted period takes both its values"
        );
    }

    #[test]
    fn the_score_is_the_false_alarm_of_the_campaigns_scorer() {
        // Every run here is fault-free and scored by `run` at the campaign's grid: a false
        // alarm at a grid gamma iff the score is at or above it.
        let c = campaign(SMALL);
        let detectors = c.detectors().unwrap();
        for (det, n_c, gamma) in [("pi", 1, 1.2), ("pi", 5, 1.2), ("fo", 1, 80.0)] {
            let fa = FalseAlarm::new(c.clone(), det, gamma, n_c, 0.01).unwrap();
            let draws: Vec<Draw> = (0..8)
                .map(|run_id| Draw {
                    run_id,
                    z: (0..fa.dim())
                        .map(|j| 0.6 * (run_id as f64 - 3.5) * [1.0, 0.5, -0.8][j])
                        .collect(),
                })
                .collect();
            let scored = fa.score(&draws);
            let mut seen = [false; 2];
            for (d, (score, facts)) in draws.iter().zip(&scored) {
                let scenario = fa.scenario(d.run_id, &facts.values);
                assert!(scenario.fault.is_none());
                let outcome = eha_sim::run(&scenario, &detectors, &c.grid, None);
                let i = detector_index(&detectors, det).unwrap();
                for s in &outcome.detectors[i].scores {
                    if s.n_c == n_c && s.gamma <= gamma {
                        assert_eq!(s.false_alarm, *score >= s.gamma, "{det} {d:?} {s:?}");
                        seen[usize::from(s.false_alarm)] = true;
                    }
                }
            }
            assert!(seen[0] && seen[1], "{det}: both outcomes occur: {scored:?}");
        }
    }

    #[test]
    fn values_follow_z_and_the_choice_stays_nominal() {
        let c = campaign(SMALL);
        let fa = FalseAlarm::new(c.clone(), "pi", 1.2, 1, 0.1).unwrap();
        let names = fa.keys(false);
        assert_eq!(
            names,
            [
                "load.f_0",
                "command.amplitude",
                "command.period",
                "sensor.sigma_y"
            ]
        );
        assert_eq!(fa.dim(), 3, "the period is a choice: not tilted");
        let v = fa.values(4, &[0.0, 0.0, 0.0]);
        assert!(v[0].abs() < 1e-9 && (v[1] - 0.125).abs() < 1e-12);
        assert_eq!(
            v[2],
            c.scenario(4).command.period,
            "drawn as the campaign draws it"
        );
        let s = fa.scenario(4, &v);
        assert_eq!(
            s.noise_seed,
            c.scenario(4).noise_seed,
            "noise from (seed, run id)"
        );
        assert!((s.sigma_y - 10f64.powf(-4.5)).abs() < 1e-15);
    }

    #[test]
    fn bad_input_is_refused() {
        let c = campaign(SMALL);
        let err = FalseAlarm::new(c.clone(), "kalman", 2.0, 1, 0.5).unwrap_err();
        assert!(err.to_string().contains("`kalman`"), "{err}");
        assert!(err.to_string().contains("pi, fo"), "{err}");
        for (gamma, n_c, floor) in [(0.0, 1, 0.5), (-1.0, 1, 0.5), (2.0, 0, 0.5), (2.0, 1, 2.0)] {
            assert!(FalseAlarm::new(c.clone(), "pi", gamma, n_c, floor).is_err());
        }
        let no_healthy = SMALL.replace("none = 1.0", "none = 0.0");
        let err = FalseAlarm::new(campaign(&no_healthy), "pi", 2.0, 1, 0.5).unwrap_err();
        assert!(err.to_string().contains("fault-free"), "{err}");
    }

    #[test]
    fn on_the_full_plant_the_score_is_the_campaigns_fa_gamma_where_false_alarms_are() {
        // The validation box (bench.toml without faults), 64 runs drawn about the proposal
        // the cross-entropy method fitted there at gamma = 1.62 (docs/rare.md): full plant,
        // Lawson, 40 s. Each run's score on the estimate's grid [floor, gamma] is the
        // campaign's own fa_gamma on its grid (1 .. 4): bit for bit between 1 and gamma, and
        // on the same side of gamma.
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../campaigns/rare-validation.toml");
        let c = Campaign::load(&path).unwrap();
        let gamma = 1.62;
        let fa = FalseAlarm::new(c.clone(), "pi", gamma, 1, gamma / 4.0).unwrap();
        let mean = [-1.66, -0.98, -0.07, -0.33, -0.14, 0.12, -0.64, 1.66, 1.60];
        let sd = [0.75, 0.79, 0.94, 0.95, 1.21, 1.0, 1.92, 0.75, 0.75];
        assert_eq!(fa.dim(), mean.len());
        let proposal = crate::ce::Proposal {
            mean: mean.to_vec(),
            sd: sd.to_vec(),
        };
        let draws: Vec<Draw> = (0..64)
            .map(|run_id| Draw {
                run_id,
                z: proposal.draw(99, run_id),
            })
            .collect();
        let scored = fa.score(&draws);
        let detectors = c.detectors().unwrap();
        let i = detector_index(&detectors, "pi").unwrap();
        let scenarios: Vec<Scenario> = draws
            .iter()
            .zip(&scored)
            .map(|(d, (_, facts))| fa.scenario(d.run_id, &facts.values))
            .collect();
        let mut hits = 0;
        for (chunk, scored) in scenarios.chunks(BATCH).zip(scored.chunks(BATCH)) {
            for (outcome, (score, _)) in run_batch(chunk, &detectors, &c.grid).iter().zip(scored) {
                let g = outcome.detectors[i].fa_gammas[0].unwrap_or(f64::NEG_INFINITY);
                assert_eq!(*score >= gamma, g >= gamma, "{score} vs {g}");
                if g > 1.0 && g < gamma {
                    assert_eq!(score.to_bits(), g.to_bits(), "{score} vs {g}");
                }
                hits += usize::from(g >= gamma);
            }
        }
        assert!((4..60).contains(&hits), "both outcomes occur: {hits} of 64");
    }
}
