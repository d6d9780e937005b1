//! The harness's worst cases: the objectives of a campaign's box.
//!
//! - [`Target::PeakRatio`]: a fault-free run's peak ratio for one detector, the largest
//!   `|F_hat| / bound` (spec section 9): the smallest `gamma` free of false alarms at
//!   `n_c = 1`. The box is every randomised quantity a fault-free run draws.
//! - [`Target::Latency`]: a run with a fault of one kind, its detection latency at
//!   (`gamma`, `n_c`); a miss counts as the run's duration, longer than any latency. The box
//!   adds the fault's own quantities (onset, duration, and the kind's: jam position and
//!   vibration, and where it locks when the campaign draws both; friction multiplier; extra
//!   force). A jam whose position is never reached is no fault: it scores `-inf`.
//!
//! **Noise.** By default every candidate gets the same sensor-noise realisation ([`Noise::Fixed`],
//! common random numbers): the noise seed of run 0 of the campaign, so the objective is a
//! deterministic function of the box and the optimiser compares like with like, and the
//! worst case replays as run 0 of the file [`WorstCase::replay`] writes. `sigma_y` stays a
//! coordinate (how loud the noise is), the realisation is fixed. [`Noise::Off`] sets
//! `sigma_y = 0` and drops it from the box.
//!
//! A diverged run keeps the value of its samples before divergence and says so in its facts.

use eha_campaign::{Campaign, CampaignSpec, Dist, Param};
use eha_plant::{Fault, FaultKind};
use eha_sim::{BATCH, Detectors, Grid, Outcome, Scenario, run_batch};
use rayon::prelude::*;
#[cfg(test)]
use std::path::Path;

use crate::space::{Axis, Domain, Quantity};
use crate::{Objective, WorstError};

/// The fault kinds a latency objective takes, by their campaign names.
pub const FAULT_KINDS: [&str; 3] = ["jam", "friction", "force"];

/// What a search maximises.
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// The fault-free peak ratio.
    PeakRatio,
    /// The detection latency of a fault of `kind` (one of [`FAULT_KINDS`]) at (`gamma`, `n_c`).
    Latency {
        kind: &'static str,
        gamma: f64,
        n_c: u32,
    },
}

/// How the sensor noise is treated (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Noise {
    /// One realisation for every candidate: run 0's noise seed.
    Fixed,
    /// No sensor noise.
    Off,
}

/// What an evaluated run was, besides its value.
#[derive(Clone, Debug, PartialEq)]
pub struct RunFacts {
    /// Every coordinate's value, in the order of the domain.
    pub values: Vec<f64>,
    pub noise_seed: u64,
    pub diverged: Option<String>,
    /// The fault engaged (always false for the peak ratio).
    pub engaged: bool,
    /// The fault was detected at the threshold (`None` when no fault engaged).
    pub detected: Option<bool>,
}

/// A worst-case problem on a campaign's box.
#[derive(Clone, Debug)]
pub struct WorstCase {
    campaign: Campaign,
    detectors: Detectors,
    detector: usize,
    grid: Grid,
    pub detector_name: String,
    pub target: Target,
    pub noise: Noise,
    pub domain: Domain,
}

