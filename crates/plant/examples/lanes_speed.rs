//! Cost of the full plant per run and sample: the scalar loop before and after folding its
//! coefficients, and the lane-batched loop at several widths.
//!
//! `cargo run --release -p eha-plant --example lanes_speed [repetitions]`
//!
//! Each figure is the median over the repetitions of (wall time / (runs x samples)) for 32
//! runs of 40 s (the bench-like reference runs, cycled), measured in one process so that the
//! ratios are comparable on a noisy machine.

use std::hint::black_box;
use std::time::Instant;

use eha_plant::reference_runs::{Eq16Plant, bench_like_runs};
use eha_plant::{ClosedLoop, FullLanes, Isa, LaneRun, Plant};

const RUNS: usize = 32;
const SAMPLES: u64 = 40_000;
const T_S: f64 = 1e-3;

fn runs() -> Vec<LaneRun> {
    let base: Vec<LaneRun> = bench_like_runs().into_iter().map(|r| r.run).collect();
    (0..RUNS).map(|i| base[i % base.len()]).collect()
}

fn scalar<P: Plant<4>>(runs: &[LaneRun], plant: impl Fn(&LaneRun) -> P) -> f64 {
    let mut sum = 0.0;
    for r in runs {
        let mut sim = ClosedLoop::new(plant(r), r.command, r.prefilter, r.fault, T_S, 4);
        for _ in 1..SAMPLES {
            sim.advance().expect("reference runs are stable");
        }
        sum += sim.position();
    }
    sum
}

fn lanes<const L: usize>(runs: &[LaneRun], isa: Isa) -> f64 {
    let mut sum = 0.0;
    for batch in runs.chunks(L) {
        let mut sim = FullLanes::<L>::with_isa(batch, T_S, 4, isa);
        for _ in 1..SAMPLES {
            sim.advance();
        }
        sum += (0..batch.len()).map(|i| sim.position(i)).sum::<f64>();
    }
    sum
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .map_or(5, |s| s.parse().expect("repetitions"));
    let runs = black_box(runs());
    let runs = &runs;
    let per_sample = (RUNS as f64) * (SAMPLES as f64);
    type Case<'a> = (&'a str, Box<dyn Fn() -> f64 + 'a>);
    let mut cases: Vec<Case> = vec![
        (
            "scalar, eq. 16 as printed (5 divisions)",
            Box::new(|| scalar(runs, |r| Eq16Plant::from(&r.plant))),
        ),
        (
            "scalar, folded derivative",
            Box::new(|| scalar(runs, |r| r.plant)),
        ),
    ];
    for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
        if !isa.runs_here() {
            continue;
        }
        let name = |l: usize| -> &'static str { format!("lanes {l:2}, {isa:?}").leak() };
        cases.push((name(4), Box::new(move || lanes::<4>(runs, isa))));
        cases.push((name(8), Box::new(move || lanes::<8>(runs, isa))));
        cases.push((name(16), Box::new(move || lanes::<16>(runs, isa))));
        cases.push((name(32), Box::new(move || lanes::<32>(runs, isa))));
    }
    let mut times = vec![Vec::new(); cases.len()];
    for _ in 0..reps {
        for (i, (_, f)) in cases.iter().enumerate() {
            let start = Instant::now();
            black_box(f());
            times[i].push(start.elapsed().as_secs_f64() * 1e9 / per_sample);
        }
    }
    println!("case                                   ns/run-sample (median of {reps}; min-max)");
    for ((name, _), mut t) in cases.iter().zip(times) {
        t.sort_by(f64::total_cmp);
        println!(
            "{name:38} {:7.2}  ({:.2}-{:.2})",
            t[t.len() / 2],
            t[0],
            t[t.len() - 1]
        );
    }
}
