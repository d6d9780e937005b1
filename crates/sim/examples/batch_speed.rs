//! Runs per second of whole runs like `campaigns/bench.toml`'s (40 s, full plant, both
//! detectors, 8 thresholds, randomised parameters, half with a fault), one by one with `run`
//! and in lanes with `run_batch`, on one thread and on two.
//!
//! `cargo run --release -p eha-sim --example batch_speed [repetitions] [all|batch|observer]
//! [substeps] [runs]` (`batch`: only `run_batch` on one thread, for profiling; `observer`:
//! only the breakdown below; `substeps`: RK4 at that many substeps per sample, `0` or none
//! for bench.toml's Lawson RK4 at 2 steps; 64 runs unless given)
//!
//! The scenarios are drawn here from bench.toml's distributions (this crate cannot use the
//! campaign crate's sampler); each figure is the median over the repetitions, all measured in
//! one process so that the ratios are comparable on a noisy machine. The batch results are
//! checked against `run`'s on the way.
//!
//! One thread is timed in CPU time where Linux gives it (the machine is shared), two threads
//! in wall time; the table says which. The breakdown times the same runs' plants alone (`FullLanes::<16>::advance`, batch by
//! batch as `run_batch` forms them) and subtracts them from `run_batch` on one thread: what
//! is left is everything else of a run-sample (noise, detectors, scoring, the loop), the part
//! that bounds the batch once the plant is cheap.

use std::hint::black_box;
use std::time::Instant;

use eha_plant::{
    AeroLoad, Fault, FaultKind, FullLanes, FullPlant, Integrator, LaneRun, Params, Prefilter,
    SquareWave,
};
use eha_sim::{
    BATCH, DetectorSettings, Detectors, Grid, LoadBounds, Outcome, PlantKind, Scenario, run,
    run_batch,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn log_uniform(rng: &mut ChaCha8Rng, min: f64, max: f64) -> f64 {
    (rng.random_range(min.ln()..max.ln())).exp()
}

/// A scenario from bench.toml's distributions.
fn bench_scenario(rng: &mut ChaCha8Rng, integrator: Integrator) -> Scenario {
    let b: f64 = Normal::new(1.0e9, 1.5e8).unwrap().sample(rng);
    let b = b.clamp(0.6e9, 1.4e9);
    let params = Params {
        b,
        j: log_uniform(rng, 0.8e-6, 1.25e-6),
        k_l: rng.random_range(0.8e-9..1.2e-9),
        m: rng.random_range(90.0..110.0),
        f_v: rng.random_range(100.0..200.0),
        ..Params::default()
    };
    let load = AeroLoad {
        k_aero: rng.random_range(2.0..5.0),
        alpha: 1.0,
        f_0: rng.random_range(-60.0..60.0),
        ..AeroLoad::default()
    };
    let command = SquareWave {
        amplitude: rng.random_range(0.05..0.2),
        period: [5.0, 10.0, 20.0][rng.random_range(0..3usize)],
    };
    let kind = match rng.random_range(0.0..1.0) {
        u if u < 0.5 => None,
        u if u < 0.8 => Some(FaultKind::Jam {
            position: rng.random_bool(0.5).then(|| rng.random_range(0.02..0.15)),
            vibration: rng.random_range(0.0..0.015),
        }),
        u if u < 0.9 => Some(FaultKind::Friction {
            multiplier: log_uniform(rng, 5.0, 50.0),
        }),
        _ => Some(FaultKind::Force {
            force: rng.random_range(200.0..2000.0),
        }),
    };
    let fault = kind.map(|kind| Fault {
        kind,
        onset: rng.random_range(5.0..30.0),
        duration: rng.random_range(2.0..10.0),
    });
    Scenario {
        plant: PlantKind::Full,
        params,
        load,
        command,
        prefilter: Prefilter { tau_r: 0.3 },
        fault,
        sigma_y: log_uniform(rng, 1e-5, 1e-4),
        duration: 40.0,
        t_s: 1e-3,
        integrator,
        noise_seed: rng.random(),
        bounds: LoadBounds::default(),
        t_grace: 1.0,
    }
}

/// Runs a slice of scenarios, one way or the other.
type Runner<'a> = &'a (dyn Fn(&[Scenario]) -> Vec<Outcome> + Sync);

fn on_threads(threads: usize, scenarios: &[Scenario], f: Runner) -> Vec<Outcome> {
    let per = scenarios.len().div_ceil(threads);
    std::thread::scope(|scope| {
        let handles: Vec<_> = scenarios
            .chunks(per)
            .map(|part| scope.spawn(move || f(part)))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("worker"))
            .collect()
    })
}

/// The plants of `scenarios` alone, in batches of [`BATCH`] lanes as `run_batch` forms them
/// (every scenario here has the same sampling), advanced to their last sample.
fn plants_alone(scenarios: &[Scenario]) {
    for batch in scenarios.chunks(BATCH) {
        let runs: Vec<LaneRun> = batch
            .iter()
            .map(|s| LaneRun {
                plant: FullPlant::new(s.params, s.load),
                command: s.command,
                prefilter: s.prefilter,
                fault: s.fault,
            })
            .collect();
        let mut lanes = FullLanes::<BATCH>::new(&runs, batch[0].t_s, batch[0].integrator);
        let samples = batch.iter().map(|s| s.samples()).max().unwrap_or(0);
        for _ in 1..samples {
            lanes.advance();
        }
        black_box(&lanes);
    }
}

