use super::*;
use crate::ClosedLoop;
use crate::fault::{FaultKind, Phase};
use crate::params::LoadForm;
use crate::reference_runs::bench_like_runs;

const T_S: f64 = 1e-3;

fn scalar(run: &LaneRun, substeps: u32) -> ClosedLoop<FullPlant, 4> {
    ClosedLoop::new(
        run.plant,
        run.command,
        run.prefilter,
        run.fault,
        T_S,
        substeps,
    )
}

/// The reference runs, runs with events off the substep grid, a diverging one (a physically
/// sized rotor without leakage, see `unstable_physics_is_reported_as_divergence`) and a short
/// jam in the middle of a step.
fn mixed_runs() -> Vec<LaneRun> {
    let mut runs: Vec<LaneRun> = bench_like_runs().into_iter().map(|r| r.run).collect();
    let unstable = Params {
        j: 1e-3,
        k_l: 0.0,
        ..Params::default()
    };
    runs.push(LaneRun {
        plant: FullPlant::new(unstable, AeroLoad::default()),
        ..runs[0]
    });
    // Events off every substep grid: a friction fault, a force starting 1e-7 s after a
    // boundary, a jam at a position watched from an onset inside a substep while the rod
    // moves and released inside one, and a jam at the rod's position engaged and released
    // inside the same substep.
    let friction = Fault {
        kind: FaultKind::Friction { multiplier: 20.0 },
        onset: 5.00013,
        duration: 0.77771,
    };
    runs.push(LaneRun {
        fault: Some(friction),
        ..runs[2]
    });
    let force = Fault {
        kind: FaultKind::Force { force: 800.0 },
        onset: 7.5000001,
        duration: 1.0000003,
    };
    runs.push(LaneRun {
        fault: Some(force),
        ..runs[4]
    });
    let jam = |position, onset, duration| Fault {
        kind: FaultKind::Jam {
            position,
            vibration: 0.0,
        },
        onset,
        duration,
    };
    runs.push(LaneRun {
        fault: Some(jam(Some(0.1), 10.03011, 0.51234)),
        ..runs[6]
    });
    runs.push(LaneRun {
        fault: Some(jam(None, 2.50031, 0.00011)),
        ..runs[1]
    });
    runs.push(LaneRun {
        prefilter: Prefilter { tau_r: 0.1 },
        fault: Some(Fault {
            kind: FaultKind::Jam {
                position: None,
                vibration: 0.0,
            },
            onset: 0.00025,
            duration: 0.5,
        }),
        ..runs[1]
    });
    runs
}

/// [`mixed_runs`] under loads of every kind, the paper's among them: each run's load by its
/// index, in turn the paper's, `alpha` 0.9, a smoothed sign (`v_s` = 5 mm/s) with `alpha`
/// 1.1, the restoring form curved (`K_aero` 300 N/m^1.2, `alpha` 1.2), the restoring form
/// with a stiff hinge (`K_aero` 5e4 N/m, `F_0` -500 N), and the paper's with a smoothed sign.
/// Every fault kind of [`mixed_runs`] meets several of them.
fn mixed_load_runs() -> Vec<LaneRun> {
    let mut runs = mixed_runs();
    for (i, run) in runs.iter_mut().enumerate() {
        let base = run.plant.load;
        let load = match i % 7 {
            0 => base,
            1 => AeroLoad { alpha: 0.9, ..base },
            2 => AeroLoad {
                alpha: 1.1,
                v_s: 5e-3,
                ..base
            },
            3 => AeroLoad {
                k_aero: 300.0,
                alpha: 1.2,
                form: LoadForm::Restoring,
                ..base
            },
            4 => AeroLoad {
                k_aero: 5e4,
                f_0: -500.0,
                form: LoadForm::Restoring,
                ..base
            },
            5 => AeroLoad { v_s: 2e-3, ..base },
            // A hinge load in eq. 19: the signed tangent in Lawson's tables.
            _ => AeroLoad {
                k_aero: 3e4,
                f_0: 400.0,
                ..base
            },
        };
        run.plant = FullPlant::new(run.plant.params, load);
    }
    runs
}

