//! Reference runs of the full plant shared by the tests, the convergence example and the
//! lane benchmarks: the paper's run and a hand-made set like `campaigns/bench.toml`'s runs
//! (parameters drawn by hand from its ranges, every fault kind, onsets while the rod moves
//! and while it rests), so that integrator accuracy and lane equality are checked where a
//! campaign goes. Also [`Eq16Plant`], the full plant's derivative as eq. 16 prints it, to
//! check [`FullPlant`]'s folded one against, and the accuracy requirement
//! ([`POSITION_TOLERANCE`], [`PRESSURE_TOLERANCE`]) with the [`trajectory`] and [`errors`]
//! that check it.

use crate::closed_loop::{ClosedLoop, Divergence};
use crate::command::{Prefilter, SquareWave};
use crate::fault::{Effect, Fault, FaultKind};
use crate::lanes::LaneRun;
use crate::model::{FullPlant, FullState, Plant};
use crate::params::{AeroLoad, Params};

/// The full plant's derivative term by term as paper eq. 16 (spec section 1) prints it, with
/// its five divisions and no fused multiply-adds: what [`FullPlant`] computed before its
/// coefficients were folded. Slower; for checks only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eq16Plant {
    pub params: Params,
    pub load: AeroLoad,
}

impl Plant<4> for Eq16Plant {
    #[inline(always)]
    fn derivative(&self, z: &FullState, x_r: f64, effect: &Effect) -> FullState {
        let p = &self.params;
        let (x, v, dp, w) = (z[0], z[1], z[2], z[3]);
        let u_m = p.k_p * (x_r - x) - p.k_d * v;
        let w_dot = (p.k_i / p.r * (u_m - p.k_emf * w) - p.k_dp * p.s * dp) / p.j;
        if effect.locked {
            let p_dot = (p.d * w - p.k_l * dp) * p.inverse_capacity(x);
            return FullState::new(0.0, 0.0, p_dot, w_dot);
        }
        let force = p.s * dp - effect.friction * p.f_v * v - self.load.force(x, v) - effect.load;
        let p_dot = (p.d * w - p.s * v - p.k_l * dp) * p.inverse_capacity(x);
        FullState::new(v, force / p.m, p_dot, w_dot)
    }

    fn pressure(&self, z: &FullState) -> Option<f64> {
        Some(z[2])
    }

    fn half_stroke(&self) -> f64 {
        0.5 * self.params.l
    }

    fn stiction(&self, z: &FullState) -> f64 {
        self.load.stiction(z[0]) / self.params.m
    }
}

impl From<&FullPlant> for Eq16Plant {
    fn from(plant: &FullPlant) -> Self {
        Self {
            params: plant.params,
            load: plant.load,
        }
    }
}

/// A named run.
#[derive(Clone, Copy, Debug)]
pub struct NamedRun {
    pub name: &'static str,
    pub run: LaneRun,
}

/// The paper's run (spec section 10) without the vibration, which only touches the
/// measurement: 40 s, jam at the rod's position at 20 s, released at 30 s.
pub fn paper() -> LaneRun {
    LaneRun {
        plant: FullPlant::new(Params::default(), AeroLoad::default()),
        command: SquareWave::default(),
        prefilter: Prefilter::default(),
        fault: Some(jam(None, 20.0, 10.0)),
    }
}

fn jam(position: Option<f64>, onset: f64, duration: f64) -> Fault {
    Fault {
        kind: FaultKind::Jam {
            position,
            vibration: 0.0,
        },
        onset,
        duration,
    }
}

