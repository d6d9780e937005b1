//! The harness's sensitivity studies: Sobol indices of a detector's fault-free peak ratio, or
//! of its detection latency for a fault kind, over a campaign's randomised quantities.
//!
//! **Factors.** Every randomised quantity a run of the objective draws (the box of
//! [`eha_worst::eha::WorstCase`]: the fault-free quantities, and for a latency the fault's),
//! each drawn by its campaign distribution through its inverse distribution function
//! ([`eha_worst::space::Domain::quantiles`]): the indices split the variance the campaign's
//! own law gives the objective.
//!
//! **Noise** ([`Noise`]). By default the sensor-noise realisation is a factor of its own,
//! `sensor.noise` (a group of all the noise samples of a run): row `j` of `A` has the noise of
//! the campaign's run `j`, row `j` of `B` that of run `n + j`, and `A_B^noise` swaps it like
//! any column. Its indices say how much of the objective's variance the noise alone, and with
//! the parameters, explains; the parameters' indices are then of the whole objective.
//! `fixed` gives every evaluation run 0's realisation (the indices of the objective given one
//! realisation, as the worst-case search sees it); `off` sets `sigma_y = 0`.
//!
//! The objective's value per evaluation is [`eha_worst::eha::WorstCase::value_of`]'s: a miss
//! counts as the run's duration, and a fault that never engaged has no value (its row leaves
//! the estimators; the count is reported).

use eha_campaign::Campaign;
use eha_sim::Scenario;
use eha_worst::eha::{Noise as WorstNoise, Target, WorstCase};

use crate::SensError;
use crate::saltelli::{Design, Indices, Matrix, Point};

/// The factor name of the sensor-noise realisation under [`Noise::Factor`].
pub const NOISE_FACTOR: &str = "sensor.noise";

/// How the sensor noise enters (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Noise {
    /// The realisation is a factor (`sensor.noise`).
    Factor,
    /// Run 0's realisation for every evaluation.
    Fixed,
    /// No sensor noise.
    Off,
}

impl Noise {
    pub fn name(self) -> &'static str {
        match self {
            Noise::Factor => "factor",
            Noise::Fixed => "fixed",
            Noise::Off => "off",
        }
    }

    /// The treatment as a sentence, for the output files and the printout.
    pub fn describe(self) -> &'static str {
        match self {
            Noise::Factor => {
                "a factor: the realisation of row j of A is the campaign's run j's, of B run \
                 n + j's, swapped in A_B^noise like any column"
            }
            Noise::Fixed => "fixed: every evaluation has the campaign's run 0's realisation",
            Noise::Off => "off: sigma_y = 0",
        }
    }
}

/// A sensitivity study of one objective for some of a campaign's detectors.
#[derive(Clone, Debug)]
pub struct Study {
    problem: WorstCase,
    /// (name, index among the campaign's detectors), in the order asked for.
    pub detectors: Vec<(String, usize)>,
    pub noise: Noise,
    pub design: Design,
}

/// One evaluation of the design.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub point: Point,
    /// Each quantity's value, in the order of the box (the noise factor has none).
    pub values: Vec<f64>,
    pub noise_seed: u64,
    pub diverged: Option<String>,
    /// The objective per detector of the study, in its order.
    pub objective: Vec<f64>,
}

/// A study's evaluations and each detector's indices.
#[derive(Clone, Debug)]
pub struct StudyOutcome {
    pub evaluations: Vec<Evaluation>,
    pub indices: Vec<Indices>,
}

