//! Many runs at once: the plants of up to [`BATCH`] runs advance together in SIMD lanes
//! ([`eha_plant::FullLanes`] for the full plant, [`eha_plant::ReducedLanes`] for the reduced
//! one), and so do the rest of their samples ([`ObserverLanes`]): the measurement noise, drawn
//! in blocks from each run's own streams, the detectors, and the scoring, tested for every
//! lane at once with each run's own scorers called only where a sample changes something.
//!
//! [`run_batch`] returns, for every scenario, exactly the [`Outcome`] that [`run`] returns
//! for it (`batch_is_run_bit_for_bit` checks it on mixed scenarios): the lanes draw, estimate
//! and score as the scalar code does, bit for bit (each has its own test). Scenarios the lanes
//! do not take (a full plant with a load of another form) are run one by one with [`run`].
//! One driver (`run_lanes`) serves both plants' lanes through what it reads off them
//! (`PlantLanes`).
//!
//! This module is a layer over the one-run reference path (`run`, `noise`, `score`,
//! `detectors`): it calls their kernels and takes their thresholds, and none of them imports
//! it. Its submodules: `observer` (a sample past the plants, compiled per instruction set),
//! `noise`, `detectors` and `scores`. `docs/engine.md` has the measured costs.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use eha_plant::{FaultLanes, FullLanes, FullPlant, Integrator, Phase, ReducedLanes};

use crate::decision::Grid;
use crate::detectors::Detectors;
use crate::run::{Outcome, lane_run, reduced_lane_run, run};
use crate::scenario::{PlantKind, Scenario};

mod detectors;
mod noise;
mod observer;
mod scores;

use observer::{ObserverLanes, PlantSample};

/// Runs per batch of lanes: four AVX-512 registers' worth of `f64`. The plant's lanes alone
/// are as fast at 16, but with Lawson RK4 the per-sample costs around them (noise blocks, the
/// scoring's masks, the passes' bookkeeping) spread over more runs (`docs/engine.md`: 32 is
/// faster end to end). The lane masks are `u32`s, so 32 is also the most they hold.
pub const BATCH: usize = 32;

/// Which lanes a scenario runs in, if any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lanes {
    Full,
    Reduced,
}

/// [`run`] of every scenario, in order, with the plants of up to [`BATCH`] runs at a time in
/// SIMD lanes.
pub fn run_batch(scenarios: &[Scenario], detectors: &Detectors, grid: &Grid) -> Vec<Outcome> {
    let mut outcomes: Vec<Option<Outcome>> = vec![None; scenarios.len()];
    let lanes_of = |s: &Scenario| match s.plant {
        PlantKind::Full => FullPlant::new(s.params, s.load)
            .fits_lanes()
            .then_some(Lanes::Full),
        // Every load form; RK4 only (`run` refuses Lawson RK4 for the reduced plant).
        PlantKind::Reduced => {
            matches!(s.integrator, Integrator::Rk4 { .. }).then_some(Lanes::Reduced)
        }
    };
    // Lanes share the sampling: group the runs that fit by (plant, T_s, integrator), in order.
    type Key = (Lanes, u64, Integrator);
    let mut groups: Vec<(Key, Vec<usize>)> = Vec::new();
    for (i, s) in scenarios.iter().enumerate() {
        let Some(lanes) = lanes_of(s) else {
            outcomes[i] = Some(run(s, detectors, grid, None));
            continue;
        };
        let key = (lanes, s.t_s.to_bits(), s.integrator);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(i),
            None => groups.push((key, vec![i])),
        }
    }
    for ((lanes, _, integrator), members) in groups {
        for chunk in members.chunks(BATCH) {
            let batch: Vec<&Scenario> = chunk.iter().map(|&i| &scenarios[i]).collect();
            let t_s = batch[0].t_s;
            let done = match lanes {
                Lanes::Full => {
                    let runs: Vec<_> = batch.iter().map(|s| lane_run(s)).collect();
                    let plants = FullLanes::<BATCH>::new(&runs, t_s, integrator);
                    run_lanes(plants, &batch, detectors, grid)
                }
                Lanes::Reduced => {
                    let runs: Vec<_> = batch.iter().map(|s| reduced_lane_run(s)).collect();
                    let plants = ReducedLanes::<BATCH>::new(&runs, t_s, integrator);
                    run_lanes(plants, &batch, detectors, grid)
                }
            };
            for (&i, outcome) in chunk.iter().zip(done) {
                outcomes[i] = Some(outcome);
            }
        }
    }
    outcomes
        .into_iter()
        .map(|o| o.expect("every scenario is run"))
        .collect()
}

