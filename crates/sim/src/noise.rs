//! A run's measurement noise: Gaussian sensor noise and, while the rod is jammed, the jam's
//! vibration, from two ChaCha8 streams of the run's `noise_seed` (stream 0 and stream 1), so
//! that the draws of each depend on nothing but the seed and how many came before.
//!
//! [`Noise`] draws one run's noise sample by sample: the reference. The lanes draw the sensor
//! noise of many runs in blocks (module `lanes::noise`), each run's from its own stream in the
//! same order, so that they measure exactly what [`Noise`] measures.
//!
//! The sensor noise is rand_distr's `StandardNormal` (a ziggurat) on `ChaCha8Rng`. rand_distr
//! is pinned exactly in the workspace's manifest: the draws are part of the committed
//! results, its ziggurat's tables are private to it, and the lanes' block sampler reads a copy
//! of them. `streams_are_the_committed_ones` below and the lanes' tests against
//! `StandardNormal` fail if a new version of either crate draws other numbers.

use eha_plant::FaultKind;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::scenario::Scenario;

/// One run's noise streams and their scales.
#[derive(Clone, Debug)]
pub(crate) struct Noise {
    normal: ChaCha8Rng,
    vibration: ChaCha8Rng,
    /// Sensor noise `sigma_y`, m: a draw per sample when above zero.
    pub(crate) sigma: f64,
    /// The jam's vibration amplitude, m: a draw per jammed sample when above zero.
    pub(crate) amplitude: f64,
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
    pub(crate) fn shake(&mut self, y: f64, jammed: bool) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::PlantKind;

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
}