/// One bench-like run: truth `(B, J, K_L, M, F_V)`, load `(K_aero, F_0)`, command
/// `(A, P_c)` and the fault.
#[allow(clippy::too_many_arguments)]
fn bench_like(
    (b, j, k_l, m, f_v): (f64, f64, f64, f64, f64),
    (k_aero, f_0): (f64, f64),
    (amplitude, period): (f64, f64),
    fault: Option<Fault>,
) -> LaneRun {
    let params = Params {
        b,
        j,
        k_l,
        m,
        f_v,
        ..Params::default()
    };
    let load = AeroLoad {
        k_aero,
        f_0,
        ..AeroLoad::default()
    };
    LaneRun {
        plant: FullPlant::new(params, load),
        command: SquareWave { amplitude, period },
        prefilter: Prefilter::default(),
        fault,
    }
}

/// Runs like `campaigns/bench.toml`'s, 40 s each, with the ranges' corners mixed in (the
/// stiffest `B = 1.4e9` and lightest `J`, the largest amplitude, friction and force).
pub fn bench_like_runs() -> Vec<NamedRun> {
    let friction = |multiplier, onset, duration| Fault {
        kind: FaultKind::Friction { multiplier },
        onset,
        duration,
    };
    let force = |force, onset, duration| Fault {
        kind: FaultKind::Force { force },
        onset,
        duration,
    };
    let run = |name, run| NamedRun { name, run };
    vec![
        run("paper", paper()),
        run(
            "no fault, stiff oil, light rotor",
            bench_like(
                (1.4e9, 0.8e-6, 0.8e-9, 90.0, 100.0),
                (5.0, 60.0),
                (0.2, 5.0),
                None,
            ),
        ),
        run(
            "friction x50 while moving",
            bench_like(
                (0.6e9, 1.25e-6, 1.2e-9, 110.0, 200.0),
                (2.0, -60.0),
                (0.2, 5.0),
                Some(friction(50.0, 5.02, 8.0)),
            ),
        ),
        run(
            "friction x5",
            bench_like(
                (1.17e9, 0.93e-6, 1.05e-9, 97.3, 131.0),
                (3.4, 12.5),
                (0.05, 20.0),
                Some(friction(5.0, 12.7, 3.3)),
            ),
        ),
        run(
            "force 2000 N",
            bench_like(
                (0.88e9, 1.1e-6, 0.91e-9, 104.2, 177.0),
                (4.6, -41.0),
                (0.15, 10.0),
                Some(force(2000.0, 17.3, 9.1)),
            ),
        ),
        run(
            "force 200 N at a command step",
            bench_like(
                (1.31e9, 0.85e-6, 1.15e-9, 92.8, 115.0),
                (2.7, 33.0),
                (0.1, 5.0),
                Some(force(200.0, 5.0, 2.0)),
            ),
        ),
        run(
            "jam at 0.15 m, reached moving out",
            bench_like(
                (1.02e9, 1.0e-6, 1.0e-9, 100.7, 150.0),
                (4.1, 7.0),
                (0.2, 10.0),
                Some(jam(Some(0.15), 10.0, 8.0)),
            ),
        ),
        run(
            "jam at 0.02 m, reached moving in",
            bench_like(
                (0.71e9, 1.19e-6, 0.83e-9, 108.1, 188.0),
                (2.2, -17.0),
                (0.05, 5.0),
                Some(jam(Some(0.02), 25.1, 4.0)),
            ),
        ),
        run(
            "jam at the rod's position while moving",
            bench_like(
                (1.23e9, 0.88e-6, 1.09e-9, 95.5, 163.0),
                (3.8, 52.0),
                (0.18, 20.0),
                Some(jam(None, 10.05, 6.0)),
            ),
        ),
        run(
            "jam at 0.15 m never reached",
            bench_like(
                (0.95e9, 1.05e-6, 0.97e-9, 101.9, 142.0),
                (3.0, -5.0),
                (0.1, 10.0),
                Some(jam(Some(0.15), 6.3, 9.0)),
            ),
        ),
        // Run 85 of `campaigns/bench.toml`, rounded: the force fault brings the rod to rest at
        // 0.146 m where the load holds it (from 23.4 s to the command edge at 25 s), the
        // sliding mode of the exact sign (`events::eventful_substep`).
        run(
            "force 665 N, the rod held at rest by the load",
            bench_like(
                (1.03e9, 0.928e-6, 0.947e-9, 97.5, 189.0),
                (3.69, -22.5),
                (0.148, 10.0),
                Some(force(665.4, 22.61, 4.57)),
            ),
        ),
    ]
}