/// Every lane's state, reference, command, phase and effect equals the scalar loop's at every
/// sample (`==` on purpose: the claim is bit-identity), and divergence comes at the same time.
fn assert_lanes_match<const L: usize>(runs: &[LaneRun], isa: Isa, substeps: u32, samples: u64) {
    let mut lanes = FullLanes::<L>::with_isa(runs, T_S, Integrator::Rk4 { substeps }, isa);
    let mut loops: Vec<_> = runs.iter().map(|r| scalar(r, substeps)).collect();
    let mut stopped = vec![None; runs.len()];
    for k in 0..samples {
        for (i, sim) in loops.iter().enumerate() {
            if stopped[i].is_some() {
                assert_eq!(lanes.faults().diverged(i), stopped[i], "lane {i}");
                assert_eq!(lanes.faults().phase(i), sim.phase(), "lane {i}");
                continue;
            }
            let z = sim.state();
            let got = [
                lanes.position(i),
                lanes.velocity(i),
                lanes.pressure(i),
                lanes.motor_speed(i),
            ];
            let bits = |v: [f64; 4]| v.map(f64::to_bits);
            assert_eq!(
                bits(got),
                bits([z[0], z[1], z[2], z[3]]),
                "{isa:?}, lane {i}, sample {k}"
            );
            assert_eq!(lanes.reference(i).to_bits(), sim.reference().to_bits());
            assert_eq!(lanes.command(i).to_bits(), sim.command().to_bits());
            assert_eq!(lanes.faults().phase(i), sim.phase(), "lane {i}, sample {k}");
            assert_eq!(lanes.faults().jammed(i), sim.jammed());
            assert_eq!(lanes.faults().stuck(i), sim.stuck(), "lane {i}, sample {k}");
            assert_eq!(lanes.faults().fault_active(i), sim.fault_active());
            assert_eq!(lanes.faults().diverged(i), None);
        }
        lanes.advance();
        for (i, sim) in loops.iter_mut().enumerate() {
            if stopped[i].is_none()
                && let Err(e) = sim.advance()
            {
                stopped[i] = Some(e);
            }
        }
        assert_eq!(lanes.sample(), k + 1);
    }
    assert!(stopped.iter().any(Option::is_some), "a lane diverged");
}

#[test]
fn lanes_match_the_scalar_loop_bit_for_bit() {
    let runs = mixed_runs();
    assert_eq!(runs.len(), 17);
    for isa in Isa::all_here() {
        // 32 lanes, 15 of them idle; 40 s covers every fault.
        assert_lanes_match::<32>(&runs, isa, 4, 40_000);
    }
}

/// Every load form, exponent and sign in the RK4 lanes, on every instruction set: the lanes
/// take the version of the load their mix needs (`aero::<LOAD>`), the scalar loop the general one for all
/// but the paper's lanes, which it integrates with the short one: the same bits either way.
#[test]
fn lanes_with_every_load_match_the_scalar_loop_bit_for_bit() {
    let runs = mixed_load_runs();
    assert!(runs.iter().any(|r| !r.plant.paper_load()));
    assert!(runs.iter().any(|r| r.plant.paper_load()));
    for isa in Isa::all_here() {
        assert_lanes_match::<32>(&runs, isa, 4, 40_000);
    }
    // Another width and step: paper lanes beside the others, in the general form.
    assert_lanes_match::<8>(&runs[8..12], Isa::detect(), 5, 12_000);
}

#[test]
fn lanes_match_with_other_widths_and_substeps() {
    let runs = mixed_runs();
    let isa = Isa::detect();
    assert_lanes_match::<4>(&runs[10..14], isa, 4, 10_000);
    assert_lanes_match::<16>(&runs[5..16], isa, 6, 30_000);
    assert_lanes_match::<8>(&runs[9..16], isa, 7, 12_000);
}

