//! Per-sample costs: what one 1 ms sample of a run spends in the plant, the detectors and the
//! scoring.
//!
//! Every fixture comes from the paper's run (`Scenario::paper`), passed through `black_box`
//! so that the compiler cannot fold its parameters into constants, as it cannot in a
//! campaign. Stateful benches keep advancing along the paper's 40 s trajectory and start it
//! again at its end, so their figure is the average over the trajectory (moving, resting and
//! jammed), not the cost of one state.

mod common;

use std::hint::black_box;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use eha_detect::{Detector, LinearDetector};
use eha_plant::reference_runs::bench_like_runs;
use eha_plant::{
    AeroLoad, ClosedLoop, Effect, FullLanes, FullPlant, Integrator, LaneRun, LoadForm, Plant,
    ReducedLanes, ReducedPlant, ReducedRun,
};
use eha_sim::{DetectorSettings, Detectors, Grid, PlantKind, Region};
use eha_sim::{Scenario, Scorer};

/// The paper's run on `plant`, opaque to the optimiser.
fn paper(plant: PlantKind) -> Scenario {
    black_box(Scenario::paper(plant))
}

/// The full plant's scalar loop, with RK4 at 16 substeps (Lawson RK4 runs in lanes only).
fn full_loop(s: &Scenario) -> ClosedLoop<FullPlant, 4> {
    let plant = FullPlant::new(s.params, s.load);
    let substeps = Integrator::RK4.steps();
    ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, substeps)
}

fn reduced_loop(s: &Scenario) -> ClosedLoop<ReducedPlant, 2> {
    let plant = ReducedPlant::new(s.params, s.load);
    let substeps = s.integrator.steps();
    ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, substeps)
}

/// One sample of the closed loop: `advance` integrates `T_s` in `substeps` RK4 steps. Starts
/// the trajectory again where the run would end (a run advances `samples - 1` times).
fn bench_advance<P: Plant<N> + Clone, const N: usize>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    start: ClosedLoop<P, N>,
    samples: u64,
) {
    let mut sim = start.clone();
    group.bench_function(name, |b| {
        b.iter(|| {
            if sim.sample() + 1 >= samples {
                sim = start.clone();
            }
            sim.advance().expect("the paper's run does not diverge");
            sim.position()
        })
    });
}

fn plant(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    let s = paper(PlantKind::Full);
    bench_advance(&mut group, "full_plant_sample", full_loop(&s), s.samples());

    // The bare right-hand side (one of the 16 evaluations per sample), at a state where every
    // term is live: 0.15 s into the step to 0 m at 5 s, rod moving, pressure up.
    let mut sim = full_loop(&s);
    while sim.time() < 5.15 {
        sim.advance().expect("the paper's run does not diverge");
    }
    let (z, x_r, plant) = (*sim.state(), sim.reference(), *sim.plant());
    group.bench_function("full_plant_derivative", |b| {
        b.iter(|| {
            black_box(&plant).derivative(&black_box(z), black_box(x_r), &black_box(Effect::NONE))
        })
    });

    let s = paper(PlantKind::Reduced);
    bench_advance(
        &mut group,
        "reduced_plant_sample",
        reduced_loop(&s),
        s.samples(),
    );
    group.finish();
}

/// The runs with their load changed by `load` (the rest of each run as it is).
fn with_load(runs: &[LaneRun], load: impl Fn(AeroLoad) -> AeroLoad) -> Vec<LaneRun> {
    runs.iter()
        .map(|r| LaneRun {
            plant: FullPlant::new(r.plant.params, load(r.plant.load)),
            ..*r
        })
        .collect()
}