/// What [`run_lanes`] reads off a plant's lanes of [`BATCH`] runs, and how it advances them:
/// the accessors of [`FullLanes`] and [`ReducedLanes`], which read every lane in place.
trait PlantLanes {
    fn advance(&mut self);
    /// Time of the current sample, s.
    fn time(&self) -> f64;
    fn positions(&self) -> &[f64; BATCH];
    fn references(&self) -> &[f64; BATCH];
    /// Every lane's fault: phases, jams, divergences, the lanes still running.
    fn faults(&self) -> &FaultLanes<BATCH>;
}

/// One impl per plant's lanes, each the lanes' own accessors.
macro_rules! plant_lanes {
    ($lanes:ty) => {
        impl PlantLanes for $lanes {
            #[inline(always)]
            fn advance(&mut self) {
                <$lanes>::advance(self)
            }
            #[inline(always)]
            fn time(&self) -> f64 {
                <$lanes>::time(self)
            }
            #[inline(always)]
            fn positions(&self) -> &[f64; BATCH] {
                <$lanes>::positions(self)
            }
            #[inline(always)]
            fn references(&self) -> &[f64; BATCH] {
                <$lanes>::references(self)
            }
            #[inline(always)]
            fn faults(&self) -> &FaultLanes<BATCH> {
                <$lanes>::faults(self)
            }
        }
    };
}

plant_lanes!(FullLanes<BATCH>);
plant_lanes!(ReducedLanes<BATCH>);

