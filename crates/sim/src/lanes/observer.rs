//! Everything of [`BATCH`] runs past their plants, one run per lane: measurement noise
//! ([`NoiseLanes`]), detectors ([`DetectorLanes`]) and scoring ([`ScoreLanes`]), one sample at
//! a time, what `Observer` does for one run in `run`.
//!
//! A sample of all three is one kernel compiled for the instruction set found at run time
//! (AVX-512, AVX2, or the portable one; `eha_simd::Isa::run`), as the plant's lanes are: the
//! lane loops of all three are written to vectorise, and compiled for the portable x86-64
//! baseline they get SSE2, two lanes to an instruction.

use eha_plant::Phase;
use eha_simd::{Here, Kernel};

use super::BATCH;
use super::detectors::DetectorLanes;
use super::noise::NoiseLanes;
use super::scores::ScoreLanes;
use crate::decision::Grid;
use crate::detectors::Detectors;
use crate::run::DetectorOutcome;
use crate::scenario::Scenario;

/// What a sample of the lanes reads off their plants, borrowed from the plants' lanes
/// ([`eha_plant::FullLanes`], [`eha_plant::ReducedLanes`]) rather than copied out lane by lane
/// (the copy cost more per run-sample than scoring the common sample does).
pub(crate) struct PlantSample<'a> {
    /// Time of the sample, s.
    pub t: f64,
    /// Rod positions, m; references (the detectors' input `u`), m.
    pub x: &'a [f64; BATCH],
    pub u: &'a [f64; BATCH],
    pub jammed: &'a [bool; BATCH],
    pub phases: &'a [Phase; BATCH],
    /// [`eha_plant::FullLanes::phase_epoch`] (or the reduced lanes'): the phases are the
    /// last sample's while it stays.
    pub phase_epoch: u64,
}

/// Noise, detectors and scoring of up to [`BATCH`] runs.
#[derive(Clone, Debug)]
pub(crate) struct ObserverLanes {
    noise: NoiseLanes,
    detectors: DetectorLanes,
    scores: ScoreLanes,
    /// This sample's measurements, and estimates per detector.
    y: [f64; BATCH],
    estimates: Vec<[f64; BATCH]>,
    isa: Here,
}

impl ObserverLanes {
    /// The runs of `batch` (at most [`BATCH`]) in lanes from lane 0, with the campaign's
    /// detectors scored at every point of `grid`.
    pub(crate) fn new(batch: &[&Scenario], detectors: &Detectors, grid: &Grid) -> Self {
        Self {
            noise: NoiseLanes::new(batch),
            detectors: DetectorLanes::new(detectors),
            scores: ScoreLanes::new(batch, &detectors.names(), grid),
            y: [0.0; BATCH],
            estimates: vec![[0.0; BATCH]; detectors.list.len()],
            isa: Here::detect(),
        }
    }

    /// Measure, estimate and score `plants`' sample in the lanes that are `live` (the same
    /// lanes as the bits of `live_bits`); the other lanes' detectors go on with whatever their
    /// plants give, and their estimates are read by nobody.
    pub(crate) fn sample(
        &mut self,
        plants: &PlantSample<'_>,
        live: &[bool; BATCH],
        live_bits: u32,
    ) {
        let isa = self.isa;
        isa.run(Sample {
            lanes: self,
            plants,
            live,
            live_bits,
        });
    }

    /// `Observer::sample` for every lane. Rust does not contract `a * b + c` into a fused
    /// multiply-add, so the `fma` feature leaves every result as the scalar code's.
    #[inline(always)]
    fn sample_body(&mut self, plants: &PlantSample<'_>, live: &[bool; BATCH], live_bits: u32) {
        let p = plants;
        self.noise.measure(p.x, p.jammed, live, &mut self.y);
        self.detectors.update(&self.y, p.u, &mut self.estimates);
        self.scores.update(
            p.t,
            &self.y,
            (p.phases, p.phase_epoch),
            live_bits,
            &self.estimates,
        );
    }

    /// Lane `i`'s samples where an alarm would be false.
    pub(crate) fn healthy_samples(&self, i: usize) -> u64 {
        self.scores.healthy_samples(i)
    }

    /// Lane `i`'s outcome per detector.
    pub(crate) fn outcomes(&mut self, i: usize) -> Vec<DetectorOutcome> {
        self.scores.outcomes(i)
    }
}

/// [`ObserverLanes::sample`] as a kernel compiled per instruction set.
struct Sample<'a, 'p> {
    lanes: &'a mut ObserverLanes,
    plants: &'a PlantSample<'p>,
    live: &'a [bool; BATCH],
    live_bits: u32,
}

impl Kernel for Sample<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Here) {
        (self.lanes).sample_body(self.plants, self.live, self.live_bits);
    }
}