/// One sample of 16 full plants in SIMD lanes (what `eha_sim::run_batch` advances), with RK4
/// at 16 substeps and with Lawson RK4 at 2 steps, on the plant's eleven reference runs (the
/// paper's and ten of `bench.toml`'s kinds) repeated to fill the lanes; and with Lawson RK4
/// the same runs under the loads of other forms (`_alpha`: `alpha` 1.1; `_smooth`: `alpha` 1.1
/// and `v_s` 5 mm/s; `_restoring`: the restoring form, `K_aero` 3e4 N/m, a hinge; `_hinge`:
/// eq. 19 with `K_aero` 3e4 N/m, whose tangent with the sign of `v` the tables carry), the
/// lanes' general load path, and RK4 with `alpha` 1.1 and with the eq. 19 hinge (what `auto`
/// picked for it before). Throughput is in lane-samples:
/// criterion's time per element is the cost of one run's sample, to set against
/// `full_plant_sample`.
fn lanes(c: &mut Criterion) {
    const LANES: usize = 16;
    let runs: Vec<LaneRun> = bench_like_runs()
        .iter()
        .cycle()
        .take(LANES)
        .map(|r| r.run)
        .collect();
    let alpha = |l| AeroLoad { alpha: 1.1, ..l };
    let smooth = |l| AeroLoad {
        alpha: 1.1,
        v_s: 5e-3,
        ..l
    };
    let restoring = |l| AeroLoad {
        k_aero: 3e4,
        form: LoadForm::Restoring,
        ..l
    };
    let hinge = |l| AeroLoad { k_aero: 3e4, ..l };
    let s = paper(PlantKind::Full);
    let mut group = c.benchmark_group("step");
    group.throughput(Throughput::Elements(LANES as u64));
    let lawson = Integrator::LAWSON;
    for (name, integrator, runs) in [
        (
            format!("full_lanes_sample_x{LANES}"),
            Integrator::RK4,
            runs.clone(),
        ),
        (
            format!("full_lanes_lawson_sample_x{LANES}"),
            lawson,
            runs.clone(),
        ),
        (
            format!("full_lanes_alpha_sample_x{LANES}"),
            Integrator::RK4,
            with_load(&runs, alpha),
        ),
        (
            format!("full_lanes_lawson_alpha_sample_x{LANES}"),
            lawson,
            with_load(&runs, alpha),
        ),
        (
            format!("full_lanes_lawson_smooth_sample_x{LANES}"),
            lawson,
            with_load(&runs, smooth),
        ),
        (
            format!("full_lanes_lawson_restoring_sample_x{LANES}"),
            lawson,
            with_load(&runs, restoring),
        ),
        (
            format!("full_lanes_hinge_sample_x{LANES}"),
            Integrator::RK4,
            with_load(&runs, hinge),
        ),
        (
            format!("full_lanes_lawson_hinge_sample_x{LANES}"),
            lawson,
            with_load(&runs, hinge),
        ),
    ] {
        let start = FullLanes::<LANES>::new(black_box(&runs), s.t_s, integrator);
        let mut lanes = start.clone();
        group.bench_function(name, |b| {
            b.iter(|| {
                if lanes.sample() + 1 >= s.samples() {
                    lanes = start.clone();
                }
                lanes.advance();
                lanes.position(0)
            })
        });
    }
    group.finish();
}

/// One sample of 32 reduced plants in SIMD lanes (what `eha_sim::run_batch` advances for a
/// reduced-plant campaign), RK4 at 2 and at 4 substeps, on the plant's eleven reference runs
/// as reduced plants repeated to fill the lanes: the paper's load form (the lanes' vectorised
/// path), and the same with a realistic hinge load (`K_aero` 3.2e4 N/m, `F_0` -681 N) under
/// which rods stick at rest. Throughput is in lane-samples, to set against
/// `reduced_plant_sample` (the scalar loop at 16 substeps).
fn reduced_lanes(c: &mut Criterion) {
    const LANES: usize = 32;
    let runs: Vec<ReducedRun> = bench_like_runs()
        .iter()
        .cycle()
        .take(LANES)
        .map(|r| ReducedRun {
            plant: ReducedPlant::new(r.run.plant.params, r.run.plant.load),
            command: r.run.command,
            prefilter: r.run.prefilter,
            fault: r.run.fault,
        })
        .collect();
    let hinge: Vec<ReducedRun> = runs
        .iter()
        .map(|r| ReducedRun {
            plant: ReducedPlant::new(
                r.plant.params,
                eha_plant::AeroLoad {
                    k_aero: 31_831.0,
                    f_0: -681.0,
                    ..r.plant.load
                },
            ),
            ..*r
        })
        .collect();
    let s = paper(PlantKind::Reduced);
    let mut group = c.benchmark_group("step");
    group.throughput(Throughput::Elements(LANES as u64));
    for (name, runs, substeps) in [
        ("reduced_lanes_rk4_2_x32", &runs, 2),
        ("reduced_lanes_rk4_4_x32", &runs, 4),
        ("reduced_lanes_hinge_rk4_2_x32", &hinge, 2),
    ] {
        let integrator = Integrator::Rk4 { substeps };
        let start = ReducedLanes::<LANES>::new(black_box(runs), s.t_s, integrator);
        let mut lanes = start.clone();
        group.bench_function(name, |b| {
            b.iter(|| {
                if lanes.sample() + 1 >= s.samples() {
                    lanes = start.clone();
                }
                lanes.advance();
                lanes.position(0)
            })
        });
    }
    group.finish();
}