/// Lawson lanes of every width and instruction set give one lane's results bit for bit: a
/// lane's arithmetic does not depend on its neighbours (mixed faults, a diverging lane, idle
/// lanes) nor on the build.
#[test]
fn lawson_lanes_match_one_lane_bit_for_bit() {
    lawson_lanes_match_one_lane(&mixed_runs());
}

/// [`lawson_lanes_match_one_lane_bit_for_bit`] with loads of every kind ([`mixed_load_runs`]):
/// the smoothed-sign and restoring lanes take no fallback at a sign change of `v`, the exact
/// sign's do, and each lane gives its one-lane results on every instruction set.
#[test]
fn lawson_lanes_with_every_load_match_one_lane_bit_for_bit() {
    let runs = mixed_load_runs();
    assert!(runs.iter().all(|r| r.plant.fits_lawson(T_S)));
    lawson_lanes_match_one_lane(&runs);
}

fn lawson_lanes_match_one_lane(runs: &[LaneRun]) {
    let lawson = Integrator::LAWSON;
    let samples = 40_000;
    let one: Vec<Vec<[u64; 6]>> = runs
        .iter()
        .map(|run| {
            let mut lane = FullLanes::<1>::new(std::slice::from_ref(run), T_S, lawson);
            (0..samples)
                .map(|_| {
                    lane.advance();
                    snapshot(&lane, 0)
                })
                .collect()
        })
        .collect();
    let check = |lanes: &mut dyn FnMut() -> Vec<[u64; 6]>, first: usize, what: &str| {
        for (k, row) in (0..samples).map(|_| lanes()).enumerate() {
            for (j, got) in row.iter().enumerate() {
                assert_eq!(
                    got,
                    &one[first + j][k],
                    "{what}: run {}, sample {k}",
                    first + j
                );
            }
        }
    };
    for isa in Isa::all_here() {
        let mut lanes = FullLanes::<32>::with_isa(runs, T_S, lawson, isa);
        check(
            &mut || {
                lanes.advance();
                (0..runs.len()).map(|i| snapshot(&lanes, i)).collect()
            },
            0,
            &format!("{isa:?}, 32 lanes"),
        );
    }
    let mut lanes = FullLanes::<8>::new(&runs[9..14], T_S, lawson);
    check(
        &mut || {
            lanes.advance();
            (0..5).map(|i| snapshot(&lanes, i)).collect()
        },
        9,
        "8 lanes, 5 runs",
    );
    let diverged = |i: usize| {
        let mut lane = FullLanes::<1>::new(&runs[i..=i], T_S, lawson);
        (0..samples).for_each(|_| lane.advance());
        lane.faults().diverged(0).is_some()
    };
    assert!(diverged(11), "the unstable run diverges");
}

/// A lane's state, reference and phase as bits (a diverged lane's phase only).
fn snapshot<const L: usize>(lanes: &FullLanes<L>, i: usize) -> [u64; 6] {
    let phase = match lanes.faults().phase(i) {
        Phase::Pending => 0,
        Phase::Missed => 1,
        Phase::Engaged { since, .. } => since.to_bits() ^ 2,
        Phase::Released { at, .. } => at.to_bits() ^ 3,
    };
    if lanes.faults().diverged(i).is_some() {
        return [0, 0, 0, 0, 0, phase];
    }
    [
        lanes.position(i).to_bits(),
        lanes.velocity(i).to_bits(),
        lanes.pressure(i).to_bits(),
        lanes.motor_speed(i).to_bits(),
        lanes.reference(i).to_bits(),
        phase,
    ]
}

