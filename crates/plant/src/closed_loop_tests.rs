use super::*;
use crate::fault::FaultKind;
use crate::model::{FullPlant, ReducedPlant};
use crate::params::{AeroLoad, Params};

const T_S: f64 = 1e-3;

/// A command that holds `amplitude` for the whole test.
fn hold(amplitude: f64) -> SquareWave {
    SquareWave {
        amplitude,
        period: 1e9,
    }
}

fn run_for<P: Plant<N>, const N: usize>(sim: &mut ClosedLoop<P, N>, seconds: f64) {
    let n = (seconds / T_S).round() as usize;
    for _ in 0..n {
        sim.advance().expect("stable run");
    }
}

fn constant_load() -> AeroLoad {
    AeroLoad {
        k_aero: 0.0,
        ..AeroLoad::default()
    }
}

#[test]
fn reduced_plant_has_static_gain_one() {
    let plant = ReducedPlant::new(Params::default(), AeroLoad::NONE);
    let mut sim = ClosedLoop::new(plant, hold(0.15), Prefilter::default(), None, T_S, 4);
    // The prefilter (0.3 s) and the slow pole (0.1 s) have both decayed below 1e-14 by 10 s.
    run_for(&mut sim, 10.0);
    assert!(
        (sim.position() - 0.15).abs() < 1e-10,
        "x = {}",
        sim.position()
    );
    assert!((sim.reference() - 0.15).abs() < 1e-6);
}

#[test]
fn reduced_plant_offset_under_constant_load_is_f0_over_k() {
    let load = constant_load();
    let plant = ReducedPlant::new(Params::default(), load);
    let mut sim = ClosedLoop::new(plant, hold(0.1), Prefilter::default(), None, T_S, 4);
    run_for(&mut sim, 10.0);
    let expected = 0.1 - load.f_0 / plant.k;
    assert!(
        (sim.position() - expected).abs() < 1e-10,
        "x = {}",
        sim.position()
    );
}

#[test]
fn full_plant_steady_state_agrees_with_the_reduced_model() {
    let params = Params::default();
    let load = constant_load();
    let mut full = ClosedLoop::new(
        FullPlant::new(params, load),
        hold(0.1),
        Prefilter::default(),
        None,
        T_S,
        4,
    );
    let mut reduced = ClosedLoop::new(
        ReducedPlant::new(params, load),
        hold(0.1),
        Prefilter::default(),
        None,
        T_S,
        4,
    );
    run_for(&mut full, 10.0);
    run_for(&mut reduced, 10.0);
    // The steady offset is -F_0/k in both (9.4e-5 m); they must agree far below it.
    assert!((full.position() - reduced.position()).abs() < 1e-9);
    // And the full plant carries the load in its chambers: S p = F_0.
    let p = full.pressure().unwrap();
    assert!(
        (params.s * p - load.f_0).abs() < 1e-6 * load.f_0,
        "S p = {}",
        params.s * p
    );
}

fn paper_jam() -> Fault {
    Fault {
        kind: FaultKind::Jam {
            position: None,
            vibration: 0.0,
        },
        onset: 2.0,
        duration: 1.0,
    }
}

#[test]
fn jam_holds_the_rod_while_pressure_builds_and_release_frees_it() {
    let plant = FullPlant::new(Params::default(), AeroLoad::default());
    // Command high until 2.5 s, then 0; jam from 2 s to 3 s: pushing back to 0 while locked.
    let command = SquareWave {
        amplitude: 0.2,
        period: 5.0,
    };
    let mut sim = ClosedLoop::new(
        plant,
        command,
        Prefilter::default(),
        Some(paper_jam()),
        T_S,
        4,
    );
    run_for(&mut sim, 2.0);
    assert!(sim.jammed(), "jam engages at its onset sample");
    let x_j = sim.position();
    assert!((x_j - 0.2).abs() < 1e-3);
    assert_eq!(
        sim.phase(),
        Phase::Engaged {
            since: 2.0,
            at: x_j
        }
    );
    let p_at_lock = sim.pressure().unwrap();
    run_for(&mut sim, 0.9);
    assert_eq!(sim.position(), x_j, "x held exactly");
    assert_eq!(sim.velocity(), 0.0, "v = 0 while locked");
    let p_late = sim.pressure().unwrap();
    // The PD loop pushes towards x_r ~ 0: pressure builds in the retracting direction.
    assert!(
        p_late < p_at_lock - 1e6,
        "pressure builds: {p_at_lock} -> {p_late} Pa"
    );
    run_for(&mut sim, 0.1);
    assert!(!sim.jammed());
    assert!(matches!(sim.phase(), Phase::Released { .. }));
    run_for(&mut sim, 0.01);
    assert!(
        sim.velocity() < -1e-3,
        "released rod moves: v = {}",
        sim.velocity()
    );
    run_for(&mut sim, 1.5);
    assert!(
        sim.position().abs() < 1e-3,
        "rod returns to the command: {}",
        sim.position()
    );
}

