use super::*;
use crate::fault::{FaultKind, Phase};
use crate::reference_runs::bench_like_runs;
use crate::{ClosedLoop, LoadForm};

const T_S: f64 = 1e-3;

fn scalar(run: &ReducedRun, substeps: u32) -> ClosedLoop<ReducedPlant, 2> {
    ClosedLoop::new(
        run.plant,
        run.command,
        run.prefilter,
        run.fault,
        T_S,
        substeps,
    )
}

fn reduced(run: &crate::LaneRun) -> ReducedRun {
    ReducedRun {
        plant: ReducedPlant::new(run.plant.params, run.plant.load),
        command: run.command,
        prefilter: run.prefilter,
        fault: run.fault,
    }
}

fn with_load(run: &ReducedRun, load: AeroLoad) -> ReducedRun {
    ReducedRun {
        plant: ReducedPlant::new(run.plant.params, load),
        ..*run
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

/// Reduced-plant runs with the paper's load form: the plant's reference runs (every fault
/// kind, a jam at a position reached moving out and in, one never reached), realistic hinge
/// loads under which the rod sticks at rest and is freed (with and without a jam, at a
/// position and at onset), events off every substep grid, and a force that pushes the rod out
/// of the stroke (divergence).
fn paper_form_runs() -> Vec<ReducedRun> {
    let mut runs: Vec<ReducedRun> = bench_like_runs().iter().map(|r| reduced(&r.run)).collect();
    // The realistic hinge load: K_aero 31 831 N/m, F_0 -681 N, A 0.143 m.
    let hinge = AeroLoad {
        k_aero: 31_831.0,
        f_0: -681.0,
        ..AeroLoad::default()
    };
    let hinge_run = ReducedRun {
        command: SquareWave {
            amplitude: 0.143,
            period: 10.0,
        },
        fault: None,
        ..with_load(&runs[1], hinge)
    };
    runs.push(hinge_run);
    runs.push(ReducedRun {
        fault: Some(jam(Some(0.1), 12.00037, 3.5)),
        ..hinge_run
    });
    let stiff = AeroLoad {
        k_aero: 5e4,
        f_0: 2000.0,
        ..AeroLoad::default()
    };
    runs.push(ReducedRun {
        command: SquareWave {
            amplitude: 0.2,
            period: 5.0,
        },
        fault: Some(jam(None, 7.40021, 1.00013)),
        ..with_load(&runs[3], stiff)
    });
    // Events off every substep grid: friction, a force 1e-7 s after a boundary, a jam at a
    // position watched from an onset inside a substep, a jam engaged and released in one
    // substep.
    runs.push(ReducedRun {
        fault: Some(Fault {
            kind: FaultKind::Friction { multiplier: 20.0 },
            onset: 5.00013,
            duration: 0.77771,
        }),
        ..runs[2]
    });
    runs.push(ReducedRun {
        fault: Some(Fault {
            kind: FaultKind::Force { force: 800.0 },
            onset: 7.5000001,
            duration: 1.0000003,
        }),
        ..runs[4]
    });
    runs.push(ReducedRun {
        fault: Some(jam(Some(0.1), 10.03011, 0.51234)),
        ..runs[6]
    });
    runs.push(ReducedRun {
        fault: Some(jam(None, 2.50031, 0.00011)),
        ..runs[1]
    });
    // 2e5 N against k = 2.7e5 N/m: the rod leaves the 0.25 m half stroke.
    runs.push(ReducedRun {
        fault: Some(Fault {
            kind: FaultKind::Force { force: 2e5 },
            onset: 3.0,
            duration: 5.0,
        }),
        ..runs[5]
    });
    runs
}

/// [`paper_form_runs`] and loads of other forms: `alpha != 1`, a smoothed sign, both, the
/// restoring form.
fn mixed_runs() -> Vec<ReducedRun> {
    let mut runs = paper_form_runs();
    let power = AeroLoad {
        k_aero: 2e4,
        alpha: 1.1,
        f_0: 300.0,
        v_s: 0.0,
        form: LoadForm::Eq19,
    };
    runs.push(with_load(&runs[11], power));
    runs.push(with_load(
        &runs[4],
        AeroLoad {
            form: LoadForm::Restoring,
            ..power
        },
    ));
    runs.push(with_load(&runs[2], AeroLoad { v_s: 1e-3, ..power }));
    runs.push(with_load(
        &runs[6],
        AeroLoad {
            alpha: 0.9,
            ..AeroLoad::default()
        },
    ));
    runs
}

/// What the lanes saw happen, over all lanes and samples: the test's runs must cover it.
#[derive(Default)]
struct Seen {
    stuck: bool,
    freed: bool,
    diverged: bool,
    jam_reached: bool,
}

/// Every lane's state, reference, command, phase, jam and rest equals the scalar loop's at
/// every sample (`==` on bits on purpose: the claim is bit-identity), and divergence comes
/// at the same time.
fn assert_lanes_match<const L: usize>(
    runs: &[ReducedRun],
    isa: Isa,
    substeps: u32,
    samples: u64,
) -> Seen {
    let integrator = Integrator::Rk4 { substeps };
    let mut lanes = ReducedLanes::<L>::with_isa(runs, T_S, integrator, isa);
    let mut loops: Vec<_> = runs.iter().map(|r| scalar(r, substeps)).collect();
    let mut stopped = vec![None; runs.len()];
    let mut seen = Seen::default();
    for k in 0..samples {
        for (i, sim) in loops.iter().enumerate() {
            if stopped[i].is_some() {
                assert_eq!(lanes.faults().diverged(i), stopped[i], "lane {i}");
                assert_eq!(lanes.faults().phase(i), sim.phase(), "lane {i}");
                seen.diverged = true;
                continue;
            }
            let z = sim.state();
            let got = [lanes.position(i), lanes.velocity(i)];
            let bits = |v: [f64; 2]| v.map(f64::to_bits);
            assert_eq!(
                bits(got),
                bits([z[0], z[1]]),
                "{isa:?}, lane {i}, sample {k}"
            );
            assert_eq!(lanes.reference(i).to_bits(), sim.reference().to_bits());
            assert_eq!(lanes.command(i).to_bits(), sim.command().to_bits());
            assert_eq!(lanes.faults().phase(i), sim.phase(), "lane {i}, sample {k}");
            assert_eq!(lanes.faults().jammed(i), sim.jammed());
            assert_eq!(lanes.faults().stuck(i), sim.stuck(), "lane {i}, sample {k}");
            assert_eq!(lanes.faults().fault_active(i), sim.fault_active());
            assert_eq!(lanes.faults().diverged(i), None);
            seen.stuck |= sim.stuck();
            if let (
                Phase::Engaged { at, .. },
                Some(Fault {
                    kind:
                        FaultKind::Jam {
                            position: Some(x_j),
                            ..
                        },
                    ..
                }),
            ) = (sim.phase(), sim.fault())
            {
                seen.jam_reached |= at == *x_j;
            }
        }
        let was_stuck: Vec<bool> = (0..runs.len()).map(|i| lanes.faults().stuck(i)).collect();
        lanes.advance();
        for (i, sim) in loops.iter_mut().enumerate() {
            if stopped[i].is_none()
                && let Err(e) = sim.advance()
            {
                stopped[i] = Some(e);
            }
            seen.freed |= was_stuck[i] && !sim.stuck() && stopped[i].is_none();
        }
        assert_eq!(lanes.sample(), k + 1);
    }
    seen
}

#[test]
fn reduced_lanes_match_the_scalar_loop_bit_for_bit() {
    let runs = paper_form_runs();
    assert_eq!(runs.len(), 19);
    for isa in Isa::all_here() {
        let lanes = ReducedLanes::<32>::with_isa(&runs, T_S, Integrator::RK4, isa);
        assert!(lanes.paper_form(), "the lanes take the paper form's path");
        // 32 lanes, 13 of them idle; 40 s covers every fault.
        let seen = assert_lanes_match::<32>(&runs, isa, 2, 40_000);
        assert!(
            seen.stuck && seen.freed,
            "a rod sticks at rest and is freed"
        );
        assert!(seen.diverged && seen.jam_reached);
    }
}

/// The lanes of loads of any form (each lane's load as stored) give the scalar loop's
/// results too, the paper form's lanes among them.
#[test]
fn reduced_lanes_of_every_load_form_match_the_scalar_loop() {
    let runs = mixed_runs();
    for isa in Isa::all_here() {
        let lanes = ReducedLanes::<32>::with_isa(&runs, T_S, Integrator::RK4, isa);
        assert!(!lanes.paper_form());
        let seen = assert_lanes_match::<32>(&runs, isa, 2, 40_000);
        assert!(seen.stuck && seen.freed && seen.diverged);
    }
}

#[test]
fn reduced_lanes_match_with_other_widths_and_substeps() {
    let runs = mixed_runs();
    let isa = Isa::detect();
    assert_lanes_match::<4>(&runs[10..14], isa, 1, 20_000);
    assert_lanes_match::<16>(&runs[5..19], isa, 4, 30_000);
    assert_lanes_match::<8>(&runs[15..22], isa, 3, 12_000);
}

#[test]
fn only_the_paper_form_is_read_as_such() {
    assert!(paper_form(&AeroLoad::default()));
    assert!(paper_form(&AeroLoad::NONE));
    let hinge = AeroLoad {
        k_aero: 3e4,
        f_0: -700.0,
        ..AeroLoad::default()
    };
    assert!(paper_form(&hinge));
    assert!(!paper_form(&AeroLoad {
        alpha: 1.1,
        ..hinge
    }));
    assert!(!paper_form(&AeroLoad { v_s: 1e-3, ..hinge }));
    assert!(!paper_form(&AeroLoad {
        v_s: f64::NAN,
        ..hinge
    }));
}

#[test]
#[should_panic(expected = "full plant only")]
fn lawson_is_refused() {
    let runs = paper_form_runs();
    let _ = ReducedLanes::<4>::new(&runs[..2], T_S, Integrator::LAWSON);
}