impl WorstCase {
    /// The problem of maximising `target` for `detector` over `campaign`'s box.
    pub fn new(
        campaign: Campaign,
        detector: &str,
        target: Target,
        noise: Noise,
    ) -> Result<Self, WorstError> {
        let bad = |m: String| Err(WorstError::Settings(m));
        let source = campaign.source.display().to_string();
        let detectors = campaign
            .detectors()
            .map_err(|e| WorstError::Settings(format!("{source}: detectors: {e}")))?;
        let names = detectors.names();
        let Some(index) = names.iter().position(|n| n.as_str() == detector) else {
            let known: Vec<&str> = names.iter().map(|n| n.as_str()).collect();
            return bad(format!(
                "--detector {detector}: {source} has no such detector (it scores {})",
                known.join(", ")
            ));
        };
        let mix = &campaign.spec.fault.mix;
        let mut quantities: Vec<Quantity> = campaign
            .fault_free_quantities()
            .into_iter()
            .filter(|(key, _)| !(noise == Noise::Off && *key == "sensor.sigma_y"))
            .filter_map(|(key, dist)| Quantity::of(key, dist))
            .collect();
        let grid = match &target {
            Target::PeakRatio => {
                if mix.none <= 0.0 {
                    return bad(format!(
                        "{source} has no fault-free runs (`fault.mix.none = 0`): the peak ratio \
                         is a fault-free run's"
                    ));
                }
                // The peak ratio does not depend on the grid; one high threshold keeps the
                // scorer on its fast path.
                let top = campaign.grid.gammas.iter().copied().fold(1.0, f64::max);
                Grid {
                    gammas: vec![top],
                    confirmations: vec![1],
                }
            }
            Target::Latency { kind, gamma, n_c } => {
                if !(gamma.is_finite() && *gamma > 0.0) {
                    return bad(format!("--gamma {gamma}: must be a finite number > 0"));
                }
                if *n_c == 0 {
                    return bad("--n-c 0: a confirmation count is at least 1 sample".into());
                }
                let weight = match *kind {
                    "jam" => mix.jam,
                    "friction" => mix.friction,
                    _ => mix.force,
                };
                if weight <= 0.0 {
                    return bad(format!(
                        "--fault {kind}: {source} has no such faults (`fault.mix.{kind} = 0`)"
                    ));
                }
                quantities.extend(fault_quantities(&campaign.spec, kind));
                Grid {
                    gammas: vec![*gamma],
                    confirmations: vec![*n_c],
                }
            }
        };
        Ok(Self {
            campaign,
            detectors,
            detector: index,
            grid,
            detector_name: detector.to_owned(),
            target,
            noise,
            domain: Domain { quantities },
        })
    }

    pub fn campaign(&self) -> &Campaign {
        &self.campaign
    }

    /// The scenario at these coordinate values (in the order of the domain).
    pub fn scenario(&self, values: &[f64]) -> Scenario {
        let value = |key: &str, dist: &Dist| {
            self.domain
                .value_of(key, values)
                .unwrap_or_else(|| self.campaign.draw(0, key, dist))
        };
        let mut scenario = self.campaign.scenario_with(0, value);
        if self.noise == Noise::Off {
            scenario.sigma_y = 0.0;
        }
        let f = &self.campaign.spec.fault;
        scenario.fault = match self.target {
            Target::PeakRatio => None,
            Target::Latency { kind, .. } => Some(Fault {
                kind: match kind {
                    "jam" => {
                        let at_onset = self
                            .domain
                            .value_of("fault.jam.lock", values)
                            .unwrap_or(f.jam.lock_at_onset)
                            >= 0.5;
                        FaultKind::Jam {
                            position: (!at_onset)
                                .then(|| value("fault.jam.position", &f.jam.position.0)),
                            vibration: value("fault.jam.vibration", &f.jam.vibration.0),
                        }
                    }
                    "friction" => FaultKind::Friction {
                        multiplier: value("fault.friction.multiplier", &f.friction.multiplier.0),
                    },
                    _ => FaultKind::Force {
                        force: value("fault.force.force", &f.force.force.0),
                    },
                },
                onset: value("fault.onset_s", &f.onset_s.0),
                duration: value("fault.duration_s", &f.duration_s.0),
            }),
        };
        scenario
    }

    /// The campaign of one run that is this scenario: every coordinate fixed at `values`,
    /// the fault mix reduced to the target's kind, the noise as searched. Its run 0 is
    /// [`WorstCase::scenario`]`(values)`, so `eha-mc simulate` replays it.
    pub fn replay(&self, values: &[f64]) -> Result<Campaign, WorstError> {
        let mut spec = self.campaign.spec.clone();
        spec.name = format!("{}_worst_{}", spec.name, self.detector_name);
        spec.runs = 1;
        for (q, v) in self.domain.quantities.iter().zip(values) {
            fix(&mut spec, q.key, *v);
        }
        if self.noise == Noise::Off {
            spec.sensor.sigma_y = Param(Dist::fixed(0.0));
        }
        let mix = &mut spec.fault.mix;
        let kind = match self.target {
            Target::PeakRatio => "none",
            Target::Latency { kind, .. } => kind,
        };
        for (name, weight) in [
            ("none", &mut mix.none),
            ("jam", &mut mix.jam),
            ("friction", &mut mix.friction),
            ("force", &mut mix.force),
        ] {
            *weight = if name == kind { 1.0 } else { 0.0 };
        }
        Campaign::resolve(spec, &self.campaign.source).map_err(|e| {
            WorstError::Settings(format!("the worst case does not make a campaign: {e}"))
        })
    }
}