/// Run 0 of `campaigns/bench.toml` with a realistic hinge load (issue 14: `k_aero` uniform
/// 1e4-5e4 N/m, `f_0` uniform +-2000 N): `K_aero` 33 257 N/m, `F_0` 392 N, `A` 0.118 m, a jam
/// at the rod's position from 9.93 s to 16.27 s. The rod comes to rest under the load at each
/// falling command edge (5, 25, 35 s) and the load lets it go again 74 ms later; the jam
/// releases it from rest too. Before the rod's departure from rest and its turns took the
/// load's sign of the motion's side (`events::eventful_substep`), RK4 at 16 substeps was
/// 1.1e-6 m off here.
pub fn hinge_release() -> LaneRun {
    bench_like(
        (
            1.122_844_779_731_228e9,
            8.249_360_720_850_294e-7,
            1.110_509_879_901_347_6e-9,
            95.003_083_689_730_05,
            118.032_317_893_100_04,
        ),
        (33_256.547_788_362_63, 391.743_660_168_498_54),
        (0.118_221_436_948_641_11, 10.0),
        Some(jam(None, 9.925_269_616_593_582, 6.342_784_878_246_885)),
    )
}

/// The accuracy requirement: rod position within this (m) of a converged solution at
/// every sample of a 40 s run...
pub const POSITION_TOLERANCE: f64 = 1e-8;
/// ... and pressure within this fraction of its peak.
pub const PRESSURE_TOLERANCE: f64 = 1e-4;

/// Rod position (m) and pressure (Pa) of a run at every sample from `t = T_s`.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub x: Vec<f64>,
    pub p: Vec<f64>,
}

/// `run` over `samples` samples of `t_s` with `substeps` RK4 steps per sample, or its
/// divergence.
pub fn trajectory(
    run: &LaneRun,
    t_s: f64,
    substeps: u32,
    samples: usize,
) -> Result<Trajectory, Divergence> {
    loop_trajectory(closed_loop(run, t_s, substeps), samples)
}

/// `run`'s closed loop at rest, sampled every `t_s` with `substeps` RK4 steps per sample.
fn closed_loop(run: &LaneRun, t_s: f64, substeps: u32) -> ClosedLoop<FullPlant, 4> {
    ClosedLoop::new(
        run.plant,
        run.command,
        run.prefilter,
        run.fault,
        t_s,
        substeps,
    )
}

/// [`trajectory`] with the rod position kept as a compensated sum
/// ([`ClosedLoop::with_compensated_position`]): the reference where a rod creeps at the edge of
/// rest.
pub fn compensated_trajectory(
    run: &LaneRun,
    t_s: f64,
    substeps: u32,
    samples: usize,
) -> Result<Trajectory, Divergence> {
    let sim = closed_loop(run, t_s, substeps).with_compensated_position();
    loop_trajectory(sim, samples)
}

/// The trajectory of a closed loop of any plant over `samples` samples from its current
/// state, or its divergence; `p` is empty for a plant without a pressure (the reduced one).
pub fn loop_trajectory<P: Plant<N>, const N: usize>(
    mut sim: ClosedLoop<P, N>,
    samples: usize,
) -> Result<Trajectory, Divergence> {
    let mut traj = Trajectory {
        x: Vec::with_capacity(samples),
        p: Vec::with_capacity(samples),
    };
    for _ in 0..samples {
        sim.advance()?;
        traj.x.push(sim.position());
        if let Some(p) = sim.pressure() {
            traj.p.push(p);
        }
    }
    Ok(traj)
}

