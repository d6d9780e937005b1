//! Integrator error on the paper's run against the number of RK4 substeps per sample.
//!
//! `cargo run --release -p eha-plant --example convergence`
//!
//! Each row compares the scheme at `n` substeps with the same scheme at 128 substeps over the
//! 40 s paper run (jam 20-30 s at the rod's position, no vibration: it only touches the
//! measurement), at every sample.

use eha_plant::{AeroLoad, ClosedLoop, Fault, FaultKind, FullPlant, Params, Prefilter, SquareWave};

fn main() {
    let fault = Fault {
        kind: FaultKind::Jam {
            position: None,
            vibration: 0.0,
        },
        onset: 20.0,
        duration: 10.0,
    };
    let plant = FullPlant::new(Params::default(), AeroLoad::default());
    let new = |substeps| {
        let cmd = SquareWave::default();
        ClosedLoop::new(
            plant,
            cmd,
            Prefilter::default(),
            Some(fault),
            1e-3,
            substeps,
        )
    };
    println!("substeps  max|dx| (m)  at t (s)  max|dp|/peak");
    for n in [2, 3, 4, 5, 6, 8, 16] {
        let (mut coarse, mut fine) = (new(n), new(128));
        let (mut dx_max, mut t_max, mut dp_max, mut p_peak) = (0.0f64, 0.0, 0.0f64, 0.0f64);
        for _ in 0..40_000 {
            coarse.advance().expect("paper run is stable");
            fine.advance().expect("paper run is stable");
            let dx = (coarse.position() - fine.position()).abs();
            if dx > dx_max {
                (dx_max, t_max) = (dx, coarse.time());
            }
            let (pc, pf) = (
                coarse.pressure().unwrap_or(0.0),
                fine.pressure().unwrap_or(0.0),
            );
            dp_max = dp_max.max((pc - pf).abs());
            p_peak = p_peak.max(pf.abs());
        }
        println!(
            "{n:8}  {dx_max:11.3e}  {t_max:8.3}  {:12.3e}",
            dp_max / p_peak
        );
    }
}
