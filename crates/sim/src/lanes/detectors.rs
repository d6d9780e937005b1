//! The campaign's detectors for [`BATCH`] runs at once, one run per SIMD lane: the arithmetic
//! of [`LinearDetector::update`] in the same order, so each lane's estimates are those of the
//! run's own detector bit for bit (`lanes_are_the_detectors_bit_for_bit`).
//!
//! Every detector is one [`LinearDetector`], so one loop serves them all: each sum runs over
//! the filter's order with the lane index innermost, which vectorises whatever the order.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use eha_detect::{LinearDetector, MAX_STATES};

use super::BATCH;
use crate::detectors::Detectors;

/// One detector of the campaign, for every lane: its matrices (shared) and state (per lane).
#[derive(Clone, Debug)]
struct Bank {
    order: usize,
    a: [[f64; MAX_STATES]; MAX_STATES],
    b: [[f64; 2]; MAX_STATES],
    c: [f64; MAX_STATES],
    d: [f64; 2],
    /// `xi` component by component.
    state: [[f64; BATCH]; MAX_STATES],
}

/// Every detector of a campaign in [`BATCH`] lanes.
#[derive(Clone, Debug)]
pub(crate) struct DetectorLanes {
    banks: Vec<Bank>,
}

impl DetectorLanes {
    /// The campaign's detectors, each lane starting where the campaign's copy stands.
    pub(crate) fn new(detectors: &Detectors) -> Self {
        let banks = detectors.list.iter().map(|(_, d)| bank(d)).collect();
        Self { banks }
    }

    /// Feed every lane its measurement `y` and reference `u`; `out[d][i]` is detector `d`'s
    /// estimate for lane `i`. Inlined into its caller, so that it is compiled for the
    /// instruction set chosen there (`ObserverLanes::sample`).
    #[inline(always)]
    pub(crate) fn update(&mut self, y: &[f64; BATCH], u: &[f64; BATCH], out: &mut [[f64; BATCH]]) {
        for (bank, out) in self.banks.iter_mut().zip(out) {
            // One copy of the loops per order, so that each is unrolled over a known count.
            match bank.order {
                0 => bank.update::<0>(y, u, out),
                1 => bank.update::<1>(y, u, out),
                2 => bank.update::<2>(y, u, out),
                3 => bank.update::<3>(y, u, out),
                4 => bank.update::<4>(y, u, out),
                5 => bank.update::<5>(y, u, out),
                6 => bank.update::<6>(y, u, out),
                7 => bank.update::<7>(y, u, out),
                8 => bank.update::<8>(y, u, out),
                order => {
                    unreachable!("a LinearDetector has at most {MAX_STATES} states, not {order}")
                }
            }
        }
    }
}

impl Bank {
    /// `LinearDetector::update` for every lane of a filter of order `N`: F = C xi + D w, then
    /// xi = A xi + B w, each sum from 0 in the kernel's order.
    #[inline(always)]
    fn update<const N: usize>(
        &mut self,
        y: &[f64; BATCH],
        u: &[f64; BATCH],
        out: &mut [f64; BATCH],
    ) {
        let xi = &self.state;
        let mut load = [0.0; BATCH];
        for j in 0..N {
            let c = self.c[j];
            for i in 0..BATCH {
                load[i] += c * xi[j][i];
            }
        }
        let [d_y, d_u] = self.d;
        for i in 0..BATCH {
            load[i] += d_y * y[i];
            load[i] += d_u * u[i];
        }
        *out = load;
        let mut next = [[0.0; BATCH]; N];
        for r in 0..N {
            let row = &self.a[r];
            let sum = &mut next[r];
            for j in 0..N {
                let a = row[j];
                for i in 0..BATCH {
                    sum[i] += a * xi[j][i];
                }
            }
            let [b_y, b_u] = self.b[r];
            for i in 0..BATCH {
                sum[i] += b_y * y[i];
                sum[i] += b_u * u[i];
            }
        }
        self.state[..N].copy_from_slice(&next);
    }
}

fn bank(d: &LinearDetector) -> Bank {
    Bank {
        order: d.order(),
        a: *d.a(),
        b: *d.b(),
        c: *d.c(),
        d: d.d(),
        state: std::array::from_fn(|j| [d.state()[j]; BATCH]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detectors::{DetectorName, DetectorSettings};
    use eha_detect::{Detector, StateSpace};
    use eha_plant::Params;
    use nalgebra::DMatrix;

    /// A stable filter of order `n` with every entry of its matrices non-zero: a random `A`
    /// scaled to spectral radius 0.95, random `B`, `C`, `D`.
    fn filter(n: usize, next: &mut impl FnMut() -> f64) -> LinearDetector {
        let a = DMatrix::from_fn(n, n, |_, _| next());
        let radius = StateSpace {
            a: a.clone(),
            b: DMatrix::zeros(n, 2),
            c: DMatrix::zeros(1, n),
            d: DMatrix::zeros(1, 2),
        }
        .spectral_radius()
        .unwrap();
        let scale = if radius > 0.0 { 0.95 / radius } else { 1.0 };
        LinearDetector::new(&StateSpace {
            a: a * scale,
            b: DMatrix::from_fn(n, 2, |_, _| next()),
            c: DMatrix::from_fn(1, n, |_, _| 1e3 * next()),
            d: DMatrix::from_fn(1, 2, |_, _| next()),
        })
        .unwrap()
    }

    #[test]
    fn lanes_are_the_kernel_bit_for_bit_at_every_order() {
        let mut state = 0x853c_49e6_748f_ea9bu64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let list: Vec<_> = (0..=MAX_STATES)
            .map(|n| (DetectorName::new("pi").unwrap(), filter(n, &mut next)))
            .collect();
        let detectors = Detectors { list };
        let mut lanes = DetectorLanes::new(&detectors);
        let mut scalar: Vec<_> = (0..BATCH).map(|_| detectors.list.clone()).collect();
        let mut out = vec![[0.0; BATCH]; detectors.list.len()];
        for k in 0..2_000 {
            let (mut y, mut u) = ([0.0; BATCH], [0.0; BATCH]);
            for i in 0..BATCH {
                u[i] = if (k / 300 + i) % 2 == 0 { 0.2 } else { -0.1 };
                y[i] = 0.9 * u[i] + 1e-2 * next();
            }
            lanes.update(&y, &u, &mut out);
            for i in 0..BATCH {
                for (d, (_, detector)) in scalar[i].iter_mut().enumerate() {
                    let want = detector.update(y[i], u[i]);
                    assert_eq!(
                        out[d][i].to_bits(),
                        want.to_bits(),
                        "sample {k}, lane {i}, order {d}"
                    );
                }
            }
        }
        // The filters are not trivial: the highest order's estimates moved.
        assert!(out[MAX_STATES].iter().all(|v| v.abs() > 1e-6), "{out:?}");
    }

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