#[test]
fn jam_at_a_position_engages_when_the_rod_gets_there() {
    let plant = ReducedPlant::new(Params::default(), AeroLoad::default());
    let fault = Fault {
        kind: FaultKind::Jam {
            position: Some(0.1),
            vibration: 0.0,
        },
        onset: 0.01,
        duration: 5.0,
    };
    let mut sim = ClosedLoop::new(plant, hold(0.2), Prefilter::default(), Some(fault), T_S, 4);
    run_for(&mut sim, 0.1);
    assert!(
        !sim.jammed(),
        "not there yet at 0.1 s: x = {}",
        sim.position()
    );
    run_for(&mut sim, 1.0);
    let Phase::Engaged { since, at } = sim.phase() else {
        panic!("{:?}", sim.phase())
    };
    assert_eq!(at, 0.1);
    assert!(since > 0.1 && since < 1.0);
    assert_eq!(sim.position(), 0.1);
}

#[test]
fn jam_position_never_reached_is_missed() {
    let plant = ReducedPlant::new(Params::default(), AeroLoad::default());
    let fault = Fault {
        kind: FaultKind::Jam {
            position: Some(-0.1),
            vibration: 0.0,
        },
        onset: 0.5,
        duration: 1.0,
    };
    let mut sim = ClosedLoop::new(plant, hold(0.2), Prefilter::default(), Some(fault), T_S, 4);
    run_for(&mut sim, 2.0);
    assert_eq!(sim.phase(), Phase::Missed);
}

#[test]
fn friction_and_force_faults_act_only_in_their_window() {
    let params = Params::default();
    let fault = Fault {
        kind: FaultKind::Force { force: 500.0 },
        onset: 10.0,
        duration: 4.0,
    };
    let plant = ReducedPlant::new(params, AeroLoad::NONE);
    let mut sim = ClosedLoop::new(plant, hold(0.1), Prefilter::default(), Some(fault), T_S, 4);
    run_for(&mut sim, 9.999);
    assert!(!sim.fault_active());
    assert!((sim.position() - 0.1).abs() < 1e-12);
    run_for(&mut sim, 0.001);
    assert!(sim.fault_active(), "engaged at its onset sample");
    run_for(&mut sim, 3.9);
    // An extra load of 500 N deflects the loop by 500 / k.
    assert!((sim.position() - (0.1 - 500.0 / plant.k)).abs() < 1e-9);
    run_for(&mut sim, 0.1);
    assert!(!sim.fault_active());
    run_for(&mut sim, 4.0);
    assert!((sim.position() - 0.1).abs() < 1e-12);

    // Friction changes nothing at rest and slows the response in motion.
    let friction = Fault {
        kind: FaultKind::Friction { multiplier: 50.0 },
        onset: 0.0,
        duration: 9.0,
    };
    let step = SquareWave {
        amplitude: 0.1,
        period: 2.0,
    };
    let mut healthy = ClosedLoop::new(plant, step, Prefilter::default(), None, T_S, 4);
    let mut slowed = ClosedLoop::new(plant, step, Prefilter::default(), Some(friction), T_S, 4);
    run_for(&mut healthy, 0.3);
    run_for(&mut slowed, 0.3);
    assert!(slowed.position() < healthy.position() - 1e-3);
}

