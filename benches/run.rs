//! One whole run: the paper's 40 s run through `eha_sim::run`, both detectors, no trace.
//!
//! Throughput is in samples (40 000 per run), so criterion's `elem/s` reads as samples per
//! second and its inverse as the cost of one sample with everything in it.

mod common;

use std::hint::black_box;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use eha_sim::{DetectorSettings, Detectors, Grid, PlantKind, Scenario, run};

fn whole_runs(c: &mut Criterion) {
    // The 8-point grid of campaigns/bench.toml, to compare with the campaign bench.
    let eight = Grid {
        gammas: vec![1.0, 1.25, 1.5, 2.0],
        confirmations: vec![1, 10],
    };
    let mut group = c.benchmark_group("run");
    // Milliseconds per iteration: every sample times the same number of runs.
    group.sampling_mode(SamplingMode::Flat);
    for (name, plant, grid) in [
        ("paper_full", PlantKind::Full, Grid::default()),
        ("paper_full_grid8", PlantKind::Full, eight),
        ("paper_reduced", PlantKind::Reduced, Grid::default()),
    ] {
        let scenario = black_box(Scenario::paper(plant));
        let detectors =
            Detectors::design(&scenario.params, &DetectorSettings::default(), scenario.t_s)
                .expect("the paper's detectors");
        let grid = black_box(grid);
        group.throughput(Throughput::Elements(scenario.samples()));
        group.bench_function(name, |b| {
            b.iter(|| run(black_box(&scenario), &detectors, &grid, None))
        });
    }
    group.finish();
}

criterion_group! {
    name = runs;
    config = common::config();
    targets = whole_runs
}
criterion_main!(runs);