impl Study {
    /// The study of `target` for `detectors` (all of the campaign's when empty) with a design
    /// of `base` rows from the Sobol sequence of `seed`.
    pub fn new(
        campaign: Campaign,
        detectors: &[String],
        target: Target,
        noise: Noise,
        base: usize,
        seed: u64,
    ) -> Result<Self, SensError> {
        let source = campaign.source.display().to_string();
        let all: Vec<String> = campaign
            .detectors()
            .map_err(|e| SensError::Settings(format!("{source}: detectors: {e}")))?
            .names()
            .iter()
            .map(|n| n.as_str().to_owned())
            .collect();
        let wanted: Vec<String> = if detectors.is_empty() {
            all.clone()
        } else {
            detectors.to_vec()
        };
        let worst_noise = if noise == Noise::Off {
            WorstNoise::Off
        } else {
            WorstNoise::Fixed
        };
        // The worst-case problem checks the first detector, the target and the campaign.
        let problem = WorstCase::new(campaign, &wanted[0], target, worst_noise)
            .map_err(|e| SensError::Settings(e.to_string()))?;
        let mut chosen = Vec::new();
        for name in &wanted {
            let Some(index) = all.iter().position(|n| n == name) else {
                return Err(SensError::Settings(format!(
                    "--detector {name}: {source} has no such detector (it scores {})",
                    all.join(", ")
                )));
            };
            if chosen.iter().any(|(n, _)| n == name) {
                return Err(SensError::Settings(format!(
                    "--detector {name} is given twice"
                )));
            }
            chosen.push((name.clone(), index));
        }
        let d = problem.domain.dim() + usize::from(noise == Noise::Factor);
        let design = Design::new(base, d, seed)?;
        Ok(Self {
            problem,
            detectors: chosen,
            noise,
            design,
        })
    }

    pub fn problem(&self) -> &WorstCase {
        &self.problem
    }

    pub fn campaign(&self) -> &Campaign {
        self.problem.campaign()
    }

    /// The factors' names, in the design's column order: the quantities' campaign keys, then
    /// [`NOISE_FACTOR`] under [`Noise::Factor`].
    pub fn factors(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .problem
            .domain
            .names()
            .iter()
            .map(|n| (*n).to_owned())
            .collect();
        if self.noise == Noise::Factor {
            names.push(NOISE_FACTOR.to_owned());
        }
        names
    }

    /// The scenario of a design point.
    fn scenario(&self, point: &Point) -> (Vec<f64>, Scenario) {
        let q = self.problem.domain.dim();
        let values = self.problem.domain.quantiles(&point.u[..q]);
        let mut scenario = self.problem.scenario(&values);
        if self.noise == Noise::Factor {
            let from_b = match point.matrix {
                Matrix::A => false,
                Matrix::B => true,
                Matrix::AB(i) => i == q,
            };
            let run = point.row as u64 + if from_b { self.design.n as u64 } else { 0 };
            scenario.noise_seed = self.campaign().noise_seed(run);
        }
        (values, scenario)
    }

