//! One run: the truth closed loop, the measurement, the detectors and the scoring, sample by
//! sample.

use eha_detect::{Detector, LinearDetector};
use eha_plant::{
    ClosedLoop, Divergence, FullLanes, FullPlant, Integrator, LaneRun, Phase, Plant, ReducedPlant,
    ReducedRun,
};

use crate::decision::Grid;
use crate::detectors::{DetectorName, Detectors};
use crate::noise::Noise;
use crate::scenario::{PlantKind, Scenario};
use crate::score::{Region, Score, Scorer};
use crate::trace::{Sample, Trace};

/// What one detector did in one run.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorOutcome {
    pub id: DetectorName,
    /// Largest `|F_hat| / bound` where an alarm would be false (spec section 9).
    pub peak_ratio: Option<f64>,
    /// One score per grid point, in grid order.
    pub scores: Vec<Score>,
    /// Per confirmation count, in grid order: the largest gamma with a false alarm, within
    /// the grid's range ([`Scorer::fa_gammas`]).
    pub fa_gammas: Vec<Option<f64>>,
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
///
/// # Panics
/// With Lawson RK4 on a plant it does not take (the reduced plant, a load of another form
/// than the paper's; see [`Scenario::integrator`]).
pub fn run(
    scenario: &Scenario,
    detectors: &Detectors,
    grid: &Grid,
    trace: Option<&mut Trace>,
) -> Outcome {
    let s = scenario;
    match (s.plant, s.integrator) {
        (PlantKind::Full, Integrator::Lawson { .. }) => {
            // Lawson RK4 lives in the lanes: one lane is the scalar run.
            let lane = FullLanes::<1>::new(&[lane_run(s)], s.t_s, s.integrator);
            drive(lane, s, detectors, grid, trace)
        }
        (PlantKind::Full, Integrator::Rk4 { substeps }) => {
            let plant = FullPlant::new(s.params, s.load);
            let sim = ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, substeps);
            drive(sim, s, detectors, grid, trace)
        }
        (PlantKind::Reduced, Integrator::Rk4 { substeps }) => {
            let plant = ReducedPlant::new(s.params, s.load);
            let sim = ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, substeps);
            drive(sim, s, detectors, grid, trace)
        }
        (PlantKind::Reduced, Integrator::Lawson { .. }) => {
            panic!("Lawson RK4 integrates the full plant only")
        }
    }
}

/// A full-plant scenario as a lane of [`FullLanes`].
pub(crate) fn lane_run(s: &Scenario) -> LaneRun {
    LaneRun {
        plant: FullPlant::new(s.params, s.load),
        command: s.command,
        prefilter: s.prefilter,
        fault: s.fault,
    }
}

/// A reduced-plant scenario as a lane of [`eha_plant::ReducedLanes`].
pub(crate) fn reduced_lane_run(s: &Scenario) -> ReducedRun {
    ReducedRun {
        plant: ReducedPlant::new(s.params, s.load),
        command: s.command,
        prefilter: s.prefilter,
        fault: s.fault,
    }
}

/// The truth loop a run samples: a [`ClosedLoop`] (RK4), or one lane of [`FullLanes`]
/// (Lawson RK4).
trait Truth {
    fn advance(&mut self) -> Result<(), Divergence>;
    fn time(&self) -> f64;
    fn position(&self) -> f64;
    fn velocity(&self) -> f64;
    fn pressure(&self) -> Option<f64>;
    fn reference(&self) -> f64;
    fn command(&self) -> f64;
    fn phase(&self) -> Phase;
    fn fault_active(&self) -> bool;
    fn jammed(&self) -> bool;
}

impl<P: Plant<N>, const N: usize> Truth for ClosedLoop<P, N> {
    fn advance(&mut self) -> Result<(), Divergence> {
        ClosedLoop::advance(self)
    }
    fn time(&self) -> f64 {
        ClosedLoop::time(self)
    }
    fn position(&self) -> f64 {
        ClosedLoop::position(self)
    }
    fn velocity(&self) -> f64 {
        ClosedLoop::velocity(self)
    }
    fn pressure(&self) -> Option<f64> {
        ClosedLoop::pressure(self)
    }
    fn reference(&self) -> f64 {
        ClosedLoop::reference(self)
    }
    fn command(&self) -> f64 {
        ClosedLoop::command(self)
    }
    fn phase(&self) -> Phase {
        ClosedLoop::phase(self)
    }
    fn fault_active(&self) -> bool {
        ClosedLoop::fault_active(self)
    }
    fn jammed(&self) -> bool {
        ClosedLoop::jammed(self)
    }
}

impl Truth for FullLanes<1> {
    fn advance(&mut self) -> Result<(), Divergence> {
        FullLanes::advance(self);
        self.faults().diverged(0).map_or(Ok(()), Err)
    }
    fn time(&self) -> f64 {
        FullLanes::time(self)
    }
    fn position(&self) -> f64 {
        FullLanes::position(self, 0)
    }
    fn velocity(&self) -> f64 {
        FullLanes::velocity(self, 0)
    }
    fn pressure(&self) -> Option<f64> {
        Some(FullLanes::pressure(self, 0))
    }
    fn reference(&self) -> f64 {
        FullLanes::reference(self, 0)
    }
    fn command(&self) -> f64 {
        FullLanes::command(self, 0)
    }
    fn phase(&self) -> Phase {
        self.faults().phase(0)
    }
    fn fault_active(&self) -> bool {
        self.faults().fault_active(0)
    }
    fn jammed(&self) -> bool {
        self.faults().jammed(0)
    }
}