#[test]
fn unstable_physics_is_reported_as_divergence() {
    // A physically sized rotor with no leakage: the paper's gains make eq. 16 unstable.
    let params = Params {
        j: 1e-3,
        k_l: 0.0,
        ..Params::default()
    };
    let plant = FullPlant::new(params, AeroLoad::default());
    let mut sim = ClosedLoop::new(
        plant,
        SquareWave::default(),
        Prefilter::default(),
        None,
        T_S,
        4,
    );
    let err = (0..40_000)
        .find_map(|_| sim.advance().err())
        .expect("must diverge");
    assert!(err.t > 0.0 && err.t < 40.0);
    let text = err.to_string();
    assert!(text.contains("diverged at t ="), "{text}");
}

/// The substep count that meets issue 2's accuracy requirement on every reference run
/// (`examples/convergence.rs`).
const ACCURATE_SUBSTEPS: u32 = 12;

/// Max errors of `run` at `substeps` against 128 substeps, over 40 s.
fn errors_against_128(run: &crate::LaneRun, substeps: u32) -> crate::reference_runs::Errors {
    use crate::reference_runs::{errors, trajectory};
    let coarse = trajectory(run, T_S, substeps, 40_000).expect("stable");
    let fine = trajectory(run, T_S, 128, 40_000).expect("stable");
    errors(&coarse, &fine)
}

/// Issue 2's accuracy requirement: on the paper's run (no vibration: it only touches the
/// measurement) the rod position at every sample is within 1e-8 m, and the pressure within
/// 1e-4 of its peak, of the same scheme at 128 substeps; at 4 substeps, the fewest that meet
/// it on this run (measured 8.4e-9 m and 1.8e-5, no margin to speak of on the position), and
/// at [`ACCURATE_SUBSTEPS`] (9.4e-10 m and 4.7e-7). The campaigns' RK4 runs take 16
/// ([`crate::Integrator::RK4`]).
#[test]
fn integrator_converges_on_the_paper_run() {
    let paper = crate::reference_runs::paper();
    for substeps in [4, ACCURATE_SUBSTEPS] {
        let e = errors_against_128(&paper, substeps);
        eprintln!(
            "{substeps} substeps: max |dx| = {:.3e} m, max |dp| / peak = {:.3e}",
            e.dx, e.dp
        );
        assert!(e.meet_tolerances(), "{substeps} substeps: {e:?}");
    }
}

/// Issue 2's accuracy requirement on the 9 bench-like reference runs at
/// [`ACCURATE_SUBSTEPS`]. Measured worst: 1.6e-9 m (jam at the moving rod's position, just
/// after its release) and 8.5e-5 of the peak pressure (the same run, 1 ms after the lock);
/// 6 and 8 substeps miss the pressure tolerance on several runs.
#[test]
fn reference_runs_meet_the_tolerances_at_the_accurate_substeps() {
    use crate::reference_runs::bench_like_runs;
    let runs = bench_like_runs();
    assert_eq!(runs.len(), 11);
    // At the fewest substeps that meet it, and at the campaigns' default of 16 (measured
    // worst 1.3e-9 m and 2.9e-5, a margin of 3.4 on the pressure).
    for substeps in [ACCURATE_SUBSTEPS, 16] {
        for named in &runs[1..] {
            let e = errors_against_128(&named.run, substeps);
            eprintln!(
                "{}, {substeps} substeps: max |dx| = {:.3e} m, max |dp| / peak = {:.3e}",
                named.name, e.dx, e.dp
            );
            assert!(
                e.meet_tolerances(),
                "{}, {substeps} substeps: {e:?}",
                named.name
            );
            if substeps == 16 {
                assert!(
                    e.dp < 0.5e-4,
                    "{}: margin at 16 substeps: {e:?}",
                    named.name
                );
            }
        }
    }
    // And the requirement is not met for free: 8 substeps miss it on the stiffest run.
    assert!(!errors_against_128(&runs[1].run, 8).meet_tolerances());
}

