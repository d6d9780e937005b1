//! The reduced plant's RK4 accuracy over a campaign's own runs, per substep count: each run's
//! rod position at every sample against RK4 at `FINE` substeps, with the position
//! tolerance (1e-8 m; the reduced plant has no pressure). The reference is shown converged
//! by its own distance to RK4 at `2 FINE`.
//!
//! `cargo run --release -p eha-campaign --example reduced_accuracy -- CAMPAIGN.toml [runs
//! [first [FINE [substeps...]]]]` (defaults: 100 runs from run 0, FINE = 256, substeps 1 2 4 8
//! 16). The campaign must have `simulation.plant = "reduced"`. Prints, per substep count, the
//! worst error over the runs, the run and sample it is at, its margin (tolerance / error), and
//! how many runs miss the tolerance or use more than half of it.

use std::path::Path;

use eha_campaign::Campaign;
use eha_plant::{ClosedLoop, ReducedPlant};
use eha_sim::{PlantKind, Scenario};
use rayon::prelude::*;

const TOLERANCE: f64 = 1e-8;

/// The rod's position at every sample, RK4 at `substeps`; `None` if the run diverges.
fn positions(s: &Scenario, substeps: u32) -> Option<Vec<f64>> {
    let plant = ReducedPlant::new(s.params, s.load);
    let mut sim = ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, substeps);
    let n = s.samples() as usize;
    let mut x = Vec::with_capacity(n);
    for k in 0..n {
        x.push(sim.position());
        if k + 1 < n {
            sim.advance().ok()?;
        }
    }
    Some(x)
}

/// One run's largest errors and their samples: the reference's own (against `2 FINE`), and
/// each substep count's.
struct RunErrors {
    id: u64,
    reference: (f64, usize),
    errors: Vec<(f64, usize)>,
}

/// Largest `|a - b|` and its sample.
fn worst(a: &[f64], b: &[f64]) -> (f64, usize) {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .enumerate()
        .fold((0.0, 0), |m, (k, d)| if d > m.0 { (d, k) } else { m })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .ok_or("usage: reduced_accuracy CAMPAIGN.toml [runs [first [FINE [substeps...]]]]")?;
    let runs: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let first: u64 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let fine: u32 = args.get(3).map_or(Ok(256), |s| s.parse())?;
    let counts: Vec<u32> = if args.len() > 4 {
        args[4..]
            .iter()
            .map(|s| s.parse())
            .collect::<Result<_, _>>()?
    } else {
        vec![1, 2, 4, 8, 16]
    };
    let campaign = Campaign::load(Path::new(path))?;
    if campaign.scenario(first).plant != PlantKind::Reduced {
        return Err("the campaign's plant is not the reduced one".into());
    }
    let results: Vec<RunErrors> = (first..first + runs)
        .into_par_iter()
        .filter_map(|id| {
            let s = campaign.scenario(id);
            let reference = positions(&s, fine)?;
            let finer = positions(&s, 2 * fine)?;
            let errors = counts
                .iter()
                .map(|&n| positions(&s, n).map_or((f64::INFINITY, 0), |x| worst(&x, &reference)))
                .collect();
            Some(RunErrors {
                id,
                reference: worst(&reference, &finer),
                errors,
            })
        })
        .collect();
    println!(
        "{} runs of {path} (ids {first}..{}) that do not diverge, RK4 against RK4 at {fine} \
         substeps",
        results.len(),
        first + runs
    );
    let RunErrors {
        id,
        reference: (e, k),
        ..
    } = results
        .iter()
        .max_by(|a, b| a.reference.0.total_cmp(&b.reference.0))
        .ok_or("no run")?;
    println!(
        "reference: RK4 at {fine} against {}: worst {e:.3e} m (run {id}, sample {k})",
        2 * fine
    );
    for (j, n) in counts.iter().enumerate() {
        let run = results
            .iter()
            .max_by(|a, b| a.errors[j].0.total_cmp(&b.errors[j].0))
            .ok_or("no run")?;
        let (id, (e, k)) = (run.id, run.errors[j]);
        let over = |tol: f64| results.iter().filter(|r| r.errors[j].0 > tol).count();
        println!(
            "substeps {n:>3}: worst max|dx| = {e:.3e} m (run {id}, sample {k}), margin {:.2}; \
             runs over the tolerance {}, over half of it {}",
            TOLERANCE / e,
            over(TOLERANCE),
            over(0.5 * TOLERANCE)
        );
    }
    Ok(())
}