/// The Lawson steps (RK4 at 2 steps per sample while ringing, the midpoint step of `T_s`
/// otherwise) meet the accuracy requirement (rod position within 1e-8 m, pressure within
/// 1e-4 of its peak, against RK4 at 128 substeps) on every reference run with a margin of 2
/// (measured: 18 on position, 2.2 on pressure; RK4 at 16 substeps has 3.4 on pressure); at 1
/// RK4 step per sample throughout they do not.
#[test]
fn lawson_meets_the_tolerances() {
    use crate::reference_runs::{errors, lawson_trajectory, trajectory};
    let samples = 40_000;
    let mut worst = (0.0f64, 0.0f64);
    let mut one_step_misses = false;
    for named in bench_like_runs() {
        let fine = trajectory(&named.run, T_S, 128, samples).expect("stable");
        let e = errors(
            &lawson_trajectory(&named.run, T_S, 2, samples).expect("stable"),
            &fine,
        );
        eprintln!(
            "{}: max |dx| = {:.3e} m, max |dp| / peak = {:.3e}",
            named.name, e.dx, e.dp
        );
        worst = (worst.0.max(e.dx), worst.1.max(e.dp));
        let coarse = lawson_trajectory(&named.run, T_S, 1, samples);
        one_step_misses |= !coarse.is_ok_and(|t| errors(&t, &fine).meet_tolerances());
    }
    eprintln!("worst: {worst:?}");
    let (dx, dp) = worst;
    assert!(dx < 1e-8 / 2.0 && dp < 1e-4 / 2.0, "worst {worst:?}");
    assert!(one_step_misses, "1 step per sample is not enough");
}

/// Loads with `alpha != 1` under Lawson RK4 take `|x|^alpha` linearised about each step's
/// start (`lawson.rs`, `Near`). The bench-like reference runs with a curved eq. 19 load of
/// 300 N/m (`alpha` 0.9 and 1.1 in turn: up to 86 N at the stroke's end, which the Lawson
/// steps still take, 60 to 100 times the shipped campaigns' loads) are within the tolerances
/// against RK4 at 128 substeps with its position compensated, with a margin of 2 (measured:
/// 1.09e-9 m, 4.6e-5 of the peak pressure). The same without the exact redo of far stages
/// (tried): those runs never start a step close enough to zero for the linearisation's slope,
/// `alpha |x_0|^(alpha - 1)`, to matter. The redo is for those that do: one step from 1e-9 m
/// linearised is off the exact one by 1.0e-9 m and 1.9e-6 m/s at this load, from 1e-12 m by
/// 2.5e-9 m (`near_steps_agree_with_the_exact_ones_within_the_span_and_say_far_beyond`, with
/// a print).
#[test]
fn lawson_with_a_curved_load_meets_the_tolerances() {
    use crate::reference_runs::{compensated_trajectory, errors, lawson_trajectory};
    let samples = 40_000;
    let mut worst = (0.0f64, 0.0f64);
    for (i, named) in bench_like_runs().into_iter().enumerate() {
        let load = AeroLoad {
            k_aero: 300.0,
            alpha: if i % 2 == 0 { 0.9 } else { 1.1 },
            ..named.run.plant.load
        };
        let run = LaneRun {
            plant: FullPlant::new(named.run.plant.params, load),
            ..named.run
        };
        assert!(run.plant.fits_lawson(T_S), "{}", named.name);
        let fine = compensated_trajectory(&run, T_S, 128, samples).expect("stable");
        let e = errors(
            &lawson_trajectory(&run, T_S, 2, samples).expect("stable"),
            &fine,
        );
        eprintln!("{} (alpha {}): {e:?}", named.name, load.alpha);
        worst = (worst.0.max(e.dx), worst.1.max(e.dp));
    }
    eprintln!("worst: {worst:?}");
    let (dx, dp) = worst;
    assert!(dx < 1e-8 / 2.0 && dp < 1e-4 / 2.0, "worst {worst:?}");
}

/// An eq. 19 hinge load with `alpha = 1` (the reference run `hinge_release`: 33 257 N/m,
/// rest under the load and releases from it, a jam) under Lawson RK4 with the load's tangent
/// for the sign of `v` in the linear part (`FullPlant::lawson_tangent`): within the
/// tolerances against RK4 at 256 substeps (7.9e-11 m, 7.1e-6 of the peak pressure; with the
/// load left in the remainder, as before, 1.5e-8 m: over).
#[test]
fn lawson_with_the_signed_tangent_meets_the_tolerances_on_a_hinge_load() {
    use crate::reference_runs::{errors, hinge_release, lawson_trajectory, trajectory};
    let run = hinge_release();
    assert!(run.plant.lawson_tangent() && run.plant.fits_lawson(T_S));
    let samples = 40_000;
    let fine = trajectory(&run, T_S, 256, samples).expect("stable");
    let e = errors(
        &lawson_trajectory(&run, T_S, 2, samples).expect("stable"),
        &fine,
    );
    eprintln!("hinge_release, Lawson 2: {e:?}");
    assert!(e.meet_tolerances(), "{e:?}");
}

