//! The scorer's cost per sample against the size of the threshold grid: 8 points (the bench
//! campaign's 4 gammas at `n_c` 1 and 10), 225 (the tune campaign's 75 gammas at 1, 5 and
//! 20) and 1 000 (500 gammas from 0.5 to 200 at 1 and 10).
//!
//! The feed is the paper's run through the PI observer with a measurement noise of 50 um rms
//! (the bench campaign's middle), so that the estimate crosses the low thresholds now and
//! then while healthy, as a campaign's does, besides the detection of the jam. The `_noisy`
//! variants take 600 um rms, six times `tune.toml`'s largest: a stress feed whose estimate
//! wanders across the low gammas at most samples, so that few of them rest or stay within one
//! band and many go through `Scorer::tally`, the case a fine grid makes common (the scoring
//! lanes sent under 1.3 % of `bench.toml`'s samples there, about 9 % of `tune.toml`'s and
//! 26 % of a 1 000-gamma grid's on `tune.toml`'s runs). Each iteration scores one sample; at
//! the end of the run the scores of every point are taken (so their cost is in the figure)
//! and the run starts again. `scorer_grid225_drifting` feeds the first-order generator's
//! estimate (50 um rms) on the 225 points: healthy, it drifts across the low gammas a level at
//! a time, as most of `tune.toml`'s tallied samples do.

mod common;

use std::hint::black_box;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use eha_detect::Detector;
use eha_plant::{ClosedLoop, FullPlant, Integrator};
use eha_sim::{DetectorSettings, Detectors, Grid, PlantKind, Region, Scenario, Scorer};

/// `(t, F_hat, bound, region)` per sample of the paper's run through the detector `name`,
/// with measurements of noise `sigma` (m rms).
fn feed(s: &Scenario, sigma: f64, name: &str) -> Vec<(f64, f64, f64, Region)> {
    let detectors = Detectors::design(&s.params, &DetectorSettings::default(), s.t_s)
        .expect("the paper's detectors");
    let (_, mut detector) = detectors
        .list
        .iter()
        .find(|(id, _)| *id == name)
        .cloned()
        .expect("designed");
    let plant = FullPlant::new(s.params, s.load);
    let mut sim = ClosedLoop::new(
        plant,
        s.command,
        s.prefilter,
        s.fault,
        s.t_s,
        Integrator::RK4.steps(),
    );
    // A fixed stream of roughly normal noise (a sum of uniforms, of variance 1).
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let n = s.samples() as usize;
    let mut scored = Vec::with_capacity(n);
    for k in 0..n {
        let noise = sigma * (0..12).map(|_| uniform()).sum::<f64>();
        let (t, y, u) = (sim.time(), sim.position() + noise, sim.reference());
        scored.push((
            t,
            detector.update(y, u),
            s.bounds.at(y),
            Region::of(sim.phase(), t, s.t_grace),
        ));
        if k + 1 < n {
            sim.advance().expect("the paper's run does not diverge");
        }
    }
    scored
}

fn grids() -> Vec<(&'static str, Grid)> {
    let tune: Vec<f64> = (0..51)
        .map(|i| 0.5 + 0.05 * f64::from(i))
        .chain((0..14).map(|i| 3.5 + 0.5 * f64::from(i)))
        .chain([
            12.0, 15.0, 20.0, 30.0, 50.0, 75.0, 100.0, 125.0, 150.0, 200.0,
        ])
        .collect();
    vec![
        (
            "scorer_grid8",
            Grid {
                gammas: vec![1.0, 1.25, 1.5, 2.0],
                confirmations: vec![1, 10],
            },
        ),
        (
            "scorer_grid225",
            Grid {
                gammas: tune,
                confirmations: vec![1, 5, 20],
            },
        ),
        (
            "scorer_grid1000",
            Grid {
                gammas: (0..500)
                    .map(|i| 0.5 * 400f64.powf(f64::from(i) / 499.0))
                    .collect(),
                confirmations: vec![1, 10],
            },
        ),
    ]
}

fn scoring(c: &mut Criterion) {
    let s = black_box(Scenario::paper(PlantKind::Full));
    let feeds = [("", feed(&s, 5e-5, "pi")), ("_noisy", feed(&s, 6e-4, "pi"))];
    let mut group = c.benchmark_group("scoring");
    group.throughput(Throughput::Elements(1));
    for ((name, grid), (noise, scored)) in grids()
        .into_iter()
        .flat_map(|g| feeds.iter().map(move |f| (g.clone(), f)))
    {
        one_scorer(&mut group, &format!("{name}{noise}"), &grid, scored, s.t_s);
    }
    // The noisy feed on `tune.toml`'s grid to 64 scorers in turn, a sample each, as the
    // lanes once fed their scorers (32 lanes, two detectors): against one scorer fed alone,
    // what a sample costs when the scorers' states and branches are not their own
    // (`benches/README.md`, "Scorers in a stretch").
    if let Some((name, grid)) = grids().into_iter().nth(1) {
        let (_, scored) = &feeds[1];
        let grid = black_box(grid);
        let mut scorers: Vec<Scorer> = (0..64).map(|_| Scorer::new(&grid, s.t_s)).collect();
        let mut next: Vec<usize> = (0..64).map(|j| j * 997 % scored.len()).collect();
        let mut j = 0;
        group.bench_function(format!("{name}_noisy_in_turns_of_64"), |b| {
            b.iter(|| {
                j = (j + 1) % 64;
                if next[j] == scored.len() {
                    black_box(scorers[j].scores());
                    (scorers[j], next[j]) = (Scorer::new(&grid, s.t_s), 0);
                }
                let (t, f_hat, bound, region) = scored[next[j]];
                next[j] += 1;
                scorers[j].update(t, f_hat, bound, region);
            });
        });
    }
    // The first-order generator's estimate on `tune.toml`'s grid, at the bench campaign's
    // middle noise: where it is healthy it drifts across the low gammas a level at a time,
    // a few samples at each (the pattern of most of `tune.toml`'s tallies, part 9 of
    // `benches/README.md`), rather than jumping as the noisy feed does.
    if let Some((name, grid)) = grids().into_iter().nth(1) {
        let scored = feed(&s, 5e-5, "fo");
        one_scorer(
            &mut group,
            &format!("{name}_drifting"),
            &grid,
            &scored,
            s.t_s,
        );
    }
    group.finish();
}

/// The bench `name`: one scorer on `grid` fed `scored` a sample an iteration, its scores taken
/// at the end of the feed and the feed started again with a new scorer.
fn one_scorer(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    grid: &Grid,
    scored: &[(f64, f64, f64, Region)],
    t_s: f64,
) {
    let grid = black_box(grid);
    let mut scorer = Scorer::new(grid, t_s);
    let mut k = 0;
    group.bench_function(name, |b| {
        b.iter(|| {
            if k == scored.len() {
                black_box(scorer.scores());
                (scorer, k) = (Scorer::new(grid, t_s), 0);
            }
            let (t, f_hat, bound, region) = scored[k];
            k += 1;
            scorer.update(t, f_hat, bound, region);
        });
    });
}

criterion_group! {
    name = benches;
    config = common::config();
    targets = scoring
}
criterion_main!(benches);
