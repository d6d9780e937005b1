//! The integrator's accuracy over a campaign's own runs, not only the eleven reference runs of
//! the plant's tests: each run's truth (the campaign's integrator, faults and events
//! included) against RK4 at 128 substeps, with the tolerances (rod position within
//! 1e-8 m, pressure within 1e-4 of its peak).
//!
//! `cargo run --release -p eha-campaign --example accuracy -- campaigns/bench.toml [runs [first
//! [rk4|lawson steps]]]` (default 100 runs from run 0 with the campaign's integrator).
//! Prints the worst errors, the run they come from, and how many runs use more than half of
//! a tolerance.

use std::path::Path;

use eha_campaign::Campaign;
use eha_plant::reference_runs::{Errors, errors, lawson_trajectory, trajectory};
use eha_plant::{FullPlant, Integrator, LaneRun, Plant};
use eha_sim::PlantKind;
use rayon::prelude::*;

const FINE_SUBSTEPS: u32 = 128;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .ok_or("usage: accuracy CAMPAIGN.toml [runs [first]]")?;
    let runs: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let first: u64 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let chosen = match (args.get(3).map(String::as_str), args.get(4)) {
        (None, _) => None,
        (Some("rk4"), Some(n)) => Some(Integrator::Rk4 {
            substeps: n.parse()?,
        }),
        (Some("lawson"), Some(n)) => Some(Integrator::Lawson { steps: n.parse()? }),
        _ => return Err("the integrator is `rk4 N` or `lawson N`".into()),
    };
    let campaign = Campaign::load(Path::new(path))?;
    let results: Vec<(u64, Errors, f64)> = (first..first + runs)
        .into_par_iter()
        .filter_map(|id| {
            let s = campaign.scenario(id);
            if s.plant != PlantKind::Full {
                return None;
            }
            let run = LaneRun {
                plant: FullPlant::new(s.params, s.load),
                command: s.command,
                prefilter: s.prefilter,
                fault: s.fault,
            };
            let samples = s.samples() as usize;
            let fine = trajectory(&run, s.t_s, FINE_SUBSTEPS, samples).ok()?;
            let coarse = match chosen.unwrap_or(s.integrator) {
                Integrator::Lawson { steps } => lawson_trajectory(&run, s.t_s, steps, samples),
                Integrator::Rk4 { substeps } => trajectory(&run, s.t_s, substeps, samples),
            }
            .ok()?;
            let reach = fine.x.iter().fold(0.0f64, |m, x| m.max(x.abs())) / run.plant.half_stroke();
            Some((id, errors(&coarse, &fine), reach))
        })
        .collect();
    let worst_dx = results.iter().max_by(|a, b| a.1.dx.total_cmp(&b.1.dx));
    let worst_dp = results.iter().max_by(|a, b| a.1.dp.total_cmp(&b.1.dp));
    let (Some(&(id_x, ex, _)), Some(&(id_p, ep, _))) = (worst_dx, worst_dp) else {
        return Err("no full-plant run that both integrators finish".into());
    };
    let over_half = |f: &dyn Fn(&Errors) -> bool| results.iter().filter(|(_, e, _)| f(e)).count();
    println!(
        "{} runs of {path} (ids {first}..{}), integrator {:?} against RK4 at {FINE_SUBSTEPS}",
        results.len(),
        first + runs,
        chosen.unwrap_or(campaign.scenario(first).integrator)
    );
    println!(
        "worst max|dx| = {:.3e} m (run {id_x}, sample {}), margin {:.1}",
        ex.dx,
        ex.dx_at,
        1e-8 / ex.dx
    );
    println!(
        "worst max|dp|/peak = {:.3e} (run {id_p}, sample {}), margin {:.1}",
        ep.dp,
        ep.dp_at,
        1e-4 / ep.dp
    );
    for (id, e, reach) in &results {
        if e.dx > 0.5e-8 || e.dp > 0.5e-4 {
            let s = campaign.scenario(*id);
            println!(
                "  run {id}: max|dx| {:.2e} m at sample {}, max|dp|/peak {:.2e} at sample {}; \
                 rod up to {reach:.3} of the half stroke; fault {:?}, command {:?}",
                e.dx, e.dx_at, e.dp, e.dp_at, s.fault, s.command
            );
        }
    }
    println!(
        "runs over half a tolerance: position {}, pressure {}; over a tolerance: {}",
        over_half(&|e| e.dx > 0.5e-8),
        over_half(&|e| e.dp > 0.5e-4),
        over_half(&|e| !e.meet_tolerances())
    );
    Ok(())
}