/// [`trajectory`] with Lawson RK4 at `steps` per sample ([`crate::Integrator::Lawson`]), in
/// one lane of [`FullLanes`](crate::FullLanes).
pub fn lawson_trajectory(
    run: &LaneRun,
    t_s: f64,
    steps: u32,
    samples: usize,
) -> Result<Trajectory, Divergence> {
    let mut lanes = crate::FullLanes::<1>::new(
        std::slice::from_ref(run),
        t_s,
        crate::Integrator::Lawson { steps },
    );
    let mut traj = Trajectory {
        x: Vec::with_capacity(samples),
        p: Vec::with_capacity(samples),
    };
    for _ in 0..samples {
        lanes.advance();
        if let Some(d) = lanes.faults().diverged(0) {
            return Err(d);
        }
        traj.x.push(lanes.position(0));
        traj.p.push(lanes.pressure(0));
    }
    Ok(traj)
}

/// `run` under `integrator` over `samples` samples of `t_s`: its full plant, or with `reduced`
/// the reduced plant of the same parameters and load; or why not (a divergence, or Lawson RK4
/// on a plant it does not take).
pub fn integrated(
    run: &LaneRun,
    reduced: bool,
    integrator: crate::Integrator,
    t_s: f64,
    samples: usize,
) -> Result<Trajectory, String> {
    use crate::Integrator::{Lawson, Rk4};
    let diverged = |d: Divergence| d.to_string();
    let (p, c, f) = (run.prefilter, run.command, run.fault);
    match (reduced, integrator) {
        (false, Rk4 { substeps }) => {
            loop_trajectory(ClosedLoop::new(run.plant, c, p, f, t_s, substeps), samples)
                .map_err(diverged)
        }
        (false, Lawson { steps }) if run.plant.fits_lanes() => {
            lawson_trajectory(run, t_s, steps, samples).map_err(diverged)
        }
        (true, Rk4 { substeps }) => {
            let plant = crate::ReducedPlant::new(run.plant.params, run.plant.load);
            loop_trajectory(ClosedLoop::new(plant, c, p, f, t_s, substeps), samples)
                .map_err(diverged)
        }
        _ => Err(format!("{} does not take this run", integrator.name())),
    }
}

/// The largest errors of a trajectory against a reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Errors {
    /// Max |dx|, m, and the sample index where it occurs.
    pub dx: f64,
    pub dx_at: usize,
    /// Max |dp| over the reference's peak |p|, and the sample index where it occurs.
    pub dp: f64,
    pub dp_at: usize,
}

impl Errors {
    /// Both within the tolerances.
    pub fn meet_tolerances(&self) -> bool {
        self.dx < POSITION_TOLERANCE && self.dp < PRESSURE_TOLERANCE
    }
}

/// Max errors of `coarse` against `fine`, sample by sample.
pub fn errors(coarse: &Trajectory, fine: &Trajectory) -> Errors {
    let peak = fine.p.iter().fold(0.0f64, |m, p| m.max(p.abs()));
    let (mut e, mut dp_max) = (
        Errors {
            dx: 0.0,
            dx_at: 0,
            dp: 0.0,
            dp_at: 0,
        },
        0.0f64,
    );
    for k in 0..coarse.x.len().min(fine.x.len()) {
        let dx = (coarse.x[k] - fine.x[k]).abs();
        if dx > e.dx {
            (e.dx, e.dx_at) = (dx, k);
        }
    }
    for k in 0..coarse.p.len().min(fine.p.len()) {
        let dp = (coarse.p[k] - fine.p[k]).abs();
        if dp > dp_max {
            (dp_max, e.dp_at) = (dp, k);
        }
    }
    // No pressure (the reduced plant): no pressure error.
    e.dp = if peak > 0.0 { dp_max / peak } else { 0.0 };
    e
}
