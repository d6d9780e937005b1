//! Cost of the full plant per run and sample: the scalar loop before and after folding its
//! coefficients, and the lane-batched loop at several widths, with RK4 and with Lawson RK4 at
//! 2 steps per sample.
//!
//! `cargo run --release -p eha-plant --example lanes_speed [repetitions [substeps...]]`
//! (default 5 repetitions at 4 RK4 substeps; `0` for the Lawson lanes only)
//!
//! Each figure is the median over the repetitions of (wall time / (runs x samples)) for 32
//! runs of 40 s (the bench-like reference runs, cycled), at each substep count, measured in
//! one process so that the ratios are comparable on a noisy machine.

use std::hint::black_box;
use std::time::Instant;

use eha_plant::reference_runs::{Eq16Plant, bench_like_runs};
use eha_plant::{AeroLoad, ClosedLoop, FullLanes, FullPlant, Integrator, LaneRun, LoadForm, Plant};
use eha_simd::Isa;

const RUNS: usize = 32;
const SAMPLES: u64 = 40_000;
const T_S: f64 = 1e-3;

fn runs() -> Vec<LaneRun> {
    let base: Vec<LaneRun> = bench_like_runs().into_iter().map(|r| r.run).collect();
    (0..RUNS).map(|i| base[i % base.len()]).collect()
}

fn scalar<P: Plant<4>>(runs: &[LaneRun], substeps: u32, plant: impl Fn(&LaneRun) -> P) -> f64 {
    let mut sum = 0.0;
    for r in runs {
        let mut sim = ClosedLoop::new(plant(r), r.command, r.prefilter, r.fault, T_S, substeps);
        for _ in 1..SAMPLES {
            sim.advance().expect("reference runs are stable");
        }
        sum += sim.position();
    }
    sum
}

fn lanes<const L: usize>(runs: &[LaneRun], integrator: Integrator, isa: Isa) -> f64 {
    let mut sum = 0.0;
    for batch in runs.chunks(L) {
        let mut sim = FullLanes::<L>::with_isa(batch, T_S, integrator, isa);
        for _ in 1..SAMPLES {
            sim.advance();
        }
        sum += (0..batch.len()).map(|i| sim.position(i)).sum::<f64>();
    }
    sum
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let reps: usize = args.first().map_or(5, |s| s.parse().expect("repetitions"));
    let mut counts: Vec<u32> = args[1.min(args.len())..]
        .iter()
        .map(|s| s.parse().expect("substeps"))
        .collect();
    if counts.is_empty() {
        counts = vec![4];
    }
    // `0` alone: only the Lawson lanes.
    counts.retain(|&n| n > 0);
    let runs = black_box(runs());
    let runs = &runs;
    let per_sample = (RUNS as f64) * (SAMPLES as f64);
    type Case<'a> = (String, Box<dyn Fn() -> f64 + 'a>);
    let mut cases: Vec<Case> = Vec::new();
    for &n in &counts {
        cases.push((
            format!("{n:2} substeps, scalar, eq. 16 as printed"),
            Box::new(move || scalar(runs, n, |r| Eq16Plant::from(&r.plant))),
        ));
        cases.push((
            format!("{n:2} substeps, scalar, folded"),
            Box::new(move || scalar(runs, n, |r| r.plant)),
        ));
        for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
            if !isa.runs_here() {
                continue;
            }
            let name = |l: usize| format!("{n:2} substeps, lanes {l:2}, {isa:?}");
            let rk4 = Integrator::Rk4 { substeps: n };
            cases.push((name(4), Box::new(move || lanes::<4>(runs, rk4, isa))));
            cases.push((name(8), Box::new(move || lanes::<8>(runs, rk4, isa))));
            cases.push((name(16), Box::new(move || lanes::<16>(runs, rk4, isa))));
            cases.push((name(32), Box::new(move || lanes::<32>(runs, rk4, isa))));
        }
    }
    let lawson = Integrator::LAWSON;
    for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
        if !isa.runs_here() || (isa == Isa::Portable && counts.is_empty()) {
            continue;
        }
        let name = |l: usize| format!("Lawson 2/sample, lanes {l:2}, {isa:?}");
        cases.push((name(8), Box::new(move || lanes::<8>(runs, lawson, isa))));
        cases.push((name(16), Box::new(move || lanes::<16>(runs, lawson, isa))));
        cases.push((name(32), Box::new(move || lanes::<32>(runs, lawson, isa))));
    }
    // The general load path: every lane with `alpha` 1.1, with a smoothed sign too, and the
    // restoring form (a hinge, K_aero 3e4 N/m), at the detected instruction set.
    let isa = Isa::detect();
    type Load = fn(AeroLoad) -> AeroLoad;
    let loaded = |load: Load| -> Vec<LaneRun> {
        runs.iter()
            .map(|r| LaneRun {
                plant: FullPlant::new(r.plant.params, load(r.plant.load)),
                ..*r
            })
            .collect()
    };
    let loads: [(&str, Load); 3] = [
        ("alpha 1.1", |l| AeroLoad { alpha: 1.1, ..l }),
        ("alpha 1.1, v_s 5 mm/s", |l| AeroLoad {
            alpha: 1.1,
            v_s: 5e-3,
            ..l
        }),
        ("restoring, 3e4 N/m", |l| AeroLoad {
            k_aero: 3e4,
            form: LoadForm::Restoring,
            ..l
        }),
    ];
    let general: &'static [(&str, Vec<LaneRun>)] = Box::leak(
        loads
            .iter()
            .map(|&(name, load)| (name, loaded(load)))
            .collect::<Vec<_>>()
            .into_boxed_slice(),
    );
    for (what, rs) in general {
        cases.push((
            format!("Lawson 2/sample, lanes 32, {what}"),
            Box::new(move || lanes::<32>(rs, lawson, isa)),
        ));
        for &n in &counts {
            cases.push((
                format!("{n:2} substeps, lanes 32, {what}"),
                Box::new(move || lanes::<32>(rs, Integrator::Rk4 { substeps: n }, isa)),
            ));
        }
    }
    // How often the Lawson lanes fall back to fine RK4 (a step with an event or a sign
    // change of `v`).
    let mut sim = FullLanes::<16>::new(&runs[..16], T_S, lawson);
    for _ in 1..SAMPLES {
        sim.advance();
    }
    let fallbacks: Vec<u64> = (0..16).map(|i| sim.fallback_steps(i)).collect();
    println!(
        "Lawson fallback steps per 40 s run: {fallbacks:?} (of {} steps)",
        2 * (SAMPLES - 1)
    );
    let mut times = vec![Vec::new(); cases.len()];
    for _ in 0..reps {
        for (i, (_, f)) in cases.iter().enumerate() {
            let start = Instant::now();
            black_box(f());
            times[i].push(start.elapsed().as_secs_f64() * 1e9 / per_sample);
        }
    }
    println!("case                                     ns/run-sample (median of {reps}; min-max)");
    for ((name, _), mut t) in cases.iter().zip(times) {
        t.sort_by(f64::total_cmp);
        println!(
            "{name:40} {:7.2}  ({:.2}-{:.2})",
            t[t.len() / 2],
            t[0],
            t[t.len() - 1]
        );
    }
}