/// The folded derivative (one division, fused multiply-adds) is eq. 16 as printed up to
/// rounding, on every reference run at 4 substeps (coarse steps, where rounding differences
/// would grow most): the folding leaves the integrator's accuracy where it was.
#[test]
fn folded_derivative_is_eq16_to_rounding() {
    use crate::reference_runs::{Eq16Plant, bench_like_runs};
    for named in bench_like_runs() {
        let r = &named.run;
        let mut folded = ClosedLoop::new(r.plant, r.command, r.prefilter, r.fault, T_S, 4);
        let eq16 = Eq16Plant::from(&r.plant);
        let mut printed = ClosedLoop::new(eq16, r.command, r.prefilter, r.fault, T_S, 4);
        let (mut dx_max, mut dp_max, mut p_peak) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..40_000 {
            folded.advance().unwrap();
            printed.advance().unwrap();
            dx_max = dx_max.max((folded.position() - printed.position()).abs());
            let (pf, pp) = (folded.pressure().unwrap(), printed.pressure().unwrap());
            dp_max = dp_max.max((pf - pp).abs());
            p_peak = p_peak.max(pp.abs());
            // The same events at the same times (a lock position may differ by rounding).
            let times = |phase: Phase| match phase {
                Phase::Engaged { since, .. } => (1, since, 0.0),
                Phase::Released { since, at } => (2, since, at),
                Phase::Pending => (0, 0.0, 0.0),
                Phase::Missed => (3, 0.0, 0.0),
            };
            assert_eq!(
                times(folded.phase()),
                times(printed.phase()),
                "{}",
                named.name
            );
        }
        // Measured: at most 3e-17 m and 1.4e-14 of the peak pressure, except where a rod
        // nearly at rest comes to rest under the load: the instant `v` reaches zero is then
        // ill-conditioned (on `friction x5` near 10 s the two plants' rounding of a `v` of
        // ~1e-16 m/s moves it), 4.7e-11 of the peak.
        assert!(dx_max < 1e-15, "{}: max |dx| = {dx_max:e} m", named.name);
        assert!(
            dp_max < 2e-10 * p_peak,
            "{}: max |dp| = {dp_max:e} Pa of peak {p_peak:e} Pa",
            named.name
        );
    }
}

/// Onset and release happen at their own times, inside a substep, whatever the substep
/// count; a jam at a position engages at the located instant, the same on every grid.
#[test]
fn events_happen_at_their_own_times() {
    use crate::reference_runs::bench_like_runs;
    let runs = bench_like_runs();
    let end_phase = |run: &crate::LaneRun, fault: Fault, substeps: u32, seconds: f64| {
        let mut sim = ClosedLoop::new(
            run.plant,
            run.command,
            run.prefilter,
            Some(fault),
            T_S,
            substeps,
        );
        run_for(&mut sim, seconds);
        sim.phase()
    };
    // A force 1e-7 s after a step boundary, released 3e-7 s after one.
    let force = Fault {
        kind: FaultKind::Force { force: 800.0 },
        onset: 7.5000001,
        duration: 1.0000003,
    };
    // A jam at the moving rod's position, engaged and released inside one substep.
    let short_jam = Fault {
        kind: FaultKind::Jam {
            position: None,
            vibration: 0.0,
        },
        onset: 2.50031,
        duration: 0.00011,
    };
    for substeps in [4, 7, 12] {
        assert_eq!(
            end_phase(&runs[4].run, force, substeps, 9.0),
            Phase::Released {
                since: force.onset,
                at: force.release()
            }
        );
        assert_eq!(
            end_phase(&runs[1].run, short_jam, substeps, 3.0),
            Phase::Released {
                since: short_jam.onset,
                at: short_jam.release()
            }
        );
    }
    // Jams at a position, reached moving out and moving in, onsets on and off the grids.
    let located = |named: &crate::reference_runs::NamedRun, onset_shift: f64, substeps| {
        let mut fault = named.run.fault.unwrap();
        fault.onset += onset_shift;
        let Phase::Released { since, .. } = end_phase(&named.run, fault, substeps, 40.0) else {
            panic!("{}: the jam engages and is released", named.name)
        };
        since
    };
    for (named, shift) in [(&runs[6], 0.0), (&runs[7], 0.0), (&runs[6], 0.31e-4)] {
        let reference = located(named, shift, 128);
        for substeps in [4, 7, 12] {
            let since = located(named, shift, substeps);
            // The grid's step is 2.5e-4 s at 4 substeps; measured: within 5e-13 s.
            assert!(
                (since - reference).abs() < 1e-10,
                "{}: engaged at {since} s with {substeps} substeps, {reference} s with 128",
                named.name
            );
        }
    }
}

