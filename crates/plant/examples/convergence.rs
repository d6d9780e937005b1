//! Integrator error against the number of RK4 substeps per sample, on the paper's run and
//! the bench-like reference runs (`eha_plant::reference_runs`).
//!
//! `cargo run --release -p eha-plant --example convergence [substeps...]` (default 4 6 8 12 16)
//!
//! Every run at each substep count against 128 substeps, at every sample, as the issue's
//! accuracy requirement states it: rod position within 1e-8 m, pressure within 1e-4 of its
//! peak. Fault events happen at their own times at every substep count (`events.rs`), so the
//! comparison is of integration error alone. The last column is the time of the worst
//! position error.
//!
//! With `--no-switch` every run's `K_aero` is set to 0 (keeping `F_0`): the load's
//! `sgn(v)` switch, a discontinuity of `v'` at an instant the step grid does not follow, is
//! then gone, which shows how much of the position error it makes.
//!
//! With `--hinge` the runs include issue 14's run with a realistic hinge load
//! (`reference_runs::hinge_release`: the rod rests under the load, is let go inside a
//! substep, and turns where the load helps it), whose errors fall with RK4's order.

use eha_plant::reference_runs::{
    Errors, NamedRun, bench_like_runs, errors, hinge_release, trajectory,
};
use eha_plant::{AeroLoad, FullPlant};

const SAMPLES: usize = 40_000;
const T_S: f64 = 1e-3;
const REFERENCE: u32 = 128;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let no_switch = args.iter().any(|a| a == "--no-switch");
    let mut counts: Vec<u32> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(|s| s.parse().expect("substeps"))
        .collect();
    if counts.is_empty() {
        counts = vec![4, 6, 8, 12, 16];
    }
    let mut runs = bench_like_runs();
    if args.iter().any(|a| a == "--hinge") {
        runs.push(NamedRun {
            name: "hinge load (issue 14)",
            run: hinge_release(),
        });
    }
    if no_switch {
        for r in &mut runs {
            let load = AeroLoad {
                k_aero: 0.0,
                ..r.run.plant.load
            };
            r.run.plant = FullPlant::new(r.run.plant.params, load);
        }
        println!("K_aero = 0: no sgn(v) switch\n");
    }
    let fine: Vec<_> = runs
        .iter()
        .map(|r| trajectory(&r.run, T_S, REFERENCE, SAMPLES).expect("stable at 128 substeps"))
        .collect();
    for &n in &counts {
        println!("{n} substeps against {REFERENCE}");
        println!(
            "{:40} {:>11} {:>8} {:>12} {:>8}",
            "run", "max|dx| (m)", "at t (s)", "max|dp|/peak", "at t (s)"
        );
        let (mut worst_dx, mut worst_dp, mut all_meet) = (0.0f64, 0.0f64, true);
        for (named, fine) in runs.iter().zip(&fine) {
            let Ok(coarse) = trajectory(&named.run, T_S, n, SAMPLES) else {
                println!("{:40} diverges", named.name);
                all_meet = false;
                continue;
            };
            let e: Errors = errors(&coarse, fine);
            let time = |k: usize| (k + 1) as f64 * T_S;
            println!(
                "{:40} {:11.3e} {:8.3} {:12.3e} {:8.3}{}",
                named.name,
                e.dx,
                time(e.dx_at),
                e.dp,
                time(e.dp_at),
                if e.meet_tolerances() { "" } else { "  *" }
            );
            worst_dx = worst_dx.max(e.dx);
            worst_dp = worst_dp.max(e.dp);
            all_meet &= e.meet_tolerances();
        }
        println!(
            "worst: max|dx| = {worst_dx:.3e} m ({:.2} of 1e-8), max|dp|/peak = {worst_dp:.3e} \
             ({:.2} of 1e-4): {}\n",
            worst_dx / 1e-8,
            worst_dp / 1e-4,
            if all_meet { "meets both" } else { "* misses" }
        );
    }
}