fn drive(
    mut sim: impl Truth,
    s: &Scenario,
    detectors: &Detectors,
    grid: &Grid,
    mut trace: Option<&mut Trace>,
) -> Outcome {
    let mut observer = Observer::new(s, detectors, grid);
    if let Some(trace) = trace.as_deref_mut() {
        trace.reset(&detectors.names(), s.samples() as usize);
    }

    let n = s.samples();
    let (mut diverged, mut simulated) = (None, 0u64);
    for k in 0..n {
        let t = sim.time();
        let jammed = sim.jammed();
        let u = sim.reference();
        let (y, bound) = observer.sample(s, t, sim.position(), u, sim.phase(), jammed);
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
                f_hat: &observer.estimates,
                alarm: &observer.first_alarms,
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
    observer.finish(s, sim.phase(), diverged, simulated)
}

/// Everything of a run past the truth plant: measurement noise, detectors, scoring. The
/// lane-batched run ([`crate::run_batch`]) does the same in lanes, with the same [`Noise`]
/// and [`Scorer`]'s grid points, so the two give the same outcome.
struct Observer {
    bank: Vec<(DetectorName, LinearDetector)>,
    scorers: Vec<Scorer>,
    noise: Noise,
    healthy_samples: u64,
    /// This sample's estimates and first-point decisions, per detector, for traces.
    estimates: Vec<f64>,
    first_alarms: Vec<bool>,
}

impl Observer {
    fn new(s: &Scenario, detectors: &Detectors, grid: &Grid) -> Self {
        let bank = detectors.list.clone();
        let scorers = bank.iter().map(|_| Scorer::new(grid, s.t_s)).collect();
        Self {
            estimates: vec![0.0; bank.len()],
            first_alarms: vec![false; bank.len()],
            bank,
            scorers,
            noise: Noise::new(s),
            healthy_samples: 0,
        }
    }

    /// Measure, estimate and score the sample at `t` (true position `x`, reference `u`);
    /// returns the measurement `y` and the bound there.
    #[inline]
    fn sample(
        &mut self,
        s: &Scenario,
        t: f64,
        x: f64,
        u: f64,
        phase: Phase,
        jammed: bool,
    ) -> (f64, f64) {
        let y = self.noise.measure(x, jammed);
        for (estimate, (_, detector)) in self.estimates.iter_mut().zip(&mut self.bank) {
            *estimate = detector.update(y, u);
        }
        let bound = self.score(s, t, y, phase);
        (y, bound)
    }

    /// Score this sample's estimates at `t` (measurement `y`, the fault's `phase`); returns
    /// the bound at `y`.
    #[inline]
    fn score(&mut self, s: &Scenario, t: f64, y: f64, phase: Phase) -> f64 {
        let bound = s.bounds.at(y);
        let region = Region::of(phase, t, s.t_grace);
        if region == Region::Healthy || matches!(region, Region::Released { .. }) {
            self.healthy_samples += 1;
        }
        let first_alarms = &mut self.first_alarms;
        for (i, (scorer, &f_hat)) in self.scorers.iter_mut().zip(&self.estimates).enumerate() {
            scorer.update(t, f_hat, bound, region);
            first_alarms[i] = scorer.alarm(0);
        }
        bound
    }

    /// The outcome, given the fault's phase at the end, the divergence if any and the
    /// number of samples simulated.
    fn finish(
        self,
        s: &Scenario,
        phase: Phase,
        diverged: Option<Divergence>,
        samples: u64,
    ) -> Outcome {
        let detectors = self
            .bank
            .iter()
            .zip(&self.scorers)
            .map(|((id, _), scorer)| DetectorOutcome {
                id: id.clone(),
                peak_ratio: scorer.peak_ratio(),
                scores: scorer.scores(),
                fa_gammas: scorer.fa_gammas(),
            })
            .collect();
        let healthy = self.healthy_samples;
        Outcome::new(s, phase, diverged, samples, healthy, detectors)
    }
}

impl Outcome {
    /// The outcome of a run of `s` that ended with the fault in `phase`, diverged or not,
    /// after `samples` samples of which `healthy_samples` were where alarms are false.
    pub(crate) fn new(
        s: &Scenario,
        phase: Phase,
        diverged: Option<Divergence>,
        samples: u64,
        healthy_samples: u64,
        detectors: Vec<DetectorOutcome>,
    ) -> Self {
        let (engaged, released) = match phase {
            Phase::Engaged { since, .. } => (Some(since), None),
            Phase::Released { since, at } => (Some(since), Some(at)),
            Phase::Pending | Phase::Missed => (None, None),
        };
        Outcome {
            engaged,
            released,
            diverged,
            samples,
            healthy_time: healthy_samples as f64 * s.t_s,
            detectors,
        }
    }
}

#[cfg(test)]
#[path = "run_tests.rs"]
mod tests;
