//! A run's measurement noise: Gaussian sensor noise and, while the rod is jammed, the jam's
//! vibration, from two ChaCha8 streams of the run's `noise_seed` (stream 0 and stream 1), so
//! that the draws of each depend on nothing but the seed and how many came before.
//!
//! [`Noise`] draws one run's noise sample by sample; [`NoiseLanes`] draws the sensor noise of
//! [`BATCH`] runs in blocks, each run's from its own stream in the same order, so the lanes
//! measure exactly what [`Noise`] measures (`lanes_measure_as_the_runs`).

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use eha_plant::FaultKind;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::batch::BATCH;
use crate::scenario::Scenario;

/// One run's noise streams and their scales.
#[derive(Clone, Debug)]
pub(crate) struct Noise {
    normal: ChaCha8Rng,
    vibration: ChaCha8Rng,
    /// Sensor noise `sigma_y`, m: a draw per sample when above zero.
    sigma: f64,
    /// The jam's vibration amplitude, m: a draw per jammed sample when above zero.
    amplitude: f64,
}

impl Noise {
    pub(crate) fn new(s: &Scenario) -> Self {
        let normal = ChaCha8Rng::seed_from_u64(s.noise_seed);
        let mut vibration = normal.clone();
        vibration.set_stream(1);
        let amplitude = match s.fault.map(|f| f.kind) {
            Some(FaultKind::Jam { vibration, .. }) => vibration,
            _ => 0.0,
        };
        Self {
            normal,
            vibration,
            sigma: s.sigma_y,
            amplitude,
        }
    }

    /// The measurement `y` of the true position `x`: sensor noise, and the jam's vibration
    /// while `jammed`.
    #[inline]
    pub(crate) fn measure(&mut self, x: f64, jammed: bool) -> f64 {
        let mut y = x;
        if self.sigma > 0.0 {
            y += self.sigma * self.normal();
        }
        self.shake(y, jammed)
    }

    /// `y` with the jam's vibration added while `jammed`.
    #[inline]
    fn shake(&mut self, y: f64, jammed: bool) -> f64 {
        if jammed && self.amplitude > 0.0 {
            y + self
                .vibration
                .random_range(-self.amplitude..=self.amplitude)
        } else {
            y
        }
    }

    /// The next draw of the sensor noise's stream, unscaled.
    #[inline]
    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.normal)
    }
}

/// Samples per block of sensor noise drawn at once: the block (`BLOCK * BATCH` draws, 4 KiB)
/// stays in L1 beside the rest of a batch's state.
const BLOCK: usize = 32;

/// The noise of [`BATCH`] runs, lane by lane.
///
/// Every lane still going draws one sensor-noise sample per sample from the start, so lane
/// `i`'s draw at sample `k` is its stream's `k`-th: the lanes draw a block of [`BLOCK`]
/// samples each at once (the generator's loop then runs alone, with no other work between
/// draws), and a lane that stops leaves the rest of its block unread, which changes nothing
/// in the draws of the others. Vibration is drawn as it comes, from the lane's own stream:
/// only jammed samples draw it.
#[derive(Clone, Debug)]
pub(crate) struct NoiseLanes {
    runs: Vec<Noise>,
    sigma: [f64; BATCH],
    /// `block[j][i]`: lane `i`'s draw for the `j`-th sample of the block, unscaled.
    block: Box<[[f64; BATCH]; BLOCK]>,
    /// The next row of `block` to use; `BLOCK` when it is used up.
    at: usize,
}

impl NoiseLanes {
    /// The noise of the runs of `batch` (at most [`BATCH`]), in lanes from lane 0.
    pub(crate) fn new(batch: &[&Scenario]) -> Self {
        let runs: Vec<Noise> = batch.iter().map(|s| Noise::new(s)).collect();
        Self {
            sigma: std::array::from_fn(|i| runs.get(i).map_or(0.0, |r| r.sigma)),
            runs,
            block: Box::new([[0.0; BATCH]; BLOCK]),
            at: BLOCK,
        }
    }

