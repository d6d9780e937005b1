//! Integrator error against the number of RK4 substeps per sample, on the paper's run and
//! on the bench-like reference runs.
//!
//! `cargo run --release -p eha-plant --example convergence [substeps]` (the second table's
//! substeps, default 4)
//!
//! First tables: the paper's run (jam 20-30 s at the rod's position, no vibration: it only
//! touches the measurement) and the stiffest fault-free reference run at `n` substeps against
//! 128 substeps, at every sample, as the accuracy requirement states it (rod position
//! within 1e-8 m, pressure within 1e-4 of its peak). Second table: every reference run (`eha_plant::reference_runs`) at the 4
//! substeps campaigns use, against 128 substeps of the same derivative, and against 128
//! substeps of the derivative as eq. 16 prints it (five divisions, no fused multiply-adds:
//! the derivative before its coefficients were folded), which also checks the folding.

use eha_plant::reference_runs::{Eq16Plant, bench_like_runs, paper};
use eha_plant::{ClosedLoop, LaneRun, Plant};

const SAMPLES: u64 = 40_000;

fn sim<P: Plant<4>>(plant: P, run: &LaneRun, substeps: u32) -> ClosedLoop<P, 4> {
    ClosedLoop::new(plant, run.command, run.prefilter, run.fault, 1e-3, substeps)
}

fn old_plant(run: &LaneRun) -> Eq16Plant {
    Eq16Plant::from(&run.plant)
}

/// Max |dx| (m), the time it occurs (s) and max |dp| / peak |p| of `coarse` against `fine`.
fn compare<P: Plant<4>, Q: Plant<4>>(
    coarse: ClosedLoop<P, 4>,
    fine: ClosedLoop<Q, 4>,
) -> (f64, f64, f64) {
    try_compare(coarse, fine).expect("reference runs are stable at 4 substeps and more")
}

/// [`compare`], or `None` when `coarse` diverges (too few substeps for the fast pair).
fn try_compare<P: Plant<4>, Q: Plant<4>>(
    mut coarse: ClosedLoop<P, 4>,
    mut fine: ClosedLoop<Q, 4>,
) -> Option<(f64, f64, f64)> {
    let (mut dx_max, mut t_max, mut dp_max, mut p_peak) = (0.0f64, 0.0, 0.0f64, 0.0f64);
    for _ in 1..SAMPLES {
        coarse.advance().ok()?;
        fine.advance()
            .expect("reference runs are stable at 128 substeps");
        let dx = (coarse.position() - fine.position()).abs();
        if dx > dx_max {
            (dx_max, t_max) = (dx, coarse.time());
        }
        let (pc, pf) = (coarse.pressure().unwrap(), fine.pressure().unwrap());
        dp_max = dp_max.max((pc - pf).abs());
        p_peak = p_peak.max(pf.abs());
    }
    Some((dx_max, t_max, dp_max / p_peak))
}

fn main() {
    let runs = bench_like_runs();
    for (name, run) in [("the paper's run", paper()), (runs[1].name, runs[1].run)] {
        println!("{name}, against 128 substeps of the same derivative");
        println!("substeps  max|dx| (m)  at t (s)  max|dp|/peak");
        for n in [2, 3, 4, 5, 6, 8, 16, 32] {
            match try_compare(sim(run.plant, &run, n), sim(run.plant, &run, 128)) {
                Some((dx, t, dp)) => println!("{n:8}  {dx:11.3e}  {t:8.3}  {dp:12.3e}"),
                None => println!("{n:8}  diverges"),
            }
        }
        println!();
    }
    let n: u32 = std::env::args()
        .nth(1)
        .map_or(4, |s| s.parse().expect("substeps"));
    println!("reference runs at {n} substeps, against 128 substeps");
    println!(
        "{:40} {:>11} {:>8} {:>12}   {:>11} {:>12}   {:>11}",
        "run", "max|dx| (m)", "at t (s)", "max|dp|/peak", "vs eq. 16", "max|dp|/peak", "eq.16 at n"
    );
    let (mut worst_dx, mut worst_dp) = (0.0f64, 0.0f64);
    for named in bench_like_runs() {
        let r = &named.run;
        let (dx, t, dp) = compare(sim(r.plant, r, n), sim(r.plant, r, 128));
        let (dx_old, _, dp_old) = compare(sim(r.plant, r, n), sim(old_plant(r), r, 128));
        let (dx_before, _, _) = compare(sim(old_plant(r), r, n), sim(old_plant(r), r, 128));
        worst_dx = worst_dx.max(dx).max(dx_old);
        worst_dp = worst_dp.max(dp).max(dp_old);
        println!(
            "{:40} {dx:11.3e} {t:8.3} {dp:12.3e}   {dx_old:11.3e} {dp_old:12.3e}   {dx_before:11.3e}",
            named.name
        );
    }
    println!("worst: max|dx| = {worst_dx:.3e} m, max|dp|/peak = {worst_dp:.3e}");
}