/// CPU time of this thread, s, where Linux tells it (`/proc/thread-self/schedstat`, in ns):
/// on a shared machine it leaves out the time the thread waited for a core.
fn thread_cpu() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = stat.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Seconds `f` took: CPU time of this thread when known, else wall time.
fn time(f: impl FnOnce()) -> f64 {
    let (wall, cpu) = (Instant::now(), thread_cpu());
    f();
    match (cpu, thread_cpu()) {
        (Some(a), Some(b)) => b - a,
        _ => wall.elapsed().as_secs_f64(),
    }
}

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .map_or(5, |s| s.parse().expect("repetitions"));
    let mut rng = ChaCha8Rng::seed_from_u64(20261213);
    let integrator = match std::env::args()
        .nth(3)
        .map(|s| s.parse().expect("substeps"))
    {
        None | Some(0) => Integrator::LAWSON,
        Some(substeps) => Integrator::Rk4 { substeps },
    };
    // Fewer runs for instruction counts under valgrind, which is slow.
    let runs: usize = std::env::args()
        .nth(4)
        .map_or(64, |s| s.parse().expect("runs"));
    let scenarios: Vec<Scenario> = (0..runs)
        .map(|_| bench_scenario(&mut rng, integrator))
        .collect();
    let s0 = &scenarios[0];
    let detectors = Detectors::design(&s0.params, &DetectorSettings::default(), s0.t_s).unwrap();
    let grid = Grid {
        gammas: vec![1.0, 1.25, 1.5, 2.0],
        confirmations: vec![1, 10],
    };
    let one_by_one = |part: &[Scenario]| -> Vec<Outcome> {
        part.iter()
            .map(|s| run(s, &detectors, &grid, None))
            .collect()
    };
    let batched = |part: &[Scenario]| run_batch(part, &detectors, &grid);
    let only = std::env::args().nth(2).filter(|mode| mode != "all");
    if only.is_none() {
        let reference = one_by_one(&scenarios);
        assert_eq!(batched(&scenarios), reference, "run_batch is run");
    }

    let cases: [(&str, usize, Runner); 4] = [
        ("run, 1 thread", 1, &one_by_one),
        ("run_batch, 1 thread", 1, &batched),
        ("run, 2 threads", 2, &one_by_one),
        ("run_batch, 2 threads", 2, &batched),
    ];
    let samples = runs as f64 * 40_000.0;
    let mut times = vec![Vec::new(); cases.len()];
    let mut plant_times = Vec::new();
    for _ in 0..reps {
        for (i, (name, threads, f)) in cases.iter().enumerate() {
            if only.is_some() && !name.starts_with("run_batch, 1") {
                times[i].push(f64::NAN);
                continue;
            }
            if *threads == 1 {
                times[i].push(time(|| {
                    black_box(f(&scenarios));
                }));
                continue;
            }
            let start = Instant::now();
            black_box(on_threads(*threads, &scenarios, *f));
            times[i].push(start.elapsed().as_secs_f64());
        }
        if only.as_deref() != Some("batch") {
            plant_times.push(time(|| plants_alone(&scenarios)));
        }
    }
    let times_batch_1 = times[1].clone();
    let batch_1 = median(times[1].clone());
    println!("{runs} bench-like runs with {integrator:?}; median of {reps} (min-max)");
    let clock = if thread_cpu().is_some() {
        "CPU"
    } else {
        "wall"
    };
    println!("1 thread: {clock} time of the thread; 2 threads: wall time");
    println!(
        "case                    runs/s           wall ns per run-sample   CPU ns per run-sample"
    );
    for ((name, threads, _), t) in cases.iter().zip(times) {
        let (min, max) = t
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        let med = median(t);
        if med.is_nan() {
            continue;
        }
        println!(
            "{name:22} {:7.0} ({:.0}-{:.0})   {:8.1}               {:8.1}",
            runs as f64 / med,
            runs as f64 / max,
            runs as f64 / min,
            med * 1e9 / samples,
            med * 1e9 * *threads as f64 / samples,
        );
    }
    if plant_times.is_empty() {
        return;
    }
    // The rest as the median of the differences within a repetition: the two timings of a
    // repetition are seconds apart, so they share the machine's load of the moment.
    let rest = median(
        times_batch_1
            .iter()
            .zip(&plant_times)
            .map(|(b, p)| b - p)
            .collect(),
    );
    let fastest = |t: &[f64]| t.iter().copied().fold(f64::INFINITY, f64::min);
    let (batch_min, plant_min) = (fastest(&times_batch_1), fastest(&plant_times));
    let plant = median(plant_times);
    println!(
        "run_batch per run-sample, 1 thread: {:.1} ns = plant alone {:.1} ns + the rest {:.1} ns",
        batch_1 * 1e9 / samples,
        plant * 1e9 / samples,
        rest * 1e9 / samples,
    );
    // Load from elsewhere only adds time: the fastest repetitions are the least disturbed.
    println!(
        "  fastest repetitions:              {:.1} ns = plant alone {:.1} ns + the rest {:.1} ns",
        batch_min * 1e9 / samples,
        plant_min * 1e9 / samples,
        (batch_min - plant_min) * 1e9 / samples,
    );
}
