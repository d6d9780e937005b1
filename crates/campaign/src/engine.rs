//! Running a campaign's runs in parallel, in chunks, in run-id order.
//!
//! Each run is a pure function of its scenario, and its scenario of (seed, run id), so the
//! results do not depend on the thread count: rayon spreads a chunk's runs over the threads
//! and collects them back in run-id order before the chunk is handed on, to a sink on a
//! thread of its own, so that writing one chunk overlaps running the next.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};

use eha_sim::{BATCH, Detectors, Outcome, Scenario, run_batch};
use rayon::prelude::*;

use crate::Campaign;

/// One finished run: its id, what was simulated and what came of it.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRecord {
    pub run_id: u64,
    pub scenario: Scenario,
    pub outcome: Outcome,
}

/// Run `ids` of `campaign`, `chunk` runs at a time, handing each chunk (in run-id order) to
/// `sink`. The sink works on a thread of its own while the next chunk runs, so writing
/// results does not leave the cores idle. Stops at the first error of `sink`: the chunk
/// running then is dropped and no further run starts; chunks already handed on stay handed
/// on.
pub fn execute<E: Send>(
    campaign: &Campaign,
    detectors: &Detectors,
    ids: Range<u64>,
    chunk: u64,
    mut sink: impl FnMut(&[RunRecord]) -> Result<(), E> + Send,
) -> Result<(), E> {
    let chunk = chunk.max(1);
    // One chunk waits while the sink has another: memory stays at about three chunks.
    let (to_sink, from_runs) = std::sync::mpsc::sync_channel::<Vec<RunRecord>>(1);
    let failed = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let writer = scope.spawn(|| {
            for records in from_runs {
                if let Err(e) = sink(&records) {
                    failed.store(true, Ordering::SeqCst);
                    return Err(e);
                }
            }
            Ok(())
        });
        let mut start = ids.start;
        while start < ids.end && !failed.load(Ordering::SeqCst) {
            let end = (start + chunk).min(ids.end);
            let ids: Vec<u64> = (start..end).collect();
            // Batches of runs share SIMD lanes (`eha_sim::run_batch`, equal to `run` bit for
            // bit); rayon spreads the batches over the threads and keeps their order.
            let records: Vec<RunRecord> = ids
                .par_chunks(BATCH)
                .flat_map_iter(|batch| {
                    let scenarios: Vec<Scenario> =
                        batch.iter().map(|&id| campaign.scenario(id)).collect();
                    let outcomes = run_batch(&scenarios, detectors, &campaign.grid);
                    batch.iter().zip(scenarios).zip(outcomes).map(
                        |((&run_id, scenario), outcome)| RunRecord {
                            run_id,
                            scenario,
                            outcome,
                        },
                    )
                })
                .collect();
            if to_sink.send(records).is_err() {
                break; // the sink failed; its error is returned below
            }
            start = end;
        }
        drop(to_sink);
        writer
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const SMALL: &str = r#"
        name = "small"
        seed = 42
        runs = 12
        duration_s = 3.0
        [simulation]
        plant = "reduced"
        [load]
        f_0 = { dist = "uniform", min = 0.0, max = 60.0 }
        [sensor]
        sigma_y = { dist = "log_uniform", min = 1e-6, max = 1e-4 }
        [fault]
        onset_s = { dist = "uniform", min = 0.5, max = 2.0 }
        duration_s = 0.5
        [fault.mix]
        none = 1.0
        jam = 1.0
        force = 1.0
        [decision]
        gammas = [1.0, 2.0]
        confirmations = [1, 5]
    "#;

    fn collect(threads: usize, chunk: u64) -> Vec<RunRecord> {
        let campaign = Campaign::parse(SMALL, Path::new("small.toml")).unwrap();
        let detectors = campaign.detectors().unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut all = Vec::new();
        pool.install(|| {
            execute(&campaign, &detectors, 0..campaign.runs, chunk, |c| {
                all.extend_from_slice(c);
                Ok::<(), ()>(())
            })
        })
        .unwrap();
        all
    }

    #[test]
    fn results_do_not_depend_on_thread_count_or_chunking() {
        let one = collect(1, 5);
        let many = collect(4, 3);
        assert_eq!(one.len(), 12);
        assert_eq!(one, many);
        assert!(
            one.windows(2).all(|w| w[0].run_id + 1 == w[1].run_id),
            "in run-id order"
        );
        let faults = one.iter().filter(|r| r.scenario.fault.is_some()).count();
        assert!(
            faults > 0 && faults < 12,
            "a mix of fault and fault-free runs: {faults}"
        );
    }

    #[test]
    fn a_failing_sink_stops_the_campaign() {
        let campaign = Campaign::parse(SMALL, Path::new("small.toml")).unwrap();
        let detectors = campaign.detectors().unwrap();
        let mut chunks = 0;
        let res = execute(&campaign, &detectors, 0..12, 4, |_| {
            chunks += 1;
            if chunks == 2 {
                Err("disk full")
            } else {
                Ok(())
            }
        });
        assert_eq!(res, Err("disk full"));
        assert_eq!(chunks, 2, "no chunk after the failure");
    }
}