    /// Measure the true positions `x` of the lanes that are `live` into `y`, as
    /// [`Noise::measure`] does for each; the other lanes of `y` keep their values.
    // Inlined into `ObserverLanes::sample`, to be compiled for its instruction set.
    #[inline(always)]
    pub(crate) fn measure(
        &mut self,
        x: &[f64; BATCH],
        jammed: &[bool; BATCH],
        live: &[bool; BATCH],
        y: &mut [f64; BATCH],
    ) {
        if self.at == BLOCK {
            self.refill(live);
        }
        let row = &self.block[self.at];
        self.at += 1;
        for i in 0..BATCH {
            // `Noise::measure`'s sum, chosen rather than branched on so that it vectorises.
            let noisy = if self.sigma[i] > 0.0 {
                x[i] + self.sigma[i] * row[i]
            } else {
                x[i]
            };
            y[i] = if live[i] { noisy } else { y[i] };
        }
        for (i, run) in self.runs.iter_mut().enumerate() {
            if live[i] && jammed[i] {
                y[i] = run.shake(y[i], true);
            }
        }
    }

    /// Draw the next block of every live lane that has sensor noise.
    #[cold]
    fn refill(&mut self, live: &[bool; BATCH]) {
        for (i, run) in self.runs.iter_mut().enumerate() {
            if live[i] && run.sigma > 0.0 {
                for row in self.block.iter_mut() {
                    row[i] = run.normal();
                }
            }
        }
        self.at = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::PlantKind;
    use eha_plant::Fault;

    /// The streams themselves: committed reports were drawn from them, so a change of
    /// generator, seeding or sampling method must show here (the bits are those drawn before
    /// ChaCha was allowed AVX2, and after).
    #[test]
    fn streams_are_the_committed_ones() {
        let s = Scenario {
            noise_seed: 1000,
            ..Scenario::paper(PlantKind::Full)
        };
        let mut noise = Noise::new(&s);
        let draws: Vec<u64> = (0..1001).map(|_| noise.normal().to_bits()).collect();
        assert_eq!(draws[0], 0x3ff6_190b_6653_9ee7);
        assert_eq!(draws[1], 0x3ff7_3609_c09c_5b95);
        assert_eq!(draws[1000], 0xbfb8_2329_b11e_9dbe);
        noise.amplitude = 0.01;
        let shakes: Vec<u64> = (0..2).map(|_| noise.shake(0.0, true).to_bits()).collect();
        assert_eq!(shakes, [0xbf5b_74b3_f953_ea90, 0xbf77_5832_072d_8a1a]);
    }

    /// Lanes that start, stop and jam at different samples, with and without sensor noise
    /// and vibration, measure bit for bit what their runs' own [`Noise`] measures.
    #[test]
    fn lanes_measure_as_the_runs() {
        let base = Scenario::paper(PlantKind::Full);
        let batch: Vec<Scenario> = (0..BATCH - 3)
            .map(|i| Scenario {
                sigma_y: [0.0, 1e-5, 3e-4][i % 3],
                noise_seed: 50 + i as u64,
                fault: base.fault.map(|f| Fault {
                    kind: FaultKind::Jam {
                        position: None,
                        vibration: [0.0, 0.01][i % 2],
                    },
                    ..f
                }),
                ..base
            })
            .collect();
        let refs: Vec<&Scenario> = batch.iter().collect();
        let mut lanes = NoiseLanes::new(&refs);
        let mut runs: Vec<Noise> = batch.iter().map(Noise::new).collect();
        let mut y = [0.0; BATCH];
        for k in 0..5 * BLOCK + 7 {
            let x: [f64; BATCH] = std::array::from_fn(|i| 0.01 * i as f64 - 1e-3 * k as f64);
            let live: [bool; BATCH] = std::array::from_fn(|i| i < batch.len() && k < 40 * i + 9);
            let jammed: [bool; BATCH] = std::array::from_fn(|i| (k / 5 + i) % 3 == 0);
            let before = y;
            lanes.measure(&x, &jammed, &live, &mut y);
            for i in 0..BATCH {
                let want = if live[i] {
                    runs[i].measure(x[i], jammed[i])
                } else {
                    before[i]
                };
                assert_eq!(y[i].to_bits(), want.to_bits(), "sample {k}, lane {i}");
            }
        }
    }
}