/// Up to [`BATCH`] runs with the same plant, `T_s` and integrator, whose plants are `lanes`
/// (lane `i` the run of `batch[i]`).
fn run_lanes(
    mut lanes: impl PlantLanes,
    batch: &[&Scenario],
    detectors: &Detectors,
    grid: &Grid,
) -> Vec<Outcome> {
    let mut observers = ObserverLanes::new(batch, detectors, grid);
    // Per lane: samples to simulate, still going, samples simulated when it stopped, and the
    // fault's phase then. Lanes past the runs never go.
    let samples: [u64; BATCH] = std::array::from_fn(|i| batch.get(i).map_or(0, |s| s.samples()));
    let mut live: [bool; BATCH] = std::array::from_fn(|i| samples[i] > 0);
    let mut going = live.iter().filter(|&&g| g).count();
    let bits = |live: &[bool; BATCH]| (0..BATCH).map(|i| u32::from(live[i]) << i).sum::<u32>();
    let mut live_bits = bits(&live);
    let mut simulated = [0u64; BATCH];
    let mut end_phase: [Phase; BATCH] = *lanes.faults().phases();
    // The first sample at which some lane has simulated all of its samples.
    let next_end = |live: &[bool; BATCH]| (0..BATCH).filter(|&i| live[i]).map(|i| samples[i]).min();
    let mut until = next_end(&live);
    let mut k = 0u64;
    while going > 0 {
        // Read in place: copied lane by lane through the accessors, the sample and the
        // divergence test below cost many times as much. Lanes that stopped feed their
        // detectors whatever their plants give: nobody reads their estimates.
        let plants = PlantSample {
            t: lanes.time(),
            x: lanes.positions(),
            u: lanes.references(),
            jammed: lanes.faults().jams(),
            phases: lanes.faults().phases(),
            phase_epoch: lanes.faults().phase_epoch(),
        };
        observers.sample(&plants, &live, live_bits);
        k += 1;
        if until == Some(k) {
            for i in 0..BATCH {
                if live[i] && samples[i] == k {
                    // `run` does not advance past its last sample: neither does this run's
                    // phase.
                    (live[i], simulated[i], end_phase[i]) = (false, k, plants.phases[i]);
                    going -= 1;
                }
            }
            until = next_end(&live);
            live_bits = bits(&live);
        }
        if going == 0 {
            break;
        }
        lanes.advance();
        // A live lane whose plant stopped running diverged; tested for every lane at once.
        let running = lanes.faults().running();
        let mut stopped = false;
        for i in 0..BATCH {
            stopped |= live[i] & !running[i];
        }
        if stopped {
            for i in 0..BATCH {
                if live[i] && !running[i] {
                    debug_assert!(lanes.faults().diverged(i).is_some());
                    (live[i], simulated[i], end_phase[i]) = (false, k, lanes.faults().phases()[i]);
                    going -= 1;
                }
            }
            until = next_end(&live);
            live_bits = bits(&live);
        }
    }
    (0..batch.len())
        .map(|i| {
            let healthy = observers.healthy_samples(i);
            let diverged = lanes.faults().diverged(i);
            let detectors = observers.outcomes(i);
            Outcome::new(
                batch[i],
                end_phase[i],
                diverged,
                simulated[i],
                healthy,
                detectors,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detectors::DetectorSettings;
    use eha_plant::reference_runs::bench_like_runs;
    use eha_plant::{AeroLoad, Fault, FaultKind, Params};

    /// The plant's reference runs as scenarios with noise, vibration, different durations
    /// and seeds, plus a diverging run, a reduced-plant run, a load the lanes do not take, a
    /// run with other substeps (a batch of its own), RK4 runs beside Lawson ones, and one
    /// without samples.
    fn mixed_scenarios() -> Vec<Scenario> {
        let base = Scenario::paper(PlantKind::Full);
        let mut all: Vec<Scenario> = bench_like_runs()
            .into_iter()
            .enumerate()
            .map(|(i, r)| Scenario {
                params: r.run.plant.params,
                load: r.run.plant.load,
                command: r.run.command,
                prefilter: r.run.prefilter,
                fault: r.run.fault.map(|f| match f.kind {
                    FaultKind::Jam { position, .. } => Fault {
                        kind: FaultKind::Jam {
                            position,
                            vibration: 0.002 * i as f64,
                        },
                        ..f
                    },
                    _ => f,
                }),
                sigma_y: 1e-5 * (1 + i % 4) as f64,
                noise_seed: 1000 + i as u64,
                ..base
            })
            .collect();
        all[3].duration = 17.5;
        all[5].sigma_y = 0.0;
        let unstable = Scenario {
            params: Params {
                j: 1e-3,
                k_l: 0.0,
                ..Params::default()
            },
            ..all[0]
        };
        let reduced = Scenario {
            plant: PlantKind::Reduced,
            integrator: Integrator::RK4,
            ..all[6]
        };
        let mut reduced_lanes = reduced_scenarios(&all);
        let smooth = Scenario {
            load: AeroLoad {
                v_s: 1e-3,
                ..AeroLoad::default()
            },
            integrator: Integrator::RK4,
            ..all[2]
        };
        // Enough Lawson runs for more than one batch of lanes.
        let mut more: Vec<Scenario> = (0..30)
            .map(|i| Scenario {
                noise_seed: 77 + i,
                duration: 30.0 - (i / 10) as f64 * 7.5,
                ..all[i as usize % 10]
            })
            .collect();
        let finer = Scenario {
            integrator: Integrator::Rk4 { substeps: 6 },
            ..all[8]
        };
        // RK4 lanes too, beside the Lawson ones.
        let mut rk4: Vec<Scenario> = (0..5)
            .map(|i| Scenario {
                integrator: Integrator::RK4,
                noise_seed: 300 + i,
                ..all[2 * i as usize]
            })
            .collect();
        let empty = Scenario {
            duration: 0.0,
            ..all[9]
        };
        // Events inside a substep: a jam at a position watched from an onset off the grid,
        // released off it, and a force fault both starting and ending off it.
        let mut off_grid = all[7];
        off_grid.fault = off_grid.fault.map(|f| Fault {
            onset: f.onset + 0.7e-4,
            duration: f.duration - 1.3e-4,
            ..f
        });
        let mut force_off_grid = all[4];
        force_off_grid.fault = force_off_grid.fault.map(|f| Fault {
            onset: f.onset + 1e-7,
            duration: f.duration + 0.37e-4,
            ..f
        });
        all.push(off_grid);
        all.push(force_off_grid);
        all.insert(4, unstable);
        all.insert(7, reduced);
        all.push(smooth);
        all.append(&mut more);
        all.append(&mut rk4);
        all.insert(12, finer);
        all.insert(2, empty);
        all.append(&mut reduced_lanes);
        all
    }

    /// Reduced-plant runs for their lanes, from `all`'s first runs: every fault kind, noise,
    /// a realistic hinge load under which the rod sticks at rest and is freed, a jam at a
    /// position reached off the substep grid, a force that pushes the rod out of the stroke,
    /// in a batch of RK4 at 2 substeps with the paper's load form; and at 16 substeps a batch
    /// with loads of other forms too (`alpha = 1.1` with a smoothed sign).
    fn reduced_scenarios(all: &[Scenario]) -> Vec<Scenario> {
        let reduced = |s: &Scenario| Scenario {
            plant: PlantKind::Reduced,
            integrator: Integrator::Rk4 { substeps: 2 },
            ..*s
        };
        let hinge = AeroLoad {
            k_aero: 31_831.0,
            f_0: -681.0,
            ..AeroLoad::default()
        };
        let mut out: Vec<Scenario> = all[..10].iter().map(reduced).collect();
        let sticking = Scenario {
            load: hinge,
            fault: None,
            command: eha_plant::SquareWave {
                amplitude: 0.143,
                period: 10.0,
            },
            ..out[1]
        };
        out.push(sticking);
        out.push(Scenario {
            fault: Some(Fault {
                kind: FaultKind::Jam {
                    position: Some(0.1),
                    vibration: 0.004,
                },
                onset: 12.00037,
                duration: 3.5,
            }),
            noise_seed: 4242,
            ..sticking
        });
        out.push(Scenario {
            fault: Some(Fault {
                kind: FaultKind::Force { force: 2e5 },
                onset: 3.0,
                duration: 5.0,
            }),
            ..out[5]
        });
        let other_form = AeroLoad {
            alpha: 1.1,
            v_s: 1e-3,
            ..hinge
        };
        out.extend([1, 2, 4].map(|i| Scenario {
            integrator: Integrator::RK4,
            ..out[i]
        }));
        out.push(Scenario {
            load: other_form,
            integrator: Integrator::RK4,
            ..sticking
        });
        out
    }

    #[test]
    fn batch_is_run_bit_for_bit() {
        let scenarios = mixed_scenarios();
        assert!(scenarios.len() > BATCH, "more than one batch");
        let s0 = &scenarios[0];
        let detectors =
            Detectors::design(&s0.params, &DetectorSettings::default(), s0.t_s).unwrap();
        let grid = Grid {
            gammas: vec![1.0, 1.25, 1.5, 2.0],
            confirmations: vec![1, 10],
        };
        let batched = run_batch(&scenarios, &detectors, &grid);
        assert_eq!(batched.len(), scenarios.len());
        for (i, (s, got)) in scenarios.iter().zip(&batched).enumerate() {
            // `==` on the outcomes compares every float exactly: the claim is bit-identity.
            assert_eq!(got, &run(s, &detectors, &grid, None), "scenario {i}");
        }
        assert!(batched.iter().any(|o| o.diverged.is_some()));
        let reduced_diverged = scenarios
            .iter()
            .zip(&batched)
            .any(|(s, o)| s.plant == PlantKind::Reduced && o.diverged.is_some());
        assert!(reduced_diverged, "a reduced plant diverges in its lanes");
        assert!(batched.iter().any(|o| o.released.is_some()));
        assert!(batched.iter().any(|o| o.engaged.is_none()));
    }
}
