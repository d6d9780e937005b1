//! Campaign throughput: a fixed batch of the first runs of `campaigns/bench.toml` through
//! `eha_campaign::execute` on rayon's global pool (one thread per core unless
//! `RAYON_NUM_THREADS` says otherwise). Throughput is in runs, so criterion's `elem/s` is
//! runs per second. Scenario sampling and the runs are timed; writing Parquet and the summary
//! are not.

mod common;

use std::convert::Infallible;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use common::Profile;
use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use eha_campaign::{Campaign, execute};

/// Runs per iteration: four batches of SIMD lanes (`eha_sim::BATCH` = 32), enough for rayon
/// to keep both cores busy to the end.
const BATCH: u64 = 128;

fn campaign(c: &mut Criterion) {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/campaigns/bench.toml"));
    let campaign = Campaign::load(path).unwrap_or_else(|e| panic!("{e}"));
    let detectors = campaign.detectors().expect("the campaign's detectors");
    let mut group = c.benchmark_group("campaign");
    // One iteration takes a quarter of a second or more: every sample times the same number of
    // whole batches, and the full profile takes 20 samples (of about 3 batches) instead of 100,
    // which would need a minute or more.
    group.sampling_mode(SamplingMode::Flat);
    match Profile::current() {
        Profile::Full => group
            .sample_size(20)
            .measurement_time(Duration::from_secs(15)),
        Profile::Short => group.measurement_time(Duration::from_secs(3)),
    };
    group.throughput(Throughput::Elements(BATCH));
    group.bench_function(format!("bench_toml_{BATCH}_runs"), |b| {
        b.iter(|| {
            execute(&campaign, &detectors, 0..BATCH, BATCH, |records| {
                black_box(records);
                Ok::<(), Infallible>(())
            })
        })
    });
    group.finish();
}

criterion_group! {
    name = campaigns;
    config = common::config();
    targets = campaign
}
criterion_main!(campaigns);