/// What the detectors and the scorer see in the paper's run, sample by sample. The measured
/// position is the rod's (no noise, no vibration): the detectors' cost does not depend on
/// their input, and the scorer's branches follow the real alarm pattern well enough.
struct Feed {
    /// `(y, u)` per sample.
    inputs: Vec<(f64, f64)>,
    /// `(t, F_hat of the PI observer, bound, region)` per sample.
    scored: Vec<(f64, f64, f64, Region)>,
}

fn feed(s: &Scenario, detectors: &Detectors) -> Feed {
    let mut pi = detector(detectors, "pi");
    let mut sim = full_loop(s);
    let n = s.samples() as usize;
    let (mut inputs, mut scored) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n {
        let (t, y, u) = (sim.time(), sim.position(), sim.reference());
        inputs.push((y, u));
        scored.push((
            t,
            pi.update(y, u),
            s.bounds.at(y),
            Region::of(sim.phase(), t, s.t_grace),
        ));
        if k + 1 < n {
            sim.advance().expect("the paper's run does not diverge");
        }
    }
    Feed { inputs, scored }
}

fn detector(detectors: &Detectors, id: &str) -> LinearDetector {
    let (_, d) = detectors
        .list
        .iter()
        .find(|(i, _)| *i == id)
        .expect("designed");
    d.clone()
}

fn detectors_and_scoring(c: &mut Criterion) {
    let s = paper(PlantKind::Full);
    let detectors = Detectors::design(&s.params, &DetectorSettings::default(), s.t_s)
        .expect("the paper's detectors");
    let feed = feed(&s, &detectors);
    let mut group = c.benchmark_group("step");

    for (name, id) in [("first_order_update", "fo"), ("pi_observer_update", "pi")] {
        let start = detector(&detectors, id);
        let mut det = start.clone();
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                if k == feed.inputs.len() {
                    (det, k) = (start.clone(), 0);
                }
                let (y, u) = feed.inputs[k];
                k += 1;
                det.update(y, u)
            })
        });
    }

    // The campaign's 8-point grid (campaigns/bench.toml), and the paper's single point to
    // show how the cost grows with the grid.
    let eight = Grid {
        gammas: vec![1.0, 1.25, 1.5, 2.0],
        confirmations: vec![1, 10],
    };
    for (name, grid) in [
        ("scorer_update_grid8", eight),
        ("scorer_update_grid1", Grid::default()),
    ] {
        let grid = black_box(grid);
        let mut scorer = Scorer::new(&grid, s.t_s);
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                if k == feed.scored.len() {
                    (scorer, k) = (Scorer::new(&grid, s.t_s), 0);
                }
                let (t, f_hat, bound, region) = feed.scored[k];
                k += 1;
                scorer.update(t, f_hat, bound, region);
            });
        });
        black_box(scorer.scores());
    }
    group.finish();
}

criterion_group! {
    name = steps;
    config = common::config();
    targets = plant, lanes, reduced_lanes, detectors_and_scoring
}
criterion_main!(steps);