impl Objective for WorstCase {
    type Facts = RunFacts;

    fn dim(&self) -> usize {
        self.domain.dim()
    }

    /// Simulate every point in SIMD batches of up to [`BATCH`], the batches spread over
    /// rayon's threads and collected in order.
    fn evaluate(&self, points: &[Vec<f64>]) -> Vec<(f64, RunFacts)> {
        let values: Vec<Vec<f64>> = points.iter().map(|u| self.domain.values(u)).collect();
        let scenarios: Vec<Scenario> = values.iter().map(|v| self.scenario(v)).collect();
        let outcomes = self.simulate(&scenarios);
        outcomes
            .into_iter()
            .zip(scenarios.iter().zip(values))
            .map(|(outcome, (scenario, values))| {
                let value = self.value_of(&outcome, scenario, self.detector);
                let det = &outcome.detectors[self.detector];
                let facts = RunFacts {
                    values,
                    noise_seed: scenario.noise_seed,
                    diverged: outcome.diverged.map(|d| d.to_string()),
                    engaged: outcome.engaged.is_some(),
                    detected: det.scores[0].detected,
                };
                (value, facts)
            })
            .collect()
    }
}

impl WorstCase {
    /// Simulate every scenario in SIMD batches of up to [`BATCH`], the batches spread over
    /// rayon's threads and collected in order.
    pub fn simulate(&self, scenarios: &[Scenario]) -> Vec<Outcome> {
        // Equal batches, as few as BATCH allows: 40 candidates run as 2 batches of 20.
        let batches = scenarios.len().div_ceil(BATCH).max(1);
        let size = scenarios.len().div_ceil(batches).max(1);
        scenarios
            .par_chunks(size)
            .map(|chunk| run_batch(chunk, &self.detectors, &self.grid))
            .collect::<Vec<_>>()
            .into_iter()
            .flatten()
            .collect()
    }

    /// The objective's value of one simulated run for the detector at `detector` (an index
    /// into the campaign's detectors): the fault-free peak ratio, or the latency (a miss: the
    /// run's duration; `-inf` when no fault engaged).
    pub fn value_of(&self, outcome: &Outcome, scenario: &Scenario, detector: usize) -> f64 {
        let det = &outcome.detectors[detector];
        match self.target {
            Target::PeakRatio => det.peak_ratio.unwrap_or(f64::NEG_INFINITY),
            Target::Latency { .. } => match det.scores[0].detected {
                None => f64::NEG_INFINITY,
                Some(true) => det.scores[0].latency.expect("a detection has a latency"),
                Some(false) => scenario.duration,
            },
        }
    }

    /// The campaign's detectors, in the order of their outcomes.
    pub fn detectors(&self) -> &Detectors {
        &self.detectors
    }
}

/// The coordinates of a fault of `kind`: onset, duration, and the kind's own.
fn fault_quantities(spec: &CampaignSpec, kind: &str) -> Vec<Quantity> {
    let f = &spec.fault;
    let mut quantities: Vec<Option<Quantity>> = vec![
        Quantity::of("fault.onset_s", &f.onset_s.0),
        Quantity::of("fault.duration_s", &f.duration_s.0),
    ];
    match kind {
        "jam" => {
            let p = f.jam.lock_at_onset;
            if p > 0.0 && p < 1.0 {
                let both = Axis::Choice {
                    values: vec![0.0, 1.0],
                };
                // 1 (at onset) with probability p, as the campaign draws it.
                let law = Dist::Choice {
                    values: vec![0.0, 1.0],
                    weights: Some(vec![1.0 - p, p]),
                };
                quantities.push(Some(Quantity::new("fault.jam.lock", both, law)));
            }
            if p < 1.0 {
                quantities.push(Quantity::of("fault.jam.position", &f.jam.position.0));
            }
            quantities.push(Quantity::of("fault.jam.vibration", &f.jam.vibration.0));
        }
        "friction" => quantities.push(Quantity::of(
            "fault.friction.multiplier",
            &f.friction.multiplier.0,
        )),
        _ => quantities.push(Quantity::of("fault.force.force", &f.force.force.0)),
    }
    quantities.into_iter().flatten().collect()
}