#[test]
fn every_load_fits_the_lanes_and_lawson_refuses_a_stiff_smoothed_sign() {
    let plant = |load| FullPlant::new(Params::default(), load);
    let smooth = |v_s, k_aero| AeroLoad {
        v_s,
        k_aero,
        ..AeroLoad::default()
    };
    let restoring = AeroLoad {
        k_aero: 6e4,
        form: LoadForm::Restoring,
        ..AeroLoad::default()
    };
    for load in [
        AeroLoad::default(),
        AeroLoad::NONE,
        smooth(1e-3, 4.0),
        restoring,
    ] {
        assert!(plant(load).fits_lanes(), "{load:?}");
        assert!(plant(load).fits_lawson(T_S), "{load:?}");
    }
    assert!(plant(AeroLoad::default()).paper_load());
    assert!(!plant(restoring).paper_load());
    assert!(!plant(smooth(1e-3, 4.0)).paper_load());
    // K_aero (L/2) T_s / (M v_s) = 4 * 0.25 * 1e-3 / (100 * 1e-3) = 0.01 above; 300 N/m
    // (75 N at the end) at v_s = 1 cm/s is 0.075, at 2 cm/s 0.0375.
    assert!(!plant(smooth(1e-2, 300.0)).fits_lawson(T_S));
    assert!(plant(smooth(2e-2, 300.0)).fits_lawson(T_S));
    // Hinge loads in eq. 19: 1.25e4 N at the end, not in the remainder. With the exact sign
    // and alpha = 1 the linear part carries the load's tangent for the sign of `v` (from 100 N
    // at the end on: smaller loads keep their tables); smoothed or curved, it stays out.
    assert!(!plant(smooth(5.0, 5e4)).fits_lawson(T_S));
    assert!(plant(smooth(0.0, 5e4)).fits_lawson(T_S));
    assert!(plant(smooth(0.0, 5e4)).lawson_tangent());
    assert!(
        !plant(smooth(0.0, 400.0)).lawson_tangent(),
        "100 N at the end"
    );
    assert!(plant(smooth(0.0, 401.0)).lawson_tangent());
    assert!(!plant(AeroLoad::default()).lawson_tangent());
    let curved_eq19 = AeroLoad {
        alpha: 1.1,
        ..smooth(0.0, 5e4)
    };
    assert!(!plant(curved_eq19).fits_lawson(T_S));
    assert!(!plant(curved_eq19).lawson_tangent());
    assert!(plant(smooth(1.0, 5e4)).fits_lanes());
    // The restoring form: any stiffness with alpha = 1; curved, up to 100 N at the end.
    let curved = |k_aero, alpha| AeroLoad {
        k_aero,
        alpha,
        form: LoadForm::Restoring,
        ..AeroLoad::default()
    };
    assert!(plant(curved(6e4, 1.0)).fits_lawson(T_S));
    assert!(
        plant(curved(300.0, 0.9)).fits_lawson(T_S),
        "86 N at the end"
    );
    assert!(!plant(curved(400.0, 0.9)).fits_lawson(T_S), "115 N");
    assert!(plant(curved(400.0, 0.9)).fits_lanes());
    let bad = AeroLoad {
        alpha: f64::NAN,
        ..AeroLoad::default()
    };
    assert!(!plant(bad).fits_lanes());
}