/// Where the load holds a resting rod (its direction-dependent part outweighing the other
/// forces), the rod sticks: `v = 0` held until the load no longer holds it. Without that,
/// the exact sign chatters inside every step and each fixed-step scheme creeps by an amount
/// linear in its step: on this run RK4 at 16, 32 and 64 substeps were 2.3e-8, 1.3e-8 and
/// 4.3e-9 m from RK4 at 128, itself not converged. With it 16 and 128 agree to 2.4e-10 m.
#[test]
fn a_rod_the_load_holds_sticks_and_the_steps_converge() {
    use crate::reference_runs::bench_like_runs;
    let runs = bench_like_runs();
    let held = runs
        .iter()
        .find(|r| r.name.starts_with("force 665 N"))
        .expect("the run");
    let r = &held.run;
    let new = |substeps| ClosedLoop::new(r.plant, r.command, r.prefilter, r.fault, T_S, substeps);
    let (mut coarse, mut fine) = (new(16), new(128));
    let (mut stuck_samples, mut dx_max) = (0, 0.0f64);
    for _ in 0..27_000 {
        coarse.advance().unwrap();
        fine.advance().unwrap();
        if fine.stuck() {
            stuck_samples += 1;
            assert_eq!(fine.velocity(), 0.0);
            // Stuck where the load can hold the rod: on the braking side of neutral.
            assert!(fine.position() > 0.0);
        }
        dx_max = dx_max.max((coarse.position() - fine.position()).abs());
    }
    // Measured: stuck for 1 613 samples (from 23.4 s to the command edge at 25 s), and
    // 2.4e-10 m.
    assert!(stuck_samples > 1000, "stuck for {stuck_samples} samples");
    assert!(dx_max < 1e-9, "max |dx| = {dx_max:e} m");
}

/// The run with a realistic hinge load (`reference_runs::hinge_release`): the rod
/// rests under the load and is let go at an instant inside a substep (5.074 s), is jammed and
/// released from rest (9.93-16.27 s), and turns where the load helps it (`x < 0`) at each
/// rising command edge. Against 512 substeps, over its 40 s, the errors fall with RK4's order
/// as the substeps double, by at least 8 times per halving (measured 12-14: order 3.6-3.8),
/// and 16 substeps meet the tolerances with a margin of 4 at least (measured 6.4e-10 m and
/// 2.3e-7 of the peak pressure). With `sgn(0) = 0` at a departure's first stage and the
/// turns stepped through, the falls were 2-3 times (orders 1-1.5) and 16 substeps were
/// 1.1e-6 m and 4.4e-4 off.
#[test]
fn the_hinge_load_run_converges_with_the_schemes_order() {
    use crate::reference_runs::{errors, hinge_release, trajectory};
    let run = hinge_release();
    let samples = 40_000;
    // The run does what the test is about: rest, and a release from rest inside a sample.
    let mut sim = ClosedLoop::new(run.plant, run.command, run.prefilter, run.fault, T_S, 16);
    let (mut rested, mut released_at) = (false, None);
    for k in 0..6_000 {
        sim.advance().unwrap();
        rested |= sim.stuck();
        if rested && !sim.stuck() && released_at.is_none() {
            released_at = Some(k);
        }
    }
    assert!(
        rested,
        "the load holds the rod at rest after the falling edge at 5 s"
    );
    assert!(
        released_at.is_some_and(|k| (5_050..5_100).contains(&k)),
        "and lets it go at 5.07 s: {released_at:?}"
    );
    let fine = trajectory(&run, T_S, 512, samples).unwrap();
    let errs: Vec<_> = [16, 32, 64]
        .iter()
        .map(|&n| errors(&trajectory(&run, T_S, n, samples).unwrap(), &fine))
        .collect();
    for pair in errs.windows(2) {
        let (coarse, finer) = (pair[0], pair[1]);
        assert!(
            coarse.dx > 8.0 * finer.dx && coarse.dp > 8.0 * finer.dp,
            "not RK4's order: {coarse:?} then {finer:?}"
        );
    }
    // Large enough that the falls are not rounding (that is near 1e-13 m here).
    assert!(errs[1].dx > 1e-11, "{:?}", errs[1]);
    let e = errs[0];
    assert!(e.dx < 0.25e-8 && e.dp < 0.25e-4, "16 substeps: {e:?}");
}
