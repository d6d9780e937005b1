//! How far the reduced plant's derivative as [`eha_plant::ReducedCoefficients`] computes it
//! (the force times `1/M`) moves a campaign's trajectories from the derivative as it was
//! written before (the force divided by `M`): the largest difference of the rod's position
//! and velocity over every sample of each run, same RK4 and event code.
//!
//! `cargo run --release -p eha-campaign --example reduced_rounding -- CAMPAIGN.toml [runs
//! [substeps]]` (defaults: 100 runs, the campaign's substeps). The campaign must have
//! `simulation.plant = "reduced"`.

use std::path::Path;

use eha_campaign::Campaign;
use eha_plant::{AeroLoad, ClosedLoop, Effect, Integrator, Plant, ReducedPlant, ReducedState};
use rayon::prelude::*;

/// The reduced plant's derivative with the force divided by `M`, as it was.
#[derive(Clone, Copy)]
struct Divided(ReducedPlant);

impl Plant<2> for Divided {
    fn derivative(&self, z: &ReducedState, x_r: f64, effect: &Effect) -> ReducedState {
        if effect.locked {
            return ReducedState::zeros();
        }
        let (p, (x, v)) = (&self.0, (z[0], z[1]));
        let c = p.c + (effect.friction - 1.0) * p.params.f_v;
        let force = p.k * (x_r - x) - c * v - p.load.force(x, v) - effect.load;
        ReducedState::new(v, force / p.params.m)
    }

    fn half_stroke(&self) -> f64 {
        self.0.half_stroke()
    }

    fn stiction(&self, z: &ReducedState) -> f64 {
        let load: &AeroLoad = &self.0.load;
        load.stiction(z[0]) / self.0.params.m
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .ok_or("usage: reduced_rounding CAMPAIGN.toml [runs [substeps]]")?;
    let runs: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let campaign = Campaign::load(Path::new(path))?;
    let substeps = match args.get(2) {
        Some(n) => n.parse()?,
        None => match campaign.scenario(0).integrator {
            Integrator::Rk4 { substeps } => substeps,
            Integrator::Lawson { .. } => return Err("the reduced plant takes RK4".into()),
        },
    };
    let worst: Vec<(u64, f64, f64)> = (0..runs)
        .into_par_iter()
        .map(|id| {
            let s = campaign.scenario(id);
            let plant = ReducedPlant::new(s.params, s.load);
            let mut new = ClosedLoop::new(plant, s.command, s.prefilter, s.fault, s.t_s, substeps);
            let old = Divided(plant);
            let mut old = ClosedLoop::new(old, s.command, s.prefilter, s.fault, s.t_s, substeps);
            let (mut dx, mut dv) = (0.0f64, 0.0f64);
            for _ in 1..s.samples() {
                if new.advance().is_err() | old.advance().is_err() {
                    break;
                }
                dx = dx.max((new.position() - old.position()).abs());
                dv = dv.max((new.velocity() - old.velocity()).abs());
            }
            (id, dx, dv)
        })
        .collect();
    let (id, dx, _) = worst
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or("no run")?;
    let dv = worst.iter().map(|w| w.2).fold(0.0, f64::max);
    let moved = worst.iter().filter(|w| w.1 > 0.0).count();
    println!(
        "{runs} runs of {path}, RK4 at {substeps}: force times 1/M against divided by M: \
         worst max|dx| {dx:.3e} m (run {id}), worst max|dv| {dv:.3e} m/s; {moved} runs moved"
    );
    Ok(())
}
