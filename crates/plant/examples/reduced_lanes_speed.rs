//! Cost of the reduced plant per run and sample: the scalar loop, and 32 lanes on each
//! instruction set this machine runs, at each substep count given.
//!
//! `cargo run --release -p eha-plant --example reduced_lanes_speed [repetitions
//! [substeps...]]` (default 5 repetitions at 1, 2 and 4 substeps). Each figure is the median
//! over the repetitions of (wall time / (runs x samples)) for 32 runs of 40 s (the bench-like
//! reference runs as reduced plants, cycled), measured in one process so that the ratios are
//! comparable on a noisy machine.

use std::hint::black_box;
use std::time::Instant;

use eha_plant::reference_runs::bench_like_runs;
use eha_plant::{ClosedLoop, Integrator, ReducedLanes, ReducedPlant, ReducedRun};
use eha_simd::Isa;

const RUNS: usize = 32;
const SAMPLES: u64 = 40_000;
const T_S: f64 = 1e-3;

fn runs() -> Vec<ReducedRun> {
    let base: Vec<ReducedRun> = bench_like_runs()
        .into_iter()
        .map(|r| ReducedRun {
            plant: ReducedPlant::new(r.run.plant.params, r.run.plant.load),
            command: r.run.command,
            prefilter: r.run.prefilter,
            fault: r.run.fault,
        })
        .collect();
    (0..RUNS).map(|i| base[i % base.len()]).collect()
}

fn scalar(runs: &[ReducedRun], substeps: u32) -> f64 {
    let mut sum = 0.0;
    for r in runs {
        let mut sim = ClosedLoop::new(r.plant, r.command, r.prefilter, r.fault, T_S, substeps);
        for _ in 1..SAMPLES {
            sim.advance().expect("reference runs are stable");
        }
        sum += sim.position();
    }
    sum
}

fn lanes(runs: &[ReducedRun], substeps: u32, isa: Isa) -> f64 {
    let mut lanes = ReducedLanes::<RUNS>::with_isa(runs, T_S, Integrator::Rk4 { substeps }, isa);
    for _ in 1..SAMPLES {
        lanes.advance();
    }
    (0..runs.len()).map(|i| lanes.position(i)).sum()
}

/// Median ns per run and sample of `f` over `reps` repetitions.
fn time(reps: usize, mut f: impl FnMut() -> f64) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            black_box(f());
            start.elapsed().as_secs_f64() * 1e9 / (RUNS as f64 * SAMPLES as f64)
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let reps: usize = args.first().map_or(5, |s| s.parse().expect("repetitions"));
    let counts: Vec<u32> = if args.len() > 1 {
        args[1..]
            .iter()
            .map(|s| s.parse().expect("substeps"))
            .collect()
    } else {
        vec![1, 2, 4]
    };
    let runs = black_box(runs());
    for n in counts {
        let mut line = format!(
            "substeps {n:>2}: scalar {:6.1} ns",
            time(reps, || scalar(&runs, n))
        );
        for isa in Isa::all_here() {
            let ns = time(reps, || lanes(&runs, n, isa));
            line += &format!(", {isa:?} lanes {ns:5.1} ns");
        }
        println!("{line} per run and sample");
    }
}
