//! One run: the truth closed loop, the measurement, the detectors and the scoring, sample by
//! sample.

use eha_detect::Detector;
use eha_plant::{ClosedLoop, Divergence, FaultKind, FullPlant, Phase, Plant, ReducedPlant};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::decision::Grid;
use crate::detectors::{DetectorId, Detectors};
use crate::scenario::{PlantKind, Scenario};
use crate::score::{Region, Score, Scorer};
use crate::trace::{Sample, Trace};

/// What one detector did in one run.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorOutcome {
    pub id: DetectorId,
    /// Largest `|F_hat| / bound` where an alarm would be false (spec section 9).
    pub peak_ratio: Option<f64>,
    /// One score per grid point, in grid order.
    pub scores: Vec<Score>,
}

/// The result of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// When the fault engaged, s (`None`: no fault, or it never engaged).
    pub engaged: Option<f64>,
    /// When the fault released, s (`None`: not within the run).
    pub released: Option<f64>,
    /// The run stopped being physical: when and why. Scores cover the samples before.
    pub diverged: Option<Divergence>,
    /// Samples simulated.
    pub samples: u64,
    /// Time during which an alarm would be false ("fault-free operation"), s.
    pub healthy_time: f64,
    pub detectors: Vec<DetectorOutcome>,
}

/// Simulate `scenario`, score every detector at every grid point, and fill `trace` if given
/// (its alarms are those of the grid's first point). Pure: the same inputs give the same
/// outcome, bit for bit, on any thread.
pub fn run(
    scenario: &Scenario,
    detectors: &Detectors,
    grid: &Grid,
    trace: Option<&mut Trace>,
) -> Outcome {
    let s = scenario;
    match s.plant {
        PlantKind::Full => drive(FullPlant::new(s.params, s.load), s, detectors, grid, trace),
        PlantKind::Reduced => drive(
            ReducedPlant::new(s.params, s.load),
            s,
            detectors,
            grid,
            trace,
        ),
    }
}

fn drive<P: Plant<N>, const N: usize>(
    plant: P,
    s: &Scenario,
    detectors: &Detectors,
    grid: &Grid,
    mut trace: Option<&mut Trace>,
) -> Outcome {
    let mut sim = ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, s.substeps);
    let mut bank = detectors.list.clone();
    let mut scorers: Vec<Scorer> = bank.iter().map(|_| Scorer::new(grid, s.t_s)).collect();
    let mut noise = ChaCha8Rng::seed_from_u64(s.noise_seed);
    let mut vibration = noise.clone();
    vibration.set_stream(1);
    let amplitude = match s.fault.map(|f| f.kind) {
        Some(FaultKind::Jam { vibration, .. }) => vibration,
        _ => 0.0,
    };
    if let Some(trace) = trace.as_deref_mut() {
        trace.reset(&detectors.ids(), s.samples() as usize);
    }

    let n = s.samples();
    // Per-sample scratch for traces, allocated once.
    let mut estimates = vec![0.0; bank.len()];
    let mut first_alarms = vec![false; bank.len()];
    let (mut healthy_samples, mut diverged, mut simulated) = (0u64, None, 0u64);
    for k in 0..n {
        let t = sim.time();
        let jammed = sim.jammed();
        let mut y = sim.position();
        if s.sigma_y > 0.0 {
            let e: f64 = StandardNormal.sample(&mut noise);
            y += s.sigma_y * e;
        }
        if jammed && amplitude > 0.0 {
            y += vibration.random_range(-amplitude..=amplitude);
        }
        let u = sim.reference();
        let bound = s.bounds.at(y);
        let region = Region::of(sim.phase(), t, s.t_grace);
        if region == Region::Healthy || matches!(region, Region::Released { .. }) {
            healthy_samples += 1;
        }
        for (i, ((_, detector), scorer)) in bank.iter_mut().zip(&mut scorers).enumerate() {
            let f_hat = detector.update(y, u);
            estimates[i] = f_hat;
            scorer.update_with(t, f_hat, bound, region, |point, alarm| {
                if point == 0 {
                    first_alarms[i] = alarm;
                }
            });
        }
        if let Some(trace) = trace.as_deref_mut() {
            let (x, v) = (sim.position(), sim.velocity());
            trace.push(Sample {
                t,
                x_c: sim.command(),
                x_r: u,
                x,
                v,
                p: sim.pressure(),
                y,
                f_aero: s.load.force(x, v),
                bound,
                f_hat: &estimates,
                alarm: &first_alarms,
                jammed,
                fault_active: sim.fault_active(),
            });
        }
        simulated = k + 1;
        if k + 1 < n
            && let Err(e) = sim.advance()
        {
            diverged = Some(e);
            break;
        }
    }

    let (engaged, released) = match sim.phase() {
        Phase::Engaged { since, .. } => (Some(since), None),
        Phase::Released { since, at } => (Some(since), Some(at)),
        Phase::Pending | Phase::Missed => (None, None),
    };
    Outcome {
        engaged,
        released,
        diverged,
        samples: simulated,
        healthy_time: healthy_samples as f64 * s.t_s,
        detectors: bank
            .iter()
            .zip(&scorers)
            .map(|((id, _), scorer)| DetectorOutcome {
                id: *id,
                peak_ratio: scorer.peak_ratio(),
                scores: scorer.scores(),
            })
            .collect(),
    }
}

#[cfg(test)]
#[path = "run_tests.rs"]
mod tests;
