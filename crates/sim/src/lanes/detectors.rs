//! The campaign's detectors for [`BATCH`] runs at once, one run per SIMD lane: the arithmetic
//! of [`PiObserver`] and [`FirstOrder`] in the same order, so each lane's estimates are those
//! of the run's own detector bit for bit (`lanes_are_the_detectors_bit_for_bit`).

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use eha_detect::{FirstOrder, PiObserver};

use super::BATCH;
use crate::detectors::{AnyDetector, Detectors};

/// One detector of the campaign, for every lane: its design (shared) and state (per lane).
#[derive(Clone, Debug)]
#[allow(
    clippy::large_enum_variant,
    reason = "a campaign has one of each; boxing would add a pointer chase per sample"
)]
enum Bank {
    Pi {
        /// `Phi` by rows, `Gamma`, the gain `L`, `-k`.
        phi: [[f64; 3]; 3],
        gamma: [f64; 3],
        gain: [f64; 3],
        neg_stiffness: f64,
        /// A-priori estimate `z-`, component by component.
        prior: [[f64; BATCH]; 3],
    },
    Fo {
        blend: f64,
        neg_stiffness: f64,
        residual: [f64; BATCH],
    },
}

/// Every detector of a campaign in [`BATCH`] lanes.
#[derive(Clone, Debug)]
pub(crate) struct DetectorLanes {
    banks: Vec<Bank>,
}

impl DetectorLanes {
    /// The campaign's detectors, each lane starting where the campaign's copy stands.
    pub(crate) fn new(detectors: &Detectors) -> Self {
        let banks = detectors
            .list
            .iter()
            .map(|(_, detector)| match detector {
                AnyDetector::Pi(d) => pi_bank(d),
                AnyDetector::Fo(d) => fo_bank(d),
            })
            .collect();
        Self { banks }
    }

    /// Feed every lane its measurement `y` and reference `u`; `out[d][i]` is detector `d`'s
    /// estimate for lane `i`. Inlined into its caller, so that it is compiled for the
    /// instruction set chosen there (`ObserverLanes::sample`).
    #[inline(always)]
    pub(crate) fn update(&mut self, y: &[f64; BATCH], u: &[f64; BATCH], out: &mut [[f64; BATCH]]) {
        for (bank, out) in self.banks.iter_mut().zip(out) {
            match bank {
                Bank::Pi {
                    phi,
                    gamma,
                    gain,
                    neg_stiffness,
                    prior,
                } => {
                    let (phi, gamma, gain, k) = (*phi, *gamma, *gain, *neg_stiffness);
                    let [p0, p1, p2] = prior;
                    for i in 0..BATCH {
                        // `PiObserver::update`: measurement update, estimate, time update.
                        let e = y[i] - p0[i];
                        let post = [
                            p0[i] + gain[0] * e,
                            p1[i] + gain[1] * e,
                            p2[i] + gain[2] * e,
                        ];
                        let next = |r: usize| {
                            phi[r][0] * post[0]
                                + phi[r][1] * post[1]
                                + phi[r][2] * post[2]
                                + gamma[r] * u[i]
                        };
                        (p0[i], p1[i], p2[i]) = (next(0), next(1), next(2));
                        out[i] = k * post[2];
                    }
                }
                Bank::Fo {
                    blend,
                    neg_stiffness,
                    residual,
                } => {
                    let (blend, k) = (*blend, *neg_stiffness);
                    for i in 0..BATCH {
                        // `FirstOrder::update`.
                        out[i] = k * residual[i];
                        residual[i] += blend * (y[i] - u[i] - residual[i]);
                    }
                }
            }
        }
    }
}

fn pi_bank(d: &PiObserver) -> Bank {
    let (phi, gamma, gain, prior) = (d.phi(), d.gamma(), d.gain(), d.prior());
    Bank::Pi {
        phi: std::array::from_fn(|r| std::array::from_fn(|c| phi[(r, c)])),
        gamma: gamma.into(),
        gain: gain.into(),
        neg_stiffness: -d.stiffness(),
        prior: std::array::from_fn(|r| [prior[r]; BATCH]),
    }
}

fn fo_bank(d: &FirstOrder) -> Bank {
    Bank::Fo {
        blend: d.blend(),
        neg_stiffness: -d.stiffness(),
        residual: [d.residual(); BATCH],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detectors::DetectorSettings;
    use eha_detect::Detector;
    use eha_plant::Params;

    #[test]
    fn lanes_are_the_detectors_bit_for_bit() {
        let detectors =
            Detectors::design(&Params::default(), &DetectorSettings::default(), 1e-3).unwrap();
        let mut lanes = DetectorLanes::new(&detectors);
        let mut scalar: Vec<_> = (0..BATCH).map(|_| detectors.list.clone()).collect();
        let mut out = vec![[0.0; BATCH]; detectors.list.len()];
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for k in 0..20_000 {
            // Steps of the command with noise on the measurement, lane by lane.
            let (mut y, mut u) = ([0.0; BATCH], [0.0; BATCH]);
            for i in 0..BATCH {
                u[i] = if (k / 2500 + i) % 2 == 0 { 0.2 } else { 0.0 };
                y[i] = 0.9 * u[i] + 1e-3 * next();
            }
            lanes.update(&y, &u, &mut out);
            for i in 0..BATCH {
                for (d, (_, detector)) in scalar[i].iter_mut().enumerate() {
                    let want = detector.update(y[i], u[i]);
                    assert_eq!(
                        out[d][i].to_bits(),
                        want.to_bits(),
                        "sample {k}, lane {i}, detector {d}"
                    );
                }
            }
        }
    }
}
