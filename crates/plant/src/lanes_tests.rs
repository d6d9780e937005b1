use super::*;
use crate::ClosedLoop;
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

/// Every lane's state, reference, command, phase and effect equals the scalar loop's at every
/// sample (`==` on purpose: the claim is bit-identity), and divergence comes at the same time.
fn assert_lanes_match<const L: usize>(runs: &[LaneRun], isa: Isa, substeps: u32, samples: u64) {
    let mut lanes = FullLanes::<L>::with_isa(runs, T_S, substeps, isa);
    let mut loops: Vec<_> = runs.iter().map(|r| scalar(r, substeps)).collect();
    let mut stopped = vec![None; runs.len()];
    for k in 0..samples {
        for (i, sim) in loops.iter().enumerate() {
            if stopped[i].is_some() {
                assert_eq!(lanes.diverged(i), stopped[i], "lane {i}");
                assert_eq!(lanes.phase(i), sim.phase(), "lane {i}");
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
            assert_eq!(lanes.phase(i), sim.phase(), "lane {i}, sample {k}");
            assert_eq!(lanes.jammed(i), sim.jammed());
            assert_eq!(lanes.fault_active(i), sim.fault_active());
            assert_eq!(lanes.diverged(i), None);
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

fn isas() -> Vec<Isa> {
    [Isa::Portable, Isa::Avx2, Isa::Avx512]
        .into_iter()
        .filter(|isa| isa.runs_here())
        .collect()
}

#[test]
fn lanes_match_the_scalar_loop_bit_for_bit() {
    let runs = mixed_runs();
    assert_eq!(runs.len(), 16);
    for isa in isas() {
        // 16 lanes; 40 s covers every fault.
        assert_lanes_match::<16>(&runs, isa, 4, 40_000);
    }
}

#[test]
fn lanes_match_with_other_widths_and_substeps() {
    let runs = mixed_runs();
    let isa = Isa::detect();
    assert_lanes_match::<4>(&runs[10..14], isa, 4, 10_000);
    assert_lanes_match::<16>(&runs[5..16], isa, 6, 30_000);
    assert_lanes_match::<8>(&runs[9..16], isa, 7, 12_000);
}

#[test]
fn loads_of_other_forms_do_not_fit_the_lanes() {
    let plant = |load| FullPlant::new(Params::default(), load);
    assert!(plant(AeroLoad::default()).fits_lanes());
    assert!(plant(AeroLoad::NONE).fits_lanes());
    let smooth = AeroLoad {
        v_s: 0.01,
        ..AeroLoad::default()
    };
    assert!(!plant(smooth).fits_lanes());
    let power = AeroLoad {
        alpha: 1.5,
        ..AeroLoad::default()
    };
    assert!(!plant(power).fits_lanes());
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