    /// Run the design (in SIMD batches over rayon's threads) and estimate every detector's
    /// indices with `bootstrap` resamples from `seed`. `progress` is told the evaluations done.
    pub fn run(
        &self,
        bootstrap: usize,
        seed: u64,
        progress: impl Fn(usize) + Sync,
    ) -> Result<StudyOutcome, SensError> {
        let points = self.design.points();
        let mut evaluations = Vec::with_capacity(points.len());
        // A few thousand runs at a time: the progress moves and memory stays small.
        for block in points.chunks(4096) {
            let (values, scenarios): (Vec<Vec<f64>>, Vec<Scenario>) =
                block.iter().map(|p| self.scenario(p)).unzip();
            let outcomes = self.problem.simulate(&scenarios);
            for (((point, values), scenario), outcome) in
                block.iter().zip(values).zip(&scenarios).zip(&outcomes)
            {
                evaluations.push(Evaluation {
                    point: point.clone(),
                    values,
                    noise_seed: scenario.noise_seed,
                    diverged: outcome.diverged.map(|d| d.to_string()),
                    objective: self
                        .detectors
                        .iter()
                        .map(|(_, d)| self.problem.value_of(outcome, scenario, *d))
                        .collect(),
                });
            }
            progress(evaluations.len());
        }
        let indices = (0..self.detectors.len())
            .map(|k| {
                let values: Vec<f64> = evaluations.iter().map(|e| e.objective[k]).collect();
                self.design.indices(&values, bootstrap, seed).map_err(|e| {
                    SensError::Settings(format!("detector {}: {e}", self.detectors[k].0))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(StudyOutcome {
            evaluations,
            indices,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// Short reduced-plant runs: the load's offset drives the peak ratio, the mass barely.
    const SMALL: &str = r#"
        name = "small"
        seed = 11
        runs = 10
        duration_s = 3.0
        [simulation]
        plant = "reduced"
        [load]
        f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
        [command]
        amplitude = { dist = "uniform", min = 0.05, max = 0.2 }
        period = 1.0
        [sensor]
        sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
        [truth]
        m = { dist = "uniform", min = 99.0, max = 101.0 }
        [fault.mix]
        none = 1.0
        jam = 1.0
        [decision]
        gammas = [1.0, 2.0]
    "#;

    fn study(noise: Noise, detectors: &[String]) -> Study {
        let campaign = Campaign::parse(SMALL, Path::new("small.toml")).unwrap();
        Study::new(campaign, detectors, Target::PeakRatio, noise, 64, 3).unwrap()
    }

    #[test]
    fn factors_follow_the_box_and_the_noise_treatment() {
        let s = study(Noise::Factor, &[]);
        assert_eq!(
            s.factors(),
            [
                "truth.m",
                "load.f_0",
                "command.amplitude",
                "sensor.sigma_y",
                NOISE_FACTOR
            ]
        );
        assert_eq!(
            s.detectors.iter().map(|d| d.0.as_str()).collect::<Vec<_>>(),
            ["pi", "fo"]
        );
        assert_eq!(study(Noise::Fixed, &[]).factors().len(), 4);
        let off = study(Noise::Off, &["fo".into()]);
        assert_eq!(off.factors(), ["truth.m", "load.f_0", "command.amplitude"]);
        assert_eq!(off.detectors, [("fo".to_string(), 1)]);
    }

    /// Each evaluation is the scenario its point says: quantities by their law, the noise of
    /// the row's matrix; the same study gives the same outcome.
    #[test]
    fn evaluations_follow_the_design_and_repeat() {
        let s = study(Noise::Factor, &[]);
        let got = s.run(50, 1, |_| {}).unwrap();
        assert_eq!(got.evaluations.len(), 64 * 7);
        let n = 64;
        let c = s.campaign();
        let seed_of = |i: usize| got.evaluations[i].noise_seed;
        assert_eq!(seed_of(5), c.noise_seed(5), "A row 5");
        assert_eq!(seed_of(n + 5), c.noise_seed(n as u64 + 5), "B row 5");
        assert_eq!(seed_of(2 * n + 5), c.noise_seed(5), "A_B^1 keeps A's noise");
        assert_eq!(
            seed_of(6 * n + 5),
            c.noise_seed(n as u64 + 5),
            "A_B^noise takes B's"
        );
        let f0 = &got.evaluations[3];
        let want = -60.0 + 120.0 * f0.point.u[1];
        assert!((f0.values[1] - want).abs() < 1e-9, "uniform f_0 by its law");
        let again = s.run(50, 1, |_| {}).unwrap();
        assert_eq!(again.evaluations, got.evaluations);
        assert_eq!(again.indices, got.indices);
        // The offset of the load drives the observers' peak ratio more than a 1 % mass spread.
        for (k, (name, _)) in s.detectors.iter().enumerate() {
            let ix = &got.indices[k].factors;
            assert!(ix[1].total.value > ix[0].total.value, "{name}: {ix:?}");
        }
    }

    #[test]
    fn unknown_or_repeated_detectors_are_refused() {
        let campaign = Campaign::parse(SMALL, Path::new("small.toml")).unwrap();
        let bad = |d: &[&str]| {
            let d: Vec<String> = d.iter().map(|s| s.to_string()).collect();
            Study::new(
                campaign.clone(),
                &d,
                Target::PeakRatio,
                Noise::Factor,
                64,
                1,
            )
            .unwrap_err()
            .to_string()
        };
        assert!(bad(&["pi", "nope"]).contains("nope"));
        assert!(bad(&["pi", "pi"]).contains("twice"));
        let e = Study::new(campaign, &[], Target::PeakRatio, Noise::Factor, 100, 1).unwrap_err();
        assert!(e.to_string().contains("power of two"), "{e}");
    }
}