/// The settled position under a constant command `A` of the reduced plant's statics,
/// `k (A - x) = F_aero(x)`, by bisection (the left side falls and the restoring load rises
/// with `x`).
fn static_position(k: f64, a: f64, load: &AeroLoad) -> f64 {
    let residual = |x: f64| k * (a - x) - load.force(x, 0.0);
    let (mut lo, mut hi) = (-0.25, 0.25);
    assert!(residual(lo) > 0.0 && residual(hi) < 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if residual(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// The restoring form under a constant command `A` settles where the hinge load balances the
/// loop's stiffness, `k (A - x) = K_aero |x|^alpha sgn(x) + F_0` (`k` the reduced plant's
/// stiffness, which is also the full plant's static one): the reduced plant to rounding, the
/// full plant with RK4 and, where it takes the load (`alpha = 1`), with Lawson RK4 to the
/// position tolerance. eq. 19 has no restoring
/// term: moving out at `x < 0` its load helps the rod, which settles elsewhere.
#[test]
fn restoring_load_settles_where_it_balances_the_loop() {
    use crate::{ClosedLoop, ReducedPlant};
    let params = Params::default();
    let k = params.reduced().k;
    let command = |amplitude| SquareWave {
        amplitude,
        period: 1e6,
    };
    let samples = 20_000;
    for (a, alpha, f_0) in [(0.15, 1.0, 1500.0), (-0.1, 1.2, -2000.0), (0.05, 0.9, 0.0)] {
        let load = AeroLoad {
            k_aero: 5e4,
            alpha,
            f_0,
            v_s: 0.0,
            form: LoadForm::Restoring,
        };
        let want = static_position(k, a, &load);
        assert!((want - a).abs() > 1e-2, "the load moves the rest clearly");
        let reduced = ReducedPlant::new(params, load);
        let mut sim = ClosedLoop::new(reduced, command(a), Prefilter::default(), None, T_S, 4);
        (0..samples).for_each(|_| sim.advance().expect("stable"));
        assert!(
            (sim.position() - want).abs() < 1e-12,
            "reduced: {} against {want}",
            sim.position()
        );
        let run = LaneRun {
            plant: FullPlant::new(params, load),
            command: command(a),
            prefilter: Prefilter::default(),
            fault: None,
        };
        let mut rk4 = scalar(&run, 16);
        (0..samples).for_each(|_| rk4.advance().expect("stable"));
        let mut settled = vec![("RK4", rk4.position())];
        if run.plant.fits_lawson(T_S) {
            let mut lawson = FullLanes::<1>::new(&[run], T_S, Integrator::LAWSON);
            (0..samples).for_each(|_| lawson.advance());
            settled.push(("Lawson", lawson.position(0)));
        }
        assert_eq!(settled.len(), if alpha == 1.0 { 2 } else { 1 });
        for (name, x) in settled {
            assert!((x - want).abs() < 1e-8, "full, {name}: {x} against {want}");
        }
        // eq. 19 with the same numbers: the rod moving out at x < 0 is helped, not held back.
        if a < 0.0 {
            let eq19 = FullPlant::new(
                params,
                AeroLoad {
                    form: LoadForm::Eq19,
                    ..load
                },
            );
            let mut sim = scalar(&LaneRun { plant: eq19, ..run }, 16);
            (0..samples).for_each(|_| sim.advance().expect("stable"));
            assert!(
                (sim.position() - want).abs() > 1e-2,
                "eq. 19 settles at {} as the restoring form at {want}",
                sim.position()
            );
        }
    }
}

#[test]
fn first_index_finds_the_first_step_boundary_due() {
    let h = 2.5e-4;
    let due = |event: f64| first_index(|n| n as f64 * h >= event - 1e-6 * h, event / h);
    assert_eq!(due(0.0), 0);
    assert_eq!(due(-1.0), 0);
    assert_eq!(due(20.0), 80_000);
    assert_eq!(due(20.0001), 80_001);
    assert_eq!(due(f64::INFINITY), NEVER);
    assert_eq!(due(f64::NAN), NEVER);
    for k in 1..2000u64 {
        let event = k as f64 * 1.37e-4;
        let n = due(event);
        assert!(n as f64 * h >= event - 1e-6 * h);
        assert!((n - 1) as f64 * h < event - 1e-6 * h);
    }
}