/// Fix the quantity drawn under `key` at `value` in a campaign spec.
fn fix(spec: &mut CampaignSpec, key: &str, value: f64) {
    let p = Param(Dist::fixed(value));
    let t = &mut spec.truth;
    match key {
        "r" => t.r = Some(p),
        "k_i" => t.k_i = Some(p),
        "k_emf" => t.k_emf = Some(p),
        "d" => t.d = Some(p),
        "m" => t.m = Some(p),
        "s" => t.s = Some(p),
        "f_v" => t.f_v = Some(p),
        "k_dp" => t.k_dp = Some(p),
        "b" => t.b = Some(p),
        "v_0" => t.v_0 = Some(p),
        "j" => t.j = Some(p),
        "k_l" => t.k_l = Some(p),
        "load.k_aero" => spec.load.k_aero = p,
        "load.alpha" => spec.load.alpha = p,
        "load.f_0" => spec.load.f_0 = p,
        "command.amplitude" => spec.command.amplitude = p,
        "command.period" => spec.command.period = p,
        "sensor.sigma_y" => spec.sensor.sigma_y = p,
        "fault.onset_s" => spec.fault.onset_s = p,
        "fault.duration_s" => spec.fault.duration_s = p,
        "fault.jam.lock" => spec.fault.jam.lock_at_onset = value,
        "fault.jam.position" => spec.fault.jam.position = p,
        "fault.jam.vibration" => spec.fault.jam.vibration = p,
        "fault.friction.multiplier" => spec.fault.friction.multiplier = p,
        "fault.force.force" => spec.fault.force.force = p,
        _ => unreachable!("no campaign quantity is drawn under {key}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Settings, search};

    /// Short reduced-plant runs over a box of every kind of axis, with every fault kind.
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
        period = { dist = "choice", values = [1.0, 2.0] }
        [sensor]
        sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
        [truth]
        m = { dist = "normal", mean = 100.0, sd = 5.0, min = 80.0 }
        [fault]
        onset_s = { dist = "uniform", min = 0.5, max = 2.0 }
        duration_s = 0.5
        [fault.mix]
        none = 1.0
        jam = 1.0
        friction = 0.0
        force = 1.0
        [fault.jam]
        lock_at_onset = 0.5
        position = { dist = "uniform", min = 0.02, max = 0.15 }
        vibration = { dist = "uniform", min = 0.0, max = 0.015 }
        [decision]
        gammas = [1.0, 2.0]
    "#;

    fn campaign() -> Campaign {
        Campaign::parse(SMALL, Path::new("small.toml")).unwrap()
    }

    fn small_search(problem: &WorstCase) -> crate::Outcome<RunFacts> {
        let settings = Settings {
            evaluations: 60,
            particles: 20,
            seed: 3,
        };
        search(problem, &settings).unwrap()
    }

    /// The worst case's replay file, read back as `simulate` reads it: its run 0 is the worst
    /// scenario, and simulating it gives the worst value bit for bit.
    fn assert_replays(problem: &WorstCase) {
        let outcome = small_search(problem);
        let worst = outcome.worst();
        let text = problem.replay(&worst.facts.values).unwrap().resolved_toml();
        let replay = Campaign::parse(&text, Path::new("worst.toml")).unwrap();
        let scenario = replay.scenario(0);
        assert_eq!(scenario, problem.scenario(&worst.facts.values));
        let outcome = eha_sim::run(&scenario, &replay.detectors().unwrap(), &replay.grid, None);
        let det = &outcome.detectors[problem.detector];
        let value = match problem.target {
            Target::PeakRatio => det.peak_ratio.unwrap(),
            Target::Latency { gamma, n_c, .. } => {
                let s = det
                    .scores
                    .iter()
                    .find(|s| s.gamma == gamma && s.n_c == n_c)
                    .unwrap();
                s.latency.unwrap_or(scenario.duration)
            }
        };
        assert_eq!(
            value.to_bits(),
            worst.value.to_bits(),
            "{:?}",
            problem.target
        );
        // Every evaluated value lies inside its quantity's support.
        for e in &outcome_values(problem) {
            for (q, v) in problem.domain.quantities.iter().zip(e) {
                let (lo, hi) = q.axis.range();
                assert!((lo..=hi).contains(v), "{}: {v}", q.name);
            }
        }
    }

    fn outcome_values(problem: &WorstCase) -> Vec<Vec<f64>> {
        small_search(problem)
            .history
            .into_iter()
            .map(|e| e.facts.values)
            .collect()
    }

    #[test]
    fn the_worst_peak_ratio_replays_from_its_file() {
        let problem = WorstCase::new(campaign(), "pi", Target::PeakRatio, Noise::Fixed).unwrap();
        let names = problem.domain.names();
        assert_eq!(
            names,
            [
                "truth.m",
                "load.f_0",
                "command.amplitude",
                "command.period",
                "sensor.sigma_y"
            ]
        );
        // The normal reaches 4 sd above its mean, its truncation below.
        assert_eq!(
            problem.domain.quantities[0].axis,
            Axis::Linear {
                lo: 80.0,
                hi: 120.0
            }
        );
        assert_replays(&problem);
    }

    #[test]
    fn the_worst_latency_replays_from_its_file_with_the_faults_own_quantities() {
        let jam = Target::Latency {
            kind: "jam",
            gamma: 1.0,
            n_c: 1,
        };
        let problem = WorstCase::new(campaign(), "fo", jam, Noise::Fixed).unwrap();
        let names = problem.domain.names();
        assert_eq!(
            &names[5..],
            [
                "fault.onset_s",
                "fault.jam.lock",
                "fault.jam.position",
                "fault.jam.vibration"
            ]
        );
        assert_replays(&problem);
        let force = Target::Latency {
            kind: "force",
            gamma: 2.0,
            n_c: 1,
        };
        assert_replays(&WorstCase::new(campaign(), "pi", force, Noise::Off).unwrap());
    }

    #[test]
    fn noise_off_is_silent_and_fixed_noise_is_common_to_every_candidate() {
        let off = WorstCase::new(campaign(), "pi", Target::PeakRatio, Noise::Off).unwrap();
        assert!(
            off.domain
                .quantities
                .iter()
                .all(|q| q.key != "sensor.sigma_y")
        );
        let values = vec![100.0, 0.0, 0.1, 1.0];
        assert_eq!(off.scenario(&values).sigma_y, 0.0);
        assert_replays(&off);
        let fixed = WorstCase::new(campaign(), "pi", Target::PeakRatio, Noise::Fixed).unwrap();
        let seeds: Vec<u64> = small_search(&fixed)
            .history
            .iter()
            .map(|e| e.facts.noise_seed)
            .collect();
        assert!(
            seeds
                .iter()
                .all(|s| *s == campaign().scenario(0).noise_seed)
        );
    }

    #[test]
    fn what_cannot_be_searched_is_refused_by_name() {
        let err = |c: Campaign, det: &str, t: Target| {
            WorstCase::new(c, det, t, Noise::Fixed)
                .unwrap_err()
                .to_string()
        };
        let e = err(campaign(), "kalman", Target::PeakRatio);
        assert!(
            e.contains("--detector kalman") && e.contains("pi, fo"),
            "{e}"
        );
        let friction = Target::Latency {
            kind: "friction",
            gamma: 1.0,
            n_c: 1,
        };
        assert!(err(campaign(), "pi", friction).contains("fault.mix.friction = 0"));
        let zero = Target::Latency {
            kind: "jam",
            gamma: 0.0,
            n_c: 1,
        };
        assert!(err(campaign(), "pi", zero).contains("--gamma 0"));
        let no_free = SMALL.replace("none = 1.0", "none = 0.0");
        let c = Campaign::parse(&no_free, Path::new("small.toml")).unwrap();
        assert!(err(c, "pi", Target::PeakRatio).contains("fault.mix.none = 0"));
    }
}
